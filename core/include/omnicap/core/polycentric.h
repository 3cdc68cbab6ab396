#pragma once
// Huang, Wei, Klette, "Rotating Line Cameras: Epipolar Geometry and Spatial Sampling"
// (shared/papers/001_0fb1bb05f982fd76.txt), Sec. 2: the polycentric panorama E(R, f, omega, gamma)
// of a rotating line camera, and the epipolar curve of a panorama pair: the general curve
// (Theorem 2.1) and its leveled (Cor. 2.1), co-axis (Cor. 2.2), concentric (Eq. 10) and symmetric
// (Cor. 2.3) special cases as fast paths that agree with the general one.
//
// Everything here is in Huang's own frame, not the ring frame of shared/spec/geometry.md: the
// camera frame of a panorama has its origin O on the rotation axis, the axis is Y, column x has
// rotation angle alpha = 2 pi x / W, its optical centre is C = R (sin alpha, 0, cos alpha) and its
// optical axis is (sin(alpha + omega), 0, cos(alpha + omega)): the principal angle omega turns the
// axis away from the outward normal, in the sense in which alpha grows. Image row y (in pixels,
// from the principal row, growing with Y) of column x sees the direction f * axis + y * (0, 1, 0).
// f is in pixels (Huang's pixel size mu = 1); R and every translation share one length unit.
//
// Pure functions: every function may be called from any thread.

#include <optional>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "omnicap/core/error.h"
#include "omnicap/core/ring_camera.h"

namespace omnicap {

/// A polycentric panorama E(R, f, omega, gamma) with gamma = 2 pi / W (Huang Sec. 2.1): a line
/// camera of effective focal length f (pixels) on a circle of radius R about the Y axis, its
/// optical axis at the principal angle omega to the circle's outward normal, W columns in 360
/// degrees. Built only through make(), so every instance holds valid parameters.
class PolycentricPanorama {
 public:
  /// Fails (naming the parameter) for R negative or not finite, f not positive and finite, omega
  /// not finite, or a width outside [1, 10^7]. omega is kept wrapped into [0, 2 pi).
  [[nodiscard]] static Result<PolycentricPanorama> make(double off_axis, double focal_px,
                                                        double principal_angle_rad, int width);

  [[nodiscard]] double off_axis() const { return off_axis_; }                // R
  [[nodiscard]] double focal() const { return focal_; }                      // f, pixels
  [[nodiscard]] double principal_angle() const { return principal_angle_; }  // omega in [0, 2 pi)
  [[nodiscard]] int width() const { return width_; }                         // W
  /// gamma = 2 pi / W, radians.
  [[nodiscard]] double angular_unit() const;

  /// The rotation angle of column x (fractional and out-of-range columns allowed): 2 pi x / W.
  [[nodiscard]] double column_angle(double x) const;
  /// The column of rotation angle alpha, wrapped into [0, W).
  [[nodiscard]] double column_of_angle(double alpha_rad) const;

  /// Optical centre of the column at rotation angle alpha: R (sin alpha, 0, cos alpha).
  [[nodiscard]] Eigen::Vector3d optical_centre(double alpha_rad) const;
  /// Unit optical axis of that column: (sin(alpha + omega), 0, cos(alpha + omega)).
  [[nodiscard]] Eigen::Vector3d optical_axis(double alpha_rad) const;

  /// The projection ray of pixel (x, y) in this panorama's camera frame: from the optical centre
  /// of column x along the unit direction (sin d cos b, sin b, cos d cos b), d = alpha + omega,
  /// b = atan(y / f) (Huang Eq. 1-4). Fails for a non-finite pixel.
  [[nodiscard]] Result<Ray> ray(double x, double y) const;

  /// A pixel of this panorama: column x in [0, W), row y from the principal row.
  struct Pixel {
    double x = 0;
    double y = 0;
  };

  /// Every pixel at which the panorama sees a point given in its camera frame: the columns whose
  /// plane -cos(d) X + sin(d) Z = R sin(omega) holds the point (Huang Eq. 6) with the point in
  /// front of the column (Z_c > 0), in increasing x. None for a point inside the cylinder of
  /// radius R |sin omega| that no ray enters, nor, when the camera looks outward (cos omega >= 0),
  /// inside the base circle; two for a point between those cylinders when it looks inward
  /// (cos omega < 0); one elsewhere. A point on the rotation axis is not reported (every column or
  /// none holds it). Fails for a non-finite point.
  [[nodiscard]] Result<std::vector<Pixel>> project(const Eigen::Vector3d& point) const;

 private:
  PolycentricPanorama(double r, double f, double omega, int width)
      : off_axis_(r), focal_(f), principal_angle_(omega), width_(width) {}
  double off_axis_;
  double focal_;
  double principal_angle_;
  int width_;
};

/// Where the destination panorama's camera frame is relative to the source's (Theorem 2.1's
/// R_o1o2 and T_o1o2): a point P1 in the source frame is rotation * (P1 - translation) in the
/// destination frame; translation is the destination's origin O2 in source coordinates.
struct RelativePose {
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();
};

/// The special poses of Huang Sec. 2.2, most specific last. leveled: both rotation axes are
/// parallel (rotation about Y only, by phi: rows (cos phi, 0, -sin phi), (0, 1, 0),
/// (sin phi, 0, cos phi)); co_axis: the axes coincide (t_x = t_z = 0); concentric: the origins
/// coincide too (t = 0); symmetric: concentric, phi = 0, equal R, f and W, and omega_2 = 2 pi -
/// omega_1.
enum class PairKind { general, leveled, co_axis, concentric, symmetric };

/// "general", "leveled", "co-axis", "concentric", "symmetric".
[[nodiscard]] std::string_view to_string(PairKind kind);

/// A source and a destination panorama and their relative pose, with the pose's kind. Built only
/// through make().
class PanoramicPair {
 public:
  /// Fails with where = "relative.R" or "relative.t" when the rotation is not finite, not
  /// orthonormal to 1e-6 or has det -1, or the translation is not finite. The kind is found with
  /// a tolerance of 1e-12 (on rotation entries, on phi, and relative to the largest of R_1, R_2,
  /// |t| for lengths), so that a pose written with 17 digits is still recognised.
  [[nodiscard]] static Result<PanoramicPair> make(const PolycentricPanorama& source,
                                                  const PolycentricPanorama& destination,
                                                  const RelativePose& relative);

  [[nodiscard]] const PolycentricPanorama& source() const { return source_; }
  [[nodiscard]] const PolycentricPanorama& destination() const { return destination_; }
  [[nodiscard]] const RelativePose& relative() const { return relative_; }
  [[nodiscard]] PairKind kind() const { return kind_; }
  /// The rotation about Y of a leveled (or more special) pair, in (-pi, pi]; 0 for a general one.
  [[nodiscard]] double phi() const { return phi_; }

 private:
  PanoramicPair(const PolycentricPanorama& s, const PolycentricPanorama& d, const RelativePose& r,
                PairKind kind, double phi)
      : source_(s), destination_(d), relative_(r), kind_(kind), phi_(phi) {}
  PolycentricPanorama source_;
  PolycentricPanorama destination_;
  RelativePose relative_;
  PairKind kind_;
  double phi_;
};

/// Why an epipolar curve has no point in a destination column.
enum class EpipolarStatus {
  defined,             // the curve passes through this column at row y2
  behind_destination,  // the ray meets the column's plane at or behind the destination's line
                       // camera (Theorem 2.1's denominator Z_c <= 0), or so close to its focal
                       // plane that y2 overflows
  parallel,            // the ray is parallel to the column's plane (to within 64 ulp of the
                       // direction cosines), or lies in it: no single intersection
};

/// "defined", "behind destination", "parallel".
[[nodiscard]] std::string_view to_string(EpipolarStatus status);

/// The epipolar curve at one destination column x2.
struct EpipolarPoint {
  double x2 = 0;
  EpipolarStatus status = EpipolarStatus::parallel;
  /// Row of the curve in pixels from the principal row; set exactly when status is defined.
  std::optional<double> y2;
  /// Signed distance along the source ray (lambda of Theorem 2.1's proof, the ray direction being
  /// a unit vector) from the source optical centre to the 3D point the column sees; negative: the
  /// point is behind the source camera, so it cannot be the source pixel's scene point although
  /// Theorem 2.1 counts it. Set unless status is parallel.
  std::optional<double> source_distance;
};

/// Theorem 2.1: the epipolar curve of source pixel (x1, y1) at destination column x2 (fractional
/// allowed), for any pair. Near-parallel columns are evaluated in a scaled form, so y2 tends to the
/// ray's vanishing point instead of overflowing. Fails for a non-finite x1, y1 or x2.
[[nodiscard]] Result<EpipolarPoint> epipolar_point_general(const PanoramicPair& pair, double x1,
                                                           double y1, double x2);

/// Corollary 2.1 (leveled pair: rotation about Y by phi, any translation t), with the validity of
/// Theorem 2.1 (Z_c = denominator / sin(sigma_2 - sigma_1) > 0). Fails for non-finite input.
[[nodiscard]] Result<EpipolarPoint> epipolar_point_leveled(const PolycentricPanorama& source,
                                                           const PolycentricPanorama& destination,
                                                           double phi, const Eigen::Vector3d& t,
                                                           double x1, double y1, double x2);

/// Corollary 2.2 (co-axis pair: leveled with t_x = t_z = 0). Fails for non-finite input.
[[nodiscard]] Result<EpipolarPoint> epipolar_point_co_axis(const PolycentricPanorama& source,
                                                           const PolycentricPanorama& destination,
                                                           double phi, double t_y, double x1,
                                                           double y1, double x2);

/// Eq. 10 (concentric pair: co-axis with t_y = 0). Fails for non-finite input.
[[nodiscard]] Result<EpipolarPoint> epipolar_point_concentric(
    const PolycentricPanorama& source, const PolycentricPanorama& destination, double phi,
    double x1, double y1, double x2);

/// Corollary 2.3 (symmetric pair): y2 = y1 wherever defined; the destination is the source with
/// omega_2 = 2 pi - omega_1. Where defined, the point is as far from both line cameras (Z_c2 =
/// Z_c1), so the curve is defined exactly where the point is in front of the source camera.
/// Fails for non-finite input.
[[nodiscard]] Result<EpipolarPoint> epipolar_point_symmetric(const PolycentricPanorama& source,
                                                             double x1, double y1, double x2);

/// The fastest formula that holds for pair.kind() (one of the above).
[[nodiscard]] Result<EpipolarPoint> epipolar_point(const PanoramicPair& pair, double x1, double y1,
                                                   double x2);

/// The curve at every integer destination column x2 in [0, W_2), in order, defined or not.
[[nodiscard]] Result<std::vector<EpipolarPoint>> epipolar_curve(const PanoramicPair& pair,
                                                                double x1, double y1);

}  // namespace omnicap
