// A camera's lens in OpenCV's calls (lens_cv.h).
//
// Followed: OpenCV 4.6's calib3d documentation (undistortPoints, projectPoints, stereoRectify)
// and its fisheye module's (docs.opencv.org/4.6.0/db/d58/group__calib3d__fisheye.html).

#include "lens_cv.h"

#include <opencv2/calib3d.hpp>

namespace omnicap::calib::detail {

cv::Matx33d camera_matrix(const Intrinsics& k) {
  return {k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1};
}

cv::Mat distortion_of(const Distortion& d) {
  if (d.is_fisheye()) {
    const auto& k = d.fisheye;
    return (cv::Mat_<double>(1, 4) << k[0], k[1], k[2], k[3]);
  }
  return (cv::Mat_<double>(1, 5) << d.k1, d.k2, d.p1, d.p2, d.k3);
}

void undistort_points(const Intrinsics& k, const Distortion& d,
                      const std::vector<cv::Point2f>& pixels, std::vector<cv::Point2f>& out,
                      cv::InputArray r, cv::InputArray p) {
  if (pixels.empty()) {
    out.clear();
    return;
  }
  if (d.is_fisheye()) {
    // OpenCV's default (10 Newton steps to 1e-8) falls short of a sub-pixel answer near the
    // edge of a strong fisheye.
    cv::fisheye::undistortPoints(
        pixels, out, camera_matrix(k), distortion_of(d), r, p,
        cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 50, 1e-12));
  } else {
    cv::undistortPoints(pixels, out, camera_matrix(k), distortion_of(d), r, p);
  }
}

void project_points(const std::vector<cv::Point3d>& points, const cv::Mat& rvec,
                    const cv::Mat& tvec, const Intrinsics& k, const Distortion& d,
                    std::vector<cv::Point2d>& out) {
  if (points.empty()) {
    out.clear();
    return;
  }
  if (d.is_fisheye()) {
    cv::fisheye::projectPoints(points, out, rvec, tvec, camera_matrix(k), distortion_of(d));
  } else {
    cv::projectPoints(points, rvec, tvec, camera_matrix(k), distortion_of(d), out);
  }
}

void stereo_rectify(const Intrinsics& ka, const Distortion& da, const Intrinsics& kb,
                    const Distortion& db, cv::Size size, const cv::Mat& rm, const cv::Mat& tm,
                    cv::Mat& r1, cv::Mat& r2, cv::Mat& p1, cv::Mat& p2) {
  cv::Mat q;
  if (da.is_fisheye() || db.is_fisheye()) {
    // Both lenses in one model: a pinhole lens is handed over without distortion, which only
    // moves the rectified pair's focal length and centre, not which rows correspond.
    const auto fisheye_or_none = [](const Distortion& d) {
      return d.is_fisheye() ? distortion_of(d) : cv::Mat(cv::Mat::zeros(1, 4, CV_64F));
    };
    cv::fisheye::stereoRectify(camera_matrix(ka), fisheye_or_none(da), camera_matrix(kb),
                               fisheye_or_none(db), size, rm, tm, r1, r2, p1, p2, q,
                               cv::CALIB_ZERO_DISPARITY);
    return;
  }
  cv::stereoRectify(camera_matrix(ka), distortion_of(da), camera_matrix(kb), distortion_of(db),
                    size, rm, tm, r1, r2, p1, p2, q, cv::CALIB_ZERO_DISPARITY, -1);
}

}  // namespace omnicap::calib::detail
