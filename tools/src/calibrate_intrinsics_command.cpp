// omnicap calibrate board | intrinsics: a printable board, and each camera's lens from views of
// it (shared/spec/interfaces.md, "Calibration"; docs/calibration.md). The work is calib/'s; this
// file reads the files, runs it on every core and reports.

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "cli.h"
#include "frame_files.h"
#include "omnicap/calib/board.h"
#include "omnicap/calib/intrinsics.h"
#include "omnicap/config/board.h"
#include "omnicap/config/rig.h"
#include "rig_source.h"

namespace omnicap::cli {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;
using Clock = std::chrono::steady_clock;

/// Refuses an output file whose directory is missing or not a directory, before any work.
void check_out_dir(const fs::path& out, const std::string& option) {
  const fs::path dir = out.parent_path().empty() ? fs::path(".") : out.parent_path();
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) {
    throw BadInput(fmt::format("{} {}: the directory '{}' does not exist", option, out.string(),
                               dir.string()));
  }
  if (fs::is_directory(out, ec)) {
    throw BadInput(fmt::format("{} {}: is a directory", option, out.string()));
  }
}

struct BoardCommand {
  std::string board_path;
  std::string out;
  int dpi = 300;
};

/// A ChArUco board whose markers leave a thin white margin round the corners: allowed, but its
/// corners are refined in a small window (docs/calibration.md, "Boards").
void warn_of_thin_marker_margin(const config::Board& board, const std::string& path) {
  if (board.type != config::BoardType::charuco || board.marker_m <= 0.65 * board.square_m) return;
  fmt::print(stderr,
             "calibrate: warning: {}: marker_m {} is {:.2f} of square_m {}; markers of about 0.6 "
             "of the square leave the corners' refinement more room (docs/calibration.md)\n",
             path, board.marker_m, board.marker_m / board.square_m, board.square_m);
}

void run_board(const BoardCommand& o) {
  const config::Board board = value_or_bad_input(config::load_board_file(o.board_path));
  warn_of_thin_marker_margin(board, o.board_path);
  check_out_dir(o.out, "--out");
  const calib::PrintedBoard printed = value_or_bad_input(calib::draw_board(board, o.dpi));
  const auto png = calib::board_png(board, printed);
  if (!png) throw CommandFailed(png.error().message());
  write_atomically(o.out, png->data(), png->size());
  const std::string text = calib::describe_printed_board(board, printed);
  fmt::print(stderr, "calibrate board: wrote {}: {}\n", o.out, text);
  fmt::print(
      stderr,
      "calibrate board: print it at 100 % (no \"fit to page\") and measure a row of squares: "
      "{} squares should span {:.2f} mm\n",
      board.cols, board.cols * printed.square_mm);
}

struct IntrinsicsCommand {
  std::string board_path;
  std::string images_dir;
  std::string rig_path;
  std::string out;
  std::string model = "pinhole";
  bool json = false;
  int min_views = 8;
  double max_blur_px = calib::IntrinsicsOptions{}.max_edge_width_px;
  double max_tilt_deg = calib::IntrinsicsOptions{}.max_tilt_deg;
  unsigned threads = 0;
};

/// One camera's views on disk.
struct CameraFiles {
  std::size_t camera = 0;  // index in the rig
  std::vector<fs::path> views;
};

/// The folders of DIR matched to the rig's cameras: every folder must be a camera of the rig and
/// every camera must have a folder with at least one .png.
std::vector<CameraFiles> list_views(const fs::path& dir, const LoadedRig& loaded) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) {
    throw BadInput(fmt::format("--images {}: not a directory", dir.string()));
  }
  std::map<std::string, fs::path> folders;
  for (const auto& entry : fs::directory_iterator(dir, ec)) {
    if (entry.is_directory()) folders.emplace(entry.path().filename().string(), entry.path());
  }
  if (ec) throw BadInput(fmt::format("--images {}: cannot list: {}", dir.string(), ec.message()));
  for (const auto& [name, path] : folders) {
    if (!loaded.rig.camera_index(name)) {
      throw BadInput(
          fmt::format("--images {}: folder '{}' is not a camera of {} (its cameras "
                      "are {} ... {})",
                      dir.string(), name, loaded.label, loaded.rig.cameras.front().id,
                      loaded.rig.cameras.back().id));
    }
  }
  std::vector<CameraFiles> out;
  for (std::size_t i = 0; i < loaded.rig.cameras.size(); ++i) {
    const std::string& id = loaded.rig.cameras[i].id;
    const auto folder = folders.find(id);
    if (folder == folders.end()) {
      throw BadInput(fmt::format("camera {} of {}: no folder {} with its views", id, loaded.label,
                                 (dir / id).string()));
    }
    CameraFiles files{i, {}};
    for (const auto& entry : fs::directory_iterator(folder->second, ec)) {
      std::string ext = entry.path().extension().string();
      std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
      if (entry.is_regular_file() && ext == ".png") files.views.push_back(entry.path());
    }
    std::sort(files.views.begin(), files.views.end());
    if (files.views.empty()) {
      throw BadInput(fmt::format("camera {}: no .png views in {}", id, folder->second.string()));
    }
    out.push_back(std::move(files));
  }
  return out;
}

/// A view file as 8-bit grey, or why not.
Result<cv::Mat> read_view(const fs::path& path, const Intrinsics& k, const std::string& camera,
                          const std::string& rig_label) {
  cv::Mat image = cv::imread(path.string(), cv::IMREAD_UNCHANGED);
  if (image.empty()) return fail(path.string(), "cannot read as an image");
  if (image.cols != k.width || image.rows != k.height) {
    return fail(path.string(), fmt::format("{} x {} px, but camera {} of {} is {} x {}", image.cols,
                                           image.rows, camera, rig_label, k.width, k.height));
  }
  if (image.depth() == CV_16U) image.convertTo(image, CV_8U, 1.0 / 257);
  if (image.depth() != CV_8U) return fail(path.string(), "expected an 8- or 16-bit image");
  if (image.channels() == 3) cv::cvtColor(image, image, cv::COLOR_BGR2GRAY);
  if (image.channels() == 4) cv::cvtColor(image, image, cv::COLOR_BGRA2GRAY);
  if (image.channels() == 2) {
    cv::Mat planes[2];
    cv::split(image, planes);
    image = planes[0];
  }
  return image;
}

/// RIG_OUT.yaml -> RIG_OUT.coverage
fs::path coverage_dir(const fs::path& out) {
  fs::path dir = out;
  dir.replace_extension(".coverage");
  return dir;
}

json intrinsics_json(const Intrinsics& k) {
  return {{"width", k.width}, {"height", k.height}, {"fx", k.fx},
          {"fy", k.fy},       {"cx", k.cx},         {"cy", k.cy}};
}

void run_intrinsics(const IntrinsicsCommand& o) {
  const auto started = Clock::now();
  const config::Board board = value_or_bad_input(config::load_board_file(o.board_path));
  warn_of_thin_marker_margin(board, o.board_path);
  const LoadedRig loaded = load_rig_or_default(o.rig_path);
  check_out_dir(o.out, "--out");
  if (o.min_views < 1) throw BadInput(fmt::format("--min-views {}: at least 1", o.min_views));
  const std::vector<CameraFiles> cameras = list_views(o.images_dir, loaded);

  calib::IntrinsicsOptions options;
  options.model = o.model == "fisheye" ? LensModel::fisheye : LensModel::pinhole;
  options.min_views = o.min_views;
  options.max_edge_width_px = o.max_blur_px;
  options.max_tilt_deg = o.max_tilt_deg;

  // Every view of every camera is one task: the cores stay busy even when a camera has few.
  struct Task {
    std::size_t camera;  // index into `cameras`
    std::size_t view;
  };
  std::vector<Task> tasks;
  std::vector<std::vector<calib::ViewDetection>> detections(cameras.size());
  for (std::size_t c = 0; c < cameras.size(); ++c) {
    detections[c].resize(cameras[c].views.size());
    for (std::size_t v = 0; v < cameras[c].views.size(); ++v) tasks.push_back({c, v});
  }
  std::vector<std::optional<Error>> read_errors(tasks.size());
  // OpenCV on one thread per call: a call per core beats OpenCV's own threading (DESIGN.md).
  const int opencv_threads = cv::getNumThreads();
  cv::setNumThreads(1);
  const auto detect_started = Clock::now();
  calib::for_each_index(tasks.size(), o.threads, [&](std::size_t t) {
    const Task& task = tasks[t];
    const config::CameraSpec& spec = loaded.rig.cameras[cameras[task.camera].camera];
    const fs::path& path = cameras[task.camera].views[task.view];
    auto image = read_view(path, spec.intrinsics, spec.id, loaded.label);
    if (!image) {
      read_errors[t] = image.error();
      return;
    }
    detections[task.camera][task.view] =
        calib::detect_view(board, path.filename().string(), *image, spec.intrinsics, options);
  });
  const double detect_s = std::chrono::duration<double>(Clock::now() - detect_started).count();
  for (const auto& e : read_errors) {
    if (e) {
      cv::setNumThreads(opencv_threads);
      throw BadInput(*e);
    }
  }

  std::vector<Result<calib::CameraIntrinsics>> estimates(cameras.size(), fail("", "not estimated"));
  const auto calibrate_started = Clock::now();
  calib::for_each_index(cameras.size(), o.threads, [&](std::size_t c) {
    const config::CameraSpec& spec = loaded.rig.cameras[cameras[c].camera];
    estimates[c] =
        calib::calibrate_intrinsics(spec.id, board, detections[c], spec.intrinsics, options);
  });
  cv::setNumThreads(opencv_threads);
  const double calibrate_s =
      std::chrono::duration<double>(Clock::now() - calibrate_started).count();

  // The report: on stdout, or on stderr (the log) when stdout carries the JSON.
  std::FILE* report = o.json ? stderr : stdout;
  json cameras_json = json::array();
  std::vector<std::string> failures;
  double squared_sum = 0;
  std::size_t corner_count = 0;
  for (std::size_t c = 0; c < cameras.size(); ++c) {
    const config::CameraSpec& spec = loaded.rig.cameras[cameras[c].camera];
    const auto& estimate = estimates[c];
    json rejected = json::array();
    for (const calib::ViewDetection& v : detections[c]) {
      if (v.rejected.empty()) continue;
      rejected.push_back({{"view", v.name}, {"reason", v.rejected}});
    }
    if (!estimate) {
      fmt::print(report, "{}: no estimate: {}\n", spec.id, estimate.error().reason);
      for (const auto& r : rejected) {
        fmt::print(report, "  rejected {}: {}\n", r["view"].get<std::string>(),
                   r["reason"].get<std::string>());
      }
      failures.push_back(estimate.error().message());
      continue;
    }
    const calib::CameraIntrinsics& e = *estimate;
    const Intrinsics& k = e.intrinsics;
    const Distortion& d = e.distortion;
    const std::string lens =
        d.is_fisheye() ? fmt::format("fisheye k1 {:.5f} k2 {:.5f} k3 {:.5f} k4 {:.5f}",
                                     d.fisheye[0], d.fisheye[1], d.fisheye[2], d.fisheye[3])
                       : fmt::format("k1 {:.5f} k2 {:.5f} p1 {:.6f} p2 {:.6f} k3 {:.5f}", d.k1,
                                     d.k2, d.p1, d.p2, d.k3);
    fmt::print(report,
               "{}: rms {:.3f} px from {} of {} views; fx {:.2f} fy {:.2f} cx {:.2f} cy {:.2f}; "
               "{} (was fx {:.2f} fy {:.2f} cx {:.2f} cy {:.2f})\n",
               spec.id, e.rms_px, e.views.size(), detections[c].size(), k.fx, k.fy, k.cx, k.cy,
               lens, spec.intrinsics.fx, spec.intrinsics.fy, spec.intrinsics.cx,
               spec.intrinsics.cy);
    std::string per_view;
    json views_json = json::array();
    for (const calib::ViewError& v : e.views) {
      per_view += fmt::format("{}{} {:.3f}", per_view.empty() ? "" : ", ", v.name, v.rms_px);
      views_json.push_back({{"view", v.name}, {"rms_px", v.rms_px}, {"corners", v.corners}});
      squared_sum += v.rms_px * v.rms_px * v.corners;
      corner_count += static_cast<std::size_t>(v.corners);
    }
    fmt::print(report, "  view rms (px): {}\n", per_view);
    for (const auto& r : rejected) {
      fmt::print(report, "  rejected {}: {}\n", r["view"].get<std::string>(),
                 r["reason"].get<std::string>());
    }
    fmt::print(report, "  coverage: {}\n", e.coverage.summary);
    if (e.coverage.poor) {
      fmt::print(stderr,
                 "calibrate intrinsics: warning: {}: poor coverage ({}): the lens is extrapolated "
                 "where no corners fell; film more views with the board near the image's edges "
                 "and corners\n",
                 spec.id, e.coverage.summary);
    }
    // The lens as the rig file holds it: `distortion` (pinhole) or `fisheye`, never both.
    const bool fisheye = d.is_fisheye();
    const json coefficients =
        fisheye ? json::array({d.fisheye[0], d.fisheye[1], d.fisheye[2], d.fisheye[3]})
                : json::array({d.k1, d.k2, d.p1, d.p2, d.k3});
    cameras_json.push_back(
        {{"id", spec.id},
         {"model", to_string(d.model)},
         {"rms_px", e.rms_px},
         {"views_used", e.views.size()},
         {"views_rejected", rejected},
         {"views", views_json},
         {"intrinsics", intrinsics_json(k)},
         {fisheye ? "fisheye" : "distortion", coefficients},
         {"coverage",
          {{"cells", calib::kCoverageCols * calib::kCoverageRows},
           {"cells_filled", e.coverage.cells_filled},
           {"border_cells", 2 * (calib::kCoverageCols + calib::kCoverageRows) - 4},
           {"border_cells_filled", e.coverage.border_cells_filled},
           {"empty_corners", e.coverage.empty_corners},
           {"poor", e.coverage.poor},
           {"picture", (coverage_dir(o.out) / (spec.id + ".png")).string()}}}});
  }
  if (!failures.empty()) {
    std::string message = failures.front();
    if (failures.size() > 1) {
      message += fmt::format(" (and {} more cameras without an estimate)", failures.size() - 1);
    }
    throw BadInput(message + "; nothing written");
  }

  // The coverage pictures first, the rig last: a rig on disk means the whole run finished.
  const fs::path pictures = coverage_dir(o.out);
  std::error_code ec;
  fs::create_directories(pictures, ec);
  if (ec)
    throw CommandFailed(fmt::format("cannot create '{}': {}", pictures.string(), ec.message()));
  config::Rig rig = loaded.rig;
  for (std::size_t c = 0; c < cameras.size(); ++c) {
    config::CameraSpec& spec = rig.cameras[cameras[c].camera];
    const calib::CameraIntrinsics& e = *estimates[c];
    const cv::Mat picture =
        calib::coverage_image(detections[c], spec.intrinsics.width, spec.intrinsics.height,
                              fmt::format("{}: {} views, rms {:.3f} px; {}", spec.id,
                                          e.views.size(), e.rms_px, e.coverage.summary));
    std::vector<unsigned char> png;
    if (!cv::imencode(".png", picture, png)) throw CommandFailed("cannot encode a coverage PNG");
    write_atomically(pictures / (spec.id + ".png"), png.data(), png.size());
    spec.intrinsics = e.intrinsics;
    // The estimate replaces the lens whole: a fisheye one writes `fisheye` and drops any
    // `distortion`, a pinhole one the other way round (rig_to_yaml writes the model's field).
    spec.distortion = e.distortion;
    spec.distortion_given = true;
  }
  if (!rig.ideal_given) rig.ideal = config::mean_intrinsics(rig.cameras);
  if (auto saved = config::save_rig_file(rig, o.out); !saved) {
    throw CommandFailed(saved.error().message());
  }
  const double seconds = std::chrono::duration<double>(Clock::now() - started).count();
  fmt::print(report, "wrote {} ({} cameras) and the coverage pictures in {}/ in {:.2f} s\n", o.out,
             cameras.size(), pictures.string(), seconds);
  if (o.json) {
    const json out = {{"model", to_string(options.model)},
                      {"cameras", cameras_json},
                      {"rms_px", corner_count ? std::sqrt(squared_sum / corner_count) : 0.0},
                      {"rig", o.out},
                      {"seconds", seconds},
                      {"detect_seconds", detect_s},
                      {"calibrate_seconds", calibrate_s}};
    fmt::print("{}\n", out.dump(2));
  }
}

}  // namespace

void add_calibrate_board(CLI::App& calibrate) {
  auto b = std::make_shared<BoardCommand>();
  CLI::App* board = calibrate.add_subcommand(
      "board",
      "Write a printable calibration board (a chessboard or a ChArUco board, BOARD.yaml as in "
      "interfaces.md) as a PNG at --dpi, with a light margin of one square; its exact printed "
      "size is in the PNG's pHYs and text chunks and in the log. Written atomically.");
  board->add_option("--board", b->board_path, "Board file (YAML)")->required();
  board->add_option("--out", b->out, "The PNG to write")->required();
  board->add_option("--dpi", b->dpi, "Printer resolution, dots per inch")
      ->check(CLI::Range(1, 2400))
      ->capture_default_str();
  board->callback([b] { run_board(*b); });
}

void add_calibrate_intrinsics(CLI::App& calibrate) {
  auto i = std::make_shared<IntrinsicsCommand>();
  CLI::App* intrinsics = calibrate.add_subcommand(
      "intrinsics",
      "Estimate each camera's intrinsics and lens from views of a board: DIR holds "
      "<camera id>/*.png. Views without the board, blurred, too oblique or with too few corners "
      "are rejected with the reason; writes the rig with each camera's intrinsics and lens "
      "replaced (`distortion` for --model pinhole, `fisheye` for --model fisheye; everything "
      "else kept) and a coverage picture per camera in "
      "RIG_OUT.coverage/. Exit 2 naming the camera or file when the input cannot support an "
      "estimate; the rig is then not written.");
  intrinsics->add_option("--board", i->board_path, "Board file (YAML)")->required();
  intrinsics->add_option("--images", i->images_dir, "DIR with one folder of views per camera")
      ->required();
  intrinsics->add_option("--rig", i->rig_path, "The rig file whose cameras the views are of")
      ->required();
  intrinsics->add_option("--out", i->out, "The rig file to write")->required();
  intrinsics
      ->add_option("--model", i->model,
                   "Lens model: pinhole (OpenCV's k1 k2 p1 p2 k3, the rig's `distortion`) or "
                   "fisheye (OpenCV's equidistant k1 k2 k3 k4, the rig's `fisheye`; fields of "
                   "view up to about 170 degrees)")
      ->check(CLI::IsMember({"pinhole", "fisheye"}))
      ->capture_default_str();
  intrinsics->add_flag("--json", i->json, "Print the report as one JSON object on stdout");
  intrinsics->add_option("--min-views", i->min_views, "Usable views a camera needs")
      ->capture_default_str();
  intrinsics
      ->add_option("--max-blur-px", i->max_blur_px,
                   "Reject views whose board edges are wider than this (pixels)")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  intrinsics
      ->add_option("--max-tilt-deg", i->max_tilt_deg,
                   "Reject views whose board is turned further than this from facing the camera")
      ->check(CLI::Range(1.0, 89.0))
      ->capture_default_str();
  intrinsics->add_option("--threads", i->threads, "Worker threads (0: one per core)")
      ->capture_default_str();
  intrinsics->callback([i] { run_intrinsics(*i); });
}

}  // namespace omnicap::cli
