// A take's sets, read for rendering (take_sets.h).

#include "omnicap/render/take_sets.h"

#include <algorithm>
#include <map>
#include <set>
#include <system_error>
#include <unordered_map>
#include <utility>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "omnicap/record/export.h"

namespace omnicap::render {

namespace fs = std::filesystem;

namespace {

std::string value_of(const record::TakeHead& head, const std::string& record,
                     const std::string& key) {
  const auto r = head.metadata.find(record);
  if (r == head.metadata.end()) return {};
  const auto v = r->second.find(key);
  return v == r->second.end() ? std::string() : v->second;
}

/// The capture's frame rate from omnicap.config ({"fps": ...}); 0 when it does not say.
double config_fps(const record::TakeHead& head) {
  const auto j = nlohmann::json::parse(value_of(head, "omnicap.config", "json"), nullptr, false);
  if (j.is_discarded() || !j.is_object() || !j.contains("fps") || !j["fps"].is_number()) return 0;
  const double fps = j["fps"].get<double>();
  return fps > 0 && fps < 1e6 ? fps : 0;
}

}  // namespace

bool TakeSet::complete() const {
  return std::none_of(frames.begin(), frames.end(), [](const cv::Mat& m) { return m.empty(); });
}

std::vector<std::string> TakeSet::missing(const config::Rig& rig) const {
  std::vector<std::string> ids;
  for (std::size_t i = 0; i < rig.cameras.size(); ++i) {
    if (i >= frames.size() || frames[i].empty()) ids.push_back(rig.cameras[i].id);
  }
  return ids;
}

Result<TakeSource> open_take_source(const record::TakeLocation& location,
                                    const std::optional<config::Rig>& rig,
                                    const std::string& rig_label) {
  const std::string name = location.dir.string();
  std::error_code ec;
  if (!fs::is_directory(location.dir, ec)) return fail(name, "no such take folder");
  auto files = record::segment_files(location);
  if (!files) return tl::unexpected(files.error());
  for (const fs::path& f : *files) {
    if (f.extension() == ".partial") {
      return fail(f.string(),
                  "this segment was never closed (the recording was cut short): run "
                  "`omnicap take recover " +
                      name + "` first");
    }
  }
  auto head = record::read_take_head(location);
  if (!head) return tl::unexpected(head.error());
  std::vector<std::string> warnings;
  auto manifest = record::read_manifest(location.dir, &warnings);
  if (!manifest) return tl::unexpected(manifest.error());

  TakeSource t(location);
  t.warnings = warnings;
  // Segments the index knows that the folders given do not hold: their sets will repeat.
  std::set<std::uint64_t> present;
  for (const fs::path& f : *files) {
    if (auto n = record::segment_index(f.filename().string())) present.insert(*n);
  }
  for (const record::SegmentEntry& e : manifest->segments) {
    if (present.contains(e.index) || e.sets == 0) continue;
    const std::string where = e.shard > 0 && e.shard <= manifest->external_shards.size()
                                  ? "recorded on another disk (" +
                                        manifest->external_shards[e.shard - 1] +
                                        "): give that folder with --take-shard"
                                  : "not in the take's folder";
    t.warnings.push_back(
        fmt::format("seg-{:05d}.mcap (sets {}..{}) is {}; its {} sets repeat the "
                    "frame before them",
                    e.index, e.first_set.value_or(0), e.last_set.value_or(0), where, e.sets));
  }
  t.take_id =
      manifest->take_id.empty() ? value_of(*head, "omnicap.take", "take_id") : manifest->take_id;
  t.cameras = head->cameras;
  if (rig) {
    t.rig = *rig;
    t.rig_label = rig_label;
  } else {
    const std::string yaml = value_of(*head, "omnicap.rig", "yaml");
    const std::string where = head->segment.string() + ": omnicap.rig";
    if (yaml.empty()) return fail(where, "the take holds no rig: give one with --rig");
    auto own = config::parse_rig(yaml, where);
    if (!own) return tl::unexpected(own.error());
    t.rig = *own;
    const std::string file = value_of(*head, "omnicap.rig", "file");
    t.rig_label = file.empty() ? "the take's rig" : "the take's rig (" + file + ")";
  }
  for (const config::CameraSpec& cam : t.rig.cameras) {
    if (std::find(t.cameras.begin(), t.cameras.end(), cam.id) == t.cameras.end()) {
      std::string have;
      for (const auto& id : t.cameras) have += (have.empty() ? "" : ", ") + id;
      return fail(name, fmt::format("the take has no camera '{}' of {} (its cameras: {})", cam.id,
                                    t.rig_label, have.empty() ? "none" : have));
    }
  }

  // The set range: take.json's index (it survives the loss of any segment) and the first
  // segment's first set; then whatever lies beyond what the index knows, read from the files.
  std::optional<std::uint64_t> first, last;
  const auto take_min = [](std::optional<std::uint64_t>& into, std::uint64_t v) {
    into = into ? std::min(*into, v) : v;
  };
  const auto take_max = [](std::optional<std::uint64_t>& into, std::uint64_t v) {
    into = into ? std::max(*into, v) : v;
  };
  for (const record::SegmentEntry& e : manifest->segments) {
    if (e.first_set) take_min(first, *e.first_set);
    if (e.last_set) take_max(last, *e.last_set);
  }
  if (manifest->summary) {
    if (auto summary = record::parse_summary(*manifest->summary); summary && summary->sets > 0) {
      take_min(first, summary->first_sequence);
      take_max(last, summary->last_sequence);
    }
  }
  if (head->first_set) take_min(first, head->first_set->sequence);
  if (!first) return fail(name, "the take holds no sets");
  record::SetWalk beyond;
  beyond.first_set = last ? *last + 1 : *first;
  beyond.on_set = [&](const record::TakeSetNote& n) {
    take_max(last, n.sequence);
    return true;
  };
  if (auto walked = record::walk_sets(location, beyond); !walked)
    return tl::unexpected(walked.error());
  if (!last) return fail(name, "the take holds no sets");
  t.first_sequence = *first;
  t.last_sequence = *last;

  const double fps = config_fps(*head);
  t.period_s = fps > 0 ? 1 / fps : 1.0 / 30;
  if (head->first_set) {
    const double before = static_cast<double>(head->first_set->sequence - t.first_sequence);
    t.first_time_ns =
        head->first_set->log_time - static_cast<std::uint64_t>(before * t.period_s * 1e9);
  }
  return t;
}

Result<void> read_sets(const TakeSource& take, std::uint64_t first, std::uint64_t end,
                       const std::function<bool(TakeSet&&)>& visit) {
  if (first >= end) return {};
  std::unordered_map<std::string, std::size_t> rig_index;
  for (std::size_t i = 0; i < take.rig.cameras.size(); ++i) rig_index[take.rig.cameras[i].id] = i;
  std::optional<TakeSet> pending;
  std::optional<Error> error;
  bool stopped = false;
  const auto hand_over = [&] {
    if (!pending) return;
    if (!visit(std::move(*pending))) stopped = true;
    pending.reset();
  };
  cv::Mat scratch;
  const record::ExportOptions demosaic{.demosaic = true};
  record::SetWalk walk;
  walk.first_set = take.first_sequence + first;
  walk.last_set = take.first_sequence + end - 1;
  walk.on_set = [&](const record::TakeSetNote& n) {
    hand_over();
    if (stopped) return false;
    pending.emplace();
    pending->sequence = n.sequence;
    pending->index = n.sequence - take.first_sequence;
    pending->time_ns = n.log_time;
    pending->frames.resize(take.rig.cameras.size());
    return true;
  };
  walk.on_frame = [&](const record::TakeFrame& f) {
    if (!pending || f.set_sequence != pending->sequence) return true;
    const auto at = rig_index.find(f.camera_id);
    if (at == rig_index.end()) return true;  // a camera the (override) rig does not use
    auto image = record::frame_image(f, scratch, demosaic);
    if (!image) {
      error = image.error();
      return false;
    }
    cv::Mat& frame = pending->frames[at->second];
    if (image->data == scratch.data) {
      frame = std::exchange(scratch, cv::Mat());  // converted: the set's own already
    } else if (f.bytes) {
      // A view of the chunk, which the set keeps: no copy of the 16 MiB a set of sim16 is.
      frame = *image;
      if (pending->chunks.empty() || pending->chunks.back() != f.bytes)
        pending->chunks.push_back(f.bytes);
    } else {
      frame = image->clone();  // the reader reuses these bytes
    }
    return true;
  };
  auto walked = record::walk_sets(take.location, walk);
  if (!walked) return tl::unexpected(walked.error());
  if (error) return tl::unexpected(*error);
  if (!stopped) hand_over();
  return {};
}

}  // namespace omnicap::render
