#include "omnicap/core/ring_camera.h"

#include <algorithm>
#include <cmath>
#include <string>

#include <fmt/core.h>
#include <Eigen/Dense>

#include "omnicap/core/lens.h"

namespace omnicap {

double wrap_two_pi(double angle_rad) {
  double r = std::fmod(angle_rad, kTwoPi);
  if (r < 0) r += kTwoPi;
  // r + 2 pi can round up to exactly 2 pi for tiny negative inputs; + 0.0 turns -0 into +0.
  if (r >= kTwoPi) r = 0;
  return r + 0.0;
}

double wrap_pi(double angle_rad) {
  return wrap_two_pi(angle_rad + kPi) - kPi;
}

CamFromWorld ideal_cam_from_world(double alpha_rad, double radius_m) {
  const double s = std::sin(alpha_rad);
  const double c = std::cos(alpha_rad);
  CamFromWorld pose;
  pose.rotation << -s, 0, -c,  //
      0, 1, 0,                 //
      c, 0, -s;
  pose.translation = Eigen::Vector3d(0, 0, -radius_m);
  return pose;
}

Eigen::Vector3d ring_outward(double alpha_rad) {
  return {std::cos(alpha_rad), 0.0, -std::sin(alpha_rad)};
}

double azimuth(const Eigen::Vector3d& direction) {
  return wrap_two_pi(std::atan2(-direction.z(), direction.x()));
}

namespace {

// The distortion map of OpenCV's model and its Jacobian at normalised point xy.
struct DistortionEval {
  Eigen::Vector2d value;
  Eigen::Matrix2d jacobian;
};

DistortionEval evaluate_distortion(const Distortion& d, const Eigen::Vector2d& xy) {
  const double x = xy.x(), y = xy.y();
  const double r2 = x * x + y * y;
  const double radial = 1 + r2 * (d.k1 + r2 * (d.k2 + r2 * d.k3));
  const double dradial_dr2 = d.k1 + r2 * (2 * d.k2 + 3 * r2 * d.k3);
  DistortionEval e;
  e.value.x() = x * radial + 2 * d.p1 * x * y + d.p2 * (r2 + 2 * x * x);
  e.value.y() = y * radial + d.p1 * (r2 + 2 * y * y) + 2 * d.p2 * x * y;
  // d(r2)/dx = 2x, d(r2)/dy = 2y.
  e.jacobian(0, 0) = radial + x * dradial_dr2 * 2 * x + 2 * d.p1 * y + d.p2 * 6 * x;
  e.jacobian(0, 1) = x * dradial_dr2 * 2 * y + 2 * d.p1 * x + d.p2 * 2 * y;
  e.jacobian(1, 0) = y * dradial_dr2 * 2 * x + d.p1 * 2 * x + 2 * d.p2 * y;
  e.jacobian(1, 1) = radial + y * dradial_dr2 * 2 * y + d.p1 * 6 * y + 2 * d.p2 * x;
  return e;
}

// The angle from the optical axis that fisheye lens d images at distorted radius theta_d: the
// root of theta_d(theta) = theta_d on the branch connected to the centre, below 90 degrees.
Result<double> fisheye_angle(const Distortion& d, double theta_d) {
  // Bracket the root by walking out from the axis, checking on the way that theta_d(theta)
  // still rises (past a fold the polynomial sends farther rays back towards the centre).
  constexpr int kSteps = 64;
  constexpr double kStep = (kPi / 2) / kSteps;
  double lo = 0, hi = 0;
  bool bracketed = false;
  for (int i = 1; i <= kSteps; ++i) {
    const double theta = i == kSteps ? std::nextafter(kPi / 2, 0.0) : i * kStep;
    const FisheyeRadius f = fisheye_radius(d, theta);
    if (!(f.slope > 0))
      return fail("", fmt::format("fisheye model folds over at {:.1f} degrees from the axis, "
                                  "before this point (outside its valid radius)",
                                  rad_to_deg(theta)));
    if (f.value >= theta_d) {
      hi = theta;
      bracketed = true;
      break;
    }
    lo = theta;
  }
  if (!bracketed)
    return fail("",
                "this pixel's ray is at or beyond 90 degrees from the optical axis, which "
                "the fisheye model on normalised coordinates (x/z, y/z) cannot represent "
                "(lenses of more than about 170 degrees are out of scope)");
  // Newton's method kept inside the bracket (a step that leaves it bisects instead).
  double theta = 0.5 * (lo + hi);
  for (int iteration = 0; iteration < 100; ++iteration) {
    const FisheyeRadius f = fisheye_radius(d, theta);
    const double g = f.value - theta_d;
    if (std::abs(g) <= 1e-15 * (1 + theta_d)) return theta;
    if (g > 0)
      hi = theta;
    else
      lo = theta;
    double next = theta - g / f.slope;
    if (!(next > lo && next < hi)) next = 0.5 * (lo + hi);
    if (next == theta) return theta;
    theta = next;
  }
  return theta;
}

Result<Eigen::Vector2d> undistort_fisheye(const Distortion& d, const Eigen::Vector2d& distorted) {
  const double theta_d = distorted.norm();
  if (theta_d == 0) return Eigen::Vector2d(0, 0);
  auto theta = fisheye_angle(d, theta_d);
  if (!theta) return tl::unexpected(theta.error());
  return Eigen::Vector2d(distorted * (std::tan(*theta) / theta_d));
}

}  // namespace

Eigen::Vector2d distort_normalized(const Distortion& d, const Eigen::Vector2d& xy) {
  if (d.is_fisheye()) {
    Eigen::Vector2d out;
    apply_lens(d, xy.x(), xy.y(), out.x(), out.y());
    return out;
  }
  return evaluate_distortion(d, xy).value;
}

Result<Eigen::Vector2d> undistort_normalized(const Distortion& d,
                                             const Eigen::Vector2d& distorted) {
  if (d.is_identity()) return distorted;
  if (!distorted.allFinite()) return fail("", "pixel is not finite");
  if (d.is_fisheye()) return undistort_fisheye(d, distorted);
  // Newton's method from the distorted point, with step halving so that a step never increases
  // the residual (OpenCV's fixed-point iteration diverges for strong distortion).
  constexpr double kTolerance = 1e-12;
  Eigen::Vector2d p = distorted;
  DistortionEval e = evaluate_distortion(d, p);
  double residual = (e.value - distorted).norm();
  for (int iteration = 0; iteration < 100 && residual > kTolerance * (1 + distorted.norm());
       ++iteration) {
    const double det = e.jacobian.determinant();
    if (!(std::abs(det) > 1e-300)) break;
    const Eigen::Vector2d step = e.jacobian.inverse() * (distorted - e.value);
    double scale = 1.0;
    for (int halvings = 0; halvings < 40; ++halvings, scale *= 0.5) {
      const Eigen::Vector2d candidate = p + scale * step;
      const DistortionEval ce = evaluate_distortion(d, candidate);
      const double cr = (ce.value - distorted).norm();
      if (cr < residual) {
        p = candidate;
        e = ce;
        residual = cr;
        break;
      }
    }
    if (scale < 1e-12) break;
  }
  if (!(residual <= kTolerance * (1 + distorted.norm())))
    return fail(
        "", fmt::format("distortion model cannot be inverted here (residual {:.3g})", residual));
  // The lens' valid branch is the one connected to the centre: the radial map r -> r radial(r^2)
  // must rise all the way out to the solution. Past its fold the Jacobian can turn positive
  // again (where radial(r^2) < 0, on the mirrored branch), so its sign at the solution is not
  // enough; sample the radial derivative 1 + 3 k1 r^2 + 5 k2 r^4 + 7 k3 r^6 along [0, r].
  const double r2_solution = p.squaredNorm();
  constexpr int kSamples = 32;
  for (int i = 1; i <= kSamples; ++i) {
    const double r2 = r2_solution * i / kSamples;
    if (!(1 + r2 * (3 * d.k1 + r2 * (5 * d.k2 + r2 * 7 * d.k3)) > 0))
      return fail("", "distortion model folds over before this point (outside its valid radius)");
  }
  if (!(e.jacobian.determinant() > 0))
    return fail("", "distortion model folds over at this point (outside its valid radius)");
  return p;
}

std::optional<Eigen::Vector2d> project_camera_point(const Intrinsics& k, const Distortion& d,
                                                    const Eigen::Vector3d& x_cam) {
  if (!(x_cam.z() > 0)) return std::nullopt;
  const Eigen::Vector2d xy = distort_normalized(d, x_cam.head<2>() / x_cam.z());
  return Eigen::Vector2d(k.fx * xy.x() + k.cx, k.fy * xy.y() + k.cy);
}

std::optional<Eigen::Vector2d> project_world_point(const Intrinsics& k, const Distortion& d,
                                                   const CamFromWorld& cam_from_world,
                                                   const Eigen::Vector3d& world) {
  return project_camera_point(k, d, cam_from_world.apply(world));
}

Intrinsics scaled_intrinsics(const Intrinsics& k, double scale) {
  Intrinsics out;
  out.fx = k.fx * scale;
  out.fy = k.fy * scale;
  out.cx = (k.cx + 0.5) * scale - 0.5;
  out.cy = (k.cy + 0.5) * scale - 0.5;
  out.width = std::max(1, static_cast<int>(std::lround(k.width * scale)));
  out.height = std::max(1, static_cast<int>(std::lround(k.height * scale)));
  return out;
}

bool distortion_is_monotonic_at(const Distortion& d, const Eigen::Vector2d& xy) {
  if (d.is_fisheye()) {
    // d(r_d)/dr = theta_d'(theta) / (1 + r^2): the slope of the polynomial in theta decides.
    const FisheyeRadius f = fisheye_radius(d, std::atan(xy.norm()));
    return f.value >= 0 && f.slope > 0;
  }
  const double r2 = xy.squaredNorm();
  const double factor = 1 + r2 * (d.k1 + r2 * (d.k2 + r2 * d.k3));
  const double slope = 1 + r2 * (3 * d.k1 + r2 * (5 * d.k2 + r2 * 7 * d.k3));
  return factor > 0 && slope > 0;
}

Result<Ray> back_project(const Intrinsics& k, const Distortion& d,
                         const CamFromWorld& cam_from_world, const Eigen::Vector2d& pixel) {
  const Eigen::Vector2d distorted((pixel.x() - k.cx) / k.fx, (pixel.y() - k.cy) / k.fy);
  auto xy = undistort_normalized(d, distorted);
  if (!xy) return tl::unexpected(xy.error());
  const Eigen::Vector3d in_camera = Eigen::Vector3d(xy->x(), xy->y(), 1.0).normalized();
  return Ray{cam_from_world.centre(), cam_from_world.rotation.transpose() * in_camera};
}

double column_angle(const Intrinsics& k, double u) {
  return std::atan((u - k.cx) / k.fx);
}

double column_of_angle(const Intrinsics& k, double omega_rad) {
  return k.cx + k.fx * std::tan(omega_rad);
}

PhiPoint to_phi_space(const Intrinsics& k, const Eigen::Vector2d& pixel) {
  const double omega = column_angle(k, pixel.x());
  return {omega, (pixel.y() - k.cy) * std::cos(omega)};
}

Eigen::Vector2d from_phi_space(const Intrinsics& k, const PhiPoint& p) {
  return {column_of_angle(k, p.omega), k.cy + p.s / std::cos(p.omega)};
}

SliceSize slice_size(const Intrinsics& ideal) {
  return {static_cast<int>(std::lround(kTwoPi * ideal.fy)), ideal.height};
}

double slice_column_azimuth(double column, int slice_width) {
  return kTwoPi * (column + 0.5) / slice_width;
}

double slice_column_of_azimuth(double azimuth_rad, int slice_width) {
  return azimuth_rad * slice_width / kTwoPi - 0.5;
}

double slice_ring_angle(double column, int slice_width, double omega_rad) {
  return wrap_two_pi(slice_column_azimuth(column, slice_width) - omega_rad);
}

int equirect_default_width(int slice_width) {
  return slice_width + (slice_width % 2);
}

double equirect_column_azimuth(double column, int width) {
  return kTwoPi * (column + 0.5) / width;
}

double equirect_row_elevation(double row, int width) {
  return kPi * (row + 0.5) / (width / 2) - kPi / 2;
}

double slice_row_of_elevation(const Intrinsics& ideal, double elevation_rad) {
  return ideal.cy + ideal.fy * std::tan(elevation_rad);
}

RowSpan equirect_content_rows(const Intrinsics& ideal, int slice_height, int width) {
  RowSpan span;
  const int rows = width / 2;
  for (int r = 0; r < rows; ++r) {
    const double k = slice_row_of_elevation(ideal, equirect_row_elevation(r, width));
    if (!(k >= -0.5 && k <= slice_height - 0.5)) continue;
    if (span.count == 0) span.first = r;
    span.count = r - span.first + 1;
  }
  return span;
}

double slice_source_row(const Intrinsics& ideal, double row, double omega_rad) {
  return ideal.cy + (row - ideal.cy) / std::cos(omega_rad);
}

double slice_row_of_source_row(const Intrinsics& ideal, double v, double omega_rad) {
  return ideal.cy + (v - ideal.cy) * std::cos(omega_rad);
}

Result<double> eye_angle(double ipd_m, double radius_m) {
  if (!(ipd_m > 0)) return fail("ipd", fmt::format("must be positive (got {} m)", ipd_m));
  if (!(radius_m > 0)) return fail("radius", fmt::format("must be positive (got {} m)", radius_m));
  if (!(ipd_m < 2 * radius_m))
    return fail("ipd", fmt::format("{:g} mm is not less than the ring diameter {:g} mm, so no "
                                   "ring camera column sees that viewing circle",
                                   ipd_m * 1000, 2 * radius_m * 1000));
  return std::asin(ipd_m / (2 * radius_m));
}

EyeColumns eye_columns(const Intrinsics& ideal, double eye_angle_rad) {
  return {column_of_angle(ideal, eye_angle_rad), column_of_angle(ideal, -eye_angle_rad)};
}

}  // namespace omnicap
