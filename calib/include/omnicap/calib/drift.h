#pragma once
// Drift on set (issue 26, point 5): does the rig in use still fit the cameras? Features of one
// synchronized set are matched between ring neighbours under the rig's poses and each pair is
// rectified with them; the rows of a match then agree for poses that are right, at any depth.
// A camera knocked on set shifts or tilts its rows against both its neighbours, so the vertical
// residual of both its ring pairs rises above the threshold: that camera is named. A pair over
// the threshold whose cameras' other pairs are fine is named as a pair.
//
// check_drift is one such check (pure; any thread). DriftMonitor runs it every few seconds on a
// thread of its own, at a lower scheduling priority than capture and recording, from a
// latest-only consumer of the frame ring: the live preview (`omnicap preview`) shows its warnings
// in the HUD, omnicapd in /status and /metrics.

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "omnicap/calib/extrinsics.h"  // FrameSet
#include "omnicap/config/rig.h"
#include "omnicap/core/error.h"
#include "omnicap/pipeline/frame_ring.h"

namespace omnicap::calib {

struct DriftOptions {
  /// A ring pair's vertical residual (pixels of the camera's own image) above which it counts as
  /// moved: sim16's pairs under its true rig stay below 0.4 px, a camera pitched by 0.1 degree
  /// raises its two to 1.1 px (build/bench/bench_calib_extrinsics).
  double threshold_px = 1.0;
  /// Features per image (the check's cost grows with it).
  int max_features = 1200;
  /// Images wider than this are matched at a scale that makes them this wide (residuals are
  /// still reported in the camera's own pixels); 0 = always at full size.
  int working_width = 640;
  /// A pair with fewer matches is not checked (the scene too plain where the two overlap).
  std::size_t min_matches = 30;
  /// How far from its epipolar line under the rig's poses a match may lie (pixels): wide enough
  /// for a knocked camera, as in ExtrinsicsOptions.
  double epipolar_px = 40;
};

/// One ring pair (a, a+1) under the rig in use.
struct PairDrift {
  std::size_t a = 0, b = 0;  ///< camera indices
  std::size_t matches = 0;
  /// Robust RMS of the rectified row differences of its matches (the largest tenth left out,
  /// so that a few false matches do not raise it), pixels; negative when unchecked.
  double vertical_residual_px = -1;
  bool checked = false;   ///< had min_matches
  bool exceeded = false;  ///< checked and over the threshold
};

struct DriftReport {
  std::vector<PairDrift> pairs;       ///< ring pairs, (0,1), (1,2), ... (n-1,0)
  std::vector<std::size_t> suspects;  ///< cameras whose both ring pairs exceeded
  /// For the operator, each naming the camera or pair and the figures; empty when all is well.
  std::vector<std::string> warnings;
  std::size_t unchecked = 0;  ///< pairs with too few matches
  double seconds = 0;         ///< the check's own time
};

/// One check of `set` (per rig camera, in the rig's order, 8- or 16-bit grey or BGR, the
/// camera's full size) under `rig`'s poses. Fails naming the camera when an image is missing or
/// of the wrong size, and with "cancelled" once `cancel` (when given) is set: it is read before
/// each camera's features and each pair, so that a daemon stopping does not wait for a whole
/// check. Pure; any thread.
[[nodiscard]] Result<DriftReport> check_drift(const config::Rig& rig, const FrameSet& set,
                                              const DriftOptions& options = {},
                                              const std::atomic<bool>* cancel = nullptr);

struct DriftMonitorOptions {
  DriftOptions check;
  /// Seconds between the start of one check and the next.
  double interval_s = 5;
  /// Added to the check thread's nice value (Linux: per thread), so that capture, recording and
  /// the preview come first; 0 leaves it as is.
  int nice = 10;
};

/// What the monitor last found.
struct DriftStatus {
  std::uint64_t checks = 0;    ///< checks done since start
  std::uint64_t sequence = 0;  ///< the set of the last check
  /// Steady-clock time the last check finished; 0 before the first.
  std::int64_t checked_ns = 0;
  DriftReport last;   ///< of the last check that ran
  std::string error;  ///< the last check's failure, empty when it ran
};

/// One line for a HUD or a status page: when the last check ran and what it found ("drift
/// check 2 s ago: 16 pairs within 1.0 px (worst 0.12 px)"), that none has run yet, or why it
/// failed. `now_ns` on the steady clock, as DriftStatus::checked_ns. Pure; any thread.
[[nodiscard]] std::string drift_summary(const DriftStatus& status, double threshold_px,
                                        std::int64_t now_ns);

/// Runs check_drift on the newest complete set of a latest-only consumer every interval_s, on a
/// thread of its own. Control calls (create, start, stop, destruction) from one thread;
/// status() from any.
class DriftMonitor {
 public:
  /// Refused naming the option when interval_s or threshold_px is not positive, or the rig has
  /// fewer than 2 cameras. `consumer` must outlive the monitor.
  [[nodiscard]] static Result<std::unique_ptr<DriftMonitor>> create(
      const config::Rig& rig, pipeline::LatestConsumer& consumer,
      const DriftMonitorOptions& options);
  ~DriftMonitor();  ///< stops
  DriftMonitor(const DriftMonitor&) = delete;
  DriftMonitor& operator=(const DriftMonitor&) = delete;

  void start();  ///< the first check as soon as a set arrives
  void stop();   ///< cancels a check in progress and waits for it to give up; idempotent

  [[nodiscard]] DriftStatus status() const;
  [[nodiscard]] const DriftMonitorOptions& options() const noexcept { return options_; }

 private:
  DriftMonitor(const config::Rig& rig, pipeline::LatestConsumer& consumer,
               const DriftMonitorOptions& options);
  void run();

  config::Rig rig_;
  pipeline::LatestConsumer& consumer_;
  DriftMonitorOptions options_;
  std::thread thread_;
  std::mutex stop_mutex_;  // with stop_cv_: wakes the wait between checks at once on stop()
  std::condition_variable stop_cv_;
  bool stop_ = false;
  std::atomic<bool> cancel_{false};  // set by stop(): a check in progress gives up

  mutable std::mutex mutex_;  // guards status_
  DriftStatus status_;
};

}  // namespace omnicap::calib
