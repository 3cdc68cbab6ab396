// omnicap record: run a rig's cameras through the frame ring into a take on disk (record/),
// with a progress line (sets, MB/s, free disk) and a summary at the end.

#include <sys/statvfs.h>

#include <cstdint>
#include <iostream>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include <fmt/core.h>
#include <nlohmann/json.hpp>

#include "cli.h"
#include "omnicap/config/rig.h"
#include "omnicap/record/recorder.h"
#include "omnicap/record/take_geometry.h"
#include "sim_rig.h"

namespace omnicap::cli {
namespace {

using json = nlohmann::json;

struct RecordArgs {
  SimRigArgs rig;
  double seconds = 10;
  std::string out;
  std::vector<std::string> shards;
  bool json = false;
  double chunk_ms = 100;
  double chunk_mb = 8;
  double split_mb = 0;
  double split_seconds = 0;
  double sync_ms = static_cast<double>(record::RecorderOptions{}.sync_ns) / 1e6;
  double sync_mb = static_cast<double>(record::RecorderOptions{}.sync_bytes) / 1e6;
  double write_queue_mib =
      static_cast<double>(record::RecorderOptions{}.write_queue_bytes) / (1 << 20);
  double max_write_mbps = 0;
  std::uint32_t backlog = 64;
  std::string compression = "none";
};

double mb(std::uint64_t bytes) {
  return static_cast<double>(bytes) / 1e6;
}

std::string progress_line(double elapsed, double total, const record::RecorderStats& s) {
  return fmt::format(
      "record {:5.1f}/{:.1f} s  sets {}  {:.1f} MB/s  free {:.2f} GB  lost {} sets{}", elapsed,
      total, s.sets_written, elapsed > 0 ? mb(s.bytes_written) / elapsed : 0.0,
      static_cast<double>(s.free_bytes) / 1e9, s.sets_lost_overflow + s.sets_lost_write,
      s.failed ? "  WRITING STOPPED: " + s.error : "");
}

json config_json(const RecordArgs& a, const pipeline::CaptureSettings& settings) {
  const auto& c = settings.camera;
  return {{"fps", c.frame_rate_hz},
          {"pixel_format", std::string(drivers::to_string(c.pixel_format))},
          {"exposure_us", c.exposure_us},
          {"gain_db", c.gain_db},
          {"gain_device_units", c.gain_device_units ? json(*c.gain_device_units) : json()},
          {"white_balance", !c.white_balance             ? json()
                            : c.white_balance->automatic ? json("auto")
                                                         : json(c.white_balance->temperature_k)},
          {"trigger", std::string(drivers::to_string(c.trigger.mode))},
          {"width", c.width},
          {"height", c.height},
          {"buffers", settings.buffers},
          {"tolerance_ns", settings.tolerance_ns},
          {"deadline_ns", settings.deadline_ns},
          {"chunk_ms", a.chunk_ms},
          {"chunk_mb", a.chunk_mb},
          {"split_mb", a.split_mb},
          {"split_seconds", a.split_seconds},
          {"sync_ms", a.sync_ms},
          {"sync_mb", a.sync_mb},
          {"write_queue_mib", a.write_queue_mib},
          {"compression", a.compression},
          {"shards", a.shards},
          {"sim", a.rig.sim_path},
          {"scene", a.rig.scene_path}};
}

void run_record(const RecordArgs& a) {
  if (!(a.seconds > 0)) throw BadInput(fmt::format("--seconds {}: must be positive", a.seconds));
  const auto compression = record::parse_compression(a.compression);
  if (!compression) {
    throw BadInput(fmt::format("--compression '{}': expected one of {}", a.compression,
                               record::kCompressionNames));
  }
  pipeline::LosslessOptions lossless;
  lossless.name = "recorder";
  lossless.backlog = a.backlog;
  SimRig sim = open_sim_rig(a.rig, {lossless});
  pipeline::CaptureSession& session = *sim.session;

  record::RecorderOptions o;
  o.take_dir = a.out;
  for (const auto& s : a.shards) o.shards.emplace_back(s);
  for (const auto& c : sim.rig.rig.cameras) o.camera_ids.push_back(c.id);
  o.chunk_ns = static_cast<std::int64_t>(a.chunk_ms * 1e6);
  o.chunk_bytes = static_cast<std::uint64_t>(a.chunk_mb * 1e6);
  o.split_bytes = static_cast<std::uint64_t>(a.split_mb * 1e6);
  o.split_ns = static_cast<std::int64_t>(a.split_seconds * 1e9);
  o.sync_ns = static_cast<std::int64_t>(a.sync_ms * 1e6);
  o.sync_bytes = static_cast<std::uint64_t>(a.sync_mb * 1e6);
  o.write_queue_bytes = static_cast<std::uint64_t>(a.write_queue_mib * (1 << 20));
  o.max_write_rate = a.max_write_mbps * 1e6;
  o.compression = *compression;
  o.geometry = record::rig_geometry(sim.rig.rig);
  o.library = std::string("omnicap ") + OMNICAP_VERSION;
  o.metadata.push_back(
      {"omnicap.rig", {{"file", sim.rig.label}, {"yaml", config::rig_to_yaml(sim.rig.rig)}}});
  o.metadata.push_back({"omnicap.config", {{"json", config_json(a, sim.settings).dump()}}});
  o.metadata.push_back(
      {"omnicap.software", {{"version", OMNICAP_VERSION}, {"tool", "omnicap record"}}});
  auto recorder = value_or_bad_input(record::Recorder::create(session.ring().lossless(0), o));

  value_or_bad_input(session.start());
  warn_of_receive_buffer_shortfalls(sim, "record");
  recorder->start();
  struct Stopper {
    drivers::sim::SimTriggerLine* line;
    pipeline::CaptureSession& session;
    void stop() {
      if (line != nullptr) line->stop();
      session.stop();
    }
    ~Stopper() { stop(); }
  } stopper{sim.line, session};
  if (sim.line != nullptr) value_or_bad_input(sim.line->start(a.rig.fps));

  const RunTime ran = run_with_progress(a.seconds, [&](double elapsed) {
    return progress_line(elapsed, a.seconds, recorder->stats());
  });
  stopper.stop();
  const auto finished = recorder->finish();
  if (!finished) throw CommandFailed(finished.error().message());
  const record::RecorderStats& s = *finished;
  const pipeline::RingStats st = session.ring().stats();
  std::uint64_t dropped = 0;
  for (const auto& c : st.cameras) dropped += c.id_gaps + c.overflow;
  struct statvfs v {};
  const double free_gb =
      ::statvfs(a.out.c_str(), &v) == 0 ? static_cast<double>(v.f_bavail) * v.f_frsize / 1e9 : 0;
  const double rate = ran.seconds > 0 ? mb(s.bytes_written) / ran.seconds : 0;
  if (a.json) {
    const json j = {{"take", a.out},
                    {"seconds", ran.seconds},
                    {"interrupted", ran.interrupted},
                    {"sets_written", s.sets_written},
                    {"frames_written", s.frames_written},
                    {"bytes_written", s.bytes_written},
                    {"compression", a.compression},
                    {"uncompressed_bytes", s.uncompressed_bytes},
                    {"mb_per_s", rate},
                    {"segments", s.segments},
                    {"sets_lost_overflow", s.sets_lost_overflow},
                    {"sets_lost_write", s.sets_lost_write},
                    {"shard_moves", s.shard_moves},
                    {"syncs", s.times.syncs},
                    {"write_queue_peak_bytes", s.queue_peak_bytes},
                    {"failed", s.failed},
                    {"error", s.error},
                    {"free_gb", free_gb},
                    {"sets_complete", st.sets_complete},
                    {"sets_incomplete", st.sets_incomplete},
                    {"frames_dropped_by_cameras", dropped}};
    std::cout << j.dump(2) << "\n";
  } else {
    fmt::print("record {}: {:.1f} s{} into {}\n", sim.rig.label, ran.seconds,
               ran.interrupted ? " (interrupted)" : "", a.out);
    fmt::print(
        "written: {} sets, {} frames, {:.1f} MB in {} segment(s), {:.1f} MB/s; {:.2f} GB "
        "free\n",
        s.sets_written, s.frames_written, mb(s.bytes_written), s.segments, rate, free_gb);
    fmt::print(
        "lost: {} sets dropped by the ring for the recorder, {} sets not written; {} "
        "frames dropped by the cameras; {} incomplete sets\n",
        s.sets_lost_overflow, s.sets_lost_write, dropped, st.sets_incomplete);
    if (!s.error.empty()) fmt::print("last error: {}\n", s.error);
  }
  if (s.failed) {
    throw CommandFailed("recording stopped early: " + s.error +
                        " (the take holds what was written before; `omnicap take info " + a.out +
                        "` says what was lost)");
  }
}

}  // namespace

void add_record_command(CLI::App& app) {
  auto a = std::make_shared<RecordArgs>();
  CLI::App* cmd = app.add_subcommand(
      "record",
      "Record the rig's cameras into a take: TAKE_DIR/seg-NNNNN.mcap (MCAP, every frame as "
      "delivered, CRC-checked), with a progress line and a summary. Ctrl-C stops early and "
      "closes the take. `record start NAME` and `record stop` drive a running omnicapd instead.");
  add_sim_rig_options(cmd, a->rig);
  cmd->add_option("--seconds", a->seconds, "How long to record")->capture_default_str();
  // Required unless a subcommand (start, stop: the daemon's) is given; checked in the callback.
  cmd->add_option("--out", a->out, "The take directory (created; never overwritten; required)");
  cmd->add_option("--shard", a->shards,
                  "Another directory (disk) for segments: SHARD/<take name>/ (repeatable)");
  cmd->add_flag("--json", a->json, "Print the summary as one JSON object");
  cmd->add_option("--chunk-ms", a->chunk_ms,
                  "Close a chunk after this long (the most a crash loses)")
      ->check(CLI::Range(1.0, 10000.0))
      ->capture_default_str();
  cmd->add_option("--chunk-mb", a->chunk_mb, "...or once it holds this many MB")
      ->check(CLI::Range(0.001, 1024.0))
      ->capture_default_str();
  cmd->add_option("--split-mb", a->split_mb, "Start a new segment past this size (0: never)")
      ->capture_default_str();
  cmd->add_option("--split-seconds", a->split_seconds,
                  "Start a new segment after this long (0: never)")
      ->capture_default_str();
  cmd->add_option("--sync-ms", a->sync_ms, "fdatasync this often (the power-loss bound)")
      ->check(CLI::Range(1.0, 3.6e6))
      ->capture_default_str();
  cmd->add_option("--sync-mb", a->sync_mb,
                  "...or once this many MB were written since the last (0: by time only)")
      ->check(CLI::Range(0.0, 1e7))
      ->capture_default_str();
  cmd->add_option("--write-queue-mib", a->write_queue_mib,
                  "Memory for chunks waiting for the disk, to ride out a stall (0: 4 chunks)")
      ->check(CLI::Range(0.0, 1e7))
      ->capture_default_str();
  cmd->add_option("--max-write-mbps", a->max_write_mbps,
                  "Write at most this many MB/s (a slow disk, for rehearsals; 0: no limit)")
      ->capture_default_str();
  cmd->add_option("--compression", a->compression,
                  "Compress each chunk: none, zstd (level 1) or lz4 (its frame format)")
      ->capture_default_str();
  cmd->add_option("--backlog", a->backlog, "Sets the ring holds for a recorder that falls behind")
      ->check(CLI::Range(1u, 100000u))
      ->capture_default_str();
  add_record_control_commands(*cmd);
  cmd->require_subcommand(0, 1);
  cmd->callback([a, cmd] {
    if (!cmd->get_subcommands().empty()) return;  // record start | stop ran already
    if (a->out.empty()) throw BadInput("record: --out TAKE_DIR is required");
    run_record(*a);
  });
}

}  // namespace omnicap::cli
