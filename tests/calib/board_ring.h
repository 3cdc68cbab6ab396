#pragma once
// A textureless room with calibration boards between ring neighbours (calibrate extrinsics
// --board, issue 26): an 8-camera ring filmed with a perturbed rig in front of a plain grey
// background, the boards placed so that each is seen whole by one ring pair, and one camera
// mounted upside down (rolled half a turn about its axis), so that a chessboard's corners are
// numbered from the other end in it than in its neighbours (OpenCV numbers them from the image's
// top-left).

#include <unistd.h>

#include <array>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <Eigen/Geometry>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "film.h"
#include "omnicap/calib/extrinsics.h"
#include "omnicap/config/board.h"
#include "omnicap/config/rig.h"
#include "omnicap/config/scene.h"
#include "omnicap/core/ring_camera.h"
#include "omnicap/drivers/sim/perturb.h"
#include "omnicap/drivers/sim/render.h"
#include "support/small_rig.h"

namespace omnicap::test {

/// A chessboard of 9 x 7 squares of 40 mm (8 x 6 inner corners; symmetric under half a turn,
/// so nothing in its pattern tells its ends apart).
inline config::Board ring_chessboard() {
  config::Board b;
  b.type = config::BoardType::chessboard;
  b.cols = 9;
  b.rows = 7;
  b.square_m = 0.04;
  return b;
}

/// A ChArUco board of 7 x 5 squares of 60 mm, markers of 42 mm (6 x 4 inner corners; cells of
/// 7 mm, decoded from 3 px up): found in part, and its corners' ids are its markers'.
inline config::Board ring_charuco() {
  config::Board b;
  b.type = config::BoardType::charuco;
  b.cols = 7;
  b.rows = 5;
  b.square_m = 0.06;
  b.marker_m = 0.042;
  b.dictionary = "DICT_4X4_50";
  return b;
}

/// The rig, its cameras' count and size, the camera mounted upside down, the board and its two
/// distances from the ring's centre.
struct BoardRing {
  static constexpr int kCameras = 8;
  static constexpr int kSize = 640;
  static constexpr std::size_t kUpsideDown = 2;
  config::Rig nominal, truth;
  config::Board board = ring_chessboard();
  std::array<double, 2> distances_m = {1.25, 1.8};
};

/// Camera c rolled half a turn about its optical axis (its image turned upside down).
inline void roll_half_a_turn(config::Rig& rig, std::size_t c) {
  CamFromWorld p = rig.cam_from_world(c);
  const Eigen::Vector3d centre = p.centre();
  p.rotation = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitZ()).toRotationMatrix() * p.rotation;
  p.translation = -p.rotation * centre;
  rig.cameras[c].pose = p;
}

inline BoardRing board_ring() {
  BoardRing r;
  r.nominal = small_rig(BoardRing::kCameras, BoardRing::kSize, 80);
  r.truth = drivers::sim::perturbed_rig(r.nominal, M_PI / 180, 0.004, 4);
  roll_half_a_turn(r.nominal, BoardRing::kUpsideDown);
  roll_half_a_turn(r.truth, BoardRing::kUpsideDown);
  return r;
}

/// The board of the ring pair (a, a + 1): its centre `distance_m` from the ring's centre at the
/// pair's mid-azimuth, facing the midpoint of the two cameras, turned and tilted a little (by
/// `k`).
inline config::SceneObject pair_board(const BoardRing& ring, std::size_t a, int k,
                                      double distance_m) {
  const std::size_t b = (a + 1) % ring.nominal.cameras.size();
  const Eigen::Vector3d ca = ring.nominal.cam_from_world(a).centre();
  const Eigen::Vector3d cb = ring.nominal.cam_from_world(b).centre();
  const Eigen::Vector3d mid = 0.5 * (ca + cb);
  const Eigen::Vector3d centre = distance_m * mid.normalized();
  // Local z away from the cameras (the pattern faces -z), y down (world +Y), x = y cross z.
  const Eigen::Vector3d z = (centre - mid).normalized();
  const Eigen::Vector3d y = Eigen::Vector3d::UnitY();
  const Eigen::Vector3d x = y.cross(z);
  Eigen::Matrix3d facing;
  facing << x, y, z;
  const Eigen::Matrix3d turn =
      (Eigen::AngleAxisd((k % 3 - 1) * 12.0 * M_PI / 180, Eigen::Vector3d::UnitY()) *
       Eigen::AngleAxisd((k % 2 ? 8.0 : -6.0) * M_PI / 180, Eigen::Vector3d::UnitX()))
          .toRotationMatrix();
  config::SceneObject o;
  o.name = fmt::format("board{}{}", a, b);
  o.shape = config::ShapeKind::board;
  o.board = ring.board;
  o.rotation = facing * turn;
  const Eigen::Vector3d middle(ring.board.width_m() / 2, ring.board.height_m() / 2, 0);
  o.position = centre - o.rotation * middle;
  o.board_colors = {config::Color(0.06, 0.06, 0.06), config::Color(0.9, 0.9, 0.9)};
  return o;
}

/// How far inside camera c's image every point of `o`'s board (its outer squares included)
/// lands, in pixels: negative where some of it is outside or behind.
inline double board_inside_px(const config::Rig& rig, std::size_t c, const config::SceneObject& o) {
  const auto& cam = rig.cameras[c];
  double inside = 1e9;
  for (int j = 0; j <= o.board.rows; ++j) {
    for (int i = 0; i <= o.board.cols; ++i) {
      const Eigen::Vector3d p =
          o.rotation * Eigen::Vector3d(i * o.board.square_m, j * o.board.square_m, 0) + o.position;
      const auto x = project_world_point(cam.intrinsics, cam.distortion, rig.cam_from_world(c), p);
      if (!x) return -1;
      inside = std::min({inside, x->x(), x->y(), cam.intrinsics.width - 1 - x->x(),
                         cam.intrinsics.height - 1 - x->y()});
    }
  }
  return inside;
}

/// The sets: one per board position, four boards each (every other ring pair), on a plain grey
/// background (no texture at all): set 0 the boards of the pairs (0, 1), (2, 3), ... 1.25 m from
/// the ring's centre, set 1 those of (1, 2), (3, 4), ...; sets 2 and 3 the same pairs' at 1.8 m.
/// Each pair sees a board at two distances: one alone leaves a camera's turn traded for a
/// sideways shift of its centre (docs/calibration.md).
inline constexpr int kBoardRingSets = 4;
inline config::Scene board_ring_scene(const BoardRing& ring, int s) {
  config::Scene scene;
  scene.name = fmt::format("boards{}", s);
  scene.background = config::Color(0.5, 0.5, 0.5);
  const double distance = ring.distances_m[s < 2 ? 0 : 1];
  for (std::size_t a = static_cast<std::size_t>(s % 2); a < ring.nominal.cameras.size(); a += 2)
    scene.objects.push_back(pair_board(ring, a, static_cast<int>(a) + s, distance));
  return scene;
}

/// The first `count` sets as folders of <id>.png in the build tree, filmed by the first test
/// that asks and reused by the others (each test is its own process under CTest; files are
/// written under a temporary name and renamed), supersampled S x S: the board's edges are not
/// band-limited (docs/scene-format.md), at S = 2 its corners are found 0.22 px from the truth,
/// at S = 4 0.11 px (a real sensor and OpenCV's detector: about 0.1 px). Count the version up
/// when the scene or rig changes.
inline std::vector<std::filesystem::path> cached_board_ring_sets(const BoardRing& ring, int count,
                                                                 int supersample) {
  namespace fs = std::filesystem;
  std::vector<fs::path> dirs;
  for (int s = 0; s < count; ++s) {
    const fs::path dir = fs::path(OMNICAP_CALIB_VIEWS_DIR) /
                         fmt::format("board-ring-v1-{}-{}-{}-s{}-set{}", to_string(ring.board.type),
                                     ring.distances_m[0], ring.distances_m[1], supersample, s);
    fs::create_directories(dir);
    bool complete = true;
    for (const auto& c : ring.truth.cameras)
      complete = complete && fs::exists(dir / (c.id + ".png"));
    if (!complete) {
      const calib::FrameSet set = film(ring.truth, board_ring_scene(ring, s), supersample);
      for (std::size_t c = 0; c < set.size(); ++c) {
        const fs::path temp = dir / fmt::format(".{}.{}.png", ring.truth.cameras[c].id, ::getpid());
        cv::imwrite(temp.string(), set[c]);
        fs::rename(temp, dir / (ring.truth.cameras[c].id + ".png"));
      }
    }
    dirs.push_back(dir);
  }
  return dirs;
}

inline std::vector<calib::FrameSet> read_board_ring_sets(const BoardRing& ring, int count,
                                                         int supersample) {
  std::vector<calib::FrameSet> sets;
  for (const auto& dir : cached_board_ring_sets(ring, count, supersample)) {
    calib::FrameSet set;
    for (const auto& c : ring.truth.cameras)
      set.push_back(cv::imread((dir / (c.id + ".png")).string(), cv::IMREAD_COLOR));
    sets.push_back(std::move(set));
  }
  return sets;
}

}  // namespace omnicap::test
