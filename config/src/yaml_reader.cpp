// The generic YAML reader of the config files (yaml_reader.h): fields, scalars, sequences and
// where each was found.

#include "yaml_reader.h"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <climits>
#include <cmath>
#include <system_error>

#include <fmt/format.h>

#include "omnicap/core/text.h"

namespace omnicap::config::detail {
namespace {

std::string lowercase(std::string_view s) {
  std::string out(s);
  for (char& ch : out) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
  return out;
}

/// A plain scalar, or one explicitly tagged as a YAML number.
bool is_plain_number_scalar(const YAML::Node& node) {
  if (!node.IsScalar()) return false;
  const std::string& tag = node.Tag();
  return tag == "?" || tag == "tag:yaml.org,2002:float" || tag == "tag:yaml.org,2002:int";
}

}  // namespace

// --- Locations and value checks

std::string Locations::where(std::string_view source, std::string_view path) const {
  std::string_view key = path;
  while (!key.empty()) {
    if (const auto it = positions_.find(key); it != positions_.end()) {
      const TextPos pos = it->second;
      if (path.empty()) return fmt::format("{}:{}:{}", source, pos.line, pos.column);
      return fmt::format("{}:{}:{}: {}", source, pos.line, pos.column, path);
    }
    const std::size_t cut = key.find_last_of(".[");
    key = cut == std::string_view::npos ? std::string_view{} : key.substr(0, cut);
  }
  if (source.empty()) return std::string(path);
  if (path.empty()) return std::string(source);
  return fmt::format("{}: {}", source, path);
}

tl::unexpected<Error> LocatedChecker::error(std::string_view path, std::string reason) const {
  return fail(locations_.where(source_, path), std::move(reason));
}

Result<void> LocatedChecker::finite(const std::string& path, double value) const {
  if (!std::isfinite(value)) return error(path, fmt::format("not finite ({})", value));
  return {};
}

// --- Scalars as YAML resolves them

bool parse_yaml_float(std::string_view text, double& value) {
  bool negative = false;
  std::string_view body = text;
  if (!body.empty() && (body.front() == '+' || body.front() == '-')) {
    negative = body.front() == '-';
    body.remove_prefix(1);
  }
  if (body == ".inf" || body == ".Inf" || body == ".INF") {
    value = negative ? -HUGE_VAL : HUGE_VAL;
    return true;
  }
  if (text == ".nan" || text == ".NaN" || text == ".NAN") {
    value = std::nan("");
    return true;
  }
  // Only decimal numbers: from_chars alone would also take "nan", "inf" and "infinity".
  if (body.empty() || !(std::isdigit(static_cast<unsigned char>(body.front())) ||
                        (body.front() == '.' && body.size() > 1 &&
                         std::isdigit(static_cast<unsigned char>(body[1]))))) {
    return false;
  }
  double parsed = 0;
  const char* const end = body.data() + body.size();
  const auto [ptr, ec] = std::from_chars(body.data(), end, parsed, std::chars_format::general);
  if (ptr != end) return false;
  if (ec == std::errc::result_out_of_range) {
    // from_chars leaves `parsed` alone here. Overflow reads as infinity (then refused as not
    // finite), underflow (a negative exponent, or no exponent and a zero integer part) as zero.
    const std::size_t e = body.find_first_of("eE");
    const bool underflow = e != std::string_view::npos
                               ? (e + 1 < body.size() && body[e + 1] == '-')
                               : body.find_first_not_of("0") == body.find('.');
    parsed = underflow ? 0.0 : HUGE_VAL;
  } else if (ec != std::errc{}) {
    return false;
  }
  value = negative ? -parsed : parsed;
  return true;
}

bool plain_scalar_is_not_string(std::string_view text) {
  static constexpr std::string_view kWords[] = {
      "", "~", "null", "Null", "NULL", "true", "True", "TRUE", "false", "False", "FALSE",
      // YAML 1.1 booleans, which many readers still resolve.
      "yes", "Yes", "YES", "no", "No", "NO", "on", "On", "ON", "off", "Off", "OFF", "y", "Y", "n",
      "N"};
  for (const std::string_view w : kWords) {
    if (text == w) return true;
  }
  double ignored = 0;
  if (parse_yaml_float(text, ignored)) return true;
  std::string_view body = text;
  if (!body.empty() && (body.front() == '+' || body.front() == '-')) body.remove_prefix(1);
  return body.starts_with("0x") || body.starts_with("0o");
}

// --- Message parts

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

// --- Reader

const Field* Fields::find(std::string_view name) const {
  for (const Field& f : fields) {
    if (f.name == name) return &f;
  }
  return nullptr;
}

tl::unexpected<Error> Reader::error(TextPos pos, std::string_view path, std::string reason) const {
  std::string where = fmt::format("{}:{}:{}", source_, pos.line, pos.column);
  if (!path.empty()) where += fmt::format(": {}", path);
  return fail(std::move(where), std::move(reason));
}

Result<Field> Reader::document(std::string_view yaml_text, std::string_view what,
                               const Names& top_fields) {
  std::vector<YAML::Node> documents;
  try {
    documents = YAML::LoadAll(std::string(yaml_text));
  } catch (const YAML::Exception& e) {
    const TextPos pos = text_pos(e.mark, {1, 1});
    return error(pos, "", fmt::format("YAML syntax error: {}", e.msg));
  }
  if (documents.size() > 1) {
    return error(text_pos(documents[1].Mark(), {1, 1}), "",
                 fmt::format("{} YAML documents; a {} file holds one", documents.size(), what));
  }
  if (documents.empty() || documents.front().IsNull()) {
    return error(
        {1, 1}, "",
        fmt::format("empty {} file; expected a map with fields {}", what, list(top_fields)));
  }
  const YAML::Node& root = documents.front();
  const TextPos pos = text_pos(root.Mark(), {1, 1});
  locations.set("", pos);
  return Field{{}, root, pos, ""};
}

Result<std::vector<std::pair<std::string, Field>>> Reader::named_values(const Field& f,
                                                                        std::string_view what) {
  if (!f.value.IsMap()) {
    return error(f.pos, f.path,
                 fmt::format("expected a map of {}, got {}", what, describe(f.value)));
  }
  locations.set(f.path, f.pos);
  std::vector<std::pair<std::string, Field>> out;
  std::vector<TextPos> key_positions;
  for (const auto& entry : f.value) {
    const YAML::Node key = entry.first;
    const TextPos key_pos = text_pos(key.Mark(), f.pos);
    if (!key.IsScalar()) {
      return error(key_pos, f.path, fmt::format("a name must be a string, got {}", describe(key)));
    }
    const std::string name = key.Scalar();
    for (std::size_t i = 0; i < out.size(); ++i) {
      if (out[i].first == name) {
        return error(key_pos, out[i].second.path,
                     fmt::format("duplicate name '{}' (first given at line {})", name,
                                 key_positions[i].line));
      }
    }
    const YAML::Node value = entry.second;
    const TextPos value_pos = value.IsNull() ? key_pos : text_pos(value.Mark(), key_pos);
    std::string field_path = join(f.path, name);
    locations.set(field_path, value_pos);
    out.emplace_back(name, Field{{}, value, value_pos, std::move(field_path)});
    key_positions.push_back(key_pos);
  }
  return out;
}

Result<Fields> Reader::map(const Field& f, const Names& allowed, std::string_view what) {
  if (!f.value.IsMap()) {
    return error(
        f.pos, f.path,
        fmt::format("expected a map with fields {}, got {}", list(allowed), describe(f.value)));
  }
  locations.set(f.path, f.pos);
  Fields out{f.pos, f.path, {}};
  std::vector<TextPos> key_positions;
  for (const auto& entry : f.value) {
    // Copies: the nodes are handles, and the iterator's pair is a temporary.
    const YAML::Node key = entry.first;
    const TextPos key_pos = text_pos(key.Mark(), f.pos);
    if (!key.IsScalar()) {
      return error(key_pos, f.path,
                   fmt::format("a field name must be a string, got {}", describe(key)));
    }
    const std::string& name = key.Scalar();
    const auto known = std::find(allowed.begin(), allowed.end(), name);
    if (known == allowed.end()) {
      return error(key_pos, join(f.path, name),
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
    std::string field_path = join(f.path, *known);
    locations.set(field_path, value_pos);
    out.fields.push_back(Field{*known, value, value_pos, std::move(field_path)});
    key_positions.push_back(key_pos);
  }
  return out;
}

Result<const Field*> Reader::required(const Fields& fields, std::string_view name) const {
  if (const Field* f = fields.find(name)) return f;
  return error(fields.pos, join(fields.path, name),
               fmt::format("missing required field '{}'", name));
}

Result<double> Reader::number(const Field& f) const {
  double value = 0;
  if (!is_plain_number_scalar(f.value) || !parse_yaml_float(f.value.Scalar(), value)) {
    return error(f.pos, f.path, fmt::format("expected a number, got {}", describe(f.value)));
  }
  return value;
}

Result<std::optional<long long>> Reader::whole_number(const Field& f) const {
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
  if (ec == std::errc::result_out_of_range) return std::optional<long long>();
  return std::optional<long long>(value);
}

Result<long long> Reader::integer(const Field& f, long long lo, long long hi) const {
  std::optional<long long> value;
  OMNICAP_TRY(value, whole_number(f));
  if (!value || *value < lo || *value > hi) {
    return error(f.pos, f.path,
                 fmt::format("must be an integer in [{}, {}], got {}", lo, hi, f.value.Scalar()));
  }
  return *value;
}

Result<int> Reader::any_int(const Field& f) const {
  std::optional<long long> value;
  OMNICAP_TRY(value, whole_number(f));
  if (!value || *value < INT_MIN || *value > INT_MAX) {
    return error(f.pos, f.path, fmt::format("integer out of range: {}", f.value.Scalar()));
  }
  return static_cast<int>(*value);
}

Result<bool> Reader::boolean(const Field& f) const {
  if (f.value.IsScalar() && f.value.Tag() == "?") {
    const std::string& s = f.value.Scalar();
    if (s == "true" || s == "True" || s == "TRUE") return true;
    if (s == "false" || s == "False" || s == "FALSE") return false;
  }
  return error(f.pos, f.path, fmt::format("expected true or false, got {}", describe(f.value)));
}

Result<std::string> Reader::scalar_text(const Field& f) const {
  if (!f.value.IsScalar()) {
    return error(f.pos, f.path, fmt::format("expected a string, got {}", describe(f.value)));
  }
  return f.value.Scalar();
}

Result<std::string> Reader::string(const Field& f) const {
  std::string text;
  OMNICAP_TRY(text, scalar_text(f));
  if (f.value.Tag() == "?" && plain_scalar_is_not_string(text)) {
    return error(f.pos, f.path,
                 fmt::format("expected a string, got {}; quote it (\"{}\") if it is meant as text",
                             describe(f.value), text));
  }
  return text;
}

Result<std::size_t> Reader::choice(const Field& f, const Names& names,
                                   std::string_view what) const {
  std::string text;
  OMNICAP_TRY(text, string(f));
  for (std::size_t i = 0; i < names.size(); ++i) {
    if (names[i] == text) return i;
  }
  return error(f.pos, f.path,
               fmt::format("unknown {} '{}'; expected one of {}{}", what, text, list(names),
                           suggestion(text, names)));
}

Result<std::vector<Field>> Reader::sequence(const Field& f, std::string_view what) {
  if (!f.value.IsSequence()) {
    return error(f.pos, f.path,
                 fmt::format("expected a sequence of {}, got {}", what, describe(f.value)));
  }
  std::vector<Field> out;
  for (std::size_t i = 0; i < f.value.size(); ++i) out.push_back(element(f, i));
  return out;
}

Field Reader::element(const Field& f, std::size_t i) {
  const YAML::Node value = f.value[i];
  const TextPos pos = value.IsNull() ? f.pos : text_pos(value.Mark(), f.pos);
  std::string path = fmt::format("{}[{}]", f.path, i);
  locations.set(path, pos);
  return Field{{}, value, pos, std::move(path)};
}

Result<std::vector<double>> Reader::numbers(const Field& f, std::size_t n, std::string_view shape) {
  if (!f.value.IsSequence()) {
    return error(
        f.pos, f.path,
        fmt::format("expected a sequence of {} numbers {}, got {}", n, shape, describe(f.value)));
  }
  if (f.value.size() != n) {
    return error(f.pos, f.path,
                 fmt::format("expected {} numbers {}, got {}", n, shape, f.value.size()));
  }
  std::vector<double> out;
  for (std::size_t i = 0; i < n; ++i) {
    double v = 0;
    OMNICAP_TRY(v, number(element(f, i)));
    out.push_back(v);
  }
  return out;
}

}  // namespace omnicap::config::detail
