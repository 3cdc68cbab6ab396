#pragma once
// A bounded multi-producer multi-consumer queue between pipeline stages (COLMAP's JobQueue,
// rosbag2's message cache): a fixed ring of slots allocated once, a mutex and two condition
// variables. Stages move work items of milliseconds each (a flow pair, a slice), not frames, so
// a lock here costs nothing measurable; the lock-free path is the frame ring's. Waiters are
// notified with the mutex held: a thread that sees the queue closed (or takes its last item) may
// destroy it at once, and no other thread is then still inside it.
//
//  - push() waits for room: back-pressure on the stage before.
//  - try_push() never waits: when full the item is dropped and counted (dropped()).
//  - close() stops the queue: pushes are refused from then on, pops drain what is left and then
//    return none, and every waiting thread wakes. Closing the first queue of a chain of stages
//    stops the chain in order (a take's render: reader -> renderer -> encoder).
//  - A std::stop_token cancels a waiting push or pop (cancellation of a stage's job).
//
// Threading: every function from any thread.

#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <stop_token>
#include <utility>

namespace omnicap::pipeline {

enum class PushResult : std::uint8_t {
  ok,
  dropped,  ///< try_push on a full queue: the item is gone, counted
  closed,   ///< the queue is closed (or the wait was cancelled): the item was not taken
};

template <typename T>
class BoundedQueue {
 public:
  /// Room for `capacity` items (at least 1). Any thread.
  explicit BoundedQueue(std::size_t capacity)
      : capacity_(capacity == 0 ? 1 : capacity),
        slots_(std::make_unique<std::optional<T>[]>(capacity_)) {}
  BoundedQueue(const BoundedQueue&) = delete;
  BoundedQueue& operator=(const BoundedQueue&) = delete;

  /// Appends `item`, waiting while the queue is full. Returns closed (item left as it was) when
  /// the queue is or gets closed, or `stop` is requested while waiting.
  PushResult push(T&& item, std::stop_token stop = {}) {
    std::unique_lock<std::mutex> lock(mutex_);
    room_.wait(lock, stop, [&] { return closed_ || size_ < capacity_; });
    if (closed_ || size_ >= capacity_) return PushResult::closed;
    put(std::move(item));
    items_.notify_one();
    return PushResult::ok;
  }

  /// Appends `item` if there is room, else drops it (counted). Never waits.
  PushResult try_push(T&& item) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (closed_) return PushResult::closed;
    if (size_ >= capacity_) {
      ++dropped_;
      return PushResult::dropped;
    }
    put(std::move(item));
    items_.notify_one();
    return PushResult::ok;
  }

  /// The oldest item, waiting while the queue is empty; none once it is closed and empty, or
  /// when `stop` is requested while waiting.
  std::optional<T> pop(std::stop_token stop = {}) {
    std::unique_lock<std::mutex> lock(mutex_);
    items_.wait(lock, stop, [&] { return closed_ || size_ > 0; });
    if (size_ == 0) return std::nullopt;
    std::optional<T> item = take();
    room_.notify_one();
    return item;
  }

  /// The oldest item, or none now.
  std::optional<T> try_pop() {
    std::unique_lock<std::mutex> lock(mutex_);
    if (size_ == 0) return std::nullopt;
    std::optional<T> item = take();
    room_.notify_one();
    return item;
  }

  /// Refuses pushes from now on and wakes every waiter; pops drain what is left. Idempotent.
  void close() {
    std::lock_guard<std::mutex> lock(mutex_);
    closed_ = true;
    items_.notify_all();
    room_.notify_all();
  }

  [[nodiscard]] bool closed() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return closed_;
  }
  [[nodiscard]] std::size_t size() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return size_;
  }
  [[nodiscard]] std::size_t capacity() const noexcept { return capacity_; }
  /// Items try_push() dropped for want of room.
  [[nodiscard]] std::uint64_t dropped() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return dropped_;
  }
  /// Items accepted so far, and the most ever waiting at once.
  [[nodiscard]] std::uint64_t pushed() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return pushed_;
  }
  [[nodiscard]] std::size_t high_water() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return high_water_;
  }

 private:
  void put(T&& item) {
    slots_[(head_ + size_) % capacity_].emplace(std::move(item));
    ++size_;
    ++pushed_;
    if (size_ > high_water_) high_water_ = size_;
  }
  std::optional<T> take() {
    std::optional<T> item(std::move(slots_[head_]));
    slots_[head_].reset();
    head_ = (head_ + 1) % capacity_;
    --size_;
    return item;
  }

  const std::size_t capacity_;
  const std::unique_ptr<std::optional<T>[]> slots_;
  mutable std::mutex mutex_;
  std::condition_variable_any items_;  // _any: waits that a std::stop_token can cancel
  std::condition_variable_any room_;
  std::size_t head_ = 0;
  std::size_t size_ = 0;
  bool closed_ = false;
  std::uint64_t dropped_ = 0;
  std::uint64_t pushed_ = 0;
  std::size_t high_water_ = 0;
};

}  // namespace omnicap::pipeline
