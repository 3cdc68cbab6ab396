#pragma once
// What the calibration tests film: one synchronized set of a rig in a sim scene, as the sim
// driver delivers it (8-bit BGR), and the repository's scene files by name.

#include <cstddef>
#include <string>

#include <gtest/gtest.h>

#include "omnicap/calib/extrinsics.h"  // FrameSet
#include "omnicap/config/rig.h"
#include "omnicap/config/scene.h"
#include "omnicap/drivers/sim/render.h"

namespace omnicap::test {

/// config/scenes/<name>, loaded (a failure fails the test).
inline config::Scene scene_file(const std::string& name) {
  auto s = config::load_scene_file(std::string(OMNICAP_SOURCE_DIR) + "/config/scenes/" + name);
  EXPECT_TRUE(s) << s.error().message();
  return s ? *s : config::Scene{};
}

/// What each camera of `rig` sees of `scene` at time 0, ray-traced with S x S rays a pixel.
inline calib::FrameSet film(const config::Rig& rig, const config::Scene& scene,
                            int supersample = 2) {
  const drivers::sim::SceneSnapshot snapshot(scene, 0);
  drivers::sim::RenderOptions options;
  options.supersample = supersample;
  calib::FrameSet set;
  for (std::size_t c = 0; c < rig.cameras.size(); ++c) {
    auto image = drivers::sim::render_rig_camera(snapshot, rig, c, options);
    EXPECT_TRUE(image) << image.error().message();
    set.push_back(image ? drivers::sim::to_bgr8(*image) : cv::Mat());
  }
  return set;
}

}  // namespace omnicap::test
