#pragma once
// A bounded single-producer single-consumer queue, lock-free and wait-free: the hand-off from a
// camera's driver thread to the synchronizer, and from the synchronizer to a lossless consumer.
// Storage is allocated once at construction; push and pop never allocate (beyond what moving a T
// does) and never block. Publication is a release store of the producer's index read with acquire
// by the consumer (and the reverse for freed slots): no fences, which TSan does not model.
//
// Threading: exactly one producer thread calls try_push(), exactly one consumer thread calls
// try_pop(); size() and capacity() may be called from any thread (size() is then approximate).

#include <atomic>
#include <bit>
#include <cstddef>
#include <memory>
#include <optional>
#include <type_traits>
#include <utility>

#include "omnicap/pipeline/cache_line.h"

namespace omnicap::pipeline {

template <typename T>
class SpscQueue {
 public:
  /// Room for `capacity` items (rounded up to a power of two, at least 2). Any thread.
  explicit SpscQueue(std::size_t capacity)
      : mask_(std::bit_ceil(capacity < 2 ? std::size_t{2} : capacity) - 1),
        slots_(std::make_unique<std::optional<T>[]>(mask_ + 1)) {}

  SpscQueue(const SpscQueue&) = delete;
  SpscQueue& operator=(const SpscQueue&) = delete;

  /// Producer thread: appends `item`, moving from it only on success; false when full (the
  /// item is left as it was).
  [[nodiscard]] bool try_push(T&& item) noexcept(std::is_nothrow_move_constructible_v<T>) {
    const std::size_t tail = tail_.load(std::memory_order_relaxed);
    if (tail - head_cache_ > mask_) {
      head_cache_ = head_.load(std::memory_order_acquire);
      if (tail - head_cache_ > mask_) return false;
    }
    slots_[tail & mask_].emplace(std::move(item));
    tail_.store(tail + 1, std::memory_order_release);
    return true;
  }

  /// Consumer thread: the oldest item, or none when empty.
  [[nodiscard]] std::optional<T> try_pop() noexcept(std::is_nothrow_move_constructible_v<T>) {
    const std::size_t head = head_.load(std::memory_order_relaxed);
    if (head == tail_cache_) {
      tail_cache_ = tail_.load(std::memory_order_acquire);
      if (head == tail_cache_) return std::nullopt;
    }
    std::optional<T> item = std::exchange(slots_[head & mask_], std::nullopt);
    head_.store(head + 1, std::memory_order_release);
    return item;
  }

  /// Consumer thread: whether an item is waiting, without taking it.
  [[nodiscard]] bool has_item() noexcept {
    const std::size_t head = head_.load(std::memory_order_relaxed);
    if (head != tail_cache_) return true;
    tail_cache_ = tail_.load(std::memory_order_acquire);
    return head != tail_cache_;
  }

  /// Any thread: items in the queue (exact from the producer or the consumer when the other is
  /// idle, approximate otherwise).
  [[nodiscard]] std::size_t size() const noexcept {
    const std::size_t head = head_.load(std::memory_order_acquire);
    const std::size_t tail = tail_.load(std::memory_order_acquire);
    return tail >= head ? tail - head : 0;
  }
  [[nodiscard]] std::size_t capacity() const noexcept { return mask_ + 1; }

 private:
  const std::size_t mask_;
  const std::unique_ptr<std::optional<T>[]> slots_;
  alignas(kCacheLine) std::atomic<std::size_t> head_{0};  // next to pop; written by the consumer
  std::size_t tail_cache_ = 0;                            // consumer's copy of tail_
  alignas(kCacheLine) std::atomic<std::size_t> tail_{0};  // next to push; written by the producer
  std::size_t head_cache_ = 0;                            // producer's copy of head_
};

}  // namespace omnicap::pipeline
