// omnicap capture: run a rig's cameras through the synchronized frame ring for a while and
// report what arrived, per camera and per set. Sim cameras (drivers/sim) and Aravis cameras
// (drivers/aravis: a rig camera's source: {driver: aravis, device: ID}, the id, serial or address
// `omnicap cameras` lists) and V4L2 cameras (drivers/v4l2: source: {driver: v4l2, device:
// /dev/videoN}) may be mixed in one rig (sim_rig.h).

#include <atomic>
#include <chrono>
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
#include "omnicap/drivers/sim/sim_driver.h"
#include "omnicap/pipeline/capture_session.h"
#include "rig_source.h"
#include "sim_rig.h"

namespace omnicap::cli {
namespace {

using json = nlohmann::json;

struct CaptureArgs {
  SimRigArgs rig;
  double seconds = 10;
  bool json = false;
  bool strict = false;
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

/// "clock": whether the ring grouped device times as one clock, and the cameras that were not
/// on it (their ids; "why" says what each reported).
json clock_json(const pipeline::ClockReport& clock) {
  json why = json::object();
  for (const auto& c : clock.cameras) {
    if (c.state.kind != drivers::ClockState::Kind::shared) why[c.id] = c.state.detail;
  }
  return {{"shared", clock.shared}, {"unlocked", clock.unlocked()}, {"why", why}};
}

std::string clock_line(const pipeline::ClockReport& clock) {
  if (clock.shared) return "clock: one clock (every camera's device time on the rig's)";
  return "clock: per camera (each camera's clock mapped onto the host's); not on one clock: " +
         clock.unlocked_text();
}

json stats_json(const CaptureArgs& a, const LoadedRig& rig, double seconds, bool interrupted,
                const pipeline::RingStats& st, const SetCounter& counter,
                const pipeline::CaptureSession& session) {
  const pipeline::TriggerStats triggers = session.trigger_stats();
  const pipeline::ClockReport& clock = session.clock();
  json cameras = json::array();
  for (std::size_t i = 0; i < st.cameras.size(); ++i) {
    const pipeline::CameraStats& c = st.cameras[i];
    json clock_of = json::object();
    if (i < clock.cameras.size()) {
      const drivers::ClockState& cs = clock.cameras[i].state;
      clock_of = {{"state", drivers::to_string(cs.kind)}, {"detail", cs.detail}};
      if (cs.offset_from_master_ns) {
        clock_of["offset_from_master_us"] = static_cast<double>(*cs.offset_from_master_ns) / 1e3;
      }
    }
    json camera = {{"id", c.id},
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
                   {"clock", clock_of},
                   {"buffers_high_water", c.buffers_high_water}};
    if (i < triggers.unanswered.size()) {
      camera["actions_unanswered"] = triggers.unanswered[i];
      camera["actions_late"] = triggers.late[i];
    }
    cameras.push_back(std::move(camera));
  }
  return {{"rig", rig.label},
          {"seconds", seconds},
          {"interrupted", interrupted},
          {"fps", a.rig.fps},
          {"trigger", a.rig.trigger},
          {"pixel_format", a.rig.pixel_format},
          {"triggers_sent", triggers.sent},
          {"triggers_failed", triggers.failed},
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
          {"clock", clock_json(clock)},
          {"synchronizer_cpu_ms", ms(st.synchronizer_cpu_ns)},
          {"cameras", cameras}};
}

void print_report(const LoadedRig& rig, double seconds, bool interrupted,
                  const pipeline::RingStats& st, const SetCounter& counter,
                  const pipeline::CaptureSession& session) {
  fmt::print("{} {}: {:.1f} s{}\n", "capture", rig.label, seconds,
             interrupted ? " (interrupted)" : "");
  fmt::print(
      "sets: {} complete, {} incomplete; {} from before every camera streamed, {} cut by the stop; "
      "{} over the skew tolerance, {} forced out\n",
      st.sets_complete, st.sets_incomplete, st.sets_cut_at_start, st.sets_cut_at_stop,
      st.sets_skew_exceeded, st.sets_forced);
  fmt::print("skew: p50 {:.1f} us, p99 {:.1f} us, max {:.1f} us\n", st.skew_p50_ns / 1e3,
             st.skew_p99_ns / 1e3, st.skew_max_ns / 1e3);
  fmt::print("{}\n", clock_line(session.clock()));
  fmt::print("recorder: {} sets taken in order, {} lost to overflow\n", counter.taken(),
             counter.lost());
  const pipeline::TriggerStats triggers = session.trigger_stats();
  for (std::size_t i = 0; i < triggers.unanswered.size() && i < st.cameras.size(); ++i) {
    if (triggers.unanswered[i] > 0) {
      fmt::print(
          "{}: {} of {} action commands not acknowledged (its action keys, or it is "
          "gone)\n",
          st.cameras[i].id, triggers.unanswered[i], triggers.sent);
    }
  }
  if (triggers.failed > 0) {
    fmt::print("triggers: {} could not be sent ({})\n", triggers.failed, triggers.last_error);
  }
  fmt::print("{:<10} {:>7} {:>7} {:>7} {:>5} {:>8} {:>8} {:>6} {:>8}\n", "camera", "frames",
             "in sets", "dropped", "late", "rejected", "missing", "errors", "offset_ms");
  for (const auto& c : st.cameras) {
    fmt::print("{:<10} {:>7} {:>7} {:>7} {:>5} {:>8} {:>8} {:>6} {:>8.3f}{}\n", c.id, c.frames,
               c.in_sets, dropped(c), c.late, c.rejected, c.missing_in_sets, c.errors,
               ms(c.clock_offset_ns), c.last_error.empty() ? "" : "  " + c.last_error);
  }
}

void run_capture(const CaptureArgs& a) {
  if (!(a.seconds > 0)) throw BadInput(fmt::format("--seconds {}: must be positive", a.seconds));
  SimRig sim = open_sim_rig(a.rig, {pipeline::LosslessOptions{}});
  const LoadedRig& rig = sim.rig;
  pipeline::CaptureSession* session = sim.session.get();
  drivers::sim::SimTriggerLine* line = sim.line;
  value_or_bad_input(session->start());
  warn_of_receive_buffer_shortfalls(sim, "capture");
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
  if (line != nullptr) value_or_bad_input(line->start(a.rig.fps));

  const RunTime ran = run_with_progress(a.seconds, [&](double elapsed) {
    return progress_line(elapsed, a.seconds, session->ring().stats());
  });
  const bool interrupted = ran.interrupted;
  const double seconds = ran.seconds;
  stopper.stop();

  const pipeline::RingStats st = session->ring().stats();
  if (a.json) {
    std::cout << stats_json(a, rig, seconds, interrupted, st, counter, *session).dump(2) << "\n";
  } else {
    print_report(rig, seconds, interrupted, st, counter, *session);
  }
  if (counter.out_of_order() > 0) {
    throw CommandFailed(
        fmt::format("the recorder saw {} sets out of order (a bug)", counter.out_of_order()));
  }
  if (a.strict) {
    std::uint64_t drops = 0;
    for (const auto& c : st.cameras) drops += dropped(c) + c.late + c.rejected;
    std::uint64_t unanswered = 0;
    for (std::uint64_t n : session->trigger_stats().unanswered) unanswered += n;
    if (st.sets_incomplete > 0 || drops > 0 || counter.lost() > 0 || unanswered > 0) {
      throw CommandFailed(fmt::format(
          "--strict: {} incomplete sets, {} frames dropped, late or rejected, {} sets lost, {} "
          "action commands not acknowledged",
          st.sets_incomplete, drops, counter.lost(), unanswered));
    }
    if (session->clock().ptp && !session->clock().shared) {
      throw CommandFailed("--strict: the rig was not on one clock: " +
                          session->clock().unlocked_text());
    }
  }
}

}  // namespace

void add_capture_command(CLI::App& app) {
  auto a = std::make_shared<CaptureArgs>();
  CLI::App* cmd = app.add_subcommand(
      "capture",
      "Run the rig's cameras through the synchronized frame ring and report per-camera and "
      "per-set statistics (sim, aravis and v4l2 cameras). Ctrl-C stops early and still reports.");
  add_sim_rig_options(cmd, a->rig);
  cmd->add_option("--seconds", a->seconds, "How long to capture")->capture_default_str();
  cmd->add_flag("--json", a->json, "Print the statistics as one JSON object");
  cmd->add_flag("--strict", a->strict,
                "Exit 1 when any set was incomplete, any frame dropped, late or rejected, any "
                "action command unanswered, or (--ptp) the rig not on one clock");
  cmd->callback([a] { run_capture(*a); });
}

}  // namespace omnicap::cli
