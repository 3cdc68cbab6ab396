#pragma once
// Board views filmed by the sim (drivers/sim, the `board` scene primitive) with a known lens:
// the camera sits at the world origin with the identity pose, the board's frame is placed in
// front of it, so a corner's truth pixel is the lens model applied to cam_from_board.

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>

#include <Eigen/Geometry>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "omnicap/config/board.h"
#include "omnicap/config/scene.h"
#include "omnicap/core/camera_types.h"
#include "omnicap/core/ring_camera.h"
#include "omnicap/drivers/sim/render.h"

namespace omnicap::test {

/// Views a camera in the tests: issue 26's benchmark figure.
inline constexpr int kCalibViews = 20;

/// The lens the views are filmed with: fx = 600, k1 = -0.2, k2 = 0.05 (issue 26's figures) on a
/// 640 x 480 image, principal point a little off centre.
inline Intrinsics truth_intrinsics() {
  return {640, 480, 600.0, 601.5, 322.3, 236.8};
}
inline Distortion truth_distortion() {
  return {-0.2, 0.05, 0.0007, -0.0004, 0.0};
}

/// A fisheye lens to film: OpenCV's fisheye model on a 1024 x 1024 image, about 150 degrees
/// across the diagonal (75 degrees off the axis in the image's corners), principal point a
/// little off centre.
inline Intrinsics fisheye_truth_intrinsics() {
  return {1024, 1024, 540.0, 540.9, 515.2, 508.6};
}
inline Distortion fisheye_truth_distortion() {
  return Distortion::fisheye_lens({0.035, -0.012, 0.004, -0.0006});
}

inline config::Board chessboard() {
  config::Board b;
  b.type = config::BoardType::chessboard;
  b.cols = 9;
  b.rows = 7;
  b.square_m = 0.03;
  return b;
}

/// 70 inner corners (the chessboard has 48); markers 0.6 of a square, which leaves the corners'
/// refinement a white margin of 6 px around them at the views' distances.
inline config::Board charuco_board() {
  config::Board b;
  b.type = config::BoardType::charuco;
  b.cols = 11;
  b.rows = 8;
  b.square_m = 0.025;
  b.marker_m = 0.015;
  b.dictionary = "DICT_5X5_100";
  return b;
}

/// cam_from_board of a board seen in the camera: rotation and translation of its frame.
using BoardPose = CamFromWorld;

/// The scene of one board at `pose` (the camera at the origin, identity pose), grey behind.
inline config::Scene board_scene(const config::Board& board, const BoardPose& pose) {
  config::Scene scene;
  scene.name = "board";
  scene.background = config::Color(0.45, 0.45, 0.45);
  config::SceneObject o;
  o.shape = config::ShapeKind::board;
  o.board = board;
  o.rotation = pose.rotation;
  o.position = pose.translation;
  o.board_colors = {config::Color(0.05, 0.05, 0.05), config::Color(0.92, 0.92, 0.92)};
  scene.objects.push_back(o);
  return scene;
}

/// Whether every point of the board and a quarter square of its margin lands inside the
/// image, `border` px from its edges.
inline bool board_inside(const config::Board& board, const BoardPose& pose, const Intrinsics& k,
                         const Distortion& d, double border) {
  const double m = board.square_m / 4;
  for (int i = 0; i <= 8; ++i) {
    for (int side = 0; side < 4; ++side) {
      const double a = i / 8.0;
      const double x =
          side < 2 ? -m + a * (board.width_m() + 2 * m) : (side == 2 ? -m : board.width_m() + m);
      const double y =
          side < 2 ? (side == 0 ? -m : board.height_m() + m) : -m + a * (board.height_m() + 2 * m);
      const auto p = project_camera_point(k, d, pose.apply(Eigen::Vector3d(x, y, 0)));
      if (!p || p->x() < border || p->y() < border || p->x() > k.width - 1 - border ||
          p->y() > k.height - 1 - border) {
        return false;
      }
    }
  }
  return true;
}

/// n poses that spread the board over the whole image: its centre aimed at a sequence of image
/// positions (the centre, the four corners, the edges, the corners again, then between), turned by
/// 15 to 40 degrees about varying axes, at a distance where it spans about `span` of the image
/// width (half as far across, and turned 10 to 25 degrees, at the edges), pulled in towards the
/// centre until all of it is inside the image.
inline std::vector<BoardPose> spread_poses(const config::Board& board, const Intrinsics& k,
                                           const Distortion& d, int n, double span = 0.45) {
  const std::vector<Eigen::Vector2d> aims = {
      {0.5, 0.5},  {0.0, 0.0},  {1.0, 0.0},  {0.0, 1.0}, {1.0, 1.0}, {0.5, 0.0}, {0.5, 1.0},
      {0.0, 0.5},  {1.0, 0.5},  {0.0, 0.0},  {1.0, 0.0}, {0.0, 1.0}, {1.0, 1.0}, {0.15, 0.5},
      {0.85, 0.5}, {0.5, 0.15}, {0.5, 0.85}, {0.2, 0.2}, {0.8, 0.8}, {0.8, 0.2}};
  std::vector<BoardPose> poses;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector2d aim = aims[static_cast<std::size_t>(i) % aims.size()];
    // A chessboard is found whole or not at all: it is made smaller towards the image's edges,
    // so that its corners reach into the image's corners. A ChArUco board may leave the image:
    // it keeps its size and its centre is aimed 30 % of the way in from the edge.
    const bool partial = board.type == config::BoardType::charuco;
    const bool edge =
        !partial && (aim.x() <= 0.0 || aim.x() >= 1.0 || aim.y() <= 0.0 || aim.y() >= 1.0);
    const double distance = k.fx * board.width_m() / ((edge ? 0.5 : 1.0) * span * k.width);
    const double angle =
        deg_to_rad((edge ? 10 : 15) + (edge ? 15 : 25) * std::fmod(i * 0.618034, 1.0));
    const double axis_angle = i * 2.39996;  // the golden angle: axes spread around
    const Eigen::Vector3d axis(std::cos(axis_angle), std::sin(axis_angle), 0.15);
    BoardPose pose;
    pose.rotation = (Eigen::AngleAxisd(angle, axis.normalized()) *
                     Eigen::AngleAxisd(deg_to_rad(8.0 * ((i % 5) - 2)), Eigen::Vector3d::UnitZ()))
                        .toRotationMatrix();
    const Eigen::Vector3d centre(board.width_m() / 2, board.height_m() / 2, 0);
    const double z = distance * (0.85 + 0.3 * ((i * 7) % 5) / 4.0);
    const Eigen::Matrix3d turn = pose.rotation;
    for (double pull = partial ? 0.3 : 0.0; pull <= 1.0; pull += 0.01) {
      const Eigen::Vector2d target =
          (1 - pull) * Eigen::Vector2d(aim.x() * (k.width - 1), aim.y() * (k.height - 1)) +
          pull * Eigen::Vector2d(k.cx, k.cy);
      const Eigen::Vector2d normalised((target.x() - k.cx) / k.fx, (target.y() - k.cy) / k.fy);
      if (d.is_fisheye()) {
        // A fisheye sees up to 75 degrees off its axis: the board is aimed through the lens'
        // own inverse, faces the line of sight (turned by the same angles about it, or it
        // would be edge-on at the image's rim) and keeps its distance along the ray.
        const Eigen::Vector2d xy = undistort_normalized(d, normalised).value();
        const Eigen::Vector3d ray = Eigen::Vector3d(xy.x(), xy.y(), 1).normalized();
        pose.rotation =
            Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), ray).toRotationMatrix() *
            turn;
        pose.translation = z * ray - pose.rotation * centre;
      } else {
        const Eigen::Vector3d ray(normalised.x(), normalised.y(), 1);
        pose.translation = z * ray - pose.rotation * centre;
      }
      if (partial || board_inside(board, pose, k, d, 3)) break;
    }
    poses.push_back(pose);
  }
  return poses;
}

/// The camera's 8-bit grey view of the board at `pose`, with seeded grey noise of sigma
/// `noise` levels (a real sensor's).
inline cv::Mat render_board_view(const config::Board& board, const BoardPose& pose,
                                 const Intrinsics& k, const Distortion& d, int supersample = 3,
                                 double noise = 1.0, std::uint64_t seed = 1) {
  const config::Scene scene = board_scene(board, pose);
  const drivers::sim::SceneSnapshot snapshot(scene, 0);
  drivers::sim::RenderOptions options;
  options.supersample = supersample;
  const cv::Mat radiance =
      drivers::sim::render_camera(snapshot, k, d, CamFromWorld{}, options).value();
  cv::Mat bgr = drivers::sim::to_bgr8(radiance), grey;
  cv::cvtColor(bgr, grey, cv::COLOR_BGR2GRAY);
  if (noise > 0) {
    cv::Mat n(grey.size(), CV_32F);
    cv::RNG rng(seed);
    rng.fill(n, cv::RNG::NORMAL, 0, noise);
    cv::Mat f;
    grey.convertTo(f, CV_32F);
    f += n;
    f.convertTo(grey, CV_8U);
  }
  return grey;
}

/// Where the board's inner corner (i, j) (OpenCV's order) lands under the truth lens.
inline Eigen::Vector2d truth_corner(const config::Board& board, const BoardPose& pose,
                                    const Intrinsics& k, const Distortion& d, int id) {
  const int i = id % board.inner_cols() + 1, j = id / board.inner_cols() + 1;
  return *project_camera_point(
      k, d, pose.apply(Eigen::Vector3d(i * board.square_m, j * board.square_m, 0)));
}

/// The views of spread_poses(board, lens k and d, n), rendered with supersample 3 and noise 1
/// (seed = view index + 1), as PNG files view_00.png ... in a folder of the build tree. They
/// are rendered by the first test that asks and reused by the others (each test is its own
/// process under CTest); every file is written under a temporary name and renamed, so tests
/// running at once never read half a file. The folder's name holds every parameter and a
/// version of the poses (v5; count it up when spread_poses changes): delete
/// build/tests/calib-views after changing the renderer.
inline std::vector<std::filesystem::path> cached_views(const config::Board& board, int n,
                                                       const Intrinsics& k = truth_intrinsics(),
                                                       const Distortion& d = truth_distortion()) {
  namespace fs = std::filesystem;
  // A fisheye lens' folder names its model and coefficients; the pinhole folders keep their
  // names.
  const std::string lens = d.is_fisheye() ? fmt::format("-fisheye{}_{}_{}_{}", d.fisheye[0],
                                                        d.fisheye[1], d.fisheye[2], d.fisheye[3])
                                          : "";
  const fs::path dir =
      fs::path(OMNICAP_CALIB_VIEWS_DIR) /
      fmt::format("v5-{}-{}x{}-{}-{}-{}-{}x{}-f{}-k{}_{}{}-n{}", to_string(board.type), board.cols,
                  board.rows, board.square_m, board.marker_m, board.dictionary, k.width, k.height,
                  k.fx, d.k1, d.k2, lens, n);
  fs::create_directories(dir);
  const auto poses = spread_poses(board, k, d, n);
  std::vector<fs::path> files;
  for (int i = 0; i < n; ++i) {
    const fs::path file = dir / fmt::format("view_{:02d}.png", i);
    if (!fs::exists(file)) {
      const cv::Mat view = render_board_view(board, poses[static_cast<std::size_t>(i)], k, d, 3,
                                             1.0, static_cast<std::uint64_t>(i + 1));
      const fs::path temp = dir / fmt::format(".view_{:02d}.{}.png", i, ::getpid());
      cv::imwrite(temp.string(), view);
      fs::rename(temp, file);
    }
    files.push_back(file);
  }
  return files;
}

}  // namespace omnicap::test
