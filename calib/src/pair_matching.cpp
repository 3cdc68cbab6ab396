// Matching two cameras of one set under a rig's poses (pair_matching.h).
//
// Followed: OpenCV 4.6's documentation of goodFeaturesToTrack, cornerSubPix and
// calcOpticalFlowPyrLK (video/tracking) and of calib3d (undistortPoints, projectPoints,
// stereoRectify).

#include "pair_matching.h"

#include <algorithm>
#include <cmath>
#include <optional>

#include <Eigen/Core>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

namespace omnicap::calib::detail {

namespace {

/// Pixels of camera `from` seen by camera `to` if they were at infinity (the rotation alone):
/// where the tracker starts looking. nullopt where the ray is behind `to`.
std::vector<std::optional<cv::Point2f>> at_infinity(const config::CameraSpec& from,
                                                    const CamFromWorld& pose_from,
                                                    const config::CameraSpec& to,
                                                    const CamFromWorld& pose_to,
                                                    const std::vector<cv::Point2f>& pixels) {
  std::vector<cv::Point2f> normalised;
  undistort_points(from.intrinsics, from.distortion, pixels, normalised);
  const Eigen::Matrix3d to_from = pose_to.rotation * pose_from.rotation.transpose();
  std::vector<cv::Point3d> rays;
  std::vector<std::size_t> index;
  for (std::size_t i = 0; i < normalised.size(); ++i) {
    const Eigen::Vector3d d = to_from * Eigen::Vector3d(normalised[i].x, normalised[i].y, 1);
    if (d.z() <= 0.05 * d.norm()) continue;
    rays.emplace_back(d.x() / d.z(), d.y() / d.z(), 1);
    index.push_back(i);
  }
  std::vector<std::optional<cv::Point2f>> out(pixels.size());
  if (rays.empty()) return out;
  std::vector<cv::Point2d> projected;  // of the rays' depth
  const cv::Mat zero = cv::Mat::zeros(3, 1, CV_64F);
  project_points(rays, zero, zero, to.intrinsics, to.distortion, projected);
  for (std::size_t j = 0; j < index.size(); ++j)
    out[index[j]] =
        cv::Point2f(static_cast<float>(projected[j].x), static_cast<float>(projected[j].y));
  return out;
}

}  // namespace

cv::Mat grey8(const cv::Mat& image) {
  cv::Mat grey = image;
  if (image.channels() == 3) cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
  if (image.channels() == 4) cv::cvtColor(image, grey, cv::COLOR_BGRA2GRAY);
  if (grey.depth() == CV_16U) grey.convertTo(grey, CV_8U, 1.0 / 257);
  return grey;
}

Features detect_features(const cv::Mat& image, int max_features) {
  Features f;
  f.grey = grey8(image);
  // A low quality level: scene textures are often faint (walls, skies); the tracker's way back
  // and the epipolar band reject what does not match.
  cv::goodFeaturesToTrack(f.grey, f.corners, max_features, 0.0002, 6);
  if (!f.corners.empty()) {
    cv::cornerSubPix(f.grey, f.corners, cv::Size(4, 4), cv::Size(-1, -1),
                     cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 20, 0.01));
  }
  cv::buildOpticalFlowPyramid(f.grey, f.pyramid, cv::Size(kTrackWindow, kTrackWindow),
                              kTrackLevels);
  return f;
}

/// The geometric inliers of camera a's corners in camera b: each corner tracked into b (pyramidal
/// Lucas-Kanade from where it would be at infinity, in b turned to a's view) and back, kept when
/// the way back returns within 0.5 px and near its epipolar line under the rig's poses.
PairMatches match_pair(const config::CameraSpec& ca, const CamFromWorld& pa, const Features& fa,
                       const std::vector<cv::Point2f>& corners, const config::CameraSpec& cb,
                       const CamFromWorld& pb, const Features& fb, double epipolar_px) {
  PairMatches out;
  if (corners.size() < 8 || fb.grey.empty()) return out;
  const auto guess = at_infinity(ca, pa, cb, pb, corners);
  std::vector<cv::Point2f> from, to;
  std::vector<std::size_t> from_corner;
  const float margin = kTrackWindow;
  for (std::size_t i = 0; i < guess.size(); ++i) {
    if (!guess[i]) continue;
    const cv::Point2f g = *guess[i];
    if (g.x < -margin || g.y < -margin || g.x > cb.intrinsics.width + margin ||
        g.y > cb.intrinsics.height + margin) {
      continue;
    }
    from.push_back(corners[i]);
    from_corner.push_back(i);
    to.push_back(g);
  }
  if (from.size() < 8) return out;
  // b seen as if turned to a's view (the homography of points at infinity, lens aside): the
  // patches the tracker compares then differ by parallax only, not by the 20-odd degrees between
  // neighbours' views, which bias a translational tracker.
  const Eigen::Matrix3d turn = pb.rotation * pa.rotation.transpose();
  cv::Matx33d turn_cv;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) turn_cv(i, j) = turn(i, j);
  const cv::Matx33d h = camera_matrix(cb.intrinsics) * turn_cv * camera_matrix(ca.intrinsics).inv();
  const cv::Matx33d h_inv = h.inv();
  const auto apply = [](const cv::Matx33d& m, const cv::Point2f& x) {
    const cv::Vec3d y = m * cv::Vec3d(x.x, x.y, 1);
    return cv::Point2f(static_cast<float>(y[0] / y[2]), static_cast<float>(y[1] / y[2]));
  };
  cv::Mat turned;
  cv::warpPerspective(fb.grey, turned, cv::Mat(h), fa.grey.size(),
                      cv::INTER_LINEAR | cv::WARP_INVERSE_MAP);
  std::vector<cv::Mat> turned_pyramid;
  cv::buildOpticalFlowPyramid(turned, turned_pyramid, cv::Size(kTrackWindow, kTrackWindow),
                              kTrackLevels);
  for (auto& t : to) t = apply(h_inv, t);
  const cv::TermCriteria stop(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 40, 0.003);
  std::vector<unsigned char> ok, back_ok;
  std::vector<float> error;
  cv::calcOpticalFlowPyrLK(fa.pyramid, turned_pyramid, from, to, ok, error,
                           cv::Size(kTrackWindow, kTrackWindow), kTrackLevels, stop,
                           cv::OPTFLOW_USE_INITIAL_FLOW);
  std::vector<cv::Point2f> back = from;
  cv::calcOpticalFlowPyrLK(turned_pyramid, fa.pyramid, to, back, back_ok, error,
                           cv::Size(kTrackWindow, kTrackWindow), kTrackLevels, stop,
                           cv::OPTFLOW_USE_INITIAL_FLOW);
  std::vector<cv::Point2f> xa, xb;
  std::vector<std::size_t> corner;
  for (std::size_t i = 0; i < from.size(); ++i) {
    if (!ok[i] || !back_ok[i] || cv::norm(back[i] - from[i]) > 1.0) continue;
    const cv::Point2f in_b = apply(h, to[i]);
    if (in_b.x < 0 || in_b.y < 0 || in_b.x > cb.intrinsics.width - 1 ||
        in_b.y > cb.intrinsics.height - 1) {
      continue;
    }
    xa.push_back(from[i]);
    xb.push_back(in_b);
    corner.push_back(from_corner[i]);
  }
  if (xa.size() < 8) return out;
  // Gross errors out: a match must lie near its epipolar line under the rig's poses. The poses
  // are what is being estimated, so the band is wide (kEpipolarPx covers rotations off by a few
  // degrees); the adjustment's residuals take out the rest. An essential matrix fitted to the
  // matches instead is ill-conditioned here: ring neighbours' baselines are a few centimetres, so
  // the views are close to a pure rotation and any translation fits.
  std::vector<cv::Point2f> na, nb;
  undistort_points(ca.intrinsics, ca.distortion, xa, na);
  undistort_points(cb.intrinsics, cb.distortion, xb, nb);
  const Eigen::Vector3d t = pb.rotation * (pa.centre() - pb.centre());
  Eigen::Matrix3d tx;
  tx << 0, -t.z(), t.y(), t.z(), 0, -t.x(), -t.y(), t.x(), 0;
  const Eigen::Matrix3d e = tx * turn;
  const double f = 0.5 * (cb.intrinsics.fx + cb.intrinsics.fy);
  for (std::size_t i = 0; i < xa.size(); ++i) {
    const Eigen::Vector3d line = e * Eigen::Vector3d(na[i].x, na[i].y, 1);
    const double distance = std::abs(line.dot(Eigen::Vector3d(nb[i].x, nb[i].y, 1))) /
                            std::max(1e-12, std::hypot(line.x(), line.y()));
    if (distance * f > epipolar_px) continue;
    out.xa.push_back(xa[i]);
    out.xb.push_back(xb[i]);
    out.corner.push_back(corner[i]);
  }
  return out;
}

/// The rectified row difference (RMS) of matched pixels of cameras a and b under their poses.
std::vector<double> rectified_row_differences(const config::CameraSpec& ca, const CamFromWorld& pa,
                                              const config::CameraSpec& cb, const CamFromWorld& pb,
                                              const std::vector<cv::Point2f>& xa,
                                              const std::vector<cv::Point2f>& xb) {
  if (xa.empty()) return {};
  const Eigen::Matrix3d r = pb.rotation * pa.rotation.transpose();
  const Eigen::Vector3d t = pb.rotation * (pa.centre() - pb.centre());
  cv::Mat rm(3, 3, CV_64F), tm(3, 1, CV_64F);
  for (int i = 0; i < 3; ++i) {
    tm.at<double>(i) = t(i);
    for (int j = 0; j < 3; ++j) rm.at<double>(i, j) = r(i, j);
  }
  const cv::Size size(ca.intrinsics.width, ca.intrinsics.height);
  cv::Mat r1, r2, p1, p2;
  stereo_rectify(ca.intrinsics, ca.distortion, cb.intrinsics, cb.distortion, size, rm, tm, r1, r2,
                 p1, p2);
  std::vector<cv::Point2f> ya, yb;
  undistort_points(ca.intrinsics, ca.distortion, xa, ya, r1, p1);
  undistort_points(cb.intrinsics, cb.distortion, xb, yb, r2, p2);
  // stereoRectify makes the baseline horizontal or vertical, whichever it is closer to; ring
  // neighbours are side by side, so rows are what must agree.
  const bool vertical = std::abs(p2.at<double>(1, 3)) > std::abs(p2.at<double>(0, 3));
  std::vector<double> out(ya.size());
  for (std::size_t i = 0; i < ya.size(); ++i)
    out[i] = vertical ? ya[i].x - yb[i].x : ya[i].y - yb[i].y;
  return out;
}

double vertical_residual(const config::CameraSpec& ca, const CamFromWorld& pa,
                         const config::CameraSpec& cb, const CamFromWorld& pb,
                         const std::vector<cv::Point2f>& xa, const std::vector<cv::Point2f>& xb) {
  const std::vector<double> d = rectified_row_differences(ca, pa, cb, pb, xa, xb);
  if (d.empty()) return 0;
  double sum = 0;
  for (const double v : d) sum += v * v;
  return std::sqrt(sum / static_cast<double>(d.size()));
}

}  // namespace omnicap::calib::detail
