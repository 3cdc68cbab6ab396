#pragma once
// CameraEvents: the listener of the driver tests (sim, V4L2, Aravis). It keeps everything a
// streaming camera reported, in order: each frame's FrameInfo and a copy of its bytes, the losses,
// the errors and the reconnections, for the test's thread to wait on and read.
//
// Buffers: without a pool each lease is given back as soon as its bytes are copied; with one it
// first becomes a FrameRef of that pool, as the ring turns them, and from_pool says whether every
// lease was the pool's own buffer. hold(true) keeps them instead (a consumer that holds every
// frame), hold(false) gives the held ones back.
//
// Threading: the driver's threads call the listener; the test's thread reads the fields after the
// camera stopped, inside wait()'s predicate, or through the locked accessors.

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <type_traits>
#include <vector>

#include "omnicap/drivers/camera.h"
#include "omnicap/pipeline/buffer_pool.h"

namespace omnicap::test {

class CameraEvents final : public drivers::CameraListener {
 public:
  struct Frame {
    drivers::FrameInfo info;
    std::vector<std::uint8_t> bytes;  ///< info.bytes_used of them
  };

  CameraEvents() = default;
  explicit CameraEvents(pipeline::BufferPool& pool) : pool_(&pool) {}

  void on_frame(drivers::FrameBuffer buffer, const drivers::FrameInfo& info) noexcept override {
    std::lock_guard lock(mutex_);
    const auto data = buffer.data().first(std::min(info.bytes_used, buffer.data().size()));
    const auto* p = reinterpret_cast<const std::uint8_t*>(data.data());
    frames.push_back({info, std::vector<std::uint8_t>(p, p + data.size())});
    if (pool_ != nullptr) {
      from_pool = from_pool && buffer.owner() == pool_;
      pipeline::FrameRef ref = pool_->share(std::move(buffer), info);
      if (hold_) held_refs_.push_back(std::move(ref));
    } else if (hold_) {
      held_leases_.push_back(std::move(buffer));
    }
    changed_.notify_all();
  }
  void on_lost(const drivers::FrameLoss& loss) noexcept override {
    std::lock_guard lock(mutex_);
    losses.push_back(loss);
    changed_.notify_all();
  }
  void on_error(const drivers::CameraError& error) noexcept override {
    std::lock_guard lock(mutex_);
    errors.push_back(error);
    changed_.notify_all();
  }
  void on_back() noexcept override {
    std::lock_guard lock(mutex_);
    ++backs;
    changed_.notify_all();
  }

  /// Keep every frame's buffer from now on (true), or give the held ones back and stop (false).
  void hold(bool keep) {
    std::lock_guard lock(mutex_);
    hold_ = keep;
    if (!keep) {
      held_leases_.clear();
      held_refs_.clear();
    }
  }

  /// Waits until `done` holds, up to `timeout`; `done` is called under the lock, with no
  /// argument or with this object.
  template <typename Done>
  bool wait(Done done, std::chrono::milliseconds timeout = std::chrono::seconds(5)) {
    std::unique_lock lock(mutex_);
    return changed_.wait_for(lock, timeout, [&] {
      if constexpr (std::is_invocable_v<Done, const CameraEvents&>) {
        return done(*this);
      } else {
        return done();
      }
    });
  }

  [[nodiscard]] std::size_t frame_count() {
    std::lock_guard lock(mutex_);
    return frames.size();
  }
  /// The frames' infos so far, in order.
  [[nodiscard]] std::vector<drivers::FrameInfo> infos() {
    std::lock_guard lock(mutex_);
    std::vector<drivers::FrameInfo> out;
    for (const Frame& f : frames) out.push_back(f.info);
    return out;
  }

  std::vector<Frame> frames;
  std::vector<drivers::FrameLoss> losses;
  std::vector<drivers::CameraError> errors;
  int backs = 0;
  bool from_pool = true;

 private:
  pipeline::BufferPool* pool_ = nullptr;
  bool hold_ = false;
  std::vector<drivers::FrameBuffer> held_leases_;
  std::vector<pipeline::FrameRef> held_refs_;
  std::mutex mutex_;
  std::condition_variable changed_;
};

}  // namespace omnicap::test
