#pragma once
// Loading the rig a command works on: a file given with --rig, or the built-in default.

#include <string>

#include "omnicap/config/rig.h"

namespace omnicap::cli {

struct LoadedRig {
  config::Rig rig;
  std::string label;  // the file name, or "built-in sim16" for the default rig
};

/// Loads path, or the built-in default rig when path is empty. Throws BadInput on a bad file.
LoadedRig load_rig_or_default(const std::string& path);

using config::narrowest_hfov_rad;
using config::widest_ring_gap_rad;

}  // namespace omnicap::cli
