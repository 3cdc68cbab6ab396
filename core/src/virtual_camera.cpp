#include "omnicap/core/virtual_camera.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <string>
#include <utility>

#include <fmt/core.h>

#include "omnicap/core/ring_camera.h"

namespace omnicap {

namespace {

// How many ulps of a vertex's coordinates (and the camera's) still count as on the view plane.
constexpr double kOnPlaneUlps = 8;

bool finite_pose(const PlanarPose& pose) {
  return std::isfinite(pose.tx) && std::isfinite(pose.tz) && std::isfinite(pose.phi);
}

// The direction a 1D camera with this pose looks along, (sin phi, cos phi) in (x, z).
PlanePoint ray_direction(const PlanarPose& pose) {
  return {std::sin(pose.phi), std::cos(pose.phi)};
}

tl::unexpected<Error> bad_camera(std::string where, const PlanarPinhole& camera) {
  return fail(std::move(where),
              fmt::format("camera (tx {}, tz {}, phi {}, f {}) needs finite values and f > 0",
                          camera.pose.tx, camera.pose.tz, camera.pose.phi, camera.f));
}

bool valid_camera(const PlanarPinhole& camera) {
  return finite_pose(camera.pose) && std::isfinite(camera.f) && camera.f > 0;
}

bool valid_camera(const Camera1D& camera) {
  return finite_pose(camera.pose) && std::isfinite(camera.f) && camera.f > 0;
}

// The checks and the terms shared by the general and the polar scaling factor: z_cam and tau' of
// the proxy point in the source camera and z_k in the virtual column.
struct ScalingSetup {
  PlanarCameraPoint in_source;
  PlanarCameraPoint in_column;
};

Result<ScalingSetup> scaling_setup(const Camera1D& column, const PlanarPinhole& source,
                                   const PlanePoint& proxy_point) {
  if (!valid_camera(column))
    return fail("virtual column",
                fmt::format("needs a finite pose and focal length > 0 (f = {})", column.f));
  if (!valid_camera(source)) return bad_camera("database camera", source);
  if (!proxy_point.allFinite()) return fail("proxy point", "is not finite");
  ScalingSetup setup;
  setup.in_column = to_camera(column.pose, proxy_point);
  setup.in_source = to_camera(source.pose, proxy_point);
  if (!(setup.in_column.z > 0))
    return fail(
        "proxy point",
        fmt::format("is not in front of the virtual column (depth z_k = {:g})", setup.in_column.z));
  if (!(setup.in_source.z > 0))
    return fail("proxy point", fmt::format("is not in front of the database camera (depth {:g})",
                                           setup.in_source.z));
  return setup;
}

Result<ScalingFactor> finish_scaling(const Camera1D& column, const PlanarPinhole& source,
                                     const ScalingSetup& setup, double z_ik, double z_k,
                                     double tau_prime) {
  ScalingFactor out;
  out.tau_prime = tau_prime;
  out.phi_prime = source.pose.phi + tau_prime;
  out.z_ik = z_ik;
  out.z_k = z_k;
  // f_i / cos(tau') = f_i |p - t| / z_cam: the 1D focal length of the column through the point.
  out.f_i = source.f * (std::hypot(setup.in_source.x, setup.in_source.z) / setup.in_source.z);
  out.s = column.f * z_ik / (out.f_i * z_k);
  if (!std::isfinite(out.f_i) || !std::isfinite(out.s) || !(out.s > 0) || !(z_ik > 0) || !(z_k > 0))
    return fail("scaling factor",
                fmt::format("is not a finite positive number (z_ik = {:g}, z_k = {:g}, f_i = {:g})",
                            z_ik, z_k, out.f_i));
  return out;
}

// The vertex nearest fractional index q in [0, last]; q = k + 0.5 goes to k + 1.
// The camera nearest fractional path index q; on a closed path of last + 1 cameras q runs to
// last + 1, which is camera 0 again.
int nearest_index(double q, int last, bool closed) {
  const int k = static_cast<int>(std::floor(q + 0.5));
  if (closed) return ((k % (last + 1)) + last + 1) % (last + 1);
  return std::clamp(k, 0, last);
}

// How far camera j is from fractional path index q, in cameras (around the loop if closed).
double index_distance(int j, double q, int cameras, bool closed) {
  const double d = std::abs(j - q);
  return closed ? std::min(d, cameras - d) : d;
}

}  // namespace

CamFromWorld cam_from_world(const PlanarPose& pose) {
  const double c = std::cos(pose.phi);
  const double s = std::sin(pose.phi);
  CamFromWorld out;
  out.rotation << c, 0, -s, 0, 1, 0, s, 0, c;
  out.translation = -out.rotation * Eigen::Vector3d(pose.tx, 0, pose.tz);
  return out;
}

PlanarPose ring_pose(double alpha_rad, double radius) {
  return {radius * std::cos(alpha_rad), -radius * std::sin(alpha_rad), alpha_rad + kPi / 2};
}

PlanarCameraPoint to_camera(const PlanarPose& pose, const PlanePoint& p) {
  const double c = std::cos(pose.phi);
  const double s = std::sin(pose.phi);
  const double dx = p.x() - pose.tx;
  const double dz = p.y() - pose.tz;
  return {dx * c - dz * s, dx * s + dz * c};
}

double view_plane_residual(const PlanarPose& pose, const PlanePoint& p) {
  return to_camera(pose, p).x;
}

Result<Camera1D> column_camera(const PlanarPinhole& camera, double x) {
  if (!valid_camera(camera)) return bad_camera("virtual camera", camera);
  if (!std::isfinite(x)) return fail("column", "is not finite");
  Camera1D out;
  out.pose = camera.pose;
  out.pose.phi = camera.pose.phi + std::atan2(x, camera.f);
  out.f = std::hypot(camera.f, x);
  if (!std::isfinite(out.f)) return fail("column", fmt::format("{:g} is too far out", x));
  return out;
}

Result<std::vector<PolylineHit>> intersect_view_plane(const PlanarPose& pose,
                                                      std::span<const PlanePoint> polyline) {
  if (polyline.size() < 2)
    return fail("polyline", fmt::format("needs at least 2 vertices (got {})", polyline.size()));
  if (!finite_pose(pose)) return fail("view plane", "pose is not finite");
  const std::size_t n = polyline.size();
  std::vector<double> residual(n);
  double magnitude = std::abs(pose.tx) + std::abs(pose.tz);
  for (std::size_t j = 0; j < n; ++j) {
    if (!polyline[j].allFinite())
      return fail(fmt::format("polyline[{}]", j), "vertex is not finite");
    magnitude = std::max(magnitude, std::abs(pose.tx) + std::abs(pose.tz) +
                                        std::abs(polyline[j].x()) + std::abs(polyline[j].y()));
    residual[j] = view_plane_residual(pose, polyline[j]);
    if (!std::isfinite(residual[j]))
      return fail(fmt::format("polyline[{}]", j), "coordinates too large for the view plane");
  }
  // A vertex within the rounding of the coordinates of the plane is on it: a few ulps of the
  // largest coordinates involved (a vertex placed on the plane in floating point, a plane at 90
  // degrees whose cos is 6e-17) would otherwise come back as two crossings, or none, next to it.
  const double on_plane = kOnPlaneUlps * std::numeric_limits<double>::epsilon() * magnitude;
  for (double& r : residual)
    if (std::abs(r) <= on_plane) r = 0;
  const PlanePoint origin = pose.centre();
  const PlanePoint direction = ray_direction(pose);
  const auto lambda_of = [&](const PlanePoint& p) { return (p - origin).dot(direction); };
  const int last_segment = static_cast<int>(n) - 2;

  std::vector<PolylineHit> hits;
  for (std::size_t j = 0; j < n; ++j) {
    const int vertex = static_cast<int>(j);
    if (residual[j] == 0) {
      PolylineHit hit;
      hit.point = polyline[j];
      hit.lambda = lambda_of(hit.point);
      hit.segment = std::min(vertex, last_segment);
      hit.u = vertex > last_segment ? 1.0 : 0.0;
      hit.vertex = vertex;
      hit.collinear = (j > 0 && residual[j - 1] == 0) || (j + 1 < n && residual[j + 1] == 0);
      hits.push_back(hit);
    }
    if (j + 1 == n) break;
    const double a = residual[j];
    const double b = residual[j + 1];
    // A strict sign change: a and b are non-zero with opposite signs, so |a - b| >= max(|a|, |b|)
    // (also after rounding) and both fractions below lie in [0, 1]; no division by zero.
    if ((a < 0 && b > 0) || (a > 0 && b < 0)) {
      const double u = a / (a - b);
      const double w = b / (b - a);  // 1 - u, without the cancellation
      const PlanePoint& p0 = polyline[j];
      const PlanePoint& p1 = polyline[j + 1];
      PolylineHit hit;
      // From the nearer end, so that a hit next to a vertex keeps that vertex's accuracy.
      hit.point = u <= 0.5 ? PlanePoint(p0 + u * (p1 - p0)) : PlanePoint(p1 + w * (p0 - p1));
      hit.lambda = lambda_of(hit.point);
      hit.segment = vertex;
      hit.u = u;
      hits.push_back(hit);
    }
  }
  return hits;
}

std::optional<PolylineHit> nearest_hit_ahead(std::span<const PolylineHit> hits) {
  std::optional<PolylineHit> best;
  for (const PolylineHit& hit : hits)
    if (hit.lambda > 0 && (!best || hit.lambda < best->lambda)) best = hit;
  return best;
}

Result<std::vector<PlanePoint>> facing_plane(const PlanarPose& view, double depth,
                                             double half_extent) {
  if (!finite_pose(view)) return fail("view", "pose is not finite");
  if (!(depth > 0) || !std::isfinite(depth))
    return fail("depth_m", fmt::format("must be a finite distance > 0 (got {})", depth));
  if (!(half_extent > 0) || !std::isfinite(half_extent))
    return fail("half extent", fmt::format("must be finite and > 0 (got {})", half_extent));
  const PlanePoint axis = ray_direction(view);
  const PlanePoint image_x(std::cos(view.phi), -std::sin(view.phi));
  const PlanePoint centre = view.centre() + depth * axis;
  return std::vector<PlanePoint>{centre - half_extent * image_x, centre + half_extent * image_x};
}

Result<double> ray_angle(const PlanarPose& pose, const PlanePoint& p) {
  if (!finite_pose(pose) || !p.allFinite()) return fail("ray angle", "input is not finite");
  const PlanarCameraPoint c = to_camera(pose, p);
  if (c.x == 0 && c.z == 0) return fail("ray angle", "the point is the camera centre");
  return std::atan2(c.x, c.z);
}

Result<ColumnOfPoint> column_of_point(const PlanarPinhole& camera, const PlanePoint& p) {
  if (!valid_camera(camera)) return bad_camera("database camera", camera);
  if (!p.allFinite()) return fail("point", "is not finite");
  const PlanarCameraPoint c = to_camera(camera.pose, p);
  if (c.x == 0 && c.z == 0) return fail("point", "is the camera centre");
  if (!(c.z > 0))
    return fail("point", fmt::format("is {} the camera (depth {:g}): no column sees it",
                                     c.z == 0 ? "beside" : "behind", c.z));
  ColumnOfPoint out;
  out.tau = std::atan2(c.x, c.z);
  out.column = camera.f * (c.x / c.z);
  out.depth = c.z;
  if (!std::isfinite(out.column))
    return fail("point",
                fmt::format("is nearly beside the camera (depth {:g}): column overflows", c.z));
  return out;
}

Result<ScalingFactor> scaling_factor(const Camera1D& column, const PlanarPinhole& source,
                                     const PlanePoint& proxy_point) {
  const auto setup = scaling_setup(column, source, proxy_point);
  if (!setup) return tl::unexpected(setup.error());
  const double tau_prime = std::atan2(setup->in_source.x, setup->in_source.z);  // Eq. 16
  const double phi_prime = source.pose.phi + tau_prime;                         // Eq. 15
  // Eq. 14 in difference form.
  const double z_ik = (proxy_point.x() - source.pose.tx) * std::sin(phi_prime) +
                      (proxy_point.y() - source.pose.tz) * std::cos(phi_prime);
  const double z_k = setup->in_column.z;  // Eq. 17
  return finish_scaling(column, source, *setup, z_ik, z_k, tau_prime);
}

double polar_depth(const PlanePoint& p, double radius, double xi, double phi_dir) {
  const double d = p.norm();                      // Eq. 21
  const double alpha = std::atan2(p.x(), p.y());  // tan(alpha_k) = x_gk / z_gk
  const double r_sin = radius * std::sin(xi - phi_dir);
  const double root = std::sqrt(std::max(0.0, (d - r_sin) * (d + r_sin)));
  const double sigma = std::cos(alpha - phi_dir) >= 0 ? 1.0 : -1.0;
  return sigma * root - radius * std::cos(xi - phi_dir);  // Eq. 19 / 20
}

Result<ScalingFactor> scaling_factor_polar(const Camera1D& column, const PlanarPinhole& source,
                                           const PlanePoint& proxy_point) {
  const auto setup = scaling_setup(column, source, proxy_point);
  if (!setup) return tl::unexpected(setup.error());
  const double tau_prime = std::atan2(setup->in_source.x, setup->in_source.z);  // Eq. 16
  const double phi_prime = source.pose.phi + tau_prime;                         // Eq. 15
  // Eq. 22-23 in two-argument form.
  const double r_i = std::hypot(source.pose.tx, source.pose.tz);
  const double xi_i = std::atan2(source.pose.tx, source.pose.tz);
  const double r_k = std::hypot(column.pose.tx, column.pose.tz);
  const double beta_k = std::atan2(column.pose.tx, column.pose.tz);
  const double z_ik = polar_depth(proxy_point, r_i, xi_i, phi_prime);         // Eq. 19
  const double z_k = polar_depth(proxy_point, r_k, beta_k, column.pose.phi);  // Eq. 20
  return finish_scaling(column, source, *setup, z_ik, z_k, tau_prime);
}

Result<VirtualColumn> plan_virtual_column(const PlanarPinhole& view, double x,
                                          std::span<const PlanarPinhole> path,
                                          std::span<const PlanePoint> focal_surface,
                                          std::span<const PlanePoint> proxy,
                                          const ColumnPlanOptions& options) {
  if (options.aperture < 1)
    return fail("aperture", fmt::format("must be at least 1 camera (got {})", options.aperture));
  if (!(options.aperture_variance > 0) || !std::isfinite(options.aperture_variance))
    return fail("aperture variance",
                fmt::format("must be finite and > 0 (got {})", options.aperture_variance));
  if (!(options.source_half_width >= 0) || !std::isfinite(options.source_half_width))
    return fail("source half width",
                fmt::format("must be finite and >= 0 (got {})", options.source_half_width));
  if (path.size() < 2)
    return fail("camera path", fmt::format("needs at least 2 cameras (got {})", path.size()));
  for (std::size_t j = 0; j < path.size(); ++j)
    if (!valid_camera(path[j])) return bad_camera(fmt::format("camera path[{}]", j), path[j]);

  VirtualColumn out;
  // Step 1.
  auto camera = column_camera(view, x);
  if (!camera) return tl::unexpected(camera.error());
  out.camera = *camera;
  const PlanarPose& ray = out.camera.pose;

  // Step 3 (needed to judge the crossings of Step 2).
  auto focal_hits = intersect_view_plane(ray, focal_surface);
  if (!focal_hits) return fail("focal surface", focal_hits.error().message());
  const auto focal = nearest_hit_ahead(*focal_hits);
  if (!focal)
    return fail("focal surface",
                fmt::format("the ray of column {:g} meets it nowhere in front of the view", x));
  out.focal_point = focal->point;

  // Step 6.
  if (options.scaling) {
    auto proxy_hits = intersect_view_plane(ray, proxy);
    if (!proxy_hits) return fail("proxy", proxy_hits.error().message());
    const auto hit = nearest_hit_ahead(*proxy_hits);
    if (!hit)
      return fail("proxy",
                  fmt::format("the ray of column {:g} meets it nowhere in front of the view", x));
    out.proxy_point = hit->point;
  }

  const auto in_view = [&](const ColumnOfPoint& c) {
    return options.source_half_width == 0 || std::abs(c.column) <= options.source_half_width;
  };

  // Step 2.
  std::vector<PlanePoint> vertices(path.size());
  for (std::size_t j = 0; j < path.size(); ++j) vertices[j] = path[j].pose.centre();
  if (options.closed_path) vertices.push_back(vertices.front());
  auto path_hits = intersect_view_plane(ray, vertices);
  if (!path_hits) return fail("camera path", path_hits.error().message());
  if (path_hits->empty())
    return fail("camera path", fmt::format("the line of column {:g} does not cross it", x));
  const PlanePoint direction = ray_direction(ray);
  const int last = static_cast<int>(path.size()) - 1;
  std::optional<PolylineHit> chosen;
  for (const PolylineHit& hit : *path_hits) {
    const int nearest = nearest_index(hit.polyline_index(), last, options.closed_path);
    const PlanarPinhole& c = path[static_cast<std::size_t>(nearest)];
    if (!((c.pose.centre() - ray.centre()).dot(direction) < focal->lambda)) continue;
    const auto seen = column_of_point(c, out.focal_point);
    if (!seen || !in_view(*seen)) continue;
    if (!chosen || std::abs(hit.lambda) < std::abs(chosen->lambda)) chosen = hit;
  }
  if (!chosen)
    return fail("camera path",
                fmt::format("no camera where the line of column {:g} crosses the path sees the "
                            "focal point along the ray",
                            x));
  out.path_hit = *chosen;
  const double q = chosen->polyline_index();
  out.nearest_camera = nearest_index(q, last, options.closed_path);

  // Step 8: the `aperture` cameras nearest q by index, then Steps 4, 5 and 7 for each.
  std::vector<int> nearby(path.size());
  for (int j = 0; j <= last; ++j) nearby[static_cast<std::size_t>(j)] = j;
  const auto cameras = static_cast<int>(path.size());
  const bool closed = options.closed_path;
  std::stable_sort(nearby.begin(), nearby.end(), [&](int a, int b) {
    const double da = index_distance(a, q, cameras, closed);
    const double db = index_distance(b, q, cameras, closed);
    return da < db || (da == db && a > b);  // ties as nearest_index: q = k + 0.5 goes to k + 1
  });
  nearby.resize(std::min(nearby.size(), static_cast<std::size_t>(options.aperture)));
  std::sort(nearby.begin(), nearby.end());
  std::vector<double> offsets;
  for (const int j : nearby) {
    const PlanarPinhole& c = path[static_cast<std::size_t>(j)];
    const auto seen = column_of_point(c, out.focal_point);
    if (!seen || !in_view(*seen)) continue;
    ColumnSource source;
    source.camera = j;
    source.tau = seen->tau;
    source.column = seen->column;
    if (options.scaling) {
      const auto s = options.polar_scaling ? scaling_factor_polar(out.camera, c, *out.proxy_point)
                                           : scaling_factor(out.camera, c, *out.proxy_point);
      if (!s) continue;
      source.scale = s->s;
    }
    out.sources.push_back(source);
    offsets.push_back(index_distance(j, q, cameras, closed));
  }
  if (out.sources.empty())
    return fail("camera path",
                fmt::format("no camera near the crossing of column {:g} sees both the focal point "
                            "and the proxy point in front",
                            x));
  // Gaussian weights relative to the nearest source, which gets exp(0) = 1: no underflow to an
  // all-zero sum however small the variance.
  const double nearest_offset = *std::min_element(offsets.begin(), offsets.end());
  double total = 0;
  for (std::size_t j = 0; j < out.sources.size(); ++j) {
    const double e = (offsets[j] - nearest_offset) * (offsets[j] + nearest_offset);
    out.sources[j].weight = std::exp(-e / (2 * options.aperture_variance));
    total += out.sources[j].weight;
  }
  for (ColumnSource& s : out.sources) s.weight /= total;
  return out;
}

}  // namespace omnicap
