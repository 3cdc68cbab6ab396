#pragma once
// The omnistereo renderer's plan (omnistereo_renderer.h), made once by OmnistereoRenderer::create:
// the slices, the cameras' rectification and masks, the neighbour pairs and their two directions
// with the strip of columns each direction needs, which pair supplies each slice column and where
// infinity falls in that pair's cameras, and the angle tables of the ideal camera's columns. The
// stages (slice_correspondence.h, slice_rasterizer.h, disocclusion_fill.h with camera_samples.h,
// slice_coverage.h) read it; what they pass on per set is CameraImages and SliceTarget below.
//
// Threading: set_up() once, on one thread; after it the plan is read-only and any worker may read
// it.

#include <array>
#include <cstddef>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "omnicap/config/rig.h"
#include "omnicap/core/camera_types.h"
#include "omnicap/core/error.h"
#include "omnicap/pipeline/flow.h"
#include "omnicap/pipeline/omnistereo_renderer.h"
#include "omnicap/pipeline/rectify.h"
#include "omnicap/pipeline/ring_trajectory.h"

namespace omnicap::pipeline::detail {

// Tuning of the interpolation, in pixels of the working-scale ideal camera.
struct RenderTuning {
  double consistency_px = 3.0;         // forward-backward check: p -> q -> p' within this of p
  double tear_px = 2.0;                // a triangle whose corners' parallax differs more is torn
  double parallax_tolerance_px = 1.5;  // z-test: parallax this much larger hides what is behind
  double max_triangle_px = 12.0;       // a triangle wider or taller than this in the slice is torn
  double min_weight = 1e-3;            // contributions lighter than this are left out
  // An unsupported pixel looks this far (viewing angle) for supported ones beside it: about the
  // widest disocclusion of sim16's near objects; wider takes in content the flow lost rather than
  // disoccluded background, narrower leaves halos (bench_omnistereo --scene indoor --scales
  // 0.25,0.5, PSNR on near objects).
  double fill_reach_deg = 2.25;
  double fill_agree_level = 12;  // two cameras' samples that differ less (mean 8-bit level) agree
};

// A camera of the rig as the renderer sees it: its ring angle, rectification and where it sees.
struct CameraPlan {
  double alpha = 0;
  RectifyMap map;  // with the plan's margin_rows
  // CV_8U: 255 where the camera sees (its rectified image of white), over the ideal view and
  // the margins; `mask` is the ideal view's rows of it.
  cv::Mat mask_with_margins;
  cv::Mat mask;
  RingOffset off_ring;  // where its centre is off the ideal ring (a measured pose)
};

// Cameras i and j = i + 1 (mod N) of the ring, and their two directions.
struct NeighbourPair {
  int i = 0;
  int j = 0;
  double alpha_i = 0;
  double dalpha = 0;  // alpha_j - alpha_i, wrapped into (0, 2 pi)
  int forward = 0;    // index into RenderPlan::directions
  int backward = 0;
};

// One direction of a neighbour pair: correspondences from camera `from` to camera `to` over the
// strip [x0, x1) of `from` (its matches of a set: DirectionMatches, slice_correspondence.h).
struct Direction {
  int pair = 0;
  bool forward = true;  // from = the pair's first camera i (t = 0), to = j
  int from = 0;
  int to = 0;
  int x0 = 0;
  int x1 = 0;
  Eigen::Matrix3d to_from;   // ring_homography(ideal, alpha_from, alpha_to)
  StripAlignment alignment;  // of the strip, for the flow
};

// Per slice and pair: the integer slice columns [begin, end) (unwrapped: wrap mod N to write)
// whose ring angle falls in [alpha_i, alpha_j), and the fractional column of t = 0.
struct PairColumns {
  int begin = 0;
  int end = 0;
  double c_at_t0 = 0;
  double columns_per_t = 0;
};

// Where a point of one parallax (the pair's dalpha: at infinity), seen at a slice column's angle
// omega_u and time t, falls in the pair's cameras i (side 0) and j (side 1): the same camera
// column for every row of the slice column, and rows scaled by 1 / cos(omega) about cy, so it is
// found once per column.
struct ColumnInCameras {
  std::array<bool, 2> in_view{};  // the column lies inside that camera's image
  std::array<double, 2> x{};
  std::array<double, 2> inv_cos{};
  double t = 0;
};

// A slice column: the pair that supplies it, and where infinity falls in that pair's cameras.
struct SliceColumn {
  int pair = 0;
  ColumnInCameras at_infinity;
  SliceRayGeometry ray;  // for the fill, with the trajectories at depth
};

struct RenderPlan {
  RenderPlan(const config::Rig& r, const RenderSettings& s) : rig(r), settings(s) {}

  // Checks the settings against the rig and makes every table below; fails naming the setting.
  [[nodiscard]] Result<void> set_up();

  config::Rig rig;
  RenderSettings settings;
  RenderTuning tuning;
  Intrinsics ideal;  // at the working scale
  // Rows beyond the ideal view, above and below, that the cameras are rectified into as well:
  // as many as the camera that sees furthest beyond it uses (0 on a rig at its ideal poses),
  // at most kMaxMarginFraction of the height. Only the samples a slice pixel takes where the
  // correspondences left it (camera_samples.h) read them: a camera turned away from its ideal
  // pose sees there what the ideal view of its neighbour misses.
  static constexpr double kMaxMarginFraction = 0.1;
  int margin_rows = 0;
  SliceSize size;
  double eye = 0;
  std::vector<SliceInfo> slices;
  std::vector<CameraPlan> cameras;
  std::vector<NeighbourPair> pairs;
  std::vector<Direction> directions;
  std::vector<std::vector<PairColumns>> columns;        // [slice][pair]
  std::vector<std::vector<SliceColumn>> slice_columns;  // [slice][column]
  // [slice][direction]: the part of the direction's strip that crosses that slice
  std::vector<std::vector<std::pair<int, int>>> slice_strips;
  std::vector<float> omega_of_column;  // omega(x) of the ideal camera's columns
  // tan(tan_omega0 + k tan_step), over the ideal camera's view: column_in_cameras runs for every
  // unsupported pixel (fill_row), where libm's tan showed (interpolated: under 1e-3 px).
  std::vector<double> tan_table;
  double tan_omega0 = 0;
  double tan_step = 1;
  std::vector<float> cos_of_column;
  std::vector<float> sin_of_column;
  std::vector<float> column_angles;  // (omega, cos, sin, 0) of each column, for finish_pair
  int max_pair_columns = 0;          // the most slice columns one pair supplies to one slice

  [[nodiscard]] bool trajectories_at_depth() const {
    return resolve(settings.trajectories, settings.quality) == Trajectories::at_depth;
  }
  [[nodiscard]] double pixel_angle() const { return 1.0 / ideal.fx; }
  [[nodiscard]] float parallax_tolerance_rad() const {
    return static_cast<float>(tuning.parallax_tolerance_px * pixel_angle());
  }
  // RenderTuning::fill_reach_deg in slice columns (size.width of them span 2 pi).
  [[nodiscard]] int fill_reach_columns() const;

  // Where the point of `parallax` at slice angle omega_u and time t falls in the pair's cameras:
  // Eq. 11 with the tangents from tan_table, or, with `ray` (the slice column's geometry, where
  // the trajectories are at depth) and a parallax nearer than infinity, where the cameras see
  // that point of the column's ray (point_on_slice_ray).
  [[nodiscard]] ColumnInCameras column_in_cameras(const NeighbourPair& pair, double omega_u,
                                                  double t, double parallax,
                                                  const SliceRayGeometry* ray) const;
  [[nodiscard]] ColumnInCameras infinity_column(const NeighbourPair& pair, double omega_u,
                                                double t) const {
    return column_in_cameras(pair, omega_u, t, pair.dalpha, nullptr);
  }

 private:
  [[nodiscard]] Result<void> set_up_slices();
  [[nodiscard]] Result<void> set_up_cameras();
  void set_up_pairs();
  void set_up_column_tables();
  void set_up_slice_columns();
  [[nodiscard]] Result<void> set_up_strips();
  [[nodiscard]] std::pair<int, int> strip_columns(const Direction& d, double lo, double hi) const;
};

// ---- what the stages pass on per set ----------------------------------------------------------

// A camera's frame of the set, rectified (the input's type; `rectified` is the ideal view's rows
// of `rectified_with_margins`: RenderPlan::margin_rows), and the 8-bit grey the flow takes.
struct CameraImages {
  cv::Mat shrunk;  // the frame at the working scale, before rectification (empty at scale 1)
  cv::Mat rectified_with_margins;
  cv::Mat rectified;
  cv::Mat gray;
};

// A slice being written: its image (the frames' type), its support (CV_8U: kSupported,
// kUnsupported, kOutOfView; and kSeenByNeither until the fill) and the parallax of each
// supported pixel (CV_32F), which the fill reads.
// The rasterizer's label of a pixel whose direction at infinity neither camera of its pair sees
// (black so far): the fill takes it from a camera that sees it at its neighbours' parallax, and
// labels it kOutOfView either way. It never leaves the renderer.
inline constexpr std::uint8_t kSeenByNeither = 64;

struct SliceTarget {
  cv::Mat& image;
  cv::Mat& support;
  cv::Mat& parallax;
};

}  // namespace omnicap::pipeline::detail
