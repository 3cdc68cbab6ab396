#pragma once
// Helpers of the sim tests: small rigs built in the test, a bright marker sphere on black, the
// intensity centroid of its image, and where it lands against core's camera model and slices.

#include <algorithm>
#include <cmath>
#include <optional>
#include <string>

#include <fmt/format.h>
#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "omnicap/config/rig.h"
#include "omnicap/config/scene.h"
#include "omnicap/core/omnistereo.h"
#include "omnicap/core/ring_camera.h"
#include "omnicap/drivers/sim/render.h"
#include "support/small_rig.h"

namespace omnicap::test {

/// Debug and sanitizer builds (CI runs the suite under ASan in Debug) render 10-50 times slower:
/// they check fewer points, which is enough for what they look for (memory errors).
#if !defined(NDEBUG) || defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
inline constexpr bool kSlowBuild = true;
#else
inline constexpr bool kSlowBuild = false;
#endif

/// n in an optimised build, about n / 3 (at least 1) in a slow one.
constexpr int points(int n) {
  return kSlowBuild ? std::max(1, n / 3) : n;
}

/// A white sphere of `radius` at `centre` on a black background, unlit.
inline config::Scene marker_scene(const Eigen::Vector3d& centre, double radius) {
  config::Scene scene;
  scene.name = "marker";
  config::SceneObject ball;
  ball.name = "marker";
  ball.position = centre;
  ball.radius = radius;
  ball.texture.kind = config::TextureKind::solid;
  ball.texture.colors[0] = config::Color(1, 1, 1);
  scene.objects.push_back(ball);
  return scene;
}

/// The intensity-weighted centroid of a radiance image (CV_32FC3) in the coordinates of the
/// image it was cut from (offset = the region's top-left pixel); nullopt when the image is
/// black or the blob touches the border (it may be cut off).
inline std::optional<Eigen::Vector2d> centroid(const cv::Mat& radiance, cv::Point offset) {
  double sum = 0, sx = 0, sy = 0, border = 0;
  for (int y = 0; y < radiance.rows; ++y) {
    for (int x = 0; x < radiance.cols; ++x) {
      const cv::Vec3f& p = radiance.at<cv::Vec3f>(y, x);
      const double w = p[0] + p[1] + p[2];
      sum += w;
      sx += w * x;
      sy += w * y;
      if (x == 0 || y == 0 || x == radiance.cols - 1 || y == radiance.rows - 1) border += w;
    }
  }
  if (!(sum > 0) || border > 1e-6 * sum) return std::nullopt;
  return Eigen::Vector2d(sx / sum + offset.x, sy / sum + offset.y);
}

/// A square region of side 2 half + 1 centred on the pixel nearest to `at`.
inline cv::Rect around(const Eigen::Vector2d& at, int half) {
  return {static_cast<int>(std::lround(at.x())) - half,
          static_cast<int>(std::lround(at.y())) - half, 2 * half + 1, 2 * half + 1};
}

// Two ways to look at the marker. At the camera's own resolution, a 1.5 px sphere supersampled
// 16 x 16: its centroid is off by pixel locking (the first moment of box-filtered pixels is not
// that of the image; up to ~0.04 px for a blob this small) and by perspective (a sphere's image
// is an ellipse whose centre sits tan(theta) r^2 / f px outward). At 16 times the resolution
// (scaled intrinsics, as interfaces.md's --scale), a 0.3 px sphere: both effects vanish and the
// centroid must match to a few thousandths of a pixel.
struct Look {
  double radius_px;  // the marker's radius, in pixels of the camera's own resolution
  int scale;         // render at this many times the resolution
  int supersample;
  double tolerance_px;  // in pixels of the camera's own resolution
};
inline constexpr Look kNative{1.5, 1, 8, 0.06};
inline constexpr Look kFine{0.3, 16, 4, 0.004};

/// The camera at `scale` times the resolution: fx s, fy s, (cx + 0.5) s - 0.5, ...
inline Intrinsics scaled(const Intrinsics& k, int scale) {
  return {k.width * scale, k.height * scale,           k.fx * scale,
          k.fy * scale,    (k.cx + 0.5) * scale - 0.5, (k.cy + 0.5) * scale - 0.5};
}

inline drivers::sim::RenderOptions options(const Look& look, const cv::Rect& region) {
  drivers::sim::RenderOptions o;
  o.supersample = look.supersample;
  o.threads = 2;
  o.region = region;
  return o;
}

/// Half the side of the region rendered around the marker: room for its radius stretched by up
/// to 2 towards the edges of a wide lens, plus a margin.
inline int half_side(const Look& look) {
  return static_cast<int>(std::ceil(2 * look.radius_px * look.scale)) + 2;
}

/// The marker's centroid minus where project_world_point puts its centre, in pixels of the
/// camera's own resolution; nullopt when it is not wholly in the rendered region.
inline std::optional<Eigen::Vector2d> camera_error(const Intrinsics& k0, const Distortion& d,
                                                   const CamFromWorld& pose,
                                                   const Eigen::Vector3d& world, const Look& look,
                                                   const config::Motion& motion = {},
                                                   double time = 0) {
  const Intrinsics k = scaled(k0, look.scale);
  const Eigen::Vector3d at = world + time * motion.velocity_m_s;
  const Eigen::Vector2d expected = *project_world_point(k, d, pose, at);
  config::Scene scene = marker_scene(world, look.radius_px * pose.apply(at).norm() / k0.fx);
  scene.objects[0].motion = motion;
  const cv::Rect region = around(expected, half_side(look));
  const auto image = drivers::sim::render_camera(drivers::sim::SceneSnapshot(scene, time), k, d,
                                                 pose, options(look, region));
  if (!image) return std::nullopt;
  const auto c = centroid(*image, region.tl());
  if (!c) return std::nullopt;
  return (*c - expected) / look.scale;
}

/// The same for the truth slice at omega, against project_to_slice.
inline std::optional<Eigen::Vector2d> slice_error(const Intrinsics& ideal0, double radius_m,
                                                  double omega, const Eigen::Vector3d& world,
                                                  const Look& look) {
  const Intrinsics ideal = scaled(ideal0, look.scale);
  const SliceProjection p = project_to_slice(ideal, radius_m, omega, world);
  if (!p.point) return std::nullopt;
  const Eigen::Vector2d expected(p.point->column, p.point->row);
  // Sized for its distance from the ring camera that sees it.
  const double seen_from = (world - radius_m * ring_outward(p.point->ring_angle)).norm();
  const drivers::sim::SceneSnapshot scene(
      marker_scene(world, look.radius_px * seen_from / ideal0.fy), 0);
  const cv::Rect region = around(expected, half_side(look));
  const auto image =
      drivers::sim::render_truth_slice(scene, ideal, radius_m, omega, options(look, region));
  if (!image) return std::nullopt;
  const auto c = centroid(*image, region.tl());
  if (!c) return std::nullopt;
  return (*c - expected) / look.scale;
}

/// Worst and mean error of a set of checks.
struct Errors {
  double worst = 0;
  Eigen::Vector2d sum = Eigen::Vector2d::Zero();
  int count = 0;
  void add(const Eigen::Vector2d& e) {
    worst = std::max(worst, e.norm());
    sum += e;
    ++count;
  }
  [[nodiscard]] double mean_norm() const { return (sum / std::max(count, 1)).norm(); }
  /// Whether there are enough checks for their mean to say anything (20).
  [[nodiscard]] bool enough_for_mean() const { return count >= 20; }
};

/// A world point that camera `pose` sees at pixel `pixel` at depth z.
inline Eigen::Vector3d seen_at(const CamFromWorld& pose, const Intrinsics& k,
                               const Eigen::Vector2d& pixel, double z) {
  const Eigen::Vector3d cam((pixel.x() - k.cx) / k.fx * z, (pixel.y() - k.cy) / k.fy * z, z);
  return pose.rotation.transpose() * (cam - pose.translation);
}

}  // namespace omnicap::test
