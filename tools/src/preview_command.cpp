// omnicap preview: the live low-resolution stereo panorama of a rig in a window (issue 10), shown
// by preview/preview_window.h, from one of two sources:
//   - in-process (--rig, the default): the rig's cameras run here through the frame ring, whose
//     latest-only consumer feeds the renderer's preview preset (pipeline/live_preview.h);
//   - a running omnicapd (--api URL): its frames from the shared-memory channel its /status names
//     (pipeline/preview_channel.h), the HUD's figures from /status, polled on a thread of its own
//     so that the window never waits for HTTP.
// With --screenshot FILE --after-seconds S it writes what the window shows and exits (CI, bug
// reports); --save-set DIR writes the set behind that screenshot as <id>.png (omnicap render's
// input), so the panorama can be checked against a render of the very same frames.

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "cli.h"
#include "frame_files.h"
#include "omnicap/calib/drift.h"
#include "omnicap/config/daemon_config.h"
#include "omnicap/core/ring_camera.h"
#include "omnicap/daemon/api_client.h"
#include "omnicap/pipeline/live_preview.h"
#include "omnicap/pipeline/preview_channel.h"
#include "omnicap/preview/preview_window.h"
#include "sim_rig.h"

namespace omnicap::cli {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

/// The HUD's warning when PTP was asked for and a camera is not locked.
std::string not_one_clock(const std::string& why) {
  return "not on one clock (per-camera timing): " + why;
}

struct PreviewArgs {
  SimRigArgs rig;
  std::string mode = "stacked";
  bool no_overlay = false;
  double zoom = 0;
  std::string window_size = "1280x720";
  std::string scale = "auto";        // or a number: the renderer's working scale
  std::string quality = "balanced";  // LivePreviewOptions::quality's
  double ipd_mm = 64;
  unsigned threads = 0;
  std::string screenshot;
  double after_seconds = 3;
  std::uint64_t after_drift_checks = 0;  // the screenshot also waits for this many checks
  std::string save_set;
  double seconds = 0;
  bool json = false;
  std::string api;  // set: against omnicapd at this URL
  std::string token;
  double drift_interval_s = 5;  // 0: no drift check
  double drift_threshold_px = 1;
};

/// What the window showed: its frame rate and each new panorama's latency from the set's
/// exposure (its mean rig time, on the host's steady clock) to the swap that put it on screen.
struct ShownStats {
  std::uint64_t draws = 0;
  std::vector<double> latency_ms;  // one per panorama shown
  double seconds = 0;
};

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1))];
}

std::pair<int, int> parse_window_size(const std::string& text) {
  int w = 0;
  int h = 0;
  char x = 0;
  if (std::sscanf(text.c_str(), "%d%c%d", &w, &x, &h) != 3 || x != 'x' || w < 320 || h < 240 ||
      w > 16384 || h > 16384) {
    throw BadInput(
        fmt::format("--window-size '{}': expected WIDTHxHEIGHT, at least 320x240", text));
  }
  return {w, h};
}

/// The HUD's figures from the ring's counters, with rates over the time since the last call.
class HudBuilder {
 public:
  HudBuilder(const SimRig& rig, const pipeline::LivePreview& live, double ipd_mm,
             const calib::DriftMonitor* drift)
      : rig_(rig), live_(live), ipd_mm_(ipd_mm), drift_(drift) {}

  const preview::Hud& update() {
    const auto now = Clock::now();
    // Rates over a second at least: a quarter second holds 2 or 3 frames at 10 fps.
    if (now - last_ < std::chrono::seconds(1) && !hud_.cameras.empty()) return hud_;
    const pipeline::RingStats st = rig_.session->ring().stats();
    const double dt = std::chrono::duration<double>(now - last_).count();
    const bool first = frames_.empty();
    frames_.resize(st.cameras.size());
    hud_ = {};
    hud_.source = "in-process: " + rig_.rig.label;
    const auto& configs = rig_.session->configs();
    for (std::size_t i = 0; i < st.cameras.size(); ++i) {
      const pipeline::CameraStats& c = st.cameras[i];
      preview::HudCamera h;
      h.id = c.id;
      h.fps = first || dt <= 0 ? 0 : static_cast<double>(c.frames - frames_[i]) / dt;
      h.drops = c.id_gaps + c.driver_lost + c.missing_in_sets + c.overflow + c.late;
      h.exposure_us = i < configs.size() ? configs[i].exposure_us : 0;
      h.connected = c.connected;
      frames_[i] = c.frames;
      if (!h.connected) hud_.warnings.push_back(h.id + " is not connected");
      if (h.drops > 0) hud_.warnings.push_back(fmt::format("{} dropped {} frames", h.id, h.drops));
      hud_.cameras.push_back(h);
    }
    const pipeline::ClockReport& clock = rig_.session->clock();
    if (clock.ptp && !clock.shared) hud_.warnings.push_back(not_one_clock(clock.unlocked_text()));
    hud_.skew_p99_ms = 1e-6 * static_cast<double>(st.skew_p99_ns);
    hud_.skew_tolerance_ms = 1e-6 * static_cast<double>(tolerance_ns());
    if (hud_.skew_tolerance_ms > 0 && hud_.skew_p99_ms > hud_.skew_tolerance_ms) {
      hud_.warnings.push_back(
          fmt::format("sync skew p99 {:.2f} ms exceeds the tolerance", hud_.skew_p99_ms));
    }
    for (const pipeline::ConsumerStats& c : st.consumers) {
      if (c.name == "preview") hud_.sets_skipped = c.skipped + c.incomplete_skipped;
    }
    const pipeline::LivePreviewStats ps = live_.stats();
    hud_.latency_ms = ps.latency_ms_mean;
    hud_.render_ms = ps.render_ms_mean;
    hud_.reused_fraction = ps.reused_mean;
    if (ps.render_errors > 0) hud_.warnings.push_back("render failed: " + ps.last_error);
    if (ps.latency_ms_mean > 100) {
      hud_.warnings.push_back(fmt::format("latency {:.0f} ms (over 100)", ps.latency_ms_mean));
    }
    if (drift_ != nullptr) {
      const calib::DriftStatus ds = drift_->status();
      const auto now_ns =
          std::chrono::duration_cast<std::chrono::nanoseconds>(now.time_since_epoch()).count();
      hud_.drift = calib::drift_summary(ds, drift_->options().check.threshold_px, now_ns);
      hud_.drift_warned = !ds.last.warnings.empty();
      hud_.drift_checks = ds.checks;
      for (const std::string& w : ds.last.warnings) hud_.warnings.push_back(w);
    } else {
      hud_.drift = "drift check: off (--drift-interval 0)";
    }
    hud_.recording = "not recording (in-process preview)";
    hud_.ipd_mm = ipd_mm_;
    hud_.eye_angle_deg = rad_to_deg(live_.renderer().eye_angle_rad());
    hud_.min_visible_depth_m = live_.minimum_visible_depth_m();
    last_ = now;
    return hud_;
  }

 private:
  [[nodiscard]] std::int64_t tolerance_ns() const {
    if (rig_.settings.tolerance_ns > 0) return rig_.settings.tolerance_ns;
    // The ring's own default (CaptureSettings): min(2 ms, a quarter frame).
    const double period_ns = 1e9 / rig_.settings.camera.frame_rate_hz;
    return static_cast<std::int64_t>(std::min(2e6, period_ns / 4));
  }

  const SimRig& rig_;
  const pipeline::LivePreview& live_;
  double ipd_mm_;
  const calib::DriftMonitor* drift_;  // null: no drift check
  preview::Hud hud_;
  std::vector<std::uint64_t> frames_;
  Clock::time_point last_ = Clock::now();
};

void save_set(const fs::path& dir, const config::Rig& rig, const pipeline::PreviewFrame& frame) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec)
    throw BadInput(fmt::format("--save-set {}: cannot create: {}", dir.string(), ec.message()));
  for (std::size_t i = 0; i < frame.inputs.size(); ++i) {
    const fs::path file = dir / (rig.cameras[i].id + ".png");
    const fs::path tmp = dir / (rig.cameras[i].id + ".partial.png");
    if (!cv::imwrite(tmp.string(), frame.inputs[i])) {
      throw BadInput(fmt::format("--save-set {}: cannot write", file.string()));
    }
    fs::rename(tmp, file, ec);
    if (ec)
      throw BadInput(fmt::format("--save-set {}: cannot write: {}", file.string(), ec.message()));
  }
}

/// Where the window's frames and HUD come from. Called on the window's thread only.
class FrameSource {
 public:
  virtual ~FrameSource() = default;
  /// Copies a frame newer than out.version into `out`; whether it did.
  virtual bool latest(pipeline::PreviewFrame& out) = 0;
  virtual const preview::Hud& hud() = 0;
  virtual void stop() = 0;
  virtual std::uint64_t sets_skipped() = 0;
  virtual double render_ms_mean() = 0;
  /// The share of the strips the renderer kept from the panorama before (temporal reuse).
  virtual double reused_mean() = 0;
  /// Why no panorama came (for the error when a screenshot found none).
  virtual std::string why_none() = 0;
  /// After the screenshot: what else to write (--save-set).
  virtual void shot(const pipeline::PreviewFrame& /*frame*/) {}
};

class InProcessSource final : public FrameSource {
 public:
  InProcessSource(const PreviewArgs& a, const pipeline::LivePreviewOptions& lo) : args_(a) {
    ProgressLine progress("preview");
    progress.show("setting up", "opening the rig's cameras");
    std::vector<pipeline::LatestOptions> latest = {{"preview", true}};
    if (a.drift_interval_s > 0) latest.push_back({"drift", true});
    rig_ = open_sim_rig(a.rig, {}, latest);
    progress.show("setting up", "preparing the renderer");
    live_ = value_or_bad_input(
        pipeline::LivePreview::create(rig_.rig.rig, rig_.session->ring().latest(0), lo));
    if (a.drift_interval_s > 0) {
      calib::DriftMonitorOptions d;
      d.interval_s = a.drift_interval_s;
      d.check.threshold_px = a.drift_threshold_px;
      drift_ = value_or_bad_input(
          calib::DriftMonitor::create(rig_.rig.rig, rig_.session->ring().latest(1), d));
    }
    progress.end();
    if (!live_->quality_note().empty()) {
      std::fprintf(stderr, "omnicap preview: %s\n", live_->quality_note().c_str());
    }
    if (auto ok = rig_.session->start(); !ok) {
      std::fprintf(stderr, "omnicap preview: %s\n", ok.error().message().c_str());
      throw Failed();
    }
    warn_of_receive_buffer_shortfalls(rig_, "preview");
    live_->start();
    if (drift_) drift_->start();
    hud_ = std::make_unique<HudBuilder>(rig_, *live_, a.ipd_mm, drift_.get());
  }
  bool latest(pipeline::PreviewFrame& out) override { return live_->latest(out); }
  const preview::Hud& hud() override { return hud_->update(); }
  void stop() override {
    live_->stop();
    if (drift_) drift_->stop();
    rig_.session->stop();
  }
  std::uint64_t sets_skipped() override {
    std::uint64_t skipped = 0;
    for (const pipeline::ConsumerStats& c : rig_.session->ring().stats().consumers)
      if (c.name == "preview") skipped += c.skipped + c.incomplete_skipped;
    return skipped;
  }
  double render_ms_mean() override { return live_->stats().render_ms_mean; }
  double reused_mean() override { return live_->stats().reused_mean; }
  /// The quality rendered (the one asked for, or preview where the rig cannot take it).
  std::string quality() const { return std::string(pipeline::to_string(live_->options().quality)); }
  std::string why_none() override {
    const pipeline::LivePreviewStats ps = live_->stats();
    return fmt::format("{} render errors{}{}", ps.render_errors, ps.last_error.empty() ? "" : ": ",
                       ps.last_error);
  }
  void shot(const pipeline::PreviewFrame& frame) override {
    if (!args_.save_set.empty()) save_set(args_.save_set, rig_.rig.rig, frame);
  }

 private:
  const PreviewArgs& args_;
  SimRig rig_;
  std::unique_ptr<pipeline::LivePreview> live_;
  std::unique_ptr<calib::DriftMonitor> drift_;  // null with --drift-interval 0
  std::unique_ptr<HudBuilder> hud_;
};

// ---- Against omnicapd ---------------------------------------------------------------------------

double number_or(const nlohmann::json& j, const char* key, double otherwise = 0) {
  return j.is_object() && j.contains(key) && j[key].is_number() ? j[key].get<double>() : otherwise;
}

/// The API client's options for --api: --token, and short timeouts (a poll twice a second).
daemon::ApiClientOptions daemon_options(const PreviewArgs& a) {
  daemon::ApiClientOptions o;
  o.token = a.token;
  o.connect_timeout = std::chrono::seconds(2);
  o.read_timeout = std::chrono::seconds(5);
  return o;
}

/// GET /status about twice a second on a thread of its own; the newest answer (or why there is
/// none) for the window's thread. The first answer is waited for in create().
class StatusPoller {
 public:
  explicit StatusPoller(daemon::ApiClient client) : client_(std::move(client)) {}
  ~StatusPoller() { stop(); }
  StatusPoller(const StatusPoller&) = delete;
  StatusPoller& operator=(const StatusPoller&) = delete;

  /// One request now (the caller's thread): the status, or why there is none.
  Result<nlohmann::json> fetch() const {
    const auto r = client_.status();
    if (!r && r.error().kind == daemon::ApiFailure::Kind::unreachable) {
      return fail("omnicap preview", r.error().message);
    }
    const int status = r ? r->status : r.error().status;
    const std::string& body = r ? r->body : r.error().body;
    nlohmann::json j = nlohmann::json::parse(body, nullptr, false);
    if (status != 200 || !j.is_object()) {
      std::string why = body.substr(0, 300);
      if (j.is_object() && j.contains("error") && j["error"].is_string()) why = j["error"];
      return fail("omnicap preview", fmt::format("omnicapd at {} answered /status with {}: {}",
                                                 client_.url(), status, why));
    }
    return j;
  }
  void start(nlohmann::json first) {
    {
      std::lock_guard lock(mutex_);
      status_ = std::move(first);
      ++version_;
    }
    thread_ = std::thread([this] { run(); });
  }
  void stop() {
    stop_.store(true);
    if (thread_.joinable()) thread_.join();
  }
  /// The newest status if newer than `version` (updated); `error` is why the last poll failed.
  bool newest(std::uint64_t& version, nlohmann::json& status, std::string& error) const {
    std::lock_guard lock(mutex_);
    error = error_;
    if (version == version_) return false;
    version = version_;
    status = status_;
    return true;
  }
  [[nodiscard]] const std::string& url() const { return client_.url(); }

 private:
  void run() {
    while (!stop_.load()) {
      for (int i = 0; i < 10 && !stop_.load(); ++i)
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
      if (stop_.load()) break;
      auto s = fetch();
      std::lock_guard lock(mutex_);
      if (s) {
        status_ = std::move(*s);
        error_.clear();
      } else {
        error_ = s.error().reason;
      }
      ++version_;
    }
  }

  daemon::ApiClient client_;
  std::thread thread_;
  std::atomic<bool> stop_{false};
  mutable std::mutex mutex_;  // guards the three below
  nlohmann::json status_;
  std::string error_;
  std::uint64_t version_ = 0;
};

/// The HUD from omnicapd's /status (docs/daemon.md).
preview::Hud hud_from_status(const std::string& url, const nlohmann::json& s,
                             const std::string& unreachable) {
  preview::Hud h;
  const std::string state = s.value("state", std::string("?"));
  h.source = "omnicapd at " + url + " (" + state + ")";
  if (!unreachable.empty()) h.warnings.push_back(unreachable);
  if (s.contains("fault") && s["fault"].is_string())
    h.warnings.push_back("fault: " + s["fault"].get<std::string>());
  if (state != "streaming" && state != "recording")
    h.warnings.push_back("the daemon is " + state + ": no new sets");
  if (s.contains("cameras") && s["cameras"].is_array()) {
    for (const nlohmann::json& c : s["cameras"]) {
      preview::HudCamera cam;
      cam.id = c.value("id", std::string("?"));
      cam.fps = number_or(c, "fps");
      cam.drops =
          static_cast<std::uint64_t>(number_or(c, "drops") + number_or(c, "missing_in_sets"));
      cam.exposure_us = number_or(c, "exposure_us");
      cam.connected =
          !c.contains("connected") || !c["connected"].is_boolean() || c["connected"].get<bool>();
      if (!cam.connected) h.warnings.push_back(cam.id + " is not connected");
      if (cam.drops > 0)
        h.warnings.push_back(fmt::format("{} dropped {} frames", cam.id, cam.drops));
      h.cameras.push_back(std::move(cam));
    }
  }
  const nlohmann::json clock = s.value("clock", nlohmann::json::object());
  if (clock.value("ptp", nlohmann::json(false)) == true &&
      clock.value("shared", nlohmann::json(true)) == false) {
    h.warnings.push_back(not_one_clock(clock.value("why", std::string("?"))));
  }
  const nlohmann::json sets = s.value("sets", nlohmann::json::object());
  h.skew_p99_ms = number_or(sets, "skew_p99_ms");
  h.skew_tolerance_ms = number_or(sets, "tolerance_ms");
  if (h.skew_tolerance_ms > 0 && h.skew_p99_ms > h.skew_tolerance_ms) {
    h.warnings.push_back(
        fmt::format("sync skew p99 {:.2f} ms exceeds the tolerance", h.skew_p99_ms));
  }
  const nlohmann::json rec = s.value("recorder", nlohmann::json::object());
  if (rec.contains("take") && rec["take"].is_object()) {
    const nlohmann::json& t = rec["take"];
    h.recording = fmt::format("recording '{}': {:.0f} s, {:.0f} MB/s, {} sets lost",
                              t.value("name", std::string("?")), number_or(t, "seconds"),
                              number_or(rec, "mb_per_s"), number_or(t, "sets_lost"));
    if (number_or(t, "sets_lost") > 0) h.warnings.push_back("the take lost sets");
  } else {
    h.recording = "not recording";
  }
  if (rec.contains("free_bytes") && rec["free_bytes"].is_number())
    h.free_disk_gb = rec["free_bytes"].get<double>() / 1e9;
  const nlohmann::json p = s.value("preview", nlohmann::json::object());
  h.latency_ms = number_or(s.value("pipeline", nlohmann::json::object()), "latency_ms");
  h.render_ms = number_or(p, "render_ms");
  h.reused_fraction = number_or(p, "reused_fraction");
  h.sets_skipped = static_cast<std::uint64_t>(number_or(p, "sets_skipped"));
  h.ipd_mm = number_or(p, "ipd_mm");
  h.eye_angle_deg = number_or(p, "eye_angle_deg");
  h.min_visible_depth_m = number_or(p, "min_visible_depth_m");
  if (p.contains("error") && p["error"].is_string())
    h.warnings.push_back("preview: " + p["error"].get<std::string>());
  if (h.latency_ms > 100)
    h.warnings.push_back(fmt::format("latency {:.0f} ms (over 100)", h.latency_ms));
  const nlohmann::json d = s.value("drift", nlohmann::json::object());
  if (d.contains("summary") && d["summary"].is_string()) h.drift = d["summary"].get<std::string>();
  if (d.contains("checks") && d["checks"].is_number_unsigned())
    h.drift_checks = d["checks"].get<std::uint64_t>();
  if (d.contains("warnings") && d["warnings"].is_array()) {
    for (const auto& w : d["warnings"]) {
      if (!w.is_string()) continue;
      h.warnings.push_back(w.get<std::string>());
      h.drift_warned = true;
    }
  }
  return h;
}

class DaemonSource final : public FrameSource {
 public:
  explicit DaemonSource(const PreviewArgs& a)
      : poller_(value_or_bad_input(daemon::ApiClient::create(a.api, daemon_options(a)))) {
    auto first = poller_.fetch();
    if (!first) {
      std::fprintf(stderr, "%s\n", first.error().message().c_str());
      throw Failed();
    }
    const nlohmann::json& p = (*first)["preview"];
    if (!p.is_object() || !p.value("enabled", false)) {
      std::fprintf(stderr,
                   "omnicap preview: omnicapd at %s has its preview off (preview.enabled: false "
                   "in its config; turn it on and reload it with SIGHUP)\n",
                   a.api.c_str());
      throw Failed();
    }
    status_ = *first;
    poller_.start(*first);
  }
  bool latest(pipeline::PreviewFrame& out) override {
    poll_status();
    if (reader_) {
      const pipeline::ChannelRead r = reader_->read(frame_);
      if (r == pipeline::ChannelRead::replaced) {
        reader_.reset();  // reopened below, from the name /status gives
      } else if (r == pipeline::ChannelRead::fresh) {
        // The window re-uploads on a new version: one per frame over every segment this
        // process reads (a new segment's counter starts again at 1).
        copy_frame(frame_, out);
        out.version = ++versions_;
        return true;
      }
    }
    if (!reader_) open_reader();
    return false;
  }
  const preview::Hud& hud() override { return hud_; }
  void stop() override { poller_.stop(); }
  std::uint64_t sets_skipped() override {
    return static_cast<std::uint64_t>(number_or(status_["preview"], "sets_skipped"));
  }
  double render_ms_mean() override { return number_or(status_["preview"], "render_ms"); }
  double reused_mean() override { return number_or(status_["preview"], "reused_fraction"); }
  std::string why_none() override {
    std::string why = "omnicapd is " + status_.value("state", std::string("?"));
    if (!channel_error_.empty()) why += "; " + channel_error_;
    const nlohmann::json& p = status_["preview"];
    if (p.is_object() && p.contains("error") && p["error"].is_string())
      why += "; its preview: " + p["error"].get<std::string>();
    return why;
  }

 private:
  static void copy_frame(const pipeline::PreviewFrame& in, pipeline::PreviewFrame& out) {
    out = in;  // cv::Mat copies share data: `in` is refilled only by the next fresh read, below
    out.left = in.left.clone();
    out.right = in.right.clone();
    out.left_support = in.left_support.clone();
    out.right_support = in.right_support.clone();
    for (cv::Mat& t : out.thumbnails) t = t.clone();
  }
  void poll_status() {
    if (poller_.newest(status_version_, status_, unreachable_)) {
      hud_ = hud_from_status(poller_.url(), status_, unreachable_);
    }
  }
  void open_reader() {
    const auto now = Clock::now();
    if (now - last_open_ < std::chrono::milliseconds(250)) return;
    last_open_ = now;
    const nlohmann::json& p = status_["preview"];
    if (!p.is_object() || !p.contains("shm") || !p["shm"].is_string()) {
      channel_error_ = "its /status names no preview channel yet (preview.shm)";
      return;
    }
    auto r = pipeline::PreviewChannelReader::open(p["shm"].get<std::string>());
    if (!r) {
      channel_error_ = r.error().message();
      return;
    }
    channel_error_.clear();
    reader_ = std::move(*r);
  }

  StatusPoller poller_;
  nlohmann::json status_;
  std::uint64_t status_version_ = 0;
  std::string unreachable_;
  preview::Hud hud_;
  std::unique_ptr<pipeline::PreviewChannelReader> reader_;
  pipeline::PreviewFrame frame_;
  std::uint64_t versions_ = 0;
  std::string channel_error_;
  Clock::time_point last_open_{};
};

void run_preview(const PreviewArgs& a, const std::vector<std::string>& in_process_options) {
  const bool from_daemon = !a.api.empty();
  if (from_daemon && !in_process_options.empty()) {
    std::string names;
    for (const std::string& n : in_process_options) names += (names.empty() ? "" : ", ") + n;
    throw BadInput(fmt::format(
        "{}: only for the in-process preview (--rig); with --api the daemon's rig, cameras and "
        "preview settings (its config's preview.*) are used",
        names));
  }
  const auto [width, height] = parse_window_size(a.window_size);
  preview::WindowOptions wo;
  wo.width = width;
  wo.height = height;
  wo.mode = value_or_bad_input(preview::parse_view_mode(a.mode));
  wo.overlay = !a.no_overlay;
  wo.zoom = a.zoom;
  const bool capture_screen = !a.screenshot.empty();
  if (!a.save_set.empty() && !capture_screen) {
    throw BadInput("--save-set: needs --screenshot (it saves the set the screenshot shows)");
  }
  if (a.after_drift_checks > 0 && !capture_screen) {
    throw BadInput("--after-drift-checks: needs --screenshot (it says when to take it)");
  }
  if (a.after_drift_checks > 0 && !from_daemon && a.drift_interval_s <= 0) {
    throw BadInput("--after-drift-checks: the drift check is off (--drift-interval 0)");
  }
  pipeline::LivePreviewOptions lo;
  if (a.scale != "auto") {
    // 0 is LivePreviewOptions' "automatic": a number given must be a scale.
    char* end = nullptr;
    const double scale = std::strtod(a.scale.c_str(), &end);
    if (a.scale.empty() || *end != '\0' || !(scale >= 0.05 && scale <= 1)) {
      throw BadInput(fmt::format("--scale {}: auto, or a working scale in [0.05, 1]", a.scale));
    }
    lo.scale = scale;
  }
  lo.quality = value_or_bad_input(pipeline::parse_flow_preset(a.quality));
  lo.ipd_m = a.ipd_mm / 1000;
  lo.threads = a.threads;
  lo.keep_inputs = !a.save_set.empty();

  // Against a daemon, ask it first (a quick request): no daemon, or its preview off, is said
  // before a window opens.
  std::unique_ptr<FrameSource> source;
  if (from_daemon) source = std::make_unique<DaemonSource>(a);
  // The window before the rig: without a display, say so before seconds of setting it up.
  auto window = preview::PreviewWindow::open(wo);
  if (!window) {
    std::fprintf(stderr, "omnicap preview: %s\n", window.error().message().c_str());
    throw Failed();
  }
  if (!from_daemon) source = std::make_unique<InProcessSource>(a, lo);
  pipeline::PreviewFrame frame;
  const auto started = Clock::now();
  auto seconds_since_start = [&] {
    return std::chrono::duration<double>(Clock::now() - started).count();
  };
  // A screenshot waits for a panorama at most this long after --after-seconds.
  constexpr double kPanoramaWaitS = 60;
  bool shot = false;
  ShownStats shown;
  // CLOCK_MONOTONIC (steady_clock): the same clock as the daemon's capture times.
  const auto steady_ns = [] {
    return std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch())
        .count();
  };
  // Drawn on demand: a new panorama, input, or the HUD's figures every kHudPeriod. Between, the
  // window sleeps on its events with a timeout of kPollS, the longest a new panorama waits.
  constexpr auto kHudPeriod = std::chrono::milliseconds(250);
  constexpr double kPollS = 0.002;
  auto last_draw = Clock::time_point{};
  std::uint64_t drift_checks_drawn = 0;  // as the HUD last drawn says
  while (!(*window)->should_close()) {
    const bool fresh = source->latest(frame);
    if (fresh || (*window)->needs_draw() || Clock::now() - last_draw >= kHudPeriod) {
      const preview::Hud& hud = source->hud();
      (*window)->draw(frame, hud);
      drift_checks_drawn = hud.drift_checks;
      last_draw = Clock::now();
      ++shown.draws;
      if (fresh)
        shown.latency_ms.push_back(1e-6 * static_cast<double>(steady_ns() - frame.capture_ns));
    } else {
      (*window)->wait_events(kPollS);
    }
    const double t = seconds_since_start();
    if (capture_screen && t >= a.after_seconds && frame.version != 0 &&
        drift_checks_drawn >= a.after_drift_checks) {
      // Draw once more, keeping what is drawn: the frame just taken, whole.
      (*window)->keep_next_frame();
      (*window)->draw(frame, source->hud());
      if (auto ok = (*window)->screenshot(a.screenshot); !ok) throw BadInput(ok.error());
      source->shot(frame);
      shot = true;
      break;
    }
    if (capture_screen && t >= a.after_seconds + kPanoramaWaitS) break;
    if (a.seconds > 0 && t >= a.seconds) break;
  }
  shown.seconds = seconds_since_start();
  source->stop();
  const std::uint64_t skipped = source->sets_skipped();
  const double fps = shown.seconds > 0 ? static_cast<double>(shown.draws) / shown.seconds : 0;
  const double panoramas =
      shown.seconds > 0 ? static_cast<double>(shown.latency_ms.size()) / shown.seconds : 0;
  if (a.json) {
    nlohmann::json j = {{"source", from_daemon ? "omnicapd" : "in-process"},
                        {"seconds", shown.seconds},
                        {"frames_drawn", shown.draws},
                        {"fps_shown", fps},
                        {"panoramas_shown", shown.latency_ms.size()},
                        {"panoramas_per_second", panoramas},
                        {"sets_skipped", skipped},
                        {"latency_ms",
                         {{"p50", percentile(shown.latency_ms, 0.5)},
                          {"p95", percentile(shown.latency_ms, 0.95)},
                          {"max", percentile(shown.latency_ms, 1.0)}}},
                        {"render_ms_mean", source->render_ms_mean()},
                        {"reused_mean", source->reused_mean()}};
    if (from_daemon) {
      j["api"] = a.api;
    } else {
      j["quality"] = static_cast<const InProcessSource&>(*source).quality();
    }
    if (shot) {
      j["screenshot"] = a.screenshot;
      j["set"] = frame.sequence;
    }
    std::printf("%s\n", j.dump(2).c_str());
  } else {
    std::fprintf(stderr,
                 "preview: %.1f s, %.1f frames/s drawn, %.1f panoramas/s (%llu sets skipped), "
                 "latency capture to screen p50 %.0f ms, p95 %.0f ms\n",
                 shown.seconds, fps, panoramas, static_cast<unsigned long long>(skipped),
                 percentile(shown.latency_ms, 0.5), percentile(shown.latency_ms, 0.95));
  }
  if (capture_screen && !shot) {
    if (frame.version != 0) {
      std::fprintf(stderr,
                   "omnicap preview: the drift check ran %llu of the %llu times of "
                   "--after-drift-checks within %.0f s of --after-seconds\n",
                   static_cast<unsigned long long>(drift_checks_drawn),
                   static_cast<unsigned long long>(a.after_drift_checks), kPanoramaWaitS);
      throw Failed();
    }
    std::fprintf(stderr, "omnicap preview: no panorama %s within %.0f s of --after-seconds (%s)\n",
                 from_daemon ? "came from omnicapd" : "was rendered", kPanoramaWaitS,
                 source->why_none().c_str());
    throw Failed();
  }
  if (shot && !a.json) {
    std::printf("wrote %s (set %llu, %s) and %s.json\n", a.screenshot.c_str(),
                static_cast<unsigned long long>(frame.sequence), a.mode.c_str(),
                a.screenshot.c_str());
    if (!a.save_set.empty()) {
      std::printf("wrote the set's frames to %s\n", a.save_set.c_str());
    }
  }
}

}  // namespace

void add_preview_command(CLI::App& app) {
  auto args = std::make_shared<PreviewArgs>();
  CLI::App* cmd = app.add_subcommand(
      "preview",
      "Live low-resolution stereo panorama of a rig in a window, with camera thumbnails, a HUD "
      "and the stereo coverage. Keys: 1 anaglyph, 2 stacked, 3 left, 4 right, O coverage "
      "overlay, F fit, 0 zoom 1:1, arrows or drag to pan, scroll to zoom, Esc to quit. "
      "In-process (the rig's cameras run here; --rig, default the built-in sim16) or against a "
      "running omnicapd (--api).");
  add_sim_rig_options(cmd, args->rig);
  // Everything added before --api (the rig and camera options) and the renderer's options
  // below are the in-process preview's; with --api they are refused by name.
  std::vector<CLI::Option*> in_process = cmd->get_options();
  cmd->add_option("--mode", args->mode, "anaglyph, stacked (left over right), left or right")
      ->check(CLI::IsMember({"anaglyph", "stacked", "left", "right"}))
      ->capture_default_str();
  cmd->add_flag("--no-overlay", args->no_overlay, "Start without the coverage overlay");
  cmd->add_option("--zoom", args->zoom, "Screen pixels per panorama pixel (default: fit)")
      ->check(CLI::Range(0.1, 16.0));
  cmd->add_option("--window-size", args->window_size, "WIDTHxHEIGHT")->capture_default_str();
  cmd->add_option("--scale", args->scale,
                  "The renderer's working scale, 0.05-1; auto: eyes of about 960 pixels on 2 "
                  "cores, more with more (docs/preview.md)")
      ->capture_default_str();
  cmd->add_option("--quality", args->quality, "preview, balanced or best")
      ->check(CLI::IsMember({"preview", "balanced", "best"}))
      ->capture_default_str();
  cmd->add_option("--ipd-mm", args->ipd_mm, "Interpupillary distance")
      ->check(CLI::Range(1.0, 200.0))
      ->capture_default_str();
  cmd->add_option("--threads", args->threads, "Renderer threads (default: one per core)");
  cmd->add_option("--drift-interval", args->drift_interval_s,
                  "Seconds between drift checks of the rig in use against the images "
                  "(docs/calibration.md); 0: none")
      ->check(CLI::Range(0.0, 3600.0))
      ->capture_default_str();
  cmd->add_option("--drift-threshold", args->drift_threshold_px,
                  "A ring pair's vertical residual (pixels) that the HUD warns about")
      ->check(CLI::Range(0.01, 100.0))
      ->capture_default_str();
  for (const char* name :
       {"--scale", "--quality", "--ipd-mm", "--threads", "--drift-interval", "--drift-threshold"})
    in_process.push_back(cmd->get_option(name));
  const std::string default_api = fmt::format("http://127.0.0.1:{}", config::kDefaultApiPort);
  cmd->add_option("--api", args->api,
                  "Show a running omnicapd's preview: its API (given without a URL: "
                  "$OMNICAP_API, else " +
                      default_api + ")")
      ->expected(0, 1);
  cmd->add_option("--token", args->token,
                  "With --api: bearer token, for a daemon on another host (default: "
                  "$OMNICAP_API_TOKEN)");
  cmd->add_option("--screenshot", args->screenshot,
                  "Write what the window shows to this PNG (and FILE.json) and exit");
  cmd->add_option("--after-seconds", args->after_seconds, "When to take the screenshot")
      ->check(CLI::Range(0.0, 3600.0))
      ->capture_default_str();
  cmd->add_option("--after-drift-checks", args->after_drift_checks,
                  "With --screenshot: wait also until the drift check has run this many times "
                  "(the HUD then shows what it found; a loaded machine runs it later)")
      ->capture_default_str();
  cmd->add_option("--save-set", args->save_set,
                  "With --screenshot: write the shown set's frames as DIR/<id>.png");
  in_process.push_back(cmd->get_option("--save-set"));
  cmd->add_option("--seconds", args->seconds, "Close after this long (default: when closed)")
      ->check(CLI::Range(0.0, 1e6));
  cmd->add_flag("--json", args->json,
                "At the end print the figures (frame rate drawn, panoramas shown, latency from "
                "capture to screen) as JSON on stdout");
  cmd->callback([args, cmd, in_process, default_api] {
    if (cmd->count("--api") > 0 && args->api.empty()) {
      const char* env = std::getenv("OMNICAP_API");
      args->api = env != nullptr && *env != '\0' ? env : default_api;
    }
    if (args->token.empty()) {
      if (const char* t = std::getenv("OMNICAP_API_TOKEN")) args->token = t;
    }
    std::vector<std::string> given;
    for (const CLI::Option* o : in_process) {
      if (o->count() > 0) given.push_back(o->get_name());
    }
    run_preview(*args, given);
  });
}

}  // namespace omnicap::cli
