#pragma once
// What the daemon core's source files share (daemon.h's Daemon, split by concern):
//   daemon.cpp          the lifecycle, the requests (takes, features), reload and poll
//   daemon_status.cpp   status() and metrics(): the plain values of daemon_status.h
//   daemon_preview.cpp  the live preview (its channel, the snapshot) and the drift check
//   latest_set.cpp      the newest complete set at full resolution (GET /sets/latest.tar)
//   log_text.cpp        the journal's words for the frames a camera lost and a take closed
//   take_options.cpp    a take's recorder options and metadata records
// Private to daemon/src.

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <mutex>
#include <string>

#include "omnicap/config/daemon_config.h"
#include "omnicap/config/rig.h"
#include "omnicap/daemon/daemon.h"
#include "omnicap/pipeline/frame_ring.h"
#include "omnicap/pipeline/live_preview.h"
#include "omnicap/pipeline/preview_channel.h"
#include "omnicap/record/recorder.h"

namespace omnicap::daemon {

using Clock = std::chrono::steady_clock;

// The ring's latest-only consumers (CaptureSettings::latest, in this order).
inline constexpr std::size_t kPreviewConsumer = 0;
inline constexpr std::size_t kSetsConsumer = 1;
inline constexpr std::size_t kDriftConsumer = 2;

inline double seconds_between(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

/// What camera `now` lost since `was`, each count with its cause; empty when nothing. The
/// ring's deadline and tolerance, in ms, are quoted in it. Pure (log_text.cpp).
[[nodiscard]] std::string loss_report(const pipeline::CameraStats& was,
                                      const pipeline::CameraStats& now, double deadline_ms,
                                      double tolerance_ms);
/// A take closed, for the journal: its time, counts, failure and folder. Pure (log_text.cpp).
[[nodiscard]] std::string take_summary_text(const TakeSummary& take);

/// The recorder's options for a take into `dir` under `config` (recording.*, the rig and the
/// camera settings as the take's metadata records: take_format.h). Pure (take_options.cpp).
[[nodiscard]] record::RecorderOptions take_recorder_options(const config::DaemonConfig& config,
                                                            const config::Rig& rig,
                                                            const std::filesystem::path& dir);

// The LivePreview runs only while streaming, remade when the preview settings reload. `mutex`
// guards the pointers and the figures; the render thread's sink takes only `channel_mutex`, so
// that stop_preview() may hold `mutex` while it joins the render thread.
struct Daemon::Preview {
  std::mutex mutex;
  config::DaemonPreview settings;
  std::string channel_name;  // empty: no channel
  std::unique_ptr<pipeline::LivePreview> live;
  std::uint64_t renders_before = 0;  // by the LivePreviews of earlier starts and settings
  std::string error;                 // the renderer could not be set up
  double eye_angle_deg = 0;
  double min_visible_depth_m = 0;

  std::mutex channel_mutex;  // guards channel and channel_error
  std::unique_ptr<pipeline::PreviewChannelWriter> channel;
  std::string channel_error;  // the last publish that failed
};

}  // namespace omnicap::daemon
