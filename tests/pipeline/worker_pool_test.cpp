// The worker pool of the pipeline's stages (the renderer's): every index of a run exactly once,
// on the caller and the pool's threads together, no two running tasks on one worker (the
// renderer keeps scratch per worker), runs that really are parallel, a pool of one that runs on
// the caller alone, and a pool whose threads give way (the live preview's niceness).

#include <algorithm>
#include <atomic>
#include <chrono>
#include <mutex>
#include <set>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "omnicap/pipeline/worker_pool.h"

namespace omnicap::pipeline {
namespace {

TEST(WorkerPool, RunsEveryIndexExactlyOnceRoundAfterRound) {
  WorkerPool pool(3);
  EXPECT_EQ(pool.size(), 3u);
  constexpr int kTasks = 1000;
  for (int round = 0; round < 50; ++round) {
    std::vector<std::atomic<int>> calls(kTasks);
    std::atomic<unsigned> worst_worker{0};
    pool.run(kTasks, [&](int index, unsigned worker) {
      calls[static_cast<std::size_t>(index)].fetch_add(1, std::memory_order_relaxed);
      unsigned seen = worst_worker.load();
      while (worker > seen && !worst_worker.compare_exchange_weak(seen, worker)) {
      }
    });
    for (int i = 0; i < kTasks; ++i) {
      ASSERT_EQ(calls[static_cast<std::size_t>(i)].load(), 1)
          << "round " << round << " index " << i;
    }
    EXPECT_LT(worst_worker.load(), pool.size());
  }
  pool.run(0, [](int, unsigned) { FAIL() << "no task in a run of none"; });
  pool.run(-3, [](int, unsigned) { FAIL() << "no task in a run of none"; });
}

TEST(WorkerPool, NoTwoRunningTasksShareAWorkerAndTheyRunInParallel) {
  WorkerPool pool(3);
  std::vector<std::atomic<bool>> busy(pool.size());
  std::atomic<int> shared{0};
  std::atomic<int> arrived{0};
  std::atomic<bool> all_met{true};
  std::set<std::thread::id> threads;
  std::mutex threads_mutex;
  // Three tasks that each wait for the other two: they finish only when three workers run them
  // at once (a pool that ran them one after another would miss the meeting and say so).
  pool.run(3, [&](int, unsigned worker) {
    if (busy[worker].exchange(true)) shared.fetch_add(1);
    {
      std::lock_guard lock(threads_mutex);
      threads.insert(std::this_thread::get_id());
    }
    arrived.fetch_add(1);
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
    while (arrived.load() < 3 && std::chrono::steady_clock::now() < deadline) {
      std::this_thread::yield();
    }
    if (arrived.load() < 3) all_met = false;
    busy[worker].store(false);
  });
  EXPECT_TRUE(all_met.load()) << "the three tasks did not run at the same time";
  EXPECT_EQ(shared.load(), 0) << "two running tasks had the same worker";
  EXPECT_EQ(threads.size(), 3u);
  EXPECT_TRUE(threads.count(std::this_thread::get_id())) << "the caller is worker 0";
}

TEST(WorkerPool, APoolOfOneRunsOnTheCallerAlone) {
  const std::thread::id caller = std::this_thread::get_id();
  for (unsigned asked : {0U, 1U}) {
    WorkerPool pool(asked);
    EXPECT_EQ(pool.size(), 1u) << asked;
    int calls = 0;
    bool elsewhere = false;
    pool.run(10, [&](int, unsigned worker) {
      ++calls;  // no other thread: a plain int is safe, and TSan would say if it were not
      elsewhere = elsewhere || worker != 0 || std::this_thread::get_id() != caller;
    });
    EXPECT_EQ(calls, 10);
    EXPECT_FALSE(elsewhere);
  }
}

// A pool made with a niceness runs its own threads at it; the caller, worker 0, keeps its own.
// Three tasks that wait for each other: each worker runs one.
TEST(WorkerPool, ItsThreadsRunAtTheNicenessAskedAndTheCallerKeepsItsOwn) {
  const int own = this_thread_nice();
  const int asked = std::min(19, own + 5);
  ASSERT_GT(asked, own) << "the test runs at niceness 19 already";
  WorkerPool pool(3, asked);
  std::vector<int> nice(pool.size(), -100);
  std::atomic<int> arrived{0};
  pool.run(3, [&](int, unsigned worker) {
    nice[worker] = this_thread_nice();  // one task per worker: no two write one element
    arrived.fetch_add(1);
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
    while (arrived.load() < 3 && std::chrono::steady_clock::now() < deadline) {
      std::this_thread::yield();
    }
  });
  ASSERT_EQ(arrived.load(), 3);
  EXPECT_EQ(nice[0], own) << "the caller";
  EXPECT_EQ(nice[1], asked);
  EXPECT_EQ(nice[2], asked);
  EXPECT_EQ(this_thread_nice(), own);
}

}  // namespace
}  // namespace omnicap::pipeline
