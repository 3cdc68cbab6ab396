#pragma once
// Virtual 1D cameras (Ichimura, "Image-Based Rendering by Virtual 1D Cameras",
// shared/papers/000_d47d5a05e4a7c934.txt): the view-plane equation (Eq. 5-9), the intersection of
// a view plane with the polylines of the algorithm (camera path, focal surface, geometric proxy),
// the ray angle and column of a database camera (Eq. 10-12), the scaling factor that removes the
// aspect-ratio distortion (Eq. 13-17) and its polar form (Appendix A, Eq. 19-26), and the plan of
// one virtual column that `omnicap ibr` renders (Steps 1-8). Pure functions, callable from any
// thread.
//
// Conventions (shared/spec/interfaces.md, "Virtual-camera rendering from a ray database"): every
// camera sits on the plane Y = 0 at (tx, 0, tz) and is rotated by phi about Y, Ichimura's Eq. 5:
// its image x axis is i = (cos phi, 0, -sin phi) and it looks along k = (sin phi, 0, cos phi), so
// phi = 0 looks along +Z with image x along +X, and phi = 90 degrees looks along +X. Y points down
// (shared/spec/geometry.md), the same way as image rows, and y_cam = y_world (Eq. 7). The curves of
// the algorithm are polylines in that plane, extruded along Y; a point of the plane is held as
// PlanePoint (x, z) = (world X, world Z).
//
// The paper's symbols: a camera pose (t_x, t_z, phi) is PlanarPose{tx, tz, phi}; the virtual 1D
// camera k of Step 1, with position (t_xk, t_zk), ray direction phi_k and focal length f_k, is a
// Camera1D; a database camera C_i = (t_xi, t_zi, phi_i) with focal length f_i is a PlanarPinhole;
// (x_ck, z_ck), (x_fk, z_fk) and (x_gk, z_gk) are the PolylineHit points on the camera path, the
// focal surface and the proxy; tau_ik and d_ik are ColumnOfPoint::tau and ::column; tau'_ik, z_ik,
// z_k and s_k are fields of ScalingFactor.
//
// Where this deviates from the printed paper (see the functions for details):
// - Eq. 11, 16, 22 and 23 use one-argument arctangents of ratios, singular at phi_i = 90 degrees,
//   at z_f = t_z or t_z = 0, and blind to the half plane (a point behind the camera gets a column
//   too). We use the two-argument form of the angle in the camera's own frame.
// - Eq. 15 reads phi'_i = phi_i + tau_ik; the scaling factor is set by the proxy point (the text
//   under Eq. 17, and Eq. 25, which needs the view plane of phi'_i to pass through the proxy
//   point), so it is phi'_i = phi_i + tau'_ik with tau'_ik of Eq. 16, which the printed text
//   defines but never uses. The two agree only where the focal surface meets the proxy.
// - Eq. 13 is exact for 1D cameras, f_i and f_k being their focal lengths. Column x of a pinhole
//   camera of focal length f is the 1D camera of focal length sqrt(f^2 + x^2) (= f / cos of the
//   column's angle); with that, s_k is exactly the ratio of the rows at which the two pinhole
//   images show a point of the proxy. With the pinhole f's themselves, as printed, it is off by
//   cos(omega_k) / cos(tau'_ik) (the two columns' angles from their optical axes), so exact only
//   where those agree, e.g. in the centre columns (compare geometry.md: the slice's row scale
//   cos(omega) is Eq. 13 for a cylindrical 1D camera of focal length fy that shares its centre with
//   the source camera).
// - Eq. 19 and 20 take the positive square root and divide by d_k; that holds only where the proxy
//   point lies ahead of the world origin along the 1D camera's direction. We pick the root from the
//   geometry and use a form without the division.

#include <optional>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "omnicap/core/camera_types.h"
#include "omnicap/core/error.h"

namespace omnicap {

/// A point of the plane Y = 0 as (x, z): world X and world Z.
using PlanePoint = Eigen::Vector2d;

/// A camera pose on the plane Y = 0 (Ichimura Eq. 5): centre (tx, 0, tz), rotated by phi radians
/// about Y.
struct PlanarPose {
  double tx = 0;
  double tz = 0;
  double phi = 0;

  [[nodiscard]] PlanePoint centre() const { return {tx, tz}; }
};

/// A point in a camera's frame, restricted to the plane: x (Eq. 6) and z (Eq. 8). The camera's y
/// is the world's (Eq. 7).
struct PlanarCameraPoint {
  double x = 0;
  double z = 0;
};

/// The pose as shared/spec/geometry.md's camera transform x_cam = R X + t: R's rows are the image
/// x axis (cos phi, 0, -sin phi), the world's Y, and the viewing direction (sin phi, 0, cos phi).
[[nodiscard]] CamFromWorld cam_from_world(const PlanarPose& pose);

/// The ideal ring camera at ring angle alpha on a ring of `radius` (geometry.md: centre
/// r (cos a, 0, -sin a), looking outward along azimuth a) as a planar pose: phi = alpha + 90
/// degrees. cam_from_world of it is core's ideal_cam_from_world(alpha, radius).
[[nodiscard]] PlanarPose ring_pose(double alpha_rad, double radius);

/// The camera coordinates of plane point p (Eq. 6 and 8), computed from p - t so that they keep
/// their accuracy far from the origin: x = dx cos phi - dz sin phi, z = dx sin phi + dz cos phi.
[[nodiscard]] PlanarCameraPoint to_camera(const PlanarPose& pose, const PlanePoint& p);

/// The view-plane equation (Eq. 9) as a residual:
/// x_w cos phi - z_w sin phi - (t_x cos phi - t_z sin phi), which is the camera x of p (Eq. 6).
/// Zero on the view plane of a 1D camera with this pose, positive on the side its image x points
/// to; the plane is vertical, so this holds for every height y.
[[nodiscard]] double view_plane_residual(const PlanarPose& pose, const PlanePoint& p);

/// A perspective camera of the ray database (one row of PATH.csv) or the virtual view: pose and
/// focal length f in pixels. Columns are counted from the principal point: x = u - cx.
struct PlanarPinhole {
  PlanarPose pose;
  double f = 0;
};

/// A 1D camera (Ichimura Sec. 2): its centre, the direction phi of its one ray in the plane (the
/// view plane contains that ray and the Y axis) and its 1D focal length f (image row
/// v = f y / z for a point at depth z along the ray, Eq. 18).
struct Camera1D {
  PlanarPose pose;
  double f = 0;
};

/// The 1D camera of column x (pixels right of the principal point) of a pinhole camera (Step 1
/// for a central virtual camera): the same centre, direction phi + atan2(x, f) and focal length
/// sqrt(f^2 + x^2), so that its rows are the pinhole camera's rows in that column. Fails for
/// f <= 0 or non-finite input.
[[nodiscard]] Result<Camera1D> column_camera(const PlanarPinhole& camera, double x);

// ---------------------------------------------------------------------------------------------
// View plane against polyline (Steps 2, 3 and 6)

/// Where the view plane of a 1D camera meets a polyline.
struct PolylineHit {
  PlanePoint point;  ///< (x, z) of the intersection
  /// Signed distance from the camera centre along its ray direction (sin phi, cos phi): > 0 in
  /// front of the 1D camera, < 0 behind it.
  double lambda = 0;
  int segment = 0;  ///< the hit lies on the segment from vertex `segment` to `segment + 1`
  double u = 0;     ///< position on that segment, in [0, 1]
  /// Set when the view plane passes exactly through this vertex (then `segment + u` equals it).
  std::optional<int> vertex;
  /// The vertex hit belongs to a segment that lies in the view plane (the plane is parallel to it
  /// and contains it): the whole segment is on the plane and both its ends are reported.
  bool collinear = false;

  /// The hit as a fractional vertex index: segment + u.
  [[nodiscard]] double polyline_index() const { return segment + u; }
};

/// Every point where the view plane of `pose` (Eq. 9; the whole line, behind the camera as well
/// as in front) meets the polyline, in polyline order. Each vertex is classified once by the sign
/// of its residual (a vertex within 8 ulps of the largest |x| + |z| + |t_x| + |t_z| of the
/// polyline of the plane counts as on it), so a crossing at a vertex comes back once (with `vertex`
/// set), a crossing inside a segment once (at u = r_0 / (r_0 - r_1) from the residuals r of its
/// ends, which have opposite signs), and a segment parallel to the plane never divides by zero: it
/// either lies in the plane (both ends come back with `collinear`) or does not meet it. A vertex
/// where the polyline only touches the plane is a hit too. No intersection is an empty vector,
/// not an error. Fails for fewer than 2 vertices, non-finite coordinates or
/// coordinates so large that the residual overflows.
[[nodiscard]] Result<std::vector<PolylineHit>> intersect_view_plane(
    const PlanarPose& pose, std::span<const PlanePoint> polyline);

/// The hit nearest in front of the camera (smallest lambda > 0), or nullopt when none is in front.
[[nodiscard]] std::optional<PolylineHit> nearest_hit_ahead(std::span<const PolylineHit> hits);

/// A plane facing a view (interfaces.md `{ depth_m: D }`) as a two-vertex polyline: the segment at
/// distance `depth` along the view's axis, perpendicular to it, reaching `half_extent` to either
/// side (left end first). Every column x of a view with focal length f meets it when
/// half_extent >= depth |x| / f. Fails unless depth and half_extent are finite and > 0.
[[nodiscard]] Result<std::vector<PlanePoint>> facing_plane(const PlanarPose& view, double depth,
                                                           double half_extent);

// ---------------------------------------------------------------------------------------------
// Ray angle and column (Steps 4 and 5)

/// The angle tau of the ray from the camera centre to p, measured from the optical axis towards
/// image x (Eq. 10-11 in two-argument form): tau = atan2(x_cam, z_cam), in (-pi, pi]. It is the
/// angle with cos(phi + tau) (x - t_x) = sin(phi + tau) (z - t_z), i.e. Eq. 10, and it stays
/// defined at phi = 90 degrees and at z = t_z where Eq. 11's ratios are not. |tau| < pi/2 when p is
/// in front of the camera. Fails when p is the camera centre (no direction).
[[nodiscard]] Result<double> ray_angle(const PlanarPose& pose, const PlanePoint& p);

/// The column of a pinhole camera that sees plane point p.
struct ColumnOfPoint {
  double tau = 0;     ///< Eq. 11, in (-pi/2, pi/2)
  double column = 0;  ///< Eq. 12: d = f tan(tau) = f x_cam / z_cam, pixels right of the centre
  double depth = 0;   ///< z_cam of p (Eq. 8), > 0
};

/// Which column of `camera` sees p (Steps 4-5). Fails when p is behind the camera or beside it
/// (z_cam <= 0: Eq. 11 would fold it onto a column in front), at its centre, or so nearly beside it
/// that the column is not a finite number.
[[nodiscard]] Result<ColumnOfPoint> column_of_point(const PlanarPinhole& camera,
                                                    const PlanePoint& p);

// ---------------------------------------------------------------------------------------------
// Scaling factor (Step 7, Eq. 13-17, Appendix A)

/// The scaling factor of a virtual column and the terms it is made of.
struct ScalingFactor {
  /// Eq. 13: s = f_k z_ik / (f_i z_k). A point of the proxy shows in the virtual column at s times
  /// its row offset in the database camera (v = s v', Eq. 18): the virtual row v reads source row
  /// v / s (rows counted from each camera's principal row).
  double s = 1;
  double tau_prime = 0;  ///< Eq. 16: the angle of the proxy point in the database camera
  double phi_prime = 0;  ///< Eq. 15 (corrected): phi_i + tau'_ik
  double z_ik = 0;       ///< Eq. 14 / 19: depth of the proxy point along phi'_i, > 0
  double z_k = 0;        ///< Eq. 17 / 20: depth of the proxy point along the virtual ray, > 0
  /// The 1D focal length of the database camera's column through the proxy point:
  /// f_i / cos(tau'_ik) = sqrt(f_i^2 + d'^2) with d' = f_i tan(tau'_ik).
  double f_i = 0;
};

/// The scaling factor of Eq. 13-17 for the virtual 1D camera `column` (e.g. from column_camera),
/// the database camera `source` and the point `proxy_point` where the column's ray meets the
/// geometric proxy (Step 6; it is meant to lie on the column's view plane, and z_k is its depth
/// along the column's ray either way). Equals the ratio of the rows at which the virtual pinhole
/// camera and the database camera see any point (x_gk, y, z_gk) with y != 0. Fails when the proxy
/// point is not in front of both cameras (z_k <= 0 or z_cam <= 0), for focal lengths <= 0, or when
/// s would not be a finite positive number.
[[nodiscard]] Result<ScalingFactor> scaling_factor(const Camera1D& column,
                                                   const PlanarPinhole& source,
                                                   const PlanePoint& proxy_point);

/// The depth of plane point p along direction phi_dir as seen from a camera centre given in polar
/// form (Appendix A, Eq. 19-20 and 22-23): the centre is R (sin xi, 0, cos xi), p is at distance
/// d = |p| from the origin (Eq. 21) and polar angle alpha = atan2(x, z), and p lies on the view
/// plane of that centre and direction (Eq. 25-26):
/// z = sigma sqrt(d^2 - R^2 sin^2(xi - phi_dir)) - R cos(xi - phi_dir), sigma = sign of
/// cos(alpha - phi_dir). The paper takes sigma = +1 (true when p lies ahead of the origin along
/// phi_dir, as for outward-looking cameras on a circle around the scene's centre) and divides by
/// d; this form does neither. The radicand is evaluated as (d - R sin)(d + R sin) and clamped at 0.
/// Conditioning: the form cancels at the scale of R and d (relative error ~ eps (R + d) / z), and
/// where the radicand nears 0 (p seen from the origin nearly perpendicular to phi_dir) the square
/// root amplifies rounding to ~ sqrt(eps) d; Eq. 14 and 17 (scaling_factor) have neither problem.
[[nodiscard]] double polar_depth(const PlanePoint& p, double radius, double xi, double phi_dir);

/// The scaling factor with z_ik and z_k from the polar form (Eq. 19-23) instead of Eq. 14 and 17:
/// R_i, xi_i of the database camera's centre and R_k, beta_k of the virtual column's. Useful for
/// circular camera paths (R_i is the radius); it agrees with scaling_factor() for every camera
/// position, on or off a circle. Fails in the same cases as scaling_factor().
[[nodiscard]] Result<ScalingFactor> scaling_factor_polar(const Camera1D& column,
                                                         const PlanarPinhole& source,
                                                         const PlanePoint& proxy_point);

// ---------------------------------------------------------------------------------------------
// One virtual column (Steps 1-8), for `omnicap ibr`

/// Options of plan_virtual_column.
struct ColumnPlanOptions {
  /// Step 8: how many database cameras nearest the path crossing are averaged (the paper uses 3).
  int aperture = 3;
  /// Step 8: variance of the Gaussian weights N(0, 4), in units of camera index: the camera of
  /// index j gets weight exp(-(j - q)^2 / (2 variance)) where q is the crossing's fractional index.
  double aperture_variance = 4;
  /// Columns of the database frames lie in [-half_width, half_width] (pixels from the principal
  /// point); a camera whose column would lie outside does not see the ray. 0: no limit.
  double source_half_width = 0;
  /// Step 7; false (`--no-scaling`) skips the proxy and leaves every scale at 1.
  bool scaling = true;
  /// The path is a closed loop (a ring of cameras): the last camera is joined to the first, and
  /// camera indices are neighbours modulo the path's size (the aperture reaches across the join).
  bool closed_path = false;
  /// Step 7 with the polar form of Appendix A (scaling_factor_polar), meant for circular paths;
  /// it gives the same factor as Eq. 14 and 17.
  bool polar_scaling = false;
};

/// One database camera's contribution to a virtual column.
struct ColumnSource {
  int camera = 0;     ///< index into the path (the database frame)
  double weight = 0;  ///< Step 8 weight, normalised over the column's sources
  double tau = 0;     ///< Eq. 11: angle of the ray through the focal point
  double column = 0;  ///< Eq. 12: the source column d_ik, pixels right of the principal point
  double scale = 1;   ///< Eq. 13: virtual row offset = scale * source row offset
};

/// Everything needed to fill one column of the virtual view.
struct VirtualColumn {
  Camera1D camera;                        ///< Step 1: the virtual 1D camera of this column
  PolylineHit path_hit;                   ///< Step 2: where its ray line crosses the camera path
  int nearest_camera = 0;                 ///< Step 2: the closest camera C_i (nearest vertex)
  PlanePoint focal_point;                 ///< Step 3: (x_fk, z_fk)
  std::optional<PlanePoint> proxy_point;  ///< Step 6: (x_gk, z_gk); absent without scaling
  std::vector<ColumnSource> sources;      ///< Steps 4-8, in camera order, weights summing to 1
};

/// Plans column x (pixels right of the principal point) of the virtual pinhole view `view` from
/// the ray database `path` (its cameras in path order; their centres are the vertices of the camera
/// path polyline), the focal surface and the proxy polylines.
///
/// The focal point and proxy point are the nearest hits in front of the virtual column. The ray's
/// whole line is intersected with the camera path (a database camera behind the virtual one on the
/// same line records the same ray); a crossing counts if its nearest camera lies before the focal
/// point along the ray and sees the focal point in front, within source_half_width; of those the
/// one nearest the virtual camera (smallest |lambda|) is taken. The `aperture` cameras nearest the
/// crossing by index contribute; one that does not see the focal point (or, with scaling, the proxy
/// point) in front is left out and the weights are renormalised over the rest.
///
/// Fails, with the reason, for bad options or cameras, a path of fewer than 2 cameras, a ray that
/// meets no focal surface or proxy in front of the view, or no usable path crossing.
[[nodiscard]] Result<VirtualColumn> plan_virtual_column(const PlanarPinhole& view, double x,
                                                        std::span<const PlanarPinhole> path,
                                                        std::span<const PlanePoint> focal_surface,
                                                        std::span<const PlanePoint> proxy,
                                                        const ColumnPlanOptions& options = {});

}  // namespace omnicap
