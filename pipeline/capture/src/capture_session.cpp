// CaptureSession (capture_session.h): cameras configured from one setting, a ring fitted to them.

#include "omnicap/pipeline/capture_session.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <utility>

#include <spdlog/spdlog.h>

namespace omnicap::pipeline {
namespace {

/// The error of a camera call, prefixed with the camera when the driver did not name it.
Error about(const drivers::Camera& camera, Error error) {
  const std::string name = camera.info().driver + ":" + camera.info().device;
  if (error.where.rfind(name, 0) != 0)
    error.where = error.where.empty() ? name : name + ": " + error.where;
  return error;
}

}  // namespace

Result<std::unique_ptr<CaptureSession>> CaptureSession::create(
    std::vector<std::unique_ptr<drivers::Camera>> cameras, const CaptureSettings& settings) {
  if (cameras.empty()) return fail("capture", "the rig has no cameras to capture from");
  std::unique_ptr<CaptureSession> session(new CaptureSession());
  session->cameras_ = std::move(cameras);

  const drivers::CameraConfig& wanted = settings.camera;
  const double period_ns = 1e9 / wanted.frame_rate_hz;
  FrameRingConfig ring;
  ring.group_by = wanted.trigger.mode == drivers::TriggerMode::free_running
                      ? GroupBy::timestamp
                      : GroupBy::trigger_sequence;
  ring.frame_period_ns = static_cast<std::int64_t>(std::llround(period_ns));
  ring.tolerance_ns = settings.tolerance_ns > 0
                          ? settings.tolerance_ns
                          : static_cast<std::int64_t>(std::min(2e6, period_ns / 4));
  ring.deadline_ns = settings.deadline_ns > 0
                         ? settings.deadline_ns
                         : static_cast<std::int64_t>(std::max(1e8, 3 * period_ns));
  ring.lossless = settings.lossless;
  ring.latest = settings.latest;
  bool shared_clock = true;
  for (const auto& camera : session->cameras_) {
    const drivers::CameraCapabilities& caps = camera->info().capabilities;
    drivers::CameraConfig config = wanted;
    if (config.width == 0) config.width = caps.max_width;
    if (config.height == 0) config.height = caps.max_height;
    if (camera->state() == drivers::CameraState::closed) {
      if (auto ok = camera->open(); !ok) return tl::unexpected(about(*camera, ok.error()));
    }
    if (auto ok = camera->configure(config); !ok) {
      return tl::unexpected(about(*camera, ok.error()));
    }
    session->configs_.push_back(config);
    shared_clock = shared_clock && caps.shared_clock;
    // The camera's whole payload: with chunk data a GigE camera's frames outgrow the image.
    ring.cameras.push_back({camera->info().device, settings.buffers,
                            camera->frame_buffer_bytes(config),
                            FrameIdSpace::from_cycle(caps.frame_id_cycle)});
  }
  ring.clock = shared_clock ? ClockDomain::shared : ClockDomain::per_camera;
  auto built = FrameRing::create(std::move(ring));
  if (!built) return tl::unexpected(built.error());
  session->ring_ = std::move(*built);
  return session;
}

CaptureSession::~CaptureSession() {
  stop();
  for (const auto& camera : cameras_) (void)camera->close();
}

Result<void> CaptureSession::start() {
  if (started_) return fail("capture", "already started");
  ring_->mark_take_starting();
  if (auto ok = ring_->start(); !ok) return ok;
  for (std::size_t i = 0; i < cameras_.size(); ++i) {
    if (auto ok = cameras_[i]->start(ring_->pool(i), ring_->port(i)); !ok) {
      for (std::size_t j = 0; j < i; ++j) (void)cameras_[j]->stop();
      ring_->stop();
      return tl::unexpected(about(*cameras_[i], ok.error()));
    }
  }
  started_ = true;
  ring_->mark_take_start(FrameRing::now_ns());
  if (configs_.front().trigger.mode == drivers::TriggerMode::software) {
    stop_triggers_.store(false);
    trigger_thread_ = std::thread([this] { run_triggers(); });
  }
  return {};
}

void CaptureSession::run_triggers() {
  using Clock = std::chrono::steady_clock;
  const auto period = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(1.0 / configs_.front().frame_rate_hz));
  auto next = Clock::now();
  for (std::uint64_t sequence = 0; !stop_triggers_.load(std::memory_order_relaxed); ++sequence) {
    for (const auto& camera : cameras_) {
      // A disconnected camera refuses: the ring counts it missing from the set.
      if (auto ok = camera->trigger(sequence); !ok) {
        spdlog::debug("trigger {}: {}", sequence, ok.error().message());
      }
    }
    triggers_sent_.fetch_add(1, std::memory_order_relaxed);
    // Held back (a loaded host): no burst to catch up, and never closer than 3/4 of a period to
    // the last trigger, which would land in the exposure still running (an overrun).
    next = std::max(next + period, Clock::now() + period * 3 / 4);
    std::this_thread::sleep_until(next);
  }
}

void CaptureSession::stop() {
  if (!started_) return;
  started_ = false;
  stop_triggers_.store(true);
  if (trigger_thread_.joinable()) trigger_thread_.join();
  for (const auto& camera : cameras_) {
    if (auto ok = camera->stop(); !ok) spdlog::warn("{}", about(*camera, ok.error()).message());
  }
  ring_->stop();
}

}  // namespace omnicap::pipeline
