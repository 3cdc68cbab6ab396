// omnicap capture: run a rig's cameras through the synchronized frame ring for a while and
// report what arrived, per camera and per set. Sim cameras (drivers/sim) and Aravis cameras
// (drivers/aravis: a rig camera's source: {driver: aravis, device: ID}, the id, serial or address
// `omnicap cameras` lists) may be mixed in one rig; V4L2 cameras are refused by name until their
// driver comes.

#include <unistd.h>

#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdint>
#include <cstdio>
#include <iostream>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include <fmt/core.h>
#include <nlohmann/json.hpp>

#include "cli.h"
#include "omnicap/config/sim_setup.h"
#include "omnicap/drivers/aravis/aravis_driver.h"
#include "omnicap/drivers/sim/sim_driver.h"
#include "omnicap/pipeline/capture_session.h"
#include "rig_source.h"

namespace omnicap::cli {
namespace {

using json = nlohmann::json;
using Clock = std::chrono::steady_clock;

std::atomic<bool> g_interrupted{false};

extern "C" void on_interrupt(int /*signal*/) {
  g_interrupted.store(true);
}

struct CaptureArgs {
  std::string rig_path;
  std::string sim_path;
  std::string scene_path;
  double seconds = 10;
  bool json = false;
  bool strict = false;
  bool simulate = false;
  double fps = 30;
  std::string pixel_format = "Mono8";
  double exposure_us = 0;  // 0: half a frame, at most 10 ms
  double gain_db = 0;
  std::string trigger = "free-running";
  int trigger_line = 0;
  std::string trigger_edge = "rising";
  int width = 0;
  int height = 0;
  std::uint32_t buffers = 32;
  double tolerance_ms = 0;
  double deadline_ms = 0;
  std::vector<std::string> features;  // Aravis: NAME=VALUE, set on every Aravis camera
  int packet_size = 0;
  std::int64_t packet_delay_ns = 0;
};

/// The lossless consumer of the capture (the recorder's place until there is one): takes every
/// set in order, checks the order, and lets the frames go.
class SetCounter {
 public:
  explicit SetCounter(pipeline::LosslessConsumer& consumer) : consumer_(consumer) {}

  void run() {
    while (true) {
      auto delivery = consumer_.pop_wait(std::chrono::milliseconds(100));
      if (!delivery) {
        if (consumer_.closed()) return;
        continue;
      }
      lost_.fetch_add(delivery->lost_before, std::memory_order_relaxed);
      const std::uint64_t seq = delivery->set->sequence();
      if (taken_.load(std::memory_order_relaxed) > 0 && seq <= last_) {
        out_of_order_.fetch_add(1, std::memory_order_relaxed);
      }
      last_ = seq;
      taken_.fetch_add(1, std::memory_order_relaxed);
    }
  }
  [[nodiscard]] std::uint64_t taken() const { return taken_.load(); }
  [[nodiscard]] std::uint64_t lost() const { return lost_.load(); }
  [[nodiscard]] std::uint64_t out_of_order() const { return out_of_order_.load(); }

 private:
  pipeline::LosslessConsumer& consumer_;
  std::uint64_t last_ = 0;
  std::atomic<std::uint64_t> taken_{0};
  std::atomic<std::uint64_t> lost_{0};
  std::atomic<std::uint64_t> out_of_order_{0};
};

/// Frames a camera should have delivered and did not: frame-id gaps (lost in the camera, on the
/// link, in the driver, or for want of a buffer) and frames dropped at the ring's hand-off.
std::uint64_t dropped(const pipeline::CameraStats& c) {
  return c.id_gaps + c.overflow;
}

double ms(std::int64_t ns) {
  return static_cast<double>(ns) / 1e6;
}

std::string progress_line(double elapsed, double total, const pipeline::RingStats& st) {
  std::uint64_t drops = 0;
  std::uint64_t late = 0;
  for (const auto& c : st.cameras) {
    drops += dropped(c);
    late += c.late;
  }
  return fmt::format(
      "capture {:5.1f}/{:.1f} s  sets {} complete, {} incomplete  skew p99 {:.3f} ms  dropped {}  "
      "late {}",
      elapsed, total, st.sets_complete, st.sets_incomplete, ms(st.skew_p99_ns), drops, late);
}

drivers::CameraConfig camera_config(const CaptureArgs& a) {
  drivers::CameraConfig c;
  c.width = a.width;
  c.height = a.height;
  c.pixel_format = value_or_bad_input(drivers::parse_pixel_format(a.pixel_format));
  c.frame_rate_hz = a.fps;
  c.exposure_us = a.exposure_us > 0 ? a.exposure_us : std::min(10000.0, 0.5e6 / a.fps);
  c.gain_db = a.gain_db;
  c.trigger.mode = a.trigger == "software"   ? drivers::TriggerMode::software
                   : a.trigger == "hardware" ? drivers::TriggerMode::hardware
                                             : drivers::TriggerMode::free_running;
  c.trigger.line = a.trigger_line;
  c.trigger.edge =
      a.trigger_edge == "falling" ? drivers::TriggerEdge::falling : drivers::TriggerEdge::rising;
  return c;
}

json stats_json(const CaptureArgs& a, const LoadedRig& rig, double seconds, bool interrupted,
                const pipeline::RingStats& st, const SetCounter& counter, std::uint64_t triggers) {
  json cameras = json::array();
  for (const auto& c : st.cameras) {
    cameras.push_back({{"id", c.id},
                       {"frames", c.frames},
                       {"dropped", dropped(c)},
                       {"late", c.late},
                       {"in_sets", c.in_sets},
                       {"missing_in_sets", c.missing_in_sets},
                       {"edge_sets", c.edge_sets},
                       {"id_gaps", c.id_gaps},
                       {"driver_lost", c.driver_lost},
                       {"overflow", c.overflow},
                       {"rejected", c.rejected},
                       {"errors", c.errors},
                       {"disconnects", c.disconnects},
                       {"reconnects", c.reconnects},
                       {"clock_offset_ms", ms(c.clock_offset_ns)},
                       {"buffers_high_water", c.buffers_high_water}});
  }
  return {{"rig", rig.label},
          {"seconds", seconds},
          {"interrupted", interrupted},
          {"fps", a.fps},
          {"trigger", a.trigger},
          {"pixel_format", a.pixel_format},
          {"triggers_sent", triggers},
          {"sets_complete", st.sets_complete},
          {"sets_incomplete", st.sets_incomplete},
          {"sets_cut_at_start", st.sets_cut_at_start},
          {"sets_cut_at_stop", st.sets_cut_at_stop},
          {"sets_skew_exceeded", st.sets_skew_exceeded},
          {"sets_forced", st.sets_forced},
          {"sets_recorded", counter.taken()},
          {"sets_lost_by_recorder", counter.lost()},
          {"skew_us",
           {{"p50", st.skew_p50_ns / 1e3},
            {"p99", st.skew_p99_ns / 1e3},
            {"max", st.skew_max_ns / 1e3}}},
          {"synchronizer_cpu_ms", ms(st.synchronizer_cpu_ns)},
          {"cameras", cameras}};
}

void print_report(const LoadedRig& rig, double seconds, bool interrupted,
                  const pipeline::RingStats& st, const SetCounter& counter) {
  fmt::print("{} {}: {:.1f} s{}\n", "capture", rig.label, seconds,
             interrupted ? " (interrupted)" : "");
  fmt::print(
      "sets: {} complete, {} incomplete; {} from before every camera streamed, {} cut by the stop; "
      "{} over the skew tolerance, {} forced out\n",
      st.sets_complete, st.sets_incomplete, st.sets_cut_at_start, st.sets_cut_at_stop,
      st.sets_skew_exceeded, st.sets_forced);
  fmt::print("skew: p50 {:.1f} us, p99 {:.1f} us, max {:.1f} us\n", st.skew_p50_ns / 1e3,
             st.skew_p99_ns / 1e3, st.skew_max_ns / 1e3);
  fmt::print("recorder: {} sets taken in order, {} lost to overflow\n", counter.taken(),
             counter.lost());
  fmt::print("{:<10} {:>7} {:>7} {:>7} {:>5} {:>8} {:>8} {:>6} {:>8}\n", "camera", "frames",
             "in sets", "dropped", "late", "rejected", "missing", "errors", "offset_ms");
  for (const auto& c : st.cameras) {
    fmt::print("{:<10} {:>7} {:>7} {:>7} {:>5} {:>8} {:>8} {:>6} {:>8.3f}{}\n", c.id, c.frames,
               c.in_sets, dropped(c), c.late, c.rejected, c.missing_in_sets, c.errors,
               ms(c.clock_offset_ns), c.last_error.empty() ? "" : "  " + c.last_error);
  }
}

/// The Aravis options of the command line: --feature NAME=VALUE (in order), stream tuning.
drivers::aravis::AravisOptions aravis_options(const CaptureArgs& a) {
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
  return o;
}

void run_capture(const CaptureArgs& a) {
  if (!(a.seconds > 0)) throw BadInput(fmt::format("--seconds {}: must be positive", a.seconds));
  LoadedRig rig = load_rig_or_default(a.rig_path);
  bool any_sim = false;
  bool any_aravis = false;
  for (std::size_t i = 0; i < rig.rig.cameras.size(); ++i) {
    config::CameraSpec& c = rig.rig.cameras[i];
    if (a.simulate) c.source = {config::Driver::sim, ""};  // a rehearsal of the real rig
    if (c.source.driver == config::Driver::v4l2) {
      throw BadInput(fmt::format(
          "{}: cameras[{}] ({}): driver {} cannot be captured from yet (sim and aravis cameras "
          "can; --simulate runs every camera of the rig on the sim)",
          rig.label, i, c.id, config::to_string(c.source.driver)));
    }
    any_sim = any_sim || c.source.driver == config::Driver::sim;
    any_aravis = any_aravis || c.source.driver == config::Driver::aravis;
  }
  if (!a.features.empty() && !any_aravis) {
    throw BadInput("--feature: the rig has no aravis camera to set it on");
  }
  std::unique_ptr<drivers::sim::SimDriver> driver;
  if (any_sim) {
    config::SimSetup setup;
    if (!a.sim_path.empty()) {
      setup = value_or_bad_input(config::load_sim_setup_file(a.sim_path));
      value_or_bad_input(config::check_sim_setup(setup, rig.rig, a.sim_path));
    }
    const std::string scene_path = !a.scene_path.empty() ? a.scene_path : setup.scene.string();
    config::Scene scene = scene_path.empty()
                              ? value_or_bad_input(config::default_scene())
                              : value_or_bad_input(config::load_scene_file(scene_path));
    driver = value_or_bad_input(drivers::sim::SimDriver::create(rig.rig, scene, setup));
  }
  std::unique_ptr<drivers::aravis::AravisDriver> aravis;
  if (any_aravis) {
    aravis = value_or_bad_input(drivers::aravis::AravisDriver::create(aravis_options(a)));
  }

  // Render what the sim cameras film before the clock starts (seconds for a 16-camera rig).
  const bool tty = ::isatty(STDERR_FILENO) != 0;
  const std::size_t n = rig.rig.cameras.size();
  if (driver) {
    for (std::size_t i = 0; i < n; ++i) {
      if (rig.rig.cameras[i].source.driver != config::Driver::sim) continue;
      if (tty) std::fprintf(stderr, "\rrendering the sim cameras' images: %zu/%zu", i + 1, n);
      value_or_bad_input(driver->images(i));
    }
    if (tty) std::fprintf(stderr, "\n");
  }

  // The cameras in ring order, each from its own driver.
  std::vector<drivers::CameraInfo> sim_infos;
  if (driver) sim_infos = value_or_bad_input(driver->discover());
  std::vector<std::unique_ptr<drivers::Camera>> cameras;
  for (std::size_t i = 0; i < n; ++i) {
    const config::CameraSpec& c = rig.rig.cameras[i];
    const std::string where = fmt::format("{}: cameras[{}] ({})", rig.label, i, c.id);
    if (c.source.driver == config::Driver::aravis) {
      auto info = aravis->find(c.source.device);
      if (!info) throw BadInput(where + ": " + info.error().message());
      auto camera = aravis->create(*info);
      if (!camera) throw BadInput(where + ": " + camera.error().message());
      cameras.push_back(std::move(*camera));
      continue;
    }
    for (const drivers::CameraInfo& info : sim_infos) {
      if (info.device == c.id) cameras.push_back(value_or_bad_input(driver->create(info)));
    }
  }
  pipeline::CaptureSettings settings;
  settings.camera = camera_config(a);
  settings.buffers = a.buffers;
  settings.tolerance_ns = static_cast<std::int64_t>(a.tolerance_ms * 1e6);
  settings.deadline_ns = static_cast<std::int64_t>(a.deadline_ms * 1e6);
  settings.lossless.push_back({});
  auto session = value_or_bad_input(pipeline::CaptureSession::create(std::move(cameras), settings));

  g_interrupted.store(false);
  std::signal(SIGINT, on_interrupt);
  std::signal(SIGTERM, on_interrupt);
  drivers::sim::SimTriggerLine* line = nullptr;
  // The sim's trigger generator drives the sim cameras; Aravis cameras wait for a real one.
  if (settings.camera.trigger.mode == drivers::TriggerMode::hardware && driver) {
    line = value_or_bad_input(driver->trigger_line(a.trigger_line));
  }
  value_or_bad_input(session->start());
  // Started: the ring closes the consumer when it stops (sets wait in its queue meanwhile).
  SetCounter counter(session->ring().lossless(0));
  std::thread consumer([&] { counter.run(); });
  // However this function leaves, the trigger, the cameras and the ring stop and the consumer
  // ends (a joinable thread must not be destroyed).
  struct Stopper {
    drivers::sim::SimTriggerLine*& line;
    pipeline::CaptureSession& session;
    std::thread& consumer;
    void stop() {
      if (line != nullptr) line->stop();
      session.stop();
      if (consumer.joinable()) consumer.join();
    }
    ~Stopper() { stop(); }
  } stopper{line, *session, consumer};
  if (line != nullptr) value_or_bad_input(line->start(a.fps));

  const auto started = Clock::now();
  const auto until = started + std::chrono::duration<double>(a.seconds);
  auto next_progress = started;
  const auto progress_every = tty ? std::chrono::milliseconds(250) : std::chrono::seconds(1);
  while (Clock::now() < until && !g_interrupted.load()) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    if (Clock::now() >= next_progress) {
      next_progress += progress_every;
      const double elapsed = std::chrono::duration<double>(Clock::now() - started).count();
      const std::string line_text = progress_line(elapsed, a.seconds, session->ring().stats());
      if (tty) {
        std::fprintf(stderr, "\r%s", line_text.c_str());
      } else {
        std::fprintf(stderr, "%s\n", line_text.c_str());
      }
    }
  }
  if (tty) std::fprintf(stderr, "\n");
  const bool interrupted = g_interrupted.load();
  const double seconds = std::chrono::duration<double>(Clock::now() - started).count();
  stopper.stop();
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);

  const pipeline::RingStats st = session->ring().stats();
  if (a.json) {
    std::cout
        << stats_json(a, rig, seconds, interrupted, st, counter, session->triggers_sent()).dump(2)
        << "\n";
  } else {
    print_report(rig, seconds, interrupted, st, counter);
  }
  if (counter.out_of_order() > 0) {
    throw std::runtime_error(
        fmt::format("the recorder saw {} sets out of order (a bug)", counter.out_of_order()));
  }
  if (a.strict) {
    std::uint64_t drops = 0;
    for (const auto& c : st.cameras) drops += dropped(c) + c.late + c.rejected;
    if (st.sets_incomplete > 0 || drops > 0 || counter.lost() > 0) {
      throw std::runtime_error(fmt::format(
          "--strict: {} incomplete sets, {} frames dropped, late or rejected, {} sets lost",
          st.sets_incomplete, drops, counter.lost()));
    }
  }
}

}  // namespace

void add_capture_command(CLI::App& app) {
  auto a = std::make_shared<CaptureArgs>();
  CLI::App* cmd = app.add_subcommand(
      "capture",
      "Run the rig's cameras through the synchronized frame ring and report per-camera and "
      "per-set statistics (sim and aravis cameras). Ctrl-C stops early and still reports.");
  cmd->add_option("--rig", a->rig_path, "Rig file (default: the built-in sim16)");
  cmd->add_option("--seconds", a->seconds, "How long to capture")->capture_default_str();
  cmd->add_flag("--json", a->json, "Print the statistics as one JSON object");
  cmd->add_flag("--simulate", a->simulate,
                "Run every camera of the rig on the sim, whatever its driver (a rehearsal)");
  cmd->add_flag("--strict", a->strict,
                "Exit 1 when any set was incomplete or any frame dropped, late or rejected");
  cmd->add_option("--sim", a->sim_path,
                  "Sim setup file: scene, clocks, noise, faults (docs/sim-format.md)");
  cmd->add_option("--scene", a->scene_path,
                  "Scene the sim cameras film (default: the sim file's, else built-in indoor)");
  cmd->add_option("--fps", a->fps, "Frame rate (triggered: the trigger rate)")
      ->check(CLI::Range(0.01, 1000.0))
      ->capture_default_str();
  cmd->add_option("--pixel-format", a->pixel_format, "Mono8, Mono16, RGB8 or BayerRG8")
      ->check(CLI::IsMember({"Mono8", "Mono16", "RGB8", "BayerRG8"}))
      ->capture_default_str();
  cmd->add_option("--exposure-us", a->exposure_us,
                  "Exposure (default: half a frame, at most 10000 us)");
  cmd->add_option("--gain-db", a->gain_db, "Gain")->capture_default_str();
  cmd->add_option("--trigger", a->trigger, "free-running, software or hardware")
      ->check(CLI::IsMember({"free-running", "software", "hardware"}))
      ->capture_default_str();
  cmd->add_option("--trigger-line", a->trigger_line, "Hardware trigger input line")
      ->capture_default_str();
  cmd->add_option("--trigger-edge", a->trigger_edge, "rising or falling")
      ->check(CLI::IsMember({"rising", "falling"}))
      ->capture_default_str();
  cmd->add_option("--width", a->width, "Image width (default: the sensor's)");
  cmd->add_option("--height", a->height, "Image height (default: the sensor's)");
  cmd->add_option("--buffers", a->buffers, "Buffers per camera")
      ->check(CLI::Range(2u, 4096u))
      ->capture_default_str();
  cmd->add_option("--tolerance-ms", a->tolerance_ms,
                  "Grouping tolerance (default: min(2 ms, a quarter frame))");
  cmd->add_option("--deadline-ms", a->deadline_ms,
                  "How long a set waits for a missing camera (default: max(100 ms, 3 frames))");
  cmd->add_option("--feature", a->features,
                  "Aravis cameras: set a GenICam feature, NAME=VALUE (repeatable, in order, after "
                  "the standard ones)");
  cmd->add_option("--packet-size", a->packet_size,
                  "Aravis GigE cameras: GVSP packet size in bytes (default: the camera's)");
  cmd->add_option("--packet-delay-ns", a->packet_delay_ns,
                  "Aravis GigE cameras: inter-packet delay (GevSCPD)");
  cmd->callback([a] { run_capture(*a); });
}

}  // namespace omnicap::cli
