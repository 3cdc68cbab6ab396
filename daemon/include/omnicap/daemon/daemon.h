#pragma once
// The capture daemon's core: a rig's cameras streaming into the frame ring, the recorder that
// writes takes on request, and the live preview (a low-res stereo panorama of the newest set),
// driven through the lifecycle state machine (state.h). The control API (api_server.h) and
// omnicapd's main loop call it; it knows nothing of HTTP, JSON or signals: it answers plain
// values (daemon_status.h) and refuses a request with a Refusal and its reason, which the API
// maps to its JSON, its HTTP statuses and the Prometheus text.
//
//   cameras -> ring --lossless "recorder"--> Recorder (recording) | the sink thread (otherwise:
//                  |                          the sets are let go at once, so nothing backs up)
//                  +--latest "preview"-----> pipeline::LivePreview, at most preview.rate_hz
//                  |                         -> /snapshot.png and the shared-memory channel
//                  |                            (pipeline/preview_channel.h) that
//                  |                            `omnicap preview --api` reads
//                  +--latest "sets"--------> latest_set(): the newest complete set, copied out
//                  |                         on the API's thread when a client asks for it
//                  |                         (GET /sets/latest.tar, record/set_archive.h)
//                  +--latest "drift"-------> calib::DriftMonitor, every drift.interval_s: the
//                                            rig in use against the images (/status "drift")
//
// The ring is made once per start with its recorder consumer: a take starts and ends while the
// cameras stream on (Recorder::request_stop), and between takes the sink thread holds the
// consumer. A take is `recording.dir/<name>`; the name is [A-Za-z0-9_-]+ (no path tricks).
//
// Threading: every public function may be called from any thread; the control requests (start,
// stop, start_recording, stop_recording, set_feature, reload, poll) are serialized by one mutex
// (camera control calls thereby come from one thread at a time, as camera.h requires), and
// status(), metrics(), snapshot() and latest_set() take it briefly too. The daemon runs three
// threads of its own while streaming (sink, preview, drift check) besides the ring's and the
// cameras'.

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <tl/expected.hpp>

#include "omnicap/config/daemon_config.h"
#include "omnicap/config/rig.h"
#include "omnicap/core/error.h"
#include "omnicap/daemon/daemon_status.h"
#include "omnicap/daemon/state.h"
#include "omnicap/pipeline/frame_ring.h"

namespace omnicap::pipeline {
class CaptureSession;
struct RigCameras;
}  // namespace omnicap::pipeline
namespace omnicap::record {
class Recorder;
}
namespace omnicap::calib {
class DriftMonitor;
}

namespace omnicap::daemon {

/// Whether `name` is a valid take name: 1..128 of [A-Za-z0-9_-]. Pure; any thread.
[[nodiscard]] bool valid_take_name(std::string_view name);

class Daemon {
 public:
  /// Loads and checks the rig (and the features' camera ids against it); opens nothing yet.
  /// Errors name the file and field.
  [[nodiscard]] static Result<std::unique_ptr<Daemon>> create(config::DaemonConfig config);
  /// stop().
  ~Daemon();
  Daemon(const Daemon&) = delete;
  Daemon& operator=(const Daemon&) = delete;

  /// idle/fault -> starting -> streaming: opens the cameras (renders the sim's images first),
  /// applies the configured features, starts the ring, the cameras, the sink and the preview.
  /// On failure the state is fault, the error is returned and kept for status(). The cameras
  /// are opened without the control mutex: meanwhile status() answers "starting", requests are
  /// refused (conflict), and stop() ends the start (within one sim camera's rendering) and returns
  /// the daemon to idle; start() then returns an error, as it does after a stop() that came
  /// before it began. Call it on a thread of its own to keep serving signals (omnicapd does).
  [[nodiscard]] Result<void> start();
  /// -> stopping -> idle: finalizes the open take (no .partial left), stops the cameras and the
  /// threads. Returns the final stats of a take it closed, if any. Idempotent.
  std::optional<TakeSummary> stop();

  /// A take just started.
  struct TakeStarted {
    std::string name;
    std::string path;  ///< absolute
  };
  /// streaming -> recording: a take `recording.dir/<name>`. bad_input for a bad name, conflict
  /// when the state does not allow it or the take exists, failed when the take cannot be
  /// created.
  [[nodiscard]] Reply<TakeStarted> start_recording(const std::string& name);
  /// recording -> streaming: closes the take; its summary (none if no recorder was open).
  /// conflict when not recording.
  [[nodiscard]] Reply<std::optional<TakeSummary>> stop_recording();
  /// A feature as the camera has it after setting it.
  struct FeatureSet {
    std::string camera;
    std::string name;
    std::string value;  ///< as read back (the value given, if it cannot be read)
  };
  /// Sets a GenICam feature on camera `id` now (Aravis cameras). not_found for an unknown
  /// camera, conflict when not streaming, camera_refused when the camera has no such feature
  /// or refused the value.
  [[nodiscard]] Reply<FeatureSet> set_feature(const std::string& id, const std::string& name,
                                              const std::string& value);

  /// What changed between the running config and `next`: what was applied (features re-set,
  /// preview settings, recording dir, API token) and what needs a restart (rig, sim, scene,
  /// camera stream settings, API address). Applies the reloadable parts.
  struct Reload {
    std::vector<std::string> applied;
    std::vector<std::string> needs_restart;
    std::vector<std::string> errors;
  };
  Reload reload(const config::DaemonConfig& next);

  /// Called by the main loop about once a second: refreshes the rates (fps, MB/s) and notices a
  /// recorder that stopped writing (-> fault, its take closed), and logs (warn) every frame a
  /// camera lost since the last poll with its causes (which camera, why, the uptime). Returns
  /// whether the daemon is healthy (the ring publishes sets while streaming): the watchdog is
  /// fed only then.
  bool poll();

  [[nodiscard]] DaemonState state() const noexcept { return state_.load(); }
  /// Never waits for the end of a start (which holds the control mutex while it starts the ring,
  /// the cameras and the preview): it answers the status of the start's beginning meanwhile.
  [[nodiscard]] DaemonStatus status() const;
  /// The status and what /metrics shows beyond it (status() first, then the counters and the
  /// histograms under the control mutex).
  [[nodiscard]] DaemonMetrics metrics() const;
  /// The latest preview panorama (left eye on top, right below) encoded as "png" or "jpg".
  /// conflict when the preview is off, unavailable before the first panorama, failed when it
  /// cannot be encoded.
  [[nodiscard]] Reply<std::vector<unsigned char>> snapshot(const std::string& format) const;
  /// The newest complete synchronized set at full resolution, as a set archive
  /// (record/set_archive.h: a ustar archive of set.json and <camera id>.png): GET
  /// /sets/latest.tar. With `after`, a set whose sequence is greater; it waits up to `wait` for
  /// one (and for the first complete set), polling the ring's "sets" mailbox every 10 ms. Every
  /// camera's frame of the one set, never a mix: the set's frames are copied out of the ring
  /// under the control mutex (a memcpy per camera; the ring's slots are given back at once),
  /// encoded afterwards on the caller's thread, once per set however many clients ask.
  /// unavailable when the cameras are not streaming, when no complete set has come (saying
  /// which cameras the sets miss), or when none newer than `after` came within `wait`; failed
  /// when a frame cannot be encoded. Called on the API's worker threads.
  struct SetArchiveReply {
    std::uint64_t sequence = 0;
    std::shared_ptr<const std::string> tar;
  };
  [[nodiscard]] Reply<SetArchiveReply> latest_set(std::optional<std::uint64_t> after,
                                                  std::chrono::milliseconds wait);
  /// Names the shared-memory channel the preview publishes every frame into (omnicapd: from
  /// the API's port, preview_channel_name()); takes effect at the next start(). Without it the
  /// preview is served as /snapshot.png only. Fails for a name that is not a shm name.
  [[nodiscard]] Result<void> set_preview_channel(std::string name);
  /// The running config (API token included).
  [[nodiscard]] config::DaemonConfig config() const;

 private:
  struct Preview;
  struct GrabbedSet;
  explicit Daemon(config::DaemonConfig config, config::Rig rig);
  Result<void> transition(DaemonEvent event);                // control mutex held
  Result<void> open_and_start(pipeline::RigCameras opened);  // control mutex held
  Result<void> apply_features(const std::vector<config::FeatureSetting>& features);
  void warn_of_receive_buffer_shortfalls() const;
  void start_sink();
  void stop_sink();
  std::optional<TakeSummary> finish_take();           // control mutex held
  void enter_fault(const std::string& why);           // control mutex held
  void stop_streaming();                              // control mutex held
  void start_preview();                               // control mutex held; the session streams
  void stop_preview();                                // control mutex held
  void start_drift();                                 // control mutex held; the session streams
  void stop_drift();                                  // control mutex held
  DriftCheckStatus drift_status() const;              // control mutex held
  void log_drift();                                   // control mutex held
  std::optional<TakeProgress> take_progress() const;  // the open take now (control mutex held)
  PreviewStatus preview_status(const pipeline::RingStats& ring) const;  // control mutex held
  DaemonStatus status_locked() const;  // status() with the control mutex held

  mutable std::mutex control_;
  config::DaemonConfig config_;
  const config::Rig rig_;
  std::atomic<DaemonState> state_{DaemonState::idle};
  std::atomic<bool> cancel_start_{false};  // stop() asks a start() opening the cameras to give up
  // status() at the beginning of the current start, answered while its end holds the mutex.
  mutable std::mutex starting_status_mutex_;
  std::optional<DaemonStatus> starting_status_;
  std::string fault_;
  const std::chrono::steady_clock::time_point created_ = std::chrono::steady_clock::now();

  // Declaration order: the session goes before the drivers its cameras came from.
  std::unique_ptr<pipeline::RigCameras> drivers_;
  std::unique_ptr<pipeline::CaptureSession> session_;
  std::unique_ptr<record::Recorder> recorder_;
  std::string take_name_;
  std::string take_path_;
  std::chrono::steady_clock::time_point take_started_;
  std::optional<TakeSummary> last_take_;  // the summary of the last take closed
  // Of the takes closed since the daemon started, for /metrics' counters (control mutex).
  std::uint64_t bytes_written_closed_ = 0;
  std::uint64_t sets_lost_closed_ = 0;

  std::thread sink_;
  std::atomic<bool> sink_stop_{false};

  std::unique_ptr<Preview> preview_;
  std::unique_ptr<calib::DriftMonitor> drift_;  // while streaming with drift.enabled
  std::uint64_t drift_checks_logged_ = 0;
  std::vector<std::string> drift_warned_;  // the warnings of the last check logged
  // The newest complete set latest_set() copied out of the ring (control mutex); reset when the
  // cameras stop (a new ring numbers its sets from 0 again).
  std::shared_ptr<GrabbedSet> grabbed_;
  [[nodiscard]] Reply<std::shared_ptr<GrabbedSet>> grab(
      const pipeline::RigFrameSet& set) const;            // control mutex held
  [[nodiscard]] std::string why_no_complete_set() const;  // control mutex held

  using Clock = std::chrono::steady_clock;
  // Rates, refreshed by poll() (control mutex).
  struct Rates {
    std::chrono::steady_clock::time_point at;
    std::vector<std::uint64_t> frames;
    std::uint64_t sets = 0;
    std::uint64_t bytes = 0;
  };
  Rates last_;
  std::vector<double> fps_;
  double sets_per_s_ = 0;
  double write_mb_per_s_ = 0;
  std::uint64_t sets_seen_ = 0;
  Clock::time_point last_set_at_;
  std::vector<std::optional<double>> temperature_c_;
  std::chrono::steady_clock::time_point last_temperature_;
  // The ring's counters at the last poll: what grew since is logged with its causes.
  pipeline::RingStats losses_seen_;
  Clock::time_point losses_seen_at_;
  void log_losses(const pipeline::RingStats& now, Clock::time_point at);  // control mutex held
};

}  // namespace omnicap::daemon
