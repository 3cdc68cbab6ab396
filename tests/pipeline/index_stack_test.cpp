// The index stack (the free lists' tagged Treiber stack): no index lost or doubled under
// contention.

#include <atomic>
#include <cstdint>
#include <set>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "omnicap/pipeline/index_stack.h"

namespace omnicap::pipeline {
namespace {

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

}  // namespace
}  // namespace omnicap::pipeline
