// A rig of our GigE Vision emulators (tests/support/gv_emulator) on PTP, through the capture
// session as omnicap capture and omnicapd run it: the rig is one clock only once every camera
// has locked within tolerance, a camera that never locks is named and the ring falls back to
// per-camera clocks, and scheduled action commands make every camera expose at the same
// instant of the PTP time line, so the sets grouped by device time have no skew to speak of.

#include <gtest/gtest.h>

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>

#include "fake_camera.h"
#include "omnicap/drivers/aravis/aravis_driver.h"
#include "omnicap/pipeline/capture_session.h"
#include "omnicap/pipeline/rig_cameras.h"
#include "support/wait.h"

namespace omnicap::drivers::aravis {
namespace {

/// `n` emulators on 127.0.0.2.. (serials EMU01..) with clocks that start milliseconds apart and
/// drift 50 ppm apart, the options of camera i (0-based) from `extra`; their cameras in a
/// capture session with PTP on, and a lossless consumer that keeps every set's skew.
class EmulatedRig {
 public:
  EmulatedRig(int n, const CameraConfig& config,
              const std::function<std::vector<std::string>(int)>& extra = {},
              std::chrono::milliseconds lock_timeout = std::chrono::seconds(15)) {
    for (int i = 0; i < n; ++i) {
      // Offsets from -3.5 to +4 ms, drifts of -25 and +25 ppm: spread by milliseconds, 50 ppm.
      std::vector<std::string> options = {"--width",
                                          std::to_string(config.width),
                                          "--height",
                                          std::to_string(config.height),
                                          "--fps",
                                          fmt::format("{}", config.frame_rate_hz),
                                          "--clock-offset-ms",
                                          fmt::format("{:.2f}", -3.5 + 0.5 * i),
                                          "--drift-ppm",
                                          i % 2 == 0 ? "25" : "-25"};
      if (extra) {
        for (std::string& o : extra(i)) options.push_back(std::move(o));
      }
      emulators.push_back(std::make_unique<test::EmulatedCamera>(
          test::test_address(i + 1), fmt::format("EMU{:02}", i + 1), options));
    }
    AravisOptions o;
    o.ptp = true;
    // A lead of most of a period at these tests' 10 fps: with the default 30 ms a command now
    // and then reached an emulator after its time on a loaded machine (issue 27's soak, beside
    // two busy loops and another test), and the camera, as a real one does, exposed at once.
    o.action_lead = std::chrono::milliseconds(80);
    driver = std::move(*AravisDriver::create(o));
    std::vector<std::string> ids;
    for (const auto& e : emulators) ids.push_back(e->id());
    discovered = test::wait_for_devices(*driver, ids);
    if (!discovered) return;
    std::vector<std::unique_ptr<Camera>> list;
    for (const auto& e : emulators) {
      auto info = driver->find(e->id());
      EXPECT_TRUE(info) << info.error().message();
      if (!info) return;
      auto camera = driver->create_camera(*info);
      EXPECT_TRUE(camera) << camera.error().message();
      if (!camera) return;
      cameras.push_back(camera->get());
      list.push_back(std::move(*camera));
    }
    pipeline::CaptureSettings settings;
    settings.camera = config;
    settings.buffers = 16;
    settings.lossless.push_back({});
    settings.clock_lock_timeout = lock_timeout;
    settings.make_rig_trigger = pipeline::action_trigger_factory(driver.get());
    created = pipeline::CaptureSession::create(std::move(list), settings);
    if (created) session = std::move(*created);
  }

  /// Runs until `sets_wanted` sets were published (complete ones only when `complete_only`).
  void run_for(std::uint64_t sets_wanted, bool complete_only = true) {
    ASSERT_TRUE(session);
    const auto started = session->start();
    ASSERT_TRUE(started) << started.error().message();
    std::thread consumer([this] {
      session->ring().lossless(0).take_until_closed(
          [this](pipeline::LosslessConsumer::Delivery& d) {
            std::int64_t lo = INT64_MAX;
            std::int64_t hi = INT64_MIN;
            std::size_t present = 0;
            for (const pipeline::SetMember& m : d.set->members()) {
              if (m.status != pipeline::MemberStatus::present) continue;
              ++present;
              lo = std::min(lo, m.frame.info().device_timestamp_ns);
              hi = std::max(hi, m.frame.info().device_timestamp_ns);
            }
            if (present == d.set->members().size()) {
              ++complete;
              max_device_spread_ns = std::max(max_device_spread_ns, hi - lo);
              if (hi - lo >= 10'000) ++spread_sets;
            }
          });
    });
    EXPECT_TRUE(test::wait_until([&] {
      const pipeline::RingStats st = session->ring().stats();
      return st.sets_complete + (complete_only ? 0 : st.sets_incomplete) >= sets_wanted;
    })) << "sets: "
        << session->ring().stats().sets_complete << " complete";
    session->stop();
    consumer.join();
    stats = session->ring().stats();
  }

  std::vector<std::unique_ptr<test::EmulatedCamera>> emulators;
  std::unique_ptr<AravisDriver> driver;
  std::vector<AravisCamera*> cameras;  // owned by the session
  bool discovered = false;
  Result<std::unique_ptr<pipeline::CaptureSession>> created = fail("rig", "not created");
  std::unique_ptr<pipeline::CaptureSession> session;
  std::uint64_t complete = 0;  // taken by the consumer, every camera present
  std::int64_t max_device_spread_ns = 0;
  std::uint64_t spread_sets = 0;  // complete ones whose device times spread 10 us or more
  pipeline::RingStats stats;
};

CameraConfig action_config(double fps) {
  CameraConfig c;
  c.width = 256;
  c.height = 256;
  c.pixel_format = PixelFormat::mono8;
  c.frame_rate_hz = fps;
  c.exposure_us = 1000;
  c.trigger.mode = TriggerMode::action;
  return c;
}

TEST(EmulatedRigOnPtp, SixteenCamerasLockAndExposeTogetherOnScheduledActions) {
  if (!test::private_network_ready()) GTEST_SKIP() << test::private_network_problem();
  EmulatedRig rig(16, action_config(10));
  ASSERT_TRUE(rig.discovered) << "not all 16 emulators were discovered";
  ASSERT_TRUE(rig.session) << rig.created.error().message();
  const pipeline::ClockReport& clock = rig.session->clock();
  EXPECT_TRUE(clock.shared) << clock.unlocked_text();
  ASSERT_EQ(clock.cameras.size(), 16U);
  for (const auto& c : clock.cameras) {
    EXPECT_EQ(c.state.kind, ClockState::Kind::shared) << c.id << ": " << c.state.detail;
    EXPECT_TRUE(c.state.asked) << c.id;
    ASSERT_TRUE(c.state.offset_from_master_ns) << c.id << " reports PtpOffsetFromMaster";
    EXPECT_LE(std::abs(*c.state.offset_from_master_ns), 5000) << c.id;
  }
  EXPECT_EQ(rig.session->ring().config().clock, pipeline::ClockDomain::shared);
  rig.run_for(30);
  std::printf(
      "16 cameras on scheduled actions: %llu complete sets, skew p99 %.3f us, max %.3f us, "
      "device-time spread in a set at most %.3f us\n",
      static_cast<unsigned long long>(rig.stats.sets_complete),
      static_cast<double>(rig.stats.skew_p99_ns) / 1e3,
      static_cast<double>(rig.stats.skew_max_ns) / 1e3,
      static_cast<double>(rig.max_device_spread_ns) / 1e3);
  EXPECT_GE(rig.complete, 30U);
  const pipeline::TriggerStats triggers = rig.session->trigger_stats();
  std::uint64_t late = 0;  // told late, or not answered in time (an answer may come late too)
  for (const std::uint64_t n : triggers.late) late += n;
  for (const std::uint64_t n : triggers.unanswered) late += n;
  // The sets' timestamps (the cameras' own, as a take records them) agree within 10 us: each
  // camera exposed at the action's time on its PTP-steered clock, to within its servo's residual.
  // A command that reached its camera after its time (ACTION_LATE: the host or the emulator held
  // back past the lead) is counted, and that camera exposed when it came: only such a set may
  // spread further.
  if (late == 0) {
    EXPECT_LT(rig.stats.skew_max_ns, 10'000);
    EXPECT_LT(rig.max_device_spread_ns, 10'000);
  } else {
    std::printf(
        "%llu command(s) came late or unanswered; %llu complete set(s) spread 10 us or "
        "more\n",
        static_cast<unsigned long long>(late), static_cast<unsigned long long>(rig.spread_sets));
    EXPECT_LE(rig.spread_sets, late);
  }
  EXPECT_GE(triggers.sent, 30U);
  EXPECT_EQ(triggers.failed, 0U) << triggers.last_error;
  // An acknowledge waits at most a quarter period: under TSan (scripts/test-tsan runs this) an
  // emulator busy streaming may answer later now and then, though it acts on the command; a
  // camera that ignores the commands misses every one (the group-key test below).
  for (std::size_t i = 0; i < triggers.unanswered.size(); ++i) {
    EXPECT_LE(triggers.unanswered[i], triggers.sent / 10) << rig.emulators[i]->id();
  }
}

TEST(EmulatedRigOnPtp, ACameraThatNeverLocksIsNamedAndTheRigIsNotTakenForOneClock) {
  if (!test::private_network_ready()) GTEST_SKIP() << test::private_network_problem();
  // The others lock in about 3 s (Listening 0.5 s, then the servo takes 4 ms below 1 us).
  EmulatedRig rig(
      3, action_config(10),
      [](int i) {
        return i == 1 ? std::vector<std::string>{"--ptp", "never"} : std::vector<std::string>{};
      },
      std::chrono::seconds(8));
  ASSERT_TRUE(rig.discovered);
  ASSERT_TRUE(rig.session) << rig.created.error().message();
  const pipeline::ClockReport& clock = rig.session->clock();
  EXPECT_FALSE(clock.shared);
  EXPECT_EQ(clock.unlocked(), std::vector<std::string>{rig.emulators[1]->id()});
  EXPECT_NE(clock.unlocked_text().find(rig.emulators[1]->id() + " (PtpStatus Listening after"),
            std::string::npos)
      << clock.unlocked_text();
  EXPECT_EQ(clock.cameras[0].state.kind, ClockState::Kind::shared);
  EXPECT_EQ(clock.cameras[2].state.kind, ClockState::Kind::shared);
  // The ring maps each camera's clock onto the host's instead; the take goes on, the triggers
  // scheduled on the locked cameras' time line.
  EXPECT_EQ(rig.session->ring().config().clock, pipeline::ClockDomain::per_camera);
  rig.run_for(10, false);
  EXPECT_GE(rig.stats.cameras[0].frames, 10U);
  EXPECT_GE(rig.stats.cameras[2].frames, 10U);
}

// A camera that loses its lock while the rig streams (its cable to the grandmaster's switch
// pulled): the clock watch names it, and the rig is no longer reported as one clock.
TEST(EmulatedRigOnPtp, ACameraThatLosesItsLockWhileStreamingIsNamed) {
  if (!test::private_network_ready()) GTEST_SKIP() << test::private_network_problem();
  // Slave about 3 s after PtpEnable, Listening again 2 s later: during the capture.
  EmulatedRig rig(3, action_config(10), [](int i) {
    return i == 1 ? std::vector<std::string>{"--ptp", "lose-after:2"} : std::vector<std::string>{};
  });
  ASSERT_TRUE(rig.discovered);
  ASSERT_TRUE(rig.session) << rig.created.error().message();
  ASSERT_TRUE(rig.session->clock().shared) << "all three locked at the start";
  rig.run_for(50, false);  // 5 s at 10 fps
  const pipeline::ClockReport clock = rig.session->clock();
  EXPECT_FALSE(clock.shared);
  EXPECT_EQ(clock.unlocked(), std::vector<std::string>{rig.emulators[1]->id()});
  EXPECT_NE(clock.unlocked_text().find("lost its PTP lock"), std::string::npos)
      << clock.unlocked_text();
  EXPECT_NE(clock.unlocked_text().find("PtpStatus Listening"), std::string::npos)
      << clock.unlocked_text();
}

TEST(EmulatedRigOnPtp, ACameraWithAnotherGroupKeyExposesNothingAndIsNamed) {
  if (!test::private_network_ready()) GTEST_SKIP() << test::private_network_problem();
  EmulatedRig rig(3, action_config(10));
  ASSERT_TRUE(rig.discovered);
  ASSERT_TRUE(rig.session) << rig.created.error().message();
  // Camera 2 listens to group 9 from now on: the rig's commands (group 1) are not for it.
  ASSERT_TRUE(rig.cameras[2]->set_feature({"ActionGroupKey", "9"}));
  rig.run_for(10, false);  // none complete: the third camera is missing from every set
  const pipeline::TriggerStats triggers = rig.session->trigger_stats();
  ASSERT_EQ(triggers.unanswered.size(), 3U);
  EXPECT_EQ(triggers.unanswered[0], 0U);
  EXPECT_EQ(triggers.unanswered[1], 0U);
  EXPECT_EQ(triggers.unanswered[2], triggers.sent) << "no command acknowledged by the third";
  EXPECT_EQ(rig.cameras[2]->stats().frames, 0U) << "and it exposed nothing";
  EXPECT_GE(rig.cameras[0]->stats().frames, 10U);
  EXPECT_EQ(rig.stats.cameras[2].frames, 0U);
  EXPECT_GE(rig.stats.cameras[2].missing_in_sets, 10U) << "its sets are incomplete, counted";
}

}  // namespace
}  // namespace omnicap::drivers::aravis
