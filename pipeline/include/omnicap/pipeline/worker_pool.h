#pragma once
// The worker pool that runs pipeline stages (rectify, flow, interpolate, slices): a fixed number
// of std::jthreads taking jobs from a bounded queue, with cancellation through std::stop_token.
// connect() runs a stage between two BoundedQueues on it.
//
// Why our own and not oneTBB: oneTBB is not installed here (adding it means a new dependency in
// scripts/install-deps for every machine and CI), and the stages do not need what it is good at.
// Their work comes in coarse pieces (one optical-flow pair is 3-100 ms, DESIGN.md) and runs
// best one piece per core with OpenCV's own threading off, which is exactly a fixed pool of N
// threads; there is nothing to gain from work stealing at that grain. What they do need is what
// TBB's flow graph does not give as such: bounded queues whose drops are counted, a close that
// stops a chain of stages in order, and cancellation that a job sees. And a plain std::thread
// pool is what TSan models fully, with no annotations or suppressions. If fine-grained
// data-parallel loops show up later (per-row remapping), oneTBB's parallel_for is the candidate.
//
// Threading: create(), cancel(), shutdown() and the destructor from a control thread; submit()
// and try_submit() from any thread (jobs may submit more jobs); the counters from any thread.

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <stop_token>
#include <string>
#include <thread>
#include <type_traits>
#include <utility>
#include <vector>

#include "omnicap/core/error.h"
#include "omnicap/pipeline/bounded_queue.h"

namespace omnicap::pipeline {

class WorkerPool {
 public:
  /// A job gets the pool's stop token: it should return soon after cancel() is requested.
  using Job = std::function<void(std::stop_token)>;

  /// `threads` workers (0 = one per core) and room for `queue_capacity` waiting jobs. `name`
  /// names the pool in messages. Fails for a zero queue capacity or more than 1024 threads.
  [[nodiscard]] static Result<std::unique_ptr<WorkerPool>> create(std::string name,
                                                                  unsigned threads,
                                                                  std::size_t queue_capacity);
  /// Cancels and joins (shutdown() first to let queued jobs run).
  ~WorkerPool();
  WorkerPool(const WorkerPool&) = delete;
  WorkerPool& operator=(const WorkerPool&) = delete;

  /// Queues `job`, waiting for room; false once the pool is shutting down or cancelled.
  bool submit(Job job);
  /// Queues `job` if there is room, else drops it (counted); false if not queued.
  bool try_submit(Job job);
  /// Requests stop: running jobs see their token, waiting ones are discarded (counted), and
  /// nothing new is accepted. Returns at once; the destructor joins.
  void cancel();
  /// Accepts nothing new, runs every queued job, and joins the workers. Idempotent.
  void shutdown();

  [[nodiscard]] const std::string& name() const noexcept { return name_; }
  [[nodiscard]] unsigned threads() const noexcept { return static_cast<unsigned>(workers_.size()); }
  [[nodiscard]] std::stop_token stop_token() const noexcept { return stop_.get_token(); }
  [[nodiscard]] std::uint64_t completed() const noexcept {
    return completed_.load(std::memory_order_relaxed);
  }
  /// Jobs that ended in an exception (caught, counted, logged: a bug in the job).
  [[nodiscard]] std::uint64_t failed() const noexcept {
    return failed_.load(std::memory_order_relaxed);
  }
  /// Jobs cancel() threw away before they ran.
  [[nodiscard]] std::uint64_t discarded() const noexcept {
    return discarded_.load(std::memory_order_relaxed);
  }
  /// Jobs try_submit() dropped for want of room.
  [[nodiscard]] std::uint64_t dropped() const { return jobs_.dropped(); }

 private:
  WorkerPool(std::string name, unsigned threads, std::size_t queue_capacity);
  void work();

  std::string name_;
  std::stop_source stop_;
  BoundedQueue<Job> jobs_;
  std::atomic<std::uint64_t> completed_{0};
  std::atomic<std::uint64_t> failed_{0};
  std::atomic<std::uint64_t> discarded_{0};
  std::vector<std::thread> workers_;
  bool joined_ = false;
};

/// What a running stage has done so far (connect()).
struct StageCounters {
  std::atomic<std::uint64_t> taken{0};     ///< items taken from the input
  std::atomic<std::uint64_t> produced{0};  ///< results pushed to the output
  std::atomic<std::uint64_t> filtered{0};  ///< items the function returned none for
  std::atomic<std::uint64_t> refused{0};   ///< results the closed output did not take
  std::atomic<unsigned> running{0};        ///< jobs of the stage still running
};

/// Runs a stage on `parallelism` jobs of `pool`: each takes items from `in` until it is closed
/// and empty (or the pool is cancelled), calls fn(std::move(item), stop_token) -> std::optional
/// <Out>, and pushes each result to `out`, waiting for room (back-pressure). When the last job
/// of the stage ends, `out` is closed, so closing the first queue of a chain drains and stops
/// the chain in order. With parallelism > 1 results may leave in another order than items came.
/// The queues and `counters` must outlive the stage; the pool must have `parallelism` threads
/// free for it (each job runs the whole stage). Control thread; fails when the pool refuses.
template <typename In, typename Out, typename Fn>
[[nodiscard]] Result<void> connect(WorkerPool& pool, BoundedQueue<In>& in, BoundedQueue<Out>& out,
                                   Fn fn, unsigned parallelism, StageCounters& counters) {
  static_assert(std::is_invocable_r_v<std::optional<Out>, Fn&, In&&, std::stop_token>,
                "fn(In&&, std::stop_token) must return std::optional<Out>");
  if (parallelism == 0 || parallelism > pool.threads()) {
    return fail(pool.name(), "stage parallelism " + std::to_string(parallelism) +
                                 " is outside 1.." + std::to_string(pool.threads()));
  }
  auto shared_fn = std::make_shared<Fn>(std::move(fn));
  counters.running.fetch_add(parallelism, std::memory_order_relaxed);
  for (unsigned i = 0; i < parallelism; ++i) {
    const bool queued = pool.submit([&in, &out, &counters, shared_fn](std::stop_token stop) {
      while (!stop.stop_requested()) {
        std::optional<In> item = in.pop(stop);
        if (!item) break;
        counters.taken.fetch_add(1, std::memory_order_relaxed);
        std::optional<Out> result = (*shared_fn)(std::move(*item), stop);
        if (!result) {
          counters.filtered.fetch_add(1, std::memory_order_relaxed);
          continue;
        }
        if (out.push(std::move(*result), stop) != PushResult::ok) {
          counters.refused.fetch_add(1, std::memory_order_relaxed);
        } else {
          counters.produced.fetch_add(1, std::memory_order_relaxed);
        }
      }
      if (counters.running.fetch_sub(1, std::memory_order_acq_rel) == 1) out.close();
    });
    if (!queued) {
      // The jobs not queued will never close `out`: account for them here.
      const unsigned missing = parallelism - i;
      if (counters.running.fetch_sub(missing, std::memory_order_acq_rel) == missing) out.close();
      return fail(pool.name(), "the pool is shutting down");
    }
  }
  return {};
}

}  // namespace omnicap::pipeline
