// One real arv-fake-gv-camera-0.8 behind the Aravis driver: discovery, opening by id, serial and
// address, capabilities, configuration read back from the camera, streaming with every block id
// accounted for across the 65535 -> 1 wrap, zero copy into the pool, software and hardware
// trigger, packet loss counted by buffer status, PTP and chunks reported as not available, and
// clear errors for a wrong feature name or value.

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cstddef>
#include <memory>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "fake_camera.h"
#include "omnicap/drivers/aravis/aravis_driver.h"
#include "omnicap/pipeline/buffer_pool.h"
#include "open_camera.h"
#include "support/camera_events.h"
#include "support/process.h"
#include "support/wait.h"

namespace omnicap::drivers::aravis {
namespace {

using namespace std::chrono_literals;

TEST(FrameIdGap, CountsMissingIdsAcrossTheWrapThatSkipsZero) {
  EXPECT_EQ(frame_id_gap(1, 2), 0u);
  EXPECT_EQ(frame_id_gap(65400, 65401), 0u);
  EXPECT_EQ(frame_id_gap(65535, 1), 0u);  // 0 is not an id
  EXPECT_EQ(frame_id_gap(65534, 1), 1u);  // 65535 missing
  EXPECT_EQ(frame_id_gap(65535, 3), 2u);  // 1 and 2 missing
  EXPECT_EQ(frame_id_gap(10, 15), 4u);
  EXPECT_EQ(frame_id_gap(7, 7), 65534u);  // a repeat is a full wrap away
}

TEST(HardwareTriggerSequence, CountsPulsesByIdsAndAfterAReconnectByTime) {
  EXPECT_EQ(hardware_trigger_sequence(std::nullopt, false, 0, 0, 10), 0u);  // the take's first
  EXPECT_EQ(hardware_trigger_sequence(4, true, 0, 100'000'000, 10), 5u);
  EXPECT_EQ(hardware_trigger_sequence(4, true, 2, 300'000'000, 10), 7u);  // 2 pulses lost
  // Ids started over (a reconnect): 1.04 s at 10 Hz is 10 pulses.
  EXPECT_EQ(hardware_trigger_sequence(4, false, 0, 1'040'000'000, 10), 14u);
  EXPECT_EQ(hardware_trigger_sequence(4, false, 0, 1'000, 10), 5u);  // at least the next one
}

TEST(AutomaticSocketBuffer, HoldsATenthOfASecondAtLeastTwoFramesAndOneMebibyte) {
  constexpr std::size_t kMiB = std::size_t{1} << 20;
  EXPECT_EQ(automatic_socket_buffer_bytes(4 * kMiB, 50), 5 * 4 * kMiB);  // 5 frames at 50 fps
  EXPECT_EQ(automatic_socket_buffer_bytes(4 * kMiB, 10), 2 * 4 * kMiB);  // never below two
  EXPECT_EQ(automatic_socket_buffer_bytes(3072, 200), kMiB);             // tiny frames, fast
  EXPECT_EQ(automatic_socket_buffer_bytes(4 * kMiB, 0), 3 * 4 * kMiB);   // unknown rate: 30
  EXPECT_EQ(automatic_socket_buffer_bytes(4 * kMiB, 25, 0.5), 13 * 4 * kMiB);
  EXPECT_EQ(automatic_socket_buffer_bytes(std::size_t{1} << 30, 100), std::size_t{1} << 30);
}

TEST(SocketBufferShortfall, NamesTheCameraTheSizesAndHowToRaiseTheHostsCap) {
  constexpr std::size_t kMiB = std::size_t{1} << 20;
  AravisCameraStats cut;
  cut.socket_buffer_wanted = 12 * kMiB;
  cut.socket_buffer_bytes = 4 * kMiB;
  EXPECT_EQ(socket_buffer_shortfall("cam03", cut),
            "cam03: the GigE receive buffer is 4.00 MiB, the host's net.core.rmem_max, of the "
            "12.00 MiB it wants: frames that come while a busy host holds the receive thread "
            "back may be lost; raise it (sysctl -w net.core.rmem_max=12582912; docs/aravis.md, "
            "\"The host\")");
  AravisCameraStats whole = cut;
  whole.socket_buffer_bytes = whole.socket_buffer_wanted;
  EXPECT_EQ(socket_buffer_shortfall("cam03", whole), "");
  EXPECT_EQ(socket_buffer_shortfall("cam03", AravisCameraStats{}), "");  // no GigE stream yet
}

TEST(StreamBufferCount, FollowsTheFrameRateWithinBounds) {
  EXPECT_EQ(stream_buffer_count(25), 7u);
  EXPECT_EQ(stream_buffer_count(1), 4u);
  EXPECT_EQ(stream_buffer_count(1000), 64u);
  EXPECT_EQ(stream_buffer_count(100, 0.5), 50u);
}

using Collector = test::CameraEvents;

/// The receive buffers of the UDP sockets in this network namespace (the test's own: its fakes
/// and its streams), as `ss` shows them (skmem's rb: the kernel's sk_rcvbuf, twice what
/// SO_RCVBUF granted: socket(7)).
std::vector<std::size_t> udp_receive_buffers() {
  const test::ProcessResult r = test::run_process("/usr/bin/ss", {"-uamnH"});
  EXPECT_EQ(r.exit_code, 0) << "/usr/bin/ss -uamnH (iproute2): " << r.err;
  std::vector<std::size_t> out;
  for (std::size_t at = r.out.find(",rb"); at != std::string::npos;
       at = r.out.find(",rb", at + 3)) {
    out.push_back(std::stoull(r.out.substr(at + 3)));
  }
  return out;
}

/// Mono8 samples of the fake's diagonal ramp in `f`: (0,0), (1,0), (0,1), (5,7).
std::array<int, 4> ramp_samples(const Collector::Frame& f) {
  const auto at = [&](int x, int y) {
    return static_cast<int>(
        f.bytes.at(static_cast<std::size_t>(y) * f.info.stride + static_cast<std::size_t>(x)));
  };
  return {at(0, 0), at(1, 0), at(0, 1), at(5, 7)};
}

/// The fake scales its pattern by 1 + gain + log10(exposure / 10 ms): at 10 ms and no gain the
/// ramp is as drawn; at 1 ms it is all black.
CameraConfig small_config(double fps = 50) {
  CameraConfig c;
  c.width = 256;
  c.height = 256;
  c.pixel_format = PixelFormat::mono8;
  c.frame_rate_hz = fps;
  c.exposure_us = std::min(10000.0, 1e6 / fps);
  return c;
}

/// One fake on 127.0.0.2 and a driver.
class OneFake : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!test::private_network_ready()) GTEST_SKIP() << test::private_network_problem();
    fake_ = std::make_unique<test::FakeCamera>(test::test_address(1), "GV01", lost_per_thousand());
    auto driver = AravisDriver::create(options());
    ASSERT_TRUE(driver);
    driver_ = std::move(*driver);
    ASSERT_TRUE(test::wait_for_devices(*driver_, {fake_->id()}))
        << "the fake camera was not discovered";
  }
  virtual int lost_per_thousand() { return 0; }
  virtual AravisOptions options() { return {}; }

  std::unique_ptr<AravisCamera> open_camera() { return test::open_camera(*driver_, fake_->id()); }

  std::unique_ptr<test::FakeCamera> fake_;
  std::unique_ptr<AravisDriver> driver_;
};

TEST_F(OneFake, IsDiscoveredAndFoundByIdSerialAndAddress) {
  auto devices = list_devices();  // a discovery of its own, through no driver
  ASSERT_TRUE(devices);
  ASSERT_EQ(devices->size(), 1u);
  const DeviceEntry& d = devices->front();
  EXPECT_EQ(d.id, "Aravis-Fake-GV01");
  EXPECT_EQ(d.serial, "GV01");
  EXPECT_EQ(d.address, test::test_address(1));
  EXPECT_EQ(d.interface, "GigEVision");
  for (const std::string& name : {d.id, d.serial, d.address}) {
    auto found = find_device(*devices, name);
    ASSERT_TRUE(found) << name;
    EXPECT_EQ(found->id, d.id);
  }
  auto missing = find_device(*devices, "GV99");
  ASSERT_FALSE(missing);
  EXPECT_NE(missing.error().message().find("GV99"), std::string::npos);
  EXPECT_NE(missing.error().message().find("Aravis-Fake-GV01"), std::string::npos);

  auto info = driver_->find("GV01");
  ASSERT_TRUE(info) << info.error().message();
  const CameraCapabilities& caps = info->capabilities;
  EXPECT_EQ(caps.max_width, 2048);
  EXPECT_EQ(caps.max_height, 2048);
  EXPECT_NE(std::find(caps.pixel_formats.begin(), caps.pixel_formats.end(), PixelFormat::mono8),
            caps.pixel_formats.end());
  EXPECT_NE(std::find(caps.pixel_formats.begin(), caps.pixel_formats.end(), PixelFormat::rgb8),
            caps.pixel_formats.end());
  EXPECT_TRUE(caps.software_trigger);
  EXPECT_EQ(caps.trigger_lines, 1);  // the fake's TriggerSource: Software, Line0
  EXPECT_EQ(caps.frame_id_cycle, 65535u);
  EXPECT_GE(caps.max_frame_rate_hz, 100);
  // The fake stamps frames with the host's wall clock, but nothing about a camera says so: one
  // clock without PTP is the user's word (AravisOptions::shared_clock), never a vendor string.
  EXPECT_FALSE(caps.shared_clock);
  EXPECT_FALSE(caps.action_trigger) << "the fake has no ActionControl";
  AravisOptions declared;
  declared.shared_clock = true;
  auto shared = AravisDriver::create(declared);
  ASSERT_TRUE(shared);
  auto declared_info = (*shared)->find("GV01");
  ASSERT_TRUE(declared_info) << declared_info.error().message();
  EXPECT_TRUE(declared_info->capabilities.shared_clock);
}

TEST_F(OneFake, ConfigurationReachesTheCamera) {
  auto camera = open_camera();
  ASSERT_TRUE(camera);
  CameraConfig c = small_config(40);
  c.pixel_format = PixelFormat::mono16;
  c.exposure_us = 2500;
  c.gain_db = 3;
  ASSERT_TRUE(camera->configure(c));
  EXPECT_EQ(*camera->feature("Width"), "256");
  EXPECT_EQ(*camera->feature("Height"), "256");
  EXPECT_EQ(*camera->feature("OffsetX"), "896");  // centred on the 2048 sensor
  EXPECT_EQ(*camera->feature("OffsetY"), "896");
  EXPECT_EQ(*camera->feature("PixelFormat"), "Mono16");
  EXPECT_DOUBLE_EQ(std::stod(*camera->feature("AcquisitionFrameRate")), 40.0);
  EXPECT_DOUBLE_EQ(std::stod(*camera->feature("ExposureTimeAbs")), 2500.0);
  EXPECT_EQ(*camera->feature("GainRaw"), "3");
  EXPECT_EQ(*camera->feature("TriggerMode"), "Off");
  EXPECT_EQ(*camera->feature("PayloadSize"), "131072");
  // A named feature, set and read back.
  ASSERT_TRUE(camera->set_feature({"TestRegister", "1234"}));
  EXPECT_EQ(*camera->feature("TestRegister"), "1234");
}

TEST_F(OneFake, AWrongFeatureNameOrValueIsAnErrorNamingCameraAndFeature) {
  auto camera = open_camera();
  ASSERT_TRUE(camera);
  auto no_such = camera->set_feature({"NoSuchFeature", "1"});
  ASSERT_FALSE(no_such);
  const std::string m1 = no_such.error().message();
  EXPECT_NE(m1.find("aravis:Aravis-Fake-GV01"), std::string::npos) << m1;
  EXPECT_NE(m1.find("'NoSuchFeature'"), std::string::npos) << m1;
  EXPECT_NE(m1.find("no such feature"), std::string::npos) << m1;

  auto bad_entry = camera->set_feature({"PixelFormat", "Mono12"});
  ASSERT_FALSE(bad_entry);
  const std::string m2 = bad_entry.error().message();
  EXPECT_NE(m2.find("'PixelFormat'"), std::string::npos) << m2;
  EXPECT_NE(m2.find("'Mono12' is not one of its values"), std::string::npos) << m2;
  EXPECT_NE(m2.find("Mono8"), std::string::npos) << m2;

  auto out_of_range = camera->set_feature({"GainRaw", "99"});
  ASSERT_FALSE(out_of_range);
  EXPECT_NE(out_of_range.error().message().find("'GainRaw'"), std::string::npos)
      << out_of_range.error().message();

  auto read_only = camera->set_feature({"SensorWidth", "100"});
  ASSERT_FALSE(read_only);
  EXPECT_NE(read_only.error().message().find("'SensorWidth'"), std::string::npos)
      << read_only.error().message();

  // Through configure(): a hardware trigger on the falling edge the fake does not have.
  CameraConfig c = small_config();
  c.trigger.mode = TriggerMode::hardware;
  c.trigger.edge = TriggerEdge::falling;
  auto falling = camera->configure(c);
  ASSERT_FALSE(falling);
  const std::string m3 = falling.error().message();
  EXPECT_NE(m3.find("aravis:Aravis-Fake-GV01: feature 'TriggerActivation'"), std::string::npos)
      << m3;
  EXPECT_NE(m3.find("RisingEdge"), std::string::npos) << m3;
  // And a value the capabilities refuse before the camera is asked.
  c = small_config();
  c.width = 4096;
  auto too_wide = camera->configure(c);
  ASSERT_FALSE(too_wide);
  EXPECT_NE(too_wide.error().message().find("aravis:Aravis-Fake-GV01: width"), std::string::npos)
      << too_wide.error().message();
}

class OneFakeWithBadOption : public OneFake {
  AravisOptions options() override {
    AravisOptions o;
    o.features = {{"ExposureTimeAbs", "100"}, {"Gian", "2"}};
    return o;
  }
};

TEST_F(OneFakeWithBadOption, ARigFeatureWithATypoFailsConfigure) {
  auto camera = open_camera();
  ASSERT_TRUE(camera);
  auto ok = camera->configure(small_config());
  ASSERT_FALSE(ok);
  EXPECT_NE(ok.error().message().find("aravis:Aravis-Fake-GV01: feature 'Gian'"), std::string::npos)
      << ok.error().message();
  EXPECT_EQ(camera->state(), CameraState::open);
}

TEST_F(OneFake, ArmingForActionCommandsNamesTheFeatureTheFakeLacks) {
  auto camera = open_camera();
  ASSERT_TRUE(camera);
  auto armed = camera->arm_action_trigger(0x1234, 1, 0xffffffff);
  ASSERT_FALSE(armed);  // the fake has no action control
  EXPECT_NE(armed.error().message().find(
                "aravis:Aravis-Fake-GV01: feature 'ActionDeviceKey': the camera has no such"),
            std::string::npos)
      << armed.error().message();
  // Nor does configure() take the action trigger mode from it.
  CameraConfig c = small_config();
  c.trigger.mode = TriggerMode::action;
  auto refused = camera->configure(c);
  ASSERT_FALSE(refused);
  EXPECT_NE(refused.error().message().find("trigger.mode"), std::string::npos)
      << refused.error().message();
  EXPECT_NE(refused.error().message().find("takes no action commands"), std::string::npos)
      << refused.error().message();
}

TEST_F(OneFake, PtpAndChunksAreReportedNotAvailable) {
  auto camera = open_camera();
  ASSERT_TRUE(camera);
  auto ptp = camera->ptp_status();
  ASSERT_TRUE(ptp);
  EXPECT_EQ(*ptp, "not available");
  EXPECT_FALSE(camera->chunks_active());
  ASSERT_TRUE(camera->close());

  AravisOptions with_ptp;
  with_ptp.ptp = true;
  auto driver = AravisDriver::create(with_ptp);
  auto info = (*driver)->find("GV01");
  ASSERT_TRUE(info);
  auto ptp_camera = (*driver)->create_camera(*info);
  ASSERT_TRUE(ptp_camera);
  ASSERT_TRUE((*ptp_camera)->open());
  auto refused = (*ptp_camera)->configure(small_config());
  ASSERT_FALSE(refused);
  EXPECT_NE(refused.error().message().find("PTP was asked for but is not available"),
            std::string::npos)
      << refused.error().message();

  AravisOptions with_chunks;
  with_chunks.chunks = true;
  auto driver2 = AravisDriver::create(with_chunks);
  auto chunk_camera = (*driver2)->create_camera(*info);
  ASSERT_TRUE(chunk_camera);
  ASSERT_TRUE((*ptp_camera)->close());
  ASSERT_TRUE((*chunk_camera)->open());
  auto refused2 = (*chunk_camera)->configure(small_config());
  ASSERT_FALSE(refused2);
  EXPECT_NE(refused2.error().message().find("chunk timestamps and frame ids"), std::string::npos)
      << refused2.error().message();
}

/// Frames `frames` in order, each id the one after the last: GigE Vision's 1..65535 wrap.
void expect_consecutive(const std::vector<FrameInfo>& frames) {
  for (std::size_t i = 1; i < frames.size(); ++i) {
    EXPECT_EQ(frame_id_gap(static_cast<std::uint16_t>(frames[i - 1].frame_id),
                           static_cast<std::uint16_t>(frames[i].frame_id)),
              0u)
        << "after " << frames[i - 1].frame_id << " came " << frames[i].frame_id;
  }
}

TEST_F(OneFake, StreamsZeroCopyWithEveryFrameIdAccountedForAcrossTheWrap) {
  auto camera = open_camera();
  ASSERT_TRUE(camera);
  const CameraConfig c = small_config(100);
  ASSERT_TRUE(camera->configure(c));
  auto pool = pipeline::BufferPool::create("GV01", 32, frame_bytes(c));
  ASSERT_TRUE(pool);
  Collector collector(**pool);
  ASSERT_TRUE(camera->start(**pool, collector));
  EXPECT_EQ(camera->state(), CameraState::streaming);
  // 150 frames at 100 fps: past the fake's first id 65400, through 65535, on to 1 and beyond
  // (1.5 s on an idle machine; the fake was seen sending at 60 % of its rate on a loaded one).
  ASSERT_TRUE(collector.wait([&] { return collector.frames.size() >= 150; }, test::kWaitDeadline))
      << collector.frame_count() << " frames";
  // The stream's socket holds a tenth of a second of frames (at least 1 MiB), as far as the
  // host's net.core.rmem_max allows, not the one frame of Aravis' AUTO.
  const AravisCameraStats streaming = camera->stats();
  EXPECT_EQ(streaming.socket_buffer_wanted, automatic_socket_buffer_bytes(65536, 100));
  const std::size_t rmem_max = host_rmem_max();
  EXPECT_EQ(streaming.socket_buffer_bytes, rmem_max > 0
                                               ? std::min(streaming.socket_buffer_wanted, rmem_max)
                                               : streaming.socket_buffer_wanted);
  const std::vector<std::size_t> buffers = udp_receive_buffers();
  EXPECT_NE(std::find(buffers.begin(), buffers.end(), 2 * streaming.socket_buffer_bytes),
            buffers.end())
      << "no UDP socket with a receive buffer of 2 x " << streaming.socket_buffer_bytes
      << " bytes (net.core.rmem_max " << rmem_max << ")";
  ASSERT_TRUE(camera->stop());
  const std::vector<FrameInfo> frames = collector.infos();
  EXPECT_EQ((*pool)->in_use(), 0u);  // every buffer back in the pool after stop()
  const AravisCameraStats st = camera->stats();
  ASSERT_GE(frames.size(), 140u);  // 65402 .. 65535 is 134
  // The fake counts from 65400; Aravis never delivers that very first block (measured: the
  // stream starts at 65401), and the driver skips the next, sent off the frame grid at once.
  EXPECT_GE(frames.front().frame_id, 65402u);
  EXPECT_LE(frames.front().frame_id, 65405u);  // one may be lost on a loaded machine
  EXPECT_EQ(camera->stats().skipped_at_start, 1u);
  // Every block id is a delivered frame or a counted gap (none on a quiet machine; a frame may
  // be lost on a loaded one, when the receiving thread is not scheduled in time).
  std::uint64_t gaps = 0;
  bool wrapped = false;
  for (std::size_t i = 1; i < frames.size(); ++i) {
    gaps += frame_id_gap(static_cast<std::uint16_t>(frames[i - 1].frame_id),
                         static_cast<std::uint16_t>(frames[i].frame_id));
    wrapped = wrapped || frames[i].frame_id < frames[i - 1].frame_id;
  }
  EXPECT_TRUE(wrapped);  // ... 65535, 1, ...
  EXPECT_EQ(st.id_gaps, gaps);
  // The accounting above is exact; how much is lost depends on the machine: with two busy
  // loops beside the test, the fake (a process of its own) was seen losing 4 of 150 frames.
  // A tenth is a stream that works, not one that is broken.
  constexpr std::size_t kLossShareOnALoadedMachine = 10;
  EXPECT_LE(st.id_gaps + st.failed, frames.size() / kLossShareOnALoadedMachine);
  std::uint64_t reported = 0;
  for (const FrameLoss& l : collector.losses) reported += l.count;
  EXPECT_EQ(reported, st.failed + st.no_buffer_frames);
  EXPECT_EQ(st.frames, frames.size());
  EXPECT_EQ(st.stream_buffers, stream_buffer_count(100));
  EXPECT_TRUE(collector.from_pool);  // the leases the listener got are the pool's own buffers
  std::size_t off_grid = 0;
  for (std::size_t i = 1; i < frames.size(); ++i) {
    const FrameInfo& f = frames[i];
    EXPECT_EQ(f.width, 256);
    EXPECT_EQ(f.bytes_used, 65536u);
    EXPECT_GE(f.host_timestamp_ns, frames[i - 1].host_timestamp_ns);
    EXPECT_GT(f.device_timestamp_ns, frames[i - 1].device_timestamp_ns);
    // The fake stamps frames with the host's wall clock, on the clock's 10 ms grid at 100 fps
    // (when its process wakes in time: on a loaded machine some come late).
    if (f.device_timestamp_ns % 10'000'000 > 3'000'000) ++off_grid;
  }
  // Stamps of arrival (not the fake's) would fall off the grid's first 3 ms 7 times in 10; the
  // fake's are on it but for late wake-ups: 30 % of the frames with two busy loops beside.
  EXPECT_LE(off_grid, frames.size() / 2);
  // The pixels in the pool are the fake's diagonal ramp (x + y + frame) % 255, whole: the
  // packets landed where the listener reads them.
  std::set<int> origins;
  for (const auto& f : collector.frames) {
    const std::array<int, 4> s = ramp_samples(f);
    EXPECT_EQ(s[1], (s[0] + 1) % 255);
    EXPECT_EQ(s[2], (s[0] + 1) % 255);
    EXPECT_EQ(s[3], (s[0] + 12) % 255);
    origins.insert(s[0]);
  }
  EXPECT_GT(origins.size(), 100u);  // it moves with every frame
}

TEST_F(OneFake, ConsumersHoldingEveryBufferAreCountedAsNoBufferLossesNotCorruption) {
  auto camera = open_camera();
  ASSERT_TRUE(camera);
  const CameraConfig c = small_config(100);
  ASSERT_TRUE(camera->configure(c));
  auto pool = pipeline::BufferPool::create("GV01", 16, frame_bytes(c));
  Collector collector(**pool);
  collector.hold(true);  // a consumer that holds every frame for a while
  ASSERT_TRUE(camera->start(**pool, collector));
  ASSERT_TRUE(collector.wait([&] { return collector.frames.size() >= 16; }, test::kWaitDeadline))
      << collector.frame_count() << " frames";
  // Held on purpose for a while: the frames sent meanwhile have no buffer (the gap below), and
  // none may overwrite a held one, which only watching for a while can show.
  std::this_thread::sleep_for(500ms);
  EXPECT_EQ(collector.frame_count(), 16u);  // every buffer once, none overwritten
  collector.hold(false);                    // it lets go: the buffers go back to the stream
  ASSERT_TRUE(collector.wait([&] { return collector.frames.size() > 40; }, test::kWaitDeadline))
      << collector.frame_count() << " frames";
  ASSERT_TRUE(camera->stop());
  const std::vector<FrameInfo> frames = collector.infos();
  const AravisCameraStats st = camera->stats();
  ASSERT_GT(frames.size(), 40u);
  const FrameInfo& last_held = frames[15];
  const FrameInfo& first_after = frames[16];
  const std::uint32_t gap = frame_id_gap(static_cast<std::uint16_t>(last_held.frame_id),
                                         static_cast<std::uint16_t>(first_after.frame_id));
  EXPECT_GT(gap, 30u);                  // ~0.5 s at 100 fps had nowhere to go
  EXPECT_GT(st.underrun_packets, gap);  // Aravis counts packets, not frames
  std::uint64_t no_buffer = 0;
  for (const FrameLoss& l : collector.losses) {
    if (l.reason == LossReason::no_buffer) no_buffer += l.count;
  }
  // Every missing id is a failed buffer (one caught filling when the pool ran dry) or a frame
  // counted lost for want of a buffer. A failed buffer may also belong to no gap (the fake's
  // first block, sent as acquisition starts, or the one in flight when stop() ends it): those
  // are counted apart. On a loaded machine other, shorter gaps come on top of the one the held
  // buffers made (seen with two busy loops beside the test): the sums hold for all of them.
  EXPECT_EQ(no_buffer, st.no_buffer_frames);
  EXPECT_GE(st.id_gaps, gap);
  EXPECT_LE(st.failed_outside_gaps, st.failed);
  EXPECT_EQ(st.no_buffer_frames + (st.failed - st.failed_outside_gaps), st.id_gaps);
  EXPECT_EQ((*pool)->in_use(), 0u);
}

TEST_F(OneFake, SoftwareTriggerGivesOneFrameWithItsSequencePerTrigger) {
  auto camera = open_camera();
  ASSERT_TRUE(camera);
  CameraConfig c = small_config(10);
  c.trigger.mode = TriggerMode::software;
  ASSERT_TRUE(camera->configure(c));
  EXPECT_EQ(*camera->feature("TriggerMode"), "On");
  EXPECT_EQ(*camera->feature("TriggerSource"), "Software");
  auto pool = pipeline::BufferPool::create("GV01", 16, frame_bytes(c));
  Collector collector(**pool);
  ASSERT_TRUE(camera->start(**pool, collector));
  // Nothing without a trigger: an absence can only be watched for a while, here 300 ms, three
  // frame periods at 10 fps and seven of the fake's trigger polls.
  std::this_thread::sleep_for(300ms);
  EXPECT_EQ(collector.frame_count(), 0u);
  // The fake polls its trigger at 25 Hz: a trigger sent once the previous one's frame came has
  // its own poll.
  for (std::uint64_t s = 100; s < 108; ++s) {
    ASSERT_TRUE(camera->trigger(s));
    const std::size_t n = s - 99;
    ASSERT_TRUE(collector.wait([&] { return collector.frames.size() >= n; }, test::kWaitDeadline))
        << "trigger " << s << ": " << collector.frame_count() << " frames, not " << n;
  }
  // No frame without its trigger: watched for 200 ms, five trigger polls.
  std::this_thread::sleep_for(200ms);
  ASSERT_TRUE(camera->stop());
  const std::vector<FrameInfo> frames = collector.infos();
  ASSERT_EQ(frames.size(), 8u);
  for (std::size_t i = 0; i < 8; ++i) {
    EXPECT_EQ(frames[i].trigger_sequence, 100 + i);
  }
  expect_consecutive(frames);
  EXPECT_EQ(camera->stats().triggers, 8u);
  EXPECT_EQ(camera->stats().triggers_without_frame, 0u);
}

TEST_F(OneFake, HardwareTriggerArmsTheInputLine) {
  auto camera = open_camera();
  ASSERT_TRUE(camera);
  CameraConfig c = small_config(10);
  c.trigger.mode = TriggerMode::hardware;
  c.trigger.line = 0;
  ASSERT_TRUE(camera->configure(c));
  EXPECT_EQ(*camera->feature("TriggerSelector"), "FrameStart");
  EXPECT_EQ(*camera->feature("TriggerMode"), "On");
  EXPECT_EQ(*camera->feature("TriggerSource"), "Line0");
  EXPECT_EQ(*camera->feature("TriggerActivation"), "RisingEdge");
  auto refused = camera->trigger(1);
  ASSERT_FALSE(refused);  // configured, not streaming
  c.trigger.line = 1;
  auto no_line = camera->configure(c);
  ASSERT_FALSE(no_line);
  EXPECT_NE(no_line.error().message().find("Line1 is not one of Line0..Line0"), std::string::npos)
      << no_line.error().message();
}

class OneLossyFake : public OneFake {
  int lost_per_thousand() override { return 2; }  // 0.2 % of the packets
  AravisOptions options() override {
    AravisOptions o;
    o.stream.packet_resend = false;  // the fake cannot resend
    o.skip_first_frames = 0;         // the listener sees every id the driver counts from
    return o;
  }
};

TEST_F(OneLossyFake, LostPacketsFailBuffersThatAreCountedByStatusAndIdsStillAddUp) {
  auto camera = open_camera();
  ASSERT_TRUE(camera);
  const CameraConfig c = small_config(50);  // 256x256: 47 packets of 1400 bytes a frame
  ASSERT_TRUE(camera->configure(c));
  auto pool = pipeline::BufferPool::create("GV01", 32, frame_bytes(c));
  Collector collector(**pool);
  ASSERT_TRUE(camera->start(**pool, collector));
  // 100 good frames and a failed one at least (2.5 s on an idle machine; at 0.2 % of 47 packets
  // about one frame in eleven fails).
  ASSERT_TRUE(
      collector.wait([&] { return collector.frames.size() >= 100 && !collector.losses.empty(); },
                     test::kWaitDeadline))
      << collector.frame_count() << " frames";
  ASSERT_TRUE(camera->stop());
  const std::vector<FrameInfo> frames = collector.infos();
  const AravisCameraStats st = camera->stats();
  EXPECT_GT(st.frames, 50u);
  EXPECT_GT(st.failed, 0u);
  EXPECT_GT(st.failed_by_status[2] + st.failed_by_status[1], 0u);  // missing packets / timeout
  std::uint64_t reported = 0;
  for (const FrameLoss& l : collector.losses) {
    EXPECT_NE(l.reason, LossReason::no_buffer);
    reported += l.count;
  }
  EXPECT_EQ(reported, st.failed);
  // Every id between the first and the last good frame is a good frame or a failed buffer.
  std::uint64_t span = 1;
  for (std::size_t i = 1; i < frames.size(); ++i) {
    span += 1 + frame_id_gap(static_cast<std::uint16_t>(frames[i - 1].frame_id),
                             static_cast<std::uint16_t>(frames[i].frame_id));
  }
  EXPECT_EQ(st.id_gaps, span - frames.size());
  // Each missing id is a failed buffer, or (rarely) a frame that vanished whole, its leader
  // lost with the rest; failed buffers after the last good frame are outside the span.
  EXPECT_GE(st.id_gaps + 3, st.failed);
  EXPECT_LE(st.id_gaps, st.failed + st.failed / 5 + 2);
  EXPECT_GT(st.missing_packets, 0u);
}

}  // namespace
}  // namespace omnicap::drivers::aravis
