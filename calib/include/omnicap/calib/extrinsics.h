#pragma once
// The ring's poses from ordinary scene frames, no target needed (issue 26, point 3): corners
// tracked between ring neighbours (and next-but-one neighbours where they overlap), outliers
// rejected geometrically (the epipolar band of the input poses, then the adjustment's own
// residuals), then one bundle adjustment over every camera with
// Ceres: each camera's rotation and centre, and each feature track's world point. The world frame
// is then fixed as shared/spec/geometry.md says (ring_frame): the centres' centroid at the origin,
// the ring plane Y = 0 (Y the cameras' mean down axis), cam00's viewing azimuth as in the input
// rig, and the scale from the rig's nominal radius (mean distance of the centres from the
// centroid = radius_m).
//
// A board (ExtrinsicsOptions::board, `--board`) seen by neighbouring cameras adds exact
// correspondences where the scene has too little texture: every image is searched for it, and
// each board placement seen by two or more cameras of a set joins the adjustment as a rigid
// board of the file's geometry with a pose of its own (docs/calibration.md says why rigid).
//
// Threading: calibrate_extrinsics may be called from any thread; it uses up to `threads`
// threads of its own for features and matching, and Ceres' for the solve.

#include <cstddef>
#include <functional>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "omnicap/config/board.h"
#include "omnicap/config/rig.h"
#include "omnicap/core/camera_types.h"
#include "omnicap/core/error.h"

namespace omnicap::calib {

struct ExtrinsicsOptions {
  /// Also refine each camera's fx, fy, cx, cy (distortion is kept as the rig gives it).
  bool refine_intrinsics = false;
  /// Features detected per image (SIFT), at most.
  int max_features = 4000;
  /// A ring pair (i, i+1) needs at least this many geometric inliers over all sets.
  std::size_t min_pair_matches = 40;
  /// Match next-but-one neighbours (i, i+2) too, where their nominal views overlap.
  bool next_but_one = true;
  /// How far from its epipolar line under the input rig's poses a match may lie, in pixels:
  /// wide enough for the poses' errors (40 px: about 4 degrees at f = 600 px).
  double epipolar_px = 40;
  /// Threads for features and matching; 0 = one per core.
  unsigned threads = 0;
  /// A board (the file of `calibrate board` and `intrinsics`) to search every image for: the
  /// corners that two or more cameras of a set see of one placement of it are exact
  /// correspondences, counted in their pairs' matches (`--board`).
  std::optional<config::Board> board;
};

/// One synchronized set: per rig camera, in the rig's order, its image (8- or 16-bit, grey or
/// BGR); an empty Mat where the set has no frame of that camera.
using FrameSet = std::vector<cv::Mat>;

struct ExtrinsicsCamera {
  std::string id;
  double reprojection_rms_px = 0;  ///< of its observations after the adjustment
  double rotation_change_deg = 0;  ///< from the input rig's rotation
  double translation_change_mm = 0;
  std::size_t matches = 0;  ///< observations of it in the adjustment
  /// One standard deviation of its centre along the ring's tangent (mm), from the adjustment's
  /// covariance: how well the scene pins where the camera sits along the ring (weakly, from
  /// distant scenes). Negative when it could not be computed.
  double along_ring_sigma_mm = -1;
};

struct ExtrinsicsPair {
  std::size_t a = 0, b = 0;       ///< camera indices
  std::size_t matches = 0;        ///< geometric inliers over all sets
  std::size_t board_matches = 0;  ///< of `matches`, board corners both cameras saw
  /// RMS of the row difference of its matches after the pair is rectified (cv::stereoRectify of
  /// its two poses): 0 for perfect poses at any depth; what breaks fusion in a headset.
  double vertical_residual_px = 0;
  double vertical_residual_before_px = 0;  ///< the same under the input rig's poses
};

/// What the board gave (ExtrinsicsOptions::board); `given` false and the rest empty without one.
struct ExtrinsicsBoard {
  bool given = false;
  std::size_t views = 0;       ///< images in which it was found
  std::size_t placements = 0;  ///< boards (one per set and place) seen by two or more cameras
  std::size_t used_views = 0;  ///< views of those placements, in the adjustment
  std::size_t corners = 0;     ///< corner observations in the adjustment (after its outlier cut)
  /// Chessboard views whose corner order was turned (by 180 degrees, or 90 for a square board)
  /// to agree with the other cameras' views of the same board.
  std::size_t relabelled = 0;
  /// Views found but not used, each with the set, camera and reason.
  std::vector<std::string> notes;
  /// The scale check: the ring's radius (the centres' mean distance from their centroid) in the
  /// board's metres (square_m), before the world frame is scaled to the rig's radius_m; -1
  /// without a placement.
  double ring_radius_m = -1;
};

struct ExtrinsicsResult {
  config::Rig rig;  ///< the input rig with every camera's pose (and intrinsics, if refined)
  std::vector<ExtrinsicsCamera> cameras;
  std::vector<ExtrinsicsPair> pairs;
  ExtrinsicsBoard board;
  double rms_px = 0;  ///< of every observation
  double seconds = 0;
  std::vector<std::string> warnings;
};

/// The similarity that moves poses into shared/spec/geometry.md's world frame as calibration
/// fixes it (see the top): X' = scale * rotation * (X - centroid).
struct RingFrame {
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  double scale = 1;
  /// A pose of the old frame in the new one. Pure; any thread.
  [[nodiscard]] CamFromWorld apply(const CamFromWorld& pose) const;
};

/// The frame in which `poses`' centres have their centroid at the origin, Y is the cameras' mean
/// down axis (so the ring plane is Y = 0 for a ring whose cameras stand upright on it; see
/// docs/calibration.md), pose 0 looks along azimuth `azimuth0_rad`, and the centres' mean
/// distance from the centroid is `radius_m`. Pure; any thread.
[[nodiscard]] RingFrame ring_frame(std::span<const CamFromWorld> poses, double azimuth0_rad,
                                   double radius_m);

/// The similarity that best carries rig `a`'s world frame onto rig `b`'s (the same cameras, in
/// order): its rotation the chordal mean of the cameras' rotation differences (R_a^T R_b), its
/// scale and translation the least-squares fit of the centres under that rotation. Applied to
/// a's poses it sets aside how each rig fixed its own world frame (two calibrations, or an
/// estimate and the truth). Pure; any thread.
[[nodiscard]] RingFrame best_similarity(const config::Rig& a, const config::Rig& b);

/// Each camera's rotation difference (degrees) between rigs `a` and `b` of the same cameras,
/// after best_similarity(a, b): what differs in the cameras' turns whatever the two world
/// frames are. Pure; any thread.
[[nodiscard]] std::vector<double> rotation_differences_deg(const config::Rig& a,
                                                           const config::Rig& b);

/// What calibrate_extrinsics is doing, for a progress line.
using ExtrinsicsProgress = std::function<void(const std::string& stage)>;

/// The rig's poses from `sets` (at least one), starting from `rig`'s poses. Fails naming the
/// camera when an image has the wrong size or a camera has no image in any set, naming the pair
/// when a ring pair has too few matches (with the advice to film a board both see; with a
/// board, which of the two cameras found it in which sets), and naming
/// the camera when its images fit another place on the ring better than its own (swapped).
[[nodiscard]] Result<ExtrinsicsResult> calibrate_extrinsics(
    const config::Rig& rig, std::span<const FrameSet> sets, const ExtrinsicsOptions& options = {},
    const ExtrinsicsProgress& progress = {});

}  // namespace omnicap::calib
