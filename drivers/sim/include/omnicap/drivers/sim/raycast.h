#pragma once
// Ray casting against the scene file's analytic primitives (docs/scene-format.md): exact
// ray/shape intersections in each object's local frame, and a scene frozen at one instant that
// finds the nearest surface along a world ray and shades it.
//
// Every surface is two-sided: a camera inside a sphere, box or cylinder sees its inner wall.
// Shading is view-independent (config::Light), so one point has one radiance in every camera:
// what the ground truth needs.
//
// Threading: the free functions are pure; a SceneSnapshot is immutable after construction, and
// intersect() and trace() may be called from any number of threads at once.

#include <cstddef>
#include <memory>
#include <optional>
#include <vector>

#include <Eigen/Core>

#include "omnicap/config/scene.h"
#include "omnicap/core/ring_camera.h"
#include "omnicap/drivers/sim/board_pattern.h"
#include "omnicap/drivers/sim/texture.h"

namespace omnicap::drivers::sim {

/// A ray's crossing with a surface: the ray parameter (distance along a unit direction) and the
/// surface's outward unit normal there (for planes and discs local +Y), in the frame the ray was
/// given in.
struct ShapeHit {
  double distance = 0;
  Eigen::Vector3d normal = Eigen::Vector3d::UnitY();
};

/// The nearest crossing with distance in (t_min, t_max) of the ray origin + t direction
/// (|direction| = 1, local frame of `object`) with the object's shape (its shape parameters
/// only: radius, size, height, caps). nullopt when there is none. Pure; any thread.
[[nodiscard]] std::optional<ShapeHit> intersect_shape(const config::SceneObject& object,
                                                      const Eigen::Vector3d& origin,
                                                      const Eigen::Vector3d& direction,
                                                      double t_min, double t_max);

/// The radius of a sphere about the local origin that holds the whole shape (infinite for a
/// plane). Pure; any thread.
[[nodiscard]] double bounding_radius(const config::SceneObject& object);

/// A world ray's nearest surface.
struct SceneHit {
  double distance = 0;
  int object = -1;               // index into Scene::objects
  Eigen::Vector3d point_local;   // where, in the object's local frame
  Eigen::Vector3d normal_world;  // outward unit normal, world frame
};

/// The nearest distance a ray may hit at: surfaces closer than this to the ray origin are not
/// seen (no camera centre sits on a surface).
inline constexpr double kMinHitDistance = 1e-9;

class SceneSnapshot {
 public:
  /// The scene at time_s seconds (every object moved by its motion). `scene` must have passed
  /// config::validate_scene. Any thread.
  SceneSnapshot(const config::Scene& scene, double time_s);

  /// The nearest surface along the ray (|direction| = 1), or nullopt when the ray escapes.
  [[nodiscard]] std::optional<SceneHit> intersect(const Ray& ray) const;

  /// The radiance along the ray: the shaded texture of the nearest surface, or the background.
  [[nodiscard]] config::Color trace(const Ray& ray) const;

  /// The frame of object i at this snapshot's time.
  [[nodiscard]] const config::WorldFromLocal& frame(std::size_t i) const {
    return objects_[i].frame;
  }
  [[nodiscard]] double time_s() const { return time_s_; }
  [[nodiscard]] std::size_t object_count() const { return objects_.size(); }

 private:
  struct Object {
    config::SceneObject shape;
    config::WorldFromLocal frame;
    Eigen::Matrix3d local_from_world;
    double bound = 0;  // bounding radius about frame.position; infinite for a plane
    TextureField texture;
    std::shared_ptr<const BoardPattern> board;  // boards only
  };
  std::vector<Object> objects_;
  config::Color background_;
  config::Light light_;
  double time_s_ = 0;
};

}  // namespace omnicap::drivers::sim
