// Cameras through the synchronized frame ring (CaptureSession): sets stay correct and every
// frame is accounted for, also when a camera drops frames, corrupts them, stalls, disconnects
// and comes back, or runs on a drifting clock; triggered rigs group by trigger sequence. The
// free-running tests run twice: on sim cameras, and on V4L2 cameras backed by scripted fake
// devices (tests/support/fake_v4l2.h) that play the same faults with sequence numbers, buffer
// flags and unplugging, the way a kernel would show them.

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "omnicap/config/sim_setup.h"
#include "omnicap/drivers/sim/sim_driver.h"
#include "omnicap/drivers/v4l2/v4l2_driver.h"
#include "omnicap/pipeline/capture_session.h"
#include "support/fake_v4l2.h"
#include "support/small_rig.h"
#include "support/wait.h"

namespace omnicap::pipeline {
namespace {

using namespace std::chrono_literals;

/// What the lossless consumer saw of one set.
struct SeenSet {
  std::uint64_t sequence = 0;
  std::int64_t skew_ns = 0;
  std::vector<MemberStatus> status;
  std::vector<std::uint64_t> frame_id;
  std::vector<std::optional<std::uint64_t>> trigger;
  std::vector<std::int64_t> rig_time_ns;
  /// The exposure a frame's pixels say it is, where the rig writes it there (V4L2's script).
  std::vector<std::optional<std::uint64_t>> exposure;
};

/// Where a capture's cameras come from.
class Rig {
 public:
  virtual ~Rig() = default;
  virtual std::vector<std::unique_ptr<drivers::Camera>> cameras() = 0;
  /// Around the session: before it starts and after it stopped.
  virtual void begin(double /*fps*/) {}
  virtual void end() {}
  virtual drivers::sim::SimTriggerLine* trigger_line() { return nullptr; }
  /// The exposure `frame` came from, when its pixels tell.
  [[nodiscard]] virtual std::optional<std::uint64_t> exposure_of(const FrameRef&) const {
    return std::nullopt;
  }
};

/// The rig's cameras on the sim driver, faults injected by its setup.
class SimRig final : public Rig {
 public:
  SimRig(config::SimSetup setup, int cameras) {
    auto driver = drivers::sim::SimDriver::create(test::small_rig(cameras, 16),
                                                  *config::default_scene(), std::move(setup));
    EXPECT_TRUE(driver) << driver.error().message();
    driver_ = std::move(*driver);
  }
  std::vector<std::unique_ptr<drivers::Camera>> cameras() override {
    std::vector<std::unique_ptr<drivers::Camera>> list;
    const auto infos = driver_->discover();
    for (const auto& info : *infos) list.push_back(std::move(*driver_->create(info)));
    return list;
  }
  drivers::sim::SimTriggerLine* trigger_line() override { return *driver_->trigger_line(0); }

 private:
  std::unique_ptr<drivers::sim::SimDriver> driver_;
};

/// V4L2 cameras on scripted fake devices /dev/video0.., 64x48 GREY. A script thread plays the
/// devices in real time: every period each streaming device captures one frame stamped on the
/// same grid of CLOCK_MONOTONIC (the steady clock), numbered by its own sequence counter (from
/// 0 at each STREAMON), its exposure number written into its first 8 bytes. The setup's faults
/// are played as a kernel shows them: drop = sequence numbers that never reach a buffer,
/// corrupt = buffers flagged V4L2_BUF_FLAG_ERROR, stall = no buffers for the duration, the first
/// onboard_frames of it delivered late with their own stamps and the rest skipped, disconnect =
/// the device unplugged (ENODEV) and plugged back after the duration. Camera 1 stamps its
/// buffers at the end of the frame (V4L2_BUF_FLAG_TSTAMP_SRC_EOF), the others at its start, so
/// a driver that ignored the flag would put camera 1's frames a set late.
class V4l2Rig final : public Rig {
 public:
  static constexpr int kWidth = 64;
  static constexpr int kHeight = 48;
  static constexpr std::size_t kEofCamera = 1;

  V4l2Rig(config::SimSetup setup, int cameras)
      : fake_(std::make_shared<test::FakeV4l2>()), setup_(std::move(setup)) {
    for (int i = 0; i < cameras; ++i) {
      test::FakeDeviceSpec spec;
      spec.path = "/dev/video" + std::to_string(i);
      spec.card = "Rig Webcam " + std::to_string(i);
      spec.bus = "usb-0000:00:14.0-" + std::to_string(i + 1);
      spec.formats = {test::FakeFormat{V4L2_PIX_FMT_GREY, {{kWidth, kHeight}}, {100, 50, 30}}};
      fake_->add(spec);
      Device d;
      d.path = spec.path;
      d.faults = setup_.camera(fmt::format("cam{:02d}", i)).faults;
      devices_.push_back(std::move(d));
    }
  }
  ~V4l2Rig() override { end(); }

  std::vector<std::unique_ptr<drivers::Camera>> cameras() override {
    std::vector<std::unique_ptr<drivers::Camera>> list;
    drivers::v4l2::V4l2Driver driver(fake_);
    const auto infos = driver.discover();
    EXPECT_TRUE(infos) << infos.error().message();
    for (const auto& info : *infos) list.push_back(std::move(*driver.create(info)));
    return list;
  }
  void begin(double fps) override {
    period_ns_ = static_cast<std::int64_t>(std::llround(1e9 / fps));
    stop_.store(false);
    script_ = std::thread([this] { play(); });
  }
  void end() override {
    stop_.store(true);
    if (script_.joinable()) script_.join();
  }
  [[nodiscard]] std::optional<std::uint64_t> exposure_of(const FrameRef& frame) const override {
    std::uint64_t k = 0;
    if (frame.data().size() < sizeof k) return std::nullopt;
    std::memcpy(&k, frame.data().data(), sizeof k);
    return k;
  }
  /// Frames the fake found no queued buffer for (the driver fell behind), all devices.
  [[nodiscard]] int dropped_by_device() {
    int n = 0;
    for (const Device& d : devices_) n += fake_->dropped(d.path);
    return n;
  }

 private:
  struct Device {
    std::string path;
    std::vector<config::SimFault> faults;
    int streamons = 0;
    std::uint32_t sequence = 0;
    std::uint64_t exposures = 0;  // since the first start, as the sim counts at_frame
    std::vector<test::FakeFrame> held;
    std::optional<std::chrono::steady_clock::time_point> replug_at;
  };

  void play() {
    using Clock = std::chrono::steady_clock;
    // The grid on whole microseconds: a v4l2_buffer's timestamp is a timeval.
    const auto start = Clock::now();
    const std::int64_t t0 =
        std::chrono::duration_cast<std::chrono::microseconds>(start.time_since_epoch()).count() *
        1000;
    for (std::uint64_t k = 0; !stop_.load(); ++k) {
      std::this_thread::sleep_until(start + std::chrono::nanoseconds(period_ns_ * k));
      for (std::size_t i = 0; i < devices_.size(); ++i) {
        capture(devices_[i], i, k, t0 + static_cast<std::int64_t>(k) * period_ns_);
      }
    }
  }

  /// Device `d` (camera i) exposes frame k, started at `start_ns`.
  void capture(Device& d, std::size_t i, std::uint64_t k, std::int64_t start_ns) {
    if (d.replug_at && std::chrono::steady_clock::now() >= *d.replug_at) {
      fake_->replug(d.path);
      d.replug_at.reset();
    }
    if (!fake_->streaming(d.path)) return;  // nothing is exposed until the driver streams
    if (const int n = fake_->streamons(d.path); n != d.streamons) {
      d.streamons = n;
      d.sequence = 0;
    }
    const std::uint64_t e = d.exposures++;
    test::FakeFrame frame;
    frame.sequence = d.sequence++;
    frame.timestamp_ns = i == kEofCamera ? start_ns + period_ns_ : start_ns;
    frame.flags = V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC |
                  (i == kEofCamera ? V4L2_BUF_FLAG_TSTAMP_SRC_EOF : V4L2_BUF_FLAG_TSTAMP_SRC_SOE);
    frame.data.assign(static_cast<std::size_t>(kWidth) * kHeight, static_cast<std::uint8_t>(i));
    std::memcpy(frame.data.data(), &k, sizeof k);
    for (const config::SimFault& f : d.faults) {
      const std::uint64_t frames =
          f.kind == config::SimFaultKind::stall || f.kind == config::SimFaultKind::disconnect
              ? static_cast<std::uint64_t>(std::llround(f.duration_ms * 1e6 / period_ns_))
              : f.frames;
      const bool during = e >= f.at_frame && e < f.at_frame + frames;
      switch (f.kind) {
        case config::SimFaultKind::drop:
          if (during) return;  // its sequence number never reaches a buffer
          break;
        case config::SimFaultKind::corrupt:
          if (during) frame.flags |= V4L2_BUF_FLAG_ERROR;
          break;
        case config::SimFaultKind::stall:
          if (during) {
            if (d.held.size() < static_cast<std::size_t>(setup_.onboard_frames)) {
              d.held.push_back(frame);
            }
            return;
          }
          if (e == f.at_frame + frames) {
            for (const test::FakeFrame& late : d.held) deliver(d, late);
            d.held.clear();
          }
          break;
        case config::SimFaultKind::disconnect:
          if (e == f.at_frame) {
            fake_->unplug(d.path);
            d.replug_at = std::chrono::steady_clock::now() +
                          std::chrono::microseconds(std::llround(f.duration_ms * 1000));
            return;
          }
          break;
        case config::SimFaultKind::knock:
          break;  // a turn of the camera: these frames carry no picture to turn
      }
    }
    deliver(d, frame);
  }

  void deliver(const Device& d, const test::FakeFrame& frame) {
    // A burst (a stall's held frames) may come faster than the driver queues its buffers back.
    (void)fake_->wait_for_queued(d.path, 20ms);
    (void)fake_->emit(d.path, frame);
  }

  std::shared_ptr<test::FakeV4l2> fake_;
  config::SimSetup setup_;
  std::vector<Device> devices_;
  std::int64_t period_ns_ = 10'000'000;
  std::atomic<bool> stop_{false};
  std::thread script_;
};

enum class Driver { sim, v4l2 };

std::unique_ptr<Rig> make_rig(Driver driver, config::SimSetup setup, int cameras) {
  if (driver == Driver::v4l2) return std::make_unique<V4l2Rig>(std::move(setup), cameras);
  return std::make_unique<SimRig>(std::move(setup), cameras);
}

/// A capture of a small rig, with a consumer thread that copies out every set.
class CaptureRun {
 public:
  CaptureRun(config::SimSetup setup, drivers::CameraConfig camera, int cameras = 4,
             std::int64_t deadline_ns = 0, Driver driver = Driver::sim)
      : rig_(make_rig(driver, std::move(setup), cameras)) {
    CaptureSettings settings;
    settings.camera = camera;
    settings.deadline_ns = deadline_ns;
    settings.lossless.push_back({});
    auto session = CaptureSession::create(rig_->cameras(), settings);
    EXPECT_TRUE(session) << session.error().message();
    session_ = std::move(*session);
  }
  ~CaptureRun() {
    session_.reset();
    rig_->end();
  }

  /// Captures until the consumer has taken `min_sets` sets (at the cameras' rate, about as long
  /// as that many frame periods on an idle machine; longer, up to the deadline, on a loaded one).
  void run(std::size_t min_sets, bool hardware_line = false) {
    std::thread consumer([this] {
      session_->ring().lossless(0).take_until_closed(
          [this](LosslessConsumer::Delivery& d) { record(*d.set, d.lost_before); });
    });
    rig_->begin(session_->configs()[0].frame_rate_hz);
    ASSERT_TRUE(session_->start());
    drivers::sim::SimTriggerLine* line = nullptr;
    if (hardware_line) {
      line = rig_->trigger_line();
      ASSERT_TRUE(line->start(session_->configs()[0].frame_rate_hz));
    }
    const bool reached = test::wait_until([&] { return sets_taken_.load() >= min_sets; });
    EXPECT_TRUE(reached) << "the consumer took " << sets_taken_.load() << " sets, not " << min_sets
                         << ", in " << test::kWaitDeadline.count() << " ms";
    if (line != nullptr) line->stop();
    session_->stop();
    rig_->end();
    consumer.join();
    stats = session_->ring().stats();
  }

  std::vector<SeenSet> sets;
  std::uint64_t lost_sets = 0;
  RingStats stats;
  CaptureSession& session() { return *session_; }
  Rig& rig() { return *rig_; }

 private:
  void record(const RigFrameSet& set, std::uint64_t lost_before) {
    lost_sets += lost_before;
    SeenSet seen;
    seen.sequence = set.sequence();
    seen.skew_ns = set.skew_ns();
    for (const SetMember& m : set.members()) {
      seen.status.push_back(m.status);
      seen.frame_id.push_back(m.frame ? m.frame.info().frame_id : 0);
      seen.trigger.push_back(m.frame ? m.frame.info().trigger_sequence : std::nullopt);
      seen.rig_time_ns.push_back(m.rig_time_ns);
      seen.exposure.push_back(m.frame ? rig_->exposure_of(m.frame) : std::nullopt);
    }
    sets.push_back(std::move(seen));
    sets_taken_.fetch_add(1);
  }

  std::atomic<std::size_t> sets_taken_{0};  // sets.size(), for the test's thread while it runs

  std::unique_ptr<Rig> rig_;
  std::unique_ptr<CaptureSession> session_;
};

double ms_of(std::int64_t ns) {
  return static_cast<double>(ns) / 1e6;
}

drivers::CameraConfig config_at(double fps) {
  drivers::CameraConfig c;
  c.frame_rate_hz = fps;
  c.exposure_us = 1000;
  return c;
}

/// The invariants of every capture: sets in order, never mixed (present frames within the
/// tolerance of each other, and of one exposure where the pixels say which), each camera's
/// frames in id order across sets, and every frame that reached the ring either in exactly one
/// set or counted as late, rejected or dropped.
void expect_sound(const CaptureRun& cap, std::int64_t tolerance_ns) {
  ASSERT_FALSE(cap.sets.empty());
  EXPECT_EQ(cap.lost_sets, 0u);
  const std::size_t cameras = cap.stats.cameras.size();
  std::vector<std::uint64_t> present(cameras, 0);
  std::vector<std::uint64_t> last_id(cameras, 0);
  for (std::size_t s = 0; s < cap.sets.size(); ++s) {
    const SeenSet& set = cap.sets[s];
    if (s > 0) {
      EXPECT_GT(set.sequence, cap.sets[s - 1].sequence);
    }
    std::int64_t lo = INT64_MAX;
    std::int64_t hi = INT64_MIN;
    std::optional<std::uint64_t> exposure;
    for (std::size_t c = 0; c < cameras; ++c) {
      if (set.status[c] != MemberStatus::present) continue;
      ++present[c];
      if (set.exposure[c]) {
        if (!exposure) exposure = set.exposure[c];
        EXPECT_EQ(*set.exposure[c], *exposure)
            << "set " << set.sequence << ": camera " << c << " holds another exposure";
      }
      lo = std::min(lo, set.rig_time_ns[c]);
      hi = std::max(hi, set.rig_time_ns[c]);
      last_id[c] = set.frame_id[c];
    }
    if (lo <= hi) {
      EXPECT_LE(hi - lo, 2 * tolerance_ns) << "set " << set.sequence << " is mixed";
    }
  }
  const RingStats& st = cap.stats;
  EXPECT_EQ(st.sets_complete + st.sets_incomplete + st.sets_cut_at_start + st.sets_cut_at_stop,
            cap.sets.size());
  // The take's edges (cameras starting one after another, and stopping) touch only its first
  // and last sets: not_started only before any set has every camera, stopped only after.
  const auto edge_of = [&](const SeenSet& s, MemberStatus edge) {
    return std::find(s.status.begin(), s.status.end(), edge) != s.status.end();
  };
  std::size_t first_full = cap.sets.size();
  std::size_t last_full = 0;
  for (std::size_t s = 0; s < cap.sets.size(); ++s) {
    const bool full = std::count(cap.sets[s].status.begin(), cap.sets[s].status.end(),
                                 MemberStatus::present) == static_cast<long>(cameras);
    if (full) first_full = std::min(first_full, s);
    if (full) last_full = s;
  }
  for (std::size_t s = 0; s < cap.sets.size(); ++s) {
    if (edge_of(cap.sets[s], MemberStatus::not_started)) {
      EXPECT_LT(s, first_full) << s;
    }
    if (edge_of(cap.sets[s], MemberStatus::stopped)) {
      EXPECT_GT(s, last_full) << s;
    }
  }
  EXPECT_LE(st.sets_cut_at_start + st.sets_cut_at_stop, 10u);
  for (std::size_t c = 0; c < cameras; ++c) {
    const CameraStats& k = st.cameras[c];
    EXPECT_EQ(k.in_sets, present[c]) << k.id;
    EXPECT_EQ(k.in_sets + k.missing_in_sets + k.edge_sets, cap.sets.size()) << k.id;
    EXPECT_EQ(k.frames, k.in_sets + k.late + k.rejected + k.duplicates + k.overflow) << k.id;
  }
}

/// The free-running tests, on each driver.
class Capture : public ::testing::TestWithParam<Driver> {};

INSTANTIATE_TEST_SUITE_P(Driver, Capture, ::testing::Values(Driver::sim, Driver::v4l2),
                         [](const ::testing::TestParamInfo<Driver>& p) {
                           return p.param == Driver::sim ? "sim" : "v4l2";
                         });

TEST_P(Capture, PerfectFreeRunningCamerasGiveCompleteSetsAndNoLoss) {
  CaptureRun cap({}, config_at(100), 4, 0, GetParam());
  cap.run(120);
  expect_sound(cap, 2'000'000);
  EXPECT_GE(cap.sets.size(), 100u);
  EXPECT_EQ(cap.stats.sets_incomplete, 0u);
  EXPECT_EQ(cap.stats.skew_max_ns, 0);  // a shared clock and one grid: the same instant
  for (const auto& c : cap.stats.cameras) {
    EXPECT_EQ(c.id_gaps + c.overflow + c.late + c.rejected, 0u) << c.id;
  }
  for (std::size_t s = 1; s < cap.sets.size(); ++s) {
    EXPECT_EQ(cap.sets[s].sequence, cap.sets[s - 1].sequence + 1);
    for (std::size_t c = 0; c < 4; ++c) {
      const bool both = cap.sets[s].status[c] == MemberStatus::present &&
                        cap.sets[s - 1].status[c] == MemberStatus::present;
      if (both) {
        EXPECT_EQ(cap.sets[s].frame_id[c], cap.sets[s - 1].frame_id[c] + 1);
      } else {  // only the take's edges may lack a camera
        const MemberStatus why = cap.sets[s].status[c] == MemberStatus::present
                                     ? cap.sets[s - 1].status[c]
                                     : cap.sets[s].status[c];
        EXPECT_TRUE(why == MemberStatus::not_started || why == MemberStatus::stopped)
            << "set " << s << ": " << to_string(why);
      }
    }
  }
}

TEST_P(Capture, EveryInjectedFaultIsCountedOnItsCameraAndSetsStayCorrect) {
  config::SimSetup setup;
  setup.onboard_frames = 4;
  setup.cameras.push_back({"cam00", 0, 0, 0, 0, {{config::SimFaultKind::drop, 20, 3, 0}}});
  setup.cameras.push_back({"cam01", 0, 0, 0, 0, {{config::SimFaultKind::corrupt, 20, 2, 0}}});
  setup.cameras.push_back({"cam02", 0, 0, 0, 0, {{config::SimFaultKind::stall, 30, 1, 300}}});
  setup.cameras.push_back({"cam03", 0, 0, 0, 0, {{config::SimFaultKind::disconnect, 40, 1, 300}}});
  CaptureRun cap(setup, config_at(100), 4, 100'000'000, GetParam());
  cap.run(150);
  expect_sound(cap, 2'000'000);
  const auto& st = cap.stats.cameras;
  auto count = [&](std::size_t camera, MemberStatus status) {
    std::size_t n = 0;
    for (const auto& s : cap.sets) n += s.status[camera] == status ? 1 : 0;
    return n;
  };
  // drop: three frames missing from the ids, three sets say so (V4L2's driver reports the
  // sequence gap too; the sim's camera says nothing).
  EXPECT_EQ(st[0].id_gaps, 3u);
  EXPECT_EQ(st[0].driver_lost, GetParam() == Driver::v4l2 ? 3u : 0u);
  EXPECT_EQ(count(0, MemberStatus::lost), 3u);
  EXPECT_EQ(st[0].missing_in_sets, 3u);
  // corrupt: reported by the driver and seen as a gap.
  EXPECT_EQ(st[1].id_gaps, 2u);
  EXPECT_EQ(st[1].driver_lost, 2u);
  EXPECT_EQ(count(1, MemberStatus::lost), 2u);
  // stall of 300 ms, longer than the 100 ms deadline: its sets went out without it (timeout),
  // the 4 frames it held came after them (late), the rest never came (ids skipped).
  EXPECT_EQ(st[2].late, 4u);
  EXPECT_GE(st[2].id_gaps, 20u);
  EXPECT_GE(count(2, MemberStatus::timeout), 20u);
  EXPECT_EQ(st[2].missing_in_sets, count(2, MemberStatus::timeout) + count(2, MemberStatus::lost));
  // disconnect: the sets meanwhile mark it disconnected; it came back with ids starting over
  // (the sim's from 1, a V4L2 device's sequence from 0 at its new STREAMON).
  EXPECT_EQ(st[3].disconnects, 1u);
  EXPECT_EQ(st[3].reconnects, 1u);
  EXPECT_TRUE(st[3].connected);
  EXPECT_GE(count(3, MemberStatus::disconnected), 20u);
  EXPECT_EQ(st[3].id_gaps, 0u);  // its ids start over at 1: a new count, not a gap
  // After the faults every camera is back in every set (but those cut by the stop).
  auto last = cap.sets.rbegin();
  while (last != cap.sets.rend() &&
         std::count(last->status.begin(), last->status.end(), MemberStatus::stopped) > 0) {
    ++last;
  }
  ASSERT_NE(last, cap.sets.rend());
  for (std::size_t c = 0; c < 4; ++c) EXPECT_EQ(last->status[c], MemberStatus::present) << c;
}

// With per-camera clocks the ring estimates each offset from the host timestamps, whose delivery
// delays vary (a loaded machine, a TSan build): the first frames may be refused until the lower
// envelope has settled. The tests judge the sets after the first 100 ms.
constexpr std::size_t kSettlingSets = 10;

/// In its set, or missing only at the take's edges.
bool at_home(MemberStatus s) {
  return s == MemberStatus::present || s == MemberStatus::stopped || s == MemberStatus::not_started;
}

TEST(CaptureSim, ADriftingClockIsEstimatedAndItsFramesStayInTheirSets) {
  config::SimSetup setup;
  // 40 ms ahead and 300 ppm fast: 0.4 ms of slide over the run, inside the 2 ms tolerance.
  setup.cameras.push_back({"cam01", 40.0, 300, 0, 0, {}});
  CaptureRun cap(setup, config_at(100));
  cap.run(130);
  expect_sound(cap, 2'000'000);
  for (std::size_t s = kSettlingSets; s < cap.sets.size(); ++s) {
    for (std::size_t c = 0; c < 4; ++c)
      EXPECT_TRUE(at_home(cap.sets[s].status[c]))
          << "camera " << c << " set " << s << ": " << to_string(cap.sets[s].status[c]);
  }
  // host minus device: -40 ms, plus the exposure and transfer the host timestamps include.
  EXPECT_NEAR(ms_of(cap.stats.cameras[1].clock_offset_ns), -40.0 + 3.0, 3.0);
  EXPECT_NEAR(ms_of(cap.stats.cameras[0].clock_offset_ns), 3.0, 3.0);
}

TEST(CaptureSim, AClockDriftingPastTheToleranceIsRefusedAndCountedNotMixedIn) {
  config::SimSetup setup;
  // 1 % fast: it gains 0.1 ms a frame and leaves the 2 ms tolerance within the run.
  setup.cameras.push_back({"cam02", 0, 10000, 0, 0, {}});
  CaptureRun cap(setup, config_at(100));
  cap.run(150);
  expect_sound(cap, 2'000'000);
  const CameraStats& drifting = cap.stats.cameras[2];
  EXPECT_GT(drifting.missing_in_sets + drifting.rejected, 0u);
  for (std::size_t c : {0u, 1u, 3u}) {
    for (std::size_t s = kSettlingSets; s < cap.sets.size(); ++s) {
      EXPECT_TRUE(at_home(cap.sets[s].status[c]))
          << "camera " << c << " set " << s << ": " << to_string(cap.sets[s].status[c]);
    }
  }
}

TEST(CaptureSim, HardwareTriggeredCamerasAreGroupedByTriggerSequence) {
  drivers::CameraConfig c = config_at(100);
  c.trigger.mode = drivers::TriggerMode::hardware;
  CaptureRun cap({}, c);
  cap.run(80, true);
  expect_sound(cap, 2'000'000);
  EXPECT_GE(cap.sets.size(), 50u);
  EXPECT_EQ(cap.stats.sets_incomplete, 0u);
  for (const SeenSet& s : cap.sets) {
    for (std::size_t k = 0; k < 4; ++k) {
      if (s.status[k] == MemberStatus::present) {
        EXPECT_EQ(s.trigger[k], s.sequence);
      } else {  // the last set may still have been on its way at the stop
        EXPECT_EQ(s.status[k], MemberStatus::stopped);
      }
    }
    EXPECT_EQ(s.skew_ns, 0);
  }
}

TEST(CaptureSim, SoftwareTriggersFromTheSessionReachEveryCamera) {
  drivers::CameraConfig c = config_at(50);
  c.trigger.mode = drivers::TriggerMode::software;
  CaptureRun cap({}, c);
  cap.run(40);  // 0.8 s at 50 Hz
  // Software triggers go out one camera after another from a user-space thread: on a loaded
  // 2-core machine the cameras' exposures of one trigger were seen 5.8 ms apart. The sets are
  // grouped by trigger number, checked below; the skew bound here is a sanity bound.
  expect_sound(cap, 10'000'000);
  EXPECT_GE(cap.sets.size(), 30u);
  EXPECT_EQ(cap.stats.sets_incomplete, 0u);
  EXPECT_EQ(cap.sets.size(), cap.session().triggers_sent());
}

TEST_P(Capture, ACameraConfigurationErrorNamesTheCameraAndTheField) {
  auto rig = make_rig(GetParam(), {}, 2);
  CaptureSettings settings;
  settings.camera = config_at(100);
  settings.camera.gain_db = 40;
  auto session = CaptureSession::create(rig->cameras(), settings);
  ASSERT_FALSE(session);
  EXPECT_EQ(session.error().where,
            GetParam() == Driver::sim ? "sim:cam00: gain_db" : "v4l2:/dev/video0: gain_db");
}

}  // namespace
}  // namespace omnicap::pipeline
