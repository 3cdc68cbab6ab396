// omnicap take info|verify|recover|export TAKE: what a recorded take holds, whether every CRC
// holds, the repair of a take left open or damaged, and its frames as PNG or FFV1 (record/).

#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <iostream>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>

#include <fmt/core.h>
#include <nlohmann/json.hpp>

#include "cli.h"
#include "json_text.h"
#include "omnicap/record/export.h"
#include "omnicap/record/take.h"

namespace omnicap::cli {
namespace {

using json = nlohmann::ordered_json;
namespace fs = std::filesystem;

struct TakeArgs {
  std::string take;
  std::vector<std::string> shards;  // folders of the take's segments on other disks
  bool json = false;
  // export
  std::string out;
  std::int64_t set = -1;
  std::int64_t from = -1;
  std::int64_t to = -1;
  bool ffv1 = false;
  bool demosaic = false;
};

record::TakeLocation location(const TakeArgs& a) {
  return {a.take, {a.shards.begin(), a.shards.end()}};
}

void print_warnings(const std::vector<std::string>& warnings) {
  for (const auto& w : warnings) std::cerr << "omnicap: warning: " << w << "\n";
}

record::TakeReport inspect(const TakeArgs& a) {
  record::TakeReport t = value_or_bad_input(record::inspect_take(location(a)));
  // A folder with neither the take's manifest nor a segment is not a take (a typo, the parent
  // folder): refused, not reported as an empty take.
  std::error_code ec;
  if (t.segments.empty() &&
      !std::filesystem::exists(std::filesystem::path(a.take) / record::kManifestFile, ec)) {
    throw BadInput(fmt::format("{}: not a take: it has no {} and no segments (seg-*.mcap)", a.take,
                               record::kManifestFile));
  }
  print_warnings(t.warnings);
  return t;
}

json optional_json(const std::optional<std::uint64_t>& v) {
  return v ? json(*v) : json(nullptr);
}

json summary_json(const std::optional<record::TakeSummary>& s) {
  if (!s) return nullptr;
  json cameras = json::array();
  for (const auto& c : s->per_camera) {
    json by_status = json::object();
    for (const auto& [status, n] : c.by_status) by_status[status] = n;
    cameras.push_back({{"camera", c.camera},
                       {"frames", c.frames},
                       {"missing", c.missing},
                       {"by_status", by_status}});
  }
  return {{"sets", s->sets},
          {"frames", s->frames},
          {"cameras", s->cameras},
          {"frames_lost", s->frames_lost},
          {"sets_lost", s->sets_lost},
          {"sets_lost_overflow", s->sets_lost_overflow},
          {"sets_lost_write", s->sets_lost_write},
          {"first_sequence", s->first_sequence},
          {"last_sequence", s->last_sequence},
          {"duration_s", s->duration_s},
          {"recording_s", s->recording_s},
          {"segments", s->segments},
          {"bytes", s->bytes},
          {"per_camera", cameras}};
}

void print_summary(const record::TakeReport& t) {
  const std::optional<record::TakeSummary>& s = t.summary ? t.summary : t.manifest_summary;
  if (!s) {
    if (t.recoveries.empty()) {
      fmt::print("summary: none (the take was not closed cleanly: `omnicap take recover`)\n");
    } else {
      fmt::print("summary: none (the take was not closed cleanly; recovered {} by {})\n",
                 t.recoveries.back().when, t.recoveries.back().software);
    }
    return;
  }
  fmt::print(
      "summary{}: {} sets ({}..{}), {} frames, {:.2f} s of take in {:.2f} s of recording; lost {} "
      "sets ({} the ring dropped, {} not written), {} camera frames\n",
      t.summary ? "" : " (take.json's copy: the segment that held it is damaged or gone)", s->sets,
      s->first_sequence, s->last_sequence, s->frames, s->duration_s, s->recording_s, s->sets_lost,
      s->sets_lost_overflow, s->sets_lost_write, s->frames_lost);
  for (const auto& c : s->per_camera) {
    std::string statuses;
    for (const auto& [status, n] : c.by_status) statuses += fmt::format(", {} {}", n, status);
    fmt::print("  {}: {} frames, {} missing{}\n", c.camera, c.frames, c.missing, statuses);
  }
}

void run_info(const TakeArgs& a) {
  const record::TakeReport t = inspect(a);
  const double seconds =
      t.last_time_ns > t.first_time_ns ? (t.last_time_ns - t.first_time_ns) / 1e9 : 0;
  if (a.json) {
    json segs = json::array();
    for (const auto& s : t.segments) {
      segs.push_back({{"file", s.file.string()},
                      {"missing", s.missing},
                      {"partial", s.partial},
                      {"complete", s.complete},
                      {"bytes", s.bytes},
                      {"chunks", s.chunks},
                      {"sets", s.sets},
                      {"frames", s.frames},
                      {"first_set", optional_json(s.first_set)},
                      {"last_set", optional_json(s.last_set)},
                      {"crc_errors", s.crc_errors},
                      {"expected_sets", optional_json(s.expected_sets)},
                      {"expected_frames", optional_json(s.expected_frames)},
                      {"lost_sets", s.lost_sets},
                      {"lost_frames", s.lost_frames},
                      {"problems", s.problems}});
    }
    json events = json::array();
    for (const auto& e : t.events) events.push_back(json::parse(e));
    json meta = json::object();
    for (const auto& [name, kv] : t.metadata) {
      json m = json::object();
      for (const auto& [k, v] : kv) m[k] = v;
      meta[name] = m;
    }
    json recoveries = json::array();
    for (const auto& r : t.recoveries) recoveries.push_back(json::parse(record::recovery_json(r)));
    const json j = {{"take", t.dir.string()},
                    {"ok", t.ok},
                    {"cameras", t.cameras},
                    {"sets", t.sets},
                    {"sets_expected", t.sets_expected},
                    {"sets_lost_in_files", t.sets_lost_in_files},
                    {"frames", t.frames},
                    {"incomplete_sets", t.incomplete_sets},
                    {"seconds", seconds},
                    {"bytes", t.bytes},
                    {"crc_errors", t.crc_errors + t.crc_errors_recovered},
                    {"crc_errors_now", t.crc_errors},
                    {"lost", t.lost},
                    {"lost_in_sets", t.lost_in_sets},
                    {"sets_lost_by_recorder", t.sets_lost_by_recorder},
                    {"lost_in_damage", t.lost_in_damage},
                    {"segments", segs},
                    {"events", events},
                    {"summary", summary_json(t.summary ? t.summary : t.manifest_summary)},
                    {"summary_from", t.summary            ? json("segment")
                                     : t.manifest_summary ? json("take.json")
                                                          : json(nullptr)},
                    {"recoveries", recoveries},
                    {"metadata", meta},
                    {"problems", t.problems},
                    {"warnings", t.warnings}};
    std::cout << json_text(j, 2) << "\n";
    return;
  }
  fmt::print("take {}: {} cameras, {} sets, {} frames, {:.2f} s, {:.1f} MB in {} segment(s)\n",
             t.dir.string(), t.cameras.size(), t.sets, t.frames, seconds, t.bytes / 1e6,
             t.segments.size());
  fmt::print(
      "lost: {} frames ({} missing from recorded sets, {} sets the recorder lost, {} sets and {} "
      "frames recorded but not in the files); {} incomplete sets; {} CRC errors ({} now)\n",
      t.lost, t.lost_in_sets, t.sets_lost_by_recorder, t.sets_lost_in_files, t.lost_in_damage,
      t.incomplete_sets, t.crc_errors + t.crc_errors_recovered, t.crc_errors);
  for (const auto& s : t.segments) {
    const char* state = s.missing    ? "  (missing)"
                        : s.partial  ? "  (open: .partial)"
                        : s.complete ? ""
                                     : "  (damaged)";
    fmt::print("  {}: {} sets ({}..{}), {} frames, {} chunks, {:.1f} MB{}{}\n",
               s.file.filename().string(), s.sets, s.first_set ? std::to_string(*s.first_set) : "-",
               s.last_set ? std::to_string(*s.last_set) : "-", s.frames, s.chunks, s.bytes / 1e6,
               s.lost_sets > 0 ? fmt::format(", {} sets lost", s.lost_sets) : "", state);
  }
  print_summary(t);
  for (const auto& r : t.recoveries) {
    fmt::print("recovered {} by {}:", r.when, r.software);
    for (const auto& s : r.segments) {
      fmt::print(" {} kept {} sets, lost {} sets ({} frames, {} bytes);", s.file, s.kept_sets,
                 s.lost_sets, s.lost_frames, s.dropped_bytes);
    }
    fmt::print("\n");
  }
  for (const auto& [name, kv] : t.metadata) fmt::print("metadata {}: {} keys\n", name, kv.size());
  for (const auto& e : t.events) fmt::print("event: {}\n", e);
  for (const auto& p : t.problems) fmt::print("problem: {}\n", p);
}

void run_verify(const TakeArgs& a) {
  const record::TakeReport t = inspect(a);
  if (a.json) {
    const json j = {{"ok", t.ok},
                    {"sets", t.sets},
                    {"frames", t.frames},
                    {"cameras", t.cameras.size()},
                    {"crc_errors", t.crc_errors + t.crc_errors_recovered},
                    {"lost", t.lost}};
    std::cout << json_text(j) << "\n";
  } else {
    fmt::print("{}: {}: {} sets, {} frames, {} cameras, {} CRC errors, {} frames lost\n",
               t.dir.string(), t.ok ? "ok" : "NOT OK", t.sets, t.frames, t.cameras.size(),
               t.crc_errors + t.crc_errors_recovered, t.lost);
  }
  for (const auto& p : t.problems) std::cerr << "omnicap: " << p << "\n";
  if (!t.ok) {
    std::cout.flush();
    // Recover helps while a segment is open or damaged; after it, what is gone stays gone.
    const bool repairable = std::any_of(t.segments.begin(), t.segments.end(),
                                        [](const auto& s) { return !s.missing && !s.complete; });
    std::string why = "the take is not whole (see above)";
    if (repairable) {
      why = "the take is not whole (see above; `omnicap take recover` rebuilds what can be read)";
    } else if (t.sets_lost_in_files > 0) {
      why = fmt::format("the take is not whole: {} of the {} sets recorded are not in its files",
                        t.sets_lost_in_files, t.sets_expected);
    }
    throw CommandFailed(a.take + ": " + why);
  }
}

void run_recover(const TakeArgs& a) {
  const record::RecoverReport r = value_or_bad_input(
      record::recover_take(location(a), std::string("omnicap ") + OMNICAP_VERSION));
  json segs = json::array();
  for (const auto& s : r.segments) {
    json damage = json::array();
    for (const auto& d : s.damage) {
      damage.push_back({{"offset", d.offset}, {"length", d.length}, {"reason", d.reason}});
    }
    segs.push_back({{"file", s.file.string()},
                    {"action", s.action},
                    {"recovered", s.recovered.string()},
                    {"kept_original", s.kept_original.string()},
                    {"kept_sets", s.kept_sets},
                    {"kept_frames", s.kept_frames},
                    {"first_set", optional_json(s.first_set)},
                    {"last_set", optional_json(s.last_set)},
                    {"lost_bytes", s.lost_bytes},
                    {"zero_padding", s.zero_padding},
                    {"damaged_chunks", s.damaged_chunks},
                    {"lost_frames", s.lost_frames},
                    {"lost_sets", s.lost_sets},
                    {"expected_sets", optional_json(s.expected_sets)},
                    {"damage", damage}});
  }
  json removed = json::array();
  for (const auto& f : r.removed) removed.push_back(f.string());
  if (a.json) {
    std::cout << json_text(json{{"take", a.take}, {"segments", segs}, {"removed", removed}}, 2)
              << "\n";
    return;
  }
  for (const auto& s : r.segments) {
    fmt::print("{}: {}", s.file.filename().string(), s.action);
    if (s.action == "recovered") {
      fmt::print(
          ": kept {} sets ({}..{}), {} frames; lost {} bytes not whole records, {} damaged "
          "chunks ({} frames, {} sets)",
          s.kept_sets, s.first_set ? std::to_string(*s.first_set) : "-",
          s.last_set ? std::to_string(*s.last_set) : "-", s.kept_frames, s.lost_bytes,
          s.damaged_chunks, s.lost_frames, s.lost_sets);
      if (s.zero_padding > 0) {
        fmt::print("; dropped {} zero bytes of padding after the last record (not data)",
                   s.zero_padding);
      }
      if (!s.kept_original.empty()) fmt::print("; original kept as {}", s.kept_original.string());
    }
    fmt::print("\n");
    for (const auto& d : s.damage) fmt::print("  damage: {}\n", d.reason);
  }
  for (const auto& f : r.removed) fmt::print("removed {} (left by the crash)\n", f.string());
}

void run_export(const TakeArgs& a) {
  if (a.out.empty()) throw BadInput("--out: required");
  const bool range = a.from >= 0 || a.to >= 0;
  if (a.set >= 0 && range) throw BadInput("--set and --from/--to: give one or the other");
  if (a.set >= 0 && a.ffv1) {
    throw BadInput(
        "--set and --ffv1: --set exports one set as PNG; for video give --ffv1 alone (every set) "
        "or with --from A --to B");
  }
  if (a.set < 0 && !range && !a.ffv1) throw BadInput("give --set N, or --from A --to B, or --ffv1");
  const std::uint64_t first = a.from >= 0 ? static_cast<std::uint64_t>(a.from) : 0;
  const std::uint64_t last =
      a.to >= 0 ? static_cast<std::uint64_t>(a.to) : std::numeric_limits<std::uint64_t>::max();
  if (first > last) throw BadInput(fmt::format("--from {} is after --to {}", first, last));
  record::ExportResult r;
  std::string what;
  const record::ExportOptions options{a.demosaic};
  if (a.ffv1) {
    r = value_or_bad_input(record::export_ffv1(location(a), first, last, a.out, options));
    what = "ffv1";
  } else if (a.set >= 0) {
    r = value_or_bad_input(
        record::export_set_png(location(a), static_cast<std::uint64_t>(a.set), a.out, options));
    what = "set";
  } else {
    r = value_or_bad_input(record::export_range_png(location(a), first, last, a.out, options));
    what = "range";
  }
  if (a.json) {
    std::cout << json_text(json{{"out", a.out},
                                {"kind", what},
                                {"sets", r.sets},
                                {"frames", r.frames},
                                {"files", r.files}})
              << "\n";
  } else {
    fmt::print("exported {} sets, {} frames into {} file(s) under {}\n", r.sets, r.frames, r.files,
               a.out);
  }
}

CLI::App* take_subcommand(CLI::App* take, const std::string& name, const std::string& help,
                          const std::shared_ptr<TakeArgs>& a) {
  CLI::App* cmd = take->add_subcommand(name, help);
  cmd->add_option("TAKE", a->take, "The take directory")->required();
  cmd->add_option("--shard", a->shards,
                  "A folder of this take's segments on another disk (record --shard DIR made "
                  "DIR/<take>); repeat for more")
      ->check(CLI::ExistingDirectory);
  cmd->add_flag("--json", a->json, "Print the result as JSON");
  return cmd;
}

}  // namespace

void add_take_commands(CLI::App& app) {
  auto a = std::make_shared<TakeArgs>();
  CLI::App* take = app.add_subcommand("take", "Inspect, verify, recover and export recorded takes");
  take->require_subcommand(1);
  take_subcommand(take, "info", "What the take holds: cameras, sets, segments, losses, metadata", a)
      ->callback([a] { run_info(*a); });
  take_subcommand(take, "verify",
                  "Read every byte and check every CRC; exit 1 when the take is not whole", a)
      ->callback([a] { run_verify(*a); });
  take_subcommand(take, "recover",
                  "Rebuild the index of segments left open or damaged, keeping every intact "
                  "chunk, and report what was lost",
                  a)
      ->callback([a] { run_recover(*a); });
  CLI::App* ex = take_subcommand(
      take, "export",
      "Frames as PNG: --set N (OUT/<id>.png, the input of `omnicap render`) or --from A --to B "
      "(OUT/<id>/<set>.png); --ffv1: OUT/<id>.mkv per camera (lossless FFV1 in Matroska)",
      a);
  ex->add_option("--out", a->out, "Output directory")->required();
  ex->add_option("--set", a->set, "One set's sequence number");
  ex->add_option("--from", a->from, "First set of a range");
  ex->add_option("--to", a->to, "Last set of a range (inclusive)");
  ex->add_flag("--ffv1", a->ffv1, "Per-camera FFV1 video in Matroska");
  ex->add_flag("--demosaic", a->demosaic,
               "Bayer frames as colour (OpenCV's edge-aware demosaicing) instead of the raw "
               "mosaic");
  ex->callback([a] { run_export(*a); });
}

}  // namespace omnicap::cli
