// bench_calib_intrinsics: seconds for 16 cameras' intrinsics from 20 board views each (issue
// 26), as `omnicap calibrate intrinsics` does them: every view read from its PNG, the board
// found and screened on one thread per core, then each camera calibrated. The views are a
// 1024 x 1024 lens (fx 900, k1 -0.2, k2 0.05) filming a 9 x 7 chessboard (or, with --board
// charuco, the tests' 11 x 8 ChArUco board), rendered once into
// --cache; the 16 cameras share them (the work per camera is the same as with views of their own).
// Prints the times and the estimate's error against the truth.
//
//   build/bench/bench_calib_intrinsics [--cache /tmp/omnicap-calib-bench] [--threads 0]
//                                      [--cameras 16] [--views 20] [--board chessboard]

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>
#include <CLI/CLI.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "calib/board_views.h"
#include "omnicap/calib/intrinsics.h"

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using namespace omnicap;

double since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Seconds for N cameras' intrinsics from M board views each (issue 26)"};
  std::string cache = "/tmp/omnicap-calib-bench";
  unsigned threads = 0;
  int cameras = 16, views = 20;
  std::string board_type = "chessboard";
  app.add_option("--cache", cache, "Folder for the rendered views (reused)")->capture_default_str();
  app.add_option("--threads", threads, "Worker threads (0: one per core)")->capture_default_str();
  app.add_option("--cameras", cameras, "Cameras")->capture_default_str();
  app.add_option("--views", views, "Views per camera")->capture_default_str();
  app.add_option("--board", board_type, "Board filmed")
      ->check(CLI::IsMember({"chessboard", "charuco"}))
      ->capture_default_str();
  CLI11_PARSE(app, argc, argv);

  const Intrinsics truth{1024, 1024, 900.0, 901.5, 515.2, 508.9};
  const Distortion truth_d{-0.2, 0.05, 0.0005, -0.0003, 0.0};
  const config::Board board = board_type == "charuco" ? test::charuco_board() : test::chessboard();
  const fs::path dir =
      fs::path(cache) / fmt::format("views-{}-{}x{}-{}x{}-f{}-n{}", board_type, board.cols,
                                    board.rows, truth.width, truth.height, truth.fx, views);
  fs::create_directories(dir);
  const auto poses = test::spread_poses(board, truth, truth_d, views, 0.4);
  std::vector<fs::path> files;
  const auto render_started = Clock::now();
  int rendered = 0;
  for (int i = 0; i < views; ++i) {
    const fs::path file = dir / fmt::format("view_{:02d}.png", i);
    if (!fs::exists(file)) {
      cv::imwrite(file.string(), test::render_board_view(board, poses[static_cast<std::size_t>(i)],
                                                         truth, truth_d, 2, 1.0, i + 1));
      ++rendered;
    }
    files.push_back(file);
  }
  if (rendered)
    fmt::print("rendered {} views into {} in {:.1f} s\n", rendered, dir.string(),
               since(render_started));

  const Intrinsics nominal{truth.width, truth.height, 880, 880, 511.5, 511.5};
  calib::IntrinsicsOptions options;
  const unsigned used_threads =
      threads ? threads : std::max(1u, std::thread::hardware_concurrency());
  cv::setNumThreads(1);  // as the CLI: one OpenCV call per core
  const auto t0 = Clock::now();
  std::vector<std::vector<calib::ViewDetection>> detections(
      static_cast<std::size_t>(cameras), std::vector<calib::ViewDetection>(files.size()));
  calib::for_each_index(
      static_cast<std::size_t>(cameras) * files.size(), used_threads, [&](std::size_t t) {
        const std::size_t c = t / files.size(), v = t % files.size();
        const cv::Mat grey = cv::imread(files[v].string(), cv::IMREAD_GRAYSCALE);
        detections[c][v] =
            calib::detect_view(board, files[v].filename().string(), grey, nominal, options);
      });
  const double detect_s = since(t0);
  std::vector<Result<calib::CameraIntrinsics>> estimates(static_cast<std::size_t>(cameras),
                                                         fail("", "not run"));
  const auto t1 = Clock::now();
  calib::for_each_index(static_cast<std::size_t>(cameras), used_threads, [&](std::size_t c) {
    estimates[c] = calib::calibrate_intrinsics(fmt::format("cam{:02d}", c), board, detections[c],
                                               nominal, options);
  });
  const double calibrate_s = since(t1);
  const double total = since(t0);
  if (!estimates[0]) {
    fmt::print("no estimate: {}\n", estimates[0].error().message());
    return 1;
  }
  const calib::CameraIntrinsics& e = *estimates[0];
  for (const calib::ViewDetection& v : detections[0]) {
    if (!v.rejected.empty()) fmt::print("  cam00 rejected {}: {}\n", v.name, v.rejected);
  }
  fmt::print(
      "{} cameras x {} views of a {} of {} x {} px on {} threads: {:.2f} s ({:.2f} s reading and "
      "finding "
      "boards, {:.2f} s calibrating)\n",
      cameras, views, board_type, truth.width, truth.height, used_threads, total, detect_s,
      calibrate_s);
  fmt::print(
      "estimate (every camera the same): fx {:+.4f} %, fy {:+.4f} %, cx {:+.3f} px, cy {:+.3f} "
      "px, lens model within {:.3f} px of the truth over the image, rms {:.3f} px, {} views used; "
      "coverage: {}\n",
      100 * (e.intrinsics.fx / truth.fx - 1), 100 * (e.intrinsics.fy / truth.fy - 1),
      e.intrinsics.cx - truth.cx, e.intrinsics.cy - truth.cy,
      calib::max_model_difference_px(truth, truth_d, e.intrinsics, e.distortion, 8), e.rms_px,
      e.views.size(), e.coverage.summary);
  return 0;
}
