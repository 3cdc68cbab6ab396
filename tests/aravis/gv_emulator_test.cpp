// Our GigE Vision emulator (tests/support/gv_emulator) behind the Aravis driver, as a camera of
// its own process in the private network: discovered and opened by real Aravis, its frames
// streamed with every block id and its image as drawn, timestamped by its own clock in ticks of
// 125 MHz.

#include <gtest/gtest.h>

#include <chrono>
#include <cstddef>
#include <ctime>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "fake_camera.h"
#include "omnicap/drivers/aravis/aravis_driver.h"
#include "omnicap/drivers/aravis/gvcp_action.h"
#include "omnicap/pipeline/buffer_pool.h"
#include "omnicap/pipeline/capture_session.h"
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
  /// Streams the emulator's Mono8 frames of width x height at fps into collector_ until `count`
  /// came, and stops: camera_->stats() and collector_ then hold what came.
  void stream(int width, int height, double fps, std::size_t count) {
    camera_ = open_camera();
    ASSERT_TRUE(camera_);
    const CameraConfig c = emulator_config(width, height, fps);
    ASSERT_TRUE(camera_->configure(c)) << "configure";
    auto pool = pipeline::BufferPool::create("EMU01", 16, frame_bytes(c));
    ASSERT_TRUE(pool);
    pool_ = std::move(*pool);
    collector_ = std::make_unique<Collector>(*pool_);
    ASSERT_TRUE(camera_->start(*pool_, *collector_));
    ASSERT_TRUE(
        collector_->wait([&] { return collector_->frames.size() >= count; }, test::kWaitDeadline))
        << collector_->frame_count() << " frames";
    ASSERT_TRUE(camera_->stop());
  }

  std::unique_ptr<test::EmulatedCamera> emulator_;
  std::unique_ptr<AravisDriver> driver_;
  // Destroyed in reverse order: the collector before the pool it refers to, the camera before
  // the driver.
  std::unique_ptr<AravisCamera> camera_;
  std::unique_ptr<pipeline::BufferPool> pool_;
  std::unique_ptr<Collector> collector_;
};

TEST_F(OneEmulator, StreamsEveryFrameWithItsImageAndItsClocksTime) {
  // Two seconds at 50 fps: on a loaded host frames are lost in bursts (a receiver held back for
  // a tenth of a second loses five), which a tenth of 30 frames cannot hold (bench/history.md,
  // "issue 27's soak, run 11 failed").
  constexpr std::size_t kFrames = 100;
  ASSERT_NO_FATAL_FAILURE(stream(256, 256, 50, kFrames));
  const AravisCameraStats st = camera_->stats();
  const std::vector<FrameInfo> frames = collector_->infos();
  ASSERT_GE(frames.size(), kFrames);
  // Every block id is a frame or a counted gap (none on a quiet machine).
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
  for (const auto& f : collector_->frames) {
    const int base = f.bytes.at(0);
    EXPECT_EQ(f.bytes.at(1), static_cast<std::uint8_t>(base + 1));
    EXPECT_EQ(f.bytes.at(f.info.stride), static_cast<std::uint8_t>(base + 1));
    EXPECT_EQ(f.bytes.at(5 * f.info.stride + 7), static_cast<std::uint8_t>(base + 12));
  }
}

// Frames of 64 x 48 (3 kB, three packets): the stream's socket holds a tenth of a second of
// them, 1 MiB at least (automatic_socket_buffer_bytes), where Aravis' AUTO sized it to one
// payload, which nearly every such frame overflowed (bench/history.md has the figures).
class OneTinyEmulator : public OneEmulator {
 protected:
  std::vector<std::string> emulator_options() override {
    return {"--width", "64", "--height", "48", "--fps", "50"};
  }
};

TEST_F(OneTinyEmulator, StreamsSmallFramesAsWellAsLargeOnes) {
  ASSERT_NO_FATAL_FAILURE(stream(64, 48, 50, 100));
  const AravisCameraStats st = camera_->stats();
  EXPECT_EQ(st.socket_buffer_wanted, automatic_socket_buffer_bytes(64 * 48, 50));
  EXPECT_EQ(st.socket_buffer_wanted, std::size_t{1} << 20);
  // As OneEmulator's frames of 256 x 256: a tenth lost is a loaded machine, more a broken stream.
  const std::size_t frames = collector_->frame_count();
  // Lost: the ids missing between frames and the failed buffers outside those gaps.
  EXPECT_LE(st.id_gaps + st.failed_outside_gaps, frames / 10)
      << st.id_gaps << " ids missing, " << st.failed << " failed buffers ("
      << st.failed_by_status[1] << " timed out), of " << frames << " frames";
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

// A capture of a camera that sends chunk data sizes its buffers to the camera's payload (the
// image and the chunks), not to the image: before, its start was refused.
TEST_F(OneEmulatorWithChunks, ACaptureSizesItsBuffersToThePayloadWithTheChunks) {
  auto info = driver_->find(emulator_->id());
  ASSERT_TRUE(info);
  auto camera = driver_->create_camera(*info);
  ASSERT_TRUE(camera);
  std::vector<std::unique_ptr<Camera>> list;
  list.push_back(std::move(*camera));
  pipeline::CaptureSettings settings;
  settings.camera = emulator_config(256, 256, 50);
  settings.buffers = 16;
  settings.lossless.push_back({});
  auto session = pipeline::CaptureSession::create(std::move(list), settings);
  ASSERT_TRUE(session) << session.error().message();
  const auto started = (*session)->start();
  ASSERT_TRUE(started) << started.error().message();
  std::uint64_t sets = 0;
  std::thread consumer([&] {
    (*session)->ring().lossless(0).take_until_closed(
        [&](pipeline::LosslessConsumer::Delivery&) { ++sets; });
  });
  EXPECT_TRUE(test::wait_until([&] { return (*session)->ring().stats().sets_complete >= 10; }))
      << "sets flow";
  (*session)->stop();
  consumer.join();
  EXPECT_GE(sets, 10U);
}

/// The PTP time line's now (the emulators' master is this host's CLOCK_REALTIME).
std::int64_t ptp_now_ns() {
  timespec ts{};
  ::clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

// Two cameras whose clocks start 5 ms apart and drift 100 ppm apart lock to the master; a
// scheduled ACTION_CMD for one group exposes the camera armed for it at the action's time, on
// its clock, and the camera armed for another group exposes nothing and does not acknowledge.
TEST(TwoEmulatorsOnPtp, AScheduledActionExposesItsGroupAtItsTimeAndNoOtherCamera) {
  if (!test::private_network_ready()) GTEST_SKIP() << test::private_network_problem();
  const std::vector<std::string> size = {"--width", "256", "--height", "256", "--fps", "20"};
  auto with = [&](std::vector<std::string> more) {
    more.insert(more.end(), size.begin(), size.end());
    return more;
  };
  test::EmulatedCamera a(test::test_address(1), "EMU01",
                         with({"--clock-offset-ms", "3", "--drift-ppm", "50"}));
  test::EmulatedCamera b(test::test_address(2), "EMU02",
                         with({"--clock-offset-ms", "-2", "--drift-ppm", "-50"}));
  AravisOptions o;
  o.ptp = true;
  auto driver = AravisDriver::create(o);
  ASSERT_TRUE(driver);
  ASSERT_TRUE(test::wait_for_devices(**driver, {a.id(), b.id()}));
  auto cam_a = test::open_camera(**driver, a.id());
  auto cam_b = test::open_camera(**driver, b.id());
  ASSERT_TRUE(cam_a && cam_b);
  CameraConfig c = emulator_config(256, 256, 20);
  c.trigger.mode = TriggerMode::software;  // no frames but triggered ones
  for (AravisCamera* cam : {cam_a.get(), cam_b.get()}) {
    const auto configured = cam->configure(c);
    ASSERT_TRUE(configured) << configured.error().message();
  }
  // Locked: Listening 0.5 s, then the servo takes a 3 ms offset below 1 us in about 2.4 s.
  std::string state_a, state_b;
  ASSERT_TRUE(test::wait_until(
      [&] {
        state_a = cam_a->ptp_status().value_or("?");
        state_b = cam_b->ptp_status().value_or("?");
        return state_a == "Slave" && state_b == "Slave";
      },
      std::chrono::seconds(10), std::chrono::milliseconds(100)))
      << state_a << " " << state_b;
  ASSERT_TRUE(cam_a->arm_action_trigger(1, 7, 1));
  ASSERT_TRUE(cam_b->arm_action_trigger(1, 8, 1));  // another group
  auto pool_a = pipeline::BufferPool::create("EMU01", 8, frame_bytes(c));
  auto pool_b = pipeline::BufferPool::create("EMU02", 8, frame_bytes(c));
  ASSERT_TRUE(pool_a && pool_b);
  Collector frames_a(**pool_a), frames_b(**pool_b);
  ASSERT_TRUE(cam_a->start(**pool_a, frames_a));
  ASSERT_TRUE(cam_b->start(**pool_b, frames_b));

  // 300 ms ahead on the PTP time line, in the cameras' 8 ns ticks.
  const std::int64_t at_ns = (ptp_now_ns() + 300'000'000) / 8 * 8;
  ActionCommand action;
  action.device_key = 1;
  action.group_key = 7;
  action.group_mask = 1;
  action.action_time = static_cast<std::uint64_t>(at_ns / 8);
  action.ack_required = true;
  // To each camera's address: the private network's loopback has no route for a broadcast
  // (a rig broadcasts on its cameras' interface; the cameras decide alike).
  std::vector<ActionAck> acks;
  for (const std::string& to : {a.address(), b.address()}) {
    auto answered = send_action_command(action, to, kGvcpPort, {}, 200);
    ASSERT_TRUE(answered) << answered.error().message();
    acks.insert(acks.end(), answered->begin(), answered->end());
  }
  ASSERT_EQ(acks.size(), 1U) << "only the camera of group 7 answers";
  EXPECT_EQ(acks.front().from, a.address());
  EXPECT_EQ(acks.front().status, 0);
  ASSERT_TRUE(frames_a.wait([&] { return frames_a.frames.size() >= 1; }, test::kWaitDeadline));
  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // time for a wrong frame to come
  ASSERT_TRUE(cam_a->stop());
  ASSERT_TRUE(cam_b->stop());
  const std::vector<FrameInfo> got = frames_a.infos();
  ASSERT_EQ(got.size(), 1U) << "one action, one frame";
  EXPECT_EQ(got[0].device_timestamp_ns, at_ns) << "exposed at the action's time, on its clock";
  EXPECT_EQ(frames_b.frame_count(), 0U) << "the camera of group 8 exposed nothing";
}

}  // namespace
}  // namespace omnicap::drivers::aravis
