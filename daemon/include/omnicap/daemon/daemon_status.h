#pragma once
// What the daemon core (daemon.h) answers, as plain values: its status (every camera, the sets,
// the recorder and the take, the preview, the drift check), the summary of a take it closed,
// the figures behind /metrics, and the refusal of a request with its reason. The core knows
// nothing of HTTP or JSON: the control API maps these to JSON (status_json.h), to HTTP statuses
// (api_server.cpp) and to the Prometheus text (metrics_text.h); docs/daemon.md lists the fields
// as the API shows them. Units are in the names; a std::optional is a figure that does not
// exist yet (the API's null).
//
// Threading: plain values; any thread.

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <tl/expected.hpp>

#include "omnicap/daemon/state.h"
#include "omnicap/pipeline/frame_ring.h"

namespace omnicap::daemon {

/// Why the daemon refused or failed a request: the control API answers each with its own HTTP
/// status (api_server.cpp).
enum class Refusal : std::uint8_t {
  bad_input,       ///< the request itself is wrong (a take name that is not one)
  not_found,       ///< it names something the daemon does not have (a camera)
  conflict,        ///< the daemon's state refuses it (starting, not streaming, a take exists)
  camera_refused,  ///< the camera has no such feature, or refused the value
  unavailable,     ///< not yet: no panorama, no (newer) complete set; worth asking again soon
  failed,          ///< the daemon could not do it (a take folder, an encoding)
};

/// A refused or failed request.
struct Refused {
  Refusal why = Refusal::failed;
  std::string message;  ///< says what was refused and why
};
template <typename T>
using Reply = tl::expected<T, Refused>;

/// A recorder's counts of one take.
struct TakeCounts {
  std::uint64_t sets_written = 0;
  std::uint64_t frames_written = 0;
  std::uint64_t bytes_written = 0;
  std::uint64_t segments = 0;
  std::uint64_t sets_lost = 0;  ///< dropped by the ring for the recorder, or not written
};

/// The take being recorded, now.
struct TakeProgress {
  std::string name;
  std::string path;  ///< absolute
  double seconds = 0;
  TakeCounts counts;
  bool failed = false;
  std::string error;  ///< the recorder's last write error; empty if none
};

/// A take as it was closed (POST /record/stop, /status' recorder.last_take).
struct TakeSummary {
  std::string name;
  std::string path;
  double seconds = 0;
  /// What the recorder wrote; absent when it could not even say (then `failed`, and `error`
  /// says why).
  std::optional<TakeCounts> counts;
  double mb_per_s = 0;  ///< with counts: bytes written / seconds
  bool failed = false;
  std::string error;
};

/// A camera of the rig.
struct CameraStatus {
  std::string id;
  std::string driver;  ///< the open camera's, else the rig file's
  /// Whether the cameras are open (a capture session): otherwise every figure below is empty
  /// and `state` is "closed".
  bool open = false;
  std::string state;  ///< the camera's state (drivers/camera_state.h) or "closed"
  double fps = 0;     ///< frames per second, over the last poll
  /// Frames lost: frame-id gaps, hand-off overflow, driver losses.
  std::uint64_t drops = 0;
  pipeline::CameraStats stats;  ///< the ring's counters of it (frames, every loss, connected)
  std::optional<double> exposure_us;
  std::optional<double> temperature_c;  ///< where the camera reports one (DeviceTemperature)
};

/// The synchronized sets the ring published.
struct SetsStatus {
  std::uint64_t complete = 0;
  std::uint64_t incomplete = 0;
  double per_s = 0;
  std::int64_t skew_p50_ns = 0;
  std::int64_t skew_p99_ns = 0;
  std::int64_t skew_max_ns = 0;
  std::optional<std::int64_t> tolerance_ns;  ///< the ring's, while the cameras are open
};

/// Whether the rig's cameras are on one clock (pipeline's ClockReport), while they are open.
struct ClockStatus {
  bool open = false;    ///< the cameras are open (otherwise nothing below is known)
  bool shared = false;  ///< every camera's device time is the rig's: sets grouped as they are
  bool ptp = false;     ///< PTP was asked for (then not being shared is a fault to show)
  std::vector<std::string> unlocked;  ///< cameras not on it (rig ids), in rig order
  std::string why;                    ///< "cam03 (PtpStatus Listening after 20.0 s)"
};

struct RecorderStatus {
  std::optional<TakeProgress> take;  ///< while recording
  std::string dir;                   ///< recording.dir
  double mb_per_s = 0;               ///< write rate, over the last poll
  std::uint64_t free_bytes = 0;      ///< where the takes go
  std::uint64_t sets_dropped_by_ring = 0;
  std::optional<TakeSummary> last_take;  ///< the last take closed
};

struct PreviewStatus {
  bool enabled = false;
  double scale = 0;
  double rate_hz = 0;
  double ipd_mm = 0;
  std::string quality;         ///< the renderer's preset
  std::uint64_t renders = 0;   ///< panoramas rendered since the daemon started
  std::uint64_t sequence = 0;  ///< the set of the newest panorama
  int width = 0;               ///< of the panorama
  int height = 0;              ///< both eyes, left on top
  double render_ms = 0;        ///< mean, recent panoramas
  double reused_fraction = 0;  ///< of the strips kept from the panorama before, likewise
  std::uint64_t sets_skipped = 0;
  std::optional<double> eye_angle_deg;        ///< while the renderer is set up
  std::optional<double> min_visible_depth_m;  ///< likewise
  std::optional<std::string> shm;             ///< the shared-memory channel, while open
  std::uint64_t frames_published = 0;         ///< into it
  std::optional<std::string> error;           ///< why there is no (new) panorama
  std::optional<double> latency_ms;           ///< capture to panorama, once one was rendered
};

/// A ring pair of the last drift check.
struct PairDriftStatus {
  std::string a, b;  ///< camera ids
  std::size_t matches = 0;
  std::optional<double> vertical_residual_px;  ///< absent when too few matches to check
  bool exceeded = false;
};

/// The last drift check, once one ran.
struct DriftCheckResult {
  double age_s = 0;
  std::uint64_t sequence = 0;  ///< its set
  double seconds = 0;          ///< its own time
  std::vector<PairDriftStatus> pairs;
  std::vector<std::string> suspects;  ///< camera ids
  std::vector<std::string> warnings;
  std::optional<std::string> error;  ///< why it failed
};

/// The drift check on set (docs/calibration.md, "Drift on set").
struct DriftCheckStatus {
  bool enabled = false;
  double interval_s = 0;
  double threshold_px = 0;
  std::uint64_t checks = 0;
  std::string summary;  ///< one line for a status page
  std::optional<DriftCheckResult> last;
};

/// GET /status.
struct DaemonStatus {
  DaemonState state = DaemonState::idle;
  std::optional<std::string> fault;
  double uptime_s = 0;
  std::string rig_name;
  std::string rig_file;
  std::size_t rig_cameras = 0;
  std::optional<std::string> config;  ///< the config file, if any
  std::vector<CameraStatus> cameras;  ///< in rig order
  SetsStatus sets;
  ClockStatus clock;
  RecorderStatus recorder;
  PreviewStatus preview;
  DriftCheckStatus drift;
};

/// What GET /metrics shows beyond the status: the counters of every take since the daemon
/// started and the histograms.
struct DaemonMetrics {
  DaemonStatus status;
  pipeline::BoundedHistogram::Snapshot skew;     ///< of the sets, at kSkewBoundsNs
  pipeline::BoundedHistogram::Snapshot latency;  ///< of the preview, at kLatencyBoundsNs
  std::uint64_t written_bytes_total = 0;         ///< into takes, since omnicapd started
  std::uint64_t sets_lost_total = 0;             ///< of any take, since omnicapd started
};

}  // namespace omnicap::daemon
