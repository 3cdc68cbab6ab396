// The frame ring driven step by step (the test is the synchronizer thread, time is given), with a
// test producer playing the cameras: grouping by trigger and by timestamp, and every fault the
// issue names - drops, a full hand-off queue, a stall, a camera that disappears and comes back,
// the 16-bit frame-id wrap, a drifting clock, a consumer that falls behind - each checked for
// correct sets and for the loss counted on the camera, the set and the consumer where it
// happened.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <map>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "omnicap/pipeline/frame_ring.h"
#include "pipeline/ring_support.h"

namespace omnicap::pipeline {
namespace {

using testing::emit;
using testing::payload_of;
using testing::set_is_consistent;

constexpr std::int64_t kMs = 1'000'000;
constexpr std::int64_t kPeriod = 33'333'333;

FrameRingConfig triggered(std::size_t cameras, std::uint32_t buffers = 16) {
  FrameRingConfig c;
  for (std::size_t i = 0; i < cameras; ++i) {
    c.cameras.push_back({"cam" + std::to_string(i), buffers, 64, FrameIdSpace::unbounded()});
  }
  c.group_by = GroupBy::trigger_sequence;
  c.clock = ClockDomain::shared;
  c.deadline_ns = 100 * kMs;
  c.queue_capacity = 16;
  c.window = 16;
  c.lossless = {LosslessOptions{"recorder", 64, 64}};
  c.latest = {LatestOptions{"preview", true}};
  return c;
}

std::unique_ptr<FrameRing> make(FrameRingConfig config) {
  auto ring = FrameRing::create(std::move(config));
  EXPECT_TRUE(ring.has_value()) << ring.error().message();
  return std::move(*ring);
}

/// Everything the recorder has now.
std::vector<LosslessConsumer::Delivery> take_all(FrameRing& ring) {
  std::vector<LosslessConsumer::Delivery> out;
  while (auto d = ring.lossless(0).try_pop()) out.push_back(std::move(*d));
  return out;
}

/// Trigger t on every camera in `cameras`, frame id = t + 1, device time t periods.
void trigger_all(FrameRing& ring, std::uint64_t t, std::int64_t now,
                 const std::vector<std::size_t>& cameras) {
  for (std::size_t c : cameras) {
    ASSERT_TRUE(emit(ring, c, t + 1, t, static_cast<std::int64_t>(t) * kPeriod, now, t));
  }
}

std::vector<std::size_t> all_of(const FrameRing& ring) {
  std::vector<std::size_t> v(ring.camera_count());
  for (std::size_t i = 0; i < v.size(); ++i) v[i] = i;
  return v;
}

TEST(FrameRing, TriggeredSetsCompleteInOrderWhateverTheArrivalOrder) {
  auto ring = make(triggered(4, 64));  // the recorder keeps all 30 sets until the end
  std::mt19937 rng(5);
  // Each camera delivers triggers 0..29 in order, but the cameras interleave at random.
  std::vector<std::uint64_t> next(4, 0);
  std::int64_t now = 0;
  for (int left = 4 * 30; left > 0; --left) {
    std::size_t c;
    do c = rng() % 4;
    while (next[c] == 30);
    ASSERT_TRUE(emit(*ring, c, next[c] + 1, next[c], static_cast<std::int64_t>(next[c]) * kPeriod,
                     now, next[c]));
    ++next[c];
    if (rng() % 3 == 0) ring->step(now += kMs);
  }
  ring->step(now);
  const auto got = take_all(*ring);
  ASSERT_EQ(got.size(), 30u);
  for (std::uint64_t k = 0; k < 30; ++k) {
    const RigFrameSet& s = *got[k].set;
    EXPECT_EQ(s.sequence(), k);
    EXPECT_TRUE(s.complete());
    EXPECT_TRUE(set_is_consistent(s, k));
    EXPECT_EQ(s.skew_ns(), 0);
    EXPECT_EQ(got[k].lost_before, 0u);
  }
  // The preview gets the newest complete one; the 29 before it were skipped, counted.
  const auto newest = ring->latest(0).take();
  ASSERT_TRUE(newest.has_value());
  EXPECT_EQ((*newest)->sequence(), 29u);
  EXPECT_FALSE(ring->latest(0).take().has_value());
  const RingStats st = ring->stats();
  EXPECT_EQ(st.sets_complete, 30u);
  EXPECT_EQ(st.sets_incomplete, 0u);
  EXPECT_EQ(st.consumers[1].skipped, 29u);
  EXPECT_EQ(st.consumers[1].offered, 30u);
  EXPECT_EQ(st.consumers[1].delivered, 1u);
  for (const CameraStats& c : st.cameras) {
    EXPECT_EQ(c.frames, 30u);
    EXPECT_EQ(c.in_sets, 30u);
    EXPECT_EQ(c.id_gaps + c.overflow + c.late + c.rejected + c.missing_in_sets, 0u);
  }
}

TEST(FrameRing, DroppedFramesAreCountedOnTheirCameraAndMarkedLostInTheirSets) {
  auto ring = make(triggered(4, 32));
  std::int64_t now = 0;
  for (std::uint64_t t = 0; t < 20; ++t) {
    for (std::size_t c = 0; c < 4; ++c) {
      if (c == 2 && t >= 10 && t <= 12) continue;  // camera 2 loses triggers 10..12 upstream
      ASSERT_TRUE(emit(*ring, c, t + 1, t, static_cast<std::int64_t>(t) * kPeriod, now, t));
    }
    ring->step(now += kMs);  // no time passes beyond the deadline: nothing times out
  }
  const auto got = take_all(*ring);
  ASSERT_EQ(got.size(), 20u) << "sets with a known loss go out at once, without a deadline";
  for (std::uint64_t k = 0; k < 20; ++k) {
    const RigFrameSet& s = *got[k].set;
    EXPECT_EQ(s.sequence(), k);
    EXPECT_TRUE(set_is_consistent(s, k));
    const bool hole = k >= 10 && k <= 12;
    EXPECT_EQ(s.complete(), !hole) << k;
    EXPECT_EQ(s[2].status, hole ? MemberStatus::lost : MemberStatus::present) << k;
  }
  const RingStats st = ring->stats();
  EXPECT_EQ(st.sets_incomplete, 3u);
  EXPECT_EQ(st.cameras[2].id_gaps, 3u);
  EXPECT_EQ(st.cameras[2].missing_in_sets, 3u);
  EXPECT_EQ(st.cameras[2].in_sets, 17u);
  for (std::size_t c : {0u, 1u, 3u}) {
    EXPECT_EQ(st.cameras[c].id_gaps, 0u);
    EXPECT_EQ(st.cameras[c].missing_in_sets, 0u);
  }
}

TEST(FrameRing, AFullHandOffQueueDropsCountedAsOverflow) {
  FrameRingConfig config = triggered(3, 32);
  config.queue_capacity = 4;
  auto ring = make(config);
  std::int64_t now = 0;
  // Camera 1 delivers triggers 0..9 before the synchronizer runs: its queue holds 4.
  for (std::uint64_t t = 0; t < 10; ++t) {
    ASSERT_TRUE(emit(*ring, 1, t + 1, t, 0, now, t));
  }
  EXPECT_EQ(ring->stats().cameras[1].overflow, 6u);
  EXPECT_EQ(ring->pool(1).in_use(), 4u) << "dropped frames gave their buffers back";
  for (std::uint64_t t = 0; t < 12; ++t) {
    trigger_all(*ring, t, now, {0, 2});
    ring->step(now += kMs);
  }
  for (std::uint64_t t = 10; t < 12; ++t) {
    ASSERT_TRUE(emit(*ring, 1, t + 1, t, 0, now, t));
  }
  ring->step(now += kMs);
  const auto got = take_all(*ring);
  ASSERT_EQ(got.size(), 12u);
  for (std::uint64_t k = 0; k < 12; ++k) {
    EXPECT_TRUE(set_is_consistent(*got[k].set, k));
    const MemberStatus want = k >= 4 && k < 10 ? MemberStatus::overflow : MemberStatus::present;
    EXPECT_EQ((*got[k].set)[1].status, want) << k;
  }
  const RingStats st = ring->stats();
  EXPECT_EQ(st.cameras[1].overflow, 6u);
  EXPECT_EQ(st.cameras[1].id_gaps, 0u) << "the camera lost nothing: the hand-off did";
  EXPECT_EQ(st.cameras[1].missing_in_sets, 6u);
}

TEST(FrameRing, AStalledCameraTimesOutItsSetsAndItsLateFramesAreCounted) {
  auto ring = make(triggered(4));
  std::int64_t now = 0;
  for (std::uint64_t t = 0; t < 5; ++t) trigger_all(*ring, t, now, all_of(*ring));
  // Camera 3 stalls for triggers 5..9.
  for (std::uint64_t t = 5; t < 10; ++t) trigger_all(*ring, t, now, {0, 1, 2});
  ring->step(now += kMs);
  EXPECT_EQ(take_all(*ring).size(), 5u) << "sets 5..9 wait for camera 3";
  ring->step(now += 99 * kMs);
  EXPECT_EQ(take_all(*ring).size(), 0u) << "...until their deadline";
  ring->step(now += 2 * kMs);
  auto got = take_all(*ring);
  ASSERT_EQ(got.size(), 5u);
  for (std::uint64_t k = 0; k < 5; ++k) {
    EXPECT_EQ(got[k].set->sequence(), 5 + k);
    EXPECT_EQ((*got[k].set)[3].status, MemberStatus::timeout);
    EXPECT_TRUE(set_is_consistent(*got[k].set, 5 + k));
  }
  // Camera 3's stalled frames arrive now: too late, released and counted.
  for (std::uint64_t t = 5; t < 10; ++t) trigger_all(*ring, t, now, {3});
  for (std::uint64_t t = 10; t < 15; ++t) trigger_all(*ring, t, now, all_of(*ring));
  ring->step(now += kMs);
  got = take_all(*ring);
  ASSERT_EQ(got.size(), 5u);
  for (std::uint64_t k = 0; k < 5; ++k) {
    EXPECT_TRUE(got[k].set->complete());
    EXPECT_TRUE(set_is_consistent(*got[k].set, 10 + k));
  }
  const RingStats st = ring->stats();
  EXPECT_EQ(st.cameras[3].late, 5u);
  EXPECT_EQ(st.cameras[3].missing_in_sets, 5u);
  EXPECT_EQ(st.cameras[3].id_gaps, 0u);
  EXPECT_EQ(st.sets_incomplete, 5u);
  got.clear();
  (void)ring->latest(0).take();
  EXPECT_EQ(ring->pool(3).in_use(), 0u) << "late frames gave their buffers back";
}

TEST(FrameRing, ACameraThatDisappearsAndComesBack) {
  FrameRingConfig config = triggered(3);
  for (auto& c : config.cameras) c.frame_ids = FrameIdSpace::gige_vision();
  auto ring = make(config);
  std::int64_t now = 0;
  auto frame = [&](std::size_t c, std::uint64_t id, std::uint64_t t) {
    ASSERT_TRUE(emit(*ring, c, id, t, 0, now, t));
  };
  for (std::uint64_t t = 0; t < 5; ++t) {
    for (std::size_t c = 0; c < 3; ++c) frame(c, 100 + t, t);
  }
  ring->step(now += kMs);
  ring->port(1).on_error({true, "aravis:Fake_1: control lost"});
  EXPECT_FALSE(ring->port(1).connected());
  for (std::uint64_t t = 5; t < 10; ++t) {
    frame(0, 100 + t, t);
    frame(2, 100 + t, t);
  }
  ring->step(now += kMs);
  auto got = take_all(*ring);
  ASSERT_EQ(got.size(), 10u) << "sets do not wait for a disconnected camera";
  for (std::uint64_t k = 5; k < 10; ++k) {
    EXPECT_EQ((*got[k].set)[1].status, MemberStatus::disconnected) << k;
    EXPECT_TRUE(set_is_consistent(*got[k].set, k));
  }
  // Back, with its frame ids starting over (a rebooted camera): no gap counted for that.
  ring->port(1).on_back();
  EXPECT_TRUE(ring->port(1).connected());
  for (std::uint64_t t = 10; t < 15; ++t) {
    frame(0, 100 + t, t);
    frame(1, 1 + (t - 10), t);
    frame(2, 100 + t, t);
  }
  ring->step(now += kMs);
  got = take_all(*ring);
  ASSERT_EQ(got.size(), 5u);
  for (const auto& d : got) {
    EXPECT_TRUE(d.set->complete());
    EXPECT_TRUE(set_is_consistent(*d.set, d.set->sequence()));
  }
  const RingStats st = ring->stats();
  EXPECT_EQ(st.cameras[1].disconnects, 1u);
  EXPECT_EQ(st.cameras[1].reconnects, 1u);
  EXPECT_EQ(st.cameras[1].id_gaps, 0u);
  EXPECT_EQ(st.cameras[1].missing_in_sets, 5u);
  EXPECT_EQ(st.cameras[1].last_error, "aravis:Fake_1: control lost");
  EXPECT_EQ(st.sets_incomplete, 5u);
}

TEST(FrameRing, GigEVisionIdsWrapWithoutFalseDrops) {
  FrameRingConfig config = triggered(2);
  for (auto& c : config.cameras) c.frame_ids = FrameIdSpace::gige_vision();
  auto ring = make(config);
  std::int64_t now = 0;
  // Aravis' fake camera: ids from 65400, 65535 -> 1. Camera 1 loses the frame with id 65535.
  std::uint64_t id = 65400;
  std::map<std::uint64_t, MemberStatus> camera1;  // set -> camera 1's status in it
  auto collect = [&] {
    for (const auto& d : take_all(*ring)) camera1[d.set->sequence()] = (*d.set)[1].status;
  };
  for (std::uint64_t t = 0; t < 300; ++t) {
    ASSERT_TRUE(emit(*ring, 0, id, t, 0, now, t));
    if (id != 65535) {
      ASSERT_TRUE(emit(*ring, 1, id, t, 0, now, t));
    }
    id = id == 65535 ? 1 : id + 1;
    if (t % 8 == 0) {
      ring->step(now += kMs);
      collect();
    }
  }
  ring->step(now += kMs);
  collect();
  ASSERT_EQ(camera1.size(), 300u);
  const RingStats st = ring->stats();
  EXPECT_EQ(st.cameras[0].id_gaps, 0u);
  EXPECT_EQ(st.cameras[1].id_gaps, 1u);
  EXPECT_EQ(st.sets_incomplete, 1u);
  EXPECT_EQ(camera1[135], MemberStatus::lost);  // 65400 + 135 = 65535
}

TEST(FrameRing, ALosslessConsumerThatFallsBehindLosesWholeSetsCountedAndTold) {
  FrameRingConfig config = triggered(3, 64);
  config.lossless = {LosslessOptions{"recorder", 2, 3}};
  config.window = 32;
  auto ring = make(config);
  std::int64_t now = 0;
  for (std::uint64_t t = 0; t < 10; ++t) trigger_all(*ring, t, now, all_of(*ring));
  ring->step(now += kMs);
  RingStats st = ring->stats();
  EXPECT_EQ(st.consumers[0].overflow_sets, 5u) << "queue 2 + backlog 3 held, 5 dropped";
  EXPECT_EQ(st.consumers[0].backlog_high_water, 3u);
  // The consumer wakes up: it gets 0..4 in order, complete.
  std::vector<LosslessConsumer::Delivery> got = take_all(*ring);
  ring->step(now += kMs);  // the backlog moves into the queue as room appears
  for (auto& d : take_all(*ring)) got.push_back(std::move(d));
  ring->step(now += kMs);
  for (auto& d : take_all(*ring)) got.push_back(std::move(d));
  ASSERT_EQ(got.size(), 5u);
  for (std::uint64_t k = 0; k < 5; ++k) {
    EXPECT_EQ(got[k].set->sequence(), k);
    EXPECT_TRUE(got[k].set->complete());
    EXPECT_EQ(got[k].lost_before, 0u);
  }
  // The next set it gets tells it that 5 sets (5..9) were lost right before.
  trigger_all(*ring, 10, now, all_of(*ring));
  ring->step(now += kMs);
  auto next = ring->lossless(0).try_pop();
  ASSERT_TRUE(next.has_value());
  EXPECT_EQ(next->set->sequence(), 10u);
  EXPECT_EQ(next->lost_before, 5u);
  EXPECT_TRUE(set_is_consistent(*next->set, 10));
  st = ring->stats();
  EXPECT_EQ(st.sets_complete, 11u) << "the ring itself lost nothing";
  EXPECT_EQ(st.consumers[0].delivered, 6u);
}

TEST(FrameRing, LatestOnlyOffersOnlyCompleteSetsByDefault) {
  auto ring = make(triggered(2));
  std::int64_t now = 0;
  trigger_all(*ring, 0, now, {0, 1});
  trigger_all(*ring, 1, now, {0});
  ring->step(now += kMs);
  ring->step(now += 200 * kMs);  // set 1 times out, incomplete
  const RingStats st = ring->stats();
  EXPECT_EQ(st.consumers[1].incomplete_skipped, 1u);
  auto s = ring->latest(0).take();
  ASSERT_TRUE(s.has_value());
  EXPECT_EQ((*s)->sequence(), 0u);
  EXPECT_EQ(take_all(*ring).size(), 2u) << "the recorder gets both";
}

TEST(FrameRing, AFrameBeyondTheWindowForcesTheOldestSetsOut) {
  FrameRingConfig config = triggered(2, 64);
  config.window = 4;
  auto ring = make(config);
  std::int64_t now = 0;
  for (std::uint64_t t = 0; t < 10; ++t) trigger_all(*ring, t, now, {0});  // camera 1 silent
  ring->step(now += kMs);
  const auto got = take_all(*ring);
  ASSERT_EQ(got.size(), 6u) << "10 sets through a window of 4: 6 forced out";
  for (std::uint64_t k = 0; k < 6; ++k) {
    EXPECT_EQ(got[k].set->sequence(), k);
    EXPECT_EQ((*got[k].set)[1].status, MemberStatus::timeout);
  }
  const RingStats st = ring->stats();
  EXPECT_EQ(st.sets_forced, 6u);
  EXPECT_EQ(st.open_sets, 4u);
  EXPECT_EQ(st.open_sets_high_water, 4u);
}

TEST(FrameRing, TriggeredSkewBeyondTheToleranceIsFlagged) {
  FrameRingConfig config = triggered(3);
  config.tolerance_ns = 2 * kMs;
  auto ring = make(config);
  std::int64_t now = 0;
  for (std::uint64_t t = 0; t < 4; ++t) {
    for (std::size_t c = 0; c < 3; ++c) {
      // Camera 2 exposes 1 ms late on even triggers, 3 ms late on odd ones.
      const std::int64_t late = c == 2 ? (t % 2 == 0 ? 1 : 3) * kMs : 0;
      ASSERT_TRUE(emit(*ring, c, t + 1, t, static_cast<std::int64_t>(t) * kPeriod + late, now, t));
    }
  }
  ring->step(now += kMs);
  const auto got = take_all(*ring);
  ASSERT_EQ(got.size(), 4u);
  for (std::uint64_t k = 0; k < 4; ++k) {
    EXPECT_EQ(got[k].set->skew_ns(), (k % 2 == 0 ? 1 : 3) * kMs);
    EXPECT_EQ(got[k].set->skew_exceeded(), k % 2 == 1);
  }
  const RingStats st = ring->stats();
  EXPECT_EQ(st.sets_skew_exceeded, 2u);
  EXPECT_EQ(st.skew_max_ns, 3 * kMs);
  EXPECT_GE(st.skew_p50_ns, 1 * kMs);
  EXPECT_LE(st.skew_p50_ns, 1 * kMs * 9 / 8);
}

/// Free-running cameras: each with its own clock (own epoch, own rate), exposing at 30 fps with
/// a little phase jitter, arriving with jittered latency in a random order.
struct FreeRunningRig {
  struct Camera {
    std::int64_t epoch_ns;
    double rate;            // device seconds per true second
    std::int64_t phase_ns;  // exposure offset from the rig's nominal instant
  };
  std::vector<Camera> cameras;
  std::mt19937 rng{17};

  explicit FreeRunningRig(std::size_t n, double ppm) {
    std::uniform_int_distribution<std::int64_t> epoch(0, 1'000'000'000'000);
    for (std::size_t i = 0; i < n; ++i) {
      const double sign = i % 2 == 0 ? 1 : -1;
      cameras.push_back({epoch(rng), 1 + sign * ppm * 1e-6 * static_cast<double>(i + 1) / n,
                         static_cast<std::int64_t>(i) * 50'000});
    }
  }
  /// Device and host timestamps of camera c's exposure k.
  std::pair<std::int64_t, std::int64_t> times(std::size_t c, std::uint64_t k,
                                              std::int64_t start_ns) {
    std::uniform_int_distribution<std::int64_t> jitter(-100'000, 100'000);
    std::uniform_int_distribution<std::int64_t> latency(500'000, 3'000'000);
    const std::int64_t true_ns =
        start_ns + static_cast<std::int64_t>(k) * kPeriod + cameras[c].phase_ns + jitter(rng);
    const auto device = cameras[c].epoch_ns +
                        static_cast<std::int64_t>(static_cast<double>(true_ns) * cameras[c].rate);
    return {device, true_ns + latency(rng)};
  }
};

FrameRingConfig free_running(std::size_t cameras) {
  FrameRingConfig c = triggered(cameras, 32);
  c.group_by = GroupBy::timestamp;
  c.clock = ClockDomain::per_camera;
  c.frame_period_ns = kPeriod;
  c.tolerance_ns = 5 * kMs;
  c.deadline_ns = 100 * kMs;
  return c;
}

TEST(FrameRing, FreeRunningCamerasWithDriftingClocksGroupByTimestamp) {
  constexpr std::size_t kCameras = 6;
  constexpr std::uint64_t kFrames = 900;  // 30 s at 30 fps: 300 ppm is 9 ms of drift
  auto ring = make(free_running(kCameras));
  FreeRunningRig rig(kCameras, 300);
  const std::int64_t start = 5'000'000'000;
  std::uint64_t checked = 0;
  std::uint64_t complete = 0;
  for (std::uint64_t k = 0; k < kFrames; ++k) {
    for (std::size_t c = 0; c < kCameras; ++c) {
      const auto [device, host] = rig.times(c, k, start);
      ASSERT_TRUE(emit(*ring, c, k + 1, std::nullopt, device, host, k));
    }
    ring->step(start + static_cast<std::int64_t>(k) * kPeriod);
    for (auto& d : take_all(*ring)) {
      const RigFrameSet& s = *d.set;
      // Whatever the grid calls it, a set holds one exposure: find it from a present frame.
      std::optional<std::uint64_t> exposure;
      for (const SetMember& m : s.members()) {
        if (m.status == MemberStatus::present) exposure = payload_of(m).exposure;
      }
      ASSERT_TRUE(exposure.has_value());
      EXPECT_TRUE(set_is_consistent(s, *exposure)) << "a set mixed exposures";
      EXPECT_EQ(s.sequence(), *exposure) << "the grid slips against the cameras";
      ++checked;
      complete += s.complete() ? 1 : 0;
    }
  }
  ring->finish(start + static_cast<std::int64_t>(kFrames + 10) * kPeriod);
  checked += take_all(*ring).size();
  EXPECT_EQ(checked, kFrames);
  EXPECT_GE(complete, kFrames - 5) << "only the first sets may miss a camera";
  const RingStats st = ring->stats();
  EXPECT_LT(st.skew_p99_ns, 3 * kMs) << "p50 " << st.skew_p50_ns << " max " << st.skew_max_ns;
  for (const CameraStats& c : st.cameras) {
    EXPECT_EQ(c.id_gaps, 0u);
    EXPECT_LE(c.rejected + c.late, 2u) << c.id;
  }
}

// The very first frame can come late (the host was busy): its clock-offset sample, and so its
// rig time, is then a few ms too late, and the estimate drops back at the next frames. The
// timestamp grid must not stay anchored to that one late time, or every later frame of every
// camera sits those ms off its slot (here beyond the 2 ms tolerance: the whole take rejected).
TEST(FrameRing, AFirstFrameThatArrivedLateDoesNotShiftTheGridForTheWholeTake) {
  FrameRingConfig config = free_running(2);
  config.tolerance_ns = 2 * kMs;
  auto ring = make(config);
  const std::int64_t start = 2'000'000'000;
  constexpr std::int64_t kLatency = kMs;  // exposure to host timestamp, normally
  constexpr std::uint64_t kFrames = 40;
  std::size_t sets = 0;
  std::size_t complete = 0;
  auto count_published = [&] {
    for (const auto& d : take_all(*ring)) {
      ++sets;
      complete += d.set->complete() ? 1 : 0;
    }
  };
  for (std::uint64_t k = 0; k < kFrames; ++k) {
    const std::int64_t exposure = start + static_cast<std::int64_t>(k) * kPeriod;
    for (std::size_t c = 0; c < 2; ++c) {
      const std::int64_t device = exposure + static_cast<std::int64_t>(c) * 40 * kMs;  // c's clock
      const std::int64_t late = (k == 0 && c == 0) ? 6 * kMs : 0;
      ASSERT_TRUE(emit(*ring, c, k + 1, std::nullopt, device, exposure + kLatency + late, k));
    }
    ring->step(exposure + 2 * kLatency);
    count_published();
  }
  ring->finish(start + static_cast<std::int64_t>(kFrames + 10) * kPeriod);
  count_published();
  EXPECT_GE(complete, kFrames - 2) << sets << " sets";
  const RingStats stats = ring->stats();  // a range-for over a temporary's member dangles
  for (const CameraStats& c : stats.cameras) {
    EXPECT_LE(c.rejected + c.late, 2u) << c.id;
  }
}

// A camera off its slot (a bad clock) is refused set after set; when a set holds nothing but its
// refused frame (the others' frames for it lost, or late on a loaded host), the grid stays with
// the rest of the rig: the other cameras are in every set after it, the bad one still refused.
TEST(FrameRing, ASetHoldingOnlyARefusedFrameDoesNotMoveTheGrid) {
  FrameRingConfig config = free_running(4);
  config.clock = ClockDomain::shared;
  config.tolerance_ns = 2 * kMs;
  auto ring = make(config);
  const std::int64_t start = 1'000'000'000;
  constexpr std::uint64_t kFrames = 30;
  constexpr std::uint64_t kAlone = 10;  // the set only camera 2 delivers to
  for (std::uint64_t k = 0; k < kFrames; ++k) {
    const std::int64_t t = start + static_cast<std::int64_t>(k) * kPeriod;
    for (std::size_t c = 0; c < 4; ++c) {
      if (k == kAlone && c != 2) continue;
      // Camera 2 exposes 12 ms after the others: off its slot, within none.
      const std::int64_t device = t + (c == 2 ? 12 * kMs : 0);
      ASSERT_TRUE(emit(*ring, c, k + 1, std::nullopt, device, device + kMs, k));
    }
    ring->step(t + 2 * kMs);
  }
  ring->finish(start + static_cast<std::int64_t>(kFrames + 10) * kPeriod);
  const auto got = take_all(*ring);
  ASSERT_EQ(got.size(), kFrames);
  EXPECT_EQ((*got[kAlone].set)[2].status, MemberStatus::rejected);
  for (std::uint64_t k = 0; k < kFrames; ++k) {
    for (std::size_t c : {0U, 1U, 3U}) {
      if (k == kAlone) continue;
      EXPECT_EQ((*got[k].set)[c].status, MemberStatus::present) << "camera " << c << " set " << k;
    }
    EXPECT_EQ((*got[k].set)[2].status, MemberStatus::rejected) << "camera 2 set " << k;
  }
}

TEST(FrameRing, AFrameOutsideTheTimestampToleranceIsRejected) {
  FrameRingConfig config = free_running(2);
  config.clock = ClockDomain::shared;
  config.tolerance_ns = 2 * kMs;
  auto ring = make(config);
  const std::int64_t start = 1'000'000'000;
  for (std::uint64_t k = 0; k < 10; ++k) {
    const std::int64_t t = start + static_cast<std::int64_t>(k) * kPeriod;
    ASSERT_TRUE(emit(*ring, 0, k + 1, std::nullopt, t, t, k));
    // Camera 1's frame 5 is 10 ms off: between two slots.
    ASSERT_TRUE(emit(*ring, 1, k + 1, std::nullopt, t + (k == 5 ? 10 * kMs : 0), t, k));
  }
  ring->finish(start + 20 * kPeriod);
  const auto got = take_all(*ring);
  ASSERT_EQ(got.size(), 10u);
  EXPECT_EQ((*got[5].set)[1].status, MemberStatus::rejected);
  EXPECT_EQ(ring->stats().cameras[1].rejected, 1u);
  EXPECT_EQ(ring->stats().sets_incomplete, 1u);
}

// A camera whose clock runs fast delivers two frames into one slot now and then: the second is
// a duplicate, counted once as that (not also as rejected), so that every frame a camera sent is
// in exactly one count (frames = in_sets + late + rejected + duplicates + overflow).
TEST(FrameRing, ASecondFrameForTheSameSetIsCountedOnceAsADuplicate) {
  FrameRingConfig config = free_running(2);
  config.clock = ClockDomain::shared;
  config.tolerance_ns = 2 * kMs;
  auto ring = make(config);
  const std::int64_t start = 1'000'000'000;
  for (std::uint64_t k = 0; k < 10; ++k) {
    const std::int64_t t = start + static_cast<std::int64_t>(k) * kPeriod;
    ASSERT_TRUE(emit(*ring, 0, k + 1, std::nullopt, t, t, k));
    ASSERT_TRUE(emit(*ring, 1, k + 1, std::nullopt, t, t, k));
    // Camera 1 sends a second frame 1 ms after its frame 4: the same slot, within tolerance.
    if (k == 4) {
      ASSERT_TRUE(emit(*ring, 1, 100, std::nullopt, t + kMs, t + kMs, 99));
    }
  }
  ring->finish(start + 20 * kPeriod);
  const auto got = take_all(*ring);
  ASSERT_EQ(got.size(), 10u);
  EXPECT_TRUE(set_is_consistent(*got[4].set, 4));  // the first frame stays
  const RingStats stats = ring->stats();
  const CameraStats& c = stats.cameras[1];
  EXPECT_EQ(c.duplicates, 1u);
  EXPECT_EQ(c.rejected, 0u);
  EXPECT_EQ(c.frames, 11u);
  EXPECT_EQ(c.frames, c.in_sets + c.late + c.rejected + c.duplicates + c.overflow);
}

TEST(FrameRing, NoFreeBufferIsBackPressureCountedAtTheCamera) {
  auto ring = make(triggered(2, 4));
  std::int64_t now = 0;
  std::vector<LosslessConsumer::Delivery> held;  // a consumer that keeps every set
  std::uint64_t lost = 0;
  for (std::uint64_t t = 0; t < 8; ++t) {
    for (std::size_t c = 0; c < 2; ++c) {
      if (!emit(*ring, c, t + 1, t, 0, now, t)) ++lost;
    }
    ring->step(now += kMs);
    for (auto& d : take_all(*ring)) held.push_back(std::move(d));
  }
  EXPECT_EQ(held.size(), 4u);
  EXPECT_EQ(lost, 8u);
  const RingStats st = ring->stats();
  for (const CameraStats& c : st.cameras) {
    EXPECT_EQ(c.pool_exhausted, 4u);
    EXPECT_EQ(c.driver_lost_no_buffer, 4u);
    EXPECT_EQ(c.buffers_in_use, 4u);
    EXPECT_EQ(c.buffers_high_water, 4u);
  }
  held.clear();
  (void)ring->latest(0).take();  // the preview's mailbox held the newest
  EXPECT_EQ(ring->stats().cameras[0].buffers_in_use, 0u);
}

TEST(FrameRing, ConfigErrorsNameTheField) {
  FrameRingConfig c = triggered(3);
  c.cameras[2].buffer_bytes = 0;
  EXPECT_EQ(FrameRing::create(c).error().message(), "cameras[2].buffer_bytes: must be positive");
  c = triggered(3);
  c.cameras[1].buffers = 0;
  EXPECT_EQ(FrameRing::create(c).error().message(), "cameras[1].buffers: 0 is outside 1..65536");
  c = triggered(3);
  c.window = 0;
  EXPECT_EQ(FrameRing::create(c).error().message(), "window: 0 is outside 1..65536");
  c = triggered(0);
  EXPECT_EQ(FrameRing::create(c).error().message(), "cameras: a ring needs at least one camera");
  c = triggered(1);
  c.deadline_ns = 0;
  EXPECT_EQ(FrameRing::create(c).error().message(), "deadline_ns: must be positive");
}

}  // namespace
}  // namespace omnicap::pipeline

namespace omnicap::pipeline {
namespace {

/// Triggers 0..9 from cameras 0 and 1, and from camera 2 from `camera2_from` on (never when
/// past 9); the take started at 1.5 frame periods; returns the statuses of camera 2 per set.
std::vector<MemberStatus> take_with_a_late_camera(std::uint64_t camera2_from, RingStats& st) {
  auto ring = make(triggered(3));
  ring->mark_take_start(kPeriod * 3 / 2);
  for (std::uint64_t t = 0; t < 10; ++t) {
    const auto now = static_cast<std::int64_t>(t) * kPeriod;
    trigger_all(
        *ring, t, now,
        t >= camera2_from ? std::vector<std::size_t>{0, 1, 2} : std::vector<std::size_t>{0, 1});
    ring->step(now);
  }
  ring->step(20 * kPeriod);  // every deadline has passed
  ring->finish(20 * kPeriod);
  std::vector<MemberStatus> out;
  for (const auto& d : take_all(*ring)) out.push_back((*d.set)[2].status);
  st = ring->stats();
  return out;
}

/// Camera 2 missed sets 0 and 1 because it had not started yet: the take's start, not a loss.
void expect_two_sets_cut_at_start(const std::vector<MemberStatus>& status, const RingStats& st) {
  ASSERT_GE(status.size(), 3u);
  EXPECT_EQ(status[0], MemberStatus::not_started);
  EXPECT_EQ(status[1], MemberStatus::not_started);
  EXPECT_EQ(status[2], MemberStatus::present);
  EXPECT_EQ(st.sets_cut_at_start, 2u);
  EXPECT_EQ(st.sets_incomplete, 0u);
  EXPECT_EQ(st.cameras[2].edge_sets, 2u);
  EXPECT_EQ(st.cameras[2].missing_in_sets, 0u);
}

TEST(FrameRing, SetsBeforeACameraFirstStreamedAreTheTakesStartNotALoss) {
  RingStats st;
  const auto status = take_with_a_late_camera(2, st);
  ASSERT_EQ(status.size(), 10u);
  expect_two_sets_cut_at_start(status, st);
}

TEST(FrameRing, ACameraThatNeverStartsIsMissingOnceTheTakeStartIsADeadlinePast) {
  RingStats st;
  const auto status = take_with_a_late_camera(99, st);
  ASSERT_EQ(status.size(), 10u);
  // Take start 1.5 periods + the 100 ms deadline = 4.5 periods: sets 0..4 are its start.
  for (std::size_t k = 0; k < 10; ++k) {
    EXPECT_EQ(status[k], k <= 4 ? MemberStatus::not_started : MemberStatus::timeout) << k;
  }
  EXPECT_EQ(st.sets_cut_at_start, 5u);
  EXPECT_EQ(st.sets_incomplete, 5u);
  EXPECT_EQ(st.cameras[2].missing_in_sets, 5u);
}

/// Cameras 0 and 1 stream from trigger 0 and camera 2 from trigger 2, and the sets before it are
/// published (camera 2's first frame accounts for them) before the starting thread marks the take
/// start, as on a loaded host (CI, TSan: the capture test saw it). Returns camera 2's statuses.
std::vector<MemberStatus> sets_published_before_the_start_is_marked(bool marked_starting,
                                                                    RingStats& st) {
  auto ring = make(triggered(3));
  if (marked_starting) ring->mark_take_starting();
  for (std::uint64_t t = 0; t < 4; ++t) {
    const auto now = static_cast<std::int64_t>(t) * kPeriod;
    trigger_all(*ring, t, now,
                t >= 2 ? std::vector<std::size_t>{0, 1, 2} : std::vector<std::size_t>{0, 1});
    ring->step(now);
  }
  std::vector<MemberStatus> out;
  for (const auto& d : take_all(*ring)) out.push_back((*d.set)[2].status);
  ring->mark_take_start(4 * kPeriod);  // the starting thread gets to it only now
  ring->finish(4 * kPeriod);
  st = ring->stats();
  return out;
}

TEST(FrameRing, SetsPublishedWhileTheCamerasAreStillStartingAreTheTakesStart) {
  RingStats st;
  const auto status = sets_published_before_the_start_is_marked(true, st);
  ASSERT_EQ(status.size(), 4u);  // all four were decided before the mark
  expect_two_sets_cut_at_start(status, st);

  // Without the starting mark the ring cannot tell those sets from losses: the race the mark
  // closes (CaptureSession::start sets it before it starts the first camera).
  const auto unmarked = sets_published_before_the_start_is_marked(false, st);
  ASSERT_EQ(unmarked.size(), 4u);
  EXPECT_EQ(unmarked[0], MemberStatus::skipped);
  EXPECT_EQ(st.sets_incomplete, 2u);
}

TEST(FrameRing, SetsStillOpenAtTheEndAreCutByTheStopNotIncomplete) {
  auto ring = make(triggered(2));
  trigger_all(*ring, 0, 0, {0, 1});
  trigger_all(*ring, 1, kPeriod, {0});  // camera 1's frame 1 was still on its way at the stop
  ring->finish(kPeriod);
  const auto got = take_all(*ring);
  ASSERT_EQ(got.size(), 2u);
  EXPECT_EQ((*got[1].set)[1].status, MemberStatus::stopped);
  EXPECT_EQ(ring->stats().sets_cut_at_stop, 1u);
  EXPECT_EQ(ring->stats().sets_incomplete, 0u);
}

}  // namespace
}  // namespace omnicap::pipeline
