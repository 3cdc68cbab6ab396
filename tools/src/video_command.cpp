// omnicap video merge | info: joining the videos of a sharded render without re-encoding, and
// what a video file says (the stereo and spherical metadata players read, the omnicap tags), as
// libavformat reads it back (render/video.h).

#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include <fmt/core.h>
#include <nlohmann/json.hpp>

#include "cli.h"
#include "omnicap/render/video.h"

namespace omnicap::cli {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::ordered_json;

struct VideoArgs {
  std::string out;
  std::vector<std::string> parts;
  std::string file;
  bool json = false;
  bool list_pts = false;
};

void run_merge(const VideoArgs& a) {
  render::log_ffmpeg_errors_only();
  std::vector<fs::path> parts(a.parts.begin(), a.parts.end());
  const auto merged = value_or_bad_input(render::merge_videos(parts, a.out));
  fmt::print(stderr, "video merge: {} parts, {} frames (sets {}..{}) -> {}\n", merged.parts,
             merged.frames, merged.tags.first_set, merged.tags.first_set + merged.tags.sets - 1,
             a.out);
}

double fraction(std::uint32_t fixed_0_32) {
  return static_cast<double>(fixed_0_32) / 4294967296.0;
}

void run_info(const VideoArgs& a) {
  render::log_ffmpeg_errors_only();
  const auto v = value_or_bad_input(render::probe_video(a.file));
  json tags = nullptr;
  if (v.tags) {
    tags = {{"take_id", v.tags->take_id},
            {"first_set", v.tags->first_set},
            {"sets", v.tags->sets},
            {"start_ticks", v.tags->start_ticks},
            {"projection", v.tags->projection}};
  }
  json j = {{"file", a.file},
            {"format", v.format},
            {"codec", v.codec},
            {"pixel_format", v.pixel_format},
            {"width", v.width},
            {"height", v.height},
            {"color_range", v.color_range},
            {"color_space", v.color_space},
            {"time_base", fmt::format("1/{}", v.time_base_den)},
            {"frames", v.frames},
            {"duration_s", v.duration_s},
            {"stereo", v.stereo ? json(*v.stereo) : json(nullptr)},
            {"projection", v.projection ? json(*v.projection) : json(nullptr)},
            {"bounds",
             {{"top", fraction(v.bound_top)},
              {"bottom", fraction(v.bound_bottom)},
              {"left", fraction(v.bound_left)},
              {"right", fraction(v.bound_right)}}},
            {"omnicap", tags}};
  if (a.list_pts) j["pts"] = v.pts;
  if (a.json) {
    std::cout << j.dump(2) << "\n";
    return;
  }
  fmt::print("{}: {} {}x{} {} ({} range, {}), {} frames, {:.3f} s\n", a.file, v.codec, v.width,
             v.height, v.pixel_format, v.color_range, v.color_space, v.frames, v.duration_s);
  fmt::print("  stereo: {}\n  projection: {}", v.stereo.value_or("none (no st3d)"),
             v.projection.value_or("none (no sv3d)"));
  if (v.projection) {
    fmt::print(" (bounds top {:.4f}, bottom {:.4f})", fraction(v.bound_top),
               fraction(v.bound_bottom));
  }
  fmt::print("\n");
  if (v.tags) {
    fmt::print("  omnicap: take {}, sets {}..{}, starts at {:.3f} s of the take\n", v.tags->take_id,
               v.tags->first_set, v.tags->first_set + v.tags->sets - 1,
               static_cast<double>(v.tags->start_ticks) / render::kVideoTicksPerSecond);
  }
}

}  // namespace

void add_video_commands(CLI::App& app) {
  auto a = std::make_shared<VideoArgs>();
  CLI::App* video = app.add_subcommand("video", "Join and inspect rendered videos");
  video->require_subcommand(1);
  CLI::App* merge = video->add_subcommand(
      "merge",
      "Join the videos of a sharded render (render --take --shard I/N --video PART) in order into "
      "one, without re-encoding, keeping the stereo and spherical metadata. Parts that do not fit "
      "together (codec, size, settings, take, a gap or overlap in their sets) are refused, naming "
      "the part and why; FILE appears only when complete.");
  merge->add_option("--out", a->out, "The joined video (.mp4 or .mov)")->required();
  merge->add_option("parts", a->parts, "The parts, in order")->required();
  merge->callback([a] { run_merge(*a); });
  CLI::App* info = video->add_subcommand(
      "info",
      "What a video file says, as libavformat reads it: codec, size, colour, frames, the "
      "stereo (st3d) and spherical (sv3d) metadata, omnicap's tags");
  info->add_option("file", a->file, "The video")->required();
  info->add_flag("--json", a->json, "As one JSON object");
  info->add_flag("--pts", a->list_pts, "With --json: every frame's presentation time (ticks)");
  info->callback([a] { run_info(*a); });
}

}  // namespace omnicap::cli
