// Our GigE Vision emulator (tests/support/gv_emulator) behind the Aravis driver, as a camera of
// its own process in the private network: discovered and opened by real Aravis, its frames
// streamed with every block id and its image as drawn, timestamped by its own clock in ticks of
// 125 MHz.

#include <gtest/gtest.h>

#include <chrono>
#include <memory>
#include <string>
#include <vector>

#include "fake_camera.h"
#include "omnicap/drivers/aravis/aravis_driver.h"
#include "omnicap/pipeline/buffer_pool.h"
#include "support/camera_events.h"
#include "support/wait.h"

namespace omnicap::drivers::aravis {
namespace {

using Collector = test::CameraEvents;

CameraConfig emulator_config(int width, int height, double fps) {
  CameraConfig c;
  c.width = width;
  c.height = height;
  c.pixel_format = PixelFormat::mono8;
  c.frame_rate_hz = fps;
  c.exposure_us = 1000;
  return c;
}

class OneEmulator : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!test::private_network_ready()) GTEST_SKIP() << test::private_network_problem();
    emulator_ = std::make_unique<test::EmulatedCamera>(
        test::test_address(1), "EMU01",
        std::vector<std::string>{"--width", "256", "--height", "256", "--fps", "50"});
    auto driver = AravisDriver::create(options());
    ASSERT_TRUE(driver);
    driver_ = std::move(*driver);
    ASSERT_TRUE(test::wait_for_devices(*driver_, {emulator_->id()}))
        << "the emulator was not discovered";
  }
  virtual AravisOptions options() { return {}; }

  std::unique_ptr<AravisCamera> open_camera() {
    auto info = driver_->find(emulator_->id());
    EXPECT_TRUE(info) << info.error().message();
    if (!info) return nullptr;
    auto camera = driver_->create_camera(*info);
    EXPECT_TRUE(camera) << camera.error().message();
    if (!camera) return nullptr;
    auto opened = (*camera)->open();
    EXPECT_TRUE(opened) << opened.error().message();
    return std::move(*camera);
  }

  std::unique_ptr<test::EmulatedCamera> emulator_;
  std::unique_ptr<AravisDriver> driver_;
};

TEST_F(OneEmulator, StreamsEveryFrameWithItsImageAndItsClocksTime) {
  auto camera = open_camera();
  ASSERT_TRUE(camera);
  const CameraConfig c = emulator_config(256, 256, 50);
  ASSERT_TRUE(camera->configure(c)) << "configure";
  auto pool = pipeline::BufferPool::create("EMU01", 16, frame_bytes(c));
  ASSERT_TRUE(pool);
  Collector collector(**pool);
  ASSERT_TRUE(camera->start(**pool, collector));
  ASSERT_TRUE(collector.wait([&] { return collector.frames.size() >= 30; }, test::kWaitDeadline))
      << collector.frame_count() << " frames";
  ASSERT_TRUE(camera->stop());
  const AravisCameraStats st = camera->stats();
  const std::vector<FrameInfo> frames = collector.infos();
  ASSERT_GE(frames.size(), 30U);
  // Every block id is a frame or a counted gap (none on a quiet machine: frames of 256 x 256;
  // smaller ones overflow the socket buffer Aravis sizes to the payload, measured at 64 x 48).
  std::uint64_t gaps = 0;
  for (std::size_t i = 1; i < frames.size(); ++i) {
    const std::uint32_t gap = frame_id_gap(static_cast<std::uint16_t>(frames[i - 1].frame_id),
                                           static_cast<std::uint16_t>(frames[i].frame_id));
    gaps += gap;
    // 50 fps on the device's clock: 20 ms a frame, each frame's time its own (the emulator sends
    // late on a loaded machine, and stamps the time it was due).
    const std::int64_t dt = static_cast<std::int64_t>(frames[i].device_timestamp_ns) -
                            static_cast<std::int64_t>(frames[i - 1].device_timestamp_ns);
    EXPECT_NEAR(static_cast<double>(dt), 20e6 * (gap + 1), 2e6) << "frame " << i;
  }
  EXPECT_EQ(st.id_gaps, gaps);
  EXPECT_LE(gaps, frames.size() / 10) << "a tenth lost is a loaded machine, more a broken stream";
  EXPECT_EQ(st.timestamp_tick_hz, 125'000'000U) << "the emulator's tick frequency, read";
  // The emulator's ramp: (x + y + its frame count) mod 256.
  for (const auto& f : collector.frames) {
    const int base = f.bytes.at(0);
    EXPECT_EQ(f.bytes.at(1), static_cast<std::uint8_t>(base + 1));
    EXPECT_EQ(f.bytes.at(f.info.stride), static_cast<std::uint8_t>(base + 1));
    EXPECT_EQ(f.bytes.at(5 * f.info.stride + 7), static_cast<std::uint8_t>(base + 12));
  }
}

}  // namespace
}  // namespace omnicap::drivers::aravis
