// parse_scene: the scene file's YAML structure (fields, types, shapes), then check_scene for
// values. The generic reading (fields, scalars, locations) is yaml_reader.h's; this file knows
// the scene's fields and its own values (vectors, directions, colors, rotations, textures).

#include <climits>
#include <cmath>
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>
#include <Eigen/Geometry>

#include "board_internal.h"
#include "omnicap/config/scene.h"
#include "omnicap/core/ring_camera.h"
#include "scene_internal.h"
#include "yaml_reader.h"

namespace omnicap::config {
namespace {

using detail::describe;
using detail::Field;
using detail::Fields;
using detail::join;
using detail::list;
using detail::Names;
using detail::text_pos;
using detail::TextPos;

// The fields each map of the format may hold (docs/scene-format.md).
const Names kTopFields = {"scene", "objects"};
const Names kSceneFields = {"name", "background", "light"};
const Names kLightFields = {"ambient", "diffuse", "direction"};
const Names kObjectCommon = {"type", "name", "position", "rotation", "texture", "motion"};
const Names kRotationFields = {"axis", "angle_deg"};
const Names kMotionFields = {"velocity_m_s", "angular_velocity_deg_s"};
const Names kWaveFields = {"direction", "frequency_per_m", "amplitude", "phase_deg"};

Names shape_fields(ShapeKind shape) {
  Names names = kObjectCommon;
  switch (shape) {
    case ShapeKind::sphere:
      names.push_back("radius_m");
      break;
    case ShapeKind::box:
      names.push_back("size_m");
      break;
    case ShapeKind::plane:
      names.push_back("normal");
      break;
    case ShapeKind::disc:
      names.insert(names.end(), {"radius_m", "normal"});
      break;
    case ShapeKind::cylinder:
      names.insert(names.end(), {"radius_m", "height_m", "caps", "axis"});
      break;
    case ShapeKind::board:
      // Its colours are its own (dark and light), not a texture's.
      return {"type", "name", "position", "rotation", "motion", "board", "margin_m", "colors"};
  }
  return names;
}

Names texture_fields(TextureKind kind) {
  switch (kind) {
    case TextureKind::solid:
      return {"type", "color"};
    case TextureKind::stripes:
      return {"type", "colors", "period_m", "direction", "harmonics"};
    case TextureKind::checker:
      return {"type", "colors", "cell_m", "harmonics"};
    case TextureKind::sinusoids:
      return {"type", "colors", "waves"};
    case TextureKind::noise:
      return {"type", "colors", "max_frequency_per_m", "octaves", "seed", "contrast"};
  }
  return {"type"};
}

/// The rotation taking local +Y onto `direction` (unit), the shortest one.
Eigen::Matrix3d rotation_from_y(const Eigen::Vector3d& direction) {
  return Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitY(), direction)
      .normalized()
      .toRotationMatrix();
}

/// The generic reader plus the scene's own values.
class SceneReader : public detail::Reader {
 public:
  explicit SceneReader(std::string_view source) : Reader(source), source_(source) {}

  /// A sequence of 3 numbers, e.g. a position.
  [[nodiscard]] Result<Eigen::Vector3d> vector3(const Field& f,
                                                std::string_view shape = "[x, y, z]") {
    std::vector<double> v;
    OMNICAP_TRY(v, numbers(f, 3, shape));
    return Eigen::Vector3d(v[0], v[1], v[2]);
  }

  /// A direction: 3 numbers, not all zero; normalised.
  [[nodiscard]] Result<Eigen::Vector3d> direction(const Field& f) {
    Eigen::Vector3d d;
    OMNICAP_TRY(d, vector3(f));
    if (!d.allFinite()) return error(f.pos, f.path, "not finite");
    if (!(d.norm() > 0)) return error(f.pos, f.path, "zero vector: a direction needs a length");
    return d.normalized();
  }

  /// A grey level or [r, g, b].
  [[nodiscard]] Result<Color> color(const Field& f) {
    if (f.value.IsScalar()) {
      double grey = 0;
      OMNICAP_TRY(grey, number(f));
      return Color(grey, grey, grey);
    }
    if (f.value.IsSequence() && f.value.size() == 3) return vector3(f, "[r, g, b]");
    return error(f.pos, f.path,
                 fmt::format("expected a color: a grey level or [r, g, b] in [0, 1], got {}",
                             f.value.IsSequence() ? fmt::format("{} numbers", f.value.size())
                                                  : describe(f.value)));
  }

  /// Two colors [A, B].
  [[nodiscard]] Result<std::array<Color, 2>> two_colors(const Field& c) {
    if (!c.value.IsSequence() || c.value.size() != 2) {
      return error(c.pos, c.path,
                   fmt::format("expected a sequence of 2 colors [A, B], got {}",
                               c.value.IsSequence() ? fmt::format("{} colors", c.value.size())
                                                    : describe(c.value)));
    }
    std::array<Color, 2> out;
    for (std::size_t i = 0; i < 2; ++i) OMNICAP_TRY(out[i], color(element(c, i)));
    return out;
  }

  /// A board object's `board`: the board file's fields inline, or the path of a board file
  /// (relative to the scene file's directory), whose own errors come back behind this field.
  [[nodiscard]] Result<Board> board(const Field& f) {
    if (f.value.IsMap()) return detail::read_board(*this, f);
    std::string file;
    if (!f.value.IsScalar()) {
      return error(f.pos, f.path,
                   fmt::format("expected a board (a map with fields {}) or a board file's path, "
                               "got {}",
                               list(detail::kBoardFields), describe(f.value)));
    }
    OMNICAP_TRY(file, string(f));
    std::filesystem::path path(file);
    if (path.is_relative()) path = std::filesystem::path(source_).parent_path() / path;
    auto loaded = load_board_file(path);
    if (!loaded) return error(f.pos, f.path, loaded.error().message());
    return loaded;
  }

  [[nodiscard]] Result<Eigen::Matrix3d> rotation(const Field& f) {
    Fields fields;
    OMNICAP_TRY(fields, map(f, kRotationFields));
    const Field* axis_field = nullptr;
    OMNICAP_TRY(axis_field, required(fields, "axis"));
    const Field* angle_field = nullptr;
    OMNICAP_TRY(angle_field, required(fields, "angle_deg"));
    Eigen::Vector3d axis;
    OMNICAP_TRY(axis, direction(*axis_field));
    double angle = 0;
    OMNICAP_TRY(angle, number(*angle_field));
    if (!std::isfinite(angle)) return error(angle_field->pos, angle_field->path, "not finite");
    return Eigen::AngleAxisd(deg_to_rad(angle), axis).toRotationMatrix();
  }

  [[nodiscard]] Result<Texture> texture(const Field& f) {
    Texture t;
    std::size_t kind = 0;
    OMNICAP_TRY(kind, type_of(f, kTextureNames, "texture"));
    t.kind = kAllTextureKinds[kind];
    Fields fields;
    OMNICAP_TRY(fields,
                map(f, texture_fields(t.kind), fmt::format("a {} texture", to_string(t.kind))));
    if (t.kind == TextureKind::solid) {
      const Field* c = nullptr;
      OMNICAP_TRY(c, required(fields, "color"));
      OMNICAP_TRY(t.colors[0], color(*c));
      t.colors[1] = t.colors[0];
      return t;
    }
    if (const Field* c = fields.find("colors")) OMNICAP_TRY(t.colors, two_colors(*c));
    switch (t.kind) {
      case TextureKind::stripes: {
        const Field* p = nullptr;
        OMNICAP_TRY(p, required(fields, "period_m"));
        OMNICAP_TRY(t.period_m, number(*p));
        if (const Field* d = fields.find("direction")) OMNICAP_TRY(t.direction, direction(*d));
        if (const Field* h = fields.find("harmonics")) {
          OMNICAP_TRY(t.harmonics, integer(*h, 1, kMaxHarmonics));
        }
        break;
      }
      case TextureKind::checker: {
        const Field* p = nullptr;
        OMNICAP_TRY(p, required(fields, "cell_m"));
        OMNICAP_TRY(t.period_m, number(*p));
        if (const Field* h = fields.find("harmonics")) {
          OMNICAP_TRY(t.harmonics, integer(*h, 1, kMaxHarmonics));
        }
        break;
      }
      case TextureKind::sinusoids: {
        const Field* w = nullptr;
        OMNICAP_TRY(w, required(fields, "waves"));
        std::vector<Field> elements;
        OMNICAP_TRY(elements, sequence(*w, "waves"));
        for (const Field& element : elements) {
          Wave wave;
          OMNICAP_TRY(wave, this->wave(element));
          t.waves.push_back(wave);
        }
        break;
      }
      case TextureKind::noise: {
        const Field* m = nullptr;
        OMNICAP_TRY(m, required(fields, "max_frequency_per_m"));
        OMNICAP_TRY(t.max_frequency_per_m, number(*m));
        if (const Field* o = fields.find("octaves"))
          OMNICAP_TRY(t.octaves, integer(*o, 1, kMaxOctaves));
        if (const Field* s = fields.find("seed")) OMNICAP_TRY(t.seed, integer(*s, 0, LLONG_MAX));
        if (const Field* c = fields.find("contrast")) OMNICAP_TRY(t.contrast, number(*c));
        break;
      }
      case TextureKind::solid:
        break;
    }
    return t;
  }

  [[nodiscard]] Result<Wave> wave(const Field& field) {
    Fields fields;
    OMNICAP_TRY(fields, map(field, kWaveFields));
    Wave w;
    const Field* d = nullptr;
    OMNICAP_TRY(d, required(fields, "direction"));
    OMNICAP_TRY(w.direction, direction(*d));
    const Field* f = nullptr;
    OMNICAP_TRY(f, required(fields, "frequency_per_m"));
    OMNICAP_TRY(w.frequency_per_m, number(*f));
    const Field* a = nullptr;
    OMNICAP_TRY(a, required(fields, "amplitude"));
    OMNICAP_TRY(w.amplitude, number(*a));
    if (const Field* p = fields.find("phase_deg")) {
      double phase = 0;
      OMNICAP_TRY(phase, number(*p));
      w.phase_rad = deg_to_rad(phase);
    }
    return w;
  }

  [[nodiscard]] Result<Motion> motion(const Field& f) {
    Fields fields;
    OMNICAP_TRY(fields, map(f, kMotionFields));
    Motion m;
    if (const Field* v = fields.find("velocity_m_s")) OMNICAP_TRY(m.velocity_m_s, vector3(*v));
    if (const Field* w = fields.find("angular_velocity_deg_s")) {
      Eigen::Vector3d deg;
      OMNICAP_TRY(deg, vector3(*w));
      m.angular_velocity_rad_s = deg * (kPi / 180.0);
    }
    return m;
  }

  [[nodiscard]] Result<SceneObject> object(const Field& field) {
    SceneObject o;
    std::size_t kind = 0;
    OMNICAP_TRY(kind, type_of(field, kShapeNames, "object"));
    o.shape = kAllShapeKinds[kind];
    Fields fields;
    OMNICAP_TRY(fields, map(field, shape_fields(o.shape), fmt::format("a {}", to_string(o.shape))));

    if (const Field* n = fields.find("name")) OMNICAP_TRY(o.name, string(*n));
    if (const Field* p = fields.find("position")) OMNICAP_TRY(o.position, vector3(*p));

    const Field* rotation_field = fields.find("rotation");
    const Field* axis_field = fields.find(o.shape == ShapeKind::cylinder ? "axis" : "normal");
    if (rotation_field && axis_field) {
      const Field* later = rotation_field->pos.line > axis_field->pos.line ||
                                   (rotation_field->pos.line == axis_field->pos.line &&
                                    rotation_field->pos.column > axis_field->pos.column)
                               ? rotation_field
                               : axis_field;
      return error(later->pos, later->path,
                   fmt::format("give either rotation or {}, not both", axis_field->name));
    }
    if (rotation_field) OMNICAP_TRY(o.rotation, rotation(*rotation_field));
    if (axis_field) {
      Eigen::Vector3d d;
      OMNICAP_TRY(d, direction(*axis_field));
      o.rotation = rotation_from_y(d);
      // Later checks on the rotation point at the field it came from.
      locations.set(join(field.path, "rotation"), axis_field->pos);
    }

    switch (o.shape) {
      case ShapeKind::sphere:
      case ShapeKind::disc:
      case ShapeKind::cylinder: {
        const Field* r = nullptr;
        OMNICAP_TRY(r, required(fields, "radius_m"));
        OMNICAP_TRY(o.radius, number(*r));
        break;
      }
      case ShapeKind::box: {
        const Field* s = nullptr;
        OMNICAP_TRY(s, required(fields, "size_m"));
        OMNICAP_TRY(o.size, vector3(*s, "[sx, sy, sz]"));
        break;
      }
      case ShapeKind::plane:
        break;
      case ShapeKind::board: {
        const Field* b = nullptr;
        OMNICAP_TRY(b, required(fields, "board"));
        OMNICAP_TRY(o.board, board(*b));
        if (const Field* m = fields.find("margin_m")) {
          double margin = 0;
          OMNICAP_TRY(margin, number(*m));
          o.margin_m = margin;
        }
        if (const Field* c = fields.find("colors")) OMNICAP_TRY(o.board_colors, two_colors(*c));
        break;
      }
    }
    if (o.shape == ShapeKind::cylinder) {
      const Field* h = nullptr;
      OMNICAP_TRY(h, required(fields, "height_m"));
      OMNICAP_TRY(o.height, number(*h));
      if (const Field* c = fields.find("caps")) OMNICAP_TRY(o.caps, boolean(*c));
    }
    if (const Field* t = fields.find("texture")) OMNICAP_TRY(o.texture, texture(*t));
    if (const Field* m = fields.find("motion")) OMNICAP_TRY(o.motion, motion(*m));
    return o;
  }

  [[nodiscard]] Result<Scene> scene(const Field& root) {
    Fields top;
    OMNICAP_TRY(top, map(root, kTopFields));
    Scene s;

    const Field* scene_field = nullptr;
    OMNICAP_TRY(scene_field, required(top, "scene"));
    Fields scene_fields;
    OMNICAP_TRY(scene_fields, map(*scene_field, kSceneFields));
    const Field* name = nullptr;
    OMNICAP_TRY(name, required(scene_fields, "name"));
    OMNICAP_TRY(s.name, string(*name));
    if (const Field* b = scene_fields.find("background")) OMNICAP_TRY(s.background, color(*b));
    if (const Field* l = scene_fields.find("light")) {
      Fields light;
      OMNICAP_TRY(light, map(*l, kLightFields));
      if (const Field* a = light.find("ambient")) OMNICAP_TRY(s.light.ambient, number(*a));
      if (const Field* d = light.find("diffuse")) OMNICAP_TRY(s.light.diffuse, number(*d));
      if (const Field* d = light.find("direction")) OMNICAP_TRY(s.light.direction, direction(*d));
    }

    const Field* objects = nullptr;
    OMNICAP_TRY(objects, required(top, "objects"));
    // Counted before the elements are read: too many is refused without reading them.
    if (objects->value.IsSequence() && objects->value.size() > kMaxSceneObjects) {
      return error(objects->pos, objects->path,
                   fmt::format("{} objects; at most {}", objects->value.size(), kMaxSceneObjects));
    }
    std::vector<Field> elements;
    OMNICAP_TRY(elements, sequence(*objects, "objects"));
    for (const Field& element : elements) {
      SceneObject o;
      OMNICAP_TRY(o, object(element));
      s.objects.push_back(std::move(o));
    }
    return s;
  }

 private:
  static inline const Names kShapeNames = {"sphere", "box", "plane", "disc", "cylinder", "board"};
  static inline const Names kTextureNames = {"solid", "stripes", "checker", "sinusoids", "noise"};

  /// The `type` field of the map in `f`, as an index into `names`; read before the other fields
  /// because it decides which of them are allowed.
  [[nodiscard]] Result<std::size_t> type_of(const Field& f, const Names& names,
                                            std::string_view what) {
    if (!f.value.IsMap()) {
      return error(
          f.pos, f.path,
          fmt::format("expected a map describing {} {} (with a field 'type': {}), got {}",
                      what == "object" ? "an" : "a", what, list(names), describe(f.value)));
    }
    for (const auto& entry : f.value) {
      const YAML::Node key = entry.first;
      if (!key.IsScalar() || key.Scalar() != "type") continue;
      const YAML::Node value = entry.second;
      const TextPos key_pos = text_pos(key.Mark(), f.pos);
      const TextPos value_pos = value.IsNull() ? key_pos : text_pos(value.Mark(), key_pos);
      const Field type{"type", value, value_pos, join(f.path, "type")};
      return choice(type, names, fmt::format("{} type", what));
    }
    return error(f.pos, join(f.path, "type"),
                 fmt::format("missing required field 'type' (one of {})", list(names)));
  }

  std::string_view source_;
};

}  // namespace

Result<Scene> parse_scene(std::string_view yaml_text, std::string_view source_name) {
  SceneReader reader(source_name);
  Field root;
  OMNICAP_TRY(root, reader.document(yaml_text, "scene", kTopFields));
  auto scene = reader.scene(root);
  if (!scene) return scene;
  if (auto valid = detail::check_scene(*scene, reader.locations, source_name); !valid) {
    return tl::unexpected(valid.error());
  }
  return scene;
}

}  // namespace omnicap::config
