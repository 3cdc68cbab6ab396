// The value checks shared by parse_scene and validate_scene.

#include <cctype>
#include <cmath>
#include <string>
#include <unordered_map>
#include <utility>

#include <fmt/format.h>
#include <Eigen/Dense>

#include "board_internal.h"
#include "scene_internal.h"

namespace omnicap::config::detail {
namespace {

constexpr double kRotationToleranceScene = 1e-6;

class Checker : public LocatedChecker {
 public:
  using LocatedChecker::LocatedChecker;

  /// Finite and in (0, kMaxSceneExtentM].
  [[nodiscard]] Result<void> length(const std::string& path, double value) const {
    if (auto r = finite(path, value); !r) return r;
    if (!(value > 0)) return error(path, fmt::format("must be positive, got {}", value));
    if (value > kMaxSceneExtentM) {
      return error(path,
                   fmt::format("absurd length {} m (at most {:g} m)", value, kMaxSceneExtentM));
    }
    return {};
  }

  [[nodiscard]] Result<void> vector(const std::string& path, const Eigen::Vector3d& v) const {
    for (int i = 0; i < 3; ++i) {
      if (auto r = finite(fmt::format("{}[{}]", path, i), v[i]); !r) return r;
    }
    return {};
  }

  [[nodiscard]] Result<void> direction(const std::string& path, const Eigen::Vector3d& v) const {
    if (auto r = vector(path, v); !r) return r;
    if (!(v.norm() > 0)) return error(path, "zero vector: a direction needs a length");
    return {};
  }

  [[nodiscard]] Result<void> color(const std::string& path, const Color& c) const {
    for (int i = 0; i < 3; ++i) {
      const std::string p = fmt::format("{}[{}]", path, i);
      if (auto r = finite(p, c[i]); !r) return r;
      if (!(c[i] >= 0 && c[i] <= 1)) {
        return error(p, fmt::format("color component must be in [0, 1], got {}", c[i]));
      }
    }
    return {};
  }

  [[nodiscard]] Result<void> name(const std::string& path, const std::string& text) const {
    if (text.empty()) return error(path, "empty name; use [A-Za-z0-9_-]+");
    for (const char ch : text) {
      const auto u = static_cast<unsigned char>(ch);
      if (!(std::isalnum(u) || ch == '_' || ch == '-') || u >= 0x80) {
        return error(path, fmt::format("malformed name '{}': use only [A-Za-z0-9_-]", text));
      }
    }
    if (text.size() > kMaxIdLength) {
      return error(path, fmt::format("name longer than {} characters", kMaxIdLength));
    }
    return {};
  }

  [[nodiscard]] Result<void> texture(const Texture& t, const std::string& p) const {
    if (to_string(t.kind) == "?") {
      return error(p + ".type",
                   fmt::format("unknown texture type (value {})", static_cast<int>(t.kind)));
    }
    if (t.kind == TextureKind::solid) return color(p + ".color", t.colors[0]);
    for (std::size_t i = 0; i < 2; ++i) {
      if (auto r = color(fmt::format("{}.colors[{}]", p, i), t.colors[i]); !r) return r;
    }
    switch (t.kind) {
      case TextureKind::stripes:
      case TextureKind::checker: {
        const std::string period = p + (t.kind == TextureKind::stripes ? ".period_m" : ".cell_m");
        if (auto r = length(period, t.period_m); !r) return r;
        if (t.kind == TextureKind::stripes) {
          if (auto r = direction(p + ".direction", t.direction); !r) return r;
        }
        if (t.harmonics < 1 || t.harmonics > kMaxHarmonics) {
          return error(p + ".harmonics", fmt::format("must be an integer in [1, {}], got {}",
                                                     kMaxHarmonics, t.harmonics));
        }
        return {};
      }
      case TextureKind::sinusoids: {
        if (t.waves.empty()) {
          return error(p + ".waves", "no waves; a sinusoids texture needs at least one");
        }
        if (t.waves.size() > kMaxWaves) {
          return error(p + ".waves",
                       fmt::format("{} waves; at most {}", t.waves.size(), kMaxWaves));
        }
        for (std::size_t i = 0; i < t.waves.size(); ++i) {
          const Wave& w = t.waves[i];
          const std::string wp = fmt::format("{}.waves[{}]", p, i);
          if (auto r = direction(wp + ".direction", w.direction); !r) return r;
          if (auto r = finite(wp + ".frequency_per_m", w.frequency_per_m); !r) return r;
          if (!(w.frequency_per_m >= 0)) {
            return error(wp + ".frequency_per_m",
                         fmt::format("must not be negative, got {}", w.frequency_per_m));
          }
          if (auto r = finite(wp + ".amplitude", w.amplitude); !r) return r;
          if (auto r = finite(wp + ".phase_deg", w.phase_rad); !r) return r;
        }
        return {};
      }
      case TextureKind::noise: {
        if (auto r = finite(p + ".max_frequency_per_m", t.max_frequency_per_m); !r) return r;
        if (!(t.max_frequency_per_m > 0)) {
          return error(p + ".max_frequency_per_m",
                       fmt::format("must be positive, got {}", t.max_frequency_per_m));
        }
        if (t.octaves < 1 || t.octaves > kMaxOctaves) {
          return error(p + ".octaves", fmt::format("must be an integer in [1, {}], got {}",
                                                   kMaxOctaves, t.octaves));
        }
        if (auto r = finite(p + ".contrast", t.contrast); !r) return r;
        if (!(t.contrast >= 0)) {
          return error(p + ".contrast", fmt::format("must not be negative, got {}", t.contrast));
        }
        return {};
      }
      case TextureKind::solid:
        break;
    }
    return {};
  }

  [[nodiscard]] Result<void> object(const SceneObject& o, const std::string& p) const {
    if (to_string(o.shape) == "?") {
      return error(p + ".type",
                   fmt::format("unknown object type (value {})", static_cast<int>(o.shape)));
    }
    if (!o.name.empty()) {
      if (auto r = name(p + ".name", o.name); !r) return r;
    }
    if (auto r = vector(p + ".position", o.position); !r) return r;
    if (o.position.norm() > kMaxSceneExtentM) {
      return error(p + ".position", fmt::format("absurd position, {} m from the origin (at most "
                                                "{:g} m)",
                                                o.position.norm(), kMaxSceneExtentM));
    }
    const Eigen::Matrix3d& R = o.rotation;
    if (!R.allFinite()) return error(p + ".rotation", "not finite");
    const double orthogonality = (R.transpose() * R - Eigen::Matrix3d::Identity()).norm();
    if (orthogonality > kRotationToleranceScene ||
        !(std::abs(R.determinant() - 1) <= kRotationToleranceScene)) {
      return error(p + ".rotation", fmt::format("not a rotation (det = {:.2f})", R.determinant()));
    }
    switch (o.shape) {
      case ShapeKind::sphere:
      case ShapeKind::disc:
      case ShapeKind::cylinder:
        if (auto r = length(p + ".radius_m", o.radius); !r) return r;
        break;
      case ShapeKind::box:
        for (int i = 0; i < 3; ++i) {
          if (auto r = length(fmt::format("{}.size_m[{}]", p, i), o.size[i]); !r) return r;
        }
        break;
      case ShapeKind::plane:
        break;
      case ShapeKind::board: {
        // The board's own fields are checked by check_scene (they need the text's locations).
        const std::string margin = p + ".margin_m";
        if (auto r = finite(margin, o.board_margin_m()); !r) return r;
        if (!(o.board_margin_m() >= 0 && o.board_margin_m() <= kMaxSceneExtentM)) {
          return error(margin, fmt::format("must be in [0, {:g}] m, got {}", kMaxSceneExtentM,
                                           o.board_margin_m()));
        }
        for (std::size_t i = 0; i < 2; ++i) {
          if (auto r = color(fmt::format("{}.colors[{}]", p, i), o.board_colors[i]); !r) return r;
        }
        break;
      }
    }
    if (o.shape == ShapeKind::cylinder) {
      if (auto r = length(p + ".height_m", o.height); !r) return r;
    }
    if (auto r = texture(o.texture, p + ".texture"); !r) return r;
    if (auto r = vector(p + ".motion.velocity_m_s", o.motion.velocity_m_s); !r) return r;
    if (auto r = vector(p + ".motion.angular_velocity_deg_s", o.motion.angular_velocity_rad_s);
        !r) {
      return r;
    }
    return {};
  }
};

}  // namespace

Result<void> check_scene(const Scene& scene, const Locations& locations, std::string_view source) {
  const Checker check(locations, source);
  if (auto why = name_problem(scene.name, "scene")) {
    return check.error("scene.name", std::move(*why));
  }
  if (auto r = check.color("scene.background", scene.background); !r) return r;
  for (const auto& [name, value] :
       {std::pair{"ambient", scene.light.ambient}, std::pair{"diffuse", scene.light.diffuse}}) {
    const std::string path = fmt::format("scene.light.{}", name);
    if (auto r = check.finite(path, value); !r) return r;
    if (!(value >= 0)) return check.error(path, fmt::format("must not be negative, got {}", value));
  }
  if (auto r = check.direction("scene.light.direction", scene.light.direction); !r) return r;

  if (scene.objects.size() > kMaxSceneObjects) {
    return check.error(
        "objects", fmt::format("{} objects; at most {}", scene.objects.size(), kMaxSceneObjects));
  }
  std::unordered_map<std::string_view, std::size_t> first_with_name;
  for (std::size_t i = 0; i < scene.objects.size(); ++i) {
    const SceneObject& o = scene.objects[i];
    const std::string p = fmt::format("objects[{}]", i);
    if (auto r = check.object(o, p); !r) return r;
    if (o.shape == ShapeKind::board) {
      if (auto r = check_board(o.board, locations, source, p + ".board."); !r) return r;
    }
    if (o.name.empty()) continue;
    if (const auto [it, inserted] = first_with_name.emplace(o.name, i); !inserted) {
      return check.error(p + ".name", fmt::format("duplicate name '{}' (also objects[{}].name)",
                                                  o.name, it->second));
    }
  }
  return {};
}

}  // namespace omnicap::config::detail
