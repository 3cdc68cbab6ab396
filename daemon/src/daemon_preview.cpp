// The daemon core's live preview (daemon.h): the LivePreview and its shared-memory channel, the
// snapshot of its latest panorama, and the drift check that runs beside it while streaming.

#include <algorithm>
#include <cmath>
#include <mutex>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include <spdlog/spdlog.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "daemon_parts.h"
#include "omnicap/calib/drift.h"
#include "omnicap/pipeline/capture_session.h"
#include "omnicap/pipeline/omnistereo_renderer.h"

namespace omnicap::daemon {

// ---- Preview ------------------------------------------------------------------------------------

void Daemon::start_preview() {
  Preview& p = *preview_;
  std::lock_guard<std::mutex> lock(p.mutex);
  if (!p.settings.enabled || !session_) return;
  {
    std::lock_guard<std::mutex> clock(p.channel_mutex);
    p.channel.reset();
    p.channel_error.clear();
    if (!p.channel_name.empty()) {
      auto made = pipeline::PreviewChannelWriter::create(p.channel_name);
      if (made) {
        p.channel = std::move(*made);
      } else {
        p.channel_error = made.error().message();
      }
    }
  }
  pipeline::LivePreviewOptions o;
  // The config checked the name (config::DaemonPreview::quality).
  if (auto quality = pipeline::parse_flow_preset(p.settings.quality)) o.quality = *quality;
  const pipeline::PreviewPace pace = pipeline::automatic_preview_pace(
      rig_, config_.cameras.fps, std::max(1U, std::thread::hardware_concurrency()));
  o.scale = p.settings.scale.value_or(pace.scale);
  o.ipd_m = p.settings.ipd_mm / 1000;
  // Every core, at the preview's niceness (LivePreviewOptions::nice): the capture and the
  // recording come first under load, and the preview takes what they leave.
  o.threads = 0;
  o.rate_hz = p.settings.rate_hz.value_or(pace.rate_hz);
  auto sink = [&p](const pipeline::PreviewFrame& frame) {
    std::lock_guard<std::mutex> clock(p.channel_mutex);
    if (!p.channel) return;
    if (auto ok = p.channel->publish(frame); !ok) {
      if (p.channel_error.empty()) spdlog::warn("preview: {}", ok.error().message());
      p.channel_error = ok.error().message();
    } else {
      p.channel_error.clear();
    }
  };
  auto made =
      pipeline::LivePreview::create(rig_, session_->ring().latest(kPreviewConsumer), o, sink);
  if (!made) {
    p.error = made.error().message();
    spdlog::warn("preview off: {}", p.error);
    return;
  }
  p.error.clear();
  p.live = std::move(*made);
  if (!p.live->quality_note().empty()) spdlog::warn("preview: {}", p.live->quality_note());
  p.eye_angle_deg = p.live->renderer().eye_angle_rad() * 180 / M_PI;
  p.min_visible_depth_m = p.live->minimum_visible_depth_m();
  p.live->start();
}

void Daemon::stop_preview() {
  Preview& p = *preview_;
  std::lock_guard<std::mutex> lock(p.mutex);
  if (p.live) {
    p.live->stop();
    p.renders_before += p.live->stats().rendered;
    p.live.reset();
  }
  // Readers see the segment closed and unlinked: no stale panorama outlives the preview.
  std::lock_guard<std::mutex> clock(p.channel_mutex);
  p.channel.reset();
}

Result<void> Daemon::set_preview_channel(std::string name) {
  // Checked now (the writer is made at start): a bad name is a start-up error, not a warning.
  auto probe = pipeline::PreviewChannelWriter::create(std::move(name));
  if (!probe) return tl::unexpected(probe.error());
  std::lock_guard<std::mutex> lock(preview_->mutex);
  preview_->channel_name = (*probe)->name();
  return {};
}

// ---- Drift check --------------------------------------------------------------------------------

void Daemon::start_drift() {
  if (!config_.drift.enabled || !session_) return;
  calib::DriftMonitorOptions o;
  o.interval_s = config_.drift.interval_s;
  o.check.threshold_px = config_.drift.threshold_px;
  auto made = calib::DriftMonitor::create(rig_, session_->ring().latest(kDriftConsumer), o);
  if (!made) {
    spdlog::warn("drift check off: {}", made.error().message());
    return;
  }
  drift_ = std::move(*made);
  drift_checks_logged_ = 0;
  drift_->start();
}

void Daemon::stop_drift() {
  if (drift_) drift_->stop();
  drift_.reset();
  drift_warned_.clear();
}

void Daemon::log_drift() {
  if (!drift_) return;
  const calib::DriftStatus st = drift_->status();
  if (st.checks == drift_checks_logged_) return;
  drift_checks_logged_ = st.checks;
  // Logged when they change, not at every check: the journal says when a camera moved.
  if (st.last.warnings == drift_warned_) return;
  for (const std::string& w : st.last.warnings) spdlog::warn("drift: {}", w);
  if (st.last.warnings.empty())
    spdlog::info("drift: every checked ring pair is within the threshold again");
  drift_warned_ = st.last.warnings;
}

// ---- Snapshot ----------------------------------------------------------------------------------

Reply<std::vector<unsigned char>> Daemon::snapshot(const std::string& format) const {
  pipeline::PreviewFrame frame;
  {
    std::lock_guard<std::mutex> plock(preview_->mutex);
    if (!preview_->settings.enabled) {
      return tl::unexpected(
          Refused{Refusal::conflict, "the preview is off (preview.enabled: false)"});
    }
    if (!preview_->live || !preview_->live->latest(frame)) {
      return tl::unexpected(
          Refused{Refusal::unavailable,
                  preview_->error.empty()
                      ? "no preview panorama yet (the cameras must stream; try again in a second)"
                      : "no preview panorama: " + preview_->error});
    }
  }
  cv::Mat pano;
  cv::vconcat(frame.left, frame.right, pano);
  // Grey cameras give a grey panorama, as before LivePreview made the eyes BGR for the window.
  if (frame.mono) cv::cvtColor(pano, pano, cv::COLOR_BGR2GRAY);
  std::vector<unsigned char> bytes;
  std::vector<int> params;
  if (format == "jpg") params = {cv::IMWRITE_JPEG_QUALITY, 90};
  if (!cv::imencode("." + format, pano, bytes, params)) {
    return tl::unexpected(Refused{Refusal::failed, "cannot encode the panorama as " + format});
  }
  return bytes;
}

}  // namespace omnicap::daemon
