#pragma once
// The Aravis driver: GigE Vision and USB3 Vision cameras behind the Camera interface (camera.h),
// through Aravis 0.8 (pkg-config aravis-0.8). No Aravis type appears here: the GLib side stays in
// drivers/aravis/.
//
// Threads. Aravis objects are not thread-safe, so each open camera has one *driver thread* that
// owns its ArvCamera and ArvStream from open() to close(): every control call (configure, start,
// trigger, stop, set_feature) is handed to that thread and waited for. Aravis runs two threads of
// its own per GigE camera: the stream's receive thread (its buffer-done callback only wakes ours)
// and the device's heartbeat thread (its control-lost signal only sets a flag and wakes ours).
// on_frame, on_lost, on_error and on_back all come from the driver thread. The library-wide
// device list (discovery, opening a device) is guarded by one process-wide lock.
//
// Buffers (zero copy). At start the driver wraps pool buffers (BufferSource) as ArvBuffers on the
// pool's own memory and queues them on the stream: the camera's packets land straight in the
// pool. A SUCCESS buffer goes to the listener as its lease; once the last consumer drops it, it
// is free in the pool again and the driver thread takes it back and re-queues it. Failed buffers
// (missing packets, timeout, size mismatch, ...) are counted by status and re-queued at once;
// their frame id and timestamp are stale (Aravis leaves the previous use's) and are not used.
// The stream holds stream_buffer_count(fps) buffers; the pool needs more for its consumers.
//
// Frame ids are GigE Vision block ids: 1..65535, wrapping past 65535 to 1 (0 is not an id); the
// fake camera starts at 65400. Gaps are counted as dropped frames (frame_id_gap()).
//
// Time. Device timestamps are in nanoseconds of the camera's clock (Aravis scales GigE ticks by
// the device's tick frequency); host timestamps are the steady clock when the frame's first
// packet came. The frame ring maps each camera's clock onto the host's (ClockDomain::per_camera)
// unless every camera's clock_state() is shared: with PTP (AravisOptions::ptp) a camera shares
// the rig's clock only while its port is Slave (or Master) within ptp_tolerance_ns of the master,
// as it reports (PtpStatus, PtpOffsetFromMaster after PtpDataSetLatch); without PTP only when
// the user declares the clocks one (AravisOptions::shared_clock: Aravis' fake cameras, which
// stamp frames with the host's wall clock, or cameras synchronised by other means).
//
// Action commands (TriggerMode::action). configure() arms each camera (AravisOptions::action's
// keys, FrameStart from Action1); AravisDriver::action_trigger() gives the rig's RigTrigger,
// which sends one scheduled ACTION_CMD per set to every camera, `action_lead` ahead on the PTP
// time line (read from the first camera's TimestampLatch), and names the cameras that did not
// acknowledge one.
//
// Connection loss. A camera whose heartbeat fails (control-lost, ~5 s after it died) or that
// stops answering a register read after a stall of frames is reported with on_error
// (connection_lost) and goes to disconnected; its driver thread then tries to open it again
// every reconnect_interval, re-applies the configuration and resumes streaming (on_back; the
// fake's ids start over at 65400). Other cameras are not touched.

#include <array>
#include <atomic>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "omnicap/core/error.h"
#include "omnicap/drivers/aravis/gvcp_action.h"
#include "omnicap/drivers/camera.h"

namespace omnicap::drivers::aravis {

/// A GenICam feature set by name: `value` as text ("Mono8", "1200", "true", "12.5"); a command
/// feature ("TimestampReset") is executed when value is empty.
struct Feature {
  std::string name;
  std::string value;

  bool operator==(const Feature&) const = default;
};

/// GigE Vision stream tuning (ignored for USB3 Vision cameras).
struct StreamTuning {
  /// GVSP packet size in bytes (GevSCPSPacketSize); 0 = keep the camera's.
  int packet_size = 0;
  /// Inter-packet delay (GevSCPD), nanoseconds; 0 = none.
  std::int64_t packet_delay_ns = 0;
  /// Ask the camera to resend missing packets (when it can; the fake cannot).
  bool packet_resend = true;
  /// Receive socket buffer, bytes; 0 = automatic_socket_buffer_bytes: room for a tenth of a
  /// second of the stream (a fixed small one loses packets, and one frame's, Aravis' AUTO, loses
  /// frames whenever a busy host holds the receive thread back for a frame's time). The host
  /// grants at most net.core.rmem_max (AravisCameraStats::socket_buffer_bytes).
  std::size_t socket_buffer_bytes = 0;
  /// Aravis' packet timeout and frame retention, microseconds; 0 = Aravis' defaults.
  int packet_timeout_us = 0;
  int frame_retention_us = 0;

  bool operator==(const StreamTuning&) const = default;
};

/// The keys of a GigE Vision action command (GigE Vision 2.x, "Action commands").
struct ActionKeys {
  std::uint32_t device_key = 1;
  std::uint32_t group_key = 1;
  std::uint32_t group_mask = 1;

  bool operator==(const ActionKeys&) const = default;
};

struct AravisOptions {
  StreamTuning stream;
  /// Set on every camera at configure(), in order, after the standard ones (camera.h's config).
  std::vector<Feature> features;
  /// Enable PTP (IEEE 1588) on each camera; a camera without it fails configure() saying so.
  bool ptp = false;
  /// PTP: a camera shares the rig's clock once its port is Slave (or Master) and
  /// |PtpOffsetFromMaster| is at most this.
  std::int64_t ptp_tolerance_ns = 5000;
  /// Without PTP: the cameras' device clocks are one already (synchronised by other means, or
  /// Aravis' fake cameras, which stamp frames with the host's wall clock), so the ring groups
  /// their timestamps as they are instead of mapping each camera onto the host's clock.
  bool shared_clock = false;
  /// Turn on chunk data (timestamp and frame id per frame) where the camera has it; a camera
  /// without chunks fails configure() saying so.
  bool chunks = false;
  /// Action commands (TriggerMode::action): the keys each camera is armed with and every
  /// ACTION_CMD carries (a camera acts only when its device key, its group key and a bit of its
  /// group mask match), and how far ahead of its time on the PTP time line each is sent: enough
  /// for the packet to reach every camera on a loaded host.
  ActionKeys action;
  std::chrono::milliseconds action_lead{30};
  /// Free-running: frames dropped after each acquisition start, not reported as lost. The fake
  /// camera (and some real ones) sends its first frame the moment the acquisition starts, off
  /// its frame-period grid, and the frame ring lays its timestamp grid from the first frame it
  /// sees: one such frame misgroups the whole take.
  int skip_first_frames = 1;
  /// Seconds of frames the stream holds (stream_buffer_count).
  double stream_buffer_seconds = 0.25;
  /// How often a disconnected camera is tried again.
  std::chrono::milliseconds reconnect_interval{500};
  /// Free-running: no frame for this long (at least 4 frame periods) makes the driver probe the
  /// camera with a register read; no answer is a lost connection (before Aravis' heartbeat).
  std::chrono::milliseconds stall_probe_after{1000};
};

/// Buffers the stream holds at `fps`: stream_buffer_seconds of frames, at least 4, at most 64.
/// Pure; any thread.
[[nodiscard]] std::uint32_t stream_buffer_count(double fps, double seconds = 0.25);

/// The receive socket buffer a GigE stream of `payload`-byte frames at `fps` asks for where
/// StreamTuning::socket_buffer_bytes is 0: `seconds` of its packets, at least two frames and
/// 1 MiB (tiny frames come fast). The kernel grants at most net.core.rmem_max of it (without
/// CAP_NET_ADMIN: socket(7), SO_RCVBUF). Pure; any thread.
[[nodiscard]] std::size_t automatic_socket_buffer_bytes(std::size_t payload, double fps,
                                                        double seconds = 0.1);
/// The host's net.core.rmem_max (/proc/sys/net/core/rmem_max: one for the whole host, which
/// other network namespaces see read-only), or 0 where it cannot be read. Any thread.
[[nodiscard]] std::size_t host_rmem_max();

/// The number of block ids missing between two consecutive GigE Vision frames `previous` and
/// `next` (1..65535, wrapping past 65535 to 1; 0 is not an id). 0 for consecutive ids; a
/// repeated id counts 65534 missing (a full wrap). Pure; any thread.
[[nodiscard]] constexpr std::uint32_t frame_id_gap(std::uint16_t previous, std::uint16_t next) {
  const auto p = static_cast<std::uint32_t>(previous == 0 ? 65535 : previous) - 1;  // 0..65534
  const auto n = static_cast<std::uint32_t>(next == 0 ? 65535 : next) - 1;
  return (n + 65535 - p - 1) % 65535;
}

/// The ids missing between two frames' chunk frame ids (ChunkFrameID: 64 bits, counting each
/// frame the camera took, also one it never sent; no wrap): 0 for consecutive ids, and 0 when
/// the ids went back (the camera started counting again: no gap it can tell). Pure; any thread.
[[nodiscard]] constexpr std::uint64_t chunk_frame_id_gap(std::uint64_t previous,
                                                         std::uint64_t next) {
  return next > previous ? next - previous - 1 : 0;
}

/// A device timestamp in ticks of the camera's tick frequency (GevTimestampTickFrequency; the
/// unit of ChunkTimestamp and of the GVSP leader's timestamp) in nanoseconds; `tick_hz` 0 (not
/// known) takes the ticks as nanoseconds. Exact for any 64-bit tick count. Pure; any thread.
[[nodiscard]] std::int64_t ticks_to_ns(std::uint64_t ticks, std::uint64_t tick_hz);

/// Hardware trigger: the rig-wide trigger number (FrameInfo::trigger_sequence) of a frame, as
/// the pulses since the take started. The first frame of a take is pulse 0; a frame whose block
/// id follows the previous frame's (`ids_continuous`) is `gap` pulses after its successor; after
/// a reconnect, when the ids started over, the pulses are counted from the host time since the
/// previous frame at the trigger rate `rate_hz` (at least one). Pure; any thread.
[[nodiscard]] std::uint64_t hardware_trigger_sequence(std::optional<std::uint64_t> previous,
                                                      bool ids_continuous, std::uint32_t gap,
                                                      std::int64_t elapsed_ns, double rate_hz);

/// One device Aravis lists (no connection made).
struct DeviceEntry {
  std::string id;  ///< Aravis' device id ("Aravis-Fake-GV01", "Basler-21234567")
  std::string vendor;
  std::string model;
  std::string serial;
  std::string address;      ///< IPv4 address (GigE) or USB bus address
  std::string physical_id;  ///< MAC address (GigE) or USB path
  std::string interface;    ///< "GigEVision", "USB3Vision"
};

/// Every device the enabled interfaces (GigE Vision, USB3 Vision) find now
/// (arv_update_device_list: a GVCP discovery broadcast on every network interface). Any thread
/// (takes the library lock).
[[nodiscard]] Result<std::vector<DeviceEntry>> list_devices();

/// The device `device` names: its id, serial, address or physical id, compared exactly; empty =
/// the only device (an error when there are several). An error lists what was found.
[[nodiscard]] Result<DeviceEntry> find_device(const std::vector<DeviceEntry>& devices,
                                              std::string_view device);

/// What one camera says about a feature we use.
struct FeatureReport {
  std::string name;
  bool available = false;
  std::string type;    ///< "Integer", "Float", "Enumeration", "Boolean", "Command", "String"
  std::string access;  ///< "RO", "RW", "WO"
  std::string value;   ///< as text; empty for commands
  std::string range;   ///< "[min, max]" or the enumeration's entries, comma-separated
};

/// The camera's state of the features this driver uses (size, offsets, pixel format, frame rate,
/// exposure, gain, trigger, GigE stream, PTP, chunks, timestamps), opening it briefly; a feature
/// the camera lacks is reported available = false. Any thread (opens the device itself).
[[nodiscard]] Result<std::vector<FeatureReport>> describe_features(const DeviceEntry& device);

/// Counters of one camera (since it was opened). Any thread reads them (a snapshot).
struct AravisCameraStats {
  std::uint64_t frames = 0;            ///< SUCCESS buffers delivered
  std::uint64_t skipped_at_start = 0;  ///< AravisOptions::skip_first_frames, all starts
  /// Failed buffers by ArvBufferStatus: cleared, timeout, missing packets, wrong packet id, size
  /// mismatch, filling, aborted, unknown.
  std::array<std::uint64_t, 8> failed_by_status{};
  std::uint64_t failed = 0;   ///< sum of failed_by_status
  std::uint64_t id_gaps = 0;  ///< block ids missing between SUCCESS frames
  /// Failed buffers that no id gap explains: before a start's first frame, after its last one
  /// (in flight at stop), or more than a gap's missing ids. failed - failed_outside_gaps of them
  /// stand for ids inside gaps.
  std::uint64_t failed_outside_gaps = 0;
  /// Frames lost because no buffer was queued (consumers held the pool): the part of an id gap
  /// that failed buffers do not explain, when Aravis counted underruns meanwhile.
  std::uint64_t no_buffer_frames = 0;
  /// Aravis' underrun counter: it counts every *packet* that found no buffer, not frames.
  std::uint64_t underrun_packets = 0;
  std::uint64_t no_pool_buffer = 0;  ///< times the pool had no buffer to queue
  std::uint64_t resent_packets = 0;  ///< GigE: packets the camera resent
  std::uint64_t missing_packets = 0;
  std::uint64_t disconnects = 0;
  std::uint64_t reconnects = 0;
  std::uint64_t triggers = 0;
  std::uint64_t triggers_without_frame = 0;  ///< software triggers no frame answered
  std::uint32_t stream_buffers = 0;          ///< buffers the stream holds when streaming
  /// GigE: the receive socket buffer asked for (StreamTuning::socket_buffer_bytes, or
  /// automatic_socket_buffer_bytes), and what the host grants of it (at most its
  /// net.core.rmem_max; the same where that cannot be read): less is the host's to raise
  /// (docs/aravis.md, "The host").
  std::size_t socket_buffer_wanted = 0;
  std::size_t socket_buffer_bytes = 0;
  std::uint64_t timestamp_tick_hz = 0;  ///< GigE: the device's tick frequency; 0 unknown
};

/// What to tell the operator where the host granted `camera`'s GigE stream less receive buffer
/// than it wants (AravisCameraStats::socket_buffer_bytes below socket_buffer_wanted): the sizes
/// and how to raise net.core.rmem_max; "" where it got all of it or has no such buffer. Pure.
[[nodiscard]] std::string socket_buffer_shortfall(std::string_view camera,
                                                  const AravisCameraStats& stats);
/// The same for a camera of any driver once it streams ("" for cameras other than Aravis'), as
/// omnicapd and the CLI warn of it. Any thread.
[[nodiscard]] std::string socket_buffer_shortfall(std::string_view camera, const Camera& device);

/// The names of ArvBufferStatus values in AravisCameraStats::failed_by_status order.
inline constexpr std::array<std::string_view, 8> kFailedStatusNames = {
    "cleared",       "timeout", "missing_packets", "wrong_packet_id",
    "size_mismatch", "filling", "aborted",         "unknown"};

class AravisDriver;

/// One Aravis camera (a Camera; see the top for its threads). Control calls from one control
/// thread at a time, as camera.h says; stats(), state() and info() from any thread.
class AravisCamera final : public Camera {
 public:
  ~AravisCamera() override;

  [[nodiscard]] const CameraInfo& info() const override;
  [[nodiscard]] CameraState state() const override;
  [[nodiscard]] Result<void> open() override;
  /// Applies `config`, then AravisOptions::features, PTP and chunks; an error names the camera
  /// and the feature ("aravis:Aravis-Fake-GV01: feature 'GainRaw': 99 is above its maximum 10").
  [[nodiscard]] Result<void> configure(const CameraConfig& config) override;
  [[nodiscard]] Result<void> start(BufferSource& buffers, CameraListener& listener) override;
  /// The camera's PayloadSize as the last configure() read it (with chunk data it exceeds the
  /// image), at least the image's bytes.
  [[nodiscard]] std::size_t frame_buffer_bytes(const CameraConfig& config) const override;
  /// Executes TriggerSoftware now (waits for the camera's acknowledge).
  [[nodiscard]] Result<void> trigger(std::uint64_t sequence) override;
  [[nodiscard]] Result<void> stop() override;
  [[nodiscard]] Result<void> close() override;

  /// Sets one GenICam feature by name now (open or configured; while streaming only features
  /// the camera lets change). Control thread.
  [[nodiscard]] Result<void> set_feature(const Feature& feature);
  /// A feature's value as text. Control thread.
  [[nodiscard]] Result<std::string> feature(const std::string& name);
  /// Arms the camera for GigE Vision action commands (send_action_command): ActionDeviceKey,
  /// ActionSelector 1 with its ActionGroupKey and ActionGroupMask, and FrameStart triggered by
  /// Action1. Open or configured; an error names the feature the camera lacks. Control thread.
  [[nodiscard]] Result<void> arm_action_trigger(std::uint32_t device_key, std::uint32_t group_key,
                                                std::uint32_t group_mask);
  /// PTP status ("Slave", "Master", ...; the data set latched first, PtpDataSetLatch, where the
  /// camera has it: SFNC reports the latched state) or "not available". Control thread.
  [[nodiscard]] Result<std::string> ptp_status();
  /// Whether the camera's clock is the rig's now: with PTP its port state and offset (latched
  /// first), within AravisOptions::ptp_tolerance_ns; without, AravisOptions::shared_clock.
  /// Control thread.
  [[nodiscard]] Result<ClockState> clock_state() override;
  /// The camera's device time now, in ns (TimestampLatch, then TimestampLatchValue, in ticks of
  /// the tick frequency; GevTimestampControlLatch and GevTimestampValue on older cameras), and
  /// the host's steady clock (FrameRing::now_ns) half-way through the latch command. Control
  /// thread.
  struct LatchedTime {
    std::int64_t device_ns = 0;
    std::int64_t host_ns = 0;
  };
  [[nodiscard]] Result<LatchedTime> latch_time();
  /// Whether the camera delivers chunk timestamps and frame ids ("not available" otherwise).
  [[nodiscard]] bool chunks_active() const;

  [[nodiscard]] AravisCameraStats stats() const;
  /// The device this camera was found as.
  [[nodiscard]] const DeviceEntry& device() const;

 private:
  friend class AravisDriver;
  struct Impl;
  explicit AravisCamera(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

class AravisDriver final : public CameraDriver {
 public:
  [[nodiscard]] static Result<std::unique_ptr<AravisDriver>> create(AravisOptions options = {});
  ~AravisDriver() override;

  [[nodiscard]] std::string_view name() const override { return "aravis"; }
  /// The devices found by a new discovery (about a second: Aravis waits that long for GigE
  /// replies), remembered for find() and create().
  [[nodiscard]] Result<std::vector<DeviceEntry>> refresh();
  /// Every camera found now, each opened briefly to read its capabilities (a camera another
  /// program controls is skipped, logged). CameraInfo::device is the Aravis device id.
  [[nodiscard]] Result<std::vector<CameraInfo>> discover() override;
  /// The camera `device` names (id, serial, address or physical id; see find_device), its
  /// capabilities read: what a rig's `source: {driver: aravis, device: ...}` opens. Looks in the
  /// devices last found first, and discovers again only when `device` is not among them.
  [[nodiscard]] Result<CameraInfo> find(std::string_view device);
  /// A closed camera for `info` (from discover() or find()). Functions of the driver: any thread,
  /// one call at a time (camera.h).
  [[nodiscard]] Result<std::unique_ptr<Camera>> create(const CameraInfo& info) override;
  /// The same, typed (for stats, features and PTP).
  /// `extra_features` (the rig file's `source.features` of this camera) are set after the
  /// driver-wide AravisOptions::features, in order.
  [[nodiscard]] Result<std::unique_ptr<AravisCamera>> create_camera(
      const CameraInfo& info, std::vector<Feature> extra_features = {});

  /// The rig's action-command trigger (TriggerMode::action) for `cameras`, configured in action
  /// mode: fire(k) sends each camera the ACTION_CMD of set k, scheduled at the first action's
  /// time plus k periods on the PTP time line, read from `time_source` (one of them whose clock
  /// is shared). The cameras must outlive it; its calls come from one thread (the capture
  /// session's trigger thread), which is their control thread meanwhile.
  [[nodiscard]] Result<std::unique_ptr<RigTrigger>> action_trigger(
      const std::vector<AravisCamera*>& cameras, AravisCamera* time_source) const;

  [[nodiscard]] const AravisOptions& options() const noexcept { return options_; }

 private:
  explicit AravisDriver(AravisOptions options) : options_(std::move(options)) {}
  Result<DeviceEntry> lookup(std::string_view device);
  AravisOptions options_;
  std::vector<DeviceEntry> known_;  // from the last discovery
};

}  // namespace omnicap::drivers::aravis
