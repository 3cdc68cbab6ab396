#pragma once
// Waking one sleeping thread (the synchronizer, or a lossless consumer) without a lock on the
// busy path. Notifiers set an atomic flag; only the notifier that turns it on, and only while the
// waiter is actually asleep, takes the mutex to signal the condition variable. While the waiter is
// busy, notify() costs one atomic exchange and one load; 16 cameras delivering at once wake it
// once. (A mutex and condition variable rather than a futex or std::counting_semaphore: g++ 12's
// timed semaphore waits have known hangs (GCC PR 104928), and TSan models the condition variable.)
//
// Protocol, waiter: consume() -> look for work -> none: wait_until(deadline) -> consume() ...
// Dekker on `pending_` and `sleeping_` (sequentially consistent operations, no fences): either the
// waiter sees the flag before it sleeps, or the notifier sees the waiter asleep and signals it
// under the mutex the waiter holds until it waits.
//
// Threading: notify() from any threads; consume() and wait_until() from the one waiting thread.

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <mutex>

namespace omnicap::pipeline {

class Waker {
 public:
  /// Any thread, after publishing work for the waiter.
  void notify() noexcept {
    if (pending_.exchange(true, std::memory_order_seq_cst)) return;  // already on its way
    if (sleeping_.load(std::memory_order_seq_cst)) {
      std::lock_guard<std::mutex> lock(mutex_);
      cv_.notify_one();
    }
  }

  /// Waiting thread, before it looks for work: clears the flag; true when it was set.
  bool consume() noexcept { return pending_.exchange(false, std::memory_order_seq_cst); }

  /// Waiting thread: sleeps until notified (since the last consume()) or until `deadline`.
  template <typename Clock, typename Duration>
  void wait_until(const std::chrono::time_point<Clock, Duration>& deadline) {
    std::unique_lock<std::mutex> lock(mutex_);
    sleeping_.store(true, std::memory_order_seq_cst);
    while (!pending_.load(std::memory_order_seq_cst)) {
      if (cv_.wait_until(lock, deadline) == std::cv_status::timeout) break;
    }
    sleeping_.store(false, std::memory_order_seq_cst);
  }

 private:
  std::atomic<bool> pending_{false};
  std::atomic<bool> sleeping_{false};
  std::mutex mutex_;
  std::condition_variable cv_;
};

}  // namespace omnicap::pipeline
