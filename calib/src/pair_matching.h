#pragma once
// Matching two cameras of one set under a rig's poses (private to calib/): the corners of each
// image, tracked into a neighbour, outliers out by the epipolar band of the poses, and the
// vertical residual of the matches after the pair is rectified. calibrate_extrinsics
// (extrinsics.cpp) builds its tracks from these; the drift check (drift.cpp) measures the rig in
// use with them. Pure functions; any thread.

#include <cstddef>
#include <vector>

#include <opencv2/core.hpp>

#include "lens_cv.h"
#include "omnicap/config/rig.h"
#include "omnicap/core/camera_types.h"

namespace omnicap::calib::detail {

/// The tracker's window (pixels) and pyramid levels.
inline constexpr int kTrackWindow = 31;
inline constexpr int kTrackLevels = 3;

/// The corners of one image, and its pyramid for the tracker.
struct Features {
  cv::Mat grey;
  std::vector<cv::Point2f> corners;
  std::vector<cv::Mat> pyramid;
};

/// Geometric inliers between two cameras of one set: the same scene point's pixel in each.
struct PairMatches {
  std::size_t set = 0, a = 0, b = 0;
  std::vector<cv::Point2f> xa, xb;
  std::vector<std::size_t> corner;  ///< of each match, its corner of camera a
};

/// 8-bit grey of an 8- or 16-bit grey, BGR or BGRA image (the same Mat when already so).
[[nodiscard]] cv::Mat grey8(const cv::Mat& image);

/// Up to `max_features` corners of `image` (sub-pixel) and its pyramid.
[[nodiscard]] Features detect_features(const cv::Mat& image, int max_features);

/// The geometric inliers of camera a's `corners` in camera b: each tracked into b and back,
/// kept when the way back returns within 1 px and the match lies within `epipolar_px` of its
/// epipolar line under poses pa, pb.
[[nodiscard]] PairMatches match_pair(const config::CameraSpec& ca, const CamFromWorld& pa,
                                     const Features& fa, const std::vector<cv::Point2f>& corners,
                                     const config::CameraSpec& cb, const CamFromWorld& pb,
                                     const Features& fb, double epipolar_px);

/// Per match, the row of xa minus the row of xb (pixels) after the pair is rectified
/// (cv::stereoRectify of poses pa, pb): 0 for perfect poses at any depth.
[[nodiscard]] std::vector<double> rectified_row_differences(
    const config::CameraSpec& ca, const CamFromWorld& pa, const config::CameraSpec& cb,
    const CamFromWorld& pb, const std::vector<cv::Point2f>& xa, const std::vector<cv::Point2f>& xb);

/// The rectified row difference (RMS, pixels) of matched pixels xa, xb of cameras a and b under
/// poses pa, pb; 0 without matches.
[[nodiscard]] double vertical_residual(const config::CameraSpec& ca, const CamFromWorld& pa,
                                       const config::CameraSpec& cb, const CamFromWorld& pb,
                                       const std::vector<cv::Point2f>& xa,
                                       const std::vector<cv::Point2f>& xb);

}  // namespace omnicap::calib::detail
