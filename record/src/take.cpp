// Reading takes back: layout, inspection, recovery, frames (take.h).

#include "omnicap/record/take.h"

#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "omnicap/record/mcap_writer.h"

namespace omnicap::record {

namespace fs = std::filesystem;
using json = nlohmann::json;

Result<void> write_manifest(const fs::path& take_dir, const TakeManifest& manifest) {
  json shards = json::array();
  for (const auto& s : manifest.shards) shards.push_back(s.string());
  const json j = {{"format", "omnicap-take"},
                  {"version", 1},
                  {"take_id", manifest.take_id},
                  {"shards", shards}};
  const fs::path tmp = take_dir / (std::string(kManifestFile) + ".tmp");
  {
    std::ofstream out(tmp);
    out << j.dump(2) << "\n";
    if (!out.flush()) return fail(tmp.string(), "cannot write");
  }
  std::error_code ec;
  fs::rename(tmp, take_dir / kManifestFile, ec);
  if (ec) return fail((take_dir / kManifestFile).string(), "cannot write: " + ec.message());
  return {};
}

Result<TakeManifest> read_manifest(const fs::path& take_dir) {
  std::error_code ec;
  if (!fs::is_directory(take_dir, ec)) return fail(take_dir.string(), "not a take directory");
  const fs::path file = take_dir / kManifestFile;
  TakeManifest m;
  if (!fs::exists(file, ec)) {
    m.shards.push_back(take_dir);
    return m;
  }
  std::ifstream in(file);
  std::stringstream text;
  text << in.rdbuf();
  const json j = json::parse(text.str(), nullptr, false);
  if (j.is_discarded() || !j.is_object()) return fail(file.string(), "not valid JSON");
  if (j.value("format", "") != "omnicap-take")
    return fail(file.string(), "format: not omnicap-take");
  if (!j.contains("shards") || !j["shards"].is_array() || j["shards"].empty()) {
    return fail(file.string(), "shards: missing or empty");
  }
  m.take_id = j.value("take_id", "");
  for (const auto& s : j["shards"]) {
    if (!s.is_string()) return fail(file.string(), "shards: not a list of directories");
    fs::path p = s.get<std::string>();
    m.shards.push_back(p.is_relative() ? take_dir / p : p);
  }
  return m;
}

fs::path segment_path(const fs::path& shard, std::uint64_t index) {
  return shard / fmt::format("seg-{:05d}.mcap", index);
}

Result<std::vector<fs::path>> segment_files(const fs::path& take_dir) {
  auto manifest = read_manifest(take_dir);
  if (!manifest) return tl::unexpected(manifest.error());
  std::vector<std::pair<std::uint64_t, fs::path>> found;
  for (const auto& shard : manifest->shards) {
    std::error_code ec;
    if (!fs::is_directory(shard, ec)) continue;  // a removed shard: its segments are missing
    for (const auto& e : fs::directory_iterator(shard, ec)) {
      // seg-NNNNN.mcap or seg-NNNNN.mcap.partial (no std::regex: GCC 12 warns in it under ASan)
      const std::string file = e.path().filename().string();
      const bool partial = file.ends_with(".mcap.partial");
      if (!file.starts_with("seg-") || !(partial || file.ends_with(".mcap"))) continue;
      const std::string digits = file.substr(4, file.size() - 4 - (partial ? 13 : 5));
      if (digits.empty() || digits.find_first_not_of("0123456789") != std::string::npos) continue;
      const std::uint64_t index = std::stoull(digits);
      // A closed segment and a .partial of the same number: the closed one is the truth.
      if (partial && fs::exists(shard / file.substr(0, file.size() - 8), ec)) continue;
      found.emplace_back(index, e.path());
    }
  }
  std::sort(found.begin(), found.end());
  std::vector<fs::path> out;
  for (auto& f : found) out.push_back(std::move(f.second));
  return out;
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

}  // namespace

Result<TakeReport> inspect_take(const fs::path& take_dir) {
  auto files = segment_files(take_dir);
  if (!files) return tl::unexpected(files.error());
  TakeReport t;
  t.dir = take_dir;
  if (files->empty()) {
    t.problems.push_back(take_dir.string() + ": no segments (seg-*.mcap)");
    return t;
  }
  std::uint64_t sets_lost_events = 0;
  for (const fs::path& file : *files) {
    SegmentReport s;
    s.file = file;
    s.partial = is_partial(file);
    auto src = FileSource::open(file);
    if (!src) {
      s.problems.push_back(src.error().message());
      t.segments.push_back(std::move(s));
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
    t.sets += s.sets;
    t.frames += s.frames;
    t.crc_errors += s.crc_errors;
    t.lost_in_damage += s.damaged_frames;
    t.bytes += s.bytes;
    t.segments.push_back(std::move(s));
  }
  t.sets_lost_by_recorder = sets_lost_events;
  t.lost = t.lost_in_sets + sets_lost_events * t.cameras.size() + t.lost_in_damage;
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
  t.ok = !t.segments.empty() && t.problems.empty();
  for (const auto& s : t.segments) {
    t.ok = t.ok && s.complete && s.problems.empty();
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

Result<SegmentRecovery> recover_segment(const fs::path& file) {
  SegmentRecovery r;
  r.file = file;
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
  auto writer = SegmentWriter::create(final_path, start);
  if (!writer) return tl::unexpected(writer.error());
  std::uint16_t top = 0;
  for (const auto& c : first.channels) top = std::max(top, c.id);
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
    if (m.header.channel_id > top) return;  // on no known channel: not ours to keep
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
  r.zero_padding = again.zero_padding;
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
  json damage = json::array();
  for (const auto& d : again.damage) {
    damage.push_back({{"offset", d.offset}, {"length", d.length}, {"reason", d.reason}});
  }
  mcap::Metadata note{"omnicap.recovery",
                      {{"source", file.filename().string()},
                       {"kept_sets", std::to_string(r.kept_sets)},
                       {"kept_frames", std::to_string(r.kept_frames)},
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

}  // namespace

Result<RecoverReport> recover_take(const fs::path& take_dir) {
  auto files = segment_files(take_dir);
  if (!files) return tl::unexpected(files.error());
  RecoverReport report;
  for (const auto& f : *files) {
    auto r = recover_segment(f);
    if (!r) return tl::unexpected(r.error());
    report.segments.push_back(std::move(*r));
  }
  return report;
}

Result<void> for_each_frame(const fs::path& take_dir,
                            const std::function<bool(const TakeFrame&)>& visit) {
  auto files = segment_files(take_dir);
  if (!files) return tl::unexpected(files.error());
  bool stop = false;
  for (const auto& f : *files) {
    if (stop) break;
    auto src = FileSource::open(f);
    if (!src) return tl::unexpected(src.error());
    // A set's message precedes its images in the chunk: it gives their full set sequence.
    std::uint64_t set_sequence = 0;
    TakeFrame frame;
    (void)scan(**src, [&](const ScannedChunk&, const mcap::MessageView& m) {
      if (stop) return;
      if (m.header.channel_id == kSetsChannelId) {
        if (auto note = parse_set(m.data)) set_sequence = note->sequence;
        return;
      }
      if (!is_camera_channel(m.header.channel_id)) return;
      if (!parse_raw_image(m.data, frame.image)) return;
      frame.camera = m.header.channel_id - camera_channel_id(0);
      frame.camera_id = frame.image.frame_id;
      frame.set_sequence = set_sequence;
      frame.header = m.header;
      if (!visit(frame)) stop = true;
    });
  }
  return {};
}

}  // namespace omnicap::record
