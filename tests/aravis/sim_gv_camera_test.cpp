// A simulated camera on real GigE Vision (SimGvCamera: Aravis' in-process fake, filled with a
// sim camera's image): its frames come through GVCP/GVSP, the Aravis driver and the pool equal,
// byte for byte, the frames the sim driver delivers for the same camera and configuration.

#include <gtest/gtest.h>

#include <chrono>
#include <cstring>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

#include "fake_camera.h"
#include "omnicap/config/scene.h"
#include "omnicap/drivers/aravis/aravis_driver.h"
#include "omnicap/drivers/sim/sim_driver.h"
#include "omnicap/pipeline/buffer_pool.h"
#include "support/camera_events.h"
#include "support/sim_gv_camera.h"
#include "support/small_rig.h"

namespace omnicap::drivers::aravis {
namespace {

using namespace std::chrono_literals;

/// Streams `camera` configured with `c` until it delivered `n` frames (or 5 s passed).
std::vector<std::vector<std::uint8_t>> stream(Camera& camera, const CameraConfig& c,
                                              std::size_t n) {
  auto pool = pipeline::BufferPool::create(camera.info().device, 16, frame_bytes(c));
  test::CameraEvents events(**pool);
  EXPECT_TRUE(camera.configure(c));
  EXPECT_TRUE(camera.start(**pool, events));
  (void)events.wait([&] { return events.frames.size() >= n; });
  EXPECT_TRUE(camera.stop());
  std::vector<std::vector<std::uint8_t>> out;
  for (auto& f : events.frames) out.push_back(std::move(f.bytes));
  return out;
}

TEST(SimGvCamera, ASimCameraOverGigEVisionDeliversWhatTheSimDriverDelivers) {
  if (!test::private_network_ready()) GTEST_SKIP() << test::private_network_problem();
  auto sim = sim::SimDriver::create(test::small_rig(2, 96), *config::default_scene(), {});
  ASSERT_TRUE(sim) << sim.error().message();
  auto images = (*sim)->images(1);
  ASSERT_TRUE(images) << images.error().message();
  auto served = test::SimGvCamera::create(test::test_address(1), "SIM01", (**images)[0]);
  ASSERT_TRUE(served) << served.error().message();

  CameraConfig c;
  c.width = 96;
  c.height = 96;
  c.frame_rate_hz = 20;
  c.exposure_us = 8000;
  c.gain_db = 2;
  for (PixelFormat format : {PixelFormat::mono8, PixelFormat::rgb8}) {
    c.pixel_format = format;
    // Straight from the sim driver.
    auto infos = (*sim)->discover();
    auto sim_camera = (*sim)->create((*infos)[1]);
    ASSERT_TRUE((*sim_camera)->open());
    const auto direct = stream(**sim_camera, c, 3);
    ASSERT_GE(direct.size(), 3u);

    // Over GigE Vision from the in-process fake, through the Aravis driver.
    auto driver = AravisDriver::create();
    ASSERT_TRUE(test::wait_for_devices(**driver, {"Aravis-Fake-SIM01"}));
    auto info = (*driver)->find("SIM01");
    ASSERT_TRUE(info) << info.error().message();
    auto camera = (*driver)->create_camera(*info);
    ASSERT_TRUE((*camera)->open());
    const auto over_gige = stream(**camera, c, 10);
    ASSERT_GE(over_gige.size(), 10u) << to_string(format);
    for (const auto& frame : over_gige) {
      ASSERT_EQ(frame.size(), direct[0].size());
      std::size_t first_diff = 0;
      while (first_diff < frame.size() && frame[first_diff] == direct[0][first_diff]) ++first_diff;
      EXPECT_TRUE(frame == direct[0])
          << to_string(format) << ": differs from the sim's frame at byte " << first_diff << " ("
          << static_cast<int>(frame[first_diff]) << " vs "
          << static_cast<int>(direct[0][first_diff]) << ")";
    }
    // And the image is not blank: the scene is there.
    std::size_t distinct = 0;
    for (std::size_t i = 1; i < direct[0].size(); ++i) distinct += direct[0][i] != direct[0][0];
    EXPECT_GT(distinct, direct[0].size() / 2);
  }
  EXPECT_GE((*served)->frames_filled(), 20u) << "fills";
}

}  // namespace
}  // namespace omnicap::drivers::aravis
