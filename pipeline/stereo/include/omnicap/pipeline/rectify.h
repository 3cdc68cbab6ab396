#pragma once
// Rectification (Schroers Sec. 4.2, Eq. 5): each camera's image undistorted and turned onto the
// ideal ring camera at its angle, I_i = the input seen as the ideal camera at alpha_i would see
// it, so that L(alpha_i, x, y) ~ I_i(x, y). The alignment is the homography of the plane at
// infinity, H_i = K_i R_i R(alpha_i)^T K^-1 (the rig's real rotation R_i, the ideal pose's
// R(alpha_i) of shared/spec/geometry.md), followed by camera i's lens distortion: exact for
// distant content; near content keeps the parallax of the camera's real position, which the flow
// stage handles.
//
// The mapping is computed once per camera and working scale into remap tables (OpenCV's
// fixed-point maps), so rectifying a frame is one cv::remap. At a scale below 1 the input is first
// shrunk by the same factor with area averaging (no aliasing), then remapped.
//
// Threading: make_rectify_map is pure (any thread); a RectifyMap is immutable after it is made
// and may be shared by threads; rectify() writes only its `out`.

#include <cstddef>

#include <opencv2/core.hpp>

#include "omnicap/config/rig.h"
#include "omnicap/core/camera_types.h"
#include "omnicap/core/error.h"

namespace omnicap::pipeline {

struct RectifyMap {
  Intrinsics ideal;  ///< the output camera: the rig's ideal camera at the working scale
  Intrinsics input;  ///< the camera's own intrinsics, as its frames come
  double scale = 1;  ///< the working scale: the input is shrunk by it before remapping
  /// Rows of the ideal camera's image plane above and below its view that the maps cover too:
  /// rectify's output has ideal.height + 2 margin_rows rows, the ideal view at rows
  /// [margin_rows, margin_rows + ideal.height). A camera turned away from its ideal pose (or
  /// with a taller view) sees some of them.
  int margin_rows = 0;
  cv::Mat map_xy;    ///< CV_16SC2: integer source pixel per output pixel (cv::convertMaps)
  cv::Mat map_frac;  ///< CV_16UC1: its sub-pixel part; a pixel with no source maps outside
  /// Fraction of the ideal view's pixels the camera sees (inside its image, in front of it,
  /// where the lens model is one to one); the margins are not counted.
  double coverage = 0;
};

/// The remap tables of rig camera `camera` at working scale `scale` (0 < scale <= 1), with
/// `margin_rows` rows beyond the ideal view above and below it (RectifyMap::margin_rows). Fails
/// for a camera index outside the rig, a bad scale or a negative margin, naming it.
[[nodiscard]] Result<RectifyMap> make_rectify_map(const config::Rig& rig, std::size_t camera,
                                                  double scale = 1, int margin_rows = 0);

/// The outermost margin rows (RectifyMap::margin_rows) where `map` sees anything, above and
/// below its ideal view: how much of its margin a camera uses (0 when it sees nothing there).
[[nodiscard]] int used_margin_rows(const RectifyMap& map);

/// `map` with only `margin_rows` (<= map.margin_rows) of its margin rows kept each side.
[[nodiscard]] RectifyMap with_margin_rows(const RectifyMap& map, int margin_rows);

/// Camera i's frame (`input`: its full size, any type cv::remap takes: 8- or 16-bit, 1 or 3
/// channels) onto the ideal camera: `out` becomes map.ideal.width x (height + 2 margin_rows) of
/// the same type;
/// pixels the camera does not see are 0. Reuses `out` and `scratch` when their sizes fit (no
/// allocation per frame in steady state). Fails when the input size is not map.input's.
[[nodiscard]] Result<void> rectify(const RectifyMap& map, const cv::Mat& input, cv::Mat& out,
                                   cv::Mat& scratch);

/// `input` (8- or 16-bit, 1 or 3 channels; other types through cv::resize alone) shrunk to
/// `size` by area averaging, as cv::resize's INTER_AREA but first by blocks of 8, 4 or 2 as far
/// as they go: sim16's 16 BGR 1024x1024 frames to 96x96 thumbnails take 4.1 ms instead of 35.7
/// (build/bench/bench_rectify_flow --benchmark_filter=Thumbnails, one core). Reuses `out` and
/// `scratch`.
void shrink_area(const cv::Mat& input, cv::Size size, cv::Mat& out, cv::Mat& scratch);

}  // namespace omnicap::pipeline
