// No heap allocation per frame in steady state: this file replaces the global operator new of
// the test_pipeline binary with one that counts every allocation, runs the ring on its threads
// (producers, synchronizer, a lossless and a latest-only consumer) past a warm-up, and then
// requires that thousands more frames cause no allocation at all, on any thread.

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <new>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include "omnicap/pipeline/frame_ring.h"
#include "omnicap/pipeline/mat_pool.h"
#include "omnicap/pipeline/omnistereo_renderer.h"
#include "pipeline/ring_support.h"
#include "support/small_rig.h"
#include "support/wait.h"

// Our operator delete frees what our operator new malloc'ed; g++ sees only the new-expression and
// free() meeting once it inlines them.
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"

namespace {

std::atomic<std::uint64_t> g_allocations{0};

void* counted_alloc(std::size_t size, std::size_t alignment = 0) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (size == 0) size = 1;
  void* p = nullptr;
  if (alignment <= alignof(std::max_align_t)) {
    p = std::malloc(size);
  } else if (posix_memalign(&p, alignment, size) != 0) {
    p = nullptr;
  }
  return p;
}

}  // namespace

// The replaceable allocation functions ([new.delete]); the deletes just free.
void* operator new(std::size_t size) {
  if (void* p = counted_alloc(size)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t size) {
  if (void* p = counted_alloc(size)) return p;
  throw std::bad_alloc();
}
void* operator new(std::size_t size, const std::nothrow_t&) noexcept {
  return counted_alloc(size);
}
void* operator new[](std::size_t size, const std::nothrow_t&) noexcept {
  return counted_alloc(size);
}
void* operator new(std::size_t size, std::align_val_t a) {
  if (void* p = counted_alloc(size, static_cast<std::size_t>(a))) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t size, std::align_val_t a) {
  if (void* p = counted_alloc(size, static_cast<std::size_t>(a))) return p;
  throw std::bad_alloc();
}
void* operator new(std::size_t size, std::align_val_t a, const std::nothrow_t&) noexcept {
  return counted_alloc(size, static_cast<std::size_t>(a));
}
void* operator new[](std::size_t size, std::align_val_t a, const std::nothrow_t&) noexcept {
  return counted_alloc(size, static_cast<std::size_t>(a));
}
void operator delete(void* p) noexcept {
  std::free(p);
}
void operator delete[](void* p) noexcept {
  std::free(p);
}
void operator delete(void* p, std::size_t) noexcept {
  std::free(p);
}
void operator delete[](void* p, std::size_t) noexcept {
  std::free(p);
}
void operator delete(void* p, const std::nothrow_t&) noexcept {
  std::free(p);
}
void operator delete[](void* p, const std::nothrow_t&) noexcept {
  std::free(p);
}
void operator delete(void* p, std::align_val_t) noexcept {
  std::free(p);
}
void operator delete[](void* p, std::align_val_t) noexcept {
  std::free(p);
}
void operator delete(void* p, std::size_t, std::align_val_t) noexcept {
  std::free(p);
}
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept {
  std::free(p);
}
void operator delete(void* p, std::align_val_t, const std::nothrow_t&) noexcept {
  std::free(p);
}
void operator delete[](void* p, std::align_val_t, const std::nothrow_t&) noexcept {
  std::free(p);
}

namespace omnicap::pipeline {
namespace {

TEST(Allocation, TheCounterSeesAllocations) {
  const std::uint64_t before = g_allocations.load();
  auto* v = new std::vector<int>(100);
  delete v;
  EXPECT_GE(g_allocations.load() - before, 1u);
}

TEST(Allocation, NonePerFrameInSteadyState) {
  constexpr std::size_t kCameras = 8;
  constexpr std::uint64_t kWarmup = 300;
  constexpr std::uint64_t kMeasured = 2000;  // 16000 frames
  FrameRingConfig config;
  for (std::size_t i = 0; i < kCameras; ++i) {
    config.cameras.push_back({"cam" + std::to_string(i), 16, 4096, FrameIdSpace::gige_vision()});
  }
  config.clock = ClockDomain::shared;
  config.deadline_ns = 20'000'000'000;
  config.lossless = {LosslessOptions{"recorder", 8, 32}};
  config.latest = {LatestOptions{"preview", true}};
  auto made = FrameRing::create(config);
  ASSERT_TRUE(made.has_value());
  FrameRing& ring = **made;
  ASSERT_TRUE(ring.start().has_value());

  std::atomic<std::uint64_t> consumed{0};
  std::atomic<bool> done{false};
  std::atomic<bool> abandon{false};  // a wait timed out: the producers give up too
  std::thread recorder([&] {
    std::uint64_t expected = 0;
    bool ok = true;
    for (;;) {
      std::optional<LosslessConsumer::Delivery> d =
          ring.lossless(0).pop_wait(std::chrono::milliseconds(20));
      if (!d) {
        if (ring.lossless(0).closed()) break;
        continue;
      }
      ok = ok && d->set->sequence() == expected && d->set->complete();
      ++expected;
      d.reset();
      consumed.store(expected, std::memory_order_release);
    }
    if (!ok) consumed.store(0);
  });
  std::thread preview([&] {
    while (!done.load(std::memory_order_acquire)) {
      std::optional<SetRef> s = ring.latest(0).take();
      s.reset();
      std::this_thread::sleep_for(std::chrono::microseconds(300));
    }
  });
  std::vector<std::thread> producers;
  for (std::size_t c = 0; c < kCameras; ++c) {
    producers.emplace_back([&ring, &abandon, c] {
      std::uint64_t id = 65400;  // across the wrap
      for (std::uint64_t t = 0; t < kWarmup + kMeasured; ++t) {
        while (!testing::emit(ring, c, id, t, static_cast<std::int64_t>(t) * 1000,
                              FrameRing::now_ns(), t, false)) {
          if (abandon.load(std::memory_order_acquire)) return;
          std::this_thread::yield();
        }
        id = id == 65535 ? 1 : id + 1;
      }
    });
  }
  // Waits for the recorder to have taken n sets (a set out of order or incomplete sets
  // `consumed` to 0, which ends the wait at the deadline too). Polling allocates nothing.
  auto wait_for = [&](std::uint64_t n) {
    const bool reached =
        test::wait_until([&] { return consumed.load(std::memory_order_acquire) >= n; },
                         test::kWaitDeadline, std::chrono::microseconds(200));
    if (!reached) {
      ADD_FAILURE() << "the recorder took " << consumed.load() << " sets, not " << n << ", in "
                    << test::kWaitDeadline.count() << " ms";
    }
    return reached;
  };
  std::uint64_t before = 0, after = 0;
  bool reached = wait_for(kWarmup);
  if (reached) {
    before = g_allocations.load();
    reached = wait_for(kWarmup + kMeasured - 50);
    after = g_allocations.load();
  }
  if (!reached) abandon = true;
  for (auto& p : producers) p.join();
  ring.stop();
  done = true;
  recorder.join();
  preview.join();
  if (!reached) return;

  EXPECT_EQ(after - before, 0u) << "allocations while about " << (kMeasured - 50) * kCameras
                                << " frames went through the ring";
  EXPECT_EQ(consumed.load(), kWarmup + kMeasured) << "every set, in order, complete";
  EXPECT_EQ(ring.stats().sets_complete, kWarmup + kMeasured);
}

}  // namespace
}  // namespace omnicap::pipeline

// The renderer's steady state (issue 6, item 7): its own buffers are made once, but OpenCV still
// allocates inside a render (DIS's output, which must start empty, see flow.cpp; its pyramids;
// connected components). This measures how many operator-new allocations one set costs once
// warm, without and then with the Mat pool (mat_pool.h), prints both, and requires that:
// nothing grows from set to set; with the pool a warm set's Mat buffers come from it; what is
// left is fewer operator-new calls (OpenCV's scratch outside cv::Mat).
TEST(Allocation, RendererAllocationsPerSetAreSteady) {
  const omnicap::config::Rig rig = omnicap::test::small_rig(8, 96, 90, 0.2);
  std::vector<cv::Mat> frames;
  cv::RNG rng(5);
  for (std::size_t i = 0; i < rig.cameras.size(); ++i) {
    cv::Mat f(96, 96, CV_8UC3);
    rng.fill(f, cv::RNG::UNIFORM, 0, 255);
    cv::GaussianBlur(f, f, cv::Size(5, 5), 1.5);
    frames.push_back(f);
  }
  auto renderer = omnicap::pipeline::OmnistereoRenderer::create(rig, {});
  ASSERT_TRUE(renderer) << renderer.error().message();
  omnicap::pipeline::RenderResult out;
  // Four warm sets; operator-new calls in each, and the pool's figures over all four.
  auto measure = [&](const char* what) {
    for (int warm = 0; warm < 6; ++warm) EXPECT_TRUE((*renderer)->render(frames, out));
    const omnicap::pipeline::MatPoolStats pool_before = omnicap::pipeline::mat_pool_stats();
    std::vector<std::uint64_t> per_set;
    for (int set = 0; set < 4; ++set) {
      const std::uint64_t before = g_allocations.load();
      EXPECT_TRUE((*renderer)->render(frames, out));
      per_set.push_back(g_allocations.load() - before);
    }
    const omnicap::pipeline::MatPoolStats pool_after = omnicap::pipeline::mat_pool_stats();
    std::printf("[ figures  ] operator-new allocations per rendered set, warm, %s:", what);
    for (const std::uint64_t n : per_set) std::printf(" %llu", static_cast<unsigned long long>(n));
    std::printf("; Mat buffers %llu, from the pool %llu\n",
                static_cast<unsigned long long>(pool_after.allocations - pool_before.allocations),
                static_cast<unsigned long long>(pool_after.from_pool - pool_before.from_pool));
    // OpenCV's thread pool makes the odd one-off allocation at its own time (seen: one more in
    // one set under ASan), and a parallel OpenCV call that its pool runs, rather than the
    // calling worker inline, allocates per stripe (seen: 7 more in connectedComponentsWithStats
    // in some sets, at random, and then often in the sets after). Growth by more than that
    // over the four sets still fails.
    const auto [low, high] = std::minmax_element(per_set.begin(), per_set.end());
    const std::uint64_t allowance = *low / 25 + 2;
    EXPECT_LE(*high - *low, allowance) << what;
    EXPECT_LE(per_set.back(), per_set.front() + allowance) << what;
    return std::pair{
        *low, omnicap::pipeline::MatPoolStats{pool_after.allocations - pool_before.allocations,
                                              pool_after.from_pool - pool_before.from_pool, 0, 0}};
  };
  // ctest runs every test in a process of its own; run together in one, MatPool's test may
  // have installed the pool already (it cannot be taken out again), and then only the figures
  // with it are measured.
  const bool installed_before = omnicap::pipeline::mat_pool_installed();
  const std::uint64_t without_pool = installed_before ? 0 : measure("without the Mat pool").first;
  omnicap::pipeline::install_mat_pool();
  const auto [with_pool, pool] = measure("with the Mat pool");
  EXPECT_GT(pool.allocations, 0u);
  // A Mat of a size not seen before (the coverage report's connected components vary with the
  // content) is the pool's only miss.
  EXPECT_GE(pool.from_pool * 100, pool.allocations * 99)
      << "warm sets took Mat memory from the heap";
  if (!installed_before) {
    EXPECT_LT(with_pool, without_pool);
  }
}

// The pool itself: a freed buffer goes to the next Mat of exactly its size, as a fresh Mat (its
// own size, type and steps; no reference to the last one), and a Mat of another size gets new
// memory; what a Mat still holds is never handed out.
TEST(MatPool, ReusesAFreedBufferOfTheSameSizeOnly) {
  omnicap::pipeline::install_mat_pool();
  ASSERT_TRUE(omnicap::pipeline::mat_pool_installed());
  const uchar* first_data = nullptr;
  {
    cv::Mat a(64, 48, CV_8UC3, cv::Scalar(1, 2, 3));
    first_data = a.data;
  }
  const omnicap::pipeline::MatPoolStats before = omnicap::pipeline::mat_pool_stats();
  EXPECT_GE(before.cached_blocks, 1u);
  cv::Mat same_bytes(48, 64, CV_8UC3);  // 9216 bytes again, another shape
  EXPECT_EQ(same_bytes.data, first_data);
  EXPECT_EQ(same_bytes.step[0], 64u * 3);
  EXPECT_EQ(same_bytes.u->refcount, 1);
  cv::Mat held(64, 48, CV_8UC3);  // the only block of that size is in use: new memory
  EXPECT_NE(held.data, first_data);
  cv::Mat other(10, 10, CV_32FC1);
  EXPECT_NE(other.data, first_data);
  const omnicap::pipeline::MatPoolStats after = omnicap::pipeline::mat_pool_stats();
  EXPECT_EQ(after.allocations - before.allocations, 3u);
  EXPECT_EQ(after.from_pool - before.from_pool, 1u);
  // A copy shares the buffer; it goes back only when the last holder lets go.
  cv::Mat copy = same_bytes;
  same_bytes.release();
  cv::Mat next(48, 64, CV_8UC3);
  EXPECT_NE(next.data, copy.data);
}
