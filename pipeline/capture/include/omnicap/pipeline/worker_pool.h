#pragma once
// The worker pool of the pipeline's stages (DESIGN.md): a fixed set of threads that runs `count`
// tasks of one function and returns when all are done. The renderer's stages are fork-join steps
// of a known size (one task per camera, per flow direction, per slice strip), so the pool has no
// queues and allocates nothing per run (unlike cv::parallel_for_). Stages that hand work on
// between threads do it through a BoundedQueue (bounded_queue.h).
//
// Our own rather than oneTBB: the work comes in coarse pieces (a flow strip is milliseconds) that
// run best one per core with OpenCV's own threads off, which is exactly a fixed pool; oneTBB is
// not a dependency here, and a plain std::thread pool is what TSan models with no annotations.
//
// Threading: run() is called from one thread at a time (the owner), which takes part in the
// work as worker 0; the tasks run on workers 0 .. size() - 1. Construction and destruction from
// the owner.
//
// Priority: a pool made with `nice` runs its threads at that niceness (Linux: setpriority(2) on
// each thread, which is per thread there), so that the work of a pool that may give way (the
// live preview's renderer) does, under load, and the capture and the recording do not. The
// owner's thread, worker 0, keeps its own (set_this_thread_nice).

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <thread>
#include <type_traits>
#include <vector>

namespace omnicap::pipeline {

class WorkerPool {
 public:
  /// `workers` threads in all, counting the caller of run(); at least 1. The pool's own threads
  /// at niceness `nice` (0: as their creator's).
  explicit WorkerPool(unsigned workers, int nice = 0);
  /// Joins the workers (between runs: run() has returned).
  ~WorkerPool();
  WorkerPool(const WorkerPool&) = delete;
  WorkerPool& operator=(const WorkerPool&) = delete;

  [[nodiscard]] unsigned size() const noexcept {
    return static_cast<unsigned>(threads_.size()) + 1;
  }

  /// Calls task(index, worker) for every index in [0, count), on the workers, and returns when
  /// every call has returned. `task` must not throw.
  template <typename Task>
  void run(int count, Task&& task) {
    run_erased(
        count,
        [](void* context, int index, unsigned worker) {
          (*static_cast<std::remove_reference_t<Task>*>(context))(index, worker);
        },
        &task);
  }

 private:
  using Erased = void (*)(void*, int, unsigned);
  void run_erased(int count, Erased fn, void* context);
  void work(unsigned worker);
  void loop(unsigned worker);

  std::mutex mutex_;
  std::condition_variable start_;
  std::condition_variable done_;
  std::vector<std::thread> threads_;
  Erased fn_ = nullptr;
  void* context_ = nullptr;
  int count_ = 0;
  std::atomic<int> next_{0};
  unsigned busy_ = 0;
  std::uint64_t generation_ = 0;
  bool stop_ = false;
};

/// The calling thread's niceness to `nice` (-20 .. 19; higher gives way); whether it did.
/// Raising it needs no privilege, lowering it CAP_SYS_NICE.
[[nodiscard]] bool set_this_thread_nice(int nice);
/// The calling thread's niceness.
[[nodiscard]] int this_thread_nice();

}  // namespace omnicap::pipeline
