// The frame ring on its own thread with real concurrency: 16 producer threads with randomized
// timing, two lossless and two latest-only consumers on threads of their own.
//  - Clean run: every frame delivered exactly once, in order, to each lossless consumer, in its
//    right set (the payload says camera and exposure), sets never mixed, nothing lost anywhere;
//    memory bounded (every queue, pool and the set pool within its size, all buffers back).
//  - Chaos run: producers drop frames at random, one disappears and comes back, one stalls;
//    every set is still correct and every missing frame is marked with the reason the producer
//    caused and counted on its camera.
// Sized to run in a few seconds at -O2 on 2 cores and within the suite's time under TSan.

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <mutex>
#include <random>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "omnicap/pipeline/frame_ring.h"
#include "pipeline/ring_support.h"

namespace omnicap::pipeline {
namespace {

using testing::emit;
using testing::set_is_consistent;

constexpr std::size_t kCameras = 16;
constexpr std::int64_t kPeriod = 33'333'333;

FrameRingConfig stress_config(std::uint32_t buffers) {
  FrameRingConfig c;
  for (std::size_t i = 0; i < kCameras; ++i) {
    // Half the cameras count like GigE Vision and cross the 16-bit wrap during the run.
    c.cameras.push_back({"cam" + std::to_string(i), buffers, 64,
                         i % 2 == 0 ? FrameIdSpace::gige_vision() : FrameIdSpace::unbounded()});
  }
  c.group_by = GroupBy::trigger_sequence;
  c.clock = ClockDomain::shared;
  c.deadline_ns = 20'000'000'000;  // no set times out, even under TSan on a busy machine
  c.queue_capacity = 32;
  c.window = 64;
  c.lossless = {LosslessOptions{"recorder-a", 8, 64}, LosslessOptions{"recorder-b", 4, 64}};
  c.latest = {LatestOptions{"preview", true}, LatestOptions{"monitor", false}};
  return c;
}

std::uint64_t first_id(std::size_t camera) {
  return camera % 2 == 0 ? 65000 : 1;
}
std::uint64_t next_id(std::size_t camera, std::uint64_t id) {
  return camera % 2 == 0 && id == 65535 ? 1 : id + 1;
}

/// Sometimes nothing, sometimes a yield, sometimes a short sleep.
void random_pause(std::mt19937& rng) {
  const unsigned r = rng() % 64;
  if (r < 4) {
    std::this_thread::sleep_for(std::chrono::microseconds(rng() % 300));
  } else if (r < 16) {
    std::this_thread::yield();
  }
}

/// A producer that waits for a free buffer (back-pressure) instead of losing the frame.
void emit_waiting(FrameRing& ring, std::size_t c, std::uint64_t id, std::uint64_t t) {
  while (!emit(ring, c, id, t, static_cast<std::int64_t>(t) * kPeriod, FrameRing::now_ns(), t,
               false)) {
    std::this_thread::yield();
  }
}

/// A lossless consumer thread's record.
struct Received {
  std::vector<std::uint64_t> sequences;
  std::vector<std::string> problems;
  std::uint64_t lost_before = 0;
};

void consume_lossless(LosslessConsumer& consumer, unsigned seed, Received& out,
                      const std::function<void(const RigFrameSet&, Received&)>& check) {
  std::mt19937 rng(seed);
  consumer.take_until_closed([&](LosslessConsumer::Delivery& d) {
    out.sequences.push_back(d.set->sequence());
    out.lost_before += d.lost_before;
    check(*d.set, out);
    random_pause(rng);  // a recorder that is sometimes slow: back-pressure
  });
}

TEST(FrameRingStress, SixteenProducersEveryFrameExactlyOnceInOrder) {
  constexpr std::uint64_t kTriggers = 1200;
  auto made = FrameRing::create(stress_config(24));
  ASSERT_TRUE(made.has_value()) << made.error().message();
  FrameRing& ring = **made;
  ASSERT_TRUE(ring.start().has_value());

  std::vector<Received> received(2);
  std::vector<std::thread> threads;
  for (std::size_t i = 0; i < 2; ++i) {
    threads.emplace_back([&, i] {
      consume_lossless(ring.lossless(i), 100 + static_cast<unsigned>(i), received[i],
                       [](const RigFrameSet& s, Received& r) {
                         if (!s.complete()) r.problems.push_back("incomplete set");
                         if (!set_is_consistent(s, s.sequence())) r.problems.push_back("mixed set");
                       });
    });
  }
  std::atomic<bool> producing{true};
  std::vector<std::string> latest_problems[2];
  std::uint64_t latest_taken[2] = {0, 0};
  for (std::size_t i = 0; i < 2; ++i) {
    threads.emplace_back([&, i] {
      std::optional<std::uint64_t> last;
      auto take = [&] {
        if (std::optional<SetRef> s = ring.latest(i).take()) {
          ++latest_taken[i];
          if (last && (*s)->sequence() <= *last) latest_problems[i].push_back("not newer");
          if (i == 0 && !(*s)->complete()) latest_problems[i].push_back("incomplete");
          if (!set_is_consistent(**s, (*s)->sequence())) latest_problems[i].push_back("mixed");
          last = (*s)->sequence();
        }
      };
      while (producing.load()) {
        take();
        std::this_thread::sleep_for(std::chrono::microseconds(500));
      }
      take();
    });
  }
  std::vector<std::thread> producers;
  for (std::size_t c = 0; c < kCameras; ++c) {
    producers.emplace_back([&ring, c] {
      std::mt19937 rng(static_cast<unsigned>(c) * 7919u + 1);
      std::uint64_t id = first_id(c);
      for (std::uint64_t t = 0; t < kTriggers; ++t) {
        emit_waiting(ring, c, id, t);
        id = next_id(c, id);
        random_pause(rng);
      }
    });
  }
  for (auto& p : producers) p.join();
  ring.stop();  // publishes what is open, waits for the recorders, closes them
  producing = false;
  for (auto& t : threads) t.join();

  for (std::size_t i = 0; i < 2; ++i) {
    SCOPED_TRACE(ring.lossless(i).name());
    ASSERT_EQ(received[i].sequences.size(), kTriggers);
    for (std::uint64_t k = 0; k < kTriggers; ++k) {
      ASSERT_EQ(received[i].sequences[k], k) << "exactly once, in order";
    }
    EXPECT_TRUE(received[i].problems.empty()) << received[i].problems.front();
    EXPECT_EQ(received[i].lost_before, 0u);
  }
  for (std::size_t i = 0; i < 2; ++i) {
    EXPECT_TRUE(latest_problems[i].empty()) << latest_problems[i].front();
    EXPECT_GT(latest_taken[i], 0u);
  }
  const RingStats st = ring.stats();
  EXPECT_EQ(st.sets_complete, kTriggers);
  EXPECT_EQ(st.sets_incomplete, 0u);
  EXPECT_LE(st.sets_high_water, st.set_slots);
  EXPECT_LE(st.open_sets_high_water, st.window);
  EXPECT_EQ(st.sets_in_use, 0u);
  for (const CameraStats& c : st.cameras) {
    SCOPED_TRACE(c.id);
    EXPECT_EQ(c.frames, kTriggers);
    EXPECT_EQ(c.in_sets, kTriggers);
    EXPECT_EQ(c.id_gaps + c.overflow + c.late + c.rejected + c.duplicates + c.missing_in_sets, 0u);
    EXPECT_LE(c.buffers_high_water, c.buffers);
    EXPECT_LE(c.queue_high_water, c.queue_capacity);
    EXPECT_EQ(c.buffers_in_use, 0u) << "every buffer back once the consumers let go";
  }
  for (const ConsumerStats& c : st.consumers) {
    if (c.lossless) {
      EXPECT_EQ(c.delivered, kTriggers);
      EXPECT_EQ(c.overflow_sets, 0u);
    } else {
      EXPECT_EQ(c.delivered + c.skipped, c.offered) << "every offered set taken or skipped";
    }
  }
}

TEST(FrameRingStress, ChaosEveryLossMarkedWithItsCause) {
  constexpr std::uint64_t kTriggers = 600;
  constexpr std::size_t kVanishing = 5;  // disconnects for triggers [200, 260)
  constexpr std::size_t kStalling = 9;   // stalls 30 ms at trigger 300 (well within the deadline)
  auto made = FrameRing::create(stress_config(24));
  ASSERT_TRUE(made.has_value());
  FrameRing& ring = **made;
  ASSERT_TRUE(ring.start().has_value());

  // What each producer did to each trigger: present, lost (id skipped), disconnected.
  std::vector<std::vector<MemberStatus>> truth(kCameras, std::vector<MemberStatus>(kTriggers));
  std::vector<Received> received(2);
  std::vector<std::map<std::uint64_t, std::vector<MemberStatus>>> seen(2);
  std::vector<std::thread> consumers;
  for (std::size_t i = 0; i < 2; ++i) {
    consumers.emplace_back([&, i] {
      consume_lossless(ring.lossless(i), 200 + static_cast<unsigned>(i), received[i],
                       [&seen, i](const RigFrameSet& s, Received& r) {
                         if (!set_is_consistent(s, s.sequence())) r.problems.push_back("mixed");
                         std::vector<MemberStatus>& v = seen[i][s.sequence()];
                         for (const SetMember& m : s.members()) v.push_back(m.status);
                       });
    });
  }
  std::vector<std::thread> producers;
  std::vector<std::atomic<std::uint64_t>> progress(kCameras);  // triggers each camera is past
  std::atomic<bool> back{false};  // the vanished camera has delivered trigger 260
  for (std::size_t c = 0; c < kCameras; ++c) {
    producers.emplace_back([&ring, &truth, &progress, &back, c] {
      std::mt19937 rng(static_cast<unsigned>(c) * 104729u + 3);
      std::uint64_t id = first_id(c);
      for (std::uint64_t t = 0; t < kTriggers; ++t) {
        progress[c].store(t, std::memory_order_relaxed);
        if (c == kVanishing && t == 200) {
          ring.port(c).on_error({true, "cam5: link down"});
        }
        // All cameras live in one time: the vanished one comes back when the others are near
        // trigger 260, and they do not run past 258 before it is back (a camera far ahead of
        // the others would push sets out of the window early, counted as forced).
        if (c != kVanishing && t == 258) {
          while (!back.load()) std::this_thread::sleep_for(std::chrono::microseconds(100));
        }
        if (c == kVanishing && t == 260) {
          for (std::size_t o = 0; o < kCameras; ++o) {
            while (o != kVanishing && progress[o].load(std::memory_order_relaxed) < 250) {
              std::this_thread::sleep_for(std::chrono::microseconds(100));
            }
          }
          ring.port(c).on_back();
          id = 7;  // it rebooted: ids start over
        }
        if (c == kVanishing && t >= 200 && t < 260) {
          truth[c][t] = MemberStatus::disconnected;
          continue;
        }
        if (c == kStalling && t == 300) std::this_thread::sleep_for(std::chrono::milliseconds(30));
        // Never the last trigger: a loss is only known once a later frame comes; and not right
        // before the camera vanishes (the frame after the loss is the one that would tell).
        const bool may_lose =
            t + 1 < kTriggers && !(c == kVanishing && ((t >= 190 && t < 200) || t == 260));
        if (may_lose && rng() % 50 == 0) {
          truth[c][t] = MemberStatus::lost;  // lost upstream: the id is used up, no frame
        } else {
          truth[c][t] = MemberStatus::present;
          emit_waiting(ring, c, id, t);
        }
        if (c == kVanishing && t == 260) back = true;
        id = next_id(c, id);
        random_pause(rng);
      }
    });
  }
  for (auto& p : producers) p.join();
  ring.stop();
  for (auto& t : consumers) t.join();

  std::vector<std::uint64_t> expected_missing(kCameras, 0);
  std::vector<std::uint64_t> expected_gaps(kCameras, 0);
  for (std::size_t c = 0; c < kCameras; ++c) {
    for (MemberStatus s : truth[c]) {
      if (s != MemberStatus::present) ++expected_missing[c];
      if (s == MemberStatus::lost) ++expected_gaps[c];
    }
  }
  // The first frames after the camera is back race the sets they belong to: a set the ring
  // published while it still saw the camera disconnected says so, and the frame that came after
  // it counts as late. Those can only be the first ones from trigger 260 on.
  std::uint64_t raced = 0;
  while (260 + raced < kTriggers && truth[kVanishing][260 + raced] == MemberStatus::present &&
         seen[0][260 + raced].size() == kCameras &&
         seen[0][260 + raced][kVanishing] == MemberStatus::disconnected) {
    truth[kVanishing][260 + raced] = MemberStatus::disconnected;
    ++expected_missing[kVanishing];
    ++raced;
  }
  for (std::size_t i = 0; i < 2; ++i) {
    SCOPED_TRACE(ring.lossless(i).name());
    EXPECT_TRUE(received[i].problems.empty()) << received[i].problems.front();
    ASSERT_EQ(received[i].sequences.size(), kTriggers);
    for (std::uint64_t k = 0; k < kTriggers; ++k) ASSERT_EQ(received[i].sequences[k], k);
    for (std::uint64_t k = 0; k < kTriggers; ++k) {
      const std::vector<MemberStatus>& got = seen[i][k];
      ASSERT_EQ(got.size(), kCameras);
      for (std::size_t c = 0; c < kCameras; ++c) {
        ASSERT_EQ(got[c], truth[c][k]) << "set " << k << " camera " << c << ": "
                                       << to_string(got[c]) << " for " << to_string(truth[c][k]);
      }
    }
  }
  const RingStats st = ring.stats();
  for (std::size_t c = 0; c < kCameras; ++c) {
    SCOPED_TRACE(st.cameras[c].id);
    EXPECT_EQ(st.cameras[c].id_gaps, expected_gaps[c]) << "losses counted where they happened";
    EXPECT_EQ(st.cameras[c].missing_in_sets, expected_missing[c]);
    EXPECT_EQ(st.cameras[c].in_sets, kTriggers - expected_missing[c]);
    EXPECT_EQ(st.cameras[c].late, c == kVanishing ? raced : 0u);
    EXPECT_EQ(st.cameras[c].overflow + st.cameras[c].rejected, 0u);
  }
  EXPECT_EQ(st.sets_forced, 0u);
  EXPECT_EQ(st.cameras[kVanishing].disconnects, 1u);
  EXPECT_EQ(st.cameras[kVanishing].reconnects, 1u);
}

}  // namespace
}  // namespace omnicap::pipeline
