#pragma once
// A fixed set of threads that runs `count` tasks of one function and returns when all are done:
// the renderer's parallel loops (one task per camera, per flow direction, per slice strip).
// Unlike cv::parallel_for_ it allocates nothing per call, and unlike the WorkerPool of
// worker_pool.h it has no queues: a render is a few fork-join steps, each of a known size.
//
// Threading: run() is called from one thread at a time (the owner), which takes part in the
// work as worker 0; the tasks run on workers 0 .. size() - 1.

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <thread>
#include <vector>

namespace omnicap::pipeline::detail {

class TaskPool {
 public:
  /// `workers` threads in all, counting the caller of run(); at least 1.
  explicit TaskPool(unsigned workers);
  ~TaskPool();
  TaskPool(const TaskPool&) = delete;
  TaskPool& operator=(const TaskPool&) = delete;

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

}  // namespace omnicap::pipeline::detail
