#pragma once
// Schroers et al. Sec. 5: where a world point lands in a panorama slice (Eq. 13-16, Appendix A),
// the stereo parallax it gets (Fig. 5), and the error of interpolating views in phi space rather
// than along the point's true trajectory (Sec. 5.4, Fig. 7). Conventions: shared/spec/geometry.md.
// Pure functions, any thread.

#include <array>
#include <optional>
#include <string>

#include <Eigen/Core>

#include "omnicap/core/camera_types.h"
#include "omnicap/core/error.h"

namespace omnicap {

/// The coefficients of A sin(alpha) + B cos(alpha) = C, whose roots are the ring angles at which
/// the ideal camera's column u sees world point X (Eq. 14-15, derived anew for our conventions:
/// A = fx X - (u - cx) Z, B = fx Z + (u - cx) X, C = +r (u - cx). The paper prints C with a minus
/// sign; with its own Eq. 2 and 3 the sign is plus, which the brute-force tests confirm).
struct RingAngleEquation {
  double a = 0, b = 0, c = 0;
};
[[nodiscard]] RingAngleEquation ring_angle_equation(const Intrinsics& ideal, double radius_m,
                                                    double u, const Eigen::Vector3d& world);

/// The roots of A sin(alpha) + B cos(alpha) = C in [0, 2 pi) (Eq. 16 with the two-argument
/// arctangent): alpha_1 = asin(C / D) - atan2(B, A), alpha_2 = pi - asin(C / D) - atan2(B, A),
/// D = sqrt(A^2 + B^2). count is 0 when |C| > D (no root) or A = B = 0 (every angle or none:
/// the point is on the ring axis), 1 when |C| = D (a double root), else 2.
struct RingAngleRoots {
  int count = 0;
  std::array<double, 2> alpha{0, 0};
};
[[nodiscard]] RingAngleRoots solve_ring_angles(const RingAngleEquation& e);

/// Where world point X lands in the slice of the ideal camera's column with angle omega:
/// fractional slice column and row (geometry.md: column of azimuth alpha + omega, row from the
/// cylindrical height), the ring angle that sees it, and the source image pixel. Rows outside
/// [0, H) are still reported; the caller decides what is in frame.
struct SlicePoint {
  double column = 0;
  double row = 0;
  double ring_angle = 0;
  Eigen::Vector2d source_pixel = Eigen::Vector2d::Zero();
};

/// Why a point has no place in a slice.
enum class SliceMiss {
  inside_viewing_circle,  // horizontal distance <= r |sin omega|: no ray of the slice passes it
  behind_cameras,         // the rays through it leave the ring away from it (inside the ring)
  on_axis,                // on the ring's vertical axis: every column ray passes it, or none
  not_finite,
};
[[nodiscard]] std::string_view describe(SliceMiss miss);

struct SliceProjection {
  std::optional<SlicePoint> point;
  SliceMiss miss = SliceMiss::not_finite;  // meaningful only without a point
};

/// Schroers Eq. 13-16: solve for the ring angle, keep the root with X in front of the camera,
/// then project. |omega| must be below pi/2.
[[nodiscard]] SliceProjection project_to_slice(const Intrinsics& ideal, double radius_m,
                                               double omega_rad, const Eigen::Vector3d& world);

/// Horizontal stereo parallax of a point at horizontal distance d from the centre for eye angle
/// w (geometry.md "Panorama slices"): (N / pi) asin(r sin(w) / d) pixels on an N-wide panorama.
/// nullopt when d <= r sin(w) (inside the viewing circle) or the input is not finite.
[[nodiscard]] std::optional<double> horizontal_parallax_px(double depth_m, double radius_m,
                                                           double eye_angle_rad, int pano_width);

/// The interpolation error of Sec. 5.4: between adjacent ideal cameras i and j (ring angles 0 and
/// 2 pi / n), a point at distance d from the centre and elevation e (the angle above or below the
/// ring plane, seen from the centre) moves along its true trajectory x(alpha) = P(alpha) X; the
/// pipeline instead interpolates linearly in phi space between its images x_i and x_j (Eq. 6-9
/// with d -> infinity). The error is |x_phi(alpha) - x(alpha)| in source pixels.
struct InterpolationErrorQuery {
  int cameras = 0;
  double radius_m = 0;
  Intrinsics ideal;
  double depth_m = 0;        // distance from the centre O (3D)
  double elevation_rad = 0;  // positive is below the ring plane (Y down)
  int alpha_steps = 64;      // samples of alpha in [alpha_i, alpha_j]
  int azimuth_steps = 64;    // samples of the point's azimuth over where both cameras see it
};

struct InterpolationError {
  double max_px = 0;             // worst over alpha and over every azimuth both cameras see
  double at_bisector_px = 0;     // worst over alpha for the point midway between the cameras
  double worst_azimuth_rad = 0;  // the point's azimuth of max_px (camera i looks along 0)
  int azimuths_seen = 0;         // how many sampled azimuths both cameras saw
};

/// Fails, with the reason, when no sampled position at that depth and elevation is seen by both
/// cameras (the point is closer than the minimum visible depth, or too high), or for bad input.
[[nodiscard]] Result<InterpolationError> interpolation_error(const InterpolationErrorQuery& q);

}  // namespace omnicap
