// The rig, sim and camera options shared by `omnicap capture` and `omnicap record`, and their
// run loop (sim_rig.h).

#include "sim_rig.h"

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <climits>
#include <cmath>
#include <csignal>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <thread>

#include <fmt/core.h>

#include "cli.h"
#include "omnicap/pipeline/rig_cameras.h"

namespace omnicap::cli {
namespace {

using Clock = std::chrono::steady_clock;

std::atomic<bool> g_interrupted{false};

extern "C" void on_interrupt(int /*signal*/) {
  g_interrupted.store(true);
}

drivers::CameraConfig camera_config(const SimRigArgs& a) {
  drivers::CameraConfig c;
  c.width = a.width;
  c.height = a.height;
  c.pixel_format = value_or_bad_input(drivers::parse_pixel_format(a.pixel_format));
  c.frame_rate_hz = a.fps;
  c.exposure_us = a.exposure_us > 0 ? a.exposure_us : std::min(10000.0, 0.5e6 / a.fps);
  c.gain_db = a.gain_db;
  if (!a.gain_units.empty()) {
    char* end = nullptr;
    const long v = std::strtol(a.gain_units.c_str(), &end, 10);
    if (*end != '\0' || v < INT32_MIN || v > INT32_MAX) {
      throw BadInput(fmt::format("--gain-units '{}': expected a whole number", a.gain_units));
    }
    c.gain_device_units = static_cast<std::int32_t>(v);
  }
  if (a.white_balance == "auto") {
    c.white_balance = drivers::WhiteBalance{};
  } else if (!a.white_balance.empty()) {
    char* end = nullptr;
    const long k = std::strtol(a.white_balance.c_str(), &end, 10);
    if (*end != '\0' || k <= 0 || k > 100000) {
      throw BadInput(fmt::format("--white-balance '{}': expected auto or a temperature in kelvin",
                                 a.white_balance));
    }
    c.white_balance = drivers::WhiteBalance{false, static_cast<int>(k)};
  }
  c.trigger.mode = value_or_bad_input(drivers::parse_trigger_mode(a.trigger));
  c.trigger.line = a.trigger_line;
  c.trigger.edge =
      a.trigger_edge == "falling" ? drivers::TriggerEdge::falling : drivers::TriggerEdge::rising;
  return c;
}

/// The Aravis options of the command line: --feature NAME=VALUE (in order), stream tuning.
drivers::aravis::AravisOptions aravis_options(const SimRigArgs& a) {
  drivers::aravis::AravisOptions o;
  for (const std::string& f : a.features) {
    const auto eq = f.find('=');
    if (eq == std::string::npos || eq == 0) {
      throw BadInput(fmt::format("--feature '{}': expected NAME=VALUE (a GenICam feature)", f));
    }
    o.features.push_back({f.substr(0, eq), f.substr(eq + 1)});
  }
  o.stream.packet_size = a.packet_size;
  o.stream.packet_delay_ns = a.packet_delay_ns;
  o.ptp = a.ptp;
  o.ptp_tolerance_ns = static_cast<std::int64_t>(std::llround(a.ptp_tolerance_us * 1e3));
  o.shared_clock = a.shared_clock;
  o.chunks = a.chunks;
  o.action_lead = std::chrono::milliseconds(a.action_lead_ms);
  if (a.ptp && a.shared_clock) {
    throw BadInput("--shared-clock with --ptp: PTP decides whether the clocks are one; give one");
  }
  return o;
}

}  // namespace

void add_sim_rig_options(CLI::App* cmd, SimRigArgs& a) {
  cmd->add_option("--rig", a.rig_path, "Rig file (default: the built-in sim16)");
  cmd->add_flag("--simulate", a.simulate,
                "Run every camera of the rig on the sim, whatever its driver (a rehearsal)");
  cmd->add_option("--sim", a.sim_path,
                  "Sim setup file: scene, clocks, noise, faults (docs/sim-format.md)");
  cmd->add_option("--scene", a.scene_path,
                  "Scene the sim cameras film (default: the sim file's, else built-in indoor)");
  cmd->add_option("--fps", a.fps, "Frame rate (triggered: the trigger rate)")
      ->check(CLI::Range(0.01, 1000.0))
      ->capture_default_str();
  cmd->add_option("--pixel-format", a.pixel_format, "Mono8, Mono16, RGB8 or BayerRG8")
      ->check(CLI::IsMember({"Mono8", "Mono16", "RGB8", "BayerRG8"}))
      ->capture_default_str();
  cmd->add_option("--exposure-us", a.exposure_us,
                  "Exposure (default: half a frame, at most 10000 us)");
  cmd->add_option("--gain-db", a.gain_db, "Gain")->capture_default_str();
  cmd->add_option("--gain-units", a.gain_units,
                  "Gain in the device's own units, for cameras whose gain has no unit (V4L2's "
                  "V4L2_CID_GAIN; default: the device's setting)");
  cmd->add_option("--white-balance", a.white_balance,
                  "auto, or a colour temperature in kelvin (default: the device's setting)");
  cmd->add_option("--trigger", a.trigger,
                  "free-running, software, hardware, or action (Aravis GigE cameras: one "
                  "scheduled action command per set on the PTP clock; with --ptp)")
      ->check(CLI::IsMember({"free-running", "software", "hardware", "action"}))
      ->capture_default_str();
  cmd->add_option("--trigger-line", a.trigger_line, "Hardware trigger input line")
      ->capture_default_str();
  cmd->add_option("--trigger-edge", a.trigger_edge, "rising or falling")
      ->check(CLI::IsMember({"rising", "falling"}))
      ->capture_default_str();
  cmd->add_option("--width", a.width, "Image width (default: the sensor's)");
  cmd->add_option("--height", a.height, "Image height (default: the sensor's)");
  cmd->add_option("--buffers", a.buffers, "Buffers per camera")
      ->check(CLI::Range(2u, 4096u))
      ->capture_default_str();
  cmd->add_option("--tolerance-ms", a.tolerance_ms,
                  "Grouping tolerance (default: min(2 ms, a quarter frame))");
  cmd->add_option("--deadline-ms", a.deadline_ms,
                  "How long a set waits for a missing camera (default: max(100 ms, 3 frames))");
  cmd->add_option("--feature", a.features,
                  "Aravis cameras: set a GenICam feature, NAME=VALUE (repeatable, in order, after "
                  "the standard ones)");
  cmd->add_option("--packet-size", a.packet_size,
                  "Aravis GigE cameras: GVSP packet size in bytes (default: the camera's)");
  cmd->add_option("--packet-delay-ns", a.packet_delay_ns,
                  "Aravis GigE cameras: inter-packet delay (GevSCPD)");
  cmd->add_flag("--ptp", a.ptp,
                "Aravis cameras: enable PTP (IEEE 1588); the rig is one clock once every camera "
                "is locked within --ptp-tolerance-us, else each camera is mapped onto the host's "
                "clock and the unlocked ones are named");
  cmd->add_option("--ptp-tolerance-us", a.ptp_tolerance_us,
                  "Aravis cameras: the largest offset from the PTP master a locked camera may "
                  "have")
      ->check(CLI::Range(0.001, 1e6))
      ->capture_default_str();
  cmd->add_option("--ptp-lock-timeout-s", a.ptp_lock_timeout_s,
                  "With --ptp: how long to wait for every camera to lock before capturing "
                  "without one clock")
      ->check(CLI::Range(0.0, 3600.0))
      ->capture_default_str();
  cmd->add_flag("--shared-clock", a.shared_clock,
                "Aravis cameras without PTP: their device clocks are one already (synchronised "
                "by other means, or Aravis' fake cameras, which stamp the host's wall clock)");
  cmd->add_flag("--chunks", a.chunks,
                "Aravis cameras: chunk data, each frame's timestamp and frame id from the camera "
                "(a frame dropped in the camera is then counted)");
  cmd->add_option("--action-lead-ms", a.action_lead_ms,
                  "--trigger action: how far ahead of its time each action command is sent")
      ->check(CLI::Range(1, 10000))
      ->capture_default_str();
}

void warn_of_receive_buffer_shortfalls(const SimRig& rig, const char* command) {
  const auto& cameras = rig.session->cameras();
  for (std::size_t i = 0; i < cameras.size() && i < rig.rig.rig.cameras.size(); ++i) {
    const std::string shortfall =
        drivers::aravis::socket_buffer_shortfall(rig.rig.rig.cameras[i].id, *cameras[i]);
    if (!shortfall.empty()) fmt::print(stderr, "{}: warning: {}\n", command, shortfall);
  }
}

SimRig open_sim_rig(const SimRigArgs& a, std::vector<pipeline::LosslessOptions> lossless,
                    std::vector<pipeline::LatestOptions> latest) {
  SimRig out;
  out.rig = load_rig_or_default(a.rig_path);
  pipeline::RigCameraOptions options;
  options.simulate = a.simulate;
  options.sim_path = a.sim_path;
  options.scene_path = a.scene_path;
  options.aravis = aravis_options(a);
  const bool tty = ::isatty(STDERR_FILENO) != 0;
  if (tty) {
    options.rendering = [](std::size_t done, std::size_t total) {
      std::fprintf(stderr, "\rrendering the sim cameras' images: %zu/%zu%s", done, total,
                   done == total ? "\n" : "");
    };
  }
  auto opened = pipeline::open_rig_cameras(out.rig.rig, out.rig.label, options);
  if (!opened && opened.error().where == "features") {
    throw BadInput("--feature: the rig has no aravis camera to set it on");
  }
  pipeline::RigCameras rc = value_or_bad_input(std::move(opened));
  out.driver = std::move(rc.sim);
  out.aravis = std::move(rc.aravis);
  out.v4l2 = std::move(rc.v4l2);
  std::vector<std::unique_ptr<drivers::Camera>> cameras = std::move(rc.cameras);
  out.settings.camera = camera_config(a);
  out.settings.buffers = a.buffers;
  out.settings.tolerance_ns = static_cast<std::int64_t>(a.tolerance_ms * 1e6);
  out.settings.deadline_ns = static_cast<std::int64_t>(a.deadline_ms * 1e6);
  out.settings.lossless = std::move(lossless);
  out.settings.latest = std::move(latest);
  out.settings.make_rig_trigger = pipeline::action_trigger_factory(out.aravis.get());
  out.settings.clock_lock_timeout =
      std::chrono::milliseconds(std::llround(a.ptp_lock_timeout_s * 1e3));
  out.session =
      value_or_bad_input(pipeline::CaptureSession::create(std::move(cameras), out.settings));
  // The sim's trigger generator drives the sim cameras; Aravis cameras wait for a real one.
  if (out.settings.camera.trigger.mode == drivers::TriggerMode::hardware && out.driver) {
    out.line = value_or_bad_input(out.driver->trigger_line(a.trigger_line));
  }
  return out;
}

RunTime run_with_progress(double seconds, const std::function<std::string(double)>& progress,
                          const std::function<bool()>& done) {
  g_interrupted.store(false);
  std::signal(SIGINT, on_interrupt);
  std::signal(SIGTERM, on_interrupt);
  const bool tty = ::isatty(STDERR_FILENO) != 0;
  const auto started = Clock::now();
  const auto until = started + std::chrono::duration<double>(seconds);
  auto next_progress = started;
  const auto progress_every = tty ? std::chrono::milliseconds(250) : std::chrono::seconds(1);
  while (Clock::now() < until && !g_interrupted.load() && !(done && done())) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    if (Clock::now() >= next_progress) {
      next_progress += progress_every;
      const double elapsed = std::chrono::duration<double>(Clock::now() - started).count();
      const std::string text = progress(elapsed);
      if (tty) {
        std::fprintf(stderr, "\r%s", text.c_str());
      } else {
        std::fprintf(stderr, "%s\n", text.c_str());
      }
    }
  }
  if (tty) std::fprintf(stderr, "\n");
  RunTime r;
  r.interrupted = g_interrupted.load();
  r.seconds = std::chrono::duration<double>(Clock::now() - started).count();
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);
  return r;
}

}  // namespace omnicap::cli
