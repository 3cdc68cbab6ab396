#pragma once
// The Camera driver interface: discovery, open, configure, start/stop, software trigger, and the
// events a streaming camera reports (frame, lost, error, back). The sim driver implements it now,
// Aravis (GigE Vision / USB3 Vision) and V4L2 follow. Every camera moves through the state machine
// of camera_state.h; a call its state does not allow is refused with a reason (a Result error),
// never half-done.
//
// Buffers. A driver never allocates per frame: start() hands it a BufferSource (the camera's
// preallocated, fixed-count pool, pipeline::BufferPool) and the driver takes one FrameBuffer from
// it per frame, fills it and passes it on with on_frame(). FrameBuffer is a move-only lease: when
// a driver lets go of one without delivering it (a failed transfer, stop()), it returns to its
// pool by itself. A driver keeps no pointer into a buffer after passing the lease on.
//
// Threading. Control calls (open, configure, start, trigger, stop, close) come from one control
// thread at a time per camera (the daemon's or a tool's main thread); state() may be called from
// any thread. Each driver owns one thread per streaming camera, the camera's *driver thread*: it
// acquires buffers and calls on_frame() and on_lost() there, in frame order. on_error() and
// on_back() may come from another thread of the driver (Aravis: its heartbeat thread); each
// driver says which. A listener's callbacks must not block: they hand work off (pipeline's
// CameraPort pushes into a lock-free queue) and return.

#include <cstddef>
#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "omnicap/core/error.h"
#include "omnicap/drivers/camera_state.h"

namespace omnicap::drivers {

// ---- Formats and configuration ------------------------------------------------------------------

/// Pixel formats, named as GenICam PFNC names them (Mono8, Mono16, RGB8, BayerRG8).
enum class PixelFormat : std::uint8_t { mono8, mono16, rgb8, bayer_rg8 };

/// Bytes per pixel of a packed `format` (BayerRG8: one byte per photosite). Any thread.
[[nodiscard]] constexpr std::size_t bytes_per_pixel(PixelFormat format) {
  switch (format) {
    case PixelFormat::mono8:
    case PixelFormat::bayer_rg8:
      return 1;
    case PixelFormat::mono16:
      return 2;
    case PixelFormat::rgb8:
      return 3;
  }
  return 0;
}

/// The PFNC name: "Mono8", "Mono16", "RGB8", "BayerRG8". Any thread.
[[nodiscard]] constexpr std::string_view to_string(PixelFormat format) {
  switch (format) {
    case PixelFormat::mono8:
      return "Mono8";
    case PixelFormat::mono16:
      return "Mono16";
    case PixelFormat::rgb8:
      return "RGB8";
    case PixelFormat::bayer_rg8:
      return "BayerRG8";
  }
  return "?";
}

/// The format of a PFNC name (case-sensitive, as GenICam spells it). Any thread.
[[nodiscard]] inline Result<PixelFormat> parse_pixel_format(std::string_view name) {
  for (PixelFormat f :
       {PixelFormat::mono8, PixelFormat::mono16, PixelFormat::rgb8, PixelFormat::bayer_rg8}) {
    if (to_string(f) == name) return f;
  }
  return fail("pixel_format",
              "unknown pixel format '" + std::string(name) + "' (Mono8, Mono16, RGB8, BayerRG8)");
}

/// What starts an exposure.
enum class TriggerMode : std::uint8_t {
  free_running,  ///< the camera exposes at its own frame rate, on its own clock
  software,      ///< one frame per Camera::trigger() call
  hardware,      ///< one frame per edge on an input line (a rig's trigger generator)
  /// one frame per GigE Vision action command the rig sends (RigTrigger), each scheduled at a
  /// time on the cameras' shared (PTP) clock: the whole rig exposes at once without cables
  action,
};

[[nodiscard]] constexpr std::string_view to_string(TriggerMode mode) {
  switch (mode) {
    case TriggerMode::free_running:
      return "free-running";
    case TriggerMode::software:
      return "software";
    case TriggerMode::hardware:
      return "hardware";
    case TriggerMode::action:
      return "action";
  }
  return "?";
}

/// The mode `name` names ("free-running", "software", "hardware", "action"); an error lists them.
[[nodiscard]] inline Result<TriggerMode> parse_trigger_mode(std::string_view name) {
  for (TriggerMode m : {TriggerMode::free_running, TriggerMode::software, TriggerMode::hardware,
                        TriggerMode::action}) {
    if (to_string(m) == name) return m;
  }
  return fail("trigger", "unknown trigger mode '" + std::string(name) +
                             "' (free-running, software, hardware, action)");
}

enum class TriggerEdge : std::uint8_t { rising, falling };

struct TriggerConfig {
  TriggerMode mode = TriggerMode::free_running;
  /// Hardware trigger: the input line (GenICam TriggerSource LineN), 0-based.
  int line = 0;
  /// Hardware trigger: which edge of the line starts an exposure.
  TriggerEdge edge = TriggerEdge::rising;

  bool operator==(const TriggerConfig&) const = default;
};

/// White balance set by configure().
struct WhiteBalance {
  bool automatic = true;  ///< the camera balances by itself
  int temperature_k = 0;  ///< when not automatic: a fixed colour temperature, kelvin

  bool operator==(const WhiteBalance&) const = default;
};

/// Everything configure() sets. Validated against the camera's capabilities (check_config).
struct CameraConfig {
  int width = 0;   ///< pixels
  int height = 0;  ///< pixels
  PixelFormat pixel_format = PixelFormat::mono8;
  /// Free-running: the frame rate. Triggered: the highest rate the triggers may come at.
  double frame_rate_hz = 30;
  double exposure_us = 10000;
  double gain_db = 0;
  /// Gain in the device's own units, for cameras whose gain control has no defined unit (V4L2's
  /// V4L2_CID_GAIN: the UVC standard leaves it to the vendor), so it cannot be given in dB:
  /// unset leaves the device's setting. Cameras with a gain in dB take gain_db instead.
  std::optional<std::int32_t> gain_device_units;
  /// Unset leaves the device's white balance as it is.
  std::optional<WhiteBalance> white_balance;
  TriggerConfig trigger;

  bool operator==(const CameraConfig&) const = default;
};

/// Tightly packed bytes of one frame of `config` (width * height * bytes_per_pixel). Any thread.
[[nodiscard]] constexpr std::size_t frame_bytes(const CameraConfig& config) {
  return static_cast<std::size_t>(config.width > 0 ? config.width : 0) *
         static_cast<std::size_t>(config.height > 0 ? config.height : 0) *
         bytes_per_pixel(config.pixel_format);
}

// ---- Discovery ----------------------------------------------------------------------------------

/// The values an integer control takes: minimum..maximum in steps of `step` from the minimum.
struct ControlRange {
  std::int32_t minimum = 0;
  std::int32_t maximum = 0;
  std::int32_t step = 1;

  bool operator==(const ControlRange&) const = default;
};

/// What a camera can do, reported by discovery.
struct CameraCapabilities {
  int max_width = 0;
  int max_height = 0;
  std::vector<PixelFormat> pixel_formats;
  double max_frame_rate_hz = 0;
  double min_exposure_us = 0;
  double max_exposure_us = 0;
  double min_gain_db = 0;
  double max_gain_db = 0;
  /// A gain control in device units (CameraConfig::gain_device_units); none = the camera has
  /// none (its gain, if any, is in dB).
  std::optional<ControlRange> gain_device_units;
  bool auto_white_balance = false;
  /// A white balance temperature control, kelvin; none = the camera has none.
  std::optional<ControlRange> white_balance_k;
  bool software_trigger = false;
  int trigger_lines = 0;  ///< hardware trigger inputs Line0..Line{n-1}; 0 = none
  /// How many values the device's frame id takes before it wraps (pipeline's FrameIdSpace):
  /// 0 = a 64-bit counter that does not wrap; 65535 = GigE Vision's 16-bit block id, which runs
  /// 1..65535 and skips 0 (Aravis' fake camera starts at 65400).
  std::uint64_t frame_id_cycle = 0;
  /// Whether device timestamps of all cameras of this driver share one clock by construction
  /// (the sim's, V4L2's CLOCK_MONOTONIC, or Aravis cameras declared so). A camera that only
  /// joins the shared clock once PTP locks says so in Camera::clock_state() instead.
  bool shared_clock = false;
  /// Whether the camera can be triggered by action commands (TriggerMode::action).
  bool action_trigger = false;

  bool operator==(const CameraCapabilities&) const = default;
};

/// One camera found by discovery: enough to open it and to name it in every message.
struct CameraInfo {
  std::string driver;  ///< "sim", "aravis", "v4l2"
  std::string device;  ///< the driver's address for it: Aravis id or serial, /dev/videoN, sim id
  std::string vendor;
  std::string model;
  std::string serial;
  CameraCapabilities capabilities;

  bool operator==(const CameraInfo&) const = default;
};

/// Whether `config` is one `caps` allows: a Result error names the field ("exposure_us") and
/// says why ("120000 is above the camera's maximum 100000"). Drivers call it in configure(). Any
/// thread.
[[nodiscard]] inline Result<void> check_config(const CameraConfig& config,
                                               const CameraCapabilities& caps) {
  auto num = [](double v) {
    std::string s = std::to_string(v);
    while (s.size() > 1 && s.back() == '0') s.pop_back();
    if (!s.empty() && s.back() == '.') s.pop_back();
    return s;
  };
  if (config.width <= 0 || config.width > caps.max_width) {
    return fail("width",
                std::to_string(config.width) + " is outside 1.." + std::to_string(caps.max_width));
  }
  if (config.height <= 0 || config.height > caps.max_height) {
    return fail("height", std::to_string(config.height) + " is outside 1.." +
                              std::to_string(caps.max_height));
  }
  bool format_ok = false;
  for (PixelFormat f : caps.pixel_formats) format_ok = format_ok || f == config.pixel_format;
  if (!format_ok) {
    return fail("pixel_format",
                std::string(to_string(config.pixel_format)) + " is not supported by the camera");
  }
  if (!(config.frame_rate_hz > 0) || config.frame_rate_hz > caps.max_frame_rate_hz) {
    return fail("frame_rate_hz",
                num(config.frame_rate_hz) + " is outside (0, " + num(caps.max_frame_rate_hz) + "]");
  }
  if (!(config.exposure_us >= caps.min_exposure_us && config.exposure_us <= caps.max_exposure_us)) {
    return fail("exposure_us", num(config.exposure_us) + " is outside [" +
                                   num(caps.min_exposure_us) + ", " + num(caps.max_exposure_us) +
                                   "]");
  }
  if (config.exposure_us > 1e6 / config.frame_rate_hz) {
    return fail("exposure_us", num(config.exposure_us) + " is longer than a frame at " +
                                   num(config.frame_rate_hz) + " fps");
  }
  if (!(config.gain_db >= caps.min_gain_db && config.gain_db <= caps.max_gain_db)) {
    return fail("gain_db", num(config.gain_db) + " is outside [" + num(caps.min_gain_db) + ", " +
                               num(caps.max_gain_db) + "]");
  }
  auto in_range = [](std::int32_t v, const ControlRange& r) {
    return v >= r.minimum && v <= r.maximum && (r.step <= 1 || (v - r.minimum) % r.step == 0);
  };
  auto range_text = [](const ControlRange& r, std::string_view unit) {
    // Appended piece by piece: GCC 12 at -O3 warns (-Wrestrict, a false positive) on
    // "literal" + std::string&&, which inserts at the front.
    std::string s = "[";
    s += std::to_string(r.minimum);
    s += ", ";
    s += std::to_string(r.maximum);
    s += "]";
    if (r.step > 1) s += " in steps of " + std::to_string(r.step);
    return s + std::string(unit);
  };
  if (config.gain_device_units) {
    if (!caps.gain_device_units) {
      return fail("gain_device_units",
                  "the camera has no gain control in device units (set gain_db instead)");
    }
    if (!in_range(*config.gain_device_units, *caps.gain_device_units)) {
      return fail("gain_device_units", std::to_string(*config.gain_device_units) +
                                           " is outside the control's range " +
                                           range_text(*caps.gain_device_units, " (device units)"));
    }
  }
  if (config.white_balance && config.white_balance->automatic && !caps.auto_white_balance) {
    return fail("white_balance", "the camera has no automatic white balance");
  }
  if (config.white_balance && !config.white_balance->automatic) {
    if (!caps.white_balance_k) {
      return fail("white_balance", "the camera has no white balance temperature control");
    }
    if (!in_range(config.white_balance->temperature_k, *caps.white_balance_k)) {
      return fail("white_balance", std::to_string(config.white_balance->temperature_k) +
                                       " K is outside the control's range " +
                                       range_text(*caps.white_balance_k, " K"));
    }
  }
  if (config.trigger.mode == TriggerMode::software && !caps.software_trigger) {
    return fail("trigger.mode", "the camera has no software trigger");
  }
  if (config.trigger.mode == TriggerMode::action && !caps.action_trigger) {
    return fail("trigger.mode",
                "the camera takes no action commands (a GigE Vision camera with ActionControl "
                "and TriggerSource Action1 does)");
  }
  if (config.trigger.mode == TriggerMode::hardware &&
      (config.trigger.line < 0 || config.trigger.line >= caps.trigger_lines)) {
    return fail("trigger.line", caps.trigger_lines == 0
                                    ? std::string("the camera has no trigger input")
                                    : "Line" + std::to_string(config.trigger.line) +
                                          " is not one of Line0..Line" +
                                          std::to_string(caps.trigger_lines - 1));
  }
  return {};
}

// ---- Buffers ------------------------------------------------------------------------------------

/// The pool side of a FrameBuffer lease: where a buffer goes back to. Implemented above the
/// drivers (pipeline::BufferPool). give_back() may be called from any thread.
class BufferOwner {
 public:
  virtual ~BufferOwner() = default;
  virtual void give_back(std::uint32_t index) noexcept = 0;
};

/// A move-only lease on buffer `index` of a pool: `data()` is writable by whoever holds it.
/// Destroying (or reset()) a lease that still holds its buffer gives the buffer back to the pool.
/// Any thread may hold one, one thread at a time.
class FrameBuffer {
 public:
  FrameBuffer() = default;
  FrameBuffer(BufferOwner* owner, std::uint32_t index, std::span<std::byte> data) noexcept
      : owner_(owner), index_(index), data_(data) {}
  FrameBuffer(FrameBuffer&& other) noexcept
      : owner_(std::exchange(other.owner_, nullptr)), index_(other.index_), data_(other.data_) {}
  FrameBuffer& operator=(FrameBuffer&& other) noexcept {
    if (this != &other) {
      reset();
      owner_ = std::exchange(other.owner_, nullptr);
      index_ = other.index_;
      data_ = other.data_;
    }
    return *this;
  }
  FrameBuffer(const FrameBuffer&) = delete;
  FrameBuffer& operator=(const FrameBuffer&) = delete;
  ~FrameBuffer() { reset(); }

  [[nodiscard]] explicit operator bool() const noexcept { return owner_ != nullptr; }
  [[nodiscard]] std::span<std::byte> data() const noexcept { return data_; }
  [[nodiscard]] std::uint32_t index() const noexcept { return index_; }
  [[nodiscard]] BufferOwner* owner() const noexcept { return owner_; }

  /// Gives the buffer back to its pool now.
  void reset() noexcept {
    if (owner_ != nullptr) std::exchange(owner_, nullptr)->give_back(index_);
  }
  /// Ends the lease without giving the buffer back: the caller (the pool itself, turning the
  /// lease into a shared frame) takes over the duty. Returns the index.
  [[nodiscard]] std::uint32_t release() noexcept {
    owner_ = nullptr;
    return index_;
  }

 private:
  BufferOwner* owner_ = nullptr;
  std::uint32_t index_ = 0;
  std::span<std::byte> data_;
};

/// Where a streaming driver takes the memory of each frame (the camera's pool).
class BufferSource {
 public:
  virtual ~BufferSource() = default;
  /// Driver thread: a free buffer of at least `bytes`, or an empty lease when none is free (the
  /// driver then drops the frame and reports it with on_lost(LossReason::no_buffer)). Never
  /// blocks, never allocates.
  [[nodiscard]] virtual FrameBuffer acquire(std::size_t bytes) noexcept = 0;
  /// Any thread: the size of every buffer; start() refuses a source smaller than a frame.
  [[nodiscard]] virtual std::size_t buffer_bytes() const noexcept = 0;
};

// ---- Events -------------------------------------------------------------------------------------

/// What a driver reports with each frame.
struct FrameInfo {
  /// The device's frame counter as it reports it (GigE Vision block id: 1..65535, wrapping and
  /// skipping 0; see CameraCapabilities::frame_id_cycle). Gaps in it are frames lost upstream.
  std::uint64_t frame_id = 0;
  /// Triggered cameras: the rig-wide number of the trigger that exposed this frame (the count of
  /// software triggers the rig sent, or of the trigger generator's pulses since start), the same
  /// number on every camera. Free-running: none.
  std::optional<std::uint64_t> trigger_sequence;
  /// Start of exposure on the camera's clock, nanoseconds.
  std::int64_t device_timestamp_ns = 0;
  /// When the host had the frame, CLOCK_MONOTONIC (std::chrono::steady_clock), nanoseconds.
  std::int64_t host_timestamp_ns = 0;
  int width = 0;
  int height = 0;
  int stride = 0;  ///< bytes per row
  PixelFormat pixel_format = PixelFormat::mono8;
  std::size_t bytes_used = 0;

  bool operator==(const FrameInfo&) const = default;
};

enum class LossReason : std::uint8_t {
  no_buffer,   ///< the pool had no free buffer (consumers hold them all: back-pressure)
  incomplete,  ///< the transfer lost data (GigE Vision missing packets, V4L2 error flag)
  timeout,     ///< the frame did not finish in time
  other,
};

[[nodiscard]] constexpr std::string_view to_string(LossReason reason) {
  switch (reason) {
    case LossReason::no_buffer:
      return "no free buffer";
    case LossReason::incomplete:
      return "incomplete transfer";
    case LossReason::timeout:
      return "timeout";
    case LossReason::other:
      return "other";
  }
  return "?";
}

/// Frames a driver knows it lost. `frame_id` is the first lost id when the driver knows it (0 if
/// not); these frames also show up as a gap in the frame ids that follow.
struct FrameLoss {
  std::uint32_t count = 1;
  LossReason reason = LossReason::other;
  std::uint64_t frame_id = 0;
};

/// A camera failure. `connection_lost` means no frames will come until on_back(); the camera's
/// state becomes disconnected. Otherwise the error is reported and streaming goes on.
struct CameraError {
  bool connection_lost = false;
  std::string message;  ///< names the device and the reason
};

/// Receives a streaming camera's events (see the threading notes at the top).
class CameraListener {
 public:
  virtual ~CameraListener() = default;
  /// Driver thread: a filled frame; the listener takes over the lease. Frames of one camera come
  /// in order. Must not block.
  virtual void on_frame(FrameBuffer buffer, const FrameInfo& info) noexcept = 0;
  /// Driver thread: frames the driver knows it lost. Must not block.
  virtual void on_lost(const FrameLoss& loss) noexcept = 0;
  /// Driver thread or the driver's monitoring thread (each driver documents which).
  virtual void on_error(const CameraError& error) noexcept = 0;
  /// The same thread as on_error: a camera that lost its connection answers again and frames
  /// follow (its frame ids may start over).
  virtual void on_back() noexcept = 0;
};

// ---- The camera ---------------------------------------------------------------------------------

/// Whether a camera's device timestamps are on the rig's one clock, as far as it can tell now.
struct ClockState {
  enum class Kind : std::uint8_t {
    shared,   ///< on the rig's clock (by construction, or PTP locked within tolerance)
    locking,  ///< PTP enabled and not (yet) locked within tolerance: it may become shared
    own,      ///< its own clock: the ring maps it onto the host's, camera by camera
  };
  Kind kind = Kind::own;
  /// Whether the camera was asked to join the rig's clock (PTP enabled): then not sharing it is
  /// a fault to report, not the camera's nature.
  bool asked = false;
  /// Why it does not share the clock ("PtpStatus Listening", "3.2 us from the master, above the
  /// tolerance of 1 us"); empty when it does.
  std::string detail;
  /// PTP: PtpOffsetFromMaster when the camera reports it.
  std::optional<std::int64_t> offset_from_master_ns;

  bool operator==(const ClockState&) const = default;
};

[[nodiscard]] constexpr std::string_view to_string(ClockState::Kind kind) {
  switch (kind) {
    case ClockState::Kind::shared:
      return "shared";
    case ClockState::Kind::locking:
      return "locking";
    case ClockState::Kind::own:
      return "own";
  }
  return "?";
}

/// One camera of a driver. Control calls come from one control thread at a time (see the top);
/// state() and info() from any thread. Destroying a camera stops and closes it.
class Camera {
 public:
  virtual ~Camera() = default;

  /// Any thread: what discovery found.
  [[nodiscard]] virtual const CameraInfo& info() const = 0;
  /// Any thread: where the camera is in its state machine.
  [[nodiscard]] virtual CameraState state() const = 0;

  /// closed -> open: connects to the device.
  [[nodiscard]] virtual Result<void> open() = 0;
  /// open | configured -> configured: applies `config` (check_config first: an error names the
  /// field). Refused while streaming.
  [[nodiscard]] virtual Result<void> configure(const CameraConfig& config) = 0;
  /// configured -> streaming: starts the driver thread, which takes buffers from `buffers` and
  /// reports to `listener`; both must outlive streaming. Refused when buffers.buffer_bytes() is
  /// smaller than a frame.
  [[nodiscard]] virtual Result<void> start(BufferSource& buffers, CameraListener& listener) = 0;
  /// streaming, software trigger mode: expose one frame now. Its FrameInfo::trigger_sequence is
  /// `sequence`, the rig-wide trigger number the caller gives every camera.
  [[nodiscard]] virtual Result<void> trigger(std::uint64_t sequence) = 0;
  /// streaming | disconnected -> configured: stops the driver thread and returns once it has
  /// ended; no callback comes after stop() returns, and every undelivered buffer is back.
  [[nodiscard]] virtual Result<void> stop() = 0;
  /// any state but closed -> closed (stops first when streaming).
  [[nodiscard]] virtual Result<void> close() = 0;
  /// Configured: the bytes each frame buffer must hold for the stream configured as `config`:
  /// the camera's whole payload, the image and whatever the camera sends with it (chunk data).
  /// Any thread. By default the image alone.
  [[nodiscard]] virtual std::size_t frame_buffer_bytes(const CameraConfig& config) const {
    return frame_bytes(config);
  }
  /// Configured or streaming: whether its device clock is the rig's now (PTP cameras read their
  /// port state and offset; a few milliseconds). Control thread. By default what
  /// CameraCapabilities::shared_clock says.
  [[nodiscard]] virtual Result<ClockState> clock_state() {
    ClockState s;
    s.kind = info().capabilities.shared_clock ? ClockState::Kind::shared : ClockState::Kind::own;
    if (s.kind != ClockState::Kind::shared) s.detail = "its own clock";
    return s;
  }
};

/// What one RigTrigger::fire() found out.
struct RigTriggerReport {
  /// Cameras that did not acknowledge this trigger (their device ids): a wrong key, or gone.
  std::vector<std::string> unanswered;
  /// Cameras that said the trigger's time had passed when it came (they acted at once).
  std::vector<std::string> late;
};

/// A trigger the whole rig shares: one message per set that every camera acts on (GigE Vision
/// action commands), instead of one call per camera (Camera::trigger). One thread calls it (the
/// capture session's trigger thread), which is the cameras' control thread meanwhile.
class RigTrigger {
 public:
  virtual ~RigTrigger() = default;
  /// Before the first fire(): reads the time line the triggers are scheduled on, for `rate_hz`
  /// triggers a second.
  [[nodiscard]] virtual Result<void> start(double rate_hz) = 0;
  /// Waits until trigger `sequence` is due to be sent, then sends it; returns once sent and
  /// acknowledged (or not, in the report). An error says what failed and which camera.
  [[nodiscard]] virtual Result<RigTriggerReport> fire(std::uint64_t sequence) = 0;
};

/// A driver: finds its cameras and makes Camera objects for them. Its functions may be called
/// from any thread, one call at a time.
class CameraDriver {
 public:
  virtual ~CameraDriver() = default;
  /// "sim", "aravis", "v4l2".
  [[nodiscard]] virtual std::string_view name() const = 0;
  /// Every camera the driver can reach now. An error names what failed (a library, a network).
  [[nodiscard]] virtual Result<std::vector<CameraInfo>> discover() = 0;
  /// A closed Camera for one of discover()'s results; an error names the device when it is gone.
  [[nodiscard]] virtual Result<std::unique_ptr<Camera>> create(const CameraInfo& info) = 0;
};

}  // namespace omnicap::drivers
