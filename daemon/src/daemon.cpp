// The capture daemon's core (daemon.h): the session, the recorder and its sink, the preview.

#include "omnicap/daemon/daemon.h"

#include <sys/resource.h>
#include <sys/statvfs.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <sstream>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "omnicap/calib/drift.h"
#include "omnicap/drivers/aravis/aravis_driver.h"
#include "omnicap/pipeline/capture_session.h"
#include "omnicap/pipeline/frame_ring.h"
#include "omnicap/pipeline/live_preview.h"
#include "omnicap/pipeline/omnistereo_renderer.h"
#include "omnicap/pipeline/preview_channel.h"
#include "omnicap/pipeline/rig_cameras.h"
#include "omnicap/record/recorder.h"
#include "omnicap/record/set_archive.h"

namespace omnicap::daemon {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;
using Clock = std::chrono::steady_clock;

// The ring's latest-only consumers (CaptureSettings::latest, in this order).
constexpr std::size_t kPreviewConsumer = 0;
constexpr std::size_t kSetsConsumer = 1;
constexpr std::size_t kDriftConsumer = 2;

double seconds_between(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

drivers::CameraConfig camera_config(const config::DaemonCameraSettings& s) {
  drivers::CameraConfig c;
  c.width = s.width;
  c.height = s.height;
  c.pixel_format =
      drivers::parse_pixel_format(s.pixel_format).value_or(drivers::PixelFormat::mono8);
  c.frame_rate_hz = s.fps;
  c.exposure_us = s.exposure_us > 0 ? s.exposure_us : std::min(10000.0, 0.5e6 / s.fps);
  c.gain_db = s.gain_db;
  c.trigger.mode = s.trigger == "software"   ? drivers::TriggerMode::software
                   : s.trigger == "hardware" ? drivers::TriggerMode::hardware
                                             : drivers::TriggerMode::free_running;
  c.trigger.line = s.trigger_line;
  return c;
}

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

std::string metric_line(const std::string& name, const std::string& labels, double value) {
  return fmt::format("{}{}{} {}\n", name, labels.empty() ? "" : "{",
                     labels.empty() ? "" : labels + "}",
                     std::isfinite(value) ? fmt::format("{}", value) : std::string("NaN"));
}

/// A Prometheus histogram family's samples: cumulative `le` buckets, `_sum`, `_count`.
std::string histogram_lines(const std::string& name,
                            const pipeline::BoundedHistogram::Snapshot& h) {
  std::string out;
  for (std::size_t b = 0; b < h.bounds_ns.size(); ++b) {
    out += metric_line(name + "_bucket",
                       fmt::format("le=\"{}\"", static_cast<double>(h.bounds_ns[b]) / 1e9),
                       static_cast<double>(h.cumulative[b]));
  }
  out += metric_line(name + "_bucket", "le=\"+Inf\"", static_cast<double>(h.count()));
  out += metric_line(name + "_sum", "", static_cast<double>(h.sum_ns) / 1e9);
  out += metric_line(name + "_count", "", static_cast<double>(h.count()));
  return out;
}

/// The standard process metrics (the names of Prometheus' client libraries), from /proc/self.
/// A value that cannot be read is left out.
std::string process_metrics() {
  std::string out;
  auto family = [&](const std::string& name, const std::string& type, const std::string& help,
                    double value) {
    out += "# HELP " + name + " " + help + "\n# TYPE " + name + " " + type + "\n";
    out += metric_line(name, "", value);
  };
  const double tick = static_cast<double>(::sysconf(_SC_CLK_TCK));
  const double page = static_cast<double>(::sysconf(_SC_PAGESIZE));
  std::ifstream stat_file("/proc/self/stat");
  std::string stat((std::istreambuf_iterator<char>(stat_file)), std::istreambuf_iterator<char>());
  // Fields after the command name, which is in parentheses and may hold spaces or ')'.
  const std::size_t close = stat.rfind(')');
  std::vector<std::string> f;
  if (close != std::string::npos) {
    std::istringstream rest(stat.substr(close + 1));
    for (std::string w; rest >> w;) f.push_back(w);
  }
  // f[0] is field 3 (state): field N of proc(5) is f[N - 3].
  if (f.size() > 21 && tick > 0) {
    family("process_cpu_seconds_total", "counter", "User and system CPU time spent in seconds.",
           (std::stod(f[11]) + std::stod(f[12])) / tick);
    family("process_virtual_memory_bytes", "gauge", "Virtual memory size in bytes.",
           std::stod(f[20]));
    family("process_resident_memory_bytes", "gauge", "Resident memory size in bytes.",
           std::stod(f[21]) * page);
    // Field 22 counts from boot on CLOCK_BOOTTIME; /proc/stat's btime is not read because the
    // unit's ProcSubset=pid hides it.
    timespec boot{}, real{};
    if (::clock_gettime(CLOCK_BOOTTIME, &boot) == 0 &&
        ::clock_gettime(CLOCK_REALTIME, &real) == 0) {
      const double age = static_cast<double>(boot.tv_sec) +
                         1e-9 * static_cast<double>(boot.tv_nsec) - std::stod(f[19]) / tick;
      family("process_start_time_seconds", "gauge",
             "Start time of the process since unix epoch in seconds.",
             static_cast<double>(real.tv_sec) + 1e-9 * static_cast<double>(real.tv_nsec) - age);
    }
  }
  std::error_code ec;
  std::size_t fds = 0;
  for (auto it = fs::directory_iterator("/proc/self/fd", ec); !ec && it != fs::directory_iterator();
       it.increment(ec)) {
    ++fds;
  }
  // The iterator's own descriptor is counted too: it is one of ours while we look.
  if (!ec) family("process_open_fds", "gauge", "Number of open file descriptors.", fds);
  struct rlimit lim {};
  if (::getrlimit(RLIMIT_NOFILE, &lim) == 0 && lim.rlim_cur != RLIM_INFINITY) {
    family("process_max_fds", "gauge", "Maximum number of open file descriptors.",
           static_cast<double>(lim.rlim_cur));
  }
  return out;
}

/// The JSON of a camera's loss counters: every way the ring and the driver count a frame lost.
json losses_json(const pipeline::CameraStats& cs) {
  json missing = json::object();
  for (std::size_t k = 0; k < pipeline::kMemberStatusCount; ++k) {
    const auto status = static_cast<pipeline::MemberStatus>(k);
    if (status == pipeline::MemberStatus::present || status == pipeline::MemberStatus::stopped ||
        status == pipeline::MemberStatus::not_started) {
      continue;
    }
    missing[std::string(pipeline::to_string(status))] = cs.missing_by_status[k];
  }
  json driver = json::object();
  for (std::size_t k = 0; k < cs.driver_lost_by_reason.size(); ++k) {
    std::string reason(drivers::to_string(static_cast<drivers::LossReason>(k)));
    std::replace(reason.begin(), reason.end(), ' ', '_');
    driver[reason] = cs.driver_lost_by_reason[k];
  }
  return {{"missing_in_sets", missing},
          {"driver_lost", driver},
          {"id_gaps", cs.id_gaps},
          {"overflow", cs.overflow},
          {"late", cs.late},
          {"rejected", cs.rejected},
          {"duplicates", cs.duplicates},
          {"pool_exhausted", cs.pool_exhausted},
          {"buffers", cs.buffers},
          {"buffers_high_water", cs.buffers_high_water},
          {"queue_capacity", cs.queue_capacity},
          {"queue_high_water", cs.queue_high_water}};
}

/// What camera `now` lost since `was`, each count with its cause; empty when nothing.
std::string loss_report(const pipeline::CameraStats& was, const pipeline::CameraStats& now,
                        double deadline_ms, double tolerance_ms) {
  std::vector<std::string> parts;
  const auto grew = [](std::uint64_t a, std::uint64_t b) { return b > a ? b - a : 0; };
  const auto missing = [&](pipeline::MemberStatus s) {
    const auto k = static_cast<std::size_t>(s);
    return grew(was.missing_by_status[k], now.missing_by_status[k]);
  };
  using S = pipeline::MemberStatus;
  if (const auto n = missing(S::timeout)) {
    parts.push_back(
        fmt::format("{} set(s) published without it after their {:.0f} ms deadline "
                    "(timeout: its frame had not come; a driver thread held back?)",
                    n, deadline_ms));
  }
  if (const auto n = missing(S::lost)) {
    parts.push_back(
        fmt::format("{} set(s) without it: its frame ids skipped them (lost before "
                    "the ring had them: in the camera, the link, or the driver)",
                    n));
  }
  if (const auto n = missing(S::overflow)) {
    parts.push_back(
        fmt::format("{} set(s) without it: dropped at the hand-off (its queue of {} to "
                    "the synchronizer was full)",
                    n, now.queue_capacity));
  }
  if (const auto n = missing(S::skipped)) {
    parts.push_back(fmt::format("{} set(s) without it: it made no frame for them (skipped)", n));
  }
  if (const auto n = missing(S::disconnected)) {
    parts.push_back(fmt::format("{} set(s) without it: disconnected", n));
  }
  if (const auto n = missing(S::rejected)) {
    parts.push_back(
        fmt::format("{} set(s) without it: its frame was off its slot by more than "
                    "{:.1f} ms (rejected)",
                    n, tolerance_ms));
  }
  for (std::size_t k = 0; k < now.driver_lost_by_reason.size(); ++k) {
    const auto n = grew(was.driver_lost_by_reason[k], now.driver_lost_by_reason[k]);
    if (n == 0) continue;
    const auto reason = static_cast<drivers::LossReason>(k);
    if (reason == drivers::LossReason::no_buffer) {
      parts.push_back(
          fmt::format("the driver dropped {} frame(s): no free buffer (all {} held by "
                      "consumers; high water {})",
                      n, now.buffers, now.buffers_high_water));
    } else {
      parts.push_back(
          fmt::format("the driver lost {} frame(s): {}", n, drivers::to_string(reason)));
    }
  }
  if (const auto n = grew(was.id_gaps, now.id_gaps)) {
    parts.push_back(fmt::format("{} frame id(s) missing", n));
  }
  if (const auto n = grew(was.overflow, now.overflow)) {
    parts.push_back(fmt::format("{} frame(s) dropped at the hand-off queue", n));
  }
  if (const auto n = grew(was.late, now.late)) {
    parts.push_back(fmt::format("{} frame(s) came after their set was published (late)", n));
  }
  if (const auto n = grew(was.rejected, now.rejected)) {
    parts.push_back(fmt::format("{} frame(s) rejected", n));
  }
  if (const auto n = grew(was.duplicates, now.duplicates)) {
    parts.push_back(fmt::format("{} duplicate frame(s) for one set", n));
  }
  std::string out;
  for (const std::string& p : parts) out += (out.empty() ? "" : "; ") + p;
  return out;
}

}  // namespace

bool valid_take_name(std::string_view name) {
  if (name.empty() || name.size() > 128) return false;
  return std::all_of(name.begin(), name.end(), [](char c) {
    return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_' ||
           c == '-';
  });
}

// ---- Preview ------------------------------------------------------------------------------------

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
  o.quality = pipeline::FlowPreset::preview;
  o.scale = p.settings.scale;
  o.ipd_m = p.settings.ipd_mm / 1000;
  o.threads = 1;  // the preview is best-effort: leave the cores to capture and recording
  o.rate_hz = p.settings.rate_hz;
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

json Daemon::drift_json() const {
  json j = {{"enabled", config_.drift.enabled},
            {"interval_s", config_.drift.interval_s},
            {"threshold_px", config_.drift.threshold_px},
            {"checks", 0},
            {"last_check_age_s", nullptr},
            {"sequence", nullptr},
            {"seconds", nullptr},
            {"pairs", json::array()},
            {"suspects", json::array()},
            {"warnings", json::array()},
            {"error", nullptr},
            {"summary", config_.drift.enabled ? "drift check: off while the cameras do not stream"
                                              : "drift check: off (drift.enabled: false)"}};
  if (!drift_) return j;
  const calib::DriftStatus st = drift_->status();
  const auto now_ns =
      std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch()).count();
  j["checks"] = st.checks;
  j["summary"] = calib::drift_summary(st, config_.drift.threshold_px, now_ns);
  if (st.checks == 0) return j;
  j["last_check_age_s"] = static_cast<double>(now_ns - st.checked_ns) / 1e9;
  j["sequence"] = st.sequence;
  j["seconds"] = st.last.seconds;
  for (const calib::PairDrift& p : st.last.pairs) {
    j["pairs"].push_back(
        {{"a", rig_.cameras[p.a].id},
         {"b", rig_.cameras[p.b].id},
         {"matches", p.matches},
         {"vertical_residual_px", p.checked ? json(p.vertical_residual_px) : json(nullptr)},
         {"exceeded", p.exceeded}});
  }
  for (const std::size_t c : st.last.suspects) j["suspects"].push_back(rig_.cameras[c].id);
  j["warnings"] = st.last.warnings;
  j["error"] = st.error.empty() ? json(nullptr) : json(st.error);
  return j;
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

Result<void> Daemon::set_preview_channel(std::string name) {
  // Checked now (the writer is made at start): a bad name is a start-up error, not a warning.
  auto probe = pipeline::PreviewChannelWriter::create(name);
  if (!probe) return tl::unexpected(probe.error());
  std::lock_guard<std::mutex> lock(preview_->mutex);
  preview_->channel_name = (*probe)->name();
  return {};
}

// ---- Lifecycle ----------------------------------------------------------------------------------

Daemon::Daemon(config::DaemonConfig config, config::Rig rig)
    : config_(std::move(config)), rig_(std::move(rig)), preview_(std::make_unique<Preview>()) {
  preview_->settings = config_.preview;
}

Daemon::~Daemon() {
  stop();
}

Result<std::unique_ptr<Daemon>> Daemon::create(config::DaemonConfig config) {
  if (auto ok = config::check_daemon_config(config); !ok) return tl::unexpected(ok.error());
  auto rig = config::load_rig_file(config.rig);
  if (!rig) return tl::unexpected(rig.error());
  const std::string where = config.source.empty() ? "" : config.source + ": ";
  for (std::size_t i = 0; i < config.cameras.features.size(); ++i) {
    const config::FeatureSetting& f = config.cameras.features[i];
    if (f.camera.empty()) continue;
    const bool known = std::any_of(rig->cameras.begin(), rig->cameras.end(),
                                   [&](const config::CameraSpec& c) { return c.id == f.camera; });
    if (!known) {
      return fail(fmt::format("{}cameras.features[{}].camera", where, i),
                  fmt::format("no camera '{}' in the rig {}", f.camera, config.rig.string()));
    }
  }
  return std::unique_ptr<Daemon>(new Daemon(std::move(config), std::move(*rig)));
}

Result<void> Daemon::transition(DaemonEvent event) {
  auto next = next_daemon_state(state_.load(), event);
  if (!next) return tl::unexpected(next.error());
  spdlog::info("state: {} -> {} ({})", to_string(state_.load()), to_string(*next),
               to_string(event));
  state_.store(*next);
  return {};
}

Result<void> Daemon::start() {
  pipeline::RigCameraOptions o;
  config::Rig rig = rig_;
  std::string label;
  {
    std::lock_guard<std::mutex> lock(control_);
    // A stop() that came before this start began (omnicapd starts on a thread of its own).
    if (cancel_start_.exchange(false)) return fail("start", "stopped before the start began");
    if (auto ok = transition(DaemonEvent::start); !ok) return ok;
    fault_.clear();
    o.simulate = config_.simulate;
    o.sim_path = config_.sim.string();
    o.scene_path = config_.scene.string();
    label = config_.rig.string();
    const json now = status_locked();
    std::lock_guard<std::mutex> slock(starting_status_mutex_);
    starting_status_ = now;
  }
  o.rendering = [](std::size_t done, std::size_t total) {
    if (done == 1 || done == total)
      spdlog::info("rendering the sim cameras' images: {}/{}", done, total);
  };
  o.cancelled = [this] { return cancel_start_.load(); };
  // Opening the cameras takes seconds (the sim renders its images first): it runs without the
  // control mutex, so that /status answers meanwhile, requests are refused (409: starting) and
  // stop() does not wait for it. Nothing here touches the members; the state says "starting".
  auto opened = pipeline::open_rig_cameras(rig, label, o);
  std::lock_guard<std::mutex> lock(control_);
  if (state_.load() != DaemonState::starting) {
    // stop() came meanwhile (the state is idle again): what was opened is closed here.
    cancel_start_.store(false);
    return fail("start", "stopped before the cameras had opened");
  }
  Result<void> started =
      opened ? open_and_start(std::move(*opened)) : Result<void>(tl::unexpected(opened.error()));
  if (!started) {
    stop_streaming();
    enter_fault(started.error().message());
    return started;
  }
  return transition(DaemonEvent::started);
}

Result<void> Daemon::open_and_start(pipeline::RigCameras opened) {
  drivers_ = std::make_unique<pipeline::RigCameras>(std::move(opened));

  pipeline::CaptureSettings s;
  s.camera = camera_config(config_.cameras);
  s.buffers = config_.cameras.buffers;
  pipeline::LosslessOptions lossless;
  lossless.name = "recorder";
  lossless.backlog = config_.recording.backlog;
  s.lossless = {lossless};
  // The preview's mailbox, latest_set()'s and the drift check's: each holds the newest set (the
  // same one, mostly), so the others cost the cameras' pools no more buffers than the first.
  s.latest = {pipeline::LatestOptions{"preview", true}, pipeline::LatestOptions{"sets", true},
              pipeline::LatestOptions{"drift", true}};
  auto session = pipeline::CaptureSession::create(std::move(drivers_->cameras), s);
  if (!session) return tl::unexpected(session.error());
  session_ = std::move(*session);
  if (auto ok = apply_features(config_.cameras.features); !ok) return ok;
  if (auto ok = session_->start(); !ok) return ok;
  if (s.camera.trigger.mode == drivers::TriggerMode::hardware && drivers_->sim) {
    auto line = drivers_->sim->trigger_line(s.camera.trigger.line);
    if (!line) return tl::unexpected(line.error());
    if (auto ok = (*line)->start(s.camera.frame_rate_hz); !ok) return ok;
  }
  const std::size_t n = rig_.cameras.size();
  last_ = Rates{Clock::now(), std::vector<std::uint64_t>(n, 0), 0, 0};
  sets_seen_ = 0;
  last_set_at_ = Clock::now();
  fps_.assign(n, 0);
  temperature_c_.assign(n, std::nullopt);
  losses_seen_ = pipeline::RingStats{};  // a new ring counts from 0
  losses_seen_at_ = Clock::now();
  start_sink();
  start_preview();
  start_drift();
  spdlog::info("streaming: {} cameras at {} fps", n, config_.cameras.fps);
  return {};
}

Result<void> Daemon::apply_features(const std::vector<config::FeatureSetting>& features) {
  for (std::size_t i = 0; i < features.size(); ++i) {
    const config::FeatureSetting& f = features[i];
    bool any = false;
    for (std::size_t c = 0; c < rig_.cameras.size(); ++c) {
      if (!f.camera.empty() && rig_.cameras[c].id != f.camera) continue;
      auto* cam = dynamic_cast<drivers::aravis::AravisCamera*>(session_->cameras()[c].get());
      if (cam == nullptr) {
        if (f.camera.empty()) continue;  // "every camera": every Aravis camera
        return fail(fmt::format("cameras.features[{}]", i),
                    fmt::format("camera '{}' is not an aravis camera: it has no GenICam features",
                                f.camera));
      }
      any = true;
      if (auto ok = cam->set_feature({f.name, f.value}); !ok) {
        return fail(fmt::format("cameras.features[{}]", i), ok.error().message());
      }
    }
    if (!any) {
      return fail(fmt::format("cameras.features[{}]", i),
                  "the rig has no aravis camera to set it on");
    }
  }
  return {};
}

void Daemon::start_sink() {
  sink_stop_.store(false);
  pipeline::LosslessConsumer& input = session_->ring().lossless(0);
  // Between takes the recorder's sets are let go at once, so they never back up to the cameras.
  sink_ = std::thread([this, &input] {
    while (!sink_stop_.load()) {
      auto d = input.pop_wait(std::chrono::milliseconds(20));
      if (!d && input.closed()) break;
    }
  });
}

void Daemon::stop_sink() {
  sink_stop_.store(true);
  if (sink_.joinable()) sink_.join();
}

void Daemon::stop_streaming() {
  stop_preview();  // before the session: it holds the session's preview consumer
  stop_drift();    // likewise its drift consumer
  if (session_ && drivers_ && drivers_->sim && config_.cameras.trigger == "hardware") {
    if (auto line = drivers_->sim->trigger_line(config_.cameras.trigger_line)) (*line)->stop();
  }
  // The ring drains to its lossless consumer when it stops: keep the sink taking until then.
  if (session_) session_->stop();
  stop_sink();
  grabbed_.reset();
  session_.reset();
  drivers_.reset();
}

std::optional<json> Daemon::finish_take() {
  if (!recorder_) return std::nullopt;
  recorder_->request_stop();  // the take ends here; the ring streams on
  auto finished = recorder_->finish();
  const double seconds = seconds_between(take_started_, Clock::now());
  json j = {{"take", take_name_}, {"path", take_path_}, {"seconds", seconds}};
  if (finished) {
    const record::RecorderStats& s = *finished;
    bytes_written_closed_ += s.bytes_written;
    sets_lost_closed_ += s.sets_lost_overflow + s.sets_lost_write;
    j.update({{"sets_written", s.sets_written},
              {"frames_written", s.frames_written},
              {"bytes_written", s.bytes_written},
              {"segments", s.segments},
              {"mb_per_s", seconds > 0 ? static_cast<double>(s.bytes_written) / 1e6 / seconds : 0},
              {"sets_lost", s.sets_lost_overflow + s.sets_lost_write},
              {"failed", s.failed},
              {"error", s.error}});
  } else {
    j.update({{"failed", true}, {"error", finished.error().message()}});
  }
  spdlog::info("take '{}' closed: {}", take_name_, j.dump());
  recorder_.reset();
  take_name_.clear();
  take_path_.clear();
  last_take_ = j;
  if (session_) start_sink();
  return j;
}

void Daemon::enter_fault(const std::string& why) {
  spdlog::error("fault: {}", why);
  fault_ = why;
  finish_take();
  stop_streaming();
  (void)transition(DaemonEvent::fault);
}

std::optional<json> Daemon::stop() {
  // A start() opening the cameras gives up at the next camera; one about to begin, at once.
  const DaemonState before = state_.load();
  if (before == DaemonState::idle || before == DaemonState::starting) cancel_start_.store(true);
  std::lock_guard<std::mutex> lock(control_);
  const DaemonState s = state_.load();
  if (s == DaemonState::idle) return std::nullopt;
  if (s != DaemonState::starting) cancel_start_.store(false);  // no start under way to cancel
  if (auto ok = transition(DaemonEvent::stop); !ok) return std::nullopt;
  std::optional<json> take = finish_take();
  stop_streaming();
  (void)transition(DaemonEvent::stopped);
  return take;
}

// ---- Requests -----------------------------------------------------------------------------------

ApiResult<json> Daemon::start_recording(const std::string& name) {
  if (!valid_take_name(name)) {
    return tl::unexpected(ApiError{
        400, fmt::format("take name '{}': use 1 to 128 letters, digits, '_' or '-' (it names a "
                         "folder in the recording directory)",
                         name.substr(0, 200))});
  }
  std::lock_guard<std::mutex> lock(control_);
  if (auto next = next_daemon_state(state_.load(), DaemonEvent::record); !next) {
    std::string why = next.error().reason;
    if (recorder_) why += fmt::format(" (take '{}')", take_name_);
    return tl::unexpected(ApiError{409, why});
  }
  const fs::path dir = config_.recording.dir / name;
  std::error_code ec;
  if (fs::exists(dir, ec)) {
    return tl::unexpected(
        ApiError{409, fmt::format("take '{}' exists already ({}): a take is never overwritten",
                                  name, dir.string())});
  }
  fs::create_directories(config_.recording.dir, ec);
  if (ec) {
    return tl::unexpected(ApiError{500, fmt::format("recording directory {}: {}",
                                                    config_.recording.dir.string(), ec.message())});
  }
  record::RecorderOptions o;
  o.take_dir = dir;
  o.shards = config_.recording.shards;
  for (const auto& c : rig_.cameras) o.camera_ids.push_back(c.id);
  o.chunk_ns = static_cast<std::int64_t>(config_.recording.chunk_ms * 1e6);
  o.split_bytes = static_cast<std::uint64_t>(config_.recording.split_mb * 1e6);
  o.split_ns = static_cast<std::int64_t>(config_.recording.split_seconds * 1e9);
  // Checked when the config was read (recording.compression); none if it is not a name.
  o.compression =
      record::parse_compression(config_.recording.compression).value_or(record::Compression::none);
  o.geometry = record::rig_geometry(rig_);
  o.library = "omnicapd";
  o.metadata.push_back(
      {"omnicap.rig", {{"file", config_.rig.string()}, {"yaml", config::rig_to_yaml(rig_)}}});
  const auto& k = config_.cameras;
  o.metadata.push_back({"omnicap.config",
                        {{"json", json{{"fps", k.fps},
                                       {"pixel_format", k.pixel_format},
                                       {"exposure_us", k.exposure_us},
                                       {"gain_db", k.gain_db},
                                       {"trigger", k.trigger},
                                       {"width", k.width},
                                       {"height", k.height},
                                       {"buffers", k.buffers},
                                       {"chunk_ms", config_.recording.chunk_ms},
                                       {"compression", config_.recording.compression},
                                       {"config", config_.source}}
                                      .dump()}}});
  o.metadata.push_back({"omnicap.software", {{"tool", "omnicapd"}}});
  stop_sink();
  auto recorder = record::Recorder::create(session_->ring().lossless(0), o);
  if (!recorder) {
    start_sink();
    return tl::unexpected(ApiError{500, recorder.error().message()});
  }
  recorder_ = std::move(*recorder);
  recorder_->start();
  take_name_ = name;
  take_path_ = fs::absolute(dir).string();
  take_started_ = Clock::now();
  (void)transition(DaemonEvent::record);
  spdlog::info("recording take '{}' into {}", name, take_path_);
  return json{{"take", name}, {"path", take_path_}, {"state", "recording"}};
}

ApiResult<json> Daemon::stop_recording() {
  // A take stopped before its first set reached the recorder would be left with no segment: the
  // stop waits for that set (a few frame intervals; the control mutex is let go meanwhile).
  const auto wait = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(
      std::min(5.0, 0.5 + 3.0 / std::max(config_.cameras.fps, 0.01))));
  const auto until = Clock::now() + wait;
  for (;;) {
    {
      std::lock_guard<std::mutex> lock(control_);
      if (auto next = next_daemon_state(state_.load(), DaemonEvent::record_stop); !next) {
        return tl::unexpected(ApiError{409, next.error().reason});
      }
      if (!recorder_ || recorder_->stats().sets_written > 0 || Clock::now() >= until) break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  std::lock_guard<std::mutex> lock(control_);
  if (auto next = next_daemon_state(state_.load(), DaemonEvent::record_stop); !next) {
    return tl::unexpected(ApiError{409, next.error().reason});
  }
  const std::string path = take_path_;
  std::optional<json> take = finish_take();
  (void)transition(DaemonEvent::record_stop);
  if (take && take->value("sets_written", std::uint64_t{0}) == 0) {
    // Nothing was written: the take is not left behind as an empty folder that looks like one.
    std::error_code ec;
    const bool removed = fs::is_empty(path, ec) && fs::remove(path, ec);
    (*take)["failed"] = true;
    (*take)["error"] = fmt::format(
        "no set reached the recorder within {:.1f} s of the stop: the take holds nothing{}",
        std::chrono::duration<double>(wait).count(), removed ? " and its folder was removed" : "");
    last_take_ = *take;
  }
  return take.value_or(json::object());
}

ApiResult<json> Daemon::set_feature(const std::string& id, const std::string& name,
                                    const std::string& value) {
  std::lock_guard<std::mutex> lock(control_);
  std::size_t index = rig_.cameras.size();
  for (std::size_t i = 0; i < rig_.cameras.size(); ++i) {
    if (rig_.cameras[i].id == id) index = i;
  }
  if (index == rig_.cameras.size()) {
    return tl::unexpected(
        ApiError{404, fmt::format("no camera '{}' in the rig", id.substr(0, 200))});
  }
  const DaemonState s = state_.load();
  if ((s != DaemonState::streaming && s != DaemonState::recording) || !session_) {
    return tl::unexpected(
        ApiError{409, fmt::format("cannot set a feature: the daemon is {}; the cameras must stream",
                                  to_string(s))});
  }
  auto* cam = dynamic_cast<drivers::aravis::AravisCamera*>(session_->cameras()[index].get());
  if (cam == nullptr) {
    return tl::unexpected(ApiError{
        422, fmt::format("camera '{}' is a {} camera: it has no GenICam features (only aravis "
                         "cameras do)",
                         id, session_->cameras()[index]->info().driver)});
  }
  if (auto ok = cam->set_feature({name, value}); !ok) {
    return tl::unexpected(ApiError{422, ok.error().message()});
  }
  auto now = cam->feature(name);
  spdlog::info("camera {}: feature {} set to '{}'", id, name, value);
  return json{{"camera", id}, {"name", name}, {"value", now ? *now : value}};
}

Daemon::Reload Daemon::reload(const config::DaemonConfig& next) {
  std::lock_guard<std::mutex> lock(control_);
  Reload r;
  auto restart = [&](bool changed, const std::string& what) {
    if (changed) r.needs_restart.push_back(what);
  };
  restart(next.rig != config_.rig,
          "rig (" + config_.rig.string() + " -> " + next.rig.string() + ")");
  restart(next.sim != config_.sim, "sim");
  restart(next.scene != config_.scene, "scene");
  restart(next.simulate != config_.simulate, "simulate");
  config::DaemonCameraSettings a = next.cameras;
  config::DaemonCameraSettings b = config_.cameras;
  a.features.clear();
  b.features.clear();
  restart(a != b, "cameras (frame rate, format, exposure, gain, trigger, size, buffers)");
  restart(next.recording.backlog != config_.recording.backlog, "recording.backlog");
  restart(next.api.address != config_.api.address,
          "api.address (" + config_.api.address.text() + " -> " + next.api.address.text() + ")");
  restart(next.api.allow_remote != config_.api.allow_remote, "api.allow_remote");
  restart(next.api.max_body_bytes != config_.api.max_body_bytes, "api.max_body_bytes");

  const DaemonState s = state_.load();
  if (!next.cameras.features.empty() && session_ &&
      (s == DaemonState::streaming || s == DaemonState::recording)) {
    if (auto ok = apply_features(next.cameras.features); ok) {
      r.applied.push_back(fmt::format("cameras.features ({} set)", next.cameras.features.size()));
    } else {
      r.errors.push_back(ok.error().message());
    }
  }
  config_.cameras.features = next.cameras.features;
  if (next.preview != config_.preview) {
    config_.preview = next.preview;
    // A new LivePreview for the new settings (its renderer set up here, under the control
    // mutex: /status waits for it; for the sim16 rig at 0.25 that is well under a second).
    stop_preview();
    {
      std::lock_guard<std::mutex> plock(preview_->mutex);
      preview_->settings = next.preview;
    }
    if (s == DaemonState::streaming || s == DaemonState::recording) start_preview();
    r.applied.push_back(fmt::format("preview (enabled {}, scale {}, rate {} Hz)",
                                    next.preview.enabled, next.preview.scale,
                                    next.preview.rate_hz));
  }
  if (next.drift != config_.drift) {
    stop_drift();
    config_.drift = next.drift;
    if (s == DaemonState::streaming || s == DaemonState::recording) start_drift();
    r.applied.push_back(fmt::format("drift (enabled {}, every {} s, threshold {} px)",
                                    next.drift.enabled, next.drift.interval_s,
                                    next.drift.threshold_px));
  }
  // Everything of recording but the backlog (the ring's, made at start) applies to the next take.
  config::DaemonRecording recording = next.recording;
  recording.backlog = config_.recording.backlog;
  if (recording != config_.recording) {
    config_.recording = recording;
    r.applied.push_back("recording (dir " + next.recording.dir.string() + ", for the next take)");
  }
  if (next.api.token != config_.api.token) {
    config_.api.token = next.api.token;
    r.applied.push_back("api.token");
  }
  if (next.api.loopback_without_token != config_.api.loopback_without_token) {
    config_.api.loopback_without_token = next.api.loopback_without_token;
    r.applied.push_back(
        fmt::format("api.loopback_without_token ({})", next.api.loopback_without_token));
  }
  return r;
}

config::DaemonConfig Daemon::config() const {
  std::lock_guard<std::mutex> lock(control_);
  return config_;
}

bool Daemon::poll() {
  std::lock_guard<std::mutex> lock(control_);
  const DaemonState s = state_.load();
  if (s != DaemonState::streaming && s != DaemonState::recording) return s != DaemonState::fault;
  if (!session_) return false;
  const auto now = Clock::now();
  const pipeline::RingStats st = session_->ring().stats();
  const double dt = seconds_between(last_.at, now);
  const std::uint64_t sets = st.sets_complete + st.sets_incomplete;
  if (dt >= 0.5) {
    for (std::size_t i = 0; i < st.cameras.size() && i < fps_.size(); ++i) {
      fps_[i] = static_cast<double>(st.cameras[i].frames - last_.frames[i]) / dt;
      last_.frames[i] = st.cameras[i].frames;
    }
    sets_per_s_ = static_cast<double>(sets - last_.sets) / dt;
    const std::uint64_t bytes = recorder_ ? recorder_->stats().bytes_written : 0;
    write_mb_per_s_ =
        recorder_ && bytes >= last_.bytes ? static_cast<double>(bytes - last_.bytes) / 1e6 / dt : 0;
    last_ = Rates{now, last_.frames, sets, bytes};
  }
  if (sets > sets_seen_) {
    sets_seen_ = sets;
    last_set_at_ = now;
  }
  log_losses(st, now);
  log_drift();
  // No set for 5 s while streaming: the ring is stuck; the watchdog is starved.
  const bool progressing = seconds_between(last_set_at_, now) < 5;
  // Temperatures: Aravis cameras that have DeviceTemperature, every 5 s (a GenICam read each).
  if (seconds_between(last_temperature_, now) >= 5) {
    last_temperature_ = now;
    for (std::size_t i = 0; i < session_->cameras().size(); ++i) {
      auto* cam = dynamic_cast<drivers::aravis::AravisCamera*>(session_->cameras()[i].get());
      if (cam == nullptr) continue;
      auto t = cam->feature("DeviceTemperature");
      if (t) {
        try {
          temperature_c_[i] = std::stod(*t);
        } catch (const std::exception&) {
          temperature_c_[i] = std::nullopt;
        }
      }
    }
  }
  if (recorder_) {
    const record::RecorderStats rs = recorder_->stats();
    if (rs.failed) {
      enter_fault("recorder: writing stopped: " + rs.error);
      return false;
    }
  }
  return progressing;
}

void Daemon::log_losses(const pipeline::RingStats& now, Clock::time_point at) {
  const pipeline::RingStats& was = losses_seen_;
  const pipeline::FrameRingConfig& rc = session_->ring().config();
  const double dt = seconds_between(losses_seen_at_, at);
  const double uptime = seconds_between(created_, at);
  for (std::size_t i = 0; i < now.cameras.size(); ++i) {
    const pipeline::CameraStats none{};
    const pipeline::CameraStats& before = i < was.cameras.size() ? was.cameras[i] : none;
    const std::string report =
        loss_report(before, now.cameras[i], static_cast<double>(rc.deadline_ns) / 1e6,
                    static_cast<double>(rc.tolerance_ns) / 1e6);
    if (!report.empty()) {
      spdlog::warn("{}: frames lost in the {:.1f} s to uptime {:.1f} s: {}", now.cameras[i].id, dt,
                   uptime, report);
    }
  }
  const auto grew = [](std::uint64_t a, std::uint64_t b) { return b > a ? b - a : 0; };
  if (const auto n = grew(was.sets_forced, now.sets_forced)) {
    spdlog::warn(
        "ring: {} set(s) published early in the {:.1f} s to uptime {:.1f} s: a frame came "
        "beyond the window of {} open sets",
        n, dt, uptime, now.window);
  }
  if (const auto n = grew(was.set_pool_exhausted, now.set_pool_exhausted)) {
    spdlog::warn("ring: no free set {} time(s) in the {:.1f} s to uptime {:.1f} s ({} slots)", n,
                 dt, uptime, now.set_slots);
  }
  losses_seen_ = now;
  losses_seen_at_ = at;
}

// ---- Reports ------------------------------------------------------------------------------------

json Daemon::take_json() const {
  if (!recorder_) return nullptr;
  const record::RecorderStats s = recorder_->stats();
  const double seconds = seconds_between(take_started_, Clock::now());
  return {{"name", take_name_},
          {"path", take_path_},
          {"seconds", seconds},
          {"sets_written", s.sets_written},
          {"frames_written", s.frames_written},
          {"bytes_written", s.bytes_written},
          {"segments", s.segments},
          {"sets_lost", s.sets_lost_overflow + s.sets_lost_write},
          {"failed", s.failed},
          {"error", s.error}};
}

json Daemon::status() const {
  std::unique_lock<std::mutex> lock(control_, std::try_to_lock);
  if (!lock.owns_lock()) {
    // The end of a start holds the control mutex for a second or so (the ring, the cameras, the
    // preview's renderer): the status of its beginning is answered meanwhile, not waited for.
    if (state_.load() == DaemonState::starting) {
      std::lock_guard<std::mutex> slock(starting_status_mutex_);
      if (!starting_status_.is_null()) {
        json j = starting_status_;
        j["uptime_s"] = seconds_between(created_, Clock::now());
        return j;
      }
    }
    lock.lock();
  }
  return status_locked();
}

json Daemon::status_locked() const {
  const DaemonState s = state_.load();
  json j;
  j["state"] = std::string(to_string(s));
  j["fault"] = fault_.empty() ? json(nullptr) : json(fault_);
  j["uptime_s"] = seconds_between(created_, Clock::now());
  j["rig"] = {
      {"name", rig_.name}, {"file", config_.rig.string()}, {"cameras", rig_.cameras.size()}};
  j["config"] = config_.source.empty() ? json(nullptr) : json(config_.source);
  json cams = json::array();
  pipeline::RingStats st;
  if (session_) st = session_->ring().stats();
  for (std::size_t i = 0; i < rig_.cameras.size(); ++i) {
    json c = {{"id", rig_.cameras[i].id}};
    if (session_ && i < st.cameras.size()) {
      const auto& cam = *session_->cameras()[i];
      const pipeline::CameraStats& cs = st.cameras[i];
      c["driver"] = cam.info().driver;
      c["state"] = std::string(drivers::to_string(cam.state()));
      c["fps"] = i < fps_.size() ? fps_[i] : 0.0;
      c["frames"] = cs.frames;
      c["drops"] = cs.id_gaps + cs.overflow + cs.driver_lost;
      c["missing_in_sets"] = cs.missing_in_sets;
      c["losses"] = losses_json(cs);
      c["connected"] = cs.connected;
      c["exposure_us"] =
          i < session_->configs().size() ? json(session_->configs()[i].exposure_us) : json(nullptr);
      c["temperature_c"] =
          i < temperature_c_.size() && temperature_c_[i] ? json(*temperature_c_[i]) : json(nullptr);
    } else {
      c["driver"] = std::string(config::to_string(rig_.cameras[i].source.driver));
      c["state"] = "closed";
      c["fps"] = 0.0;
      c["frames"] = 0;
      c["drops"] = 0;
      c["temperature_c"] = nullptr;
    }
    cams.push_back(std::move(c));
  }
  j["cameras"] = std::move(cams);
  j["sets"] = {{"count", st.sets_complete + st.sets_incomplete},
               {"complete", st.sets_complete},
               {"incomplete", st.sets_incomplete},
               {"per_s", session_ ? sets_per_s_ : 0.0},
               {"skew_p50_ms", static_cast<double>(st.skew_p50_ns) / 1e6},
               {"skew_p99_ms", static_cast<double>(st.skew_p99_ns) / 1e6},
               {"skew_max_ms", static_cast<double>(st.skew_max_ns) / 1e6},
               {"tolerance_ms",
                session_ ? json(static_cast<double>(session_->ring().config().tolerance_ns) / 1e6)
                         : json(nullptr)}};
  std::uint64_t lost_for_recorder = 0;
  for (const auto& c : st.consumers) {
    if (c.lossless) lost_for_recorder += c.overflow_sets;
  }
  j["recorder"] = {{"take", take_json()},
                   {"dir", config_.recording.dir.string()},
                   {"mb_per_s", recorder_ ? write_mb_per_s_ : 0.0},
                   {"free_bytes", free_bytes(config_.recording.dir)},
                   {"sets_dropped_by_ring", lost_for_recorder},
                   {"last_take", last_take_.is_null() ? json(nullptr) : last_take_}};
  std::uint64_t preview_skipped = 0;
  for (const auto& c : st.consumers) {
    if (!c.lossless && c.name == "preview") preview_skipped += c.skipped + c.incomplete_skipped;
  }
  {
    std::lock_guard<std::mutex> plock(preview_->mutex);
    Preview& p = *preview_;
    const pipeline::LivePreviewStats ls = p.live ? p.live->stats() : pipeline::LivePreviewStats{};
    std::string error = p.error.empty() ? ls.last_error : p.error;
    json shm = nullptr;
    std::uint64_t published = 0;
    {
      std::lock_guard<std::mutex> clock(p.channel_mutex);
      if (p.channel) {
        shm = p.channel->name();
        published = p.channel->published();
      }
      if (error.empty()) error = p.channel_error;
    }
    j["preview"] = {{"enabled", p.settings.enabled},
                    {"scale", p.settings.scale},
                    {"rate_hz", p.settings.rate_hz},
                    {"ipd_mm", p.settings.ipd_mm},
                    {"renders", p.renders_before + ls.rendered},
                    {"sequence", ls.sequence},
                    {"width", ls.eye.width},
                    {"height", 2 * ls.eye.height},
                    {"render_ms", ls.render_ms_mean},
                    {"sets_skipped", preview_skipped},
                    {"eye_angle_deg", p.live ? json(p.eye_angle_deg) : json(nullptr)},
                    {"min_visible_depth_m", p.live ? json(p.min_visible_depth_m) : json(nullptr)},
                    {"shm", shm},
                    {"frames_published", published},
                    {"error", error.empty() ? json(nullptr) : json(error)}};
    j["pipeline"] = {{"latency_ms", ls.rendered > 0 ? json(ls.latency_ms_mean) : json(nullptr)}};
  }
  j["drift"] = drift_json();
  return j;
}

std::string Daemon::metrics() const {
  // Prometheus text exposition format 0.0.4:
  // https://prometheus.io/docs/instrumenting/exposition_formats/#text-based-format
  // Counters for what only grows (a restart of the cameras or the daemon resets them, which
  // rate() allows for); rates are left to rate(); skew and latency as histograms.
  const json s = status();
  pipeline::BoundedHistogram::Snapshot skew =
      pipeline::BoundedHistogram(
          std::vector<std::int64_t>(pipeline::kSkewBoundsNs.begin(), pipeline::kSkewBoundsNs.end()))
          .snapshot();
  pipeline::BoundedHistogram::Snapshot latency =
      pipeline::BoundedHistogram(std::vector<std::int64_t>(pipeline::kLatencyBoundsNs.begin(),
                                                           pipeline::kLatencyBoundsNs.end()))
          .snapshot();
  std::uint64_t bytes_total = 0;
  std::uint64_t sets_lost_total = 0;
  {
    std::lock_guard<std::mutex> lock(control_);
    if (session_) skew = session_->ring().stats().skew_histogram;
    bytes_total = bytes_written_closed_;
    sets_lost_total = sets_lost_closed_;
    if (recorder_) {
      const record::RecorderStats rs = recorder_->stats();
      bytes_total += rs.bytes_written;
      sets_lost_total += rs.sets_lost_overflow + rs.sets_lost_write;
    }
    std::lock_guard<std::mutex> plock(preview_->mutex);
    if (preview_->live) latency = preview_->live->stats().latency;
  }
  std::string out;
  auto family = [&](const std::string& name, const std::string& type, const std::string& help) {
    out += "# HELP " + name + " " + help + "\n# TYPE " + name + " " + type + "\n";
  };
  auto camera_label = [](const json& c) {
    return fmt::format("camera=\"{}\"", c["id"].get<std::string>());
  };
  family("omnicap_build_info", "gauge", "Always 1; the version of omnicapd in a label.");
  out += metric_line("omnicap_build_info", fmt::format("version=\"{}\"", OMNICAP_VERSION), 1);
  family("omnicap_daemon_state", "gauge", "1 for the daemon's current lifecycle state.");
  for (DaemonState st : kAllDaemonStates) {
    out += metric_line("omnicap_daemon_state", fmt::format("state=\"{}\"", to_string(st)),
                       s["state"] == to_string(st) ? 1 : 0);
  }
  family("omnicap_camera_frames_total", "counter", "Frames that reached the frame ring.");
  for (const auto& c : s["cameras"]) {
    out += metric_line("omnicap_camera_frames_total", camera_label(c), c["frames"].get<double>());
  }
  family("omnicap_camera_drops_total", "counter",
         "Frames lost: frame-id gaps, hand-off overflow, driver losses.");
  for (const auto& c : s["cameras"]) {
    out += metric_line("omnicap_camera_drops_total", camera_label(c), c["drops"].get<double>());
  }
  family("omnicap_camera_missing_in_sets_total", "counter",
         "Published synchronized sets without this camera's frame.");
  for (const auto& c : s["cameras"]) {
    out += metric_line("omnicap_camera_missing_in_sets_total", camera_label(c),
                       c.value("missing_in_sets", 0.0));  // absent while not streaming
  }
  // Only the cameras whose driver reports a temperature (Aravis' DeviceTemperature).
  family("omnicap_camera_temperature_celsius", "gauge",
         "Device temperature, where the camera reports one.");
  for (const auto& c : s["cameras"]) {
    if (!c["temperature_c"].is_number()) continue;
    out += metric_line("omnicap_camera_temperature_celsius", camera_label(c),
                       c["temperature_c"].get<double>());
  }
  family("omnicap_sets_total", "counter", "Synchronized sets published by the ring.");
  out +=
      metric_line("omnicap_sets_total", "status=\"complete\"", s["sets"]["complete"].get<double>());
  out += metric_line("omnicap_sets_total", "status=\"incomplete\"",
                     s["sets"]["incomplete"].get<double>());
  family("omnicap_set_skew_seconds", "histogram",
         "Skew of the sets of two or more cameras (largest minus smallest frame time).");
  out += histogram_lines("omnicap_set_skew_seconds", skew);
  const json& take = s["recorder"]["take"];
  family("omnicap_recorder_recording", "gauge", "1 while a take is being recorded.");
  out += metric_line("omnicap_recorder_recording", "", take.is_null() ? 0 : 1);
  family("omnicap_recorder_bytes_written", "gauge", "Bytes written into the current take.");
  out += metric_line("omnicap_recorder_bytes_written", "",
                     take.is_null() ? 0 : take["bytes_written"].get<double>());
  family("omnicap_recorder_written_bytes_total", "counter",
         "Bytes written into takes since omnicapd started.");
  out += metric_line("omnicap_recorder_written_bytes_total", "", static_cast<double>(bytes_total));
  family("omnicap_recorder_sets_lost", "gauge", "Sets of the current take that were not written.");
  out += metric_line("omnicap_recorder_sets_lost", "",
                     take.is_null() ? 0 : take["sets_lost"].get<double>());
  family("omnicap_recorder_sets_lost_total", "counter",
         "Sets of any take that were not written, since omnicapd started.");
  out += metric_line("omnicap_recorder_sets_lost_total", "", static_cast<double>(sets_lost_total));
  family("omnicap_recorder_free_bytes", "gauge", "Free space in the recording directory.");
  out += metric_line("omnicap_recorder_free_bytes", "", s["recorder"]["free_bytes"].get<double>());
  family("omnicap_preview_renders_total", "counter", "Preview panoramas rendered.");
  out += metric_line("omnicap_preview_renders_total", "", s["preview"]["renders"].get<double>());
  family("omnicap_pipeline_latency_seconds", "histogram",
         "From a set's exposure to its preview panorama.");
  out += histogram_lines("omnicap_pipeline_latency_seconds", latency);
  const json& drift = s["drift"];
  family("omnicap_drift_checks_total", "counter",
         "Drift checks of the rig in use since the cameras started streaming.");
  out += metric_line("omnicap_drift_checks_total", "", drift["checks"].get<double>());
  family("omnicap_drift_vertical_residual_pixels", "gauge",
         "Vertical residual of a ring pair's matches under the rig in use (last check).");
  for (const auto& p : drift["pairs"]) {
    if (p["vertical_residual_px"].is_null()) continue;
    out += metric_line(
        "omnicap_drift_vertical_residual_pixels",
        fmt::format("a=\"{}\",b=\"{}\"", p["a"].get<std::string>(), p["b"].get<std::string>()),
        p["vertical_residual_px"].get<double>());
  }
  family("omnicap_drift_camera_moved", "gauge",
         "1 for a camera the last drift check found moved against the rig in use.");
  for (const auto& c : s["cameras"]) {
    const std::string id = c["id"].get<std::string>();
    const bool moved = std::find(drift["suspects"].begin(), drift["suspects"].end(), id) !=
                       drift["suspects"].end();
    out +=
        metric_line("omnicap_drift_camera_moved", fmt::format("camera=\"{}\"", id), moved ? 1 : 0);
  }
  out += process_metrics();
  return out;
}

ApiResult<std::vector<unsigned char>> Daemon::snapshot(const std::string& format) const {
  pipeline::PreviewFrame frame;
  {
    std::lock_guard<std::mutex> plock(preview_->mutex);
    if (!preview_->settings.enabled) {
      return tl::unexpected(ApiError{409, "the preview is off (preview.enabled: false)"});
    }
    if (!preview_->live || !preview_->live->latest(frame)) {
      return tl::unexpected(ApiError{
          503, preview_->error.empty()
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
    return tl::unexpected(ApiError{500, "cannot encode the panorama as " + format});
  }
  return bytes;
}

// ---- Sets at full resolution (GET /sets/latest.tar) ---------------------------------------------

// A complete set copied out of the ring, and its archive once a client asked for it.
struct Daemon::GrabbedSet {
  std::uint64_t sequence = 0;
  record::SetArchive archive;  // its frames are dropped once encoded
  std::once_flag encoded;
  std::string tar;
  std::string error;  // the encoding failed
};

ApiResult<std::shared_ptr<Daemon::GrabbedSet>> Daemon::grab(
    const pipeline::RigFrameSet& set) const {
  auto g = std::make_shared<GrabbedSet>();
  g->sequence = set.sequence();
  g->archive.rig = rig_.name;
  g->archive.sequence = set.sequence();
  g->archive.time_ns = set.time_ns();
  g->archive.skew_ns = set.skew_ns();
  g->archive.unix_time_s = std::chrono::duration_cast<std::chrono::seconds>(
                               std::chrono::system_clock::now().time_since_epoch())
                               .count();
  for (std::size_t i = 0; i < set.camera_count(); ++i) {
    const pipeline::SetMember& m = set[i];
    const std::string id = i < rig_.cameras.size() ? rig_.cameras[i].id : std::to_string(i);
    if (m.status != pipeline::MemberStatus::present || !m.frame) {
      return tl::unexpected(ApiError{500, fmt::format("set {}: no frame of {}", g->sequence, id)});
    }
    const drivers::FrameInfo& info = m.frame.info();
    const std::size_t row =
        static_cast<std::size_t>(info.width) * drivers::bytes_per_pixel(info.pixel_format);
    const std::size_t stride = static_cast<std::size_t>(info.stride);
    if (info.width <= 0 || info.height <= 0 || stride < row ||
        m.frame.data().size() < stride * static_cast<std::size_t>(info.height - 1) + row) {
      return tl::unexpected(ApiError{
          500, fmt::format("set {}: {}'s frame ({}x{}, stride {}) has {} bytes", g->sequence, id,
                           info.width, info.height, info.stride, m.frame.data().size())});
    }
    int type = CV_8UC1;
    if (info.pixel_format == drivers::PixelFormat::mono16) type = CV_16UC1;
    if (info.pixel_format == drivers::PixelFormat::rgb8) type = CV_8UC3;
    // The ring's frames are immutable: the view is only read (const_cast for cv::Mat).
    const cv::Mat view(info.height, info.width, type,
                       const_cast<std::byte*>(m.frame.data().data()),  // NOLINT
                       stride);
    record::SetArchiveFrame f;
    f.camera = id;
    f.pixel_format = info.pixel_format;
    if (info.pixel_format == drivers::PixelFormat::rgb8) {
      cv::cvtColor(view, f.image, cv::COLOR_RGB2BGR);  // OpenCV's order; the PNG holds RGB
    } else {
      view.copyTo(f.image);
    }
    f.frame_id = info.frame_id;
    f.trigger_sequence = info.trigger_sequence;
    f.device_timestamp_ns = info.device_timestamp_ns;
    f.host_timestamp_ns = info.host_timestamp_ns;
    f.rig_time_ns = m.rig_time_ns;
    g->archive.frames.push_back(std::move(f));
  }
  return g;
}

std::string Daemon::why_no_complete_set() const {
  const pipeline::RingStats st = session_->ring().stats();
  const std::uint64_t published = st.sets_complete + st.sets_incomplete + st.sets_cut_at_start;
  if (published == 0) {
    return "the cameras stream, but the ring has published no set yet (try again in a second)";
  }
  std::vector<std::string> missing;
  for (const pipeline::CameraStats& c : st.cameras) {
    if (c.missing_in_sets == 0) continue;  // the take's edges (not started yet) are no loss
    const auto most = std::max_element(c.missing_by_status.begin(), c.missing_by_status.end()) -
                      c.missing_by_status.begin();
    missing.push_back(fmt::format("{} ({} sets, mostly {})", c.id, c.missing_in_sets,
                                  pipeline::to_string(static_cast<pipeline::MemberStatus>(most))));
  }
  if (missing.empty()) {
    return fmt::format(
        "none of the {} sets published is complete: the cameras were still "
        "starting (try again in a second)",
        published);
  }
  std::string cams;
  for (std::size_t i = 0; i < missing.size() && i < 8; ++i) {
    cams += (i == 0 ? "" : ", ") + missing[i];
  }
  if (missing.size() > 8) cams += fmt::format(" and {} more", missing.size() - 8);
  return fmt::format("none of the {} sets published is complete; missing: {}", published, cams);
}

ApiResult<Daemon::SetArchiveReply> Daemon::latest_set(std::optional<std::uint64_t> after,
                                                      std::chrono::milliseconds wait) {
  const auto until = Clock::now() + wait;
  for (;;) {
    const bool last = Clock::now() >= until;  // the last look
    std::shared_ptr<GrabbedSet> newest;
    std::string why_none;
    {
      std::lock_guard<std::mutex> lock(control_);
      const DaemonState s = state_.load();
      if ((s != DaemonState::streaming && s != DaemonState::recording) || !session_) {
        return tl::unexpected(
            ApiError{503, fmt::format("no sets: the cameras are not streaming (the daemon is {}{})",
                                      to_string(s), fault_.empty() ? "" : ": " + fault_)});
      }
      // The mailbox holds the newest complete set not taken yet: copied out here and let go at
      // once, so the ring has its slot and the cameras their buffers back.
      if (std::optional<pipeline::SetRef> set = session_->ring().latest(kSetsConsumer).take()) {
        if ((*set)->complete()) {
          auto g = grab(**set);
          set->reset();
          if (!g) return tl::unexpected(g.error());
          grabbed_ = std::move(*g);
        }
      }
      newest = grabbed_;
      if (!newest && last) why_none = why_no_complete_set();
    }
    if (newest && (!after || newest->sequence > *after)) {
      std::call_once(newest->encoded, [&] {
        auto tar = record::write_set_archive(newest->archive);
        if (tar) {
          newest->tar = std::move(*tar);
        } else {
          newest->error = tar.error().message();
        }
        newest->archive.frames.clear();  // the archive holds them now
      });
      if (!newest->error.empty()) {
        return tl::unexpected(ApiError{500, fmt::format("set {}: cannot make its archive: {}",
                                                        newest->sequence, newest->error)});
      }
      return SetArchiveReply{newest->sequence,
                             std::shared_ptr<const std::string>(newest, &newest->tar)};
    }
    if (last) {
      if (!newest) return tl::unexpected(ApiError{503, "no complete set yet: " + why_none});
      return tl::unexpected(ApiError{
          503, fmt::format("no set newer than {} came within {} ms (the newest complete set is {})",
                           *after, wait.count(), newest->sequence)});
    }
    std::this_thread::sleep_for(
        std::min<Clock::duration>(std::chrono::milliseconds(10), until - Clock::now()));
  }
}

}  // namespace omnicap::daemon
