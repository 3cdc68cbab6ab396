// The worker pool and the bounded queues between stages: back-pressure and counted drops,
// close-to-stop draining in order, cancellation reaching waiting and running jobs, a chain of
// stages that delivers every item exactly once, and failing jobs counted.

// g++ 12 warns falsely inside <stop_token> once it inlines stop_source's reference counting
// (-Wuse-after-free in _M_release_ownership): before any include on purpose.
#pragma GCC diagnostic ignored "-Wuse-after-free"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <numeric>
#include <optional>
#include <set>
#include <stdexcept>
#include <stop_token>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "omnicap/pipeline/bounded_queue.h"
#include "omnicap/pipeline/worker_pool.h"

namespace omnicap::pipeline {
namespace {

using namespace std::chrono_literals;

TEST(BoundedQueue, DropsCountedWhenFullAndDrainsAfterClose) {
  BoundedQueue<int> q(3);
  for (int i = 0; i < 5; ++i) {
    int v = i;
    EXPECT_EQ(q.try_push(std::move(v)), i < 3 ? PushResult::ok : PushResult::dropped);
  }
  EXPECT_EQ(q.dropped(), 2u);
  EXPECT_EQ(q.high_water(), 3u);
  q.close();
  int late = 9;
  EXPECT_EQ(q.try_push(std::move(late)), PushResult::closed);
  EXPECT_EQ(q.push(std::move(late)), PushResult::closed);
  EXPECT_EQ(q.pop(), 0);
  EXPECT_EQ(q.pop(), 1);
  EXPECT_EQ(q.pop(), 2);
  EXPECT_EQ(q.pop(), std::nullopt) << "closed and empty: pop returns at once";
  EXPECT_EQ(q.pushed(), 3u);
}

TEST(BoundedQueue, PushWaitsForRoomAndCloseWakesWaiters) {
  BoundedQueue<int> q(1);
  ASSERT_EQ(q.push(1), PushResult::ok);
  std::atomic<bool> pushed{false};
  std::thread producer([&] {
    EXPECT_EQ(q.push(2), PushResult::ok);  // waits: back-pressure
    pushed = true;
    EXPECT_EQ(q.push(3), PushResult::closed);  // waits, then the queue closes
  });
  std::this_thread::sleep_for(20ms);
  EXPECT_FALSE(pushed.load());
  EXPECT_EQ(q.pop(), 1);
  while (!pushed.load()) std::this_thread::yield();
  std::this_thread::sleep_for(5ms);
  q.close();
  producer.join();
  EXPECT_EQ(q.pop(), 2);
  EXPECT_EQ(q.pop(), std::nullopt);
}

TEST(BoundedQueue, AStopTokenCancelsAWait) {
  BoundedQueue<int> q(1);
  std::stop_source stop;
  std::thread consumer([&] { EXPECT_EQ(q.pop(stop.get_token()), std::nullopt); });
  std::this_thread::sleep_for(10ms);
  stop.request_stop();
  consumer.join();
  EXPECT_FALSE(q.closed());
}

TEST(WorkerPool, RunsEveryJobAndShutdownDrains) {
  auto pool = WorkerPool::create("test", 3, 8);
  ASSERT_TRUE(pool.has_value());
  std::atomic<int> sum{0};
  for (int i = 1; i <= 100; ++i) {
    ASSERT_TRUE((*pool)->submit([&sum, i](std::stop_token) { sum += i; }));
  }
  (*pool)->shutdown();
  EXPECT_EQ(sum.load(), 5050);
  EXPECT_EQ((*pool)->completed(), 100u);
  EXPECT_FALSE((*pool)->submit([](std::stop_token) {})) << "nothing after shutdown";
  EXPECT_EQ(WorkerPool::create("p", 1, 0).error().message(), "p: job queue capacity is 0");
}

TEST(WorkerPool, TrySubmitDropsCountedWhenTheQueueIsFull) {
  auto pool = WorkerPool::create("test", 1, 2);
  ASSERT_TRUE(pool.has_value());
  std::atomic<bool> release{false};
  std::atomic<bool> started{false};
  ASSERT_TRUE((*pool)->submit([&](std::stop_token) {
    started = true;
    while (!release.load()) std::this_thread::yield();
  }));
  while (!started.load()) std::this_thread::yield();
  EXPECT_TRUE((*pool)->try_submit([](std::stop_token) {}));
  EXPECT_TRUE((*pool)->try_submit([](std::stop_token) {}));
  EXPECT_FALSE((*pool)->try_submit([](std::stop_token) {}));
  EXPECT_EQ((*pool)->dropped(), 1u);
  release = true;
  (*pool)->shutdown();
  EXPECT_EQ((*pool)->completed(), 3u);
}

TEST(WorkerPool, CancelReachesRunningJobsAndDiscardsWaitingOnes) {
  auto pool = WorkerPool::create("test", 2, 16);
  ASSERT_TRUE(pool.has_value());
  std::atomic<int> running{0};
  std::atomic<int> saw_stop{0};
  for (int i = 0; i < 2; ++i) {
    ASSERT_TRUE((*pool)->submit([&](std::stop_token stop) {
      ++running;
      while (!stop.stop_requested()) std::this_thread::sleep_for(1ms);
      ++saw_stop;
    }));
  }
  for (int i = 0; i < 5; ++i) ASSERT_TRUE((*pool)->submit([](std::stop_token) {}));
  while (running.load() < 2) std::this_thread::yield();
  (*pool)->cancel();
  pool->reset();  // joins
  EXPECT_EQ(saw_stop.load(), 2);
}

TEST(WorkerPool, AFailingJobIsCountedAndThePoolGoesOn) {
  auto pool = WorkerPool::create("test", 1, 4);
  ASSERT_TRUE(pool.has_value());
  ASSERT_TRUE((*pool)->submit([](std::stop_token) { throw std::runtime_error("boom"); }));
  std::atomic<bool> ran{false};
  ASSERT_TRUE((*pool)->submit([&](std::stop_token) { ran = true; }));
  (*pool)->shutdown();
  EXPECT_EQ((*pool)->failed(), 1u);
  EXPECT_TRUE(ran.load());
}

TEST(Stages, AChainDeliversEveryItemOnceAndStopsWhenItsInputCloses) {
  auto pool = WorkerPool::create("stages", 4, 8);
  ASSERT_TRUE(pool.has_value());
  BoundedQueue<int> a(4);
  BoundedQueue<long> b(4);
  BoundedQueue<long> c(4);
  StageCounters square;
  StageCounters keep_even;
  ASSERT_TRUE(
      connect(
          **pool, a, b,
          [](int v, std::stop_token) -> std::optional<long> { return static_cast<long>(v) * v; }, 3,
          square)
          .has_value());
  ASSERT_TRUE(connect(
                  **pool, b, c,
                  [](long v, std::stop_token) -> std::optional<long> {
                    if (v % 2 != 0) return std::nullopt;
                    return v;
                  },
                  1, keep_even)
                  .has_value());
  std::multiset<long> got;
  std::thread sink([&] {
    while (std::optional<long> v = c.pop()) got.insert(*v);
  });
  for (int i = 0; i < 1000; ++i) ASSERT_EQ(a.push(int{i}), PushResult::ok);  // back-pressure
  a.close();  // ...stops the chain in order
  sink.join();
  EXPECT_TRUE(b.closed());
  EXPECT_TRUE(c.closed());
  std::multiset<long> want;
  for (long i = 0; i < 1000; i += 2) want.insert(i * i);
  EXPECT_EQ(got, want);
  EXPECT_EQ(square.taken.load(), 1000u);
  EXPECT_EQ(square.produced.load(), 1000u);
  EXPECT_EQ(keep_even.filtered.load(), 500u);
  EXPECT_EQ(keep_even.produced.load(), 500u);
  EXPECT_FALSE(
      connect(
          **pool, a, b, [](int v, std::stop_token) -> std::optional<long> { return v; }, 5, square)
          .has_value())
      << "more parallelism than threads";
}

TEST(Stages, CancellingThePoolStopsAStageThatWaits) {
  auto pool = WorkerPool::create("stages", 2, 4);
  ASSERT_TRUE(pool.has_value());
  BoundedQueue<int> in(4);
  BoundedQueue<int> out(1);  // nobody reads: the stage blocks pushing its second result
  StageCounters counters;
  ASSERT_TRUE(connect(
                  **pool, in, out, [](int v, std::stop_token) -> std::optional<int> { return v; },
                  1, counters)
                  .has_value());
  for (int i = 0; i < 3; ++i) ASSERT_EQ(in.push(int{i}), PushResult::ok);
  while (counters.taken.load() < 2) std::this_thread::yield();
  (*pool)->cancel();
  pool->reset();
  EXPECT_EQ(counters.running.load(), 0u);
  EXPECT_TRUE(out.closed()) << "a cancelled stage still closes its output";
  EXPECT_EQ(counters.refused.load(), 1u);
}

}  // namespace
}  // namespace omnicap::pipeline
