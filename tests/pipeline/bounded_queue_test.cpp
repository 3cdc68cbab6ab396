// The bounded queues between stages: back-pressure and counted drops, close-to-stop draining in
// order, a stop token cancelling a wait, and a chain of stages on threads of their own (a take's
// render: reader -> renderer -> encoder) that delivers every item once and stops in order.

// g++ 12 warns falsely inside <stop_token> once it inlines stop_source's reference counting
// (-Wuse-after-free in _M_release_ownership): before any include on purpose (GCC's own
// warning, which clang does not know).
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wuse-after-free"
#endif

#include <atomic>
#include <chrono>
#include <optional>
#include <stop_token>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "omnicap/pipeline/bounded_queue.h"

namespace omnicap::pipeline {
namespace {

using namespace std::chrono_literals;

TEST(BoundedQueue, DropsCountedWhenFullAndDrainsAfterClose) {
  BoundedQueue<int> q(3);
  for (int i = 0; i < 5; ++i) {
    EXPECT_EQ(q.try_push(int{i}), i < 3 ? PushResult::ok : PushResult::dropped);
  }
  EXPECT_EQ(q.dropped(), 2u);
  EXPECT_EQ(q.high_water(), 3u);
  q.close();
  EXPECT_EQ(q.try_push(9), PushResult::closed);
  EXPECT_EQ(q.push(9), PushResult::closed);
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

TEST(BoundedQueue, AChainOfStagesDeliversEveryItemOnceInOrderAndStopsWhenItsInputCloses) {
  BoundedQueue<int> in(2);
  BoundedQueue<long> out(2);
  std::jthread square([&](const std::stop_token& token) {
    while (std::optional<int> v = in.pop(token)) {
      if (out.push(static_cast<long>(*v) * *v, token) != PushResult::ok) break;
    }
    out.close();
  });
  std::vector<long> got;
  std::jthread sink([&](const std::stop_token& token) {
    while (std::optional<long> v = out.pop(token)) got.push_back(*v);
  });
  for (int i = 0; i < 1000; ++i) ASSERT_EQ(in.push(int{i}), PushResult::ok);  // back-pressure
  in.close();  // ...stops the chain in order
  square.join();
  sink.join();
  ASSERT_EQ(got.size(), 1000u);
  for (int i = 0; i < 1000; ++i) ASSERT_EQ(got[static_cast<std::size_t>(i)], long{i} * i) << i;
  EXPECT_LE(in.high_water(), 2u);
  EXPECT_EQ(in.dropped(), 0u);
}

TEST(BoundedQueue, AStageWaitingOnAFullOutputIsStoppedByItsToken) {
  BoundedQueue<int> in(4);
  BoundedQueue<int> out(1);  // nobody reads: the stage blocks pushing its second item
  std::atomic<int> refused{0};
  {
    std::jthread stage([&](const std::stop_token& token) {
      while (std::optional<int> v = in.pop(token)) {
        if (out.push(int{*v}, token) != PushResult::ok) ++refused;
      }
    });
    for (int i = 0; i < 2; ++i) ASSERT_EQ(in.push(int{i}), PushResult::ok);
    while (in.size() > 0) std::this_thread::yield();
  }  // the jthread asks its stage to stop and joins
  EXPECT_EQ(refused.load(), 1);
  EXPECT_EQ(out.size(), 1u);
}

}  // namespace
}  // namespace omnicap::pipeline
