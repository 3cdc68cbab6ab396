// Reading takes back: layout, inspection, recovery, frames (take.h).

#include "omnicap/record/take.h"

#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <fstream>
#include <set>
#include <sstream>
#include <tuple>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "omnicap/core/text.h"
#include "omnicap/record/mcap_writer.h"
#include "omnicap/record/take_geometry.h"

namespace omnicap::record {

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

json optional_count(const std::optional<std::uint64_t>& v) {
  return v ? json(*v) : json(nullptr);
}

json recovery_object(const RecoveryRecord& r) {
  json segments = json::array();
  for (const auto& s : r.segments) {
    segments.push_back({{"file", s.file},
                        {"action", s.action},
                        {"kept_sets", s.kept_sets},
                        {"kept_frames", s.kept_frames},
                        {"lost_sets", s.lost_sets},
                        {"lost_frames", s.lost_frames},
                        {"dropped_bytes", s.dropped_bytes},
                        {"zero_padding", s.zero_padding},
                        {"damaged_chunks", s.damaged_chunks},
                        {"crc_errors", s.crc_errors},
                        {"expected_sets", optional_count(s.expected_sets)},
                        {"kept_original", s.kept_original}});
  }
  return {{"when", r.when}, {"software", r.software}, {"segments", segments}};
}

/// Reads a manifest's fields, each checked; errors name the field. `at` is the file.
class ManifestFields {
 public:
  explicit ManifestFields(std::string at) : at_(std::move(at)) {}

  Result<std::uint64_t> count(const json& o, const char* key, const std::string& where) const {
    if (!o.contains(key) || !o[key].is_number_unsigned()) {
      return fail(at_, fmt::format("{}.{}: missing or not a count", where, key));
    }
    return o[key].get<std::uint64_t>();
  }
  Result<std::optional<std::uint64_t>> optional_count(const json& o, const char* key,
                                                      const std::string& where) const {
    if (!o.contains(key) || o[key].is_null()) return std::optional<std::uint64_t>{};
    auto n = count(o, key, where);
    if (!n) return tl::unexpected(n.error());
    return std::optional<std::uint64_t>{*n};
  }
  Result<std::string> text(const json& o, const char* key, const std::string& where) const {
    if (!o.contains(key) || !o[key].is_string()) {
      return fail(at_, fmt::format("{}.{}: missing or not a string", where, key));
    }
    return o[key].get<std::string>();
  }
  Result<bool> flag(const json& o, const char* key, const std::string& where, bool dflt) const {
    if (!o.contains(key)) return dflt;
    if (!o[key].is_boolean()) return fail(at_, fmt::format("{}.{}: not true or false", where, key));
    return o[key].get<bool>();
  }
  /// A file name inside the take's folder: no folder part, no "..".
  Result<std::string> file_name(const json& o, const char* key, const std::string& where) const {
    auto t = text(o, key, where);
    if (!t) return t;
    if (t->empty() || *t == "." || *t == ".." || t->find('/') != std::string::npos) {
      return fail(at_, fmt::format("{}.{}: '{}' is not a file name inside the take's folder", where,
                                   key, *t));
    }
    return t;
  }

 private:
  std::string at_;
};

Result<SegmentEntry> parse_segment_entry(const ManifestFields& f, const json& e,
                                         const std::string& where, std::size_t external_shards) {
  if (!e.is_object()) return fail(where, "not an object");
  SegmentEntry s;
  std::uint64_t shard = 0;
  for (auto [key, out] : {std::pair{"index", &s.index},
                          {"shard", &shard},
                          {"sets", &s.sets},
                          {"frames", &s.frames}}) {
    auto n = f.count(e, key, where);
    if (!n) return tl::unexpected(n.error());
    *out = *n;
  }
  std::optional<std::uint64_t> bytes;
  for (auto [key, out] :
       {std::pair{"first_set", &s.first_set}, {"last_set", &s.last_set}, {"bytes", &bytes}}) {
    auto n = f.optional_count(e, key, where);
    if (!n) return tl::unexpected(n.error());
    *out = *n;
  }
  s.bytes = bytes.value_or(0);
  for (auto [key, out, dflt] : {std::tuple{"closed", &s.closed, true},
                                {"lost_while_recording", &s.lost_while_recording, false}}) {
    auto b = f.flag(e, key, where, dflt);
    if (!b) return tl::unexpected(b.error());
    *out = *b;
  }
  if (shard > external_shards) {
    return fail(where, fmt::format("shard: {} names no shard (the take has {} on other disks)",
                                   shard, external_shards));
  }
  s.shard = static_cast<std::size_t>(shard);
  return s;
}

Result<RecoveryRecord> parse_recovery(const ManifestFields& f, const json& r,
                                      const std::string& where) {
  if (!r.is_object()) return fail(where, "not an object");
  RecoveryRecord rec;
  auto when = f.text(r, "when", where);
  if (!when) return tl::unexpected(when.error());
  auto software = f.text(r, "software", where);
  if (!software) return tl::unexpected(software.error());
  rec.when = *when;
  rec.software = *software;
  if (!r.contains("segments") || !r["segments"].is_array()) {
    return fail(where, "segments: missing or not a list");
  }
  for (std::size_t i = 0; i < r["segments"].size(); ++i) {
    const json& e = r["segments"][i];
    const std::string at = fmt::format("{}.segments[{}]", where, i);
    if (!e.is_object()) return fail(at, "not an object");
    RecoveredSegment s;
    auto file = f.file_name(e, "file", at);
    auto action = f.text(e, "action", at);
    if (!file) return tl::unexpected(file.error());
    if (!action) return tl::unexpected(action.error());
    s.file = *file;
    s.action = *action;
    for (auto [key, out] : {std::pair{"kept_sets", &s.kept_sets},
                            {"kept_frames", &s.kept_frames},
                            {"lost_sets", &s.lost_sets},
                            {"lost_frames", &s.lost_frames},
                            {"dropped_bytes", &s.dropped_bytes},
                            {"zero_padding", &s.zero_padding},
                            {"damaged_chunks", &s.damaged_chunks},
                            {"crc_errors", &s.crc_errors}}) {
      auto n = f.count(e, key, at);
      if (!n) return tl::unexpected(n.error());
      *out = *n;
    }
    auto expected = f.optional_count(e, "expected_sets", at);
    if (!expected) return tl::unexpected(expected.error());
    s.expected_sets = *expected;
    if (e.contains("kept_original") && e["kept_original"].is_string() &&
        !e["kept_original"].get<std::string>().empty()) {
      auto kept = f.file_name(e, "kept_original", at);
      if (!kept) return tl::unexpected(kept.error());
      s.kept_original = *kept;
    }
    rec.segments.push_back(std::move(s));
  }
  return rec;
}

/// A folder named in a manifest must stay inside the take's folder.
bool leaves_folder(const fs::path& p) {
  if (p.is_absolute()) return true;
  const fs::path n = p.lexically_normal();
  return !n.empty() && *n.begin() == "..";
}

}  // namespace

std::string recovery_json(const RecoveryRecord& r) {
  return recovery_object(r).dump(-1, ' ', false, json::error_handler_t::replace);
}

Result<void> write_manifest(const fs::path& dir, const TakeManifest& manifest) {
  json segments = json::array();
  for (const auto& s : manifest.segments) {
    segments.push_back({{"index", s.index},
                        {"file", segment_path("", s.index).string()},
                        {"shard", s.shard},
                        {"sets", s.sets},
                        {"frames", s.frames},
                        {"first_set", optional_count(s.first_set)},
                        {"last_set", optional_count(s.last_set)},
                        {"bytes", s.bytes},
                        {"closed", s.closed},
                        {"lost_while_recording", s.lost_while_recording}});
  }
  json recoveries = json::array();
  for (const auto& r : manifest.recoveries) recoveries.push_back(recovery_object(r));
  json j = {{"format", "omnicap-take"},
            {"version", kManifestVersion},
            {"take_id", manifest.take_id},
            {"role", manifest.role},
            {"shards", json::array({"."})},
            {"external_shards", manifest.external_shards},
            {"segments", segments},
            {"summary", manifest.summary ? json(*manifest.summary) : json(nullptr)},
            {"recoveries", recoveries}};
  const fs::path tmp = dir / (std::string(kManifestFile) + ".tmp");
  {
    std::ofstream out(tmp);
    // Replaced, not failed on: a take.json must always be writable, whatever bytes it records.
    out << j.dump(2, ' ', false, json::error_handler_t::replace) << "\n";
    if (!out.flush()) {
      std::error_code ec;
      fs::remove(tmp, ec);
      return fail(tmp.string(), "cannot write");
    }
  }
  std::error_code ec;
  fs::rename(tmp, dir / kManifestFile, ec);
  if (ec) return fail((dir / kManifestFile).string(), "cannot write: " + ec.message());
  return {};
}

Result<TakeManifest> read_manifest(const fs::path& dir, std::vector<std::string>* warnings) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return fail(dir.string(), "not a take directory");
  const fs::path file = dir / kManifestFile;
  if (!fs::exists(file, ec)) return TakeManifest{};
  std::ifstream in(file, std::ios::binary);
  std::stringstream text;
  text << in.rdbuf();
  return parse_manifest(text.str(), dir, warnings);
}

Result<TakeManifest> parse_manifest(std::string_view text, const fs::path& dir,
                                    std::vector<std::string>* warnings) {
  TakeManifest m;
  const fs::path file = dir / kManifestFile;
  const json j = json::parse(text, nullptr, false);
  const std::string at = file.string();
  if (j.is_discarded() || !j.is_object()) return fail(at, "not valid JSON");
  if (!j.contains("format") || j["format"] != "omnicap-take") {
    return fail(at, "format: not omnicap-take");
  }
  const int version =
      j.contains("version") && j["version"].is_number_integer() ? j["version"].get<int>() : 1;
  if (version < 1 || version > kManifestVersion) {
    return fail(at, fmt::format("version: {} is not one this omnicap reads (1 to {})", version,
                                kManifestVersion));
  }
  if (j.contains("take_id") && j["take_id"].is_string()) m.take_id = j["take_id"];
  if (!j.contains("shards") || !j["shards"].is_array() || j["shards"].empty()) {
    return fail(at, "shards: missing or empty");
  }
  for (std::size_t i = 0; i < j["shards"].size(); ++i) {
    const json& s = j["shards"][i];
    if (!s.is_string()) return fail(at, fmt::format("shards[{}]: not a folder name", i));
    const fs::path p = s.get<std::string>();
    if (version == 1 && p.is_absolute()) {
      // Before takes were self-contained: a shard's absolute path, read as its files inside DIR.
      if (warnings != nullptr) {
        warnings->push_back(fmt::format(
            "{}: shards[{}] is the absolute path '{}' (a take recorded before version 2): its "
            "segments are looked for in {}",
            at, i, p.string(), dir.string()));
      }
      continue;
    }
    if (leaves_folder(p)) {
      return fail(at, fmt::format("shards[{}]: '{}' leaves the take's folder (a take names its "
                                  "files only inside it)",
                                  i, p.string()));
    }
    if (p.lexically_normal() != ".") {
      return fail(at, fmt::format("shards[{}]: '{}': a take's segments are in its folder itself", i,
                                  p.string()));
    }
  }
  if (version == 1) return m;
  const ManifestFields f(at);
  if (j.contains("role")) {
    auto role = f.text(j, "role", "take.json");
    if (!role) return tl::unexpected(role.error());
    if (*role != "take" && *role != "shard") {
      return fail(at, fmt::format("role: '{}' is neither take nor shard", *role));
    }
    m.role = *role;
  }
  if (j.contains("external_shards")) {
    if (!j["external_shards"].is_array()) return fail(at, "external_shards: not a list");
    for (const auto& e : j["external_shards"]) {
      if (!e.is_string()) return fail(at, "external_shards: not a list of folders");
      m.external_shards.push_back(e.get<std::string>());
    }
  }
  if (j.contains("segments")) {
    if (!j["segments"].is_array()) return fail(at, "segments: not a list");
    for (std::size_t i = 0; i < j["segments"].size(); ++i) {
      auto e = parse_segment_entry(f, j["segments"][i], fmt::format("segments[{}]", i),
                                   m.external_shards.size());
      if (!e) return fail(at, e.error().message());
      m.segments.push_back(*e);
    }
  }
  if (j.contains("summary") && !j["summary"].is_null()) {
    if (!j["summary"].is_object()) return fail(at, "summary: not an object");
    std::map<std::string, std::string> kv;
    for (const auto& [k, v] : j["summary"].items()) {
      if (!v.is_string()) return fail(at, fmt::format("summary.{}: not a string", k));
      kv[k] = v.get<std::string>();
    }
    m.summary = std::move(kv);
  }
  if (j.contains("recoveries")) {
    if (!j["recoveries"].is_array()) return fail(at, "recoveries: not a list");
    for (std::size_t i = 0; i < j["recoveries"].size(); ++i) {
      auto r = parse_recovery(f, j["recoveries"][i], fmt::format("recoveries[{}]", i));
      if (!r) return fail(at, r.error().message());
      m.recoveries.push_back(std::move(*r));
    }
  }
  return m;
}

fs::path segment_path(const fs::path& shard, std::uint64_t index) {
  return shard / fmt::format("seg-{:05d}.mcap", index);
}

std::optional<std::uint64_t> segment_index(const std::string& file) {
  // seg-NNNNN.mcap or seg-NNNNN.mcap.partial (no std::regex: GCC 12 warns in it under ASan)
  const bool partial = file.ends_with(".mcap.partial");
  if (!file.starts_with("seg-") || !(partial || file.ends_with(".mcap"))) return std::nullopt;
  const std::string digits = file.substr(4, file.size() - 4 - (partial ? 13 : 5));
  if (digits.empty() || digits.size() > 18 ||
      digits.find_first_not_of("0123456789") != std::string::npos) {
    return std::nullopt;
  }
  return std::stoull(digits);
}

namespace {

/// The folders to read: the take's own, then each shard folder given, checked to be of this take.
Result<std::vector<fs::path>> take_folders(const TakeLocation& take, const TakeManifest& manifest) {
  std::vector<fs::path> folders{take.dir};
  for (const auto& shard : take.shards) {
    auto m = read_manifest(shard);
    if (!m) return tl::unexpected(m.error());
    if (!fs::exists(shard / kManifestFile)) {
      return fail(shard.string(), "not a shard of a take (it has no take.json)");
    }
    if (!manifest.take_id.empty() && m->take_id != manifest.take_id) {
      return fail(shard.string(), fmt::format("a shard of take '{}', not of this take ('{}')",
                                              m->take_id, manifest.take_id));
    }
    folders.push_back(shard);
  }
  return folders;
}

/// segment_files, with the take's manifest already read.
Result<std::vector<fs::path>> list_segments(const TakeLocation& take,
                                            const TakeManifest& manifest) {
  auto folders = take_folders(take, manifest);
  if (!folders) return tl::unexpected(folders.error());
  std::map<std::uint64_t, fs::path> found;
  for (const auto& folder : *folders) {
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(folder, ec)) {
      const std::string file = e.path().filename().string();
      const auto index = segment_index(file);
      if (!index) continue;
      // A closed segment and a .partial of the same number: the closed one is the truth.
      const bool partial = file.ends_with(".partial");
      if (partial && fs::exists(folder / file.substr(0, file.size() - 8), ec)) continue;
      found.emplace(*index, e.path());  // the first folder's, if two hold the same number
    }
  }
  std::vector<fs::path> out;
  for (auto& [index, path] : found) out.push_back(std::move(path));
  return out;
}

}  // namespace

Result<std::vector<fs::path>> segment_files(const TakeLocation& take) {
  auto manifest = read_manifest(take.dir);
  if (!manifest) return tl::unexpected(manifest.error());
  return list_segments(take, *manifest);
}

Result<TakeSummary> parse_summary(const std::map<std::string, std::string>& record) {
  const std::string where(kSummaryMetadata);
  auto text = [&](const char* key) -> Result<std::string> {
    auto it = record.find(key);
    if (it == record.end()) return fail(where, fmt::format("no key '{}'", key));
    return it->second;
  };
  auto count = [&](const char* key, std::uint64_t& out) -> Result<void> {
    auto t = text(key);
    if (!t) return tl::unexpected(t.error());
    if (t->empty() || t->find_first_not_of("0123456789") != std::string::npos || t->size() > 19) {
      return fail(where, fmt::format("{}: '{}' is not a count", key, *t));
    }
    out = std::stoull(*t);
    return {};
  };
  auto seconds = [&](const char* key, double& out) -> Result<void> {
    auto t = text(key);
    if (!t) return tl::unexpected(t.error());
    char* end = nullptr;
    out = std::strtod(t->c_str(), &end);
    if (t->empty() || *end != '\0' || !(out >= 0)) {
      return fail(where, fmt::format("{}: '{}' is not a duration", key, *t));
    }
    return {};
  };
  TakeSummary s;
  for (auto [key, out] : {std::pair{"sets", &s.sets},
                          {"frames", &s.frames},
                          {"cameras", &s.cameras},
                          {"frames_lost", &s.frames_lost},
                          {"sets_lost", &s.sets_lost},
                          {"sets_lost_overflow", &s.sets_lost_overflow},
                          {"sets_lost_write", &s.sets_lost_write},
                          {"first_sequence", &s.first_sequence},
                          {"last_sequence", &s.last_sequence},
                          {"segments", &s.segments},
                          {"bytes", &s.bytes}}) {
    if (auto ok = count(key, *out); !ok) return tl::unexpected(ok.error());
  }
  if (auto ok = seconds("duration_s", s.duration_s); !ok) return tl::unexpected(ok.error());
  if (auto ok = seconds("recording_s", s.recording_s); !ok) return tl::unexpected(ok.error());
  auto per_camera = text("per_camera");
  if (!per_camera) return tl::unexpected(per_camera.error());
  const json j = json::parse(*per_camera, nullptr, false);
  if (!j.is_array()) return fail(where, "per_camera: not a JSON array");
  for (const auto& c : j) {
    if (!c.is_object() || !c.contains("camera") || !c["camera"].is_string() ||
        !c.contains("frames") || !c["frames"].is_number_unsigned() || !c.contains("missing") ||
        !c["missing"].is_number_unsigned() || !c.contains("by_status") ||
        !c["by_status"].is_object()) {
      return fail(where, "per_camera: an entry without camera, frames, missing and by_status");
    }
    CameraSummary cs{c["camera"].get<std::string>(),
                     c["frames"].get<std::uint64_t>(),
                     c["missing"].get<std::uint64_t>(),
                     {}};
    for (const auto& [status, n] : c["by_status"].items()) {
      if (!n.is_number_unsigned()) return fail(where, "per_camera: by_status holds a non-count");
      cs.by_status[status] = n.get<std::uint64_t>();
    }
    s.per_camera.push_back(std::move(cs));
  }
  return s;
}

bool is_loss(std::string_view s) {
  return s != "present" && s != "stopped" && s != "not-started";
}

namespace {

bool is_partial(const fs::path& p) {
  return p.extension() == ".partial";
}

std::optional<std::size_t> camera_of_channel(std::uint16_t id, std::size_t cameras) {
  if (id < camera_channel_id(0)) return std::nullopt;
  const std::size_t i = id - camera_channel_id(0);
  if (i >= cameras) return std::nullopt;
  return i;
}

struct SetNote {
  std::uint64_t sequence = 0;
  std::uint64_t lost = 0;
  bool complete = true;
};

std::optional<SetNote> parse_set(std::span<const std::byte> data) {
  const auto* p = reinterpret_cast<const char*>(data.data());
  const json j = json::parse(p, p + data.size(), nullptr, false);
  if (j.is_discarded() || !j.is_object() || !j.contains("sequence") ||
      !j["sequence"].is_number_unsigned() || !j.contains("members") || !j["members"].is_array()) {
    return std::nullopt;
  }
  SetNote n;
  n.sequence = j["sequence"].get<std::uint64_t>();
  for (const auto& m : j["members"]) {
    if (!m.is_object() || !m.contains("status") || !m["status"].is_string()) return std::nullopt;
    const std::string s = m["status"].get<std::string>();
    if (s != "present") n.complete = false;
    if (is_loss(s)) ++n.lost;
  }
  return n;
}

std::vector<std::string> camera_ids(const FileScan& scan) {
  std::vector<std::string> ids;
  for (std::size_t i = 0; i < kMaxCameras; ++i) {  // the calibration and /tf channels lie above
    const mcap::Channel* c = scan.channel(camera_channel_id(i));
    if (c == nullptr) break;
    std::string id = c->topic;
    for (const auto& [k, v] : c->metadata) {
      if (k == "camera") id = v;
    }
    ids.push_back(id);
  }
  return ids;
}

/// A segment's omnicap.segment record (written at its close): what it held then.
std::optional<SegmentEntry> own_entry(const FileScan& scan) {
  for (const auto& m : scan.metadata) {
    if (auto e = parse_segment_record(m)) return e;
  }
  return std::nullopt;
}

}  // namespace

std::optional<SegmentEntry> parse_segment_record(const mcap::Metadata& m) {
  if (m.name != kSegmentMetadata) return std::nullopt;
  std::map<std::string, std::string> kv(m.metadata.begin(), m.metadata.end());
  auto count = [&](const char* key) -> std::optional<std::uint64_t> {
    const auto it = kv.find(key);
    if (it == kv.end() || it->second.empty() || it->second.size() > 19 ||
        it->second.find_first_not_of("0123456789") != std::string::npos) {
      return std::nullopt;
    }
    return std::stoull(it->second);
  };
  const auto index = count("index"), sets = count("sets"), frames = count("frames");
  if (!index || !sets || !frames) return std::nullopt;
  SegmentEntry e;
  e.index = *index;
  e.sets = *sets;
  e.frames = *frames;
  e.first_set = count("first_set");
  e.last_set = count("last_set");
  return e;
}

Result<TakeReport> inspect_take(const TakeLocation& take) {
  TakeReport t;
  t.dir = take.dir;
  auto manifest = read_manifest(take.dir, &t.warnings);
  if (!manifest) return tl::unexpected(manifest.error());
  auto files = list_segments(take, *manifest);
  if (!files) return tl::unexpected(files.error());
  t.recoveries = manifest->recoveries;
  if (manifest->summary) {
    auto s = parse_summary(*manifest->summary);
    if (s) {
      t.manifest_summary = std::move(*s);
    } else {
      t.problems.push_back(fmt::format("{}: summary: {}", kManifestFile, s.error().message()));
    }
  }
  // What the recording and the recoveries knew of each segment, by its number.
  std::map<std::uint64_t, const SegmentEntry*> index;
  for (const auto& e : manifest->segments) index[e.index] = &e;
  struct Dropped {
    std::uint64_t sets = 0, frames = 0;
  };
  std::map<std::uint64_t, Dropped> dropped;
  for (const auto& r : manifest->recoveries) {
    for (const auto& s : r.segments) {
      t.crc_errors_recovered += s.crc_errors;
      if (auto i = segment_index(s.file)) {
        dropped[*i].sets += s.lost_sets;
        dropped[*i].frames += s.lost_frames;
      }
    }
  }
  if (files->empty() && manifest->segments.empty()) {
    t.problems.push_back(take.dir.string() + ": no segments (seg-*.mcap)");
    return t;
  }
  std::uint64_t sets_lost_events = 0;
  std::set<std::uint64_t> present;
  // What a segment should hold and does not, once its file was read (or could not be).
  // `own`: the segment's own omnicap.segment record, read from it, for a take without an index.
  auto account = [&](SegmentReport& s, std::uint64_t number, const SegmentEntry* own) {
    const auto d = dropped.find(number);
    const Dropped by_recovery = d != dropped.end() ? d->second : Dropped{};
    const auto it = index.find(number);
    const SegmentEntry* known = it != index.end() ? it->second : own;
    if (known != nullptr && !known->lost_while_recording) {
      // The recorder's count at the segment's close is what the file should hold.
      const SegmentEntry& e = *known;
      s.expected_sets = e.sets;
      s.expected_frames = e.frames;
      s.lost_sets = e.sets > s.sets ? e.sets - s.sets : 0;
      s.lost_frames = e.frames > s.frames ? e.frames - s.frames : 0;
      if (s.sets > e.sets || s.frames > e.frames) {
        s.problems.push_back(
            fmt::format("holds {} sets and {} frames; {} says {} and {} were written to it", s.sets,
                        s.frames, kManifestFile, e.sets, e.frames));
      }
    } else {
      // Not in the index (open at a crash): what its damaged chunks held and recoveries dropped.
      s.lost_sets = s.damaged_sets + by_recovery.sets;
      s.lost_frames = s.damaged_frames + by_recovery.frames;
    }
    if (s.lost_sets > 0 || s.lost_frames > 0) {
      s.problems.push_back(fmt::format("{} sets and {} frames of what was recorded are not in it{}",
                                       s.lost_sets, s.lost_frames,
                                       by_recovery.sets + by_recovery.frames > 0
                                           ? " (a recovery dropped them: take.json's recoveries)"
                                           : ""));
    }
    t.sets += s.sets;
    t.frames += s.frames;
    t.crc_errors += s.crc_errors;
    t.lost_in_damage += s.lost_frames;
    t.sets_lost_in_files += s.lost_sets;
    t.sets_expected += s.expected_sets.value_or(s.sets + s.lost_sets);
    t.bytes += s.bytes;
    t.segments.push_back(std::move(s));
  };
  for (const fs::path& file : *files) {
    SegmentReport s;
    s.file = file;
    s.partial = is_partial(file);
    const std::uint64_t number = segment_index(file.filename().string()).value_or(0);
    present.insert(number);
    auto src = FileSource::open(file);
    if (!src) {
      s.problems.push_back(src.error().message());
      account(s, number, nullptr);
      continue;
    }
    std::uint64_t bad_messages = 0;
    const FileScan scanned = scan(**src, [&](const ScannedChunk&, const mcap::MessageView& m) {
      if (m.header.channel_id == kSetsChannelId) {
        auto note = parse_set(m.data);
        if (!note) {
          ++bad_messages;
          return;
        }
        ++s.sets;
        if (!s.first_set) s.first_set = note->sequence;
        s.last_set = note->sequence;
        t.lost_in_sets += note->lost;
        t.incomplete_sets += note->complete ? 0 : 1;
      } else if (m.header.channel_id == kEventsChannelId) {
        const auto* p = reinterpret_cast<const char*>(m.data.data());
        const json j = json::parse(p, p + m.data.size(), nullptr, false);
        if (!j.is_object()) {
          ++bad_messages;
          return;
        }
        t.events.push_back(j.dump());
        if (j.contains("sets_lost") && j["sets_lost"].is_number_unsigned()) {
          sets_lost_events += j["sets_lost"].get<std::uint64_t>();
        }
      } else if (is_camera_channel(m.header.channel_id)) {
        RawImageView img;
        if (!parse_raw_image(m.data, img)) {
          ++bad_messages;
          return;
        }
        ++s.frames;
        if (t.first_time_ns == 0 || m.header.log_time < t.first_time_ns) {
          t.first_time_ns = m.header.log_time;
        }
        t.last_time_ns = std::max(t.last_time_ns, m.header.log_time);
      }
    });
    const auto ids = camera_ids(scanned);
    if (t.cameras.empty()) {
      t.cameras = ids;
    } else if (!ids.empty() && ids != t.cameras) {
      s.problems.push_back("its cameras differ from the first segment's");
    }
    s.bytes = scanned.file_size;
    s.chunks = scanned.chunks.size();
    s.complete = scanned.complete() && !s.partial && bad_messages == 0;
    s.crc_errors = scanned.crc_errors();
    s.damage = scanned.damage;
    for (const auto& d : scanned.damage) s.bytes_after_damage += d.length;
    for (const auto& c : scanned.chunks) {
      if (c.crc_ok) continue;
      s.problems.push_back(fmt::format("chunk at offset {}: {}", c.offset, c.problem));
      for (const auto& [ch, n] : c.counts) {
        if (ch == kSetsChannelId) s.damaged_sets += n;
        if (camera_of_channel(ch, ids.size())) s.damaged_frames += n;
      }
    }
    for (const auto& d : scanned.damage) s.problems.push_back(d.reason);
    if (scanned.zero_padding > 0) {
      s.problems.push_back(fmt::format(
          "{} bytes of zero padding after the last record (a direct write's padded last block: "
          "not data)",
          scanned.zero_padding));
    }
    if (bad_messages > 0) {
      s.problems.push_back(fmt::format("{} messages do not decode", bad_messages));
    }
    if (s.partial) s.problems.push_back("not closed (.partial): run `omnicap take recover`");
    if (!scanned.data_end && scanned.damage.empty()) s.problems.push_back("no Data End record");
    if (scanned.data_end && !scanned.data_crc_ok) s.problems.push_back("data section CRC mismatch");
    if (scanned.data_end && !scanned.summary_ok) s.problems.push_back("summary or footer damaged");
    for (const auto& m : scanned.metadata) {
      auto& into = t.metadata[m.name];
      for (const auto& [k, v] : m.metadata) into[k] = v;
    }
    const auto own = own_entry(scanned);
    account(s, number, own ? &*own : nullptr);
  }
  // Segments the index has that none of the take's folders holds.
  for (const auto& e : manifest->segments) {
    if (present.count(e.index) > 0 || e.lost_while_recording) continue;
    SegmentReport s;
    s.missing = true;
    s.file = take.dir / segment_path("", e.index);
    s.expected_sets = e.sets;
    s.expected_frames = e.frames;
    s.lost_sets = e.sets;
    s.lost_frames = e.frames;
    if (e.shard > 0) {
      s.problems.push_back(fmt::format(
          "recorded on another disk ({}), {} sets: not among the folders given (add --shard DIR)",
          manifest->external_shards[e.shard - 1], e.sets));
    } else {
      s.problems.push_back(fmt::format("missing: {} lists it with {} sets and {} frames",
                                       kManifestFile, e.sets, e.frames));
    }
    t.lost_in_damage += s.lost_frames;
    t.sets_lost_in_files += s.lost_sets;
    t.sets_expected += e.sets;
    t.segments.push_back(std::move(s));
  }
  std::sort(t.segments.begin(), t.segments.end(), [](const auto& x, const auto& y) {
    return segment_index(x.file.filename().string()) < segment_index(y.file.filename().string());
  });
  t.sets_lost_by_recorder = sets_lost_events;
  if (auto it = t.metadata.find(std::string(kSummaryMetadata)); it != t.metadata.end()) {
    auto summary = parse_summary(it->second);
    if (summary) {
      t.summary = std::move(*summary);
      // What the recorder says it wrote must be what is there (a whole take only: damage and
      // recovery change the count, and say so themselves).
      const bool whole = t.crc_errors == 0 && t.lost_in_damage == 0 &&
                         std::all_of(t.segments.begin(), t.segments.end(), [](const auto& s) {
                           return s.complete && s.problems.empty();
                         });
      if (whole && (t.summary->sets != t.sets || t.summary->frames != t.frames)) {
        t.problems.push_back(fmt::format(
            "the summary says {} sets and {} frames were written; the take holds {} and {}",
            t.summary->sets, t.summary->frames, t.sets, t.frames));
      }
    } else {
      t.problems.push_back(summary.error().message());
    }
  }
  // The summary of a clean close, where it survived in a segment or in take.json: sets it says
  // were written that neither the files nor the index account for are lost too (an index that
  // was removed or cut, say), and so are the sets the recorder lost, whose events may be gone.
  const std::optional<TakeSummary>& closed = t.summary ? t.summary : t.manifest_summary;
  if (closed) {
    const std::uint64_t accounted = t.sets + t.sets_lost_in_files;
    if (closed->sets > accounted) {
      const std::uint64_t sets = closed->sets - accounted;
      const std::uint64_t frames_accounted = t.frames + t.lost_in_damage;
      const std::uint64_t frames =
          closed->frames > frames_accounted ? closed->frames - frames_accounted : 0;
      t.problems.push_back(fmt::format(
          "the take's summary says {} sets were written; its files and index account for {}: {} "
          "sets ({} frames) are missing",
          closed->sets, accounted, sets, frames));
      t.sets_lost_in_files += sets;
      t.lost_in_damage += frames;
    }
    t.sets_expected = std::max(t.sets_expected, closed->sets);
    t.sets_lost_by_recorder = std::max(t.sets_lost_by_recorder, closed->sets_lost);
  }
  t.lost = t.lost_in_sets + t.sets_lost_by_recorder * t.cameras.size() + t.lost_in_damage;
  t.ok = !t.segments.empty() && t.problems.empty();
  for (const auto& s : t.segments) {
    t.ok = t.ok && s.complete && !s.missing && s.problems.empty();
    for (const auto& p : s.problems) t.problems.push_back(s.file.filename().string() + ": " + p);
  }
  return t;
}

namespace {

bool only_cut_short(const FileScan& s) {
  // Damage only at the very end, and no chunk failed its CRC: a crash, not corruption.
  for (const auto& c : s.chunks) {
    if (!c.crc_ok) return false;
  }
  return s.damage.size() <= 1 &&
         (s.damage.empty() || s.damage.front().offset + s.damage.front().length == s.file_size);
}

/// The schemas and channels of a segment made consistent for its rebuilt file. The records
/// before the first chunk are covered by no CRC but the data section's, so a flipped bit there
/// (a schema's id, say) survives the scan; copied as they are, they would make a file other
/// readers refuse (a channel naming a schema that is not there). A schema that differs from
/// omnicap's own of its id is replaced by omnicap's; one of an id omnicap does not use and that
/// no channel names is dropped; a channel whose schema is neither there nor omnicap's is dropped
/// (and with it its messages). Returns what it changed, for the recovery's damage list.
std::vector<std::string> make_consistent(std::vector<mcap::Schema>& schemas,
                                         std::vector<mcap::Channel>& channels) {
  const std::vector<mcap::Schema> own = {raw_image_schema(), set_schema(), event_schema(),
                                         camera_calibration_schema(), frame_transform_schema()};
  const auto own_of = [&](std::uint16_t id) -> const mcap::Schema* {
    for (const auto& o : own) {
      if (o.id == id) return &o;
    }
    return nullptr;
  };
  const auto named = [&](std::uint16_t id) {
    return std::any_of(channels.begin(), channels.end(),
                       [&](const mcap::Channel& c) { return c.schema_id == id; });
  };
  std::vector<std::string> changes;
  std::vector<mcap::Schema> kept;
  for (mcap::Schema& sc : schemas) {
    if (const mcap::Schema* o = own_of(sc.id)) {
      if (!(sc == *o)) {
        changes.push_back(fmt::format("schema {} ('{}') damaged: omnicap's own written", sc.id,
                                      printable_utf8(sc.name)));
      }
      kept.push_back(*o);
    } else if (named(sc.id)) {
      kept.push_back(std::move(sc));
    } else {
      changes.push_back(fmt::format("schema {} ('{}') is no channel's and not omnicap's: dropped",
                                    sc.id, printable_utf8(sc.name)));
    }
  }
  const auto have = [&](std::uint16_t id) {
    return std::any_of(kept.begin(), kept.end(), [&](const mcap::Schema& k) { return k.id == id; });
  };
  std::vector<mcap::Channel> channels_kept;
  for (mcap::Channel& c : channels) {
    if (c.schema_id != 0 && !have(c.schema_id)) {
      if (const mcap::Schema* o = own_of(c.schema_id)) {
        changes.push_back(fmt::format("schema {} missing: omnicap's own written", c.schema_id));
        kept.push_back(*o);
      } else {
        changes.push_back(
            fmt::format("channel {} ('{}') names schema {}, which is not there: "
                        "dropped with its messages",
                        c.id, printable_utf8(c.topic), c.schema_id));
        continue;
      }
    }
    channels_kept.push_back(std::move(c));
  }
  std::sort(kept.begin(), kept.end(),
            [](const mcap::Schema& a, const mcap::Schema& b) { return a.id < b.id; });
  schemas = std::move(kept);
  channels = std::move(channels_kept);
  return changes;
}

/// `expected`: the index's entry for the segment, when it has one.
Result<SegmentRecovery> recover_segment(const fs::path& file, const SegmentEntry* expected) {
  SegmentRecovery r;
  r.file = file;
  if (expected != nullptr) r.expected_sets = expected->sets;
  auto src = FileSource::open(file);
  if (!src) return tl::unexpected(src.error());
  const FileScan first = scan(**src);
  if (first.complete() && !is_partial(file)) {
    r.action = "intact";
    return r;
  }
  if (!first.magic_ok || !first.header_ok) {
    r.action = "unreadable";
    r.damage = first.damage;
    for (const auto& d : first.damage) r.lost_bytes += d.length;
    if (expected != nullptr) {
      r.lost_sets = expected->sets;
      r.lost_frames = expected->frames;
    }
    return r;
  }
  const fs::path final_path = is_partial(file) ? fs::path(file).replace_extension("") : file;
  const fs::path damaged(final_path.string() + ".damaged");
  std::error_code ec;
  fs::rename(file, damaged, ec);
  if (ec) return fail(file.string(), "cannot rename to " + damaged.string() + ": " + ec.message());
  auto source = FileSource::open(damaged);
  if (!source) return tl::unexpected(source.error());

  SegmentStart start;
  start.header = first.header;
  start.schemas = first.schemas;
  start.channels = first.channels;
  start.metadata = first.metadata;
  const std::vector<std::string> lead_changes = make_consistent(start.schemas, start.channels);
  auto writer = SegmentWriter::create(final_path, start);
  if (!writer) return tl::unexpected(writer.error());
  std::uint16_t top = 0;
  std::set<std::uint16_t> channel_ids;
  for (const auto& c : start.channels) {
    top = std::max(top, c.id);
    channel_ids.insert(c.id);
  }
  ChunkBuilder builder(static_cast<std::uint16_t>(top + 1));
  ChunkBlock block;
  std::optional<std::uint64_t> current;
  Result<void> written;
  auto flush = [&] {
    if (!current) return;
    builder.finish();
    if (written) written = (*writer)->append(block);
    current.reset();
  };
  // Second pass: every message of every intact chunk, chunk by chunk, into the new file.
  const FileScan again = scan(**source, [&](const ScannedChunk& c, const mcap::MessageView& m) {
    if (!channel_ids.contains(m.header.channel_id)) return;  // on no channel kept: not ours
    if (current != c.offset) {
      flush();
      builder.begin(block);
      current = c.offset;
    }
    builder.add(m.header, {}, m.data);
    if (m.header.channel_id == kSetsChannelId) {
      if (auto note = parse_set(m.data)) {
        ++r.kept_sets;
        if (!r.first_set) r.first_set = note->sequence;
        r.last_set = note->sequence;
      }
    } else if (is_camera_channel(m.header.channel_id)) {
      ++r.kept_frames;
    }
  });
  flush();
  if (!written) return tl::unexpected(written.error());
  r.damage = again.damage;
  for (const std::string& change : lead_changes)
    r.damage.push_back({0, 0, "the records before the first chunk: " + change});
  r.zero_padding = again.zero_padding;
  r.crc_errors = again.crc_errors();
  for (const auto& d : again.damage) r.lost_bytes += d.length;
  json damaged_chunks = json::array();
  for (const auto& c : again.chunks) {
    if (c.crc_ok) continue;
    ++r.damaged_chunks;
    for (const auto& [ch, n] : c.counts) {
      if (ch == kSetsChannelId) r.lost_sets += n;
      if (is_camera_channel(ch)) r.lost_frames += n;
    }
    damaged_chunks.push_back({{"offset", c.offset}, {"problem", c.problem}});
  }
  if (expected != nullptr) {
    // The index counted what was written; damage that hid whole chunks (a zeroed range, a cut)
    // leaves no Message Index to count, so the index's count is the truth where it is larger.
    r.lost_sets = std::max(r.lost_sets, expected->sets > r.kept_sets ? expected->sets - r.kept_sets
                                                                     : std::uint64_t{0});
    r.lost_frames =
        std::max(r.lost_frames, expected->frames > r.kept_frames ? expected->frames - r.kept_frames
                                                                 : std::uint64_t{0});
  }
  json damage = json::array();
  for (const auto& d : again.damage) {
    damage.push_back(
        {{"offset", d.offset}, {"length", d.length}, {"reason", printable_utf8(d.reason)}});
  }
  mcap::Metadata note{"omnicap.recovery",
                      {{"source", file.filename().string()},
                       {"kept_sets", std::to_string(r.kept_sets)},
                       {"kept_frames", std::to_string(r.kept_frames)},
                       {"lost_sets", std::to_string(r.lost_sets)},
                       {"lost_frames", std::to_string(r.lost_frames)},
                       {"expected_sets", r.expected_sets ? std::to_string(*r.expected_sets)
                                                         : std::string("unknown")},
                       {"lost_bytes", std::to_string(r.lost_bytes)},
                       {"zero_padding_bytes", std::to_string(r.zero_padding)},
                       {"lost_frames_in_damaged_chunks", std::to_string(r.lost_frames)},
                       {"damaged_chunks", damaged_chunks.dump()},
                       {"damage", damage.dump()}}};
  auto meta = (*writer)->append(note);
  if (!meta) return tl::unexpected(meta.error());
  auto closed = (*writer)->close();
  if (!closed) return tl::unexpected(closed.error());
  r.recovered = final_path;
  r.action = "recovered";
  if (only_cut_short(again)) {
    fs::remove(damaged, ec);  // every whole record is in the new file
  } else {
    // A kept original may hold blocks allocated ahead past its end (mcap_writer.h,
    // preallocation): truncating it to its own length releases them and changes none of its bytes.
    const std::uintmax_t length = fs::file_size(damaged, ec);
    if (!ec && ::truncate(damaged.c_str(), static_cast<off_t>(length)) != 0) { /* kept anyway */
    }
    r.kept_original = damaged;
  }
  return r;
}

std::string utc_now() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  ::gmtime_r(&t, &tm);
  return fmt::format("{:04d}-{:02d}-{:02d}T{:02d}:{:02d}:{:02d}Z", tm.tm_year + 1900, tm.tm_mon + 1,
                     tm.tm_mday, tm.tm_hour, tm.tm_min, tm.tm_sec);
}

}  // namespace

Result<RecoverReport> recover_take(const TakeLocation& take, const std::string& software) {
  auto manifest = read_manifest(take.dir);
  if (!manifest) return tl::unexpected(manifest.error());
  auto files = list_segments(take, *manifest);
  if (!files) return tl::unexpected(files.error());
  std::map<std::uint64_t, const SegmentEntry*> index;
  for (const auto& e : manifest->segments) index[e.index] = &e;
  RecoverReport report;
  RecoveryRecord record{utc_now(), software, {}};
  for (const auto& f : *files) {
    const auto number = segment_index(f.filename().string());
    const auto it = number ? index.find(*number) : index.end();
    auto r = recover_segment(f, it != index.end() ? it->second : nullptr);
    if (!r) return tl::unexpected(r.error());
    if (r->action == "recovered") {
      record.segments.push_back({r->recovered.filename().string(), r->action, r->kept_sets,
                                 r->kept_frames, r->lost_sets, r->lost_frames, r->lost_bytes,
                                 r->zero_padding, r->damaged_chunks, r->crc_errors,
                                 r->expected_sets, r->kept_original.filename().string()});
    }
    report.segments.push_back(std::move(*r));
  }
  if (!record.segments.empty()) {
    // The record goes into the take's own take.json (a take recorded without one gets one).
    manifest->recoveries.push_back(std::move(record));
    auto written = write_manifest(take.dir, *manifest);
    if (!written) return tl::unexpected(written.error());
  }
  // A crash leaves the recorder's scratch files: its disk reserve and a half-written take.json.
  std::vector<fs::path> folders{take.dir};
  folders.insert(folders.end(), take.shards.begin(), take.shards.end());
  for (const auto& folder : folders) {
    for (const char* scratch : {kReserveFile, "take.json.tmp"}) {
      std::error_code ec;
      if (fs::remove(folder / scratch, ec)) report.removed.push_back(folder / scratch);
    }
  }
  return report;
}

Result<void> for_each_frame(const TakeLocation& take,
                            const std::function<bool(const TakeFrame&)>& visit) {
  SetWalk walk;
  walk.on_frame = visit;
  return walk_sets(take, walk);
}

Result<void> walk_sets(const TakeLocation& take, const SetWalk& walk) {
  auto files = segment_files(take);
  if (!files) return tl::unexpected(files.error());
  // The index's set range of each closed segment, to skip those outside the walk's range.
  std::map<std::uint64_t, SegmentEntry> index;
  if (auto manifest = read_manifest(take.dir)) {
    for (const SegmentEntry& e : manifest->segments) index[e.index] = e;
  }
  bool stop = false;
  for (const auto& f : *files) {
    if (stop) break;
    if (const auto n = segment_index(f.filename().string())) {
      const auto it = index.find(*n);
      if (it != index.end() && it->second.closed) {
        const SegmentEntry& e = it->second;
        if (e.sets == 0 || (e.last_set && *e.last_set < walk.first_set)) continue;
        if (e.first_set && *e.first_set > walk.last_set) break;
      }
    }
    auto src = FileSource::open(f);
    if (!src) return tl::unexpected(src.error());
    // A set's message precedes its images in the chunk: it gives their full set sequence.
    std::uint64_t set_sequence = 0;
    bool in_range = false;
    TakeFrame frame;
    (void)scan(
        **src,
        [&](const ScannedChunk& chunk, const mcap::MessageView& m) {
          if (stop) return;
          if (m.header.channel_id == kSetsChannelId) {
            const auto note = parse_set(m.data);
            if (!note) return;
            set_sequence = note->sequence;
            in_range = set_sequence >= walk.first_set && set_sequence <= walk.last_set;
            if (set_sequence > walk.last_set) stop = true;
            if (in_range && walk.on_set &&
                !walk.on_set({note->sequence, m.header.log_time, note->complete})) {
              stop = true;
            }
            return;
          }
          if (!in_range || !walk.on_frame || !is_camera_channel(m.header.channel_id)) return;
          if (!parse_raw_image(m.data, frame.image)) return;
          frame.camera = m.header.channel_id - camera_channel_id(0);
          frame.camera_id = frame.image.frame_id;
          frame.set_sequence = set_sequence;
          frame.header = m.header;
          frame.bytes = chunk.bytes;
          if (!walk.on_frame(frame)) stop = true;
          frame.bytes.reset();
        },
        [&](const FileScan&) { return !stop; });
  }
  return {};
}

Result<TakeHead> read_take_head(const TakeLocation& take) {
  auto files = segment_files(take);
  if (!files) return tl::unexpected(files.error());
  if (files->empty()) return fail(take.dir.string(), "no segments (seg-NNNNN.mcap): not a take");
  TakeHead head;
  head.segment = files->front();
  auto src = FileSource::open(head.segment);
  if (!src) return tl::unexpected(src.error());
  const FileScan s = scan(
      **src,
      [&](const ScannedChunk&, const mcap::MessageView& m) {
        if (head.first_set || m.header.channel_id != kSetsChannelId) return;
        if (const auto note = parse_set(m.data))
          head.first_set = TakeSetNote{note->sequence, m.header.log_time, note->complete};
      },
      // The leading records, then chunks until the first set's message.
      [&](const FileScan& so_far) { return !head.first_set && so_far.chunks.size() < 64; });
  if (!s.magic_ok || !s.header_ok)
    return fail(head.segment.string(), "not an MCAP file (no header at the start)");
  for (const auto& m : s.metadata) {
    auto& into = head.metadata[m.name];
    for (const auto& [k, v] : m.metadata) into[k] = v;
  }
  head.cameras = camera_ids(s);
  return head;
}

}  // namespace omnicap::record
