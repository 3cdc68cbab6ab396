#pragma once
// A capture session: a rig's cameras streaming into one synchronized frame ring. It opens and
// configures every camera (one CameraConfig for all, the size defaulting to each sensor's),
// derives the ring's configuration from what the cameras say (trigger sequence or timestamp
// grouping, shared or per-camera clocks, frame-id wrap), and in software trigger mode sends the
// rig-wide triggers itself at the frame rate. `omnicap capture` runs one; omnicapd will too.
//
// Threading: create(), start(), stop() and the destructor from one control thread. While it
// runs, the session's trigger thread (software trigger mode) is the cameras' control thread for
// trigger(); stop() ends it first. ring() and cameras() from any thread (the ring's own rules
// apply to what is done with it).

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "omnicap/core/error.h"
#include "omnicap/drivers/camera.h"
#include "omnicap/pipeline/frame_ring.h"

namespace omnicap::pipeline {

struct CaptureSettings {
  /// Every camera's configuration; width or height 0 = the camera's full sensor.
  drivers::CameraConfig camera;
  /// Buffers in each camera's pool.
  std::uint32_t buffers = 32;
  /// The ring's grouping tolerance and set deadline (FrameRingConfig); 0 = derived from the
  /// frame period: tolerance min(2 ms, period / 4), deadline max(100 ms, 3 periods).
  std::int64_t tolerance_ns = 0;
  std::int64_t deadline_ns = 0;
  std::vector<LosslessOptions> lossless;
  std::vector<LatestOptions> latest;
};

class CaptureSession {
 public:
  /// Opens and configures every camera (closed ones; an error names the camera and the field)
  /// and builds the ring. Nothing streams yet. Control thread.
  [[nodiscard]] static Result<std::unique_ptr<CaptureSession>> create(
      std::vector<std::unique_ptr<drivers::Camera>> cameras, const CaptureSettings& settings);
  /// Stops, then closes the cameras.
  ~CaptureSession();
  CaptureSession(const CaptureSession&) = delete;
  CaptureSession& operator=(const CaptureSession&) = delete;

  /// Starts the ring, then every camera into it (if one fails, those started are stopped again
  /// and the error names it), then the software trigger when configured. Control thread.
  [[nodiscard]] Result<void> start();
  /// Stops triggering, stops every camera, then the ring (which publishes what is open and
  /// drains its lossless consumers: FrameRing::stop). Idempotent. Control thread.
  void stop();

  [[nodiscard]] FrameRing& ring() noexcept { return *ring_; }
  [[nodiscard]] const std::vector<std::unique_ptr<drivers::Camera>>& cameras() const noexcept {
    return cameras_;
  }
  /// The configuration each camera got (its size filled in).
  [[nodiscard]] const std::vector<drivers::CameraConfig>& configs() const noexcept {
    return configs_;
  }
  /// Software trigger mode: triggers sent to all cameras so far. Any thread.
  [[nodiscard]] std::uint64_t triggers_sent() const noexcept {
    return triggers_sent_.load(std::memory_order_relaxed);
  }

 private:
  CaptureSession() = default;
  void run_triggers();

  std::vector<std::unique_ptr<drivers::Camera>> cameras_;
  std::vector<drivers::CameraConfig> configs_;
  std::unique_ptr<FrameRing> ring_;
  bool started_ = false;
  std::thread trigger_thread_;
  std::atomic<bool> stop_triggers_{false};
  std::atomic<std::uint64_t> triggers_sent_{0};
};

}  // namespace omnicap::pipeline
