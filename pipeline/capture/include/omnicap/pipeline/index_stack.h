#pragma once
// A lock-free stack of the indices 0..n-1 (a Treiber stack over a fixed array of links): the
// free list of a buffer pool and of the set pool. push() and pop() never allocate or block. The
// head carries a tag that every successful change bumps, so an index popped and pushed back
// between another thread's load and compare-exchange (ABA) makes that compare-exchange fail.
// A push is a release and a pop an acquire on the head: whatever the pusher did to the element
// (a consumer reading a frame's pixels) happens before what the popper does with it (a driver
// writing the next frame into it).
//
// Threading: push() and pop() from any threads, concurrently.

#include <atomic>
#include <cstdint>
#include <memory>
#include <optional>

namespace omnicap::pipeline {

class IndexStack {
 public:
  /// A stack of the indices 0..count-1, count < 2^32 - 1; full when `full`, else empty. Any
  /// thread.
  explicit IndexStack(std::uint32_t count, bool full = true)
      : next_(std::make_unique<std::atomic<std::uint32_t>[]>(count)) {
    if (full) {
      for (std::uint32_t i = count; i-- > 0;) push(i);
    }
  }

  IndexStack(const IndexStack&) = delete;
  IndexStack& operator=(const IndexStack&) = delete;

  /// Any thread: puts `index` (not in the stack now) on top.
  void push(std::uint32_t index) noexcept {
    std::uint64_t head = head_.load(std::memory_order_relaxed);
    for (;;) {
      next_[index].store(link_of(head), std::memory_order_relaxed);
      const std::uint64_t desired = pack(index + 1, tag_of(head) + 1);
      if (head_.compare_exchange_weak(head, desired, std::memory_order_acq_rel,
                                      std::memory_order_relaxed)) {
        return;
      }
    }
  }

  /// Any thread: takes the top index, or none when empty.
  [[nodiscard]] std::optional<std::uint32_t> pop() noexcept {
    std::uint64_t head = head_.load(std::memory_order_acquire);
    for (;;) {
      const std::uint32_t link = link_of(head);
      if (link == 0) return std::nullopt;
      const std::uint32_t index = link - 1;
      // May read a link another thread is rewriting (the index was popped and pushed meanwhile);
      // the tag then makes the exchange fail and the loop read it again.
      const std::uint32_t below = next_[index].load(std::memory_order_relaxed);
      if (head_.compare_exchange_weak(head, pack(below, tag_of(head) + 1),
                                      std::memory_order_acq_rel, std::memory_order_acquire)) {
        return index;
      }
    }
  }

 private:
  // head_: low 32 bits = top index + 1 (0 = empty), high 32 bits = tag.
  static constexpr std::uint64_t pack(std::uint32_t link, std::uint32_t tag) {
    return (static_cast<std::uint64_t>(tag) << 32) | link;
  }
  static constexpr std::uint32_t link_of(std::uint64_t head) {
    return static_cast<std::uint32_t>(head);
  }
  static constexpr std::uint32_t tag_of(std::uint64_t head) {
    return static_cast<std::uint32_t>(head >> 32);
  }

  std::unique_ptr<std::atomic<std::uint32_t>[]> next_;  // link below each index (index + 1)
  std::atomic<std::uint64_t> head_{0};
};

}  // namespace omnicap::pipeline
