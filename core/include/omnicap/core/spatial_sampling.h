#pragma once
// Huang, Wei, Klette, "Rotating Line Cameras: Epipolar Geometry and Spatial Sampling"
// (shared/papers/001_0fb1bb05f982fd76.txt), Sec. 3: how a symmetric panorama pair samples 3D space.
// The right panorama is E(R, f, omega, gamma), the left one E(R, f, 2 pi - omega, gamma), with
// omega in [0, pi] and gamma = 2 pi / W (the frame and conventions of polycentric.h). A spatial
// sample is where a ray of the right panorama meets a ray of the left one; samples lie on depth
// layers k = 1 .. k_max (cylinders about the axis): sample (i, j, k) is where the right ray of
// column c and the left ray of column c + k meet, for image row j of both.
//
// Lengths come back in the unit of R. Pure functions: every function may be called from any thread.

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include "omnicap/core/error.h"

namespace omnicap {

/// Outward: 0 <= omega <= pi/2, no ray enters the base cylinder (Sec. 3.1.1). Inward:
/// pi/2 < omega <= pi, every ray crosses it (Sec. 3.1.2).
enum class SamplingCase { outward, inward };

/// "outward" or "inward".
[[nodiscard]] std::string_view to_string(SamplingCase c);

/// The vertical scale of the line sensor: focal length f and pixel size mu, in one unit (only
/// mu / f matters). Needed for the vertical sample distance H_k only.
struct SensorScale {
  double focal = 0;
  double pixel = 0;
};

/// One depth layer k of a symmetric pair, with the sample distances of Sec. 3.3.
struct DepthLayer {
  int k = 0;
  /// False for k outside 1 .. k_max, for a layer at infinite depth (the two rays are parallel:
  /// k = 2 omega / gamma exactly), for the inward layer whose two rays are collinear (both touch
  /// the inner cylinder at the same point: k = 2 omega / gamma - W / 2 exactly, so they share a
  /// segment rather than meet at a point), and for R = 0; then reason says why and no number is
  /// set.
  bool valid = false;
  std::string reason;
  double depth = 0;         // D_k = R sin w / sin(w - k gamma / 2) (Eq. 3): distance from O
  double ray_distance = 0;  // S_k = R sin(k gamma / 2) / sin(w - k gamma / 2): from the optical
                            // centre along the (horizontal) ray to the sample
  double horizontal =
      0;  // G_k = 2 R sin w sin(gamma / 2) / sin(w - k gamma / 2) = 2 D_k sin(gamma/2)
  std::optional<double> vertical;  // H_k = mu S_k / f; set with a sensor scale
  /// U_k = |D_{k+2} - D_k|, the distance to the depth-adjacent sample (i, j, k + 2); unset when
  /// layer k + 2 is past k_max or at infinite depth. Huang's formula is the signed D_{k+2} - D_k;
  /// it is negative where an inward pair's layers still approach O (w - k gamma / 2 > pi / 2).
  std::optional<double> depth_step;
};

/// A symmetric panorama pair of W x H pixels, built only through make().
class SymmetricPair {
 public:
  /// Fails (naming the parameter) for width or height outside [1, 10^6], R negative or not
  /// finite, omega outside [0, pi] (a few ulp beyond are clamped, so that 180 degrees converted
  /// to radians passes), or a sensor scale whose f or mu is not positive and finite.
  [[nodiscard]] static Result<SymmetricPair> make(int width, int height, double off_axis,
                                                  double omega_rad,
                                                  std::optional<SensorScale> scale = std::nullopt);

  [[nodiscard]] int width() const { return width_; }
  [[nodiscard]] int height() const { return height_; }
  [[nodiscard]] double off_axis() const { return off_axis_; }
  [[nodiscard]] double omega() const { return omega_; }
  [[nodiscard]] const std::optional<SensorScale>& scale() const { return scale_; }

  /// gamma = 2 pi / W, radians.
  [[nodiscard]] double angular_unit() const;
  [[nodiscard]] SamplingCase sampling_case() const;

  /// k_max = floor(2 (omega mod pi) / gamma) = floor((omega mod pi) W / pi) (Sec. 3.2.2, Eq. 1):
  /// the number of depth layers. A quotient within 16 ulp of a multiple of 1/2 counts as that
  /// multiple, so that 45 degrees at W = 5000 gives exactly 1250. 0 for omega = 0 or pi
  /// (Prop. 3.1).
  [[nodiscard]] int k_max() const;

  /// Theorem 3.1: the spatial sampling resolution W * H * k_max, counting every layer 1 .. k_max.
  [[nodiscard]] std::int64_t resolution() const;

  /// The samples where two rays meet at a single finite point: W * H per valid layer. Less than
  /// resolution() by W * H when 2 omega / gamma is an integer (layer k_max is at infinity, where
  /// its rays are parallel), by W * H more when 2 omega / gamma - W / 2 is an integer (an inward
  /// layer of collinear rays), and 0 for R = 0 (every ray passes through the single centre).
  [[nodiscard]] std::int64_t finite_resolution() const;

  /// Why the pair samples nothing at a finite point, or nullopt when it does.
  [[nodiscard]] std::optional<std::string> no_samples_reason() const;

  /// The radius of the cylinder about the axis that holds no sample: R sin(pi - omega), the
  /// inner surface tangent to every ray, in the inward case (Sec. 3.1.2); R, the base cylinder, in
  /// the outward case (rays start on it and point away from it). nullopt when the pair has no
  /// sample at a finite point (no_samples_reason()).
  [[nodiscard]] std::optional<double> sample_free_radius() const;

  /// Depth layer k with D_k, S_k, G_k, H_k and U_k, or valid = false with the reason.
  [[nodiscard]] DepthLayer layer(int k) const;

  /// The sample distances as functions of depth D (Sec. 3.3), for samples past the point where
  /// their rays touch the inner surface (w - k gamma / 2 <= pi / 2: every sample of an outward
  /// pair): G(D) = 2 D sin(gamma / 2); H(D) = (mu / f)(sqrt(D^2 - R^2 sin^2 w) - R cos w), unset
  /// without a sensor scale; U(D) = D R sin w / (R sin w cos gamma - sin gamma sqrt(D^2 - R^2 sin^2
  /// w)) - D, unset where that denominator is not positive (no layer k + 2 beyond). All unset for
  /// D < R sin w or D not finite.
  struct DistancesAtDepth {
    std::optional<double> horizontal;
    std::optional<double> vertical;
    std::optional<double> depth_step;
  };
  [[nodiscard]] DistancesAtDepth distances_at_depth(double depth) const;

 private:
  SymmetricPair(int width, int height, double r, double omega, std::optional<SensorScale> scale);
  // sin(w - k gamma / 2), computed as sin((q - k) gamma / 2) with q = 2 w / gamma snapped to an
  // integer when within rounding of one, so the layer of parallel rays gives exactly 0.
  [[nodiscard]] double sin_parallax(int k) const;
  int width_;
  int height_;
  double off_axis_;
  double omega_;
  std::optional<SensorScale> scale_;
  double layer_quotient_;  // q = 2 (omega mod pi) / gamma, snapped
  bool quotient_is_integer_;
  int collinear_layer_;  // the layer whose two rays are collinear, or 0
};

}  // namespace omnicap
