#include "omnicap/core/coverage.h"

#include <cmath>

#include <fmt/core.h>

#include "omnicap/core/ring_camera.h"

namespace omnicap {

double horizontal_fov(const Intrinsics& k) {
  return std::atan((k.cx + 0.5) / k.fx) + std::atan((k.width - 0.5 - k.cx) / k.fx);
}

double horizontal_fov(const Intrinsics& k, const Distortion& d) {
  if (!d.is_fisheye()) return horizontal_fov(k);
  // The angle from the axis of the ray through column u of the principal row.
  const auto angle = [&](double u) -> std::optional<double> {
    const auto xy = undistort_normalized(d, {(u - k.cx) / k.fx, 0});
    if (!xy) return std::nullopt;
    return std::atan(std::abs(xy->x()));
  };
  const auto side = [&](double edge) {
    if (const auto a = angle(edge)) return *a;
    // Bisect for the farthest column that still holds a ray.
    double inside = k.cx, outside = edge;
    for (int i = 0; i < 60; ++i) {
      const double mid = 0.5 * (inside + outside);
      (angle(mid) ? inside : outside) = mid;
    }
    return angle(inside).value_or(0);
  };
  return side(-0.5) + side(k.width - 0.5);
}

Result<StereoCoverage> minimum_visible_depth(int cameras, double radius_m, double hfov_rad) {
  if (cameras < 2)
    return fail("cameras", fmt::format("a ring needs at least 2 cameras (got {})", cameras));
  return minimum_visible_depth_for_spacing(kTwoPi / cameras, radius_m, hfov_rad);
}

Result<StereoCoverage> minimum_visible_depth_for_spacing(double spacing_rad, double radius_m,
                                                         double hfov_rad) {
  if (!(spacing_rad > 0 && spacing_rad <= kPi))
    return fail("spacing",
                fmt::format("must lie in (0, 180] degrees (got {:g})", rad_to_deg(spacing_rad)));
  if (!(radius_m >= 0) || !std::isfinite(radius_m))
    return fail("radius", fmt::format("must be a finite distance >= 0 (got {})", radius_m));
  if (!(hfov_rad > 0 && hfov_rad < kPi))
    return fail("hfov", fmt::format("must lie in (0, 180) degrees for a pinhole camera (got {:g})",
                                    rad_to_deg(hfov_rad)));
  const double theta = spacing_rad;
  const double half = hfov_rad / 2;
  StereoCoverage out;
  if (half <= theta) return out;
  // Eq. 28; sin(pi - beta/2) of the paper is sin(beta/2).
  const double d = radius_m * std::sin(half) / std::sin(half - theta);
  out.stereo_coverage = true;
  out.min_depth_from_center_m = d;
  out.min_depth_from_ring_m = d - radius_m;
  return out;
}

}  // namespace omnicap
