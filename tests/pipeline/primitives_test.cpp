// The lock-free building blocks of the ring against simple models: the SPSC queue against a
// std::deque (single-threaded) and for exactly-once in-order delivery (two threads), the index
// stack for no lost or doubled index under contention, the buffer pool's leases and shared
// frames, the frame-id gap count across the 16-bit wrap, the clock offset estimator on a
// drifting clock, and the histogram's quantiles against sorted samples.

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <deque>
#include <random>
#include <set>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "omnicap/pipeline/buffer_pool.h"
#include "omnicap/pipeline/clock_offset.h"
#include "omnicap/pipeline/frame_id.h"
#include "omnicap/pipeline/histogram.h"
#include "omnicap/pipeline/index_stack.h"
#include "omnicap/pipeline/spsc_queue.h"

namespace omnicap::pipeline {
namespace {

TEST(SpscQueue, BehavesLikeABoundedDeque) {
  SpscQueue<int> q(5);  // rounds up to 8
  EXPECT_EQ(q.capacity(), 8u);
  std::deque<int> model;
  std::mt19937 rng(7);
  int next = 0;
  for (int i = 0; i < 10000; ++i) {
    if (rng() % 2 == 0) {
      int v = next;
      const bool pushed = q.try_push(std::move(v));
      EXPECT_EQ(pushed, model.size() < 8);
      if (pushed) model.push_back(next++);
    } else {
      const std::optional<int> got = q.try_pop();
      ASSERT_EQ(got.has_value(), !model.empty());
      if (got) {
        EXPECT_EQ(*got, model.front());
        model.pop_front();
      }
    }
    ASSERT_EQ(q.size(), model.size());
  }
}

TEST(SpscQueue, AFailedPushLeavesTheItem) {
  SpscQueue<std::unique_ptr<int>> q(2);
  ASSERT_TRUE(q.try_push(std::make_unique<int>(1)));
  ASSERT_TRUE(q.try_push(std::make_unique<int>(2)));
  auto third = std::make_unique<int>(3);
  EXPECT_FALSE(q.try_push(std::move(third)));
  ASSERT_NE(third, nullptr);  // NOLINT(bugprone-use-after-move): not moved on failure
  EXPECT_EQ(*third, 3);
  EXPECT_EQ(**q.try_pop(), 1);
}

TEST(SpscQueue, TwoThreadsExactlyOnceInOrder) {
  SpscQueue<std::uint64_t> q(16);
  constexpr std::uint64_t kCount = 50000;
  std::thread producer([&] {
    for (std::uint64_t i = 0; i < kCount;) {
      std::uint64_t v = i;
      if (q.try_push(std::move(v))) {
        ++i;
      } else {
        std::this_thread::yield();
      }
    }
  });
  std::uint64_t expected = 0;
  while (expected < kCount) {
    if (std::optional<std::uint64_t> v = q.try_pop()) {
      ASSERT_EQ(*v, expected);
      ++expected;
    } else {
      std::this_thread::yield();
    }
  }
  producer.join();
  EXPECT_FALSE(q.try_pop().has_value());
}

TEST(IndexStack, NoIndexLostOrDoubledUnderContention) {
  constexpr std::uint32_t kCount = 8;
  IndexStack stack(kCount);
  std::atomic<int> owners[kCount] = {};
  std::atomic<bool> bad{false};
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&] {
      for (int i = 0; i < 20000; ++i) {
        std::optional<std::uint32_t> index = stack.pop();
        if (!index) continue;
        if (owners[*index].fetch_add(1) != 0) bad = true;  // two holders at once
        owners[*index].fetch_sub(1);
        stack.push(*index);
      }
    });
  }
  for (auto& t : threads) t.join();
  EXPECT_FALSE(bad.load());
  std::set<std::uint32_t> all;
  while (std::optional<std::uint32_t> index = stack.pop()) all.insert(*index);
  EXPECT_EQ(all.size(), kCount);
}

TEST(BufferPool, LeasesSharedFramesAndExhaustion) {
  auto pool = BufferPool::create("cam00", 3, 100);
  ASSERT_TRUE(pool.has_value());
  BufferPool& p = **pool;
  EXPECT_EQ(p.buffer_bytes(), 100u);
  EXPECT_FALSE(p.acquire(101));
  EXPECT_EQ(p.too_large(), 1u);

  drivers::FrameBuffer a = p.acquire(100);
  drivers::FrameBuffer b = p.acquire(50);
  drivers::FrameBuffer c = p.acquire(1);
  ASSERT_TRUE(a && b && c);
  EXPECT_FALSE(p.acquire(1));
  EXPECT_EQ(p.exhausted(), 1u);
  EXPECT_EQ(p.in_use(), 3u);
  b.reset();
  EXPECT_EQ(p.in_use(), 2u);

  std::memset(a.data().data(), 0x5a, 10);
  drivers::FrameInfo info;
  info.frame_id = 42;
  info.bytes_used = 10;
  FrameRef f = p.share(std::move(a), info);
  EXPECT_FALSE(a);  // NOLINT(bugprone-use-after-move)
  ASSERT_TRUE(f);
  EXPECT_EQ(f.info().frame_id, 42u);
  EXPECT_EQ(f.data().size(), 10u);
  EXPECT_EQ(f.data()[9], std::byte{0x5a});
  {
    FrameRef g = f;  // a second consumer
    FrameRef h;
    h = g;
    EXPECT_EQ(f.use_count(), 3u);
    f.reset();
    EXPECT_EQ(p.in_use(), 2u) << "the buffer stays while a consumer holds the frame";
    EXPECT_EQ(g.data()[0], std::byte{0x5a});
  }
  EXPECT_EQ(p.in_use(), 1u) << "the last consumer gave it back";
  c.reset();
  EXPECT_EQ(p.in_use(), 0u);
  EXPECT_EQ(p.in_use_high_water(), 3u);

  EXPECT_FALSE(BufferPool::create("cam01", 0, 10).has_value());
  EXPECT_EQ(BufferPool::create("cam01", 0, 10).error().message(),
            "cam01: buffer count 0 is outside 1..65536");
  EXPECT_FALSE(BufferPool::create("cam01", 1, 0).has_value());
}

TEST(FrameIdTracker, GigEVisionWrapsFrom65535To1) {
  FrameIdTracker t(FrameIdSpace::gige_vision());
  std::uint64_t missing = 0;
  for (std::uint64_t id = 65400; id <= 65535; ++id) missing += t.observe(id).missing;
  for (std::uint64_t id = 1; id <= 100; ++id) missing += t.observe(id).missing;
  EXPECT_EQ(missing, 0u) << "0 is never an id: 65535 -> 1 is no gap";
  EXPECT_EQ(t.observe(103).missing, 2u);
  FrameIdTracker u(FrameIdSpace::gige_vision());
  (void)u.observe(65534);
  EXPECT_EQ(u.observe(1).missing, 1u) << "65535 was lost";
  EXPECT_EQ(u.observe(1).repeated, true);
  EXPECT_EQ(u.observe(65530).restarted, true) << "a jump back is a restart, not a gap";
  EXPECT_EQ(u.observe(3).missing, 7u) << "65531..65535, 1, 2";
  EXPECT_EQ(u.missing(), 8u);
  EXPECT_EQ(u.restarts(), 1u);
  u.reset();
  EXPECT_EQ(u.observe(500).missing, 0u) << "after a reset the next id starts a new run";
}

TEST(FrameIdTracker, SixtyFourBitAndOtherCycles) {
  FrameIdTracker t;
  (void)t.observe(10);
  EXPECT_EQ(t.observe(11).missing, 0u);
  EXPECT_EQ(t.observe(20).missing, 8u);
  EXPECT_TRUE(t.observe(5).restarted);
  FrameIdTracker w(FrameIdSpace{256, false});  // an 8-bit counter through 0
  (void)w.observe(254);
  EXPECT_EQ(w.observe(255).missing, 0u);
  EXPECT_EQ(w.observe(0).missing, 0u);
  EXPECT_EQ(w.observe(2).missing, 1u);
  EXPECT_EQ(FrameIdSpace::from_cycle(65535).skips_zero, true);
}

TEST(ClockOffsetEstimator, TracksADriftingClockThroughJitter) {
  // Device clock: 200 ppm fast, arbitrary epoch; latency 0.3..2.3 ms, jittered.
  std::mt19937 rng(3);
  std::uniform_int_distribution<std::int64_t> latency(300'000, 2'300'000);
  for (double ppm : {200.0, -200.0}) {
    ClockOffsetEstimator est;
    std::int64_t worst = 0;
    for (int i = 0; i < 3000; ++i) {
      const std::int64_t true_ns = 1'000'000'000 + i * 33'333'333LL;
      const auto device =
          static_cast<std::int64_t>(static_cast<double>(true_ns) * (1 + ppm * 1e-6)) + 777'000;
      const std::int64_t host = true_ns + latency(rng);
      const std::int64_t mapped = est.update(device, host);
      // mapped should be the true exposure time plus the smallest latency, within the jitter
      if (i > 100) worst = std::max(worst, std::abs(mapped - (true_ns + 300'000)));
    }
    EXPECT_LT(worst, 1'000'000) << ppm << " ppm";
  }
}

TEST(DurationHistogram, QuantilesWithinABucketOfTheTruth) {
  DurationHistogram h;
  std::vector<std::int64_t> samples;
  std::mt19937 rng(11);
  std::lognormal_distribution<double> dist(10, 2);
  for (int i = 0; i < 20000; ++i) {
    const auto v = static_cast<std::int64_t>(dist(rng));
    samples.push_back(v);
    h.record(v);
  }
  std::sort(samples.begin(), samples.end());
  for (double q : {0.5, 0.9, 0.99}) {
    const std::int64_t truth = samples[static_cast<std::size_t>(std::ceil(q * 20000)) - 1];
    const std::int64_t got = h.quantile(q);
    EXPECT_GE(got, truth) << q;
    EXPECT_LE(static_cast<double>(got), static_cast<double>(truth) * 1.125 + 1) << q;
  }
  EXPECT_EQ(h.max(), samples.back());
  EXPECT_EQ(h.count(), 20000u);
  for (std::uint64_t v : {0ull, 7ull, 8ull, 15ull, 16ull, 17ull, 1000ull, 123456789ull}) {
    const std::size_t b = DurationHistogram::bucket_of(v);
    EXPECT_LE(v, DurationHistogram::bucket_top(b)) << v;
    if (b > 0) {
      EXPECT_GT(v, DurationHistogram::bucket_top(b - 1)) << v;
    }
  }
}

TEST(BoundedHistogram, CountsEachSampleAtOrBelowEachBound) {
  BoundedHistogram h({10, 100, 1000});
  for (std::int64_t v : {0, 10, 11, 100, 101, 999, 1000, 1001, 5000}) h.record(v);
  const BoundedHistogram::Snapshot s = h.snapshot();
  ASSERT_EQ(s.cumulative.size(), 4u);
  EXPECT_EQ(s.cumulative[0], 2u);  // 0, 10: a bound is inclusive (Prometheus' le)
  EXPECT_EQ(s.cumulative[1], 4u);
  EXPECT_EQ(s.cumulative[2], 7u);
  EXPECT_EQ(s.cumulative[3], 9u);  // +Inf
  EXPECT_EQ(s.count(), 9u);
  EXPECT_EQ(s.sum_ns, 0 + 10 + 11 + 100 + 101 + 999 + 1000 + 1001 + 5000);
  EXPECT_EQ(s.bounds_ns, (std::vector<std::int64_t>{10, 100, 1000}));
}

}  // namespace
}  // namespace omnicap::pipeline
