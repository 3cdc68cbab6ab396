#pragma once
// The ring camera model of shared/spec/geometry.md (Schroers et al. Sec. 4.1, Eq. 1-3, 8-9):
// ideal poses, projection and back-projection through the lens models of camera_types.h
// (OpenCV's k1 k2 p1 p2 k3 and its fisheye model; the formulas are in lens.h), azimuth, the
// cylindrical phi space, the slice column/row mapping and the eye angle. Pure functions, callable
// from any thread.

#include <optional>

#include <Eigen/Core>

#include "omnicap/core/camera_types.h"
#include "omnicap/core/error.h"

namespace omnicap {

inline constexpr double kPi = 3.14159265358979323846;
inline constexpr double kTwoPi = 2.0 * kPi;

[[nodiscard]] constexpr double deg_to_rad(double deg) {
  return deg * (kPi / 180.0);
}
[[nodiscard]] constexpr double rad_to_deg(double rad) {
  return rad * (180.0 / kPi);
}

/// Wraps an angle into [0, 2 pi). Exactly 2 pi (which fmod can produce after rounding) maps to 0.
[[nodiscard]] double wrap_two_pi(double angle_rad);

/// Wraps an angle into [-pi, pi).
[[nodiscard]] double wrap_pi(double angle_rad);

// ---------------------------------------------------------------------------------------------
// Poses (Eq. 2)

/// The ideal pose of the ring camera at ring angle alpha on a ring of radius r:
/// R = [[-sin a, 0, -cos a], [0, 1, 0], [cos a, 0, -sin a]], t = (0, 0, -r).
[[nodiscard]] CamFromWorld ideal_cam_from_world(double alpha_rad, double radius_m);

/// The unit direction the ideal camera at ring angle alpha looks along: (cos a, 0, -sin a).
[[nodiscard]] Eigen::Vector3d ring_outward(double alpha_rad);

/// Azimuth of a world direction: theta(d) = atan2(-d_z, d_x) in [0, 2 pi). The direction's Y
/// component is ignored; a vertical direction (d_x = d_z = 0) has azimuth 0.
[[nodiscard]] double azimuth(const Eigen::Vector3d& direction);

// ---------------------------------------------------------------------------------------------
// Projection (Eq. 1 and 3) through the camera's lens model (pinhole or fisheye)

/// Applies the lens model to normalised image coordinates (x/z, y/z) (apply_lens of lens.h).
[[nodiscard]] Eigen::Vector2d distort_normalized(const Distortion& d, const Eigen::Vector2d& xy);

/// Inverts distort_normalized by Newton's method. Fails when the model cannot be inverted at
/// this point: it folds over (pinhole: or the iteration does not converge to 1e-12), or, for the
/// fisheye model, the ray would be at or beyond 90 degrees from the optical axis, which
/// normalised coordinates cannot hold. The fisheye inverse solves theta_d(theta) = |distorted|
/// for theta on the branch connected to the centre (bracketed Newton), so it never returns a
/// point past a fold; the centre maps to itself.
[[nodiscard]] Result<Eigen::Vector2d> undistort_normalized(const Distortion& d,
                                                           const Eigen::Vector2d& distorted);

/// Pixel of a point given in camera coordinates, or nullopt when it is not in front of the camera
/// (z <= 0). Pixels outside the image are still returned.
[[nodiscard]] std::optional<Eigen::Vector2d> project_camera_point(const Intrinsics& k,
                                                                  const Distortion& d,
                                                                  const Eigen::Vector3d& x_cam);

/// Pixel of a world point seen by a camera with pose cam_from_world; nullopt behind the camera.
[[nodiscard]] std::optional<Eigen::Vector2d> project_world_point(const Intrinsics& k,
                                                                 const Distortion& d,
                                                                 const CamFromWorld& cam_from_world,
                                                                 const Eigen::Vector3d& world);

/// A ray in world coordinates: origin + lambda * direction, lambda >= 0, |direction| = 1.
struct Ray {
  Eigen::Vector3d origin;
  Eigen::Vector3d direction;
};

/// The camera `k` at working scale `scale` (0 < scale <= 1), as shared/spec/interfaces.md
/// defines it for `omnicap render --scale`: fx*S, fy*S, (cx + 0.5)*S - 0.5, (cy + 0.5)*S - 0.5,
/// width*S and height*S rounded (at least 1). Pure; any thread.
[[nodiscard]] Intrinsics scaled_intrinsics(const Intrinsics& k, double scale);

/// Whether the lens model maps normalised point `xy` one to one near it: pinhole, the radial
/// factor 1 + k1 r^2 + k2 r^4 + k3 r^6 and its radial derivative (r times it, d/dr) are
/// positive; fisheye, theta_d(theta) at theta = atan(|xy|) is not negative and still rising. Past
/// the first fold the polynomial sends farther rays back towards the centre, where they would
/// sample the wrong pixels. Pure; any thread.
[[nodiscard]] bool distortion_is_monotonic_at(const Distortion& d, const Eigen::Vector2d& xy);

/// The world ray through pixel (u, v). Fails where the distortion cannot be inverted.
[[nodiscard]] Result<Ray> back_project(const Intrinsics& k, const Distortion& d,
                                       const CamFromWorld& cam_from_world,
                                       const Eigen::Vector2d& pixel);

// ---------------------------------------------------------------------------------------------
// The cylindrical phi space (Eq. 8-9), for an ideal (undistorted) camera

/// omega(u) = atan((u - cx) / fx): the horizontal angle of column u from the optical axis.
[[nodiscard]] double column_angle(const Intrinsics& k, double u);

/// The inverse of column_angle: u = cx + fx tan(omega). |omega| must be below pi/2.
[[nodiscard]] double column_of_angle(const Intrinsics& k, double omega_rad);

/// A point of phi space: the column's angle omega and the cylindrical height s.
struct PhiPoint {
  double omega = 0;
  double s = 0;
};

/// (u, v) -> (omega(u), s = (v - cy) cos(omega(u))).
[[nodiscard]] PhiPoint to_phi_space(const Intrinsics& k, const Eigen::Vector2d& pixel);

/// (omega, s) -> (u = cx + fx tan(omega), v = cy + s / cos(omega)).
[[nodiscard]] Eigen::Vector2d from_phi_space(const Intrinsics& k, const PhiPoint& p);

// ---------------------------------------------------------------------------------------------
// Panorama slices (geometry.md "Panorama slices")

/// Width and height of a slice panorama made from the ideal camera k: N = round(2 pi fy)
/// (square pixels), H = k.height.
struct SliceSize {
  int width = 0;
  int height = 0;
};
[[nodiscard]] SliceSize slice_size(const Intrinsics& ideal);

/// Azimuth of slice column c (fractional columns allowed): theta_c = 2 pi (c + 0.5) / N.
[[nodiscard]] double slice_column_azimuth(double column, int slice_width);

/// The inverse of slice_column_azimuth for an azimuth in [0, 2 pi): c = theta N / (2 pi) - 0.5,
/// in [-0.5, N - 0.5).
[[nodiscard]] double slice_column_of_azimuth(double azimuth_rad, int slice_width);

/// The ring angle that supplies slice column c of the slice at column angle omega:
/// alpha = theta_c - omega, wrapped into [0, 2 pi).
[[nodiscard]] double slice_ring_angle(double column, int slice_width, double omega_rad);

/// The source image row that slice row k reads at column angle omega: v = cy + (k - cy) /
/// cos(omega).
[[nodiscard]] double slice_source_row(const Intrinsics& ideal, double row, double omega_rad);

/// The slice row of source row v at column angle omega: k = cy + (v - cy) cos(omega).
[[nodiscard]] double slice_row_of_source_row(const Intrinsics& ideal, double v, double omega_rad);

// ---------------------------------------------------------------------------------------------
// Equirectangular output (geometry.md "Equirectangular output"): W x W/2 per eye, full sphere.

/// The default width W for slices of width N: N rounded up to an even number.
[[nodiscard]] int equirect_default_width(int slice_width);

/// Azimuth of column c of a W-wide equirectangular image: theta_c = 2 pi (c + 0.5) / W.
[[nodiscard]] double equirect_column_azimuth(double column, int width);

/// Elevation of row r, downward from the horizon like Y: e_r = pi (r + 0.5) / (W/2) - pi/2
/// (row 0 looks straight up).
[[nodiscard]] double equirect_row_elevation(double row, int width);

/// The slice row that holds elevation e: k = cy + fy tan(e). |e| must be below pi/2.
[[nodiscard]] double slice_row_of_elevation(const Intrinsics& ideal, double elevation_rad);

/// Rows first .. first + count - 1.
struct RowSpan {
  int first = 0;
  int count = 0;
};

/// The rows of a W-wide equirectangular image whose slice row k lies on a slice of
/// `slice_height` rows (-0.5 <= k <= slice_height - 0.5): one contiguous span, since k grows
/// with the elevation. Empty (count 0) when none does.
[[nodiscard]] RowSpan equirect_content_rows(const Intrinsics& ideal, int slice_height, int width);

// ---------------------------------------------------------------------------------------------
// Eyes

/// The eye angle w with 2 r sin(w) = ipd. Fails (with the reason) when ipd <= 0, r <= 0 or
/// ipd > 2 r (the ring is too small for that viewing circle).
[[nodiscard]] Result<double> eye_angle(double ipd_m, double radius_m);

/// Source columns of the two eyes for eye angle w: left u = cx + fx tan(w), right u = cx - fx
/// tan(w).
struct EyeColumns {
  double left = 0;
  double right = 0;
};
[[nodiscard]] EyeColumns eye_columns(const Intrinsics& ideal, double eye_angle_rad);

}  // namespace omnicap
