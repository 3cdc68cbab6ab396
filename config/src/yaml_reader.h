#pragma once
// The generic part of reading a config file (rig, scene, ...) from YAML; private to config/src.
//
// Why: every file format of this layer refuses the same mistakes (unknown or duplicate fields,
// wrong types, numbers out of range) with the same wording and the same exact location
// "<source>:<line>:<col>: <field path>", and remembers where each value was for the value checks
// that follow the parse. A parser says which fields a map may hold and what to build from them;
// the format-specific parts (a rig's pose, a scene's colors) stay in that parser.
//
// yaml-cpp is used only through calls that do not throw (type queries, iteration, Scalar, Tag,
// Mark); its parser's exceptions are caught in Reader::document and turned into errors.

#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <yaml-cpp/yaml.h>

#include "omnicap/core/error.h"

/// Assigns the value of a Result expression to `lhs`, or returns its error from the function.
#define OMNICAP_TRY(lhs, expr)                                      \
  do {                                                              \
    auto omnicap_try_result = (expr);                               \
    if (!omnicap_try_result) {                                      \
      return tl::unexpected(std::move(omnicap_try_result).error()); \
    }                                                               \
    lhs = std::move(*omnicap_try_result);                           \
  } while (false)

namespace omnicap::config::detail {

/// 1-based line and column of a value in the source text.
struct TextPos {
  int line = 0;
  int column = 0;
};

/// Where each field path ("cameras[2].intrinsics.fx") was found in the source text. A path that
/// was not recorded falls back to its nearest recorded parent ("cameras[2].intrinsics").
class Locations {
 public:
  void set(const std::string& path, TextPos pos) { positions_[path] = pos; }

  /// "<source>:<line>:<col>: <path>", "<source>: <path>" when the path (and all its parents) is
  /// unknown, or just the path when source is empty too.
  [[nodiscard]] std::string where(std::string_view source, std::string_view path) const;

 private:
  std::map<std::string, TextPos, std::less<>> positions_;
};

/// The base of a format's value checks (run after the parse, and on values built in code): an
/// error names the field's location as recorded by the parse, or just its path.
class LocatedChecker {
 public:
  LocatedChecker(const Locations& locations, std::string_view source)
      : locations_(locations), source_(source) {}

  [[nodiscard]] tl::unexpected<Error> error(std::string_view path, std::string reason) const;

  /// Fails with "not finite (<value>)" unless `value` is finite.
  [[nodiscard]] Result<void> finite(const std::string& path, double value) const;

 private:
  const Locations& locations_;
  std::string_view source_;
};

/// Whether the text reads as a YAML 1.2 core-schema number (also .inf, .nan), accepting what
/// the rig parser accepts; the value lands in `value`.
[[nodiscard]] bool parse_yaml_float(std::string_view text, double& value);

/// Whether a plain (unquoted) scalar with this text would resolve to something other than a
/// string in YAML (null, a bool or a number).
[[nodiscard]] bool plain_scalar_is_not_string(std::string_view text);

/// Field names, or the names of an enum's values.
using Names = std::vector<std::string_view>;

/// The position of a yaml-cpp mark, or `fallback` where it has none.
[[nodiscard]] TextPos text_pos(const YAML::Mark& mark, TextPos fallback);

/// The path of field `name` inside `prefix`: "prefix.name", or "name" at the top.
[[nodiscard]] std::string join(const std::string& prefix, std::string_view name);

/// "a, b, c".
[[nodiscard]] std::string list(const Names& names);

/// How a value looks, for "expected X, got Y": "'12'", "the string \"x\"", "a map", ...
[[nodiscard]] std::string describe(const YAML::Node& node);

/// " (did you mean 'x'?)" for the allowed name closest to `name` (case-insensitive, a prefix or
/// within edit distance 2), or nothing.
[[nodiscard]] std::string suggestion(std::string_view name, const Names& allowed);

/// A value in the text with its location: a field of a map, an element of a sequence, or the
/// whole document. `pos` is the value's position, or its key's where the value is empty.
struct Field {
  std::string_view name;  // the field's name; empty for an element or the document
  YAML::Node value;
  TextPos pos;
  std::string path;  // "cameras[2].intrinsics.fx"; empty for the document
};

/// The fields of one map, checked for unknown and duplicate names.
struct Fields {
  TextPos pos;  // of the map itself: where a missing field is reported
  std::string path;
  std::vector<Field> fields;

  /// The field `name`, or nullptr where the map does not give it.
  [[nodiscard]] const Field* find(std::string_view name) const;
};

/// Reads the values of one YAML text named `source` ("rigs/a.yaml"). Every error is located as
/// "<source>:<line>:<col>[: <path>]". Every Field it hands out has its path's position recorded
/// in `locations`, for the value checks after the parse.
class Reader {
 public:
  explicit Reader(std::string_view source) : source_(source) {}

  Locations locations;

  [[nodiscard]] tl::unexpected<Error> error(TextPos pos, std::string_view path,
                                            std::string reason) const;

  /// The one document of `yaml_text`, a file of kind `what` ("rig") whose top-level map holds
  /// `top_fields`. Refuses a YAML syntax error, several documents, and an empty document.
  [[nodiscard]] Result<Field> document(std::string_view yaml_text, std::string_view what,
                                       const Names& top_fields);

  /// The fields of the map in `f`; `allowed` lists every name it may hold; `what` ("a sphere")
  /// says whose fields they are in the unknown-field message (nothing when empty).
  [[nodiscard]] Result<Fields> map(const Field& f, const Names& allowed,
                                   std::string_view what = {});

  /// The field `name` of `fields`, or "missing required field '<name>'" at the map.
  [[nodiscard]] Result<const Field*> required(const Fields& fields, std::string_view name) const;

  /// A number (a plain scalar, or one tagged !!float or !!int), .inf and .nan included.
  [[nodiscard]] Result<double> number(const Field& f) const;

  /// An integer in [lo, hi]; outside it: "must be an integer in [lo, hi], got <text>".
  [[nodiscard]] Result<long long> integer(const Field& f, long long lo, long long hi) const;

  /// Any int; outside int's range: "integer out of range: <text>" (the rig file's wording).
  [[nodiscard]] Result<int> any_int(const Field& f) const;

  /// true or false (also True, TRUE, False, FALSE), plain.
  [[nodiscard]] Result<bool> boolean(const Field& f) const;

  /// The text of any scalar, also of a plain one that YAML reads as a number, bool or null.
  [[nodiscard]] Result<std::string> scalar_text(const Field& f) const;

  /// A string: a plain scalar that YAML reads as a number, bool or null is refused (it has to be
  /// quoted to be text).
  [[nodiscard]] Result<std::string> string(const Field& f) const;

  /// One of `names` (a string), as its index; otherwise "unknown <what> 'x'; expected one of ...".
  [[nodiscard]] Result<std::size_t> choice(const Field& f, const Names& names,
                                           std::string_view what) const;

  /// The entries of a map in `f` whose names are free (GenICam feature names, say), in the
  /// text's order, each value a Field (with an empty `name`) at path "<f.path>.<name>". Refuses a
  /// value that is not a map ("expected a map of <what>"), a non-string or duplicate name.
  [[nodiscard]] Result<std::vector<std::pair<std::string, Field>>> named_values(
      const Field& f, std::string_view what);

  /// The elements of the sequence in `f`; not a sequence: "expected a sequence of <what>, got X".
  [[nodiscard]] Result<std::vector<Field>> sequence(const Field& f, std::string_view what);

  /// Element i of the sequence in `f` (which must hold more than i): path "<path>[i]", at the
  /// element's position (the sequence's where the element is empty).
  [[nodiscard]] Field element(const Field& f, std::size_t i);

  /// A sequence of exactly n numbers; `shape` describes it for messages ("[tx, ty, tz]").
  [[nodiscard]] Result<std::vector<double>> numbers(const Field& f, std::size_t n,
                                                    std::string_view shape);

 private:
  /// The integer in `f`, nullopt when it does not fit a long long; fails when `f` is no integer.
  [[nodiscard]] Result<std::optional<long long>> whole_number(const Field& f) const;

  std::string_view source_;
};

}  // namespace omnicap::config::detail
