#pragma once
// Shared by the rig sources (and the scene checks: limits, name_problem); not part of the public
// interface. The generic YAML reading and Locations are in yaml_reader.h.

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "omnicap/config/rig.h"
#include "yaml_reader.h"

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

/// The value checks of validate_rig, with locations from the parsed text.
[[nodiscard]] Result<void> check_rig(const Rig& rig, const Locations& locations,
                                     std::string_view source);

/// The mean of the cameras' intrinsics (width and height of the first camera). Zero intrinsics for
/// no cameras.
[[nodiscard]] Intrinsics mean_intrinsics(const std::vector<CameraSpec>& cameras);

/// What is wrong with the display name of a rig or scene (`what` is "rig" or "scene"): empty,
/// or holding a control character; nullopt when it is fine.
[[nodiscard]] std::optional<std::string> name_problem(std::string_view name, std::string_view what);

}  // namespace omnicap::config::detail
