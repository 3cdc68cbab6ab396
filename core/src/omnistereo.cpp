#include "omnicap/core/omnistereo.h"

#include <algorithm>
#include <cmath>

#include <fmt/core.h>

#include "omnicap/core/coverage.h"
#include "omnicap/core/ring_camera.h"

namespace omnicap {

RingAngleEquation ring_angle_equation(const Intrinsics& ideal, double radius_m, double u,
                                      const Eigen::Vector3d& world) {
  // (u - cx) z_cam = fx x_cam with x_cam = -sin(a) X - cos(a) Z, z_cam = cos(a) X - sin(a) Z - r.
  const double du = u - ideal.cx;
  return {ideal.fx * world.x() - du * world.z(), ideal.fx * world.z() + du * world.x(),
          radius_m * du};
}

RingAngleRoots solve_ring_angles(const RingAngleEquation& e) {
  RingAngleRoots roots;
  const double d = std::hypot(e.a, e.b);
  if (!std::isfinite(d) || !std::isfinite(e.c) || d == 0) return roots;
  const double ratio = e.c / d;
  if (std::abs(ratio) > 1) return roots;
  const double phi = std::asin(ratio);
  const double gamma = std::atan2(e.b, e.a);
  roots.alpha[0] = wrap_two_pi(phi - gamma);
  roots.alpha[1] = wrap_two_pi(kPi - phi - gamma);
  roots.count = (std::abs(ratio) == 1) ? 1 : 2;
  return roots;
}

std::string_view describe(SliceMiss miss) {
  switch (miss) {
    case SliceMiss::inside_viewing_circle:
      return "inside the viewing circle of this slice: no ring camera column ray passes it";
    case SliceMiss::behind_cameras:
      return "behind the cameras that would see it (inside the ring)";
    case SliceMiss::on_axis:
      return "on the ring's vertical axis, where the slice has no single column for it";
    case SliceMiss::not_finite:
      return "not a finite point";
  }
  return "unknown";
}

SliceProjection project_to_slice(const Intrinsics& ideal, double radius_m, double omega_rad,
                                 const Eigen::Vector3d& world) {
  SliceProjection out;
  if (!world.allFinite() || !std::isfinite(omega_rad) || !std::isfinite(radius_m)) return out;
  const double u = column_of_angle(ideal, omega_rad);
  const RingAngleEquation eq = ring_angle_equation(ideal, radius_m, u, world);
  const RingAngleRoots roots = solve_ring_angles(eq);
  if (roots.count == 0) {
    out.miss = (eq.a == 0 && eq.b == 0) ? SliceMiss::on_axis : SliceMiss::inside_viewing_circle;
    return out;
  }
  // Of the two roots, one has the point ahead of the camera (Appendix A: "pick the solution for
  // which X lies in front"); prefer the larger depth if, at a double root, both do.
  double best_z = 0;
  for (int i = 0; i < roots.count; ++i) {
    const double alpha = roots.alpha[i];
    const Eigen::Vector3d x_cam = ideal_cam_from_world(alpha, radius_m).apply(world);
    if (!(x_cam.z() > best_z)) continue;
    best_z = x_cam.z();
    SlicePoint p;
    p.ring_angle = alpha;
    p.source_pixel = Eigen::Vector2d(u, ideal.fy * x_cam.y() / x_cam.z() + ideal.cy);
    const int width = slice_size(ideal).width;
    p.column = slice_column_of_azimuth(wrap_two_pi(alpha + omega_rad), width);
    p.row = slice_row_of_source_row(ideal, p.source_pixel.y(), omega_rad);
    out.point = p;
  }
  if (!out.point) out.miss = SliceMiss::behind_cameras;
  return out;
}

std::optional<double> horizontal_parallax_px(double depth_m, double radius_m, double eye_angle_rad,
                                             int pano_width) {
  const double offset = radius_m * std::sin(eye_angle_rad);
  if (!std::isfinite(depth_m) || !std::isfinite(offset) || !(depth_m > std::abs(offset)))
    return std::nullopt;
  return pano_width / kPi * std::asin(offset / depth_m);
}

namespace {

bool inside_image(const Intrinsics& k, const Eigen::Vector2d& p) {
  return p.x() >= -0.5 && p.x() <= k.width - 0.5 && p.y() >= -0.5 && p.y() <= k.height - 0.5;
}

// The worst phi-space interpolation error over alpha for one point, or nullopt when cameras i
// and j do not both see it.
std::optional<double> worst_error_for_point(const InterpolationErrorQuery& q, double spacing,
                                            const Eigen::Vector3d& world) {
  const Intrinsics& k = q.ideal;
  const auto xi = project_world_point(k, {}, ideal_cam_from_world(0, q.radius_m), world);
  const auto xj = project_world_point(k, {}, ideal_cam_from_world(spacing, q.radius_m), world);
  if (!xi || !xj || !inside_image(k, *xi) || !inside_image(k, *xj)) return std::nullopt;
  const PhiPoint pi = to_phi_space(k, *xi), pj = to_phi_space(k, *xj);
  double worst = 0;
  for (int s = 0; s <= q.alpha_steps; ++s) {
    const double t = static_cast<double>(s) / q.alpha_steps;  // Eq. 7 with alpha_i = 0
    const auto truth =
        project_world_point(k, {}, ideal_cam_from_world(t * spacing, q.radius_m), world);
    if (!truth) return std::nullopt;
    const Eigen::Vector2d interpolated =
        from_phi_space(k, {(1 - t) * pi.omega + t * pj.omega, (1 - t) * pi.s + t * pj.s});
    worst = std::max(worst, (interpolated - *truth).norm());
  }
  return worst;
}

}  // namespace

Result<InterpolationError> interpolation_error(const InterpolationErrorQuery& q) {
  if (q.cameras < 2) return fail("cameras", fmt::format("need at least 2 (got {})", q.cameras));
  if (!(q.radius_m >= 0) || !std::isfinite(q.radius_m))
    return fail("radius", fmt::format("must be finite and >= 0 (got {})", q.radius_m));
  if (!(q.depth_m > 0) || !std::isfinite(q.depth_m))
    return fail("depth", fmt::format("must be finite and > 0 (got {})", q.depth_m));
  if (!(std::abs(q.elevation_rad) < kPi / 2))
    return fail("elevation", fmt::format("must lie in (-90, 90) degrees (got {:g})",
                                         rad_to_deg(q.elevation_rad)));
  if (q.alpha_steps < 1 || q.azimuth_steps < 1)
    return fail("steps", "need at least one alpha and one azimuth step");
  const double spacing = kTwoPi / q.cameras;
  const double half_fov = horizontal_fov(q.ideal) / 2;
  auto point_at = [&](double azimuth) {
    const double c = std::cos(q.elevation_rad);
    return Eigen::Vector3d(q.depth_m * c * std::cos(azimuth), q.depth_m * std::sin(q.elevation_rad),
                           -q.depth_m * c * std::sin(azimuth));
  };
  // At infinity both cameras see azimuths in [spacing - hfov/2, hfov/2]; nearer points see less.
  const double lo = spacing - half_fov, hi = half_fov;
  if (!(hi > lo))
    return fail("hfov",
                fmt::format("half the field of view ({:.2f} deg) does not exceed the camera "
                            "spacing ({:.2f} deg): no point is seen by two cameras",
                            rad_to_deg(half_fov), rad_to_deg(spacing)));
  InterpolationError out;
  for (int s = 0; s <= q.azimuth_steps; ++s) {
    const double azimuth = lo + (hi - lo) * s / q.azimuth_steps;
    const auto e = worst_error_for_point(q, spacing, point_at(azimuth));
    if (!e) continue;
    ++out.azimuths_seen;
    if (*e >= out.max_px) {
      out.max_px = *e;
      out.worst_azimuth_rad = azimuth;
    }
  }
  const auto bisector = worst_error_for_point(q, spacing, point_at(spacing / 2));
  if (!bisector || out.azimuths_seen == 0)
    return fail("depth", fmt::format("a point {:g} m from the centre at elevation {:g} deg is not "
                                     "seen by two adjacent cameras (too close, or too high)",
                                     q.depth_m, rad_to_deg(q.elevation_rad)));
  out.at_bisector_px = *bisector;
  return out;
}

}  // namespace omnicap
