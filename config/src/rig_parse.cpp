// parse_rig: the rig file's YAML structure (fields, types, shapes), then check_rig for values.
// yaml-cpp is used only through calls that do not throw (type queries, iteration, Scalar, Tag,
// Mark); its parser's exceptions are caught at the top and turned into errors.

#include <algorithm>
#include <cctype>
#include <charconv>
#include <climits>
#include <initializer_list>
#include <string>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include "omnicap/config/rig.h"
#include "rig_internal.h"

namespace omnicap::config {
namespace {

using detail::Locations;
using detail::TextPos;

TextPos text_pos(const YAML::Mark& mark, TextPos fallback) {
  if (mark.is_null() || mark.line < 0 || mark.column < 0) return fallback;
  return {mark.line + 1, mark.column + 1};
}

std::string join(const std::string& prefix, std::string_view name) {
  return prefix.empty() ? std::string(name) : fmt::format("{}.{}", prefix, name);
}

std::string list(std::initializer_list<std::string_view> names) {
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

  /// The fields of the map `node` at `pos`; `allowed` lists every name it may hold.
  [[nodiscard]] Result<Fields> map(const YAML::Node& node, TextPos pos, const std::string& path,
                                   std::initializer_list<std::string_view> allowed) {
    if (!node.IsMap()) {
      return error(
          pos, path,
          fmt::format("expected a map with fields {}, got {}", list(allowed), describe(node)));
    }
    locations.set(path, pos);
    Fields out{pos, path, {}};
    std::vector<TextPos> key_positions;
    for (const auto& entry : node) {
      // Copies: the nodes are handles, and the iterator's pair is a temporary.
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
                     fmt::format("unknown field '{}'; expected one of {}{}", name, list(allowed),
                                 suggestion(name, allowed)));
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

  [[nodiscard]] Result<int> integer(const YAML::Node& node, TextPos pos,
                                    const std::string& path) const {
    if (!is_plain_number_scalar(node)) {
      return error(pos, path, fmt::format("expected an integer, got {}", describe(node)));
    }
    std::string_view text = node.Scalar();
    if (text.starts_with('+')) text.remove_prefix(1);
    long long value = 0;
    const char* const end = text.data() + text.size();
    const auto [ptr, ec] = std::from_chars(text.data(), end, value);
    if (ptr != end || text.empty() || ec == std::errc::invalid_argument) {
      return error(pos, path, fmt::format("expected an integer, got {}", describe(node)));
    }
    if (ec == std::errc::result_out_of_range || value < INT_MIN || value > INT_MAX) {
      return error(pos, path, fmt::format("integer out of range: {}", node.Scalar()));
    }
    return static_cast<int>(value);
  }

  /// A scalar's text. `strict`: a plain scalar that YAML reads as a number, bool or null is
  /// refused (it has to be quoted to be a string).
  [[nodiscard]] Result<std::string> string(const YAML::Node& node, TextPos pos,
                                           const std::string& path, bool strict) const {
    if (!node.IsScalar()) {
      return error(pos, path, fmt::format("expected a string, got {}", describe(node)));
    }
    if (strict && node.Tag() == "?" && detail::plain_scalar_is_not_string(node.Scalar())) {
      return error(
          pos, path,
          fmt::format("expected a string, got {}; quote it (\"{}\") if it is meant as text",
                      describe(node), node.Scalar()));
    }
    return node.Scalar();
  }

  [[nodiscard]] Result<Intrinsics> intrinsics(const Field& field) {
    auto fields =
        map(field.value, field.pos, field.path, {"width", "height", "fx", "fy", "cx", "cy"});
    if (!fields) return tl::unexpected(fields.error());
    Intrinsics k;
    for (const auto& [name, target] :
         {std::pair{"width", &k.width}, std::pair{"height", &k.height}}) {
      auto f = required(*fields, name);
      if (!f) return tl::unexpected(f.error());
      auto v = integer((*f)->value, (*f)->pos, (*f)->path);
      if (!v) return tl::unexpected(v.error());
      *target = *v;
    }
    for (const auto& [name, target] : {std::pair{"fx", &k.fx}, std::pair{"fy", &k.fy},
                                       std::pair{"cx", &k.cx}, std::pair{"cy", &k.cy}}) {
      auto f = required(*fields, name);
      if (!f) return tl::unexpected(f.error());
      auto v = number((*f)->value, (*f)->pos, (*f)->path);
      if (!v) return tl::unexpected(v.error());
      *target = *v;
    }
    return k;
  }

  /// A sequence of exactly n numbers; `shape` describes it for messages ("[tx, ty, tz]").
  [[nodiscard]] Result<std::vector<double>> numbers(const YAML::Node& node, TextPos pos,
                                                    const std::string& path, std::size_t n,
                                                    std::string_view shape) {
    if (!node.IsSequence()) {
      return error(
          pos, path,
          fmt::format("expected a sequence of {} numbers {}, got {}", n, shape, describe(node)));
    }
    if (node.size() != n) {
      return error(pos, path, fmt::format("expected {} numbers {}, got {}", n, shape, node.size()));
    }
    locations.set(path, pos);
    std::vector<double> out;
    for (std::size_t i = 0; i < n; ++i) {
      const YAML::Node element = node[i];
      const TextPos element_pos = element.IsNull() ? pos : text_pos(element.Mark(), pos);
      const std::string element_path = fmt::format("{}[{}]", path, i);
      locations.set(element_path, element_pos);
      auto v = number(element, element_pos, element_path);
      if (!v) return tl::unexpected(v.error());
      out.push_back(*v);
    }
    return out;
  }

  [[nodiscard]] Result<CamFromWorld> pose(const Field& field) {
    auto fields = map(field.value, field.pos, field.path, {"R", "t"});
    if (!fields) return tl::unexpected(fields.error());
    auto r_field = required(*fields, "R");
    if (!r_field) return tl::unexpected(r_field.error());
    const Field& rf = **r_field;
    constexpr std::string_view kMatrixShape = "[[r11, r12, r13], [r21, r22, r23], [r31, r32, r33]]";
    if (!rf.value.IsSequence()) {
      return error(
          rf.pos, rf.path,
          fmt::format("expected a 3x3 matrix {}, got {}", kMatrixShape, describe(rf.value)));
    }
    if (rf.value.size() != 3) {
      return error(rf.pos, rf.path,
                   fmt::format("not 3x3: {} rows; expected {}", rf.value.size(), kMatrixShape));
    }
    CamFromWorld pose;
    for (std::size_t i = 0; i < 3; ++i) {
      const YAML::Node row = rf.value[i];
      if (!row.IsSequence() || row.size() != 3) {
        return error(
            rf.pos, rf.path,
            fmt::format("not 3x3: row {} is {}; expected {}", i,
                        row.IsSequence() ? fmt::format("{} numbers", row.size()) : describe(row),
                        kMatrixShape));
      }
      const TextPos row_pos = text_pos(row.Mark(), rf.pos);
      auto values = numbers(row, row_pos, fmt::format("{}[{}]", rf.path, i), 3, "");
      if (!values) return tl::unexpected(values.error());
      for (std::size_t j = 0; j < 3; ++j) {
        pose.rotation(static_cast<int>(i), static_cast<int>(j)) = (*values)[j];
      }
    }
    auto t_field = required(*fields, "t");
    if (!t_field) return tl::unexpected(t_field.error());
    auto t = numbers((*t_field)->value, (*t_field)->pos, (*t_field)->path, 3, "[tx, ty, tz]");
    if (!t) return tl::unexpected(t.error());
    pose.translation = Eigen::Vector3d((*t)[0], (*t)[1], (*t)[2]);
    return pose;
  }

  [[nodiscard]] Result<CameraSpec> camera(const YAML::Node& node, TextPos pos,
                                          const std::string& path) {
    auto fields =
        map(node, pos, path, {"id", "alpha_deg", "source", "intrinsics", "distortion", "pose"});
    if (!fields) return tl::unexpected(fields.error());
    CameraSpec c;

    auto id = required(*fields, "id");
    if (!id) return tl::unexpected(id.error());
    auto id_text = string((*id)->value, (*id)->pos, (*id)->path, false);
    if (!id_text) return tl::unexpected(id_text.error());
    c.id = std::move(*id_text);

    auto alpha = required(*fields, "alpha_deg");
    if (!alpha) return tl::unexpected(alpha.error());
    auto alpha_value = number((*alpha)->value, (*alpha)->pos, (*alpha)->path);
    if (!alpha_value) return tl::unexpected(alpha_value.error());
    c.alpha_deg = *alpha_value;

    auto source = required(*fields, "source");
    if (!source) return tl::unexpected(source.error());
    auto source_fields =
        map((*source)->value, (*source)->pos, (*source)->path, {"driver", "device"});
    if (!source_fields) return tl::unexpected(source_fields.error());
    auto driver = required(*source_fields, "driver");
    if (!driver) return tl::unexpected(driver.error());
    auto driver_name = string((*driver)->value, (*driver)->pos, (*driver)->path, false);
    if (!driver_name) return tl::unexpected(driver_name.error());
    auto driver_value = parse_driver(*driver_name);
    if (!driver_value) return error((*driver)->pos, (*driver)->path, driver_value.error().reason);
    c.source.driver = *driver_value;
    if (const Field* device = source_fields->find("device")) {
      auto text = string(device->value, device->pos, device->path, true);
      if (!text) return tl::unexpected(text.error());
      c.source.device = std::move(*text);
    }

    auto intrinsics_field = required(*fields, "intrinsics");
    if (!intrinsics_field) return tl::unexpected(intrinsics_field.error());
    auto k = intrinsics(**intrinsics_field);
    if (!k) return tl::unexpected(k.error());
    c.intrinsics = *k;

    if (const Field* d = fields->find("distortion")) {
      auto values = numbers(d->value, d->pos, d->path, 5, "[k1, k2, p1, p2, k3]");
      if (!values) return tl::unexpected(values.error());
      const std::vector<double>& v = *values;
      c.distortion = Distortion{v[0], v[1], v[2], v[3], v[4]};
      c.distortion_given = true;
    }

    if (const Field* p = fields->find("pose")) {
      auto pose_value = pose(*p);
      if (!pose_value) return tl::unexpected(pose_value.error());
      c.pose = *pose_value;
    }
    return c;
  }

  [[nodiscard]] Result<Rig> rig(const YAML::Node& root) {
    auto top = map(root, text_pos(root.Mark(), {1, 1}), "", {"rig", "cameras"});
    if (!top) return tl::unexpected(top.error());
    Rig rig;

    auto rig_field = required(*top, "rig");
    if (!rig_field) return tl::unexpected(rig_field.error());
    auto rig_fields =
        map((*rig_field)->value, (*rig_field)->pos, "rig", {"name", "radius_m", "ideal"});
    if (!rig_fields) return tl::unexpected(rig_fields.error());
    auto name = required(*rig_fields, "name");
    if (!name) return tl::unexpected(name.error());
    auto name_text = string((*name)->value, (*name)->pos, (*name)->path, false);
    if (!name_text) return tl::unexpected(name_text.error());
    rig.name = std::move(*name_text);
    auto radius = required(*rig_fields, "radius_m");
    if (!radius) return tl::unexpected(radius.error());
    auto radius_value = number((*radius)->value, (*radius)->pos, (*radius)->path);
    if (!radius_value) return tl::unexpected(radius_value.error());
    rig.radius_m = *radius_value;
    if (const Field* ideal = rig_fields->find("ideal")) {
      auto k = intrinsics(*ideal);
      if (!k) return tl::unexpected(k.error());
      rig.ideal = *k;
      rig.ideal_given = true;
    }

    auto cameras = required(*top, "cameras");
    if (!cameras) return tl::unexpected(cameras.error());
    const Field& cf = **cameras;
    if (!cf.value.IsSequence()) {
      return error(cf.pos, cf.path,
                   fmt::format("expected a sequence of cameras, got {}", describe(cf.value)));
    }
    for (std::size_t i = 0; i < cf.value.size(); ++i) {
      const YAML::Node element = cf.value[i];
      const TextPos pos = element.IsNull() ? cf.pos : text_pos(element.Mark(), cf.pos);
      auto c = camera(element, pos, fmt::format("cameras[{}]", i));
      if (!c) return tl::unexpected(c.error());
      rig.cameras.push_back(std::move(*c));
    }

    if (!rig.ideal_given) rig.ideal = detail::mean_intrinsics(rig.cameras);
    return rig;
  }

 private:
  /// A plain scalar, or one explicitly tagged as a YAML number.
  static bool is_plain_number_scalar(const YAML::Node& node) {
    if (!node.IsScalar()) return false;
    const std::string& tag = node.Tag();
    return tag == "?" || tag == "tag:yaml.org,2002:float" || tag == "tag:yaml.org,2002:int";
  }

  static std::string suggestion(std::string_view name,
                                std::initializer_list<std::string_view> allowed) {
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

  std::string_view source_;
};

}  // namespace

Result<Rig> parse_rig(std::string_view yaml_text, std::string_view source_name) {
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
                        fmt::format("{} YAML documents; a rig file holds one", documents.size()));
  }
  if (documents.empty() || documents.front().IsNull()) {
    return reader.error({1, 1}, "", "empty rig file; expected a map with fields rig, cameras");
  }
  auto rig = reader.rig(documents.front());
  if (!rig) return rig;
  if (auto valid = detail::check_rig(*rig, reader.locations, source_name); !valid) {
    return tl::unexpected(valid.error());
  }
  return rig;
}

}  // namespace omnicap::config
