// CaptureSession (capture_session.h): cameras configured from one setting, a ring fitted to them.

#include "omnicap/pipeline/capture_session.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <string>
#include <thread>
#include <unordered_map>
#include <utility>

#include <fmt/format.h>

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
  // Free-running and action-triggered cameras expose on their clocks' time line; software and
  // hardware triggers are counted.
  ring.group_by = wanted.trigger.mode == drivers::TriggerMode::free_running ||
                          wanted.trigger.mode == drivers::TriggerMode::action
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
    // The camera's whole payload: with chunk data a GigE camera's frames outgrow the image.
    ring.cameras.push_back({camera->info().device, settings.buffers,
                            camera->frame_buffer_bytes(config),
                            FrameIdSpace::from_cycle(caps.frame_id_cycle)});
  }
  if (auto ok = session->settle_clocks(settings.clock_lock_timeout, settings.cancelled); !ok) {
    return tl::unexpected(ok.error());
  }
  session->clock_watch_interval_ = settings.clock_watch_interval;
  ring.clock = session->clock_.shared ? ClockDomain::shared : ClockDomain::per_camera;
  if (wanted.trigger.mode == drivers::TriggerMode::action) {
    if (!settings.make_rig_trigger) {
      return fail("trigger.mode", "action: these cameras' drivers send no action commands");
    }
    const auto& clocks = session->clock_.cameras;
    const auto source = std::find_if(clocks.begin(), clocks.end(), [](const auto& c) {
      return c.state.kind == drivers::ClockState::Kind::shared;
    });
    if (source == clocks.end()) {
      return fail("trigger.mode",
                  "action: scheduled action commands need the cameras on one clock (PTP), and "
                  "none is: " +
                      session->clock_.unlocked_text());
    }
    auto trigger = settings.make_rig_trigger(session->cameras_,
                                             static_cast<std::size_t>(source - clocks.begin()));
    if (!trigger) return tl::unexpected(trigger.error());
    session->rig_trigger_ = std::move(*trigger);
    session->trigger_stats_.unanswered.assign(session->cameras_.size(), 0);
    session->trigger_stats_.late.assign(session->cameras_.size(), 0);
  }
  auto built = FrameRing::create(std::move(ring));
  if (!built) return tl::unexpected(built.error());
  session->ring_ = std::move(*built);
  return session;
}

std::vector<std::string> ClockReport::unlocked() const {
  std::vector<std::string> out;
  for (const Camera& c : cameras) {
    if (c.state.kind != drivers::ClockState::Kind::shared) out.push_back(c.id);
  }
  return out;
}

std::string ClockReport::unlocked_text() const {
  std::string out;
  for (const Camera& c : cameras) {
    if (c.state.kind == drivers::ClockState::Kind::shared) continue;
    out += fmt::format("{}{} ({})", out.empty() ? "" : ", ", c.id, c.state.detail);
  }
  return out;
}

Result<void> CaptureSession::settle_clocks(std::chrono::milliseconds timeout,
                                           const std::function<bool()>& cancelled) {
  using Clock = std::chrono::steady_clock;
  const auto deadline = Clock::now() + timeout;
  const auto started = Clock::now();
  clock_.cameras.assign(cameras_.size(), {});
  std::vector<bool> settled(cameras_.size(), false);
  while (true) {
    bool waiting = false;
    for (std::size_t i = 0; i < cameras_.size(); ++i) {
      if (settled[i]) continue;
      auto state = cameras_[i]->clock_state();
      if (!state) {
        // Not readable (the camera dropped off meanwhile, a register refused): not the rig's
        // clock, said why; the capture goes on as with any camera on its own clock.
        drivers::ClockState unknown;
        unknown.asked = true;
        unknown.detail = "its clock state could not be read: " + state.error().message();
        state = unknown;
      }
      clock_.cameras[i] = {cameras_[i]->info().device, *state};
      settled[i] = state->kind != drivers::ClockState::Kind::locking;
      waiting = waiting || !settled[i];
    }
    if (!waiting || Clock::now() >= deadline) break;
    if (cancelled && cancelled()) {
      return fail("capture", "cancelled while waiting for the cameras' PTP lock");
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  clock_.shared = std::all_of(clock_.cameras.begin(), clock_.cameras.end(), [](const auto& c) {
    return c.state.kind == drivers::ClockState::Kind::shared;
  });
  clock_.ptp = std::any_of(clock_.cameras.begin(), clock_.cameras.end(),
                           [](const auto& c) { return c.state.asked; });
  const double waited_s = std::chrono::duration<double>(Clock::now() - started).count();
  if (!clock_.shared && clock_.ptp) {
    for (auto& c : clock_.cameras) {
      if (c.state.kind == drivers::ClockState::Kind::locking) {
        c.state.detail += fmt::format(" after {:.1f} s", waited_s);
      }
    }
    spdlog::warn(
        "the rig is not on one clock: {} not locked to the PTP master; each camera's clock is "
        "mapped onto the host's instead (sets grouped within that mapping's tolerance, not "
        "PTP's)",
        clock_.unlocked_text());
  } else if (clock_.ptp) {
    spdlog::info("every camera is locked to the PTP master ({:.1f} s): one clock", waited_s);
  }
  return {};
}

ClockReport CaptureSession::clock() const {
  std::lock_guard lock(clock_mutex_);
  return clock_;
}

void CaptureSession::run_clock_watch() {
  const auto started = std::chrono::steady_clock::now();
  std::unique_lock wait_lock(clock_watch_mutex_);
  while (!clock_watch_wake_.wait_for(wait_lock, clock_watch_interval_,
                                     [this] { return stop_clock_watch_; })) {
    wait_lock.unlock();
    for (std::size_t i = 0; i < cameras_.size(); ++i) {
      {
        std::lock_guard lock(clock_mutex_);
        // Asked cameras still on the clock; one named already stays named for the take.
        if (!clock_.cameras[i].state.asked ||
            clock_.cameras[i].state.kind != drivers::ClockState::Kind::shared) {
          continue;
        }
      }
      auto state = cameras_[i]->clock_state();
      // Not readable: a camera gone, which the ring counts as disconnected; not a clock fault.
      if (!state || state->kind == drivers::ClockState::Kind::shared) continue;
      const double after_s =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
      state->detail =
          fmt::format("lost its PTP lock {:.1f} s into the capture: {}", after_s, state->detail);
      spdlog::warn(
          "{} {}; the rig is no longer one clock (sets from now on may show its drift "
          "as skew)",
          cameras_[i]->info().device, state->detail);
      std::lock_guard lock(clock_mutex_);
      clock_.cameras[i].state = *state;
      clock_.shared = false;
    }
    wait_lock.lock();
  }
}

TriggerStats CaptureSession::trigger_stats() const {
  std::lock_guard lock(trigger_mutex_);
  TriggerStats out = trigger_stats_;
  out.sent = triggers_sent();
  return out;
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
  if (rig_trigger_) {
    if (auto ok = rig_trigger_->start(configs_.front().frame_rate_hz); !ok) {
      stop();
      return ok;
    }
    stop_triggers_.store(false);
    trigger_thread_ = std::thread([this] { run_rig_trigger(); });
  } else if (configs_.front().trigger.mode == drivers::TriggerMode::software) {
    stop_triggers_.store(false);
    trigger_thread_ = std::thread([this] { run_triggers(); });
  }
  if (clock_.ptp && clock_.shared) {
    {
      std::lock_guard lock(clock_watch_mutex_);
      stop_clock_watch_ = false;
    }
    clock_thread_ = std::thread([this] { run_clock_watch(); });
  }
  return {};
}

void CaptureSession::run_rig_trigger() {
  std::unordered_map<std::string, std::size_t> index;
  for (std::size_t i = 0; i < cameras_.size(); ++i) index[cameras_[i]->info().device] = i;
  auto count = [&](const std::vector<std::string>& ids, std::vector<std::uint64_t>& counts) {
    for (const std::string& id : ids) {
      if (auto it = index.find(id); it != index.end()) ++counts[it->second];
    }
  };
  std::vector<bool> warned(cameras_.size(), false);
  const auto period = std::chrono::duration<double>(1.0 / configs_.front().frame_rate_hz);
  for (std::uint64_t sequence = 0; !stop_triggers_.load(std::memory_order_relaxed); ++sequence) {
    // fire() waits until the trigger is due: at most a period.
    auto report = rig_trigger_->fire(sequence);
    if (!report) {
      {
        std::lock_guard lock(trigger_mutex_);
        ++trigger_stats_.failed;
        if (trigger_stats_.last_error != report.error().message()) {
          spdlog::warn("trigger {}: {}", sequence, report.error().message());
        }
        trigger_stats_.last_error = report.error().message();
      }
      std::this_thread::sleep_for(period);  // not sent: no burst of retries
      continue;
    }
    for (const std::string& id : report->unanswered) {
      const auto it = index.find(id);
      if (it == index.end() || warned[it->second]) continue;
      warned[it->second] = true;
      spdlog::warn(
          "trigger {}: {} did not acknowledge the action command and will not expose for "
          "it (its action keys, or it is gone)",
          sequence, id);
    }
    std::lock_guard lock(trigger_mutex_);
    count(report->unanswered, trigger_stats_.unanswered);
    count(report->late, trigger_stats_.late);
    triggers_sent_.fetch_add(1, std::memory_order_relaxed);
  }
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
  {
    std::lock_guard lock(clock_watch_mutex_);
    stop_clock_watch_ = true;
  }
  clock_watch_wake_.notify_all();
  if (clock_thread_.joinable()) clock_thread_.join();
  for (const auto& camera : cameras_) {
    if (auto ok = camera->stop(); !ok) spdlog::warn("{}", about(*camera, ok.error()).message());
  }
  ring_->stop();
}

}  // namespace omnicap::pipeline
