// omnicap render: one synchronized set of camera frames (DIR/<id>.png) through the omnistereo
// renderer (pipeline/omnistereo_renderer.h) to the stereo pair, the head-motion slices and
// render.json (shared/spec/interfaces.md, "Offline render").
//
// Every input is checked and the whole render done before OUTDIR is touched, so bad input leaves
// nothing behind. The files are then written into a hidden directory inside OUTDIR and renamed
// to their names only once all of them are complete, render.json last: a render.json in OUTDIR
// always describes the images beside it.

#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

#include <fmt/core.h>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "cli.h"
#include "frame_files.h"
#include "omnicap/core/coverage.h"
#include "omnicap/core/ring_camera.h"
#include "omnicap/pipeline/equirect.h"
#include "omnicap/pipeline/flow.h"
#include "omnicap/pipeline/omnistereo_renderer.h"
#include "omnicap/render/take_render.h"
#include "render_args.h"
#include "rig_source.h"

namespace omnicap::cli {
namespace {

namespace fs = std::filesystem;
// render.json keeps its fields in the order written: schema and parameters first.
using json = nlohmann::ordered_json;
using Clock = std::chrono::steady_clock;

/// Refuses an omega whose column u = cx + fx tan(omega) lies outside the working-scale ideal
/// camera (the renderer would refuse it too, naming its setting rather than the option).
void check_omega(const Intrinsics& k, double omega_rad, const std::string& what) {
  const double u = std::abs(omega_rad) < kPi / 2 ? column_of_angle(k, omega_rad) : NAN;
  if (!(u >= -0.5 && u <= k.width - 0.5)) {
    throw BadInput(fmt::format(
        "{} {:.3f} deg: outside the ideal camera's field of view ({:.2f} .. {:.2f} deg)", what,
        rad_to_deg(omega_rad), rad_to_deg(column_angle(k, -0.5)),
        rad_to_deg(column_angle(k, k.width - 0.5))));
  }
}

}  // namespace

pipeline::RenderSettings settings_of(const RenderArgs& a, const config::Rig& rig) {
  pipeline::RenderSettings s;
  const auto quality = pipeline::parse_flow_preset(a.quality);
  if (!quality) throw BadInput(fmt::format("--quality {}: {}", a.quality, quality.error().reason));
  s.quality = *quality;
  const auto method = pipeline::parse_render_method(a.method);
  if (!method) throw BadInput(fmt::format("--method {}: {}", a.method, method.error().reason));
  s.method = *method;
  if (!(a.scale > 0 && a.scale <= 1))
    throw BadInput(fmt::format("--scale {:g}: must be in (0, 1]", a.scale));
  s.scale = a.scale;
  const Intrinsics ideal = scaled_intrinsics(rig.ideal, a.scale);

  if (!(std::isfinite(a.ipd_mm) && a.ipd_mm > 0))
    throw BadInput(fmt::format("--ipd-mm {:g}: must be positive", a.ipd_mm));
  const auto eye = eye_angle(a.ipd_mm / 1000, rig.radius_m);
  if (!eye) throw BadInput(fmt::format("--ipd-mm {:g}: {}", a.ipd_mm, eye.error().reason));
  check_omega(ideal, *eye, fmt::format("--ipd-mm {:g}: eye angle", a.ipd_mm));
  s.ipd_m = a.ipd_mm / 1000;

  if (a.slices.has_value() != a.max_omega_deg.has_value())
    throw BadInput("--slices and --max-omega-deg go together");
  if (a.slices) {
    if (*a.slices < 2) throw BadInput(fmt::format("--slices {}: at least 2", *a.slices));
    const double w = *a.max_omega_deg;
    if (!(std::isfinite(w) && w > 0))
      throw BadInput(fmt::format("--max-omega-deg {:g}: must be positive", w));
    check_omega(ideal, deg_to_rad(w), fmt::format("--max-omega-deg {:g}: omega", w));
    check_omega(ideal, -deg_to_rad(w), fmt::format("--max-omega-deg {:g}: omega", w));
    s.head_motion_slices = *a.slices;
    s.max_omega_rad = deg_to_rad(w);
  }
  s.skip_agreeing_flow = !a.no_skip_flow;
  s.threads = a.threads;
  return s;
}

namespace {

/// Output files: written into a hidden directory inside OUTDIR, moved to their names by
/// commit(). Whatever is left in the hidden directory (a failure on the way) is removed with it.
class OutputFiles {
 public:
  explicit OutputFiles(const fs::path& out) : out_(out) {
    std::error_code ec;
    fs::create_directories(out_, ec);
    if (ec || !fs::is_directory(out_))
      throw BadInput(fmt::format("--out {}: cannot create the directory: {}", out_.string(),
                                 ec ? ec.message() : "a file is in the way"));
    temp_ = out_ / fmt::format(".render-{}.partial", ::getpid());
    fs::create_directory(temp_, ec);
    if (ec)
      throw CommandFailed(fmt::format("cannot create '{}': {}", temp_.string(), ec.message()));
  }
  OutputFiles(const OutputFiles&) = delete;
  OutputFiles& operator=(const OutputFiles&) = delete;
  ~OutputFiles() {
    std::error_code ignored;
    fs::remove_all(temp_, ignored);
  }

  void write_png(const std::string& name, const cv::Mat& image) {
    const fs::path path = temp_ / name;
    bool ok = false;
    try {
      ok = cv::imwrite(path.string(), image);
    } catch (const cv::Exception& e) {
      throw CommandFailed(fmt::format("cannot write '{}': {}", path.string(), e.what()));
    }
    if (!ok) throw CommandFailed(fmt::format("cannot write '{}'", path.string()));
    names_.push_back(name);
  }

  void write_text(const std::string& name, const std::string& text) {
    const fs::path path = temp_ / name;
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out << text;
    out.close();
    if (!out) throw CommandFailed(fmt::format("cannot write '{}'", path.string()));
    names_.push_back(name);
  }

  /// Renames every file to its name in OUTDIR, in the order written (render.json last). An old
  /// render.json goes first, so that none describes a mix of old and new images meanwhile. When
  /// a rename fails, the files already moved go too: no half set is left without its render.json.
  void commit() {
    std::error_code ec;
    fs::remove(out_ / "render.json", ec);
    for (std::size_t i = 0; i < names_.size(); ++i) {
      const std::string& name = names_[i];
      fs::rename(temp_ / name, out_ / name, ec);
      if (ec) {
        std::error_code ignored;
        for (std::size_t j = 0; j < i; ++j) fs::remove(out_ / names_[j], ignored);
        throw CommandFailed(fmt::format("cannot rename '{}' to '{}': {}", (temp_ / name).string(),
                                        (out_ / name).string(), ec.message()));
      }
    }
  }

 private:
  fs::path out_;
  fs::path temp_;
  std::vector<std::string> names_;
};

json number_or_null(const std::optional<double>& v) {
  return v ? json(*v) : json(nullptr);
}

json intrinsics_json(const Intrinsics& k) {
  return {{"width", k.width}, {"height", k.height}, {"fx", k.fx},
          {"fy", k.fy},       {"cx", k.cx},         {"cy", k.cy}};
}

/// The unsupported areas of one slice, with the azimuths their columns cover (column c spans
/// azimuths 360 c / N .. 360 (c + 1) / N degrees).
json coverage_json(const std::string& file, const pipeline::SliceInfo& info,
                   const pipeline::SliceCoverage& c, int slice_width) {
  json regions = json::array();
  for (const cv::Rect& r : c.unsupported_regions) {
    regions.push_back(
        {{"box", {r.x, r.y, r.width, r.height}},
         {"azimuth_deg", {360.0 * r.x / slice_width, 360.0 * (r.x + r.width) / slice_width}}});
  }
  return {{"file", file},
          {"omega_deg", rad_to_deg(info.omega_rad)},
          {"unsupported_fraction", c.unsupported_fraction},
          {"out_of_view_fraction", c.out_of_view_fraction},
          {"regions", regions}};
}

}  // namespace

json equirect_json(const pipeline::EquirectLayout& l) {
  return {{"width", l.width},
          {"full_height", l.full_height},
          {"rows_with_content", {{"first", l.content.first}, {"count", l.content.count}}},
          {"rows", {{"first", l.output.first}, {"count", l.output.count}}},
          {"cropped", l.cropped()},
          {"bound_top", l.bound_top()},
          {"bound_bottom", l.bound_bottom()}};
}

void check_projection_options(const RenderArgs& a, render::Projection projection) {
  if (projection == render::Projection::equirect) return;
  if (a.crop) throw BadInput("--crop goes with --projection equirect (it crops the sphere's rows)");
  if (a.width != 0) throw BadInput("--width goes with --projection equirect");
}

namespace {

void run_render(const RenderArgs& a) {
  const auto started = Clock::now();
  const std::pair<bool, const char*> take_only[] = {
      {!a.sets.empty(), "--sets"},   {!a.shard.empty(), "--shard"},
      {!a.video.empty(), "--video"}, {!a.codec.empty(), "--codec"},
      {a.crf.has_value(), "--crf"},  {!a.shard_dirs.empty(), "--take-shard"}};
  for (const auto& [given, name] : take_only) {
    if (given) throw BadInput(fmt::format("{} goes with --take (a take's sets)", name));
  }
  const auto projection = value_or_bad_input(
      render::parse_projection(a.projection.empty() ? "cylindrical" : a.projection));
  check_projection_options(a, projection);
  const LoadedRig loaded = load_rig_or_default(a.rig_path);
  const config::Rig& rig = loaded.rig;
  const pipeline::RenderSettings settings = settings_of(a, rig);

  // The frames before the renderer: its tables take seconds at full scale.
  ProgressLine progress("render");
  auto t0 = Clock::now();
  const Frames frames = read_rig_frames(loaded, a.frames_dir, progress);
  const double read_ms = ms_since(t0);

  auto created = pipeline::OmnistereoRenderer::create(rig, settings);
  if (!created) throw BadInput(fmt::format("render settings: {}", created.error().message()));
  pipeline::OmnistereoRenderer& renderer = **created;

  pipeline::RenderResult result;
  const Result<void> rendered =
      renderer.render(frames.images, result, [&](std::string_view stage, double fraction) {
        progress.show(stage, fmt::format("{} {:3.0f}%", stage, 100 * fraction));
      });
  if (!rendered) {
    // The renderer names the camera whose frame it refuses: name its file instead.
    const Error& e = rendered.error();
    for (const config::CameraSpec& cam : rig.cameras) {
      if (e.where == cam.id)
        throw BadInput(
            fmt::format("{}: {}", (fs::path(a.frames_dir) / (cam.id + ".png")).string(), e.reason));
    }
    throw BadInput(fmt::format("render: {}", e.message()));
  }

  // File names: left, right, then slice_00.. in the renderer's order (omega from -W to +W).
  const std::vector<pipeline::SliceInfo>& infos = renderer.slices();
  if (infos.size() != result.slices.size() || result.coverage.size() != infos.size())
    throw CommandFailed("the renderer returned a different number of slices than it lists");
  std::vector<std::string> files;
  for (std::size_t i = 0; i < infos.size(); ++i)
    files.push_back(i == 0   ? std::string("left.png")
                    : i == 1 ? std::string("right.png")
                             : fmt::format("slice_{:02d}.png", i - 2));
  // Equirectangular: every slice projected (the coverage below stays in slice coordinates).
  std::optional<pipeline::EquirectLayout> layout;
  if (projection == render::Projection::equirect) {
    const auto equirect = value_or_bad_input(pipeline::EquirectProjection::create(
        renderer.ideal(), renderer.slice_size(), a.width, a.crop));
    layout = equirect.layout();
    for (cv::Mat& slice : result.slices) {
      cv::Mat projected;
      equirect.project(slice, projected);
      slice = projected;
    }
  }
  cv::Mat stereo;
  cv::vconcat(result.slices[0], result.slices[1], stereo);

  t0 = Clock::now();
  OutputFiles out(a.out_dir);
  const std::size_t total_files = infos.size() + 1;
  std::size_t written = 0;
  const auto write = [&](const std::string& name, const cv::Mat& image) {
    progress.show("write", fmt::format("writing {}/{} {}", ++written, total_files, name));
    out.write_png(name, image);
  };
  write(files[0], result.slices[0]);
  write(files[1], result.slices[1]);
  write("stereo_tb.png", stereo);
  for (std::size_t i = 2; i < infos.size(); ++i) write(files[i], result.slices[i]);
  const double write_ms = ms_since(t0);
  progress.end();

  const SliceSize size = renderer.slice_size();
  const pipeline::StageTimings& tm = result.timings;
  const auto coverage = minimum_visible_depth_for_spacing(widest_ring_gap_rad(rig), rig.radius_m,
                                                          horizontal_fov(rig.ideal));
  json slices = json::array();
  json slice_coverage = json::array();
  for (std::size_t i = 0; i < infos.size(); ++i) {
    if (i >= 2) {
      slices.push_back({{"file", files[i]},
                        {"omega_deg", rad_to_deg(infos[i].omega_rad)},
                        {"column", infos[i].column_u}});
    }
    slice_coverage.push_back(coverage_json(files[i], infos[i], result.coverage[i], size.width));
  }
  const double total_ms = ms_since(started);
  const json info = {
      {"schema_version", kRenderJsonSchema},
      {"rig", loaded.label},
      {"frames", a.frames_dir},
      {"input",
       {{"cameras", frames.images.size()},
        {"bits", CV_MAT_DEPTH(frames.type) == CV_16U ? 16 : 8},
        {"channels", CV_MAT_CN(frames.type)}}},
      {"quality", pipeline::to_string(settings.quality)},
      {"method", pipeline::to_string(settings.method)},
      {"skip_agreeing_flow", settings.skip_agreeing_flow},
      {"threads", settings.threads},
      {"ipd_mm", a.ipd_mm},
      {"scale", settings.scale},
      {"trajectories",
       pipeline::to_string(pipeline::resolve(settings.trajectories, settings.quality))},
      {"projection", render::to_string(projection)},
      // The images' size per eye: the slice's, or the equirectangular rows they hold.
      {"width", result.slices[0].cols},
      {"height", result.slices[0].rows},
      {"slice", {{"width", size.width}, {"height", size.height}}},
      {"equirect", layout ? equirect_json(*layout) : json(nullptr)},
      {"ideal", intrinsics_json(renderer.ideal())},
      {"eyes",
       {{"omega_deg", rad_to_deg(renderer.eye_angle_rad())},
        {"left", {{"file", files[0]}, {"column", infos[0].column_u}}},
        {"right", {{"file", files[1]}, {"column", infos[1].column_u}}}}},
      {"stereo",
       {{"file", "stereo_tb.png"},
        {"layout", "top-bottom, left eye on top"},
        {"width", stereo.cols},
        {"height", stereo.rows}}},
      {"slices", slices},
      // render: the renderer's own total; total: the whole command up to render.json.
      {"timings_ms",
       {{"read", read_ms},
        {"rectify", tm.rectify_ms},
        {"flow", tm.flow_ms},
        {"slice", tm.slice_ms},
        {"render", tm.total_ms},
        {"write", write_ms},
        {"total", total_ms}}},
      {"coverage",
       {{"min_depth_from_center_m",
         number_or_null(coverage ? coverage->min_depth_from_center_m : std::nullopt)},
        {"min_depth_from_ring_m",
         number_or_null(coverage ? coverage->min_depth_from_ring_m : std::nullopt)},
        {"stereo_coverage", coverage && coverage->stereo_coverage},
        {"widest_gap_deg", rad_to_deg(widest_ring_gap_rad(rig))},
        {"hfov_deg", rad_to_deg(horizontal_fov(rig.ideal))},
        {"slices", slice_coverage}}},
      {"flow_usage",
       {{"strip_fraction", result.flow_usage.strip_fraction},
        {"flowed_fraction", result.flow_usage.flowed_fraction},
        {"skipped_fraction", result.flow_usage.skipped_fraction}}},
  };
  const std::string text = info.dump(2) + "\n";
  out.write_text("render.json", text);
  out.commit();

  if (a.json) std::cout << text;
  fmt::print(
      stderr,
      "render: {} frames ({}) -> {}: {}x{}{} stereo pair{} in {:.2f} s (read {:.2f}, "
      "rectify {:.2f}, flow {:.2f}, slice {:.2f}, write {:.2f} s); no support for "
      "{:.2f}% of left, {:.2f}% of right (out of view: {:.2f}%, {:.2f}%)\n",
      frames.images.size(), type_name(frames.type), a.out_dir, result.slices[0].cols,
      result.slices[0].rows, layout ? " equirect" : "",
      infos.size() > 2 ? fmt::format(" + {} slices", infos.size() - 2) : "", total_ms / 1e3,
      read_ms / 1e3, tm.rectify_ms / 1e3, tm.flow_ms / 1e3, tm.slice_ms / 1e3, write_ms / 1e3,
      100 * result.coverage[0].unsupported_fraction, 100 * result.coverage[1].unsupported_fraction,
      100 * result.coverage[0].out_of_view_fraction, 100 * result.coverage[1].out_of_view_fraction);
}

}  // namespace

void add_shared_render_options(CLI::App& cmd, RenderArgs& a, RenderOptionsOf of) {
  const bool render = of == RenderOptionsOf::render;
  cmd.add_option("--rig", a.rig_path,
                 render ? "Rig file (default: --frames the built-in sim16, --take the take's own)"
                        : "Rig file (default: the take's own), such as a calibrated one");
  cmd.add_option("--take-shard", a.shard_dirs,
                 "A folder of the take's segments on another disk (record --shard); repeatable");
  cmd.add_option("--quality", a.quality, "Flow quality: preview, balanced or best")
      ->capture_default_str();
  cmd.add_option("--method", a.method,
                 "slice-mapping, reference, homography-only, nearest-camera or depth-sgbm")
      ->capture_default_str();
  cmd.add_option("--ipd-mm", a.ipd_mm, "Interpupillary distance of the eyes")
      ->capture_default_str();
  cmd.add_option("--scale", a.scale, "Working scale S of the ideal camera, 0 < S <= 1")
      ->capture_default_str();
  cmd.add_option("--threads", a.threads,
                 render ? "Render threads (0: one per core)"
                        : "Render threads of each part (0: one per core it is given)")
      ->capture_default_str();
  cmd.add_flag("--no-skip-flow", a.no_skip_flow,
               "Compute the flow even where the pre-aligned neighbours already agree");
  cmd.add_option("--projection", a.projection,
                 render ? "cylindrical (the slices as they are; --frames' default) or equirect "
                          "(the full sphere, 2:1 per eye; --take's default)"
                        : "equirect (the full sphere, 2:1 per eye; the default) or cylindrical "
                          "(the slices as they are)");
  cmd.add_flag("--crop", a.crop,
               "equirect: only the rows with content (the video's metadata carries the crop)");
  cmd.add_option("--width", a.width,
                 "equirect: the width W per eye, even (default: the slice width, made even)");
  cmd.add_option("--sets", a.sets,
                 render ? "--take: the set indices A:B (half-open; default all)"
                        : "The set indices A:B (half-open; default all)");
  cmd.add_option("--codec", a.codec,
                 render ? "h264, hevc or prores (default: prores for .mov, else h264)"
                        : "h264, hevc (the video take.mp4) or prores (take.mov); default h264");
  cmd.add_option("--crf", a.crf,
                 "H.264/HEVC quality: constant rate factor (default 18 / 20; 0 "
                 "with h264: lossless)");
  cmd.add_option("--preset", a.preset, "x264/x265 speed preset (ultrafast .. veryslow)")
      ->capture_default_str();
  cmd.add_option("--segment-sets", a.segment_sets,
                 render ? "--take --video: sets per resumable part of the video (a restart "
                          "redoes at most one part)"
                        : "Sets per resumable part of the video (a restart redoes at most one "
                          "part; a farm's parts are whole ones)")
      ->capture_default_str();
  cmd.add_option("--reuse-sets", a.reuse_sets,
                 "--take: each set keeps the correspondences of what did not change since the "
                 "set before, starting afresh every N sets (a shard or a restart renders as "
                 "one run does; best a divisor of --segment-sets); 1: every set on its own")
      ->capture_default_str();
}

void add_render_command(CLI::App& app) {
  auto a = std::make_shared<RenderArgs>();
  CLI::App* cmd = app.add_subcommand(
      "render",
      "Render to the omnistereo pair. --frames: one set of camera frames (FRAMES/<id>.png per "
      "rig camera, 8- or 16-bit, grey or RGB, all of one type) to OUT/left.png, right.png, "
      "stereo_tb.png (left eye on top), slice_NN.png with --slices, and render.json (parameters, "
      "timings, coverage). --take: a recorded take's sets to a stereo 360 video (--video) or to "
      "OUT/stereo_tb_NNNNNN.png, one per set index, and render.json; started again with the same "
      "command it continues where it stopped. Files appear only when complete, render.json "
      "last.");
  auto* frames =
      cmd->add_option("--frames", a->frames_dir, "Directory holding <id>.png per camera");
  auto* take = cmd->add_option("--take", a->take_dir, "A recorded take's folder");
  frames->excludes(take);
  cmd->add_option("--out", a->out_dir, "Output directory (created when missing)")->required();
  add_shared_render_options(*cmd, *a, RenderOptionsOf::render);
  cmd->add_option("--slices", a->slices,
                  "Also K head-motion slices at omega evenly spaced over [-W, W] (K >= 2; "
                  "--frames)");
  cmd->add_option("--max-omega-deg", a->max_omega_deg, "W for --slices, in degrees");
  cmd->add_option("--shard", a->shard,
                  "--take: part I/N (0 <= I < N) of those sets, cut at whole video parts; "
                  "auto/N: I from an array job's task index (SLURM_ARRAY_TASK_ID, "
                  "JOB_COMPLETION_INDEX, AWS_BATCH_JOB_ARRAY_INDEX or OMNICAP_SHARD_INDEX)");
  cmd->add_option("--video", a->video,
                  "--take: the video file (.mp4: H.264 or HEVC; .mov: ProRes); without it, an "
                  "image sequence");
  cmd->add_flag("--json", a->json, "Also print render.json on stdout");
  cmd->callback([a] {
    if (!a->take_dir.empty()) {
      run_render_take(*a);
    } else if (!a->frames_dir.empty()) {
      run_render(*a);
    } else {
      throw BadInput("give --frames DIR (one set of frames) or --take DIR (a recorded take)");
    }
  });
}

}  // namespace omnicap::cli
