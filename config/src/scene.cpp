// The Scene value type, its names, motion over time, and reading scene files.

#include "omnicap/config/scene.h"

#include <string>

#include <fmt/format.h>
#include <Eigen/Geometry>

#include "config_file.h"
#include "scene_internal.h"

namespace omnicap::config {

std::string_view to_string(TextureKind kind) {
  switch (kind) {
    case TextureKind::solid:
      return "solid";
    case TextureKind::stripes:
      return "stripes";
    case TextureKind::checker:
      return "checker";
    case TextureKind::sinusoids:
      return "sinusoids";
    case TextureKind::noise:
      return "noise";
  }
  return "?";
}

std::string_view to_string(ShapeKind kind) {
  switch (kind) {
    case ShapeKind::sphere:
      return "sphere";
    case ShapeKind::box:
      return "box";
    case ShapeKind::plane:
      return "plane";
    case ShapeKind::disc:
      return "disc";
    case ShapeKind::cylinder:
      return "cylinder";
    case ShapeKind::board:
      return "board";
  }
  return "?";
}

WorldFromLocal SceneObject::at_time(double time_s) const {
  WorldFromLocal out{rotation, position + time_s * motion.velocity_m_s};
  const Eigen::Vector3d turn = time_s * motion.angular_velocity_rad_s;
  if (const double angle = turn.norm(); angle > 0) {
    out.rotation = Eigen::AngleAxisd(angle, turn / angle).toRotationMatrix() * rotation;
  }
  return out;
}

int Scene::object_index(std::string_view object_name) const {
  for (std::size_t i = 0; i < objects.size(); ++i) {
    if (objects[i].name == object_name) return static_cast<int>(i);
  }
  return -1;
}

Result<void> validate_scene(const Scene& scene, std::string_view source_name) {
  return detail::check_scene(scene, detail::Locations{}, source_name);
}

Result<Scene> load_scene_file(const std::filesystem::path& path) {
  auto text = detail::read_config_file(path, "scene file");
  if (!text) return tl::unexpected(text.error());
  return parse_scene(*text, path.string());
}

}  // namespace omnicap::config
