#pragma once
// A camera's buffer pool: a fixed count of equal buffers allocated (and touched, so no page
// faults later) once, then lent out and returned forever; nothing is allocated per frame.
//
//  - A driver takes a buffer with acquire(): a drivers::FrameBuffer, the move-only lease that
//    gives the buffer back when dropped (a failed transfer, a stopped camera).
//  - Once filled, share() turns the lease into a FrameRef: an immutable, reference-counted view
//    of the frame (its pixels and its FrameInfo) that any number of consumers may copy. The
//    buffer returns to the pool when the last FrameRef of it is gone, and only then may the
//    driver write into it again (DESIGN.md: never keep a pointer into a buffer given back).
//
// The count bounds the memory of a camera: when consumers hold every buffer, acquire() fails
// and the driver counts the frame as lost for want of a buffer (back-pressure reaching the
// camera, counted where it happens: exhausted()).
//
// Threading: acquire() and share() from the camera's driver thread (or any one thread at a
// time); FrameRefs are copied and dropped on any threads; the counters may be read from any
// thread. The pool must outlive every lease and FrameRef of it (the destructor asserts that all
// buffers are back).

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <utility>

#include "omnicap/core/error.h"
#include "omnicap/drivers/camera.h"
#include "omnicap/pipeline/cache_line.h"
#include "omnicap/pipeline/index_stack.h"
#include "omnicap/pipeline/pooled_ref.h"

namespace omnicap::pipeline {

class BufferPool;

/// A shared, immutable view of one frame in a pool (a PooledRef: copying adds a reference,
/// destroying drops one; the last one gives the buffer back). Empty when default-constructed or
/// moved from. Any thread; one FrameRef object is not shared between threads unsynchronized.
class FrameRef : public PooledRef<BufferPool> {
 public:
  FrameRef() = default;

  /// What the driver reported. Requires a non-empty ref.
  [[nodiscard]] const drivers::FrameInfo& info() const noexcept;
  /// The frame's bytes (info().bytes_used of them). Requires a non-empty ref.
  [[nodiscard]] std::span<const std::byte> data() const noexcept;
  [[nodiscard]] std::uint32_t buffer_index() const noexcept { return index_; }
  [[nodiscard]] const BufferPool* pool() const noexcept { return pool_; }
  /// How many FrameRefs share the buffer now (for tests and statistics; racy by nature).
  [[nodiscard]] std::uint32_t use_count() const noexcept;

 private:
  friend class BufferPool;
  FrameRef(BufferPool* pool, std::uint32_t index) noexcept : PooledRef(pool, index) {}
};

class BufferPool final : public drivers::BufferSource, public drivers::BufferOwner {
 public:
  /// `count` buffers of `buffer_bytes` each, 64-byte aligned, zero-filled. `camera` names the
  /// pool in messages. Fails when count is 0 or above 65536, or buffer_bytes is 0. Any thread.
  [[nodiscard]] static Result<std::unique_ptr<BufferPool>> create(std::string camera,
                                                                  std::uint32_t count,
                                                                  std::size_t buffer_bytes);
  ~BufferPool() override;
  BufferPool(const BufferPool&) = delete;
  BufferPool& operator=(const BufferPool&) = delete;

  /// Driver thread: a free buffer, or an empty lease when none is free or `bytes` is larger
  /// than a buffer (both counted). Lock-free, no allocation.
  [[nodiscard]] drivers::FrameBuffer acquire(std::size_t bytes) noexcept override;
  [[nodiscard]] std::size_t buffer_bytes() const noexcept override { return buffer_bytes_; }
  /// Any thread: a lease's way home (called by FrameBuffer).
  void give_back(std::uint32_t index) noexcept override;

  /// Driver thread: the filled frame of `buffer` (a lease of this pool; asserted) as a FrameRef,
  /// with `info` stored beside it. info.bytes_used is clamped to the buffer size.
  [[nodiscard]] FrameRef share(drivers::FrameBuffer&& buffer,
                               const drivers::FrameInfo& info) noexcept;

  [[nodiscard]] const std::string& camera() const noexcept { return camera_; }
  [[nodiscard]] std::uint32_t count() const noexcept { return count_; }
  /// Any thread: buffers lent out or shared now, and the most there ever were.
  [[nodiscard]] std::uint32_t in_use() const noexcept {
    return in_use_.load(std::memory_order_relaxed);
  }
  [[nodiscard]] std::uint32_t in_use_high_water() const noexcept {
    return high_water_.load(std::memory_order_relaxed);
  }
  /// Any thread: acquire() calls that found no free buffer.
  [[nodiscard]] std::uint64_t exhausted() const noexcept {
    return exhausted_.load(std::memory_order_relaxed);
  }
  /// Any thread: acquire() calls asking for more bytes than a buffer has.
  [[nodiscard]] std::uint64_t too_large() const noexcept {
    return too_large_.load(std::memory_order_relaxed);
  }

 private:
  friend class FrameRef;
  friend class PooledRef<BufferPool>;
  struct alignas(kCacheLine) Slot {
    std::atomic<std::uint32_t> refs{0};
    drivers::FrameInfo info;
  };
  struct AlignedDelete {
    void operator()(std::byte* p) const noexcept;
  };

  BufferPool(std::string camera, std::uint32_t count, std::size_t buffer_bytes);
  [[nodiscard]] std::span<std::byte> bytes_of(std::uint32_t index) const noexcept {
    return {memory_.get() + static_cast<std::size_t>(index) * stride_, buffer_bytes_};
  }
  void add_ref(std::uint32_t index) noexcept;
  void drop_ref(std::uint32_t index) noexcept;

  std::string camera_;
  std::uint32_t count_;
  std::size_t buffer_bytes_;
  std::size_t stride_;  // buffer_bytes_ rounded up to the alignment
  std::unique_ptr<std::byte[], AlignedDelete> memory_;
  std::unique_ptr<Slot[]> slots_;
  IndexStack free_;
  std::atomic<std::uint32_t> in_use_{0};
  std::atomic<std::uint32_t> high_water_{0};
  std::atomic<std::uint64_t> exhausted_{0};
  std::atomic<std::uint64_t> too_large_{0};
};

inline const drivers::FrameInfo& FrameRef::info() const noexcept {
  return pool_->slots_[index_].info;
}

inline std::span<const std::byte> FrameRef::data() const noexcept {
  return pool_->bytes_of(index_).first(pool_->slots_[index_].info.bytes_used);
}

inline std::uint32_t FrameRef::use_count() const noexcept {
  return pool_ == nullptr ? 0 : pool_->slots_[index_].refs.load(std::memory_order_relaxed);
}

inline void BufferPool::add_ref(std::uint32_t index) noexcept {
  slots_[index].refs.fetch_add(1, std::memory_order_relaxed);
}

inline void BufferPool::drop_ref(std::uint32_t index) noexcept {
  // acq_rel: every reader's use of the frame happens before the buffer is reused.
  if (slots_[index].refs.fetch_sub(1, std::memory_order_acq_rel) == 1) give_back(index);
}

}  // namespace omnicap::pipeline
