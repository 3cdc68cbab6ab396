#pragma once
// A small ideal rig built in the test: the sim and capture tests run on it (fast to render).

#include <cmath>

#include <fmt/format.h>

#include "omnicap/config/rig.h"
#include "omnicap/core/ring_camera.h"

namespace omnicap::test {

/// n ideal cameras evenly spaced on a ring, each size x size pixels with horizontal field of
/// view hfov_deg, principal point at the centre.
inline config::Rig small_rig(int n = 8, int size = 128, double hfov_deg = 80,
                             double radius_m = 0.2) {
  config::Rig rig;
  rig.name = "small";
  rig.radius_m = radius_m;
  const double f = size / 2.0 / std::tan(deg_to_rad(hfov_deg / 2));
  rig.ideal = {size, size, f, f, (size - 1) / 2.0, (size - 1) / 2.0};
  rig.ideal_given = true;
  for (int i = 0; i < n; ++i) {
    config::CameraSpec c;
    c.id = fmt::format("cam{:02d}", i);
    c.alpha_deg = 360.0 * i / n;
    c.intrinsics = rig.ideal;
    rig.cameras.push_back(c);
  }
  return rig;
}

}  // namespace omnicap::test
