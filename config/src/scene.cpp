// The Scene value type, its names, motion over time, and reading scene files.

#include "omnicap/config/scene.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <string>

#include <fmt/format.h>
#include <Eigen/Geometry>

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
  constexpr std::size_t kMaxSceneFileBytes = 16u << 20;
  const std::string name = path.string();
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return fail(name, fmt::format("cannot open: {}", std::strerror(errno)));
  std::string text;
  std::string failure;
  struct stat st {};
  if (::fstat(fd, &st) != 0) {
    failure = fmt::format("cannot read: {}", std::strerror(errno));
  } else if (S_ISDIR(st.st_mode)) {
    failure = "cannot read: is a directory, not a scene file";
  }
  char buffer[1 << 16];
  while (failure.empty()) {
    const ssize_t n = ::read(fd, buffer, sizeof buffer);
    if (n < 0) {
      if (errno == EINTR) continue;
      failure = fmt::format("cannot read: {}", std::strerror(errno));
      break;
    }
    if (n == 0) break;
    text.append(buffer, static_cast<std::size_t>(n));
    if (text.size() > kMaxSceneFileBytes) {
      failure = fmt::format("too large for a scene file (over {} MiB)", kMaxSceneFileBytes >> 20);
    }
  }
  ::close(fd);
  if (!failure.empty()) return fail(name, failure);
  return parse_scene(text, name);
}

}  // namespace omnicap::config
