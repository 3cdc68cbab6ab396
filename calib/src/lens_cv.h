#pragma once
// A camera's lens in OpenCV's calls (private to calib/): the camera matrix, the coefficients,
// and undistortion, projection and stereo rectification through cv:: or cv::fisheye:: as the
// lens' model says (core's LensModel), so no caller can hand a fisheye lens to the pinhole
// functions. Pure functions; any thread.

#include <vector>

#include <opencv2/core.hpp>

#include "omnicap/core/camera_types.h"

namespace omnicap::calib::detail {

[[nodiscard]] cv::Matx33d camera_matrix(const Intrinsics& k);

/// The coefficients in OpenCV's order: 1x5 k1 k2 p1 p2 k3 (pinhole) or 1x4 k1 k2 k3 k4
/// (fisheye).
[[nodiscard]] cv::Mat distortion_of(const Distortion& d);

/// cv::undistortPoints or cv::fisheye::undistortPoints: pixels to normalised coordinates, or,
/// with r and p, to the pixels of the rectified camera p turned by r.
void undistort_points(const Intrinsics& k, const Distortion& d,
                      const std::vector<cv::Point2f>& pixels, std::vector<cv::Point2f>& out,
                      cv::InputArray r = cv::noArray(), cv::InputArray p = cv::noArray());

/// cv::projectPoints or cv::fisheye::projectPoints of points in the frame rvec, tvec.
void project_points(const std::vector<cv::Point3d>& points, const cv::Mat& rvec,
                    const cv::Mat& tvec, const Intrinsics& k, const Distortion& d,
                    std::vector<cv::Point2d>& out);

/// cv::stereoRectify or cv::fisheye::stereoRectify (when either lens is a fisheye: OpenCV's
/// pinhole rectification cannot undistort it) of two cameras with relative pose rm, tm: the
/// rotations r1, r2 and projections p1, p2 of the rectified pair.
void stereo_rectify(const Intrinsics& ka, const Distortion& da, const Intrinsics& kb,
                    const Distortion& db, cv::Size size, const cv::Mat& rm, const cv::Mat& tm,
                    cv::Mat& r1, cv::Mat& r2, cv::Mat& p1, cv::Mat& p2);

}  // namespace omnicap::calib::detail
