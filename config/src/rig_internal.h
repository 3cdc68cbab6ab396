#pragma once
// Shared by the rig sources; not part of the public interface.

#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "omnicap/config/rig.h"

namespace omnicap::config::detail {

/// Limits of the rig file's values (shared/spec/interfaces.md, "Rig file (YAML)").
inline constexpr double kMaxRadiusM = 100.0;
inline constexpr double kMaxTranslationM = 100.0;
inline constexpr int kMaxImageSide = 65536;
inline constexpr double kMaxFocalPx = 1e6;
inline constexpr std::string_view kMaxFocalPxText = "1e6";
inline constexpr double kMaxDistortionCoefficient = 1e3;
inline constexpr double kRotationTolerance = 1e-6;
inline constexpr std::size_t kMaxIdLength = 64;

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

/// The value checks of validate_rig, with locations from the parsed text.
[[nodiscard]] Result<void> check_rig(const Rig& rig, const Locations& locations,
                                     std::string_view source);

/// The mean of the cameras' intrinsics (width and height of the first camera). Zero intrinsics for
/// no cameras.
[[nodiscard]] Intrinsics mean_intrinsics(const std::vector<CameraSpec>& cameras);

/// Whether the text reads as a YAML 1.2 core-schema number (also .inf, .nan), accepting what
/// the rig parser accepts; the value lands in `value`.
[[nodiscard]] bool parse_yaml_float(std::string_view text, double& value);

/// Whether a plain (unquoted) scalar with this text would resolve to something other than a
/// string in YAML (null, a bool or a number).
[[nodiscard]] bool plain_scalar_is_not_string(std::string_view text);

/// What is wrong with the display name of a rig or scene (`what` is "rig" or "scene"): empty,
/// or holding a control character; nullopt when it is fine.
[[nodiscard]] std::optional<std::string> name_problem(std::string_view name, std::string_view what);

}  // namespace omnicap::config::detail
