// WorkerPool (worker_pool.h).

#include "omnicap/pipeline/worker_pool.h"

#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>

namespace omnicap::pipeline {

// Linux's setpriority(PRIO_PROCESS, tid) sets one thread's niceness (setpriority(2), "BUGS": the
// threads of a process do not share one, as POSIX would have it).
bool set_this_thread_nice(int nice) {
  return ::setpriority(PRIO_PROCESS, static_cast<id_t>(::gettid()), nice) == 0;
}

int this_thread_nice() {
  errno = 0;
  return ::getpriority(PRIO_PROCESS, static_cast<id_t>(::gettid()));
}

WorkerPool::WorkerPool(unsigned workers, int nice) {
  const unsigned helpers = std::max(1U, workers) - 1;
  threads_.reserve(helpers);
  for (unsigned i = 0; i < helpers; ++i) {
    threads_.emplace_back([this, i, nice] {
      // A failure leaves the thread at its creator's priority: the work is done all the same.
      if (nice != 0) (void)set_this_thread_nice(nice);
      loop(i + 1);
    });
  }
}

WorkerPool::~WorkerPool() {
  {
    std::lock_guard lock(mutex_);
    stop_ = true;
  }
  start_.notify_all();
  for (std::thread& t : threads_) t.join();
}

void WorkerPool::work(unsigned worker) {
  for (int i = next_.fetch_add(1, std::memory_order_relaxed); i < count_;
       i = next_.fetch_add(1, std::memory_order_relaxed)) {
    fn_(context_, i, worker);
  }
}

void WorkerPool::run_erased(int count, Erased fn, void* context) {
  if (count <= 0) return;
  {
    std::lock_guard lock(mutex_);
    fn_ = fn;
    context_ = context;
    count_ = count;
    next_.store(0, std::memory_order_relaxed);
    busy_ = static_cast<unsigned>(threads_.size());
    ++generation_;
  }
  start_.notify_all();
  work(0);
  std::unique_lock lock(mutex_);
  done_.wait(lock, [this] { return busy_ == 0; });
}

void WorkerPool::loop(unsigned worker) {
  std::uint64_t seen = 0;
  for (;;) {
    {
      std::unique_lock lock(mutex_);
      start_.wait(lock, [&] { return stop_ || generation_ != seen; });
      if (stop_) return;
      seen = generation_;
    }
    work(worker);
    {
      std::lock_guard lock(mutex_);
      --busy_;
    }
    done_.notify_one();
  }
}

}  // namespace omnicap::pipeline
