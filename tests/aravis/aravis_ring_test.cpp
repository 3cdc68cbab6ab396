// Rigs of real fake cameras through the capture core (CaptureSession and the frame ring): 16
// fakes discovered, configured and streaming into sets with every frame id accounted for; a
// triggered rig grouped by trigger sequence; and a fake killed mid-stream and started again:
// its loss is counted, it reconnects, and the others stream on untouched.

#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>

#include "fake_camera.h"
#include "omnicap/drivers/aravis/aravis_driver.h"
#include "omnicap/pipeline/capture_session.h"
#include "support/wait.h"

namespace omnicap::drivers::aravis {
namespace {

using namespace std::chrono_literals;
using pipeline::MemberStatus;

/// A rig of `n` fakes on 127.0.0.2.. with serials GV01.., their cameras in a capture session,
/// and a lossless consumer that checks every set it takes.
class FakeRig {
 public:
  FakeRig(int n, const CameraConfig& config, std::int64_t tolerance_ns = 0,
          std::int64_t deadline_ns = 0) {
    for (int i = 1; i <= n; ++i) {
      fakes.push_back(
          std::make_unique<test::FakeCamera>(test::test_address(i), fmt::format("GV{:02}", i)));
    }
    // The fakes stamp frames with the host's wall clock: one clock, which only the user can
    // declare (no vendor string decides it).
    AravisOptions options;
    options.shared_clock = true;
    driver = std::move(*AravisDriver::create(options));
    std::vector<std::string> ids;
    for (const auto& f : fakes) ids.push_back(f->id());
    const auto discovery_started = std::chrono::steady_clock::now();
    discovered = test::wait_for_devices(*driver, ids);
    discovery_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - discovery_started).count();
    if (!discovered) return;
    std::vector<std::unique_ptr<Camera>> list;
    for (const auto& f : fakes) {
      auto info = driver->find(f->serial());
      EXPECT_TRUE(info) << info.error().message();
      auto camera = driver->create_camera(*info);
      EXPECT_TRUE(camera) << camera.error().message();
      cameras.push_back(camera->get());
      list.push_back(std::move(*camera));
    }
    pipeline::CaptureSettings settings;
    settings.camera = config;
    settings.buffers = 32;
    settings.tolerance_ns = tolerance_ns;
    settings.deadline_ns = deadline_ns;
    settings.lossless.push_back({});
    auto made = pipeline::CaptureSession::create(std::move(list), settings);
    EXPECT_TRUE(made) << made.error().message();
    if (made) session = std::move(*made);
    if (session) {
      EXPECT_TRUE(session->clock().shared) << session->clock().unlocked_text();
    }
  }

  void start() {
    ASSERT_TRUE(session);
    ASSERT_TRUE(session->start());
    // Until the ring closes the consumer, not until a pause: a set waits its deadline for a
    // camera that went (150 ms at 20 fps, so about 200 ms go by without a set, more on a busy
    // machine). A consumer that quit there left its sets holding every pool buffer, and about 32
    // sets later the other cameras had none: Aravis dropped their frames for want of a buffer
    // (underruns), with no id gap counted since no frame came after, and stop() waited 2 s for
    // the sets nobody took.
    consumer = std::thread([this] {
      session->ring().lossless(0).take_until_closed(
          [this](pipeline::LosslessConsumer::Delivery& d) {
            lost_sets += d.lost_before;
            ++sets;
            std::size_t present = 0;
            for (const pipeline::SetMember& m : d.set->members()) {
              present += m.status == MemberStatus::present ? 1 : 0;
            }
            if (present == d.set->members().size()) ++complete;
          });
    });
  }

  void stop() {
    session->stop();
    if (consumer.joinable()) consumer.join();
    stats = session->ring().stats();
    // The consumer took every set: none left held for it at stop, none dropped for it.
    for (const pipeline::ConsumerStats& c : stats.consumers) {
      EXPECT_EQ(c.overflow_sets, 0u) << c.name;
    }
  }

  ~FakeRig() {
    if (session) session->stop();
    if (consumer.joinable()) consumer.join();
  }

  std::vector<std::unique_ptr<test::FakeCamera>> fakes;
  std::unique_ptr<AravisDriver> driver;
  std::vector<AravisCamera*> cameras;  // owned by the session
  std::unique_ptr<pipeline::CaptureSession> session;
  std::thread consumer;
  bool discovered = false;
  double discovery_s = 0;
  std::uint64_t sets = 0;
  std::uint64_t complete = 0;
  std::uint64_t lost_sets = 0;
  pipeline::RingStats stats;
};

CameraConfig rig_config(double fps) {
  CameraConfig c;
  c.width = 256;
  c.height = 256;
  c.frame_rate_hz = fps;
  c.exposure_us = 10000;
  return c;
}

TEST(AravisRing, SixteenFakesStreamIntoCompleteSetsWithEveryFrameAccountedFor) {
  if (!test::private_network_ready()) GTEST_SKIP() << test::private_network_problem();
  // The fake stamps a frame when its process wakes to send it: 16 of them and the driver on two
  // cores wake several ms late at times, so the grouping tolerance is a quarter frame here (a
  // real camera stamps the exposure in hardware).
  FakeRig rig(16, rig_config(20), 12'500'000);
  ASSERT_TRUE(rig.discovered) << "not all 16 fakes were discovered";
  std::printf("16 fakes discovered in %.2f s\n", rig.discovery_s);
  EXPECT_LT(rig.discovery_s, 4.0);
  ASSERT_TRUE(rig.session);
  rig.start();
  // 75 frames from every fake (3.75 s at 20 fps on an idle machine).
  const bool streamed = test::wait_until([&] {
    for (const auto& camera : rig.cameras) {
      if (camera->stats().frames < 75) return false;
    }
    return true;
  });
  rig.stop();
  ASSERT_TRUE(streamed) << "not every fake sent 75 frames in " << test::kWaitDeadline.count()
                        << " ms";
  EXPECT_EQ(rig.lost_sets, 0u);
  std::printf("sets: %llu complete, %llu incomplete; skew p99 %.2f ms\n",
              static_cast<unsigned long long>(rig.stats.sets_complete),
              static_cast<unsigned long long>(rig.stats.sets_incomplete),
              static_cast<double>(rig.stats.skew_p99_ns) / 1e6);
  // The fakes time their frames on the host clock's period grid: ~80 sets, nearly all
  // complete (a fake that woke more than the tolerance late leaves its set incomplete).
  // (On a quiet machine 78 of 80; under ASan on a busy one 57 of 82.)
  EXPECT_GE(rig.stats.sets_complete, 50u);
  EXPECT_LE(rig.stats.sets_incomplete, rig.stats.sets_complete / 2);
  EXPECT_EQ(rig.complete, rig.stats.sets_complete);
  for (std::size_t i = 0; i < rig.cameras.size(); ++i) {
    const AravisCameraStats st = rig.cameras[i]->stats();
    const pipeline::CameraStats& c = rig.stats.cameras[i];
    EXPECT_GE(st.frames, 70u) << c.id;
    // No frame lost (a rare one on a busy machine), and the ring's own count agrees.
    EXPECT_LE(st.failed + st.id_gaps, 2u) << c.id;
    EXPECT_EQ(c.id_gaps, st.id_gaps) << c.id;
    EXPECT_EQ(c.frames, st.frames) << c.id;
    // Every frame that reached the ring is in a set, or counted (late, off its slot).
    EXPECT_EQ(c.frames, c.in_sets + c.late + c.rejected + c.duplicates + c.overflow) << c.id;
    EXPECT_EQ(c.overflow, 0u) << c.id;
    // A frame stamped more than the tolerance off its slot is rejected, counted: with two busy
    // loops and two builds beside the test, 4 of 78 frames of a fake were.
    constexpr std::uint64_t kOffSlotShareOnALoadedMachine = 10;
    EXPECT_LE(c.late + c.rejected, c.frames / kOffSlotShareOnALoadedMachine)
        << c.id << ": late " << c.late << ", rejected " << c.rejected;
  }
}

TEST(AravisRing, SoftwareTriggeredFakesAreGroupedByTriggerSequence) {
  if (!test::private_network_ready()) GTEST_SKIP() << test::private_network_problem();
  // The fake polls its trigger at 25 Hz. A frame answers the newest trigger sent before it came,
  // so a frame more than a trigger period late is taken for the next trigger's (at 8 Hz a busy
  // CI run had two such): 5 Hz leaves 200 ms.
  CameraConfig c = rig_config(5);
  c.trigger.mode = TriggerMode::software;
  FakeRig rig(4, c, 60'000'000);  // a 25 Hz poll spreads a set over up to 40 ms
  ASSERT_TRUE(rig.discovered);
  ASSERT_TRUE(rig.session);
  rig.start();
  // 20 triggers (4 s at 5 Hz on an idle machine).
  const bool triggered = test::wait_until([&] { return rig.session->triggers_sent() >= 20; });
  rig.stop();
  const std::uint64_t triggers = rig.session->triggers_sent();
  ASSERT_TRUE(triggered) << triggers << " triggers in " << test::kWaitDeadline.count() << " ms";
  EXPECT_GE(triggers, 16u);
  EXPECT_GE(rig.stats.sets_complete + 2, triggers);
  EXPECT_EQ(rig.stats.sets_incomplete, 0u);
  for (std::size_t i = 0; i < rig.cameras.size(); ++i) {
    const AravisCameraStats st = rig.cameras[i]->stats();
    EXPECT_EQ(st.triggers_without_frame, 0u);
    EXPECT_EQ(rig.stats.cameras[i].rejected, 0u);
    EXPECT_GE(st.frames + 2, triggers);
  }
}

TEST(AravisRing, AKilledFakeIsCountedReconnectsWhenBackAndTheOthersStreamOn) {
  if (!test::private_network_ready()) GTEST_SKIP() << test::private_network_problem();
  // The fakes' wake-up jitter as above; and a set waits 300 ms for a camera that went (instead
  // of 150 ms), so that the pause in the sets after the kill is always longer than the 200 ms a
  // consumer that quit at the first pause waited (see FakeRig::start).
  FakeRig rig(4, rig_config(20), 12'500'000, 300'000'000);
  ASSERT_TRUE(rig.discovered);
  ASSERT_TRUE(rig.session);
  rig.start();
  // Each camera's frames, once each has at least `at_least[i]`; empty at the deadline.
  auto frames_once = [&](const std::vector<std::uint64_t>& at_least) {
    std::vector<std::uint64_t> frames;
    const bool reached = test::wait_until([&] {
      frames.clear();
      for (const auto& camera : rig.cameras) frames.push_back(camera->stats().frames);
      for (std::size_t i = 0; i < frames.size(); ++i) {
        if (frames[i] < at_least[i]) return false;
      }
      return true;
    });
    if (!reached) {
      std::string seen;
      for (std::uint64_t n : frames) seen += " " + std::to_string(n);
      ADD_FAILURE() << "frames per camera:" << seen << " (deadline " << test::kWaitDeadline.count()
                    << " ms)";
      frames.clear();
    }
    return frames;
  };
  // 30 frames from every fake (1.5 s at 20 fps on an idle machine).
  const std::vector<std::uint64_t> at_kill = frames_once({30, 30, 30, 30});
  ASSERT_FALSE(at_kill.empty());
  rig.fakes[1]->kill();  // GV02: power gone
  // Gone while the others sent 20 frames (1 s).
  ASSERT_FALSE(frames_once({at_kill[0] + 20, 0, at_kill[2] + 20, at_kill[3] + 20}).empty());
  rig.fakes[1]->start();  // back, a new process: it has forgotten us
  // Detection (a stall probe after 1 s, or Aravis' heartbeat), the reconnect tries every
  // 500 ms, then frames again.
  ASSERT_TRUE(test::wait_until([&] { return rig.cameras[1]->stats().reconnects > 0; }))
      << "GV02 not reconnected in " << test::kWaitDeadline.count() << " ms";
  std::vector<std::uint64_t> frames_at_back;
  for (const auto& camera : rig.cameras) frames_at_back.push_back(camera->stats().frames);
  // The others send 30 frames more (1.5 s); GV02's own count is checked after the stop.
  (void)frames_once({frames_at_back[0] + 30, 0, frames_at_back[2] + 30, frames_at_back[3] + 30});
  rig.stop();
  const AravisCameraStats killed = rig.cameras[1]->stats();
  EXPECT_EQ(killed.disconnects, 1u);
  EXPECT_EQ(killed.reconnects, 1u);
  const pipeline::CameraStats& k = rig.stats.cameras[1];
  EXPECT_EQ(k.disconnects, 1u);
  EXPECT_EQ(k.reconnects, 1u);
  EXPECT_GT(k.missing_in_sets, 20u);  // the sets it missed say so
  EXPECT_GE(killed.frames, 25u);      // before the kill and after the reconnect
  for (std::size_t i : {0u, 2u, 3u}) {
    const AravisCameraStats st = rig.cameras[i]->stats();
    const pipeline::CameraStats& c = rig.stats.cameras[i];
    EXPECT_EQ(st.disconnects, 0u) << c.id;
    EXPECT_LE(st.id_gaps, 2u) << c.id;
    EXPECT_EQ(c.id_gaps, st.id_gaps) << c.id;
    EXPECT_EQ(c.frames, c.in_sets + c.late + c.rejected + c.duplicates + c.overflow) << c.id;
    EXPECT_LE(c.late + c.rejected, c.frames / 20) << c.id;
    // They streamed on while it was gone: frames up to its reconnect (about 70 at 20 fps; at
    // least 20, as full-suite runs here have had the fakes sending at 55-60 % of their rate),
    // and after it (about 30 in its 1.5 s). Their frames are in (nearly) every set, those it
    // missed included. (These failed in runs where the test's consumer quit at the pause after
    // the kill, see FakeRig::start: 35 sets without them, no frame after the reconnect.)
    EXPECT_GE(frames_at_back[i], 20u) << c.id;
    EXPECT_GE(st.frames, frames_at_back[i] + 10) << c.id;
    EXPECT_LE(c.missing_in_sets, c.frames / 10) << c.id;
    EXPECT_EQ(st.no_pool_buffer, 0u) << c.id;
    std::printf("%s: %llu frames by the reconnect, %llu in all, %llu missing in sets\n",
                c.id.c_str(), static_cast<unsigned long long>(frames_at_back[i]),
                static_cast<unsigned long long>(st.frames),
                static_cast<unsigned long long>(c.missing_in_sets));
  }
}

}  // namespace
}  // namespace omnicap::drivers::aravis
