#include "omnicap/drivers/sim/raycast.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>

namespace omnicap::drivers::sim {
namespace {

constexpr double kInfinity = std::numeric_limits<double>::infinity();

/// Keeps the nearer of two candidate hits in (t_min, best.distance).
void consider(std::optional<ShapeHit>& best, double t, const Eigen::Vector3d& normal, double t_min,
              double t_max) {
  if (!(t > t_min && t < t_max)) return;
  if (best && !(t < best->distance)) return;
  best = ShapeHit{t, normal};
}

std::optional<ShapeHit> sphere(double radius, const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                               double t_min, double t_max) {
  // Closest approach first: precise for distant spheres.
  const double along = -o.dot(d);
  const Eigen::Vector3d closest = o + along * d;
  const double h2 = radius * radius - closest.squaredNorm();
  if (h2 < 0) return std::nullopt;
  const double h = std::sqrt(h2);
  std::optional<ShapeHit> best;
  for (const double t : {along - h, along + h}) {
    consider(best, t, (o + t * d) / radius, t_min, t_max);
    if (best) break;
  }
  return best;
}

std::optional<ShapeHit> box(const Eigen::Vector3d& size, const Eigen::Vector3d& o,
                            const Eigen::Vector3d& d, double t_min, double t_max) {
  const Eigen::Vector3d half = size / 2;
  double enter = -kInfinity, leave = kInfinity;
  int enter_axis = -1, leave_axis = -1;
  for (int i = 0; i < 3; ++i) {
    if (d[i] == 0) {
      if (std::abs(o[i]) > half[i]) return std::nullopt;
      continue;
    }
    double t0 = (-half[i] - o[i]) / d[i];
    double t1 = (half[i] - o[i]) / d[i];
    if (t0 > t1) std::swap(t0, t1);
    if (t0 > enter) {
      enter = t0;
      enter_axis = i;
    }
    if (t1 < leave) {
      leave = t1;
      leave_axis = i;
    }
  }
  if (!(enter <= leave)) return std::nullopt;
  std::optional<ShapeHit> best;
  if (enter_axis >= 0) {
    Eigen::Vector3d n = Eigen::Vector3d::Zero();
    n[enter_axis] = d[enter_axis] > 0 ? -1 : 1;
    consider(best, enter, n, t_min, t_max);
  }
  if (!best && leave_axis >= 0) {
    Eigen::Vector3d n = Eigen::Vector3d::Zero();
    n[leave_axis] = d[leave_axis] > 0 ? 1 : -1;
    consider(best, leave, n, t_min, t_max);
  }
  return best;
}

/// The plane y = y0, within radius (infinite for a plane) of the local Y axis, with this normal.
void flat(std::optional<ShapeHit>& best, double y0, double radius, const Eigen::Vector3d& normal,
          const Eigen::Vector3d& o, const Eigen::Vector3d& d, double t_min, double t_max) {
  if (d.y() == 0) return;
  const double t = (y0 - o.y()) / d.y();
  if (!(t > t_min && t < t_max)) return;
  if (std::isfinite(radius)) {
    const double x = o.x() + t * d.x(), z = o.z() + t * d.z();
    if (x * x + z * z > radius * radius) return;
  }
  consider(best, t, normal, t_min, t_max);
}

std::optional<ShapeHit> cylinder(const config::SceneObject& c, const Eigen::Vector3d& o,
                                 const Eigen::Vector3d& d, double t_min, double t_max) {
  std::optional<ShapeHit> best;
  const double half_height = c.height / 2;
  const double a = d.x() * d.x() + d.z() * d.z();
  if (a > 0) {
    const double closest_t = -(o.x() * d.x() + o.z() * d.z()) / a;
    const double px = o.x() + closest_t * d.x(), pz = o.z() + closest_t * d.z();
    const double h2 = (c.radius * c.radius - (px * px + pz * pz)) / a;
    if (h2 >= 0) {
      const double h = std::sqrt(h2);
      for (const double t : {closest_t - h, closest_t + h}) {
        const Eigen::Vector3d p = o + t * d;
        if (std::abs(p.y()) > half_height) continue;
        consider(best, t, Eigen::Vector3d(p.x(), 0, p.z()) / c.radius, t_min, t_max);
      }
    }
  }
  if (c.caps) {
    flat(best, -half_height, c.radius, -Eigen::Vector3d::UnitY(), o, d, t_min, t_max);
    flat(best, half_height, c.radius, Eigen::Vector3d::UnitY(), o, d, t_min, t_max);
  }
  return best;
}

/// A board: the rectangle of its squares and margin in the plane z = 0, its front (outward
/// normal) towards -z.
std::optional<ShapeHit> board(const config::SceneObject& b, const Eigen::Vector3d& o,
                              const Eigen::Vector3d& d, double t_min, double t_max) {
  if (d.z() == 0) return std::nullopt;
  const double t = -o.z() / d.z();
  if (!(t > t_min && t < t_max)) return std::nullopt;
  const double margin = b.board_margin_m();
  const double x = o.x() + t * d.x(), y = o.y() + t * d.y();
  if (!(x >= -margin && x <= b.board.width_m() + margin && y >= -margin &&
        y <= b.board.height_m() + margin)) {
    return std::nullopt;
  }
  return ShapeHit{t, -Eigen::Vector3d::UnitZ()};
}

}  // namespace

std::optional<ShapeHit> intersect_shape(const config::SceneObject& object,
                                        const Eigen::Vector3d& origin,
                                        const Eigen::Vector3d& direction, double t_min,
                                        double t_max) {
  switch (object.shape) {
    case config::ShapeKind::sphere:
      return sphere(object.radius, origin, direction, t_min, t_max);
    case config::ShapeKind::box:
      return box(object.size, origin, direction, t_min, t_max);
    case config::ShapeKind::plane: {
      std::optional<ShapeHit> best;
      flat(best, 0, kInfinity, Eigen::Vector3d::UnitY(), origin, direction, t_min, t_max);
      return best;
    }
    case config::ShapeKind::disc: {
      std::optional<ShapeHit> best;
      flat(best, 0, object.radius, Eigen::Vector3d::UnitY(), origin, direction, t_min, t_max);
      return best;
    }
    case config::ShapeKind::cylinder:
      return cylinder(object, origin, direction, t_min, t_max);
    case config::ShapeKind::board:
      return board(object, origin, direction, t_min, t_max);
  }
  return std::nullopt;
}

double bounding_radius(const config::SceneObject& object) {
  switch (object.shape) {
    case config::ShapeKind::sphere:
    case config::ShapeKind::disc:
      return object.radius;
    case config::ShapeKind::box:
      return object.size.norm() / 2;
    case config::ShapeKind::plane:
      return kInfinity;
    case config::ShapeKind::cylinder:
      return std::hypot(object.radius, object.height / 2);
    case config::ShapeKind::board: {
      // The local origin is the board's top-left corner: the far corner of the margin is the
      // farthest point.
      const double margin = object.board_margin_m();
      return std::hypot(object.board.width_m() + margin, object.board.height_m() + margin);
    }
  }
  return kInfinity;
}

SceneSnapshot::SceneSnapshot(const config::Scene& scene, double time_s)
    : background_(scene.background), light_(scene.light), time_s_(time_s) {
  light_.direction = light_.direction.normalized();
  objects_.reserve(scene.objects.size());
  for (const config::SceneObject& o : scene.objects) {
    const config::WorldFromLocal frame = o.at_time(time_s);
    // Slightly enlarged: the quick rejection must never reject a true hit.
    objects_.push_back(Object{o, frame, frame.rotation.transpose(),
                              bounding_radius(o) * (1 + 1e-9) + 1e-12, TextureField(o.texture),
                              o.shape == config::ShapeKind::board
                                  ? std::make_shared<const BoardPattern>(o.board)
                                  : nullptr});
  }
}

std::optional<SceneHit> SceneSnapshot::intersect(const Ray& ray) const {
  std::optional<SceneHit> best;
  double limit = kInfinity;
  for (std::size_t i = 0; i < objects_.size(); ++i) {
    const Object& o = objects_[i];
    const Eigen::Vector3d to_centre = o.frame.position - ray.origin;
    if (std::isfinite(o.bound)) {
      const double along = to_centre.dot(ray.direction);
      if (along + o.bound <= kMinHitDistance || along - o.bound >= limit) continue;
      if ((to_centre - along * ray.direction).squaredNorm() > o.bound * o.bound) continue;
    }
    const Eigen::Vector3d origin = o.local_from_world * (-to_centre);
    const Eigen::Vector3d direction = o.local_from_world * ray.direction;
    const auto hit = intersect_shape(o.shape, origin, direction, kMinHitDistance, limit);
    if (!hit) continue;
    limit = hit->distance;
    best = SceneHit{hit->distance, static_cast<int>(i), origin + hit->distance * direction,
                    o.frame.rotation * hit->normal};
  }
  return best;
}

config::Color SceneSnapshot::trace(const Ray& ray) const {
  const auto hit = intersect(ray);
  if (!hit) return background_;
  const Object& o = objects_[static_cast<std::size_t>(hit->object)];
  config::Color albedo;
  if (o.board) {
    // The pattern on the front only: seen from behind a board is blank paper.
    const bool front = hit->normal_world.dot(ray.direction) < 0;
    const double value = front ? o.board->value(hit->point_local.x(), hit->point_local.y()) : 1;
    albedo = o.shape.board_colors[value > 0.5 ? 1 : 0];
  } else {
    albedo = o.texture.color(hit->point_local);
  }
  if (light_.diffuse == 0) return albedo * light_.ambient;
  Eigen::Vector3d n = hit->normal_world;
  if (n.dot(ray.direction) > 0) n = -n;  // the side the ray sees
  return albedo * (light_.ambient + light_.diffuse * std::max(0.0, n.dot(light_.direction)));
}

}  // namespace omnicap::drivers::sim
