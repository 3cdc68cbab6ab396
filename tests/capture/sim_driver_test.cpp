// The sim camera driver behind the Camera interface: discovery, the state machine, pixel formats,
// exposure, gain and noise, free-running timing with clock offset and drift, software and
// hardware triggers, and every injected fault, each seen through the events a listener gets.

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <thread>
#include <vector>

#include "omnicap/config/sim_setup.h"
#include "omnicap/drivers/sim/perturb.h"
#include "omnicap/drivers/sim/render.h"
#include "omnicap/drivers/sim/sim_driver.h"
#include "omnicap/pipeline/buffer_pool.h"
#include "sim/sim_test_support.h"
#include "support/camera_events.h"
#include "support/wait.h"

namespace omnicap::drivers::sim {
namespace {

using namespace std::chrono_literals;

using Recorder = test::CameraEvents;

/// A small rig (n cameras of size x size) and a driver for it.
std::unique_ptr<SimDriver> make_driver(config::SimSetup setup = {}, int n = 4, int size = 32,
                                       config::Scene scene = {}) {
  if (scene.name.empty()) scene = *config::default_scene();
  auto driver = SimDriver::create(test::small_rig(n, size), std::move(scene), std::move(setup));
  EXPECT_TRUE(driver) << driver.error().message();
  return driver ? std::move(*driver) : nullptr;
}

CameraConfig small_config(int size = 32, double fps = 100) {
  CameraConfig c;
  c.width = size;
  c.height = size;
  c.frame_rate_hz = fps;
  c.exposure_us = 2000;
  return c;
}

/// An open, configured camera i of the driver.
std::unique_ptr<Camera> ready_camera(SimDriver& driver, std::size_t i, const CameraConfig& config) {
  auto infos = driver.discover();
  EXPECT_TRUE(infos);
  auto camera = driver.create(infos->at(i));
  EXPECT_TRUE(camera) << camera.error().message();
  EXPECT_TRUE((*camera)->open());
  auto configured = (*camera)->configure(config);
  EXPECT_TRUE(configured) << configured.error().message();
  return std::move(*camera);
}

std::unique_ptr<pipeline::BufferPool> pool_for(const CameraConfig& config,
                                               std::uint32_t count = 16) {
  return std::move(*pipeline::BufferPool::create("test", count, frame_bytes(config)));
}

TEST(SimDriver, DiscoversTheRigsSimCamerasWithTheirCapabilities) {
  config::Rig rig = test::small_rig(4, 48);
  rig.cameras[2].source = {config::Driver::aravis, "cam-xyz"};
  auto driver = SimDriver::create(rig, *config::default_scene(), {});
  ASSERT_TRUE(driver) << driver.error().message();
  auto infos = (*driver)->discover();
  ASSERT_TRUE(infos);
  ASSERT_EQ(infos->size(), 3u);  // the aravis camera is not the sim's
  EXPECT_EQ((*infos)[2].device, "cam03");
  const CameraCapabilities& caps = (*infos)[0].capabilities;
  EXPECT_EQ(caps.max_width, 48);
  EXPECT_EQ(caps.pixel_formats.size(), 4u);
  EXPECT_EQ(caps.frame_id_cycle, 65535u);
  EXPECT_TRUE(caps.shared_clock);
  EXPECT_TRUE(caps.software_trigger);
  EXPECT_EQ(caps.trigger_lines, 1);

  CameraInfo other = (*infos)[0];
  other.device = "cam02";
  auto refused = (*driver)->create(other);
  ASSERT_FALSE(refused);
  EXPECT_EQ(refused.error().where, "sim:cam02");

  config::SimSetup drifting;
  drifting.cameras.push_back({"cam01", 0, 20, 0, 0, {}});
  EXPECT_FALSE(make_driver(drifting)->discover()->at(0).capabilities.shared_clock);
}

TEST(SimDriver, RefusesASetupThatNamesAnUnknownCameraOrABadValue) {
  config::SimSetup setup;
  setup.cameras.push_back({"cam99", 0, 0, 0, 0, {}});
  auto driver = SimDriver::create(test::small_rig(4, 32), *config::default_scene(), setup);
  ASSERT_FALSE(driver);
  EXPECT_EQ(driver.error().message(), "sim setup: cameras.cam99: no camera 'cam99' in rig 'small'");

  setup.cameras[0] = {
      "cam01", 0, 0,
      0,       0, {{config::SimFaultKind::drop, 9, 1, 0}, {config::SimFaultKind::drop, 3, 1, 0}}};
  driver = SimDriver::create(test::small_rig(4, 32), *config::default_scene(), setup);
  ASSERT_FALSE(driver);
  EXPECT_EQ(driver.error().where, "sim setup: cameras.cam01.faults[1].at_frame");
}

TEST(SimDriver, StateMachineRefusesIllegalCallsWithTheCameraAndTheReason) {
  auto driver = make_driver();
  auto camera = std::move(*driver->create(driver->discover()->at(0)));
  auto early = camera->configure(small_config());
  ASSERT_FALSE(early);
  EXPECT_EQ(early.error().where, "sim:cam00");
  EXPECT_NE(early.error().reason.find("open"), std::string::npos) << early.error().reason;

  ASSERT_TRUE(camera->open());
  CameraConfig too_long = small_config();
  too_long.exposure_us = 20000;  // longer than a frame at 100 fps
  auto refused = camera->configure(too_long);
  ASSERT_FALSE(refused);
  EXPECT_EQ(refused.error().where, "sim:cam00: exposure_us");
  EXPECT_EQ(camera->state(), CameraState::open);

  ASSERT_TRUE(camera->configure(small_config()));
  Recorder recorder;
  auto tiny = std::move(*pipeline::BufferPool::create("tiny", 4, 100));
  auto small_buffers = camera->start(*tiny, recorder);
  ASSERT_FALSE(small_buffers);
  EXPECT_NE(small_buffers.error().reason.find("needs 1024"), std::string::npos);

  auto pool = pool_for(small_config());
  ASSERT_TRUE(camera->start(*pool, recorder));
  EXPECT_EQ(camera->state(), CameraState::streaming);
  auto triggered = camera->trigger(1);
  ASSERT_FALSE(triggered);
  EXPECT_NE(triggered.error().reason.find("free-running"), std::string::npos);
  EXPECT_FALSE(camera->configure(small_config()));  // not while streaming
  ASSERT_TRUE(camera->stop());
  EXPECT_EQ(camera->state(), CameraState::configured);
  ASSERT_TRUE(camera->close());
  EXPECT_EQ(camera->state(), CameraState::closed);
  EXPECT_EQ(pool->in_use(), 0u);
}

TEST(SimDriver, PixelFormatsAreTheRenderInMonoRgbAndAnRggbMosaic) {
  auto driver = make_driver({}, 4, 32);
  const cv::Mat& radiance = (*driver->images(1).value())[0];
  CameraConfig config = small_config();
  config.exposure_us = kSimReferenceExposureUs / 2;  // keep the brightest parts below the clip
  config.frame_rate_hz = 50;
  auto frame = [&](PixelFormat format) {
    config.pixel_format = format;
    return make_sim_frame(radiance, config, {}, 1);
  };
  const auto mono8 = frame(PixelFormat::mono8);
  const auto mono16 = frame(PixelFormat::mono16);
  const auto rgb8 = frame(PixelFormat::rgb8);
  const auto bayer = frame(PixelFormat::bayer_rg8);
  ASSERT_EQ(mono8.size(), 32u * 32u);
  ASSERT_EQ(mono16.size(), 2u * 32u * 32u);
  ASSERT_EQ(rgb8.size(), 3u * 32u * 32u);
  ASSERT_EQ(bayer.size(), 32u * 32u);
  int checked = 0;
  for (int y = 0; y < 32; ++y) {
    for (int x = 0; x < 32; ++x) {
      const cv::Vec3f bgr = radiance.at<cv::Vec3f>(y, x) * 0.5f;
      const auto p = static_cast<std::size_t>(y) * 32 + static_cast<std::size_t>(x);
      const double luma = 0.114 * bgr[0] + 0.587 * bgr[1] + 0.299 * bgr[2];
      EXPECT_NEAR(static_cast<double>(mono8[p]), luma * 255, 0.5 + 1e-3);
      const int m16 = static_cast<int>(mono16[2 * p]) | (static_cast<int>(mono16[2 * p + 1]) << 8);
      EXPECT_NEAR(m16, luma * 65535, 0.5 + 1e-1);
      for (int c = 0; c < 3; ++c) {  // RGB order: R first
        EXPECT_NEAR(static_cast<double>(rgb8[3 * p + static_cast<std::size_t>(c)]),
                    bgr[2 - c] * 255, 0.5 + 1e-3);
      }
      const int rgb_channel = (y % 2 == 0) ? (x % 2 == 0 ? 0 : 1) : (x % 2 == 0 ? 1 : 2);
      EXPECT_EQ(bayer[p], rgb8[3 * p + static_cast<std::size_t>(rgb_channel)]) << x << "," << y;
      ++checked;
    }
  }
  EXPECT_EQ(checked, 1024);
}

TEST(SimDriver, ExposureAndGainScaleTheImageAndTheWellClips) {
  const cv::Mat grey(8, 8, CV_32FC3, cv::Scalar(0.2, 0.2, 0.2));
  CameraConfig config = small_config(8, 10);
  auto level = [&](double exposure_us, double gain_db) {
    config.exposure_us = exposure_us;
    config.gain_db = gain_db;
    return static_cast<int>(make_sim_frame(grey, config, {}, 1)[0]);
  };
  EXPECT_EQ(level(10000, 0), 51);  // 0.2 * 255
  EXPECT_EQ(level(20000, 0), 102);
  EXPECT_EQ(level(10000, 20 * std::log10(2.0)), 102);
  EXPECT_EQ(level(90000, 0), 255);  // the well is full
  EXPECT_EQ(level(10000, 24), 255);
}

TEST(SimDriver, NoiseHasTheShotAndReadNoiseOfTheSensor) {
  const cv::Mat grey(128, 128, CV_32FC3, cv::Scalar(0.5, 0.5, 0.5));
  CameraConfig config = small_config(128, 10);
  config.exposure_us = kSimReferenceExposureUs;
  config::SimNoise noise;
  noise.enabled = true;
  noise.full_well_e = 10000;
  noise.read_noise_e = 20;
  const auto a = make_sim_frame(grey, config, noise, 7);
  const auto b = make_sim_frame(grey, config, noise, 8);
  double sum = 0;
  double sum2 = 0;
  for (const std::byte v : a) {
    sum += static_cast<double>(v);
    sum2 += static_cast<double>(v) * static_cast<double>(v);
  }
  const double n = static_cast<double>(a.size());
  const double mean = sum / n;
  const double sigma = std::sqrt(sum2 / n - mean * mean);
  // 5000 e-: sigma = sqrt(5000 + 20^2) e- = 73.5 e- = 1.874 DN, plus 1/12 DN^2 of rounding.
  const double expected = std::sqrt(std::pow(std::sqrt(5400.0) / 10000 * 255, 2) + 1.0 / 12);
  EXPECT_NEAR(mean, 127.5, 0.1);
  EXPECT_NEAR(sigma, expected, 0.05 * expected);
  EXPECT_NE(a, b);  // another seed, another draw
}

TEST(SimDriver, FreeRunningCamerasShareTheGridAndFollowTheirClocks) {
  config::SimSetup setup;
  setup.transfer_latency_us = 1000;
  // cam01: its clock is 5 ms ahead and runs 1 % fast, so its frames come 1 % more often.
  setup.cameras.push_back({"cam01", 5.0, 10000, 0, 0, {}});
  auto driver = make_driver(setup, 4, 16);
  const CameraConfig config = small_config(16, 100);
  auto cam0 = ready_camera(*driver, 0, config);
  auto cam1 = ready_camera(*driver, 1, config);
  auto pool0 = pool_for(config);
  auto pool1 = pool_for(config);
  Recorder r0;
  Recorder r1;
  ASSERT_TRUE(cam0->start(*pool0, r0));
  ASSERT_TRUE(cam1->start(*pool1, r1));
  ASSERT_TRUE(r0.wait([&] { return r0.frames.size() >= 40; }));
  ASSERT_TRUE(r1.wait([&] { return r1.frames.size() >= 40; }));
  ASSERT_TRUE(cam0->stop());
  ASSERT_TRUE(cam1->stop());

  const auto& f0 = r0.frames;
  const auto& f1 = r1.frames;
  for (std::size_t i = 1; i < f0.size(); ++i) {
    EXPECT_EQ(f0[i].info.frame_id, f0[i - 1].info.frame_id + 1);
    // The perfect camera: exposures exactly on the 10 ms grid from the driver's epoch.
    EXPECT_EQ((f0[i].info.device_timestamp_ns - driver->epoch_ns()) % 10'000'000, 0);
    EXPECT_NEAR(f0[i].info.device_timestamp_ns - f0[i - 1].info.device_timestamp_ns, 10'000'000, 1);
  }
  // Its own clock measures 10 ms between its frames (each camera's own count: under load one
  // may have delivered more than the other by the time both were stopped)...
  for (std::size_t i = 1; i < f1.size(); ++i)
    EXPECT_NEAR(f1[i].info.device_timestamp_ns - f1[i - 1].info.device_timestamp_ns, 10'000'000, 2);
  // ...which the host sees as 10 ms / 1.01 (99 us shorter): the median interval between
  // deliveries, robust to the odd late wake-up of a loaded machine.
  std::vector<double> intervals;
  for (std::size_t i = 1; i < f1.size(); ++i) {
    intervals.push_back(
        static_cast<double>(f1[i].info.host_timestamp_ns - f1[i - 1].info.host_timestamp_ns));
  }
  std::nth_element(intervals.begin(), intervals.begin() + intervals.size() / 2, intervals.end());
  EXPECT_NEAR(intervals[intervals.size() / 2], 1e7 / 1.01, 40'000);
  // Frames reach the host exposure + latency after their exposure started, plus the wake-up
  // delay: the median is judged, since a loaded machine (CI) can hold a thread back for a while.
  std::vector<std::int64_t> delays;
  for (const auto& f : f0) delays.push_back(f.info.host_timestamp_ns - f.info.device_timestamp_ns);
  std::sort(delays.begin(), delays.end());
  EXPECT_GE(delays.front(), 3'000'000);
  EXPECT_LT(delays[delays.size() / 2], 3'000'000 + 5'000'000);
  // Device clock = host + 5 ms + 1 % of the time since the epoch: judged on the median frame,
  // as above, since any one frame's delivery may have been held back.
  std::vector<double> clock_errors;
  for (const auto& f : f1) {
    const double exposed = static_cast<double>(f.info.host_timestamp_ns - 3'000'000);
    const double since_epoch = exposed - static_cast<double>(driver->epoch_ns());
    clock_errors.push_back(static_cast<double>(f.info.device_timestamp_ns) - exposed -
                           (5e6 + 0.01 * since_epoch));
  }
  std::nth_element(clock_errors.begin(), clock_errors.begin() + clock_errors.size() / 2,
                   clock_errors.end());
  EXPECT_NEAR(clock_errors[clock_errors.size() / 2], 0, 3e6);
  EXPECT_EQ(pool0->in_use(), 0u);
}

TEST(SimDriver, FrameIdsWrapLikeGigEVisionBlockIds) {
  config::SimSetup setup;
  setup.first_frame_id = 65533;
  auto driver = make_driver(setup, 4, 16);
  const CameraConfig config = small_config(16, 200);
  auto camera = ready_camera(*driver, 0, config);
  auto pool = pool_for(config);
  Recorder r;
  ASSERT_TRUE(camera->start(*pool, r));
  ASSERT_TRUE(r.wait([&] { return r.frames.size() >= 6; }));
  ASSERT_TRUE(camera->stop());
  const std::vector<std::uint64_t> expected = {65533, 65534, 65535, 1, 2, 3};
  for (std::size_t i = 0; i < expected.size(); ++i)
    EXPECT_EQ(r.frames[i].info.frame_id, expected[i]);
}

TEST(SimDriver, SoftwareTriggerExposesOneFramePerTriggerAndRefusesOverruns) {
  auto driver = make_driver({}, 4, 16);
  CameraConfig config = small_config(16, 30);
  config.trigger.mode = TriggerMode::software;
  config.exposure_us = 20000;
  auto camera = ready_camera(*driver, 2, config);
  auto pool = pool_for(config);
  Recorder r;
  ASSERT_TRUE(camera->start(*pool, r));
  // Nothing without a trigger: an absence can only be watched for a while. 50 ms is more than
  // two frame periods at 30 Hz, in which a free-running camera would have sent one.
  std::this_thread::sleep_for(50ms);
  EXPECT_EQ(r.frame_count(), 0u);
  for (std::uint64_t seq = 10; seq < 13; ++seq) {
    ASSERT_TRUE(camera->trigger(seq));
    // Its frame delivered, its exposure is over: the next trigger is no overrun.
    const std::size_t n = seq - 9;
    ASSERT_TRUE(r.wait([&] { return r.frames.size() >= n; }, test::kWaitDeadline))
        << "trigger " << seq << ": " << r.frame_count() << " frames, not " << n;
  }
  ASSERT_TRUE(camera->trigger(13));
  ASSERT_TRUE(camera->trigger(14));  // 20 ms exposure still running: an overrun
  ASSERT_TRUE(
      r.wait([&] { return r.frames.size() >= 4 && !r.errors.empty(); }, test::kWaitDeadline))
      << r.frame_count() << " frames";
  // No frame for the ignored trigger: watched for 50 ms, two and a half exposures.
  std::this_thread::sleep_for(50ms);
  ASSERT_TRUE(camera->stop());
  ASSERT_EQ(r.frames.size(), 4u);
  for (std::size_t i = 0; i < 4; ++i) EXPECT_EQ(r.frames[i].info.trigger_sequence, 10 + i);
  ASSERT_EQ(r.errors.size(), 1u);
  EXPECT_FALSE(r.errors[0].connection_lost);
  EXPECT_NE(r.errors[0].message.find("trigger 14 ignored"), std::string::npos)
      << r.errors[0].message;
}

TEST(SimDriver, HardwareTriggerLineExposesEveryCameraOnTheSamePulse) {
  auto driver = make_driver({}, 4, 16);
  CameraConfig config = small_config(16, 100);
  config.trigger.mode = TriggerMode::hardware;
  std::vector<std::unique_ptr<Camera>> cameras;
  std::vector<std::unique_ptr<pipeline::BufferPool>> pools;
  std::vector<Recorder> recorders(3);
  for (std::size_t i = 0; i < 3; ++i) {
    CameraConfig c = config;
    if (i == 2) c.trigger.edge = TriggerEdge::falling;
    cameras.push_back(ready_camera(*driver, i, c));
    pools.push_back(pool_for(c));
    ASSERT_TRUE(cameras[i]->start(*pools[i], recorders[i]));
  }
  SimTriggerLine* line = *driver->trigger_line(0);
  for (std::size_t p = 0; p < 3; ++p) {
    ASSERT_TRUE(line->pulse());
    // Every camera's frame of this pulse delivered before the next pulse.
    for (std::size_t i = 0; i < 3; ++i) {
      ASSERT_TRUE(
          recorders[i].wait([&] { return recorders[i].frames.size() > p; }, test::kWaitDeadline))
          << "camera " << i << " pulse " << p << ": " << recorders[i].frame_count() << " frames";
    }
  }
  ASSERT_TRUE(line->start(100));
  EXPECT_FALSE(line->pulse());  // not by hand while the generator runs
  ASSERT_TRUE(recorders[0].wait([&] { return recorders[0].frames.size() >= 20; }));
  line->stop();
  const std::uint64_t pulses = line->pulses();
  for (auto& rec : recorders) {
    ASSERT_TRUE(rec.wait([&] { return rec.frames.size() >= pulses; }));
  }
  for (auto& c : cameras) ASSERT_TRUE(c->stop());
  EXPECT_FALSE(driver->trigger_line(1));

  for (std::size_t i = 0; i < 3; ++i) {
    ASSERT_EQ(recorders[i].frames.size(), pulses) << i;
    for (std::size_t k = 0; k < pulses; ++k) {
      EXPECT_EQ(recorders[i].frames[k].info.trigger_sequence, k);
      // The same pulse, the same instant on the shared clock; the falling edge 100 us later.
      const std::int64_t skew = recorders[i].frames[k].info.device_timestamp_ns -
                                recorders[0].frames[k].info.device_timestamp_ns;
      EXPECT_EQ(skew, i == 2 ? kSimTriggerPulseNs : 0);
    }
  }
}

TEST(SimDriver, InjectedFaultsShowAsGapsLossesLateBurstsAndADisconnection) {
  config::SimSetup setup;
  setup.onboard_frames = 3;
  setup.cameras.push_back({"cam00", 0, 0, 0, 0, {{config::SimFaultKind::drop, 5, 2, 0}}});
  setup.cameras.push_back({"cam01", 0, 0, 0, 0, {{config::SimFaultKind::corrupt, 5, 2, 0}}});
  setup.cameras.push_back({"cam02", 0, 0, 0, 0, {{config::SimFaultKind::stall, 5, 1, 100}}});
  setup.cameras.push_back({"cam03", 0, 0, 0, 0, {{config::SimFaultKind::disconnect, 5, 1, 80}}});
  auto driver = make_driver(setup, 4, 16);
  const CameraConfig config = small_config(16, 100);
  std::vector<std::unique_ptr<Camera>> cameras;
  std::vector<std::unique_ptr<pipeline::BufferPool>> pools;
  std::vector<Recorder> r(4);
  for (std::size_t i = 0; i < 4; ++i) {
    cameras.push_back(ready_camera(*driver, i, config));
    pools.push_back(pool_for(config));
    ASSERT_TRUE(cameras[i]->start(*pools[i], r[i]));
  }
  ASSERT_TRUE(r[3].wait([&] { return r[3].errors.size() == 1; }));
  EXPECT_EQ(cameras[3]->state(), CameraState::disconnected);
  for (std::size_t i = 0; i < 4; ++i) {
    ASSERT_TRUE(r[i].wait([&] { return r[i].frames.size() >= 25; })) << i;
  }
  EXPECT_EQ(cameras[3]->state(), CameraState::streaming);
  for (auto& c : cameras) ASSERT_TRUE(c->stop());

  auto ids = [](const Recorder& rec, std::size_t n) {
    std::vector<std::uint64_t> out;
    for (std::size_t i = 0; i < n; ++i) out.push_back(rec.frames[i].info.frame_id);
    return out;
  };
  // drop: ids 6 and 7 (exposures 5 and 6) never come, and nothing says so but the gap.
  EXPECT_EQ(ids(r[0], 7), (std::vector<std::uint64_t>{1, 2, 3, 4, 5, 8, 9}));
  EXPECT_TRUE(r[0].losses.empty());
  // corrupt: the same gap, reported as two incomplete transfers with their ids.
  EXPECT_EQ(ids(r[1], 7), (std::vector<std::uint64_t>{1, 2, 3, 4, 5, 8, 9}));
  ASSERT_EQ(r[1].losses.size(), 2u);
  EXPECT_EQ(r[1].losses[0].reason, LossReason::incomplete);
  EXPECT_EQ(r[1].losses[0].frame_id, 6u);
  EXPECT_EQ(r[1].losses[1].frame_id, 7u);
  // stall: 100 ms from exposure 5; the camera holds 3 frames (ids 6-8), delivers them in a burst
  // when the stall ends, and loses the rest of what it exposed meanwhile (ids 9-15).
  const auto& s = r[2].frames;
  EXPECT_EQ(ids(r[2], 9), (std::vector<std::uint64_t>{1, 2, 3, 4, 5, 6, 7, 8, 16}));
  EXPECT_LT(s[7].info.host_timestamp_ns - s[5].info.host_timestamp_ns, 3'000'000);
  EXPECT_GT(s[5].info.host_timestamp_ns - s[5].info.device_timestamp_ns, 90'000'000);
  EXPECT_TRUE(r[2].losses.empty());
  // disconnect: connection lost at exposure 5, back after 80 ms, ids start over at 1.
  ASSERT_EQ(r[3].errors.size(), 1u);
  EXPECT_TRUE(r[3].errors[0].connection_lost);
  EXPECT_NE(r[3].errors[0].message.find("sim:cam03"), std::string::npos);
  EXPECT_EQ(r[3].backs, 1);
  EXPECT_EQ(ids(r[3], 7), (std::vector<std::uint64_t>{1, 2, 3, 4, 5, 1, 2}));
  const std::int64_t away =
      r[3].frames[5].info.device_timestamp_ns - r[3].frames[4].info.device_timestamp_ns;
  EXPECT_GT(away, 80'000'000);
  for (auto& p : pools) EXPECT_EQ(p->in_use(), 0u);
}

TEST(SimDriver, AFullPoolIsReportedAsFramesLostForWantOfABuffer) {
  auto driver = make_driver({}, 4, 16);
  const CameraConfig config = small_config(16, 200);
  auto camera = ready_camera(*driver, 0, config);
  auto pool = pool_for(config, 3);
  Recorder r;
  r.hold(true);
  ASSERT_TRUE(camera->start(*pool, r));
  ASSERT_TRUE(r.wait([&] { return r.losses.size() >= 2; }));
  ASSERT_TRUE(camera->stop());
  EXPECT_EQ(r.frames.size(), 3u);
  EXPECT_EQ(r.losses[0].reason, LossReason::no_buffer);
  EXPECT_EQ(r.losses[0].frame_id, 4u);
  EXPECT_EQ(pool->exhausted(), r.losses.size());
  r.hold(false);
  EXPECT_EQ(pool->in_use(), 0u);
}

TEST(SimDriver, ASmallerConfiguredSizeIsTheCentredRegionOfTheSensor) {
  const cv::Mat ramp = [] {
    cv::Mat m(8, 8, CV_32FC3);
    for (int y = 0; y < 8; ++y) {
      for (int x = 0; x < 8; ++x) m.at<cv::Vec3f>(y, x) = cv::Vec3f::all((y * 8 + x) / 100.0f);
    }
    return m;
  }();
  CameraConfig config = small_config(4, 10);
  config.exposure_us = kSimReferenceExposureUs;
  const auto frame = make_sim_frame(ramp, config, {}, 1);
  ASSERT_EQ(frame.size(), 16u);
  EXPECT_EQ(static_cast<int>(frame[0]), static_cast<int>(std::lround((2 * 8 + 2) / 100.0 * 255)));
  EXPECT_EQ(static_cast<int>(frame[15]), static_cast<int>(std::lround((5 * 8 + 5) / 100.0 * 255)));
}

TEST(SimDriver, CachedFramesOfADynamicSceneLoop) {
  config::SimSetup setup;
  setup.cached_frames = 3;
  setup.cached_interval_s = 0.5;
  // A ball 2 m ahead of cam00 (azimuth 0 looks along +X), moving sideways.
  config::Scene scene = test::marker_scene(Eigen::Vector3d(2, 0, 0), 0.2);
  scene.objects[0].motion.velocity_m_s = Eigen::Vector3d(0, 0, 0.4);
  auto driver = make_driver(setup, 4, 32, scene);
  const auto* images = *driver->images(0);
  ASSERT_EQ(images->size(), 3u);
  EXPECT_GT(cv::norm((*images)[0], (*images)[1]), 0.0);
  const CameraConfig config = small_config(32, 100);
  auto camera = ready_camera(*driver, 0, config);
  auto pool = pool_for(config);
  Recorder r;
  ASSERT_TRUE(camera->start(*pool, r));
  ASSERT_TRUE(r.wait([&] { return r.frames.size() >= 4; }));
  ASSERT_TRUE(camera->stop());
  EXPECT_NE(r.frames[0].bytes, r.frames[1].bytes);
  EXPECT_EQ(r.frames[0].bytes, r.frames[3].bytes);
}

TEST(SimDriver, AKnockedCameraFilmsTurnedFromItsKnockOn) {
  // cam00 pitched by 2 degrees at its 3rd exposure: frames 0-2 as mounted, then as the rig
  // with that camera turned would film them (its centre kept).
  config::SimSetup setup;
  config::SimFault knock;
  knock.kind = config::SimFaultKind::knock;
  knock.at_frame = 3;
  knock.pitch_deg = 2;
  setup.cameras.push_back({"cam00", 0, 0, 0, 0, {knock}});
  auto driver = make_driver(setup, 4, 32);
  const auto* images = *driver->images(0);
  ASSERT_EQ(images->size(), 2u);
  config::Rig turned = driver->rig();
  turned.cameras[0].pose = turned_on_mount(turned.cam_from_world(0), 2 * M_PI / 180, 0, 0);
  const SceneSnapshot snapshot(*config::default_scene(), 0);
  RenderOptions as_the_driver;
  as_the_driver.supersample = setup.supersample;
  auto expected = render_rig_camera(snapshot, turned, 0, as_the_driver);
  ASSERT_TRUE(expected) << expected.error().message();
  EXPECT_EQ(cv::norm((*images)[1], *expected, cv::NORM_INF), 0.0);
  EXPECT_GT(cv::norm((*images)[0], (*images)[1], cv::NORM_INF), 0.0);

  const CameraConfig config = small_config(32, 100);
  auto camera = ready_camera(*driver, 0, config);
  auto pool = pool_for(config);
  Recorder r;
  ASSERT_TRUE(camera->start(*pool, r));
  ASSERT_TRUE(r.wait([&] { return r.frames.size() >= 5; }));
  ASSERT_TRUE(camera->stop());
  EXPECT_EQ(r.frames[0].bytes, r.frames[2].bytes);
  EXPECT_NE(r.frames[2].bytes, r.frames[3].bytes);
  EXPECT_EQ(r.frames[3].bytes, r.frames[4].bytes);
}

}  // namespace
}  // namespace omnicap::drivers::sim
