// parse_scene: the scene file's YAML structure (fields, types, shapes), then check_scene for
// values. As in rig_parse.cpp, yaml-cpp is used only through calls that do not throw (type
// queries, iteration, Scalar, Tag, Mark); its parser's exceptions are caught at the top.

#include <algorithm>
#include <cctype>
#include <charconv>
#include <climits>
#include <cmath>
#include <initializer_list>
#include <string>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>
#include <Eigen/Geometry>

#include "omnicap/config/scene.h"
#include "omnicap/core/ring_camera.h"
#include "scene_internal.h"

// Assigns the value of a Result expression to `lhs`, or returns its error from the function.
#define SCENE_TRY(lhs, expr)                                      \
  do {                                                            \
    auto scene_try_result = (expr);                               \
    if (!scene_try_result) {                                      \
      return tl::unexpected(std::move(scene_try_result).error()); \
    }                                                             \
    lhs = std::move(*scene_try_result);                           \
  } while (false)

namespace omnicap::config {
namespace {

using detail::Locations;
using detail::TextPos;
using Names = std::vector<std::string_view>;

TextPos text_pos(const YAML::Mark& mark, TextPos fallback) {
  if (mark.is_null() || mark.line < 0 || mark.column < 0) return fallback;
  return {mark.line + 1, mark.column + 1};
}

std::string join(const std::string& prefix, std::string_view name) {
  return prefix.empty() ? std::string(name) : fmt::format("{}.{}", prefix, name);
}

std::string list(const Names& names) {
  std::string out;
  for (const std::string_view n : names) {
    if (!out.empty()) out += ", ";
    out += n;
  }
  return out;
}

/// How a value looks, for "expected X, got Y".
std::string describe(const YAML::Node& node) {
  switch (node.Type()) {
    case YAML::NodeType::Null:
      return "an empty value";
    case YAML::NodeType::Scalar:
      if (node.Tag() == "!") return fmt::format("the string \"{}\"", node.Scalar());
      if (node.Tag() != "?") return fmt::format("'{}' tagged {}", node.Scalar(), node.Tag());
      return fmt::format("'{}'", node.Scalar());
    case YAML::NodeType::Sequence:
      return "a sequence";
    case YAML::NodeType::Map:
      return "a map";
    case YAML::NodeType::Undefined:
      break;
  }
  return "an undefined value";
}

std::string lowercase(std::string_view s) {
  std::string out(s);
  for (char& ch : out) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
  return out;
}

/// Levenshtein distance, for "did you mean".
std::size_t edit_distance(std::string_view a, std::string_view b) {
  std::vector<std::size_t> row(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    std::size_t diagonal = row[0];
    row[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const std::size_t up = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diagonal + (a[i - 1] == b[j - 1] ? 0 : 1)});
      diagonal = up;
    }
  }
  return row[b.size()];
}

/// " (did you mean 'x'?)" for the closest allowed name, or nothing.
std::string suggestion(std::string_view name, const Names& allowed) {
  std::string_view best;
  std::size_t best_distance = 3;
  const std::string lower = lowercase(name);
  for (const std::string_view a : allowed) {
    const std::string candidate = lowercase(a);
    const std::size_t d = (candidate.starts_with(lower) || lower.starts_with(candidate))
                              ? (candidate == lower ? 0 : 1)
                              : edit_distance(lower, candidate);
    if (d < best_distance) {
      best = a;
      best_distance = d;
    }
  }
  return best.empty() ? std::string() : fmt::format(" (did you mean '{}'?)", best);
}

/// One field of a map: its value and where it is (the value's position, or the key's where the
/// value is empty).
struct Field {
  std::string_view name;
  YAML::Node value;
  TextPos pos;
  std::string path;
};

/// The fields of one map, checked for unknown and duplicate names.
struct Fields {
  TextPos pos;  // of the map itself: where a missing field is reported
  std::string path;
  std::vector<Field> fields;

  [[nodiscard]] const Field* find(std::string_view name) const {
    for (const Field& f : fields) {
      if (f.name == name) return &f;
    }
    return nullptr;
  }
};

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

class Reader {
 public:
  explicit Reader(std::string_view source) : source_(source) {}

  Locations locations;

  [[nodiscard]] tl::unexpected<Error> error(TextPos pos, std::string_view path,
                                            std::string reason) const {
    std::string where = fmt::format("{}:{}:{}", source_, pos.line, pos.column);
    if (!path.empty()) where += fmt::format(": {}", path);
    return fail(std::move(where), std::move(reason));
  }

  /// The fields of the map `node` at `pos`; `allowed` lists every name it may hold; `what`
  /// ("a sphere") says whose fields they are in the unknown-field message.
  [[nodiscard]] Result<Fields> map(const YAML::Node& node, TextPos pos, const std::string& path,
                                   const Names& allowed, std::string_view what = {}) {
    if (!node.IsMap()) {
      return error(
          pos, path,
          fmt::format("expected a map with fields {}, got {}", list(allowed), describe(node)));
    }
    locations.set(path, pos);
    Fields out{pos, path, {}};
    std::vector<TextPos> key_positions;
    for (const auto& entry : node) {
      const YAML::Node key = entry.first;
      const TextPos key_pos = text_pos(key.Mark(), pos);
      if (!key.IsScalar()) {
        return error(key_pos, path,
                     fmt::format("a field name must be a string, got {}", describe(key)));
      }
      const std::string& name = key.Scalar();
      const auto known = std::find(allowed.begin(), allowed.end(), name);
      if (known == allowed.end()) {
        return error(key_pos, join(path, name),
                     fmt::format("unknown field '{}'{}; expected one of {}{}", name,
                                 what.empty() ? std::string() : fmt::format(" for {}", what),
                                 list(allowed), suggestion(name, allowed)));
      }
      if (const Field* first = out.find(name)) {
        const auto index = static_cast<std::size_t>(first - out.fields.data());
        return error(key_pos, first->path,
                     fmt::format("duplicate field '{}' (first given at line {})", name,
                                 key_positions[index].line));
      }
      const YAML::Node value = entry.second;
      const TextPos value_pos = value.IsNull() ? key_pos : text_pos(value.Mark(), key_pos);
      std::string field_path = join(path, *known);
      locations.set(field_path, value_pos);
      out.fields.push_back(Field{*known, value, value_pos, std::move(field_path)});
      key_positions.push_back(key_pos);
    }
    return out;
  }

  [[nodiscard]] Result<const Field*> required(const Fields& fields, std::string_view name) const {
    if (const Field* f = fields.find(name)) return f;
    return error(fields.pos, join(fields.path, name),
                 fmt::format("missing required field '{}'", name));
  }

  [[nodiscard]] Result<double> number(const YAML::Node& node, TextPos pos,
                                      const std::string& path) const {
    double value = 0;
    if (!is_plain_number_scalar(node) || !detail::parse_yaml_float(node.Scalar(), value)) {
      return error(pos, path, fmt::format("expected a number, got {}", describe(node)));
    }
    return value;
  }
  [[nodiscard]] Result<double> number(const Field& f) const {
    return number(f.value, f.pos, f.path);
  }

  [[nodiscard]] Result<long long> integer(const Field& f, long long lo, long long hi) const {
    if (!is_plain_number_scalar(f.value)) {
      return error(f.pos, f.path, fmt::format("expected an integer, got {}", describe(f.value)));
    }
    std::string_view text = f.value.Scalar();
    if (text.starts_with('+')) text.remove_prefix(1);
    long long value = 0;
    const char* const end = text.data() + text.size();
    const auto [ptr, ec] = std::from_chars(text.data(), end, value);
    if (ptr != end || text.empty() || ec == std::errc::invalid_argument) {
      return error(f.pos, f.path, fmt::format("expected an integer, got {}", describe(f.value)));
    }
    if (ec == std::errc::result_out_of_range || value < lo || value > hi) {
      return error(f.pos, f.path,
                   fmt::format("must be an integer in [{}, {}], got {}", lo, hi, f.value.Scalar()));
    }
    return value;
  }

  [[nodiscard]] Result<bool> boolean(const Field& f) const {
    if (f.value.IsScalar() && f.value.Tag() == "?") {
      const std::string& s = f.value.Scalar();
      if (s == "true" || s == "True" || s == "TRUE") return true;
      if (s == "false" || s == "False" || s == "FALSE") return false;
    }
    return error(f.pos, f.path, fmt::format("expected true or false, got {}", describe(f.value)));
  }

  /// A scalar's text; a plain scalar that YAML reads as a number, bool or null is refused.
  [[nodiscard]] Result<std::string> string(const Field& f) const {
    if (!f.value.IsScalar()) {
      return error(f.pos, f.path, fmt::format("expected a string, got {}", describe(f.value)));
    }
    if (f.value.Tag() == "?" && detail::plain_scalar_is_not_string(f.value.Scalar())) {
      return error(
          f.pos, f.path,
          fmt::format("expected a string, got {}; quote it (\"{}\") if it is meant as text",
                      describe(f.value), f.value.Scalar()));
    }
    return f.value.Scalar();
  }

  /// One of `names` (the text of enum values), as its index.
  [[nodiscard]] Result<std::size_t> choice(const Field& f, const Names& names,
                                           std::string_view what) const {
    std::string text;
    SCENE_TRY(text, string(f));
    for (std::size_t i = 0; i < names.size(); ++i) {
      if (names[i] == text) return i;
    }
    return error(f.pos, f.path,
                 fmt::format("unknown {} '{}'; expected one of {}{}", what, text, list(names),
                             suggestion(text, names)));
  }

  /// A sequence of 3 numbers, e.g. a position.
  [[nodiscard]] Result<Eigen::Vector3d> vector3(const YAML::Node& node, TextPos pos,
                                                const std::string& path,
                                                std::string_view shape = "[x, y, z]") {
    if (!node.IsSequence()) {
      return error(
          pos, path,
          fmt::format("expected a sequence of 3 numbers {}, got {}", shape, describe(node)));
    }
    if (node.size() != 3) {
      return error(pos, path, fmt::format("expected 3 numbers {}, got {}", shape, node.size()));
    }
    locations.set(path, pos);
    Eigen::Vector3d out;
    for (std::size_t i = 0; i < 3; ++i) {
      const YAML::Node element = node[i];
      const TextPos element_pos = element.IsNull() ? pos : text_pos(element.Mark(), pos);
      const std::string element_path = fmt::format("{}[{}]", path, i);
      locations.set(element_path, element_pos);
      SCENE_TRY(out[static_cast<int>(i)], number(element, element_pos, element_path));
    }
    return out;
  }
  [[nodiscard]] Result<Eigen::Vector3d> vector3(const Field& f,
                                                std::string_view shape = "[x, y, z]") {
    return vector3(f.value, f.pos, f.path, shape);
  }

  /// A direction: 3 numbers, not all zero; normalised.
  [[nodiscard]] Result<Eigen::Vector3d> direction(const Field& f) {
    Eigen::Vector3d d;
    SCENE_TRY(d, vector3(f));
    if (!d.allFinite()) return error(f.pos, f.path, "not finite");
    if (!(d.norm() > 0)) return error(f.pos, f.path, "zero vector: a direction needs a length");
    return d.normalized();
  }

  /// A grey level or [r, g, b].
  [[nodiscard]] Result<Color> color(const YAML::Node& node, TextPos pos, const std::string& path) {
    if (node.IsScalar()) {
      double grey = 0;
      SCENE_TRY(grey, number(node, pos, path));
      return Color(grey, grey, grey);
    }
    if (node.IsSequence() && node.size() == 3) return vector3(node, pos, path, "[r, g, b]");
    return error(
        pos, path,
        fmt::format("expected a color: a grey level or [r, g, b] in [0, 1], got {}",
                    node.IsSequence() ? fmt::format("{} numbers", node.size()) : describe(node)));
  }

  [[nodiscard]] Result<Eigen::Matrix3d> rotation(const Field& f) {
    Fields fields;
    SCENE_TRY(fields, map(f.value, f.pos, f.path, kRotationFields));
    const Field* axis_field = nullptr;
    SCENE_TRY(axis_field, required(fields, "axis"));
    const Field* angle_field = nullptr;
    SCENE_TRY(angle_field, required(fields, "angle_deg"));
    Eigen::Vector3d axis;
    SCENE_TRY(axis, direction(*axis_field));
    double angle = 0;
    SCENE_TRY(angle, number(*angle_field));
    if (!std::isfinite(angle)) return error(angle_field->pos, angle_field->path, "not finite");
    return Eigen::AngleAxisd(deg_to_rad(angle), axis).toRotationMatrix();
  }

  [[nodiscard]] Result<Texture> texture(const Field& f) {
    Texture t;
    std::size_t kind = 0;
    SCENE_TRY(kind, type_of(f.value, f.pos, f.path, kTextureNames, "texture"));
    t.kind = kAllTextureKinds[kind];
    Fields fields;
    SCENE_TRY(fields, map(f.value, f.pos, f.path, texture_fields(t.kind),
                          fmt::format("a {} texture", to_string(t.kind))));
    if (t.kind == TextureKind::solid) {
      const Field* c = nullptr;
      SCENE_TRY(c, required(fields, "color"));
      SCENE_TRY(t.colors[0], color(c->value, c->pos, c->path));
      t.colors[1] = t.colors[0];
      return t;
    }
    if (const Field* c = fields.find("colors")) {
      if (!c->value.IsSequence() || c->value.size() != 2) {
        return error(c->pos, c->path,
                     fmt::format("expected a sequence of 2 colors [A, B], got {}",
                                 c->value.IsSequence() ? fmt::format("{} colors", c->value.size())
                                                       : describe(c->value)));
      }
      locations.set(c->path, c->pos);
      for (std::size_t i = 0; i < 2; ++i) {
        const YAML::Node element = c->value[i];
        const TextPos pos = element.IsNull() ? c->pos : text_pos(element.Mark(), c->pos);
        const std::string path = fmt::format("{}[{}]", c->path, i);
        locations.set(path, pos);
        SCENE_TRY(t.colors[i], color(element, pos, path));
      }
    }
    switch (t.kind) {
      case TextureKind::stripes: {
        const Field* p = nullptr;
        SCENE_TRY(p, required(fields, "period_m"));
        SCENE_TRY(t.period_m, number(*p));
        if (const Field* d = fields.find("direction")) SCENE_TRY(t.direction, direction(*d));
        if (const Field* h = fields.find("harmonics")) {
          SCENE_TRY(t.harmonics, integer(*h, 1, kMaxHarmonics));
        }
        break;
      }
      case TextureKind::checker: {
        const Field* p = nullptr;
        SCENE_TRY(p, required(fields, "cell_m"));
        SCENE_TRY(t.period_m, number(*p));
        if (const Field* h = fields.find("harmonics")) {
          SCENE_TRY(t.harmonics, integer(*h, 1, kMaxHarmonics));
        }
        break;
      }
      case TextureKind::sinusoids: {
        const Field* w = nullptr;
        SCENE_TRY(w, required(fields, "waves"));
        if (!w->value.IsSequence()) {
          return error(w->pos, w->path,
                       fmt::format("expected a sequence of waves, got {}", describe(w->value)));
        }
        locations.set(w->path, w->pos);
        for (std::size_t i = 0; i < w->value.size(); ++i) {
          const YAML::Node element = w->value[i];
          const TextPos pos = element.IsNull() ? w->pos : text_pos(element.Mark(), w->pos);
          Wave wave;
          SCENE_TRY(wave, this->wave(element, pos, fmt::format("{}[{}]", w->path, i)));
          t.waves.push_back(wave);
        }
        break;
      }
      case TextureKind::noise: {
        const Field* m = nullptr;
        SCENE_TRY(m, required(fields, "max_frequency_per_m"));
        SCENE_TRY(t.max_frequency_per_m, number(*m));
        if (const Field* o = fields.find("octaves"))
          SCENE_TRY(t.octaves, integer(*o, 1, kMaxOctaves));
        if (const Field* s = fields.find("seed")) SCENE_TRY(t.seed, integer(*s, 0, LLONG_MAX));
        if (const Field* c = fields.find("contrast")) SCENE_TRY(t.contrast, number(*c));
        break;
      }
      case TextureKind::solid:
        break;
    }
    return t;
  }

  [[nodiscard]] Result<Wave> wave(const YAML::Node& node, TextPos pos, const std::string& path) {
    Fields fields;
    SCENE_TRY(fields, map(node, pos, path, kWaveFields));
    Wave w;
    const Field* d = nullptr;
    SCENE_TRY(d, required(fields, "direction"));
    SCENE_TRY(w.direction, direction(*d));
    const Field* f = nullptr;
    SCENE_TRY(f, required(fields, "frequency_per_m"));
    SCENE_TRY(w.frequency_per_m, number(*f));
    const Field* a = nullptr;
    SCENE_TRY(a, required(fields, "amplitude"));
    SCENE_TRY(w.amplitude, number(*a));
    if (const Field* p = fields.find("phase_deg")) {
      double phase = 0;
      SCENE_TRY(phase, number(*p));
      w.phase_rad = deg_to_rad(phase);
    }
    return w;
  }

  [[nodiscard]] Result<Motion> motion(const Field& f) {
    Fields fields;
    SCENE_TRY(fields, map(f.value, f.pos, f.path, kMotionFields));
    Motion m;
    if (const Field* v = fields.find("velocity_m_s")) SCENE_TRY(m.velocity_m_s, vector3(*v));
    if (const Field* w = fields.find("angular_velocity_deg_s")) {
      Eigen::Vector3d deg;
      SCENE_TRY(deg, vector3(*w));
      m.angular_velocity_rad_s = deg * (kPi / 180.0);
    }
    return m;
  }

  [[nodiscard]] Result<SceneObject> object(const YAML::Node& node, TextPos pos,
                                           const std::string& path) {
    SceneObject o;
    std::size_t kind = 0;
    SCENE_TRY(kind, type_of(node, pos, path, kShapeNames, "object"));
    o.shape = kAllShapeKinds[kind];
    Fields fields;
    SCENE_TRY(fields,
              map(node, pos, path, shape_fields(o.shape), fmt::format("a {}", to_string(o.shape))));

    if (const Field* n = fields.find("name")) SCENE_TRY(o.name, string(*n));
    if (const Field* p = fields.find("position")) SCENE_TRY(o.position, vector3(*p));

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
    if (rotation_field) SCENE_TRY(o.rotation, rotation(*rotation_field));
    if (axis_field) {
      Eigen::Vector3d d;
      SCENE_TRY(d, direction(*axis_field));
      o.rotation = rotation_from_y(d);
      // Later checks on the rotation point at the field it came from.
      locations.set(join(path, "rotation"), axis_field->pos);
    }

    switch (o.shape) {
      case ShapeKind::sphere:
      case ShapeKind::disc:
      case ShapeKind::cylinder: {
        const Field* r = nullptr;
        SCENE_TRY(r, required(fields, "radius_m"));
        SCENE_TRY(o.radius, number(*r));
        break;
      }
      case ShapeKind::box: {
        const Field* s = nullptr;
        SCENE_TRY(s, required(fields, "size_m"));
        SCENE_TRY(o.size, vector3(*s, "[sx, sy, sz]"));
        break;
      }
      case ShapeKind::plane:
        break;
    }
    if (o.shape == ShapeKind::cylinder) {
      const Field* h = nullptr;
      SCENE_TRY(h, required(fields, "height_m"));
      SCENE_TRY(o.height, number(*h));
      if (const Field* c = fields.find("caps")) SCENE_TRY(o.caps, boolean(*c));
    }
    if (const Field* t = fields.find("texture")) SCENE_TRY(o.texture, texture(*t));
    if (const Field* m = fields.find("motion")) SCENE_TRY(o.motion, motion(*m));
    return o;
  }

  [[nodiscard]] Result<Scene> scene(const YAML::Node& root) {
    Fields top;
    SCENE_TRY(top, map(root, text_pos(root.Mark(), {1, 1}), "", kTopFields));
    Scene s;

    const Field* scene_field = nullptr;
    SCENE_TRY(scene_field, required(top, "scene"));
    Fields scene_fields;
    SCENE_TRY(scene_fields, map(scene_field->value, scene_field->pos, "scene", kSceneFields));
    const Field* name = nullptr;
    SCENE_TRY(name, required(scene_fields, "name"));
    SCENE_TRY(s.name, string(*name));
    if (const Field* b = scene_fields.find("background")) {
      SCENE_TRY(s.background, color(b->value, b->pos, b->path));
    }
    if (const Field* l = scene_fields.find("light")) {
      Fields light;
      SCENE_TRY(light, map(l->value, l->pos, l->path, kLightFields));
      if (const Field* a = light.find("ambient")) SCENE_TRY(s.light.ambient, number(*a));
      if (const Field* d = light.find("diffuse")) SCENE_TRY(s.light.diffuse, number(*d));
      if (const Field* d = light.find("direction")) SCENE_TRY(s.light.direction, direction(*d));
    }

    const Field* objects = nullptr;
    SCENE_TRY(objects, required(top, "objects"));
    if (!objects->value.IsSequence()) {
      return error(objects->pos, objects->path,
                   fmt::format("expected a sequence of objects, got {}", describe(objects->value)));
    }
    if (objects->value.size() > kMaxSceneObjects) {
      return error(objects->pos, objects->path,
                   fmt::format("{} objects; at most {}", objects->value.size(), kMaxSceneObjects));
    }
    for (std::size_t i = 0; i < objects->value.size(); ++i) {
      const YAML::Node element = objects->value[i];
      const TextPos pos = element.IsNull() ? objects->pos : text_pos(element.Mark(), objects->pos);
      SceneObject o;
      SCENE_TRY(o, object(element, pos, fmt::format("objects[{}]", i)));
      s.objects.push_back(std::move(o));
    }
    return s;
  }

 private:
  static inline const Names kShapeNames = {"sphere", "box", "plane", "disc", "cylinder"};
  static inline const Names kTextureNames = {"solid", "stripes", "checker", "sinusoids", "noise"};

  /// The `type` field of the map `node`, as an index into `names`; read before the other fields
  /// because it decides which of them are allowed.
  [[nodiscard]] Result<std::size_t> type_of(const YAML::Node& node, TextPos pos,
                                            const std::string& path, const Names& names,
                                            std::string_view what) {
    if (!node.IsMap()) {
      return error(pos, path,
                   fmt::format("expected a map describing {} {} (with a field 'type': {}), got {}",
                               what == "object" ? "an" : "a", what, list(names), describe(node)));
    }
    for (const auto& entry : node) {
      const YAML::Node key = entry.first;
      if (!key.IsScalar() || key.Scalar() != "type") continue;
      const YAML::Node value = entry.second;
      const TextPos key_pos = text_pos(key.Mark(), pos);
      const TextPos value_pos = value.IsNull() ? key_pos : text_pos(value.Mark(), key_pos);
      const Field f{"type", value, value_pos, join(path, "type")};
      return choice(f, names, fmt::format("{} type", what));
    }
    return error(pos, join(path, "type"),
                 fmt::format("missing required field 'type' (one of {})", list(names)));
  }

  /// A plain scalar, or one explicitly tagged as a YAML number.
  static bool is_plain_number_scalar(const YAML::Node& node) {
    if (!node.IsScalar()) return false;
    const std::string& tag = node.Tag();
    return tag == "?" || tag == "tag:yaml.org,2002:float" || tag == "tag:yaml.org,2002:int";
  }

  std::string_view source_;
};

}  // namespace

Result<Scene> parse_scene(std::string_view yaml_text, std::string_view source_name) {
  Reader reader(source_name);
  std::vector<YAML::Node> documents;
  try {
    documents = YAML::LoadAll(std::string(yaml_text));
  } catch (const YAML::Exception& e) {
    const TextPos pos = text_pos(e.mark, {1, 1});
    return reader.error(pos, "", fmt::format("YAML syntax error: {}", e.msg));
  }
  if (documents.size() > 1) {
    return reader.error(text_pos(documents[1].Mark(), {1, 1}), "",
                        fmt::format("{} YAML documents; a scene file holds one", documents.size()));
  }
  if (documents.empty() || documents.front().IsNull()) {
    return reader.error({1, 1}, "", "empty scene file; expected a map with fields scene, objects");
  }
  auto scene = reader.scene(documents.front());
  if (!scene) return scene;
  if (auto valid = detail::check_scene(*scene, reader.locations, source_name); !valid) {
    return tl::unexpected(valid.error());
  }
  return scene;
}

}  // namespace omnicap::config
