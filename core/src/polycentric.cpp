#include "omnicap/core/polycentric.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include <fmt/core.h>
#include <Eigen/Dense>

namespace omnicap {
namespace {

constexpr double kEps = std::numeric_limits<double>::epsilon();
// A ray direction counts as parallel to a column's plane when the cosine between them is this
// small: the rounding of the direction cosines is a few ulp, so beyond it the sign (and hence the
// side of the intersection) is not known.
constexpr double kParallel = 64 * kEps;
// Relative size of the rounding error of a sum of a few products of lengths and sines.
constexpr double kRounding = 16 * kEps;
constexpr double kPoseTolerance = 1e-12;
constexpr int kMaxWidth = 10'000'000;

bool finite(double a, double b, double c) {
  return std::isfinite(a) && std::isfinite(b) && std::isfinite(c);
}

tl::unexpected<Error> non_finite_input() {
  return fail("point", "pixel coordinates are not finite");
}

// The epipolar point of the closed forms of Sec. 2.2: y2 = numerator / denominator, the ray meets
// the column plane at lambda = lambda_numerator / (cos(beta_1) sin_diff) and Z_c2 = denominator /
// sin_diff, where sin_diff = sin(sigma_2 - sigma_1).
// rounding: the size of the denominator's rounding error.
EpipolarPoint leveled_form(double x2, double cos_beta1, double sin_diff, double lambda_numerator,
                           double numerator, double denominator, double rounding) {
  EpipolarPoint p;
  p.x2 = x2;
  const double lambda_denominator = cos_beta1 * sin_diff;
  if (std::abs(lambda_denominator) <= kParallel) {
    p.status = EpipolarStatus::parallel;
    return p;
  }
  p.source_distance = lambda_numerator / lambda_denominator;
  // Z_c2 = denominator / sin_diff; a denominator within rounding of 0 (the point is at the
  // destination's optical centre, or R = 0 makes it vanish) counts as 0.
  const double y2 = numerator / denominator;
  if (std::abs(denominator) > rounding && denominator * sin_diff > 0 && std::isfinite(y2)) {
    p.status = EpipolarStatus::defined;
    p.y2 = y2;
  } else {
    p.status = EpipolarStatus::behind_destination;
  }
  return p;
}

// beta_1 = atan(y1 / f1) as its cosine; tan(beta_1) = y1 / f1 directly.
double cos_beta(double y1, double f1) {
  return 1.0 / std::hypot(1.0, y1 / f1);
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// PolycentricPanorama

Result<PolycentricPanorama> PolycentricPanorama::make(double off_axis, double focal_px,
                                                      double principal_angle_rad, int width) {
  if (!std::isfinite(off_axis) || off_axis < 0)
    return fail("R", fmt::format("off-axis distance must be finite and >= 0, got {}", off_axis));
  if (!std::isfinite(focal_px) || focal_px <= 0)
    return fail("f", fmt::format("focal length must be finite and > 0, got {}", focal_px));
  if (!std::isfinite(principal_angle_rad)) return fail("omega", "principal angle is not finite");
  if (width < 1 || width > kMaxWidth)
    return fail("width", fmt::format("width must be in [1, {}], got {}", kMaxWidth, width));
  return PolycentricPanorama(off_axis, focal_px, wrap_two_pi(principal_angle_rad), width);
}

double PolycentricPanorama::angular_unit() const {
  return kTwoPi / width_;
}

double PolycentricPanorama::column_angle(double x) const {
  return kTwoPi * x / width_;
}

double PolycentricPanorama::column_of_angle(double alpha_rad) const {
  const double x = wrap_two_pi(alpha_rad) * width_ / kTwoPi;
  return x >= width_ ? 0.0 : x;
}

Eigen::Vector3d PolycentricPanorama::optical_centre(double alpha_rad) const {
  return off_axis_ * Eigen::Vector3d(std::sin(alpha_rad), 0, std::cos(alpha_rad));
}

Eigen::Vector3d PolycentricPanorama::optical_axis(double alpha_rad) const {
  const double d = alpha_rad + principal_angle_;
  return {std::sin(d), 0, std::cos(d)};
}

Result<Ray> PolycentricPanorama::ray(double x, double y) const {
  if (!std::isfinite(x) || !std::isfinite(y))
    return fail("pixel", "pixel coordinates are not finite");
  const double alpha = column_angle(x);
  const double d = alpha + principal_angle_;
  const double cb = cos_beta(y, focal_);
  const double sb = (y / focal_) * cb;
  return Ray{optical_centre(alpha), Eigen::Vector3d(std::sin(d) * cb, sb, std::cos(d) * cb)};
}

Result<std::vector<PolycentricPanorama::Pixel>> PolycentricPanorama::project(
    const Eigen::Vector3d& point) const {
  if (!point.allFinite()) return fail("point", "point is not finite");
  std::vector<Pixel> pixels;
  // With X = rho sin(theta), Z = rho cos(theta), Eq. 6 reads rho sin(theta - d) = -R sin(omega):
  // sin(d - theta) = R sin(omega) / rho, and then Z_c = rho cos(d - theta) - R cos(omega).
  const double rho = std::hypot(point.x(), point.z());
  if (rho == 0) return pixels;
  const double theta = std::atan2(point.x(), point.z());
  const double s = off_axis_ * std::sin(principal_angle_) / rho;
  if (std::abs(s) > 1) return pixels;
  const double root = std::asin(s);
  const double c = std::sqrt(std::max(0.0, 1 - s * s));
  for (const auto& [d_minus_theta, cos_term] : {std::pair{root, c}, std::pair{kPi - root, -c}}) {
    const double z_c = rho * cos_term - off_axis_ * std::cos(principal_angle_);
    if (!(z_c > 0)) continue;
    const double y = focal_ * point.y() / z_c;
    if (!std::isfinite(y)) continue;
    const double alpha = theta + d_minus_theta - principal_angle_;
    pixels.push_back({column_of_angle(alpha), y});
    if (c == 0) break;  // a double root: the same column twice
  }
  std::sort(pixels.begin(), pixels.end(), [](const Pixel& a, const Pixel& b) { return a.x < b.x; });
  return pixels;
}

// ---------------------------------------------------------------------------------------------
// PanoramicPair

std::string_view to_string(PairKind kind) {
  switch (kind) {
    case PairKind::general:
      return "general";
    case PairKind::leveled:
      return "leveled";
    case PairKind::co_axis:
      return "co-axis";
    case PairKind::concentric:
      return "concentric";
    case PairKind::symmetric:
      return "symmetric";
  }
  return "general";
}

std::string_view to_string(EpipolarStatus status) {
  switch (status) {
    case EpipolarStatus::defined:
      return "defined";
    case EpipolarStatus::behind_destination:
      return "behind destination";
    case EpipolarStatus::parallel:
      return "parallel";
  }
  return "parallel";
}

Result<PanoramicPair> PanoramicPair::make(const PolycentricPanorama& source,
                                          const PolycentricPanorama& destination,
                                          const RelativePose& relative) {
  const Eigen::Matrix3d& r = relative.rotation;
  const Eigen::Vector3d& t = relative.translation;
  if (!r.allFinite()) return fail("relative.R", "rotation has non-finite entries");
  const double orthonormality =
      (r.transpose() * r - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  if (orthonormality > 1e-6)
    return fail("relative.R",
                fmt::format("not a rotation (R^T R differs from I by {:.3g})", orthonormality));
  const double det = r.determinant();
  if (det < 0) return fail("relative.R", fmt::format("not a rotation (det = {:.2f})", det));
  if (!t.allFinite()) return fail("relative.t", "translation has non-finite entries");

  // Leveled: R is a rotation about Y, rows (cos phi, 0, -sin phi), (0, 1, 0), (sin phi, 0, cos
  // phi).
  const bool leveled = std::abs(r(1, 1) - 1) <= kPoseTolerance &&
                       std::abs(r(0, 1)) <= kPoseTolerance && std::abs(r(2, 1)) <= kPoseTolerance &&
                       std::abs(r(1, 0)) <= kPoseTolerance && std::abs(r(1, 2)) <= kPoseTolerance;
  if (!leveled) return PanoramicPair(source, destination, relative, PairKind::general, 0);
  const double phi = std::atan2(-r(0, 2), r(0, 0));
  const double length = std::max({source.off_axis(), destination.off_axis(), t.norm()});
  const double length_tolerance = kPoseTolerance * length;
  PairKind kind = PairKind::leveled;
  if (std::abs(t.x()) <= length_tolerance && std::abs(t.z()) <= length_tolerance) {
    kind = PairKind::co_axis;
    if (std::abs(t.y()) <= length_tolerance) {
      kind = PairKind::concentric;
      const bool same_camera =
          std::abs(source.off_axis() - destination.off_axis()) <= length_tolerance &&
          std::abs(source.focal() - destination.focal()) <= kPoseTolerance * source.focal() &&
          source.width() == destination.width();
      const bool mirrored =
          std::abs(wrap_pi(source.principal_angle() + destination.principal_angle())) <=
          kPoseTolerance;
      if (same_camera && mirrored && std::abs(phi) <= kPoseTolerance) kind = PairKind::symmetric;
    }
  }
  return PanoramicPair(source, destination, relative, kind, phi);
}

// ---------------------------------------------------------------------------------------------
// Epipolar curves

Result<EpipolarPoint> epipolar_point_general(const PanoramicPair& pair, double x1, double y1,
                                             double x2) {
  if (!finite(x1, y1, x2)) return non_finite_input();
  const PolycentricPanorama& p1 = pair.source();
  const PolycentricPanorama& p2 = pair.destination();
  const Eigen::Matrix3d& rot = pair.relative().rotation;
  const Eigen::Vector3d& t = pair.relative().translation;
  const Eigen::Vector3d r1 = rot.row(0).transpose();
  const Eigen::Vector3d r2 = rot.row(1).transpose();
  const Eigen::Vector3d r3 = rot.row(2).transpose();

  const double alpha1 = p1.column_angle(x1);
  const double alpha2 = p2.column_angle(x2);
  const double delta1 = alpha1 + p1.principal_angle();
  const double delta2 = alpha2 + p2.principal_angle();
  const double cb1 = cos_beta(y1, p1.focal());
  const double sb1 = (y1 / p1.focal()) * cb1;
  const double big_r1 = p1.off_axis();
  const double big_r2 = p2.off_axis();
  const double omega2 = p2.principal_angle();

  const Eigen::Vector3d a(big_r1 * std::sin(alpha1) - t.x(), -t.y(),
                          big_r1 * std::cos(alpha1) - t.z());
  const Eigen::Vector3d b(std::sin(delta1) * cb1, sb1, std::cos(delta1) * cb1);
  const double s2 = std::sin(delta2);
  const double c2 = std::cos(delta2);

  EpipolarPoint p;
  p.x2 = x2;
  // lambda = (R2 sin w2 + cos d2 r1.A - sin d2 r3.A) / (sin d2 r3.B - cos d2 r1.B)
  const double lambda_den = s2 * r3.dot(b) - c2 * r1.dot(b);
  const double lambda_num = big_r2 * std::sin(omega2) + c2 * r1.dot(a) - s2 * r3.dot(a);
  const double lambda = lambda_num / lambda_den;
  if (std::abs(lambda_den) <= kParallel || !std::isfinite(lambda)) {
    p.status = EpipolarStatus::parallel;
    return p;
  }
  p.source_distance = lambda;
  // V = A + lambda B, scaled by 1 / max(1, |lambda|) so that a near-parallel column gives the
  // vanishing point rather than overflowing; y2 is a ratio, and the scale keeps Z_c's sign.
  const double scale = 1.0 / std::max(1.0, std::abs(lambda));
  const Eigen::Vector3d v = scale * a + (scale * lambda) * b;
  const double z_c2 = s2 * r1.dot(v) + c2 * r3.dot(v) - scale * big_r2 * std::cos(omega2);
  const double y2 = p2.focal() * r2.dot(v) / z_c2;
  // Z_c2 within rounding of 0 (the point is at the destination's optical centre) counts as 0.
  const double rounding = kRounding * (v.norm() + scale * (big_r2 + a.norm()));
  if (z_c2 > rounding && std::isfinite(y2)) {
    p.status = EpipolarStatus::defined;
    p.y2 = y2;
  } else {
    p.status = EpipolarStatus::behind_destination;
  }
  return p;
}

Result<EpipolarPoint> epipolar_point_leveled(const PolycentricPanorama& source,
                                             const PolycentricPanorama& destination, double phi,
                                             const Eigen::Vector3d& t, double x1, double y1,
                                             double x2) {
  if (!finite(x1, y1, x2) || !std::isfinite(phi) || !t.allFinite()) return non_finite_input();
  const double alpha1 = source.column_angle(x1);
  const double alpha2 = destination.column_angle(x2);
  const double w1 = source.principal_angle();
  const double w2 = destination.principal_angle();
  const double r1 = source.off_axis();
  const double r2 = destination.off_axis();
  const double f1 = source.focal();
  const double f2 = destination.focal();
  const double sigma1 = alpha1 + w1;
  const double sigma2 = alpha2 + w2 + phi;
  const double sin_diff = std::sin(sigma2 - sigma1);
  // Cor. 2.1: the bracket of the numerator is lambda's numerator (R2 sin w2 + R1 sin(a1 - s2)
  // - tx cos s2 + tz sin s2, the proof's V).
  const double lambda_num = r2 * std::sin(w2) - r1 * std::sin(sigma2 - alpha1) -
                            t.x() * std::cos(sigma2) + t.z() * std::sin(sigma2);
  const double numerator = y1 * (f2 / f1) * lambda_num - t.y() * f2 * sin_diff;
  const double denominator = r2 * std::sin(sigma1 - alpha2 - phi) - r1 * std::sin(w1) -
                             t.x() * std::cos(sigma1) + t.z() * std::sin(sigma1);
  return leveled_form(x2, cos_beta(y1, f1), sin_diff, lambda_num, numerator, denominator,
                      kRounding * (r1 + r2 + std::abs(t.x()) + std::abs(t.z())));
}

Result<EpipolarPoint> epipolar_point_co_axis(const PolycentricPanorama& source,
                                             const PolycentricPanorama& destination, double phi,
                                             double t_y, double x1, double y1, double x2) {
  if (!finite(x1, y1, x2) || !std::isfinite(phi) || !std::isfinite(t_y)) return non_finite_input();
  const double alpha1 = source.column_angle(x1);
  const double alpha2 = destination.column_angle(x2);
  const double w1 = source.principal_angle();
  const double w2 = destination.principal_angle();
  const double r1 = source.off_axis();
  const double r2 = destination.off_axis();
  const double f2 = destination.focal();
  const double sigma1 = alpha1 + w1;
  const double sigma2 = alpha2 + w2 + phi;
  const double sin_diff = std::sin(sigma2 - sigma1);
  // Cor. 2.2.
  const double lambda_num = r2 * std::sin(w2) - r1 * std::sin(sigma2 - alpha1);
  const double numerator = y1 * (f2 / source.focal()) * lambda_num - t_y * f2 * sin_diff;
  const double denominator = r2 * std::sin(sigma1 - alpha2 - phi) - r1 * std::sin(w1);
  return leveled_form(x2, cos_beta(y1, source.focal()), sin_diff, lambda_num, numerator,
                      denominator, kRounding * (r1 + r2));
}

Result<EpipolarPoint> epipolar_point_concentric(const PolycentricPanorama& source,
                                                const PolycentricPanorama& destination, double phi,
                                                double x1, double y1, double x2) {
  if (!finite(x1, y1, x2) || !std::isfinite(phi)) return non_finite_input();
  const double alpha1 = source.column_angle(x1);
  const double alpha2 = destination.column_angle(x2);
  const double w1 = source.principal_angle();
  const double w2 = destination.principal_angle();
  const double r1 = source.off_axis();
  const double r2 = destination.off_axis();
  const double sigma1 = alpha1 + w1;
  const double sigma2 = alpha2 + w2 + phi;
  // Eq. 10.
  const double lambda_num = r2 * std::sin(w2) - r1 * std::sin(sigma2 - alpha1);
  const double numerator = y1 * (destination.focal() / source.focal()) * lambda_num;
  const double denominator = r2 * std::sin(sigma1 - alpha2 - phi) - r1 * std::sin(w1);
  return leveled_form(x2, cos_beta(y1, source.focal()), std::sin(sigma2 - sigma1), lambda_num,
                      numerator, denominator, kRounding * (r1 + r2));
}

Result<EpipolarPoint> epipolar_point_symmetric(const PolycentricPanorama& source, double x1,
                                               double y1, double x2) {
  if (!finite(x1, y1, x2)) return non_finite_input();
  // Cor. 2.3: with R1 = R2 = R, omega_2 = -omega_1 and phi = 0, Eq. 10's numerator bracket and
  // denominator are both -R (sin w + sin(a2 - a1 - w)), so y2 = y1 and Z_c2 = Z_c1 = lambda cos b1.
  const double alpha1 = source.column_angle(x1);
  const double alpha2 = source.column_angle(x2);
  const double w = source.principal_angle();
  const double r = source.off_axis();
  const double common = -r * (std::sin(w) + std::sin(alpha2 - alpha1 - w));
  EpipolarPoint p =
      leveled_form(x2, cos_beta(y1, source.focal()), std::sin(alpha2 - alpha1 - 2 * w), common,
                   y1 * common, common, kRounding * 2 * r);
  if (p.y2) p.y2 = y1;
  return p;
}

Result<EpipolarPoint> epipolar_point(const PanoramicPair& pair, double x1, double y1, double x2) {
  const Eigen::Vector3d& t = pair.relative().translation;
  switch (pair.kind()) {
    case PairKind::general:
      return epipolar_point_general(pair, x1, y1, x2);
    case PairKind::leveled:
      return epipolar_point_leveled(pair.source(), pair.destination(), pair.phi(), t, x1, y1, x2);
    case PairKind::co_axis:
      return epipolar_point_co_axis(pair.source(), pair.destination(), pair.phi(), t.y(), x1, y1,
                                    x2);
    case PairKind::concentric:
      return epipolar_point_concentric(pair.source(), pair.destination(), pair.phi(), x1, y1, x2);
    case PairKind::symmetric:
      return epipolar_point_symmetric(pair.source(), x1, y1, x2);
  }
  return epipolar_point_general(pair, x1, y1, x2);
}

Result<std::vector<EpipolarPoint>> epipolar_curve(const PanoramicPair& pair, double x1, double y1) {
  if (!std::isfinite(x1) || !std::isfinite(y1)) return non_finite_input();
  std::vector<EpipolarPoint> curve;
  const int width = pair.destination().width();
  curve.reserve(static_cast<std::size_t>(width));
  for (int x2 = 0; x2 < width; ++x2) {
    auto p = epipolar_point(pair, x1, y1, x2);
    if (!p) return tl::unexpected(p.error());
    curve.push_back(*p);
  }
  return curve;
}

}  // namespace omnicap
