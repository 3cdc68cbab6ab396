// The SPSC queue against a std::deque (single-threaded) and for exactly-once, in-order
// delivery between two threads.

#include <cstdint>
#include <deque>
#include <random>
#include <thread>

#include <gtest/gtest.h>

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
      const bool pushed = q.try_push(int{next});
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
  // NOLINTNEXTLINE(bugprone-use-after-move): what the test asserts, not moved on failure
  ASSERT_NE(third, nullptr);
  EXPECT_EQ(*third, 3);  // NOLINT(bugprone-use-after-move)
  EXPECT_EQ(**q.try_pop(), 1);
}

TEST(SpscQueue, TwoThreadsExactlyOnceInOrder) {
  SpscQueue<std::uint64_t> q(16);
  constexpr std::uint64_t kCount = 50000;
  std::thread producer([&] {
    for (std::uint64_t i = 0; i < kCount;) {
      if (q.try_push(std::uint64_t{i})) {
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

}  // namespace
}  // namespace omnicap::pipeline
