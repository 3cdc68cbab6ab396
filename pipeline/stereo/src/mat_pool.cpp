#include "omnicap/pipeline/mat_pool.h"

#include <array>
#include <atomic>
#include <mutex>
#include <new>

#include <opencv2/core.hpp>

namespace omnicap::pipeline {
namespace {

// What OpenCV's own StdMatAllocator does (modules/core/src/matrix.cpp: the steps from the
// sizes, the pixels from fastMalloc, a UMatData that owns them), with a free list per size in
// front of it. A cached block is its UMatData, kept alive with its pixels and linked through
// `userdata`: caching and reusing allocate nothing.
class PooledMatAllocator final : public cv::MatAllocator {
  static constexpr std::size_t kAutoStep = 0x7fffffff;  // CV_AUTOSTEP, opencv2/core/core_c.h

 public:
  explicit PooledMatAllocator(std::size_t max_cached_bytes) : max_cached_bytes_(max_cached_bytes) {}

  cv::UMatData* allocate(int dims, const int* sizes, int type, void* data0, std::size_t* step,
                         cv::AccessFlag /*flags*/, cv::UMatUsageFlags /*usage*/) const override {
    std::size_t total = CV_ELEM_SIZE(type);
    for (int i = dims - 1; i >= 0; --i) {
      if (step != nullptr) {
        if (data0 != nullptr && step[i] != kAutoStep) {
          CV_Assert(total <= step[i]);
          total = step[i];
        } else {
          step[i] = total;
        }
      }
      total *= static_cast<std::size_t>(sizes[i]);
    }
    if (data0 != nullptr) {  // the caller's memory: nothing to pool
      auto* u = new cv::UMatData(this);
      u->data = u->origdata = static_cast<uchar*>(data0);
      u->size = total;
      u->flags = static_cast<cv::UMatData::MemoryFlag>(u->flags | cv::UMatData::USER_ALLOCATED);
      return u;
    }
    allocations_.fetch_add(1, std::memory_order_relaxed);
    if (cv::UMatData* u = take(total)) {
      from_pool_.fetch_add(1, std::memory_order_relaxed);
      uchar* data = u->origdata;
      u->~UMatData();  // a fresh UMatData in the same memory: no field of the last Mat survives
      new (u) cv::UMatData(this);
      u->data = u->origdata = data;
      u->size = total;
      return u;
    }
    auto* data = static_cast<uchar*>(cv::fastMalloc(total));
    auto* u = new cv::UMatData(this);
    u->data = u->origdata = data;
    u->size = total;
    return u;
  }

  bool allocate(cv::UMatData* u, cv::AccessFlag /*flags*/,
                cv::UMatUsageFlags /*usage*/) const override {
    return u != nullptr;
  }

  void deallocate(cv::UMatData* u) const override {
    if (u == nullptr) return;
    CV_Assert(u->urefcount == 0);
    CV_Assert(u->refcount == 0);
    if ((u->flags & cv::UMatData::USER_ALLOCATED) != 0) {
      delete u;
      return;
    }
    if (put(u)) return;
    cv::fastFree(u->origdata);
    u->origdata = nullptr;
    delete u;
  }

  MatPoolStats stats() const {
    std::lock_guard lock(mutex_);
    return {allocations_.load(std::memory_order_relaxed),
            from_pool_.load(std::memory_order_relaxed), cached_bytes_, cached_blocks_};
  }

 private:
  // Open addressing by size; a renderer uses a few dozen sizes. A full table caches no new size.
  struct Bucket {
    std::size_t size = 0;  // 0: empty
    cv::UMatData* head = nullptr;
  };
  static constexpr std::size_t kBuckets = 512;

  Bucket* find(std::size_t size, bool insert) const {
    std::size_t i = (size * 0x9E3779B97F4A7C15ULL) >> 55;  // the top 9 bits: 0 .. 511
    for (std::size_t probe = 0; probe < kBuckets; ++probe, i = (i + 1) % kBuckets) {
      Bucket& b = buckets_[i];
      if (b.size == size) return &b;
      if (b.size == 0) {
        if (!insert) return nullptr;
        b.size = size;
        return &b;
      }
    }
    return nullptr;
  }

  cv::UMatData* take(std::size_t size) const {
    std::lock_guard lock(mutex_);
    Bucket* b = find(size, false);
    if (b == nullptr || b->head == nullptr) return nullptr;
    cv::UMatData* u = b->head;
    b->head = static_cast<cv::UMatData*>(u->userdata);
    u->userdata = nullptr;
    cached_bytes_ -= size;
    --cached_blocks_;
    return u;
  }

  bool put(cv::UMatData* u) const {
    std::lock_guard lock(mutex_);
    if (cached_bytes_ + u->size > max_cached_bytes_) return false;
    Bucket* b = find(u->size, true);
    if (b == nullptr) return false;
    u->userdata = b->head;
    b->head = u;
    cached_bytes_ += u->size;
    ++cached_blocks_;
    return true;
  }

  const std::size_t max_cached_bytes_;
  mutable std::mutex mutex_;
  mutable std::array<Bucket, kBuckets> buckets_{};
  mutable std::uint64_t cached_bytes_ = 0;
  mutable std::uint64_t cached_blocks_ = 0;
  mutable std::atomic<std::uint64_t> allocations_{0};
  mutable std::atomic<std::uint64_t> from_pool_{0};
};

std::once_flag g_install_once;
std::atomic<PooledMatAllocator*> g_pool{nullptr};

}  // namespace

void install_mat_pool(std::size_t max_cached_bytes) {
  std::call_once(g_install_once, [&] {
    // Never destroyed: Mats anywhere, static ones included, may give their memory back to it
    // until the process ends.
    auto* pool = new PooledMatAllocator(max_cached_bytes);
    cv::Mat::setDefaultAllocator(pool);
    g_pool.store(pool, std::memory_order_release);
  });
}

bool mat_pool_installed() {
  return g_pool.load(std::memory_order_acquire) != nullptr;
}

MatPoolStats mat_pool_stats() {
  const PooledMatAllocator* pool = g_pool.load(std::memory_order_acquire);
  return pool != nullptr ? pool->stats() : MatPoolStats{};
}

}  // namespace omnicap::pipeline
