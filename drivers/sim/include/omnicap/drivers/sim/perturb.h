#pragma once
// Rigs that are not quite ideal: the ideal poses plus seeded random errors, for rehearsing
// calibration and testing how the pipeline copes with real rigs.
//
// Threading: pure functions; any thread.

#include <cstdint>

#include "omnicap/config/rig.h"
#include "omnicap/core/camera_types.h"

namespace omnicap::drivers::sim {

/// A copy of `rig` in which every camera has a measured pose: its ideal pose at alpha_deg
/// (geometry.md Eq. 2) turned about its centre by a random rotation (a uniformly random axis,
/// the angle uniform in [0, max_rotation_rad]) and its centre moved by a random offset (a
/// uniformly random direction, the length uniform in [0, max_translation_m]). Any pose the
/// input had is replaced. The same seed gives the same rig on every platform.
[[nodiscard]] config::Rig perturbed_rig(const config::Rig& rig, double max_rotation_rad,
                                        double max_translation_m, std::uint64_t seed);

/// `pose` turned on its mount: R_x(pitch) R_y(yaw) R_z(roll) applied on the camera side
/// (x_cam' = that * x_cam; x right, y down, z forward as geometry.md says), its centre kept. A
/// camera knocked on set (the sim's `knock` fault). Angles in radians.
[[nodiscard]] CamFromWorld turned_on_mount(const CamFromWorld& pose, double pitch_rad,
                                           double yaw_rad, double roll_rad);

}  // namespace omnicap::drivers::sim
