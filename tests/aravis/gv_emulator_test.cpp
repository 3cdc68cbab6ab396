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
#include "open_camera.h"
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
    emulator_ =
        std::make_unique<test::EmulatedCamera>(test::test_address(1), "EMU01", emulator_options());
    auto driver = AravisDriver::create(options());
    ASSERT_TRUE(driver);
    driver_ = std::move(*driver);
    ASSERT_TRUE(test::wait_for_devices(*driver_, {emulator_->id()}))
        << "the emulator was not discovered";
  }
  virtual std::vector<std::string> emulator_options() {
    return {"--width", "256", "--height", "256", "--fps", "50"};
  }
  virtual AravisOptions options() { return {}; }

  std::unique_ptr<AravisCamera> open_camera() {
    return test::open_camera(*driver_, emulator_->id());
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

TEST(ChunkIds, GapsCountEveryFrameTheCameraTookAndTicksBecomeNanoseconds) {
  EXPECT_EQ(chunk_frame_id_gap(7, 8), 0U);
  EXPECT_EQ(chunk_frame_id_gap(65535, 65537), 1U);  // no 16-bit wrap
  EXPECT_EQ(chunk_frame_id_gap(9, 3), 0U);          // counting again
  EXPECT_EQ(ticks_to_ns(125'000'000, 125'000'000), 1'000'000'000);
  EXPECT_EQ(ticks_to_ns(3, 1'000'000'000), 3);
  EXPECT_EQ(ticks_to_ns(3, 0), 3);
  // A 2025 PTP time in 8 ns ticks: the product overflows 64 bits, the result does not.
  const std::uint64_t ticks = 1'766'000'000ULL * 125'000'000ULL + 5;
  EXPECT_EQ(ticks_to_ns(ticks, 125'000'000), 1'766'000'000LL * 1'000'000'000LL + 40);
}

/// An emulator that sends chunk data and loses every 7th frame inside itself.
class OneEmulatorWithChunks : public OneEmulator {
 protected:
  static constexpr std::uint64_t kFirstId = 0x1'0000'0000ULL;
  std::vector<std::string> emulator_options() override {
    // Its counter starts past 32 bits: ids no 16-bit block id arithmetic could follow.
    return {"--width",
            "256",
            "--height",
            "256",
            "--fps",
            "50",
            "--chunks",
            "--drop-every",
            "7",
            "--first-frame-id",
            std::to_string(kFirstId)};
  }
  AravisOptions options() override {
    AravisOptions o;
    o.chunks = true;
    return o;
  }
};

// ChunkTimestamp is in ticks of the tick frequency (125 MHz here), not nanoseconds; the frame
// the camera took and never sent shows only in its chunk frame id (the block ids run on).
TEST_F(OneEmulatorWithChunks, TimesAreTheChunksInNanosecondsAndADroppedFrameIsFoundByItsId) {
  auto camera = open_camera();
  ASSERT_TRUE(camera);
  const CameraConfig c = emulator_config(256, 256, 50);
  ASSERT_TRUE(camera->configure(c)) << "configure";
  EXPECT_TRUE(camera->chunks_active());
  // The payload holds the chunks too (56 bytes here): room for them beyond the image.
  auto pool = pipeline::BufferPool::create("EMU01", 16, frame_bytes(c) + 4096);
  ASSERT_TRUE(pool);
  Collector collector(**pool);
  const auto started = camera->start(**pool, collector);
  ASSERT_TRUE(started) << started.error().message();
  ASSERT_TRUE(collector.wait([&] { return collector.frames.size() >= 30; }, test::kWaitDeadline))
      << collector.frame_count() << " frames";
  ASSERT_TRUE(camera->stop());
  const AravisCameraStats st = camera->stats();
  const std::vector<FrameInfo> frames = collector.infos();
  std::uint64_t dropped_ids = 0;
  for (std::size_t i = 1; i < frames.size(); ++i) {
    const std::uint64_t gap = chunk_frame_id_gap(frames[i - 1].frame_id, frames[i].frame_id);
    // The 7th, 14th, ... frame the camera took is missing (the block ids of the same frames
    // are consecutive).
    for (std::uint64_t missing = frames[i - 1].frame_id + 1; missing < frames[i].frame_id;
         ++missing) {
      if ((missing - kFirstId + 1) % 7 == 0) ++dropped_ids;
    }
    EXPECT_GE(frames[i].frame_id, kFirstId) << "the chunk's frame id, not the block id";
    const std::int64_t dt = static_cast<std::int64_t>(frames[i].device_timestamp_ns) -
                            static_cast<std::int64_t>(frames[i - 1].device_timestamp_ns);
    EXPECT_NEAR(static_cast<double>(dt), 20e6 * static_cast<double>(gap + 1), 2e6)
        << "frame " << i << ": ChunkTimestamp in ns";
  }
  EXPECT_GE(dropped_ids, frames.size() / 7 - 1);
  EXPECT_GE(st.id_gaps, dropped_ids) << "the dropped frames are counted as lost";
  EXPECT_EQ(st.failed, 0U) << "no buffer failed: the block ids never showed the loss";
}

}  // namespace
}  // namespace omnicap::drivers::aravis
