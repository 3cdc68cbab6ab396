// omnicap render --take: a recorded take's sets to a stereo 360 video or an image sequence
// (render/take_render.h; shared/spec/interfaces.md, "Rendering a take, and video output"), with
// a progress bar, render.json, and a clean stop on SIGINT/SIGTERM.
//
// Every option is checked before the take is read, and the take before anything is written.

#include <unistd.h>

#include <atomic>
#include <chrono>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <set>
#include <string>
#include <system_error>

#include <fmt/core.h>
#include <nlohmann/json.hpp>

#include "cli.h"
#include "frame_files.h"
#include "omnicap/pipeline/flow.h"
#include "omnicap/render/take_render.h"
#include "omnicap/render/take_sets.h"
#include "omnicap/render/video.h"
#include "render_args.h"
#include "rig_source.h"

namespace omnicap::cli {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::ordered_json;
using Clock = std::chrono::steady_clock;

/// render.json lists at most this many repeated sets one by one (the counts are always whole).
constexpr std::size_t kRepeatsListed = 1000;

std::atomic<bool> g_stop{false};
std::atomic<int> g_signal{0};

extern "C" void on_stop_signal(int signal) {
  g_signal.store(signal);
  g_stop.store(true);
}

/// SIGINT and SIGTERM ask the render to stop cleanly while it runs.
class StopOnSignals {
 public:
  StopOnSignals() {
    std::signal(SIGINT, on_stop_signal);
    std::signal(SIGTERM, on_stop_signal);
  }
  ~StopOnSignals() {
    std::signal(SIGINT, SIG_DFL);
    std::signal(SIGTERM, SIG_DFL);
  }
  StopOnSignals(const StopOnSignals&) = delete;
  StopOnSignals& operator=(const StopOnSignals&) = delete;
};

std::optional<render::VideoOutput> video_output(const RenderArgs& a) {
  if (a.video.empty()) {
    if (!a.codec.empty()) throw BadInput("--codec goes with --video");
    if (a.crf) throw BadInput("--crf goes with --video");
    return std::nullopt;
  }
  render::VideoOutput v;
  v.file = a.video;
  const std::string ext = v.file.extension().string();
  if (ext != ".mp4" && ext != ".mov")
    throw BadInput(
        fmt::format("--video {}: the file name ends in .mp4 (H.264, HEVC) or .mov "
                    "(ProRes)",
                    a.video));
  v.codec = a.codec.empty()
                ? (ext == ".mov" ? render::VideoCodec::prores : render::VideoCodec::h264)
                : value_or_bad_input(render::parse_video_codec(a.codec));
  if (v.codec == render::VideoCodec::prores && ext != ".mov")
    throw BadInput(fmt::format("--video {}: ProRes goes in a .mov file", a.video));
  if (a.crf) {
    if (v.codec == render::VideoCodec::prores)
      throw BadInput("--crf: ProRes has no rate factor (its HQ profile is fixed)");
    if (*a.crf < 0 || *a.crf > 51) throw BadInput(fmt::format("--crf {}: must be 0..51", *a.crf));
  }
  v.crf = a.crf;
  static const std::set<std::string> kPresets = {"ultrafast", "superfast", "veryfast",
                                                 "faster",    "fast",      "medium",
                                                 "slow",      "slower",    "veryslow"};
  if (!kPresets.contains(a.preset))
    throw BadInput(
        fmt::format("--preset {}: one of ultrafast, superfast, veryfast, faster, "
                    "fast, medium, slow, slower, veryslow",
                    a.preset));
  v.preset = a.preset;
  std::error_code ec;
  const fs::path folder = v.file.parent_path().empty() ? fs::path(".") : v.file.parent_path();
  // The video may go into OUTDIR, which the render creates.
  const bool in_out_dir =
      fs::absolute(folder).lexically_normal() == fs::absolute(a.out_dir).lexically_normal();
  if (!in_out_dir && !fs::is_directory(folder, ec))
    throw BadInput(
        fmt::format("--video {}: its folder {} does not exist", a.video, folder.string()));
  if (!in_out_dir && ::access(folder.c_str(), W_OK) != 0)
    throw BadInput(
        fmt::format("--video {}: its folder {} is not writable", a.video, folder.string()));
  if (fs::is_directory(v.file, ec))
    throw BadInput(fmt::format("--video {}: a folder is in the way", a.video));
  return v;
}

/// What decides the output: a start continues only a render with all of these the same.
std::string fingerprint(const RenderArgs& a, const render::TakeSource& take,
                        const render::SetRange& range, render::Projection projection,
                        const std::optional<render::VideoOutput>& video) {
  json f = {{"take_id", take.take_id},
            {"rig", config::rig_to_yaml(take.rig)},
            {"quality", a.quality},
            {"method", a.method},
            {"ipd_mm", a.ipd_mm},
            {"scale", a.scale},
            {"no_skip_flow", a.no_skip_flow},
            {"reuse_sets", a.reuse_sets},
            {"projection", render::to_string(projection)},
            {"crop", a.crop},
            {"width", a.width},
            {"sets", {range.first, range.end}}};
  if (video) {
    f["video"] = {{"file", fs::absolute(video->file).lexically_normal().string()},
                  {"codec", render::to_string(video->codec)},
                  {"crf", video->crf ? json(*video->crf) : json(nullptr)},
                  {"preset", video->preset},
                  {"segment_sets", a.segment_sets}};
  }
  return f.dump();
}

}  // namespace

std::vector<std::string> shared_render_arguments(const RenderArgs& a) {
  const RenderArgs defaults;
  std::vector<std::string> args;
  const auto text = [&](const char* option, const std::string& value, const std::string& fallback) {
    if (value != fallback) args.insert(args.end(), {option, value});
  };
  // Numbers in their shortest form that reads back as the same value ({} of fmt).
  const auto number = [&](const char* option, auto value, auto fallback) {
    if (value != fallback) args.insert(args.end(), {option, fmt::format("{}", value)});
  };
  const auto flag = [&](const char* option, bool value) {
    if (value) args.emplace_back(option);
  };
  text("--rig", a.rig_path, defaults.rig_path);
  for (const std::string& dir : a.shard_dirs) args.insert(args.end(), {"--take-shard", dir});
  text("--quality", a.quality, defaults.quality);
  text("--method", a.method, defaults.method);
  number("--ipd-mm", a.ipd_mm, defaults.ipd_mm);
  number("--scale", a.scale, defaults.scale);
  number("--threads", a.threads, defaults.threads);
  flag("--no-skip-flow", a.no_skip_flow);
  text("--projection", a.projection, defaults.projection);
  flag("--crop", a.crop);
  number("--width", a.width, defaults.width);
  text("--sets", a.sets, defaults.sets);
  text("--codec", a.codec, defaults.codec);
  if (a.crf) args.insert(args.end(), {"--crf", std::to_string(*a.crf)});
  text("--preset", a.preset, defaults.preset);
  number("--segment-sets", a.segment_sets, defaults.segment_sets);
  number("--reuse-sets", a.reuse_sets, defaults.reuse_sets);
  return args;
}

PreparedTakeRender prepare_take_render(const RenderArgs& a) {
  if (a.slices || a.max_omega_deg)
    throw BadInput("--slices goes with --frames (a take's video holds the two eyes)");
  const auto projection = value_or_bad_input(
      render::parse_projection(a.projection.empty() ? "equirect" : a.projection));
  check_projection_options(a, projection);
  const std::optional<render::VideoOutput> video = video_output(a);
  if (a.segment_sets == 0) throw BadInput("--segment-sets 0: at least 1");
  if (a.reuse_sets == 0) throw BadInput("--reuse-sets 0: at least 1 (1: no reuse)");
  std::optional<config::Rig> rig_override;
  std::string rig_label;
  if (!a.rig_path.empty()) {
    LoadedRig loaded = load_rig_or_default(a.rig_path);
    rig_override = loaded.rig;
    rig_label = loaded.label;
  }
  std::vector<fs::path> shard_dirs(a.shard_dirs.begin(), a.shard_dirs.end());
  PreparedTakeRender p{value_or_bad_input(render::open_take_source(
                           record::TakeLocation(a.take_dir, shard_dirs), rig_override, rig_label)),
                       {},
                       std::nullopt};
  const render::TakeSource& take = p.take;
  render::TakeRenderOptions& o = p.options;
  o.settings = settings_of(a, take.rig);
  o.range = a.sets.empty() ? render::SetRange{0, take.sets()}
                           : value_or_bad_input(render::parse_set_range(a.sets, take.sets()));
  if (!a.shard.empty()) {
    p.shard = value_or_bad_input(render::parse_shard(a.shard));
    o.range =
        value_or_bad_input(render::shard_range(o.range, *p.shard, video ? a.segment_sets : 1));
  }
  o.projection = projection;
  o.width = a.width;
  o.crop = a.crop;
  o.video = video;
  o.out_dir = a.out_dir;
  o.segment_sets = a.segment_sets;
  o.reuse_sets = a.reuse_sets;
  o.fingerprint = fingerprint(a, take, o.range, projection, video);
  return p;
}

void run_render_take(const RenderArgs& a) {
  render::log_ffmpeg_errors_only();
  const PreparedTakeRender prepared = prepare_take_render(a);
  const render::TakeSource& take = prepared.take;
  const render::TakeRenderOptions& o = prepared.options;
  const std::optional<render::ShardSpec>& shard = prepared.shard;
  const render::Projection projection = o.projection;
  const std::optional<render::VideoOutput>& video = o.video;
  for (const std::string& w : take.warnings) fmt::print(stderr, "render: warning: {}\n", w);

  fmt::print(
      stderr, "render: {} ({} sets, {}), sets {}:{}{} -> {}\n", a.take_dir, take.sets(),
      take.rig_label, o.range.first, o.range.end,
      shard ? fmt::format(" (shard {}/{})", shard->index, shard->count) : "",
      video ? video->file.string() : (fs::path(a.out_dir) / "stereo_tb_NNNNNN.png").string());
  ProgressBar bar("render", "sets");
  Result<render::TakeRenderReport> rendered;
  {
    g_stop.store(false);
    const StopOnSignals signals;
    rendered = render::render_take(
        take, o,
        [&](const render::TakeRenderProgress& p) { bar.update(p.done, p.total, p.sets_per_s); },
        g_stop);
  }
  bar.end();
  if (!rendered) throw BadInput(rendered.error());
  const render::TakeRenderReport& r = *rendered;
  const fs::path out_dir(a.out_dir);
  if (r.already_complete) {
    fmt::print(stderr, "render: {} already holds this render, complete: nothing to do\n",
               a.out_dir);
    if (a.json) {
      std::ifstream in(out_dir / "render.json");
      std::cout << in.rdbuf();
    }
    return;
  }

  json repeats = json::array();
  for (std::size_t i = 0; i < r.repeats.size() && i < kRepeatsListed; ++i) {
    const auto& rep = r.repeats[i];
    repeats.push_back({{"set", rep.index},
                       {"reason", rep.reason},
                       {"shows", rep.shows ? json(*rep.shows) : json(nullptr)}});
  }
  const int eye_height = r.frame_height / 2;
  const json info = {
      {"schema_version", kRenderJsonSchema},
      {"take", a.take_dir},
      {"take_id", take.take_id},
      {"rig", take.rig_label},
      {"sets",
       {{"first", o.range.first},
        {"end", o.range.end},
        {"take_sets", take.sets()},
        {"shard", shard ? json(fmt::format("{}/{}", shard->index, shard->count)) : json(nullptr)}}},
      {"input", {{"cameras", take.rig.cameras.size()}, {"bits", r.bits}, {"channels", r.channels}}},
      {"quality", pipeline::to_string(o.settings.quality)},
      {"method", pipeline::to_string(o.settings.method)},
      {"skip_agreeing_flow", o.settings.skip_agreeing_flow},
      {"threads", o.settings.threads},
      {"ipd_mm", a.ipd_mm},
      {"scale", o.settings.scale},
      {"projection", render::to_string(projection)},
      {"width", r.frame_width},
      {"height", eye_height},
      {"slice", {{"width", r.slice.width}, {"height", r.slice.height}}},
      {"equirect", r.layout ? equirect_json(*r.layout) : json(nullptr)},
      {"stereo",
       {{"layout", "top-bottom, left eye on top"},
        {"width", r.frame_width},
        {"height", r.frame_height}}},
      {"output", video ? json{{"video", video->file.string()},
                              {"codec", render::to_string(video->codec)},
                              {"crf", video->crf ? json(*video->crf) : json(nullptr)},
                              {"preset", video->preset},
                              {"segment_sets", a.segment_sets},
                              {"parts_joined", r.parts},
                              // libavformat writes st3d/sv3d in MP4 only (video.h).
                              {"spherical_metadata", video->file.extension() == ".mp4"}}
                       : json{{"images", "stereo_tb_NNNNNN.png"}, {"bits", r.bits}}},
      {"sets_done_before", r.done_before},
      {"frames", r.frames},
      {"sets_rendered", r.rendered},
      {"sets_repeated", r.repeated},
      {"sets_black", r.black},
      {"reuse",
       {{"sets", a.reuse_sets}, {"reused_fraction", r.reused_fraction}, {"sets_warmed", r.warmed}}},
      {"repeats", repeats},
      {"repeats_listed", repeats.size()},
      {"timings_ms",
       {{"read", r.read_ms},
        {"render", r.render_ms},
        {"project", r.project_ms},
        {"encode", r.encode_ms},
        {"setup", r.setup_ms},
        {"pipeline", r.pipeline_ms},
        {"join", r.join_ms},
        {"total", r.wall_ms}}},
      {"sets_per_s", r.sets_per_s()},
      {"complete", r.complete},
      {"interrupted", r.interrupted},
  };
  const std::string text = info.dump(2) + "\n";
  write_atomically(out_dir / "render.json", text.data(), text.size());
  if (a.json) std::cout << text;
  const std::uint64_t done = r.done_before + r.frames;
  fmt::print(stderr,
             "render: {}/{} sets ({} rendered, {} repeated{}{}{}) in {:.1f} s, {:.2f} sets/s "
             "(render {:.1f} s, read {:.1f} s, encode {:.1f} s beside it) -> {}\n",
             done, o.range.size(), r.rendered, r.repeated,
             r.black > 0 ? fmt::format(", {} black", r.black) : "",
             r.done_before > 0 ? fmt::format(", {} done before", r.done_before) : "",
             a.reuse_sets > 1 ? fmt::format("; {:.0f} % of the strips kept from the set before",
                                            100 * r.reused_fraction)
                              : "",
             r.wall_ms / 1e3, r.sets_per_s(), r.render_ms / 1e3, r.read_ms / 1e3, r.encode_ms / 1e3,
             video ? video->file.string() : a.out_dir);
  if (r.interrupted) {
    std::error_code ec;
    const bool playable = video && fs::exists(video->file, ec);
    fmt::print(stderr, "render: stopped ({}) after {} of {} sets; {}the same command continues\n",
               g_signal.load() == SIGTERM ? "SIGTERM" : "SIGINT", done, o.range.size(),
               playable ? video->file.string() + " plays what was done; " : "");
    throw Interrupted(g_signal.load() == 0 ? SIGINT : g_signal.load());
  }
}

}  // namespace omnicap::cli
