#include "omnicap/pipeline/buffer_pool.h"

#include <cassert>
#include <cstring>
#include <new>

namespace omnicap::pipeline {

namespace {
constexpr std::size_t kAlignment = kCacheLine;
}

void BufferPool::AlignedDelete::operator()(std::byte* p) const noexcept {
  ::operator delete[](p, std::align_val_t{kAlignment});
}

Result<std::unique_ptr<BufferPool>> BufferPool::create(std::string camera, std::uint32_t count,
                                                       std::size_t buffer_bytes) {
  if (count == 0 || count > 65536) {
    return fail(camera, "buffer count " + std::to_string(count) + " is outside 1..65536");
  }
  if (buffer_bytes == 0) return fail(camera, "buffer size is 0 bytes");
  return std::unique_ptr<BufferPool>(new BufferPool(std::move(camera), count, buffer_bytes));
}

BufferPool::BufferPool(std::string camera, std::uint32_t count, std::size_t buffer_bytes)
    : camera_(std::move(camera)),
      count_(count),
      buffer_bytes_(buffer_bytes),
      stride_((buffer_bytes + kAlignment - 1) / kAlignment * kAlignment),
      slots_(std::make_unique<Slot[]>(count)),
      free_(count) {
  const std::size_t total = stride_ * count;
  memory_.reset(static_cast<std::byte*>(::operator new[](total, std::align_val_t{kAlignment})));
  // Touch every page now, so that the first frames do not pay for page faults.
  std::memset(memory_.get(), 0, total);
}

BufferPool::~BufferPool() {
  // A lease or FrameRef outliving its pool is a bug of the code holding it.
  assert(in_use_.load() == 0 && "BufferPool destroyed while buffers are still lent out");
}

drivers::FrameBuffer BufferPool::acquire(std::size_t bytes) noexcept {
  if (bytes > buffer_bytes_) {
    too_large_.fetch_add(1, std::memory_order_relaxed);
    return {};
  }
  const std::optional<std::uint32_t> index = free_.pop();
  if (!index) {
    exhausted_.fetch_add(1, std::memory_order_relaxed);
    return {};
  }
  const std::uint32_t used = in_use_.fetch_add(1, std::memory_order_relaxed) + 1;
  std::uint32_t high = high_water_.load(std::memory_order_relaxed);
  while (used > high && !high_water_.compare_exchange_weak(high, used, std::memory_order_relaxed)) {
  }
  return drivers::FrameBuffer(this, *index, bytes_of(*index));
}

void BufferPool::give_back(std::uint32_t index) noexcept {
  assert(index < count_);
  in_use_.fetch_sub(1, std::memory_order_relaxed);
  free_.push(index);
}

FrameRef BufferPool::share(drivers::FrameBuffer&& buffer, const drivers::FrameInfo& info) noexcept {
  if (!buffer) return {};
  assert(buffer.owner() == this && "share() of a lease from another pool");
  const std::uint32_t index = buffer.release();
  Slot& slot = slots_[index];
  slot.info = info;
  if (slot.info.bytes_used > buffer_bytes_) slot.info.bytes_used = buffer_bytes_;
  // The lease holder owns the buffer alone: no other thread looks at refs until it is shared.
  slot.refs.store(1, std::memory_order_relaxed);
  return FrameRef(this, index);
}

}  // namespace omnicap::pipeline
