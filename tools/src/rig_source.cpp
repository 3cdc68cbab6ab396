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

}  // namespace omnicap::cli
