// The capture daemon's core (daemon.h): the lifecycle (the session, the recorder and its
// sink), the requests (takes, camera features), reload and the main loop's poll. The preview,
// the reports and the sets at full resolution are in the files daemon_parts.h lists.

#include "omnicap/daemon/daemon.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <mutex>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "daemon_parts.h"
#include "omnicap/calib/drift.h"
#include "omnicap/drivers/aravis/aravis_driver.h"
#include "omnicap/pipeline/capture_session.h"
#include "omnicap/pipeline/frame_ring.h"
#include "omnicap/pipeline/rig_cameras.h"
#include "omnicap/record/recorder.h"

namespace omnicap::daemon {
namespace {

namespace fs = std::filesystem;

drivers::CameraConfig camera_config(const config::DaemonCameraSettings& s) {
  drivers::CameraConfig c;
  c.width = s.width;
  c.height = s.height;
  c.pixel_format =
      drivers::parse_pixel_format(s.pixel_format).value_or(drivers::PixelFormat::mono8);
  c.frame_rate_hz = s.fps;
  c.exposure_us = s.exposure_us > 0 ? s.exposure_us : std::min(10000.0, 0.5e6 / s.fps);
  c.gain_db = s.gain_db;
  // The config's checks took only the names parse_trigger_mode knows.
  c.trigger.mode =
      drivers::parse_trigger_mode(s.trigger).value_or(drivers::TriggerMode::free_running);
  c.trigger.line = s.trigger_line;
  return c;
}

}  // namespace

bool valid_take_name(std::string_view name) {
  if (name.empty() || name.size() > 128) return false;
  return std::all_of(name.begin(), name.end(), [](char c) {
    return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_' ||
           c == '-';
  });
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
    const config::DaemonCameraSettings& k = config_.cameras;
    o.aravis.ptp = k.ptp;
    o.aravis.ptp_tolerance_ns = static_cast<std::int64_t>(std::llround(k.ptp_tolerance_us * 1e3));
    o.aravis.shared_clock = k.shared_clock;
    o.aravis.chunks = k.chunks;
    o.aravis.action = {k.action.device_key, k.action.group_key, k.action.group_mask};
    o.aravis.action_lead = std::chrono::milliseconds(k.action.lead_ms);
    o.sim_path = config_.sim.string();
    o.scene_path = config_.scene.string();
    label = config_.rig.string();
    DaemonStatus now = status_locked();
    std::lock_guard<std::mutex> slock(starting_status_mutex_);
    starting_status_ = std::move(now);
  }
  o.rendering = [](std::size_t done, std::size_t total) {
    if (done == 1 || done == total)
      spdlog::info("rendering the sim cameras' images: {}/{}", done, total);
  };
  o.cancelled = [this] { return cancel_start_.load(); };
  // Opening the cameras takes seconds (the sim renders its images first): it runs without the
  // control mutex, so that status() answers meanwhile, requests are refused (conflict: starting)
  // and stop() does not wait for it. Nothing here touches the members; the state says "starting".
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
    if (cancel_start_.exchange(false)) {
      // stop() asked meanwhile (waiting for the mutex; the PTP wait gave up for it): not a
      // fault. It finds the state "starting" and ends it.
      return fail("start", "stopped while the cameras were being configured");
    }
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
  s.make_rig_trigger = pipeline::action_trigger_factory(drivers_->aravis.get());
  // The PTP wait (up to clock_lock_timeout) holds the control mutex; stop() sets cancel_start_
  // before it waits for the mutex, and the wait gives up for it.
  s.cancelled = [this] { return cancel_start_.load(); };
  s.clock_lock_timeout =
      std::chrono::milliseconds(std::llround(config_.cameras.ptp_lock_timeout_s * 1e3));
  auto session = pipeline::CaptureSession::create(std::move(drivers_->cameras), s);
  if (!session) return tl::unexpected(session.error());
  session_ = std::move(*session);
  if (auto ok = apply_features(config_.cameras.features); !ok) return ok;
  if (auto ok = session_->start(); !ok) return ok;
  warn_of_receive_buffer_shortfalls();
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

// The streams exist once the session started: what the host granted their receive buffers is
// known, and a cut one is the operator's to raise before frames go missing.
void Daemon::warn_of_receive_buffer_shortfalls() const {
  const auto& cameras = session_->cameras();
  for (std::size_t i = 0; i < cameras.size() && i < rig_.cameras.size(); ++i) {
    const std::string shortfall =
        drivers::aravis::socket_buffer_shortfall(rig_.cameras[i].id, *cameras[i]);
    if (!shortfall.empty()) spdlog::warn("{}", shortfall);
  }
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

std::optional<TakeSummary> Daemon::finish_take() {
  if (!recorder_) return std::nullopt;
  recorder_->request_stop();  // the take ends here; the ring streams on
  auto finished = recorder_->finish();
  TakeSummary t;
  t.name = take_name_;
  t.path = take_path_;
  t.seconds = seconds_between(take_started_, Clock::now());
  if (finished) {
    const record::RecorderStats& s = *finished;
    bytes_written_closed_ += s.bytes_written;
    sets_lost_closed_ += s.sets_lost_overflow + s.sets_lost_write;
    t.counts = TakeCounts{s.sets_written, s.frames_written, s.bytes_written, s.segments,
                          s.sets_lost_overflow + s.sets_lost_write};
    t.mb_per_s = t.seconds > 0 ? static_cast<double>(s.bytes_written) / 1e6 / t.seconds : 0;
    t.failed = s.failed;
    t.error = s.error;
  } else {
    t.failed = true;
    t.error = finished.error().message();
  }
  spdlog::info("take '{}' closed: {}", take_name_, take_summary_text(t));
  recorder_.reset();
  take_name_.clear();
  take_path_.clear();
  last_take_ = t;
  if (session_) start_sink();
  return t;
}

void Daemon::enter_fault(const std::string& why) {
  spdlog::error("fault: {}", why);
  fault_ = why;
  finish_take();
  stop_streaming();
  (void)transition(DaemonEvent::fault);
}

std::optional<TakeSummary> Daemon::stop() {
  // A start() opening the cameras gives up at the next camera; one about to begin, at once.
  const DaemonState before = state_.load();
  if (before == DaemonState::idle || before == DaemonState::starting) cancel_start_.store(true);
  std::lock_guard<std::mutex> lock(control_);
  const DaemonState s = state_.load();
  if (s == DaemonState::idle) return std::nullopt;
  if (s != DaemonState::starting) cancel_start_.store(false);  // no start under way to cancel
  if (auto ok = transition(DaemonEvent::stop); !ok) return std::nullopt;
  std::optional<TakeSummary> take = finish_take();
  stop_streaming();
  (void)transition(DaemonEvent::stopped);
  return take;
}

// ---- Requests -----------------------------------------------------------------------------------

Reply<Daemon::TakeStarted> Daemon::start_recording(const std::string& name) {
  if (!valid_take_name(name)) {
    return tl::unexpected(
        Refused{Refusal::bad_input,
                fmt::format("take name '{}': use 1 to 128 letters, digits, '_' or '-' (it names a "
                            "folder in the recording directory)",
                            name.substr(0, 200))});
  }
  std::lock_guard<std::mutex> lock(control_);
  if (auto next = next_daemon_state(state_.load(), DaemonEvent::record); !next) {
    std::string why = next.error().reason;
    if (recorder_) why += fmt::format(" (take '{}')", take_name_);
    return tl::unexpected(Refused{Refusal::conflict, why});
  }
  const fs::path dir = config_.recording.dir / name;
  std::error_code ec;
  if (fs::exists(dir, ec)) {
    return tl::unexpected(Refused{
        Refusal::conflict, fmt::format("take '{}' exists already ({}): a take is never overwritten",
                                       name, dir.string())});
  }
  fs::create_directories(config_.recording.dir, ec);
  if (ec) {
    return tl::unexpected(Refused{
        Refusal::failed,
        fmt::format("recording directory {}: {}", config_.recording.dir.string(), ec.message())});
  }
  const record::RecorderOptions o = take_recorder_options(config_, rig_, dir);
  stop_sink();
  auto recorder = record::Recorder::create(session_->ring().lossless(0), o);
  if (!recorder) {
    start_sink();
    return tl::unexpected(Refused{Refusal::failed, recorder.error().message()});
  }
  recorder_ = std::move(*recorder);
  recorder_->start();
  take_name_ = name;
  take_path_ = fs::absolute(dir).string();
  take_started_ = Clock::now();
  (void)transition(DaemonEvent::record);
  spdlog::info("recording take '{}' into {}", name, take_path_);
  return TakeStarted{name, take_path_};
}

Reply<std::optional<TakeSummary>> Daemon::stop_recording() {
  // A take stopped before its first set reached the recorder would be left with no segment: the
  // stop waits for that set (a few frame intervals; the control mutex is let go meanwhile).
  const auto wait = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(
      std::min(5.0, 0.5 + 3.0 / std::max(config_.cameras.fps, 0.01))));
  const auto until = Clock::now() + wait;
  for (;;) {
    {
      std::lock_guard<std::mutex> lock(control_);
      if (auto next = next_daemon_state(state_.load(), DaemonEvent::record_stop); !next) {
        return tl::unexpected(Refused{Refusal::conflict, next.error().reason});
      }
      if (!recorder_ || recorder_->stats().sets_written > 0 || Clock::now() >= until) break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  std::lock_guard<std::mutex> lock(control_);
  if (auto next = next_daemon_state(state_.load(), DaemonEvent::record_stop); !next) {
    return tl::unexpected(Refused{Refusal::conflict, next.error().reason});
  }
  const std::string path = take_path_;
  std::optional<TakeSummary> take = finish_take();
  (void)transition(DaemonEvent::record_stop);
  if (take && (!take->counts || take->counts->sets_written == 0)) {
    // Nothing was written: the take is not left behind as an empty folder that looks like one.
    std::error_code ec;
    const bool removed = fs::is_empty(path, ec) && fs::remove(path, ec);
    take->failed = true;
    take->error = fmt::format(
        "no set reached the recorder within {:.1f} s of the stop: the take holds nothing{}",
        std::chrono::duration<double>(wait).count(), removed ? " and its folder was removed" : "");
    last_take_ = *take;
  }
  return take;
}

Reply<Daemon::FeatureSet> Daemon::set_feature(const std::string& id, const std::string& name,
                                              const std::string& value) {
  std::lock_guard<std::mutex> lock(control_);
  std::size_t index = rig_.cameras.size();
  for (std::size_t i = 0; i < rig_.cameras.size(); ++i) {
    if (rig_.cameras[i].id == id) index = i;
  }
  if (index == rig_.cameras.size()) {
    return tl::unexpected(
        Refused{Refusal::not_found, fmt::format("no camera '{}' in the rig", id.substr(0, 200))});
  }
  const DaemonState s = state_.load();
  if ((s != DaemonState::streaming && s != DaemonState::recording) || !session_) {
    return tl::unexpected(
        Refused{Refusal::conflict,
                fmt::format("cannot set a feature: the daemon is {}; the cameras must stream",
                            to_string(s))});
  }
  auto* cam = dynamic_cast<drivers::aravis::AravisCamera*>(session_->cameras()[index].get());
  if (cam == nullptr) {
    return tl::unexpected(
        Refused{Refusal::camera_refused,
                fmt::format("camera '{}' is a {} camera: it has no GenICam features (only aravis "
                            "cameras do)",
                            id, session_->cameras()[index]->info().driver)});
  }
  if (auto ok = cam->set_feature({name, value}); !ok) {
    return tl::unexpected(Refused{Refusal::camera_refused, ok.error().message()});
  }
  auto now = cam->feature(name);
  spdlog::info("camera {}: feature {} set to '{}'", id, name, value);
  return FeatureSet{id, name, now ? *now : value};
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
    const auto or_auto = [](const std::optional<double>& v) {
      return v ? fmt::format("{}", *v) : std::string("auto");
    };
    r.applied.push_back(fmt::format("preview (enabled {}, scale {}, rate {} Hz, quality {})",
                                    next.preview.enabled, or_auto(next.preview.scale),
                                    or_auto(next.preview.rate_hz), next.preview.quality));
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

}  // namespace omnicap::daemon
