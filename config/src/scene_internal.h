#pragma once
// Shared by the scene sources; not part of the public interface.

#include <string_view>

#include "omnicap/config/scene.h"
#include "rig_internal.h"

namespace omnicap::config::detail {

/// The value checks of validate_scene, with locations from the parsed text (field paths as in
/// docs/scene-format.md: "objects[2].texture.colors[1][0]").
[[nodiscard]] Result<void> check_scene(const Scene& scene, const Locations& locations,
                                       std::string_view source);

}  // namespace omnicap::config::detail
