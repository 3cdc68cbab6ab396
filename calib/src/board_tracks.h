#pragma once
// A board seen by neighbouring cameras as exact correspondences for the extrinsics
// (`calibrate extrinsics --board`, extrinsics.h; private to calib/).
//
// Every image is searched for the board (board.h's detection, sub-pixel), each view's pose in
// its camera found through the rig's lens (PnP), and the views of one set grouped into
// placements: views whose board lands at the same place in the world under the input rig's
// poses. A chessboard's corner order is ambiguous (OpenCV may number it from either end, and a
// square one from any side): a view is relabelled by the board's turn that makes it agree with
// the placement's first view. A placement seen by two or more cameras joins the adjustment as a
// rigid board: a pose of its own (world_from_board) and the file's corner positions, so that
// every view of it pins its camera's whole pose, where points that two cameras see leave the
// turn about the vertical to trade for depth (docs/calibration.md).
//
// Threading: find_board_tracks uses up to `threads` threads of its own (for_each_index); the
// rest is pure; all may be called from any thread.

#include <array>
#include <cstddef>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include <ceres/rotation.h>
#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "omnicap/config/board.h"
#include "omnicap/config/rig.h"
#include "omnicap/core/camera_types.h"

namespace omnicap::calib::detail {

/// A board found in one image, with its corners numbered as the detector numbered them.
struct BoardView {
  std::vector<int> ids;
  std::vector<cv::Point2f> image;
};

/// One corner of a placement in one camera.
struct BoardObservation {
  std::size_t camera = 0;
  int corner = 0;  ///< its index on the board (row by row), as the placement numbers it
  cv::Point2f pixel;
};

/// One board at one place in one set, seen by two or more cameras.
struct BoardPlacement {
  std::size_t set = 0;
  /// world_from_board under the input rig's poses, from its first view: X = R P + t.
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();
  std::vector<std::size_t> cameras;  ///< in the order they joined
  std::vector<BoardObservation> seen;
};

struct BoardTracks {
  std::vector<BoardPlacement> placements;
  /// [set][camera]: whether the board was found in that image (used or not).
  std::vector<std::vector<bool>> found;
  /// [set][camera]: the found board's outline with a margin of a square and a half (empty where
  /// none): the scene's features there are left to the board (its repeated squares are what a
  /// tracker confuses).
  std::vector<std::vector<std::vector<cv::Point2f>>> outline;
  std::size_t views = 0;
  std::size_t used_views = 0;
  std::size_t relabelled = 0;
  /// Views found but not used: "set 1, cam03: ..." with the reason.
  std::vector<std::string> notes;
};

/// What a view of the board must fit: its corners against the board's through the rig's lens
/// (PnP), and the same placement seen by two cameras under the input rig's poses. The input rig
/// may be off by a few degrees and centimetres; a board numbered from the wrong end is 90 or
/// 180 degrees off.
struct BoardFit {
  int min_corners = 8;
  double max_rms_px = 1.5;
  double max_turn_deg = 15;
  /// Two views of one placement put its centre this fraction of its distance apart at most.
  double max_offset = 0.2;
};

/// Finds the board in every image (grey[set][camera], 8-bit grey, empty where the set has no
/// image) and groups its views into placements (see the top). Any thread.
[[nodiscard]] BoardTracks find_board_tracks(const config::Board& board, const config::Rig& rig,
                                            std::span<const CamFromWorld> input,
                                            const std::vector<std::vector<cv::Mat>>& grey,
                                            unsigned threads, const BoardFit& fit = {});

/// Groups views already found (views[set][camera], nullopt where none) into placements, as
/// find_board_tracks does after its search; `outline` is left empty. Pure; any thread.
[[nodiscard]] BoardTracks group_board_views(
    const config::Board& board, const config::Rig& rig, std::span<const CamFromWorld> input,
    const std::vector<std::vector<std::optional<BoardView>>>& views, const BoardFit& fit = {});

/// Removes the points inside `outline` (nothing when it is empty). Pure; any thread.
void drop_inside(std::vector<cv::Point2f>& points, const std::vector<cv::Point2f>& outline);

/// The corners cameras a and b both saw of one placement: a's pixels and b's. Pure; any thread.
void board_pair_matches(const BoardTracks& tracks, std::size_t a, std::size_t b,
                        std::vector<cv::Point2f>& xa, std::vector<cv::Point2f>& xb);

/// For the error of a ring pair with too few matches: where the board was found by cameras a
/// and b, and what to do, e.g. "the board (--board) was found by cam03 (set 1) but in no image
/// of cam04: place it where both see it, in a set of its own". Pure; any thread.
[[nodiscard]] std::string board_advice(const BoardTracks& tracks, const config::Rig& rig,
                                       std::size_t a, std::size_t b);

/// Corner `id`'s position on the board (config/board.h's frame, metres). Pure; any thread.
[[nodiscard]] Eigen::Vector3d board_corner(const config::Board& board, int id);

/// A board corner's reprojection error: the corner moved to the world by the placement's pose
/// (angle-axis rotation, translation), then `Project`'s residual (the extrinsics' own
/// reprojection through the rig's lens model) with its (rotation, centre, point, k) blocks.
template <typename Project>
struct BoardCornerCost {
  Project project;
  std::array<double, 3> corner;  ///< on the board, metres
  template <typename T>
  bool operator()(const T* rotation, const T* centre, const T* board_rotation,
                  const T* board_translation, const T* k, T* residual) const {
    const T on_board[3] = {T(corner[0]), T(corner[1]), T(corner[2])};
    T world[3];
    ceres::AngleAxisRotatePoint(board_rotation, on_board, world);
    for (int i = 0; i < 3; ++i) world[i] += board_translation[i];
    return project(rotation, centre, world, k, residual);
  }
};

}  // namespace omnicap::calib::detail
