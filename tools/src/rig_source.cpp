#include "rig_source.h"

#include <algorithm>
#include <limits>

#include <spdlog/spdlog.h>

#include "cli.h"
#include "omnicap/core/coverage.h"
#include "omnicap/core/ring_camera.h"

namespace omnicap::cli {

LoadedRig load_rig_or_default(const std::string& path) {
  if (path.empty()) {
    spdlog::debug("no --rig given: using the built-in default rig");
    return {value_or_bad_input(config::default_rig()), "built-in sim16"};
  }
  spdlog::debug("loading rig file {}", path);
  return {value_or_bad_input(config::load_rig_file(path)), path};
}

double widest_ring_gap_rad(const config::Rig& rig) {
  const auto& cams = rig.cameras;
  if (cams.size() < 2) return kTwoPi;
  // Ring order is enforced by the loader: alpha strictly increasing in [0, 360).
  double widest = deg_to_rad(cams.front().alpha_deg + 360.0 - cams.back().alpha_deg);
  for (std::size_t i = 1; i < cams.size(); ++i)
    widest = std::max(widest, deg_to_rad(cams[i].alpha_deg - cams[i - 1].alpha_deg));
  return widest;
}

double narrowest_hfov_rad(const config::Rig& rig) {
  double narrowest = std::numeric_limits<double>::infinity();
  for (const auto& cam : rig.cameras)
    narrowest = std::min(narrowest, horizontal_fov(cam.intrinsics));
  return narrowest;
}

}  // namespace omnicap::cli
