#pragma once
// Ground truth for correspondences between two ideal ring cameras, from the sim: both cameras'
// renders, and for a grid of pixels of `from` whose surface `to` also sees (not outside its view,
// not hidden behind something else), the true match in `to`, found by casting the ray, hitting
// the scene and projecting the point. Scores any correspondence field in NeighbourFlow's format
// (CV_32FC2, absolute coordinates in `to`). Used by the flow and depth correspondence tests.

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "omnicap/core/ring_camera.h"
#include "omnicap/drivers/sim/render.h"

namespace omnicap::test {

struct NeighbourTruth {
  cv::Mat from, to;                      // 8-bit BGR renders
  std::vector<cv::Point> pixels;         // of `from`, seen by both
  std::vector<Eigen::Vector2d> matches;  // where they are in `to`
  std::vector<double> distances;         // from `from`'s centre to the surface, metres

  /// The ideal cameras (intrinsics k, no distortion) at ring angles alpha_from and alpha_to on a
  /// ring of radius_m; every `step`-th pixel of `from`, `margin` pixels clear of both images'
  /// edges.
  NeighbourTruth(const drivers::sim::SceneSnapshot& scene, const Intrinsics& k, double radius_m,
                 double alpha_from_rad, double alpha_to_rad, int step = 2, int margin = 8) {
    drivers::sim::RenderOptions o;
    o.supersample = 2;
    const CamFromWorld pose_from = ideal_cam_from_world(alpha_from_rad, radius_m);
    const CamFromWorld pose_to = ideal_cam_from_world(alpha_to_rad, radius_m);
    from = drivers::sim::to_bgr8(*drivers::sim::render_camera(scene, k, {}, pose_from, o));
    to = drivers::sim::to_bgr8(*drivers::sim::render_camera(scene, k, {}, pose_to, o));
    for (int y = margin; y < k.height - margin; y += step) {
      for (int x = margin; x < k.width - margin; x += step) {
        const Ray ray = *back_project(k, {}, pose_from, Eigen::Vector2d(x, y));
        const auto hit = scene.intersect(ray);
        if (!hit) continue;
        const Eigen::Vector3d point = ray.origin + hit->distance * ray.direction;
        const auto q = project_world_point(k, {}, pose_to, point);
        if (!q || q->x() < margin || q->y() < margin || q->x() > k.width - 1 - margin ||
            q->y() > k.height - 1 - margin) {
          continue;
        }
        // Not hidden from `to` behind something else.
        const Ray back = *back_project(k, {}, pose_to, *q);
        const auto seen = scene.intersect(back);
        if (!seen || (back.origin + seen->distance * back.direction - point).norm() > 1e-3)
          continue;
        pixels.emplace_back(x, y);
        matches.push_back(*q);
        distances.push_back(hit->distance);
      }
    }
  }

  /// End-point error of a correspondence field at every truth pixel (or at those `keep` says).
  [[nodiscard]] std::vector<double> errors(const cv::Mat& field) const {
    return errors(field, [](std::size_t) { return true; });
  }
  template <typename Keep>
  [[nodiscard]] std::vector<double> errors(const cv::Mat& field, Keep keep) const {
    std::vector<double> out;
    for (std::size_t i = 0; i < pixels.size(); ++i) {
      if (!keep(i)) continue;
      const cv::Vec2f q = field.at<cv::Vec2f>(pixels[i]);
      out.push_back((Eigen::Vector2d(q[0], q[1]) - matches[i]).norm());
    }
    return out;
  }
};

/// The field p -> h p (homogeneous) over an image of `size`: with h mapping pixels of `from` to
/// pixels of `to`, the correspondence if every point were where h says (at infinity for
/// ring_homography(k, alpha_to, alpha_from)).
inline cv::Mat homography_field(const Eigen::Matrix3d& h, cv::Size size) {
  cv::Mat field(size, CV_32FC2);
  for (int y = 0; y < field.rows; ++y) {
    for (int x = 0; x < field.cols; ++x) {
      const Eigen::Vector3d q = h * Eigen::Vector3d(x, y, 1);
      field.at<cv::Vec2f>(y, x) =
          cv::Vec2f(static_cast<float>(q.x() / q.z()), static_cast<float>(q.y() / q.z()));
    }
  }
  return field;
}

/// The q-quantile (0..1) of v, the nearest-rank one below; NaN for no values.
inline double quantile(std::vector<double> v, double q) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1))];
}

}  // namespace omnicap::test
