// The daemon core's reports (daemon.h's status() and metrics()): the plain values of
// daemon_status.h, gathered under the control mutex. The API shows them (status_json.h,
// metrics_text.h).

#include <sys/statvfs.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "daemon_parts.h"
#include "omnicap/calib/drift.h"
#include "omnicap/pipeline/capture_session.h"

namespace omnicap::daemon {
namespace {

namespace fs = std::filesystem;

/// Free bytes for an unprivileged writer where `dir` is (or would be: its nearest existing
/// parent, before the first take creates it).
std::uint64_t free_bytes(fs::path dir) {
  std::error_code ec;
  dir = fs::absolute(dir, ec);
  while (!dir.empty() && !fs::exists(dir, ec) && dir.has_parent_path() &&
         dir != dir.parent_path()) {
    dir = dir.parent_path();
  }
  struct statvfs v {};
  if (::statvfs(dir.c_str(), &v) != 0) return 0;
  return static_cast<std::uint64_t>(v.f_bavail) * v.f_frsize;
}

std::optional<std::string> unless_empty(const std::string& text) {
  if (text.empty()) return std::nullopt;
  return text;
}

}  // namespace

DriftCheckStatus Daemon::drift_status() const {
  DriftCheckStatus d;
  d.enabled = config_.drift.enabled;
  d.interval_s = config_.drift.interval_s;
  d.threshold_px = config_.drift.threshold_px;
  d.summary = config_.drift.enabled ? "drift check: off while the cameras do not stream"
                                    : "drift check: off (drift.enabled: false)";
  if (!drift_) return d;
  const calib::DriftStatus st = drift_->status();
  const auto now_ns =
      std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch()).count();
  d.checks = st.checks;
  d.summary = calib::drift_summary(st, config_.drift.threshold_px, now_ns);
  if (st.checks == 0) return d;
  DriftCheckResult& last = d.last.emplace();
  last.age_s = static_cast<double>(now_ns - st.checked_ns) / 1e9;
  last.sequence = st.sequence;
  last.seconds = st.last.seconds;
  for (const calib::PairDrift& p : st.last.pairs) {
    PairDriftStatus pair;
    pair.a = rig_.cameras[p.a].id;
    pair.b = rig_.cameras[p.b].id;
    pair.matches = p.matches;
    if (p.checked) pair.vertical_residual_px = p.vertical_residual_px;
    pair.exceeded = p.exceeded;
    last.pairs.push_back(std::move(pair));
  }
  for (const std::size_t c : st.last.suspects) last.suspects.push_back(rig_.cameras[c].id);
  last.warnings = st.last.warnings;
  last.error = unless_empty(st.error);
  return d;
}

std::optional<TakeProgress> Daemon::take_progress() const {
  if (!recorder_) return std::nullopt;
  const record::RecorderStats s = recorder_->stats();
  TakeProgress t;
  t.name = take_name_;
  t.path = take_path_;
  t.seconds = seconds_between(take_started_, Clock::now());
  t.counts = {s.sets_written, s.frames_written, s.bytes_written, s.segments,
              s.sets_lost_overflow + s.sets_lost_write};
  t.failed = s.failed;
  t.error = s.error;
  return t;
}

PreviewStatus Daemon::preview_status(const pipeline::RingStats& ring) const {
  std::uint64_t skipped = 0;
  for (const auto& c : ring.consumers) {
    if (!c.lossless && c.name == "preview") skipped += c.skipped + c.incomplete_skipped;
  }
  std::lock_guard<std::mutex> plock(preview_->mutex);
  const Preview& p = *preview_;
  const pipeline::LivePreviewStats ls = p.live ? p.live->stats() : pipeline::LivePreviewStats{};
  PreviewStatus out;
  std::string error = p.error.empty() ? ls.last_error : p.error;
  {
    std::lock_guard<std::mutex> clock(preview_->channel_mutex);
    if (p.channel) {
      out.shm = p.channel->name();
      out.frames_published = p.channel->published();
    }
    if (error.empty()) error = p.channel_error;
  }
  out.enabled = p.settings.enabled;
  // In use: the settings, or what the preview chose at its start (0 until it first starts).
  out.scale = p.live ? p.live->options().scale : p.settings.scale.value_or(0);
  out.rate_hz = p.live ? p.live->options().rate_hz : p.settings.rate_hz.value_or(0);
  out.ipd_mm = p.settings.ipd_mm;
  out.quality =
      p.live ? std::string(pipeline::to_string(p.live->options().quality)) : p.settings.quality;
  out.renders = p.renders_before + ls.rendered;
  out.sequence = ls.sequence;
  out.width = ls.eye.width;
  out.height = 2 * ls.eye.height;
  out.render_ms = ls.render_ms_mean;
  out.reused_fraction = ls.reused_mean;
  out.sets_skipped = skipped;
  if (p.live) {
    out.eye_angle_deg = p.eye_angle_deg;
    out.min_visible_depth_m = p.min_visible_depth_m;
  }
  out.error = unless_empty(error);
  if (ls.rendered > 0) out.latency_ms = ls.latency_ms_mean;
  return out;
}

DaemonStatus Daemon::status() const {
  std::unique_lock<std::mutex> lock(control_, std::try_to_lock);
  if (!lock.owns_lock()) {
    // The end of a start holds the control mutex for a second or so (the ring, the cameras, the
    // preview's renderer): the status of its beginning is answered meanwhile, not waited for.
    if (state_.load() == DaemonState::starting) {
      std::lock_guard<std::mutex> slock(starting_status_mutex_);
      if (starting_status_) {
        DaemonStatus s = *starting_status_;
        s.uptime_s = seconds_between(created_, Clock::now());
        return s;
      }
    }
    lock.lock();
  }
  return status_locked();
}

DaemonStatus Daemon::status_locked() const {
  DaemonStatus s;
  s.state = state_.load();
  s.fault = unless_empty(fault_);
  s.uptime_s = seconds_between(created_, Clock::now());
  s.rig_name = rig_.name;
  s.rig_file = config_.rig.string();
  s.rig_cameras = rig_.cameras.size();
  s.config = unless_empty(config_.source);
  pipeline::RingStats st;
  if (session_) st = session_->ring().stats();
  for (std::size_t i = 0; i < rig_.cameras.size(); ++i) {
    CameraStatus c;
    c.id = rig_.cameras[i].id;
    if (session_ && i < st.cameras.size()) {
      const auto& cam = *session_->cameras()[i];
      const pipeline::CameraStats& cs = st.cameras[i];
      c.open = true;
      c.driver = cam.info().driver;
      c.state = std::string(drivers::to_string(cam.state()));
      c.fps = i < fps_.size() ? fps_[i] : 0.0;
      c.drops = cs.id_gaps + cs.overflow + cs.driver_lost;
      c.stats = cs;
      if (i < session_->configs().size()) c.exposure_us = session_->configs()[i].exposure_us;
      if (i < temperature_c_.size()) c.temperature_c = temperature_c_[i];
    } else {
      c.driver = std::string(config::to_string(rig_.cameras[i].source.driver));
      c.state = "closed";
    }
    s.cameras.push_back(std::move(c));
  }
  s.sets.complete = st.sets_complete;
  s.sets.incomplete = st.sets_incomplete;
  s.sets.per_s = session_ ? sets_per_s_ : 0.0;
  s.sets.skew_p50_ns = st.skew_p50_ns;
  s.sets.skew_p99_ns = st.skew_p99_ns;
  s.sets.skew_max_ns = st.skew_max_ns;
  if (session_) {
    s.sets.tolerance_ns = session_->ring().config().tolerance_ns;
    // The session names cameras by device; the daemon's status by the rig's ids.
    pipeline::ClockReport clock = session_->clock();
    for (std::size_t i = 0; i < clock.cameras.size() && i < rig_.cameras.size(); ++i) {
      clock.cameras[i].id = rig_.cameras[i].id;
    }
    s.clock.open = true;
    s.clock.shared = clock.shared;
    s.clock.ptp = clock.ptp;
    s.clock.unlocked = clock.unlocked();
    s.clock.why = clock.unlocked_text();
  }
  for (const auto& c : st.consumers) {
    if (c.lossless) s.recorder.sets_dropped_by_ring += c.overflow_sets;
  }
  s.recorder.take = take_progress();
  s.recorder.dir = config_.recording.dir.string();
  s.recorder.mb_per_s = recorder_ ? write_mb_per_s_ : 0.0;
  s.recorder.free_bytes = free_bytes(config_.recording.dir);
  s.recorder.last_take = last_take_;
  s.preview = preview_status(st);
  s.drift = drift_status();
  return s;
}

DaemonMetrics Daemon::metrics() const {
  DaemonMetrics m;
  m.status = status();
  m.skew = pipeline::BoundedHistogram(std::vector<std::int64_t>(pipeline::kSkewBoundsNs.begin(),
                                                                pipeline::kSkewBoundsNs.end()))
               .snapshot();
  m.latency =
      pipeline::BoundedHistogram(std::vector<std::int64_t>(pipeline::kLatencyBoundsNs.begin(),
                                                           pipeline::kLatencyBoundsNs.end()))
          .snapshot();
  std::lock_guard<std::mutex> lock(control_);
  if (session_) m.skew = session_->ring().stats().skew_histogram;
  m.written_bytes_total = bytes_written_closed_;
  m.sets_lost_total = sets_lost_closed_;
  if (recorder_) {
    const record::RecorderStats rs = recorder_->stats();
    m.written_bytes_total += rs.bytes_written;
    m.sets_lost_total += rs.sets_lost_overflow + rs.sets_lost_write;
  }
  std::lock_guard<std::mutex> plock(preview_->mutex);
  if (preview_->live) m.latency = preview_->live->stats().latency;
  return m;
}

}  // namespace omnicap::daemon
