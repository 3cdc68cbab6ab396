#pragma once
// A capture session: a rig's cameras streaming into one synchronized frame ring. It opens and
// configures every camera (one CameraConfig for all, the size defaulting to each sensor's),
// derives the ring's configuration from what the cameras say (trigger sequence or timestamp
// grouping, frame-id wrap, and the clock: see below), and in software or action trigger mode
// sends the rig-wide triggers itself at the frame rate. `omnicap capture` and omnicapd run one.
//
// The clock. The ring groups device timestamps as they are (ClockDomain::shared) only when every
// camera's clock_state() is shared: cameras whose PTP is still locking are waited for (at most
// clock_lock_timeout), and if one is not shared then, the session names it (clock(), a warning
// in the log) and the ring maps each camera's clock onto the host's instead (per_camera), so the
// take is still grouped, within the tolerance of that mapping rather than of PTP's. While a rig
// that was one clock streams, the session's clock watch reads every PTP camera's state again
// each clock_watch_interval; a camera that lost its lock (or drifted out of tolerance) is named
// in clock() from then on, shared turns false and the log warns once (the ring cannot change
// its grouping mid-take: sets after the loss may show the camera's drift as skew).
//
// Threading: create(), start(), stop() and the destructor from one control thread. While it
// runs, the session's trigger thread (software or action trigger mode) is the cameras' control
// thread for trigger() and the rig trigger; stop() ends it first. The clock watch thread reads
// the cameras' clock_state() beside it (the Aravis driver runs each call on the camera's own
// thread). ring(), cameras(), clock() and trigger_stats() from any thread (the ring's own rules
// apply to what is done with it).

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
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
  /// How long create() waits for cameras whose PTP is locking to lock within tolerance.
  std::chrono::milliseconds clock_lock_timeout{20000};
  /// Asked while create() waits for the cameras' PTP lock: true gives up (create fails saying
  /// so), so that a daemon told to stop need not wait out clock_lock_timeout. May be empty.
  std::function<bool()> cancelled;
  /// While streaming, how often a rig that is one clock reads its PTP cameras' states again.
  std::chrono::milliseconds clock_watch_interval{1000};
  /// Action trigger mode: makes the rig's trigger for the configured cameras (their driver's:
  /// rig_cameras.h's action_trigger_factory). `time_source` is the index of a camera whose clock
  /// is shared, to read the time line from.
  std::function<Result<std::unique_ptr<drivers::RigTrigger>>(
      const std::vector<std::unique_ptr<drivers::Camera>>& cameras, std::size_t time_source)>
      make_rig_trigger;
};

/// Whether the rig's cameras share one clock, as create() found it.
struct ClockReport {
  /// Every camera's clock is the rig's: the ring groups device times as they are.
  bool shared = false;
  /// Some camera was asked to join the rig's clock (PTP): then not being shared is a fault to
  /// show, not the rig's nature.
  bool ptp = false;
  struct Camera {
    std::string id;  ///< the camera's device id
    drivers::ClockState state;
  };
  std::vector<Camera> cameras;  ///< in ring order
  /// The cameras whose clock is not the rig's (ids), in ring order.
  [[nodiscard]] std::vector<std::string> unlocked() const;
  /// "cam03 (PtpStatus Listening), cam07 (...)": the unlocked cameras and why.
  [[nodiscard]] std::string unlocked_text() const;
};

/// The rig trigger's counts (action trigger mode), per camera in ring order.
struct TriggerStats {
  std::uint64_t sent = 0;
  std::uint64_t failed = 0;               ///< fire() errors (a socket, the time line)
  std::vector<std::uint64_t> unanswered;  ///< triggers a camera did not acknowledge
  std::vector<std::uint64_t> late;        ///< triggers a camera got after their time
  std::string last_error;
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
  /// Software or action trigger mode: triggers sent to all cameras so far. Any thread.
  [[nodiscard]] std::uint64_t triggers_sent() const noexcept {
    return triggers_sent_.load(std::memory_order_relaxed);
  }
  /// What create() found of the cameras' clocks, and what the clock watch found since. Any
  /// thread (a copy).
  [[nodiscard]] ClockReport clock() const;
  /// Action trigger mode: the rig trigger's counts so far. Any thread.
  [[nodiscard]] TriggerStats trigger_stats() const;

 private:
  CaptureSession() = default;
  void run_triggers();
  void run_rig_trigger();
  void run_clock_watch();
  /// Fills clock_: each camera's clock state, waiting up to `timeout` for those locking (an
  /// error only when `cancelled` says to give up).
  [[nodiscard]] Result<void> settle_clocks(std::chrono::milliseconds timeout,
                                           const std::function<bool()>& cancelled);

  std::vector<std::unique_ptr<drivers::Camera>> cameras_;
  std::unique_ptr<drivers::RigTrigger> rig_trigger_;  // uses cameras_: declared after them
  std::vector<drivers::CameraConfig> configs_;
  mutable std::mutex clock_mutex_;
  ClockReport clock_;  // guarded by clock_mutex_ once the clock watch runs
  std::chrono::milliseconds clock_watch_interval_{1000};
  std::thread clock_thread_;
  std::mutex clock_watch_mutex_;
  std::condition_variable clock_watch_wake_;
  bool stop_clock_watch_ = false;  // guarded by clock_watch_mutex_
  mutable std::mutex trigger_mutex_;
  TriggerStats trigger_stats_;  // guarded by trigger_mutex_
  std::unique_ptr<FrameRing> ring_;
  bool started_ = false;
  std::thread trigger_thread_;
  std::atomic<bool> stop_triggers_{false};
  std::atomic<std::uint64_t> triggers_sent_{0};
};

}  // namespace omnicap::pipeline
