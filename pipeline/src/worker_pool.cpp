#include "omnicap/pipeline/worker_pool.h"

#include <exception>

#include <spdlog/spdlog.h>

namespace omnicap::pipeline {

Result<std::unique_ptr<WorkerPool>> WorkerPool::create(std::string name, unsigned threads,
                                                       std::size_t queue_capacity) {
  if (threads == 0) threads = std::max(1u, std::thread::hardware_concurrency());
  if (threads > 1024) {
    return fail(name, "worker count " + std::to_string(threads) + " is above 1024");
  }
  if (queue_capacity == 0) return fail(name, "job queue capacity is 0");
  return std::unique_ptr<WorkerPool>(new WorkerPool(std::move(name), threads, queue_capacity));
}

WorkerPool::WorkerPool(std::string name, unsigned threads, std::size_t queue_capacity)
    : name_(std::move(name)), jobs_(queue_capacity) {
  workers_.reserve(threads);
  for (unsigned i = 0; i < threads; ++i) workers_.emplace_back([this] { work(); });
}

WorkerPool::~WorkerPool() {
  if (!joined_) {
    cancel();
    for (std::thread& t : workers_) t.join();
  }
}

bool WorkerPool::submit(Job job) {
  if (stop_.stop_requested()) return false;
  return jobs_.push(std::move(job), stop_.get_token()) == PushResult::ok;
}

bool WorkerPool::try_submit(Job job) {
  if (stop_.stop_requested()) return false;
  return jobs_.try_push(std::move(job)) == PushResult::ok;
}

void WorkerPool::cancel() {
  stop_.request_stop();
  jobs_.close();
  while (jobs_.try_pop()) discarded_.fetch_add(1, std::memory_order_relaxed);
}

void WorkerPool::shutdown() {
  if (joined_) return;
  jobs_.close();
  for (std::thread& t : workers_) t.join();
  joined_ = true;
}

void WorkerPool::work() {
  const std::stop_token stop = stop_.get_token();
  while (std::optional<Job> job = jobs_.pop(stop)) {
    if (stop.stop_requested()) {
      discarded_.fetch_add(1, std::memory_order_relaxed);
      continue;
    }
    try {
      (*job)(stop);
      completed_.fetch_add(1, std::memory_order_relaxed);
    } catch (const std::exception& e) {
      failed_.fetch_add(1, std::memory_order_relaxed);
      spdlog::error("{}: a job failed: {}", name_, e.what());
    } catch (...) {
      failed_.fetch_add(1, std::memory_order_relaxed);
      spdlog::error("{}: a job failed", name_);
    }
  }
}

}  // namespace omnicap::pipeline
