#pragma once
// PooledRef: the reference-counted handle on slot `index` of a fixed pool that FrameRef (a frame
// in a camera's BufferPool) and SetRef (a set in the SetPool) both are. Copying adds a reference
// (Pool::add_ref), destroying or reset() drops one (Pool::drop_ref, which frees the slot when it
// was the last); moving hands the reference over. Two words, no allocation. The pool befriends
// PooledRef<Pool> for add_ref/drop_ref; the derived handle adds what its slot holds.
//
// Threading: any thread; one handle object is not shared between threads unsynchronized (copy
// it instead). The pool must outlive every handle on it.

#include <cstdint>
#include <utility>

namespace omnicap::pipeline {

template <typename Pool>
class PooledRef {
 public:
  PooledRef() = default;
  PooledRef(const PooledRef& other) noexcept : pool_(other.pool_), index_(other.index_) {
    if (pool_ != nullptr) pool_->add_ref(index_);
  }
  PooledRef(PooledRef&& other) noexcept
      : pool_(std::exchange(other.pool_, nullptr)), index_(other.index_) {}
  PooledRef& operator=(const PooledRef& other) noexcept {
    if (this != &other) {
      if (other.pool_ != nullptr) other.pool_->add_ref(other.index_);
      reset();
      pool_ = other.pool_;
      index_ = other.index_;
    }
    return *this;
  }
  PooledRef& operator=(PooledRef&& other) noexcept {
    if (this != &other) {
      reset();
      pool_ = std::exchange(other.pool_, nullptr);
      index_ = other.index_;
    }
    return *this;
  }
  ~PooledRef() { reset(); }

  [[nodiscard]] explicit operator bool() const noexcept { return pool_ != nullptr; }
  /// Drops this reference now.
  void reset() noexcept {
    if (pool_ != nullptr) std::exchange(pool_, nullptr)->drop_ref(index_);
  }

 protected:
  /// Takes over a reference the pool already counted.
  PooledRef(Pool* pool, std::uint32_t index) noexcept : pool_(pool), index_(index) {}

  Pool* pool_ = nullptr;
  std::uint32_t index_ = 0;
};

}  // namespace omnicap::pipeline
