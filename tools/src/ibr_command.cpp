// omnicap ibr: a new perspective view from a ray database (Ichimura's virtual 1D cameras,
// pipeline/virtual_view.h; shared/spec/interfaces.md, "Virtual-camera rendering from a ray
// database"; docs/ibr-format.md). The database is a camera path (--db DIR --path PATH.csv) or the
// rig's ring (--rig RIG --frames DIR: one set, rectified onto the ideal ring cameras).
//
// Columns of the view that no database camera recorded are left black and named, and the command
// then fails (exit 1) after writing the view: a partial view is never passed off as whole.
// VIEW.png is written under a temporary name and renamed, so an old file is replaced only by a
// complete one.

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <memory>
#include <string>
#include <system_error>
#include <vector>

#include <fmt/core.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "cli.h"
#include "frame_files.h"
#include "omnicap/config/virtual_view.h"
#include "omnicap/core/ring_camera.h"
#include "omnicap/pipeline/rectify.h"
#include "omnicap/pipeline/virtual_view.h"
#include "rig_source.h"

namespace omnicap::cli {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::ordered_json;
using Clock = std::chrono::steady_clock;

struct IbrArgs {
  std::string db_dir;
  std::string path_csv;
  std::string rig_path;
  std::string frames_dir;
  std::string view_yaml;
  std::string out;
  bool no_scaling = false;
  int aperture = 3;
  bool json = false;
};

/// The database and its frames, from --db/--path or --rig/--frames.
struct Database {
  pipeline::RayDatabase db;
  Frames frames;
  std::string label;
};

Database read_path_database(const IbrArgs& a, ProgressLine& progress) {
  const auto path = config::load_camera_path(a.path_csv);
  if (!path) throw BadInput(path.error());
  std::error_code ec;
  if (!fs::is_directory(a.db_dir, ec))
    throw BadInput(fmt::format("--db {}: not a directory", a.db_dir));
  Database d;
  d.label = a.path_csv;
  for (std::size_t i = 0; i < path->size(); ++i) {
    const config::PathFrame& row = (*path)[i];
    progress.show("read", fmt::format("reading frames {}/{}", i + 1, path->size()));
    const fs::path file = fs::path(a.db_dir) / row.file;
    cv::Mat image =
        read_frame(file, fmt::format("the frame of {}:{}", a.path_csv, row.line), progress);
    if (!d.frames.images.empty() && image.size() != d.frames.images[0].size()) {
      throw BadInput(
          fmt::format("{}: {}x{} pixels, but {} is {}x{}; the frames of a database "
                      "share one size",
                      file.string(), image.cols, image.rows, d.frames.first.string(),
                      d.frames.images[0].cols, d.frames.images[0].rows));
    }
    add_frame(d.frames, std::move(image), file);
    d.db.cameras.push_back(row.camera);
  }
  d.db.frame_size = d.frames.images[0].size();
  // interfaces.md: all frames share one cx, cy = the image centre.
  d.db.principal =
      cv::Point2d(0.5 * (d.db.frame_size.width - 1), 0.5 * (d.db.frame_size.height - 1));
  return d;
}

Database read_ring_database(const IbrArgs& a, ProgressLine& progress) {
  const LoadedRig loaded = load_rig_or_default(a.rig_path);
  Database d;
  d.label = loaded.label;
  Frames raw = read_rig_frames(loaded, a.frames_dir, progress);
  auto db = pipeline::ring_database(loaded.rig);
  if (!db) throw BadInput(fmt::format("{}: {}", loaded.label, db.error().message()));
  d.db = std::move(*db);
  // Undistorted and turned onto the ideal ring cameras: the pinholes of the database.
  for (std::size_t i = 0; i < raw.images.size(); ++i) {
    progress.show("rectify", fmt::format("rectifying {}/{}", i + 1, raw.images.size()));
    auto map = pipeline::make_rectify_map(loaded.rig, i, 1);
    if (!map) throw BadInput(fmt::format("{}: {}", loaded.label, map.error().message()));
    cv::Mat rectified;
    cv::Mat scratch;
    if (auto ok = pipeline::rectify(*map, raw.images[i], rectified, scratch); !ok) {
      throw BadInput(fmt::format("{}: {}", loaded.label, ok.error().message()));
    }
    add_frame(d.frames, std::move(rectified), raw.first);
  }
  return d;
}

/// "0-29" or "7".
std::string column_range(const pipeline::MissingColumns& m) {
  return m.first == m.last ? fmt::format("{}", m.first) : fmt::format("{}-{}", m.first, m.last);
}

void write_image(const fs::path& out, const cv::Mat& image) {
  // The temporary name keeps the extension: imwrite picks the format by it.
  const fs::path tmp =
      out.parent_path() / ("." + out.stem().string() + ".partial" + out.extension().string());
  bool ok = false;
  try {
    ok = cv::imwrite(tmp.string(), image);
  } catch (const cv::Exception&) {
    ok = false;
  }
  std::error_code ec;
  if (!ok) {
    fs::remove(tmp, ec);
    fmt::print(stderr, "omnicap: --out {}: cannot write the image (to {})\n", out.string(),
               tmp.string());
    throw Failed();
  }
  fs::rename(tmp, out, ec);
  if (ec) {
    fmt::print(stderr, "omnicap: --out {}: cannot rename {} to it: {}\n", out.string(),
               tmp.string(), ec.message());
    fs::remove(tmp, ec);
    throw Failed();
  }
}

int run_ibr(const IbrArgs& a) {
  const auto started = Clock::now();
  const bool path_mode = !a.db_dir.empty() || !a.path_csv.empty();
  const bool ring_mode = !a.frames_dir.empty() || !a.rig_path.empty();
  if (path_mode == ring_mode) {
    throw BadInput(
        "give either --db DIR --path PATH.csv (a camera path) or --rig RIG --frames DIR (the "
        "rig's ring)");
  }
  if (path_mode && (a.db_dir.empty() || a.path_csv.empty()))
    throw BadInput("--db and --path go together");
  if (ring_mode && a.frames_dir.empty()) throw BadInput("--rig needs --frames DIR");
  if (a.aperture < 1) throw BadInput(fmt::format("--aperture {}: at least 1 camera", a.aperture));
  const fs::path out(a.out);
  std::error_code ec;
  const fs::path out_dir = out.parent_path().empty() ? fs::path(".") : out.parent_path();
  if (!fs::is_directory(out_dir, ec))
    throw BadInput(fmt::format("--out {}: {} is not a directory", a.out, out_dir.string()));
  if (!cv::haveImageWriter(a.out))
    throw BadInput(fmt::format("--out {}: no image format for this extension (use .png)", a.out));

  const auto view = config::load_virtual_view(a.view_yaml);
  if (!view) throw BadInput(view.error());

  ProgressLine progress("ibr");
  const auto read_start = Clock::now();
  Database d = path_mode ? read_path_database(a, progress) : read_ring_database(a, progress);
  const double read_ms = ms_since(read_start);

  progress.show("plan", fmt::format("planning {} columns", view->width));
  const auto plan_start = Clock::now();
  pipeline::VirtualViewSettings settings;
  settings.scaling = !a.no_scaling;
  settings.aperture = a.aperture;
  auto renderer = pipeline::VirtualViewRenderer::create(d.db, *view, settings);
  if (!renderer) throw BadInput(renderer.error());
  const double plan_ms = ms_since(plan_start);

  progress.show("render", "rendering");
  const auto render_start = Clock::now();
  cv::Mat image;
  auto stats = renderer->render(d.frames.images, image);
  if (!stats) throw BadInput(stats.error());
  const double render_ms = ms_since(render_start);

  progress.show("write", fmt::format("writing {}", a.out));
  const auto write_start = Clock::now();
  write_image(out, image);
  const double write_ms = ms_since(write_start);
  progress.end();

  const auto& missing = renderer->missing_columns();
  json missing_json = json::array();
  for (const pipeline::MissingColumns& m : missing) {
    missing_json.push_back({{"first", m.first}, {"last", m.last}, {"reason", m.reason}});
  }
  const json info = {
      {"out", a.out},
      {"database",
       {{"source", d.label},
        {"cameras", d.db.cameras.size()},
        {"ring", d.db.ring},
        {"frame_width", d.db.frame_size.width},
        {"frame_height", d.db.frame_size.height}}},
      {"width", view->width},
      {"height", view->height},
      {"scaling", settings.scaling},
      {"aperture", settings.aperture},
      {"columns_rendered", renderer->planned_columns()},
      {"missing_columns", missing_json},
      {"black_pixels", stats->black_pixels},
      {"timings_ms",
       {{"read", read_ms},
        {"plan", plan_ms},
        {"render", render_ms},
        {"write", write_ms},
        {"total", ms_since(started)}}},
  };
  if (a.json) std::cout << info.dump(2) << "\n";
  fmt::print(stderr,
             "ibr: {} {} ({} frames{}) -> {}: {}x{}{}, {} of {} columns in {:.1f} ms (read {:.1f}, "
             "plan {:.1f}, render {:.1f}, write {:.1f} ms)\n",
             d.db.ring ? "ring" : "path", d.label, d.db.cameras.size(),
             d.db.ring ? ", rectified" : "", a.out, view->width, view->height,
             settings.scaling ? "" : " without scaling", renderer->planned_columns(), view->width,
             ms_since(started), read_ms, plan_ms, render_ms, write_ms);
  if (missing.empty()) return kExitOk;
  int count = 0;
  for (const pipeline::MissingColumns& m : missing) count += m.last - m.first + 1;
  fmt::print(stderr,
             "ibr: error: {} of the {} columns of {} are outside the database and left black (the "
             "view was written with them):\n",
             count, view->width, a.out);
  for (const pipeline::MissingColumns& m : missing) {
    fmt::print(stderr, "  columns {}: {}\n", column_range(m), m.reason);
  }
  return kExitFailure;
}

}  // namespace

void add_ibr_command(CLI::App& app) {
  auto a = std::make_shared<IbrArgs>();
  CLI::App* cmd = app.add_subcommand(
      "ibr",
      "Render a perspective view from a ray database with Ichimura's virtual 1D cameras: each "
      "column from the database frames recorded where its ray crosses the camera path, rows "
      "scaled for the right aspect ratio at the proxy, 3 cameras blended. The database is a "
      "camera path (--db DIR --path PATH.csv) or the rig's ring (--rig RIG --frames DIR, "
      "<id>.png per camera). Columns outside the database are left black and named (exit 1).");
  cmd->add_option("--db", a->db_dir, "Directory of the database frames (PATH.csv's files)");
  cmd->add_option("--path", a->path_csv, "Camera path: file,tx,tz,phi_deg,f_px per frame");
  cmd->add_option("--rig", a->rig_path, "Rig file (default: the built-in sim16), with --frames");
  cmd->add_option("--frames", a->frames_dir, "Directory holding <id>.png per rig camera");
  cmd->add_option("--view", a->view_yaml, "The virtual view (VIEW.yaml)")->required();
  cmd->add_option("--out", a->out, "The view's image file (PNG)")->required();
  cmd->add_flag("--no-scaling", a->no_scaling, "Skip the aspect-ratio correction (Step 7)");
  cmd->add_option("--aperture", a->aperture, "Database cameras blended per column (Step 8)")
      ->capture_default_str();
  cmd->add_flag("--json", a->json, "Print a summary as JSON on stdout");
  cmd->callback([a] {
    if (run_ibr(*a) != kExitOk) throw Failed();
  });
}

}  // namespace omnicap::cli
