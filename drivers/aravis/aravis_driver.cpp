// The Aravis driver (aravis_driver.h): discovery, the camera's driver thread, feature access,
// zero-copy streaming into the pool, loss counting, reconnection.

#include "omnicap/drivers/aravis/aravis_driver.h"

#include <arv.h>

#include <algorithm>
#include <cmath>
#include <condition_variable>
#include <deque>
#include <functional>
#include <future>
#include <mutex>
#include <thread>
#include <utility>

#include <fmt/format.h>

namespace omnicap::drivers::aravis {
namespace {

using Clock = std::chrono::steady_clock;

std::int64_t steady_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch())
      .count();
}

/// Aravis' device list and interfaces are process-wide and unguarded: discovery and opening a
/// device take this lock.
std::mutex& library_mutex() {
  static std::mutex mutex;
  return mutex;
}

/// The message of `error` (freed), or `fallback` when there is none.
std::string take(GError*& error, std::string_view fallback = "failed") {
  if (error == nullptr) return std::string(fallback);
  std::string text = error->message != nullptr ? error->message : std::string(fallback);
  g_clear_error(&error);
  return text;
}

std::string text_or_empty(const char* s) {
  return s != nullptr ? std::string(s) : std::string();
}

std::optional<PixelFormat> pixel_format_of(std::string_view pfnc) {
  auto parsed = parse_pixel_format(pfnc);
  if (!parsed) return std::nullopt;
  return *parsed;
}

std::optional<PixelFormat> pixel_format_of(ArvPixelFormat format) {
  switch (format) {
    case ARV_PIXEL_FORMAT_MONO_8:
      return PixelFormat::mono8;
    case ARV_PIXEL_FORMAT_MONO_16:
      return PixelFormat::mono16;
    case ARV_PIXEL_FORMAT_RGB_8_PACKED:
      return PixelFormat::rgb8;
    case ARV_PIXEL_FORMAT_BAYER_RG_8:
      return PixelFormat::bayer_rg8;
    default:
      return std::nullopt;
  }
}

/// ArvBufferStatus -> its place in AravisCameraStats::failed_by_status.
std::size_t status_slot(ArvBufferStatus status) {
  switch (status) {
    case ARV_BUFFER_STATUS_CLEARED:
      return 0;
    case ARV_BUFFER_STATUS_TIMEOUT:
      return 1;
    case ARV_BUFFER_STATUS_MISSING_PACKETS:
      return 2;
    case ARV_BUFFER_STATUS_WRONG_PACKET_ID:
      return 3;
    case ARV_BUFFER_STATUS_SIZE_MISMATCH:
      return 4;
    case ARV_BUFFER_STATUS_FILLING:
      return 5;
    case ARV_BUFFER_STATUS_ABORTED:
      return 6;
    default:
      return 7;
  }
}

LossReason loss_reason(ArvBufferStatus status) {
  switch (status) {
    case ARV_BUFFER_STATUS_MISSING_PACKETS:
    case ARV_BUFFER_STATUS_WRONG_PACKET_ID:
    case ARV_BUFFER_STATUS_SIZE_MISMATCH:
      return LossReason::incomplete;
    case ARV_BUFFER_STATUS_TIMEOUT:
      return LossReason::timeout;
    default:
      return LossReason::other;
  }
}

/// Opens `device`: by address first for GigE (a unicast discovery, which also finds a camera
/// that came back since the last device list), then by id. Takes the library lock.
Result<ArvCamera*> open_arv_camera(const DeviceEntry& device) {
  std::lock_guard lock(library_mutex());
  GError* error = nullptr;
  ArvCamera* camera = nullptr;
  if (device.interface == "GigEVision" && !device.address.empty()) {
    camera = arv_camera_new(device.address.c_str(), &error);
    g_clear_error(&error);
  }
  if (camera == nullptr) camera = arv_camera_new(device.id.c_str(), &error);
  if (camera == nullptr) {
    return fail("aravis:" + device.id, "cannot open the camera: " + take(error));
  }
  // Refuse out-of-range and read-only writes instead of letting the camera clamp or ignore them.
  arv_camera_set_range_check_policy(camera, ARV_RANGE_CHECK_POLICY_ENABLE);
  arv_camera_set_access_check_policy(camera, ARV_ACCESS_CHECK_POLICY_ENABLE);
  return camera;
}

/// Feature access with messages that name the camera and the feature.
class Features {
 public:
  Features(ArvCamera* camera, std::string camera_name)
      : camera_(camera), device_(arv_camera_get_device(camera)), name_(std::move(camera_name)) {}

  [[nodiscard]] bool has(const char* feature) const {
    GError* error = nullptr;
    const bool available = arv_camera_is_feature_available(camera_, feature, &error) != 0;
    g_clear_error(&error);
    return available;
  }

  [[nodiscard]] tl::unexpected<Error> error(std::string_view feature, std::string reason) const {
    return fail(fmt::format("{}: feature '{}'", name_, feature), std::move(reason));
  }

  /// Sets `feature` from text, whatever its type: the GenICam node converts it. A command with
  /// an empty value is executed.
  [[nodiscard]] Result<void> set(const std::string& feature, const std::string& value) const {
    ArvGcNode* node = arv_device_get_feature(device_, feature.c_str());
    if (node == nullptr) return error(feature, "the camera has no such feature");
    if (!ARV_IS_GC_FEATURE_NODE(node)) return error(feature, "not a feature node");
    GError* err = nullptr;
    if (ARV_IS_GC_COMMAND(node)) {
      if (!value.empty()) return error(feature, "a command takes no value, got '" + value + "'");
      arv_gc_command_execute(ARV_GC_COMMAND(node), &err);
      if (err != nullptr) return error(feature, "cannot execute: " + take(err));
      return {};
    }
    if (ARV_IS_GC_ENUMERATION(node)) {
      // Name the entries in the message: the commonest mistake is a value the camera lacks.
      if (!has_entry(feature, value)) {
        return error(feature,
                     fmt::format("'{}' is not one of its values ({})", value, entries(feature)));
      }
    }
    arv_gc_feature_node_set_value_from_string(ARV_GC_FEATURE_NODE(node), value.c_str(), &err);
    if (err != nullptr) return error(feature, fmt::format("cannot set '{}': {}", value, take(err)));
    return {};
  }

  [[nodiscard]] Result<std::string> get(const std::string& feature) const {
    ArvGcNode* node = arv_device_get_feature(device_, feature.c_str());
    if (node == nullptr) return error(feature, "the camera has no such feature");
    if (!ARV_IS_GC_FEATURE_NODE(node) || ARV_IS_GC_COMMAND(node)) {
      return error(feature, "has no value to read");
    }
    GError* err = nullptr;
    const char* value = arv_gc_feature_node_get_value_as_string(ARV_GC_FEATURE_NODE(node), &err);
    if (err != nullptr) return error(feature, "cannot read: " + take(err));
    return text_or_empty(value);
  }

  [[nodiscard]] Result<void> set_int(const char* feature, std::int64_t value) const {
    GError* err = nullptr;
    arv_camera_set_integer(camera_, feature, value, &err);
    if (err != nullptr) return error(feature, fmt::format("cannot set {}: {}", value, take(err)));
    return {};
  }

  [[nodiscard]] Result<void> set_enum(const char* feature, const std::string& value) const {
    if (!has_entry(feature, value)) {
      return error(feature,
                   fmt::format("'{}' is not one of its values ({})", value, entries(feature)));
    }
    GError* err = nullptr;
    arv_camera_set_string(camera_, feature, value.c_str(), &err);
    if (err != nullptr) return error(feature, fmt::format("cannot set '{}': {}", value, take(err)));
    return {};
  }

  [[nodiscard]] bool has_entry(std::string_view feature, const std::string& value) const {
    for (const std::string& e : entry_list(feature)) {
      if (e == value) return true;
    }
    return false;
  }

  [[nodiscard]] std::vector<std::string> entry_list(std::string_view feature) const {
    std::vector<std::string> out;
    guint n = 0;
    GError* err = nullptr;
    const char** values = arv_camera_dup_available_enumerations_as_strings(
        camera_, std::string(feature).c_str(), &n, &err);
    g_clear_error(&err);
    for (guint i = 0; values != nullptr && i < n; ++i) out.emplace_back(values[i]);
    g_free(static_cast<void*>(values));
    return out;
  }

  [[nodiscard]] std::string entries(std::string_view feature) const {
    std::string out;
    for (const std::string& e : entry_list(feature)) out += (out.empty() ? "" : ", ") + e;
    return out.empty() ? std::string("none") : out;
  }

  [[nodiscard]] const std::string& camera_name() const { return name_; }

 private:
  ArvCamera* camera_;
  ArvDevice* device_;
  std::string name_;
};

/// What discovery reports of an open camera.
CameraCapabilities read_capabilities(ArvCamera* camera, bool gige, bool shared_clock) {
  CameraCapabilities caps;
  GError* err = nullptr;
  gint lo = 0;
  gint hi = 0;
  arv_camera_get_width_bounds(camera, &lo, &hi, &err);
  g_clear_error(&err);
  caps.max_width = hi;
  arv_camera_get_height_bounds(camera, &lo, &hi, &err);
  g_clear_error(&err);
  caps.max_height = hi;
  guint n = 0;
  const char** formats = arv_camera_dup_available_pixel_formats_as_strings(camera, &n, &err);
  g_clear_error(&err);
  for (guint i = 0; formats != nullptr && i < n; ++i) {
    if (auto f = pixel_format_of(formats[i])) caps.pixel_formats.push_back(*f);
  }
  g_free(static_cast<void*>(formats));
  double dlo = 0;
  double dhi = 0;
  if (arv_camera_is_frame_rate_available(camera, &err) != 0) {
    arv_camera_get_frame_rate_bounds(camera, &dlo, &dhi, &err);
    caps.max_frame_rate_hz = dhi;
  }
  g_clear_error(&err);
  if (arv_camera_is_exposure_time_available(camera, &err) != 0) {
    arv_camera_get_exposure_time_bounds(camera, &dlo, &dhi, &err);
    caps.min_exposure_us = dlo;
    caps.max_exposure_us = dhi;
  }
  g_clear_error(&err);
  if (arv_camera_is_gain_available(camera, &err) != 0) {
    arv_camera_get_gain_bounds(camera, &dlo, &dhi, &err);
    caps.min_gain_db = dlo;
    caps.max_gain_db = dhi;
  }
  g_clear_error(&err);
  caps.software_trigger = arv_camera_is_software_trigger_supported(camera, &err) != 0;
  g_clear_error(&err);
  const char** sources = arv_camera_dup_available_trigger_sources(camera, &n, &err);
  g_clear_error(&err);
  for (guint i = 0; sources != nullptr && i < n; ++i) {
    const std::string_view s = sources[i];
    if (s.starts_with("Line")) ++caps.trigger_lines;  // Line0..LineN-1 (SFNC)
  }
  g_free(static_cast<void*>(sources));
  caps.frame_id_cycle = gige ? 65535 : 0;  // GVSP 16-bit block ids; U3V ids are 64-bit
  caps.shared_clock = shared_clock;
  return caps;
}

}  // namespace

std::uint32_t stream_buffer_count(double fps, double seconds) {
  if (!(fps > 0) || !(seconds > 0)) return 4;
  const double n = std::ceil(fps * seconds);
  return static_cast<std::uint32_t>(std::clamp(n, 4.0, 64.0));
}

std::uint64_t hardware_trigger_sequence(std::optional<std::uint64_t> previous, bool ids_continuous,
                                        std::uint32_t gap, std::int64_t elapsed_ns,
                                        double rate_hz) {
  if (!previous) return 0;
  if (ids_continuous) return *previous + 1 + gap;
  const double pulses = static_cast<double>(elapsed_ns) * rate_hz / 1e9;
  return *previous + static_cast<std::uint64_t>(std::max(1.0, std::round(pulses)));
}

Result<std::vector<DeviceEntry>> list_devices() {
  std::lock_guard lock(library_mutex());
  arv_update_device_list();
  std::vector<DeviceEntry> out;
  const unsigned n = arv_get_n_devices();
  for (unsigned i = 0; i < n; ++i) {
    DeviceEntry d;
    d.id = text_or_empty(arv_get_device_id(i));
    d.vendor = text_or_empty(arv_get_device_vendor(i));
    d.model = text_or_empty(arv_get_device_model(i));
    d.serial = text_or_empty(arv_get_device_serial_nbr(i));
    d.address = text_or_empty(arv_get_device_address(i));
    d.physical_id = text_or_empty(arv_get_device_physical_id(i));
    d.interface = text_or_empty(arv_get_device_protocol(i));
    out.push_back(std::move(d));
  }
  std::sort(out.begin(), out.end(),
            [](const DeviceEntry& a, const DeviceEntry& b) { return a.id < b.id; });
  return out;
}

Result<DeviceEntry> find_device(const std::vector<DeviceEntry>& devices, std::string_view device) {
  auto listing = [&] {
    std::string s;
    for (const DeviceEntry& d : devices) {
      s += fmt::format("{}{} (serial {}, {})", s.empty() ? "" : ", ", d.id, d.serial, d.address);
    }
    return s.empty() ? std::string("no camera was found") : "found: " + s;
  };
  if (device.empty()) {
    if (devices.size() == 1) return devices.front();
    return fail("aravis", fmt::format("no device given and {} camera(s) connected; {}",
                                      devices.size(), listing()));
  }
  for (const DeviceEntry& d : devices) {
    if (d.id == device || d.serial == device || d.address == device || d.physical_id == device) {
      return d;
    }
  }
  return fail(fmt::format("aravis:{}", device),
              fmt::format("no camera with this id, serial or address; {}", listing()));
}

Result<std::vector<FeatureReport>> describe_features(const DeviceEntry& device) {
  auto opened = open_arv_camera(device);
  if (!opened) return tl::unexpected(opened.error());
  ArvCamera* camera = *opened;
  ArvDevice* dev = arv_camera_get_device(camera);
  static const char* const kNames[] = {"DeviceVendorName",
                                       "DeviceModelName",
                                       "DeviceSerialNumber",
                                       "DeviceID",
                                       "SensorWidth",
                                       "SensorHeight",
                                       "Width",
                                       "Height",
                                       "OffsetX",
                                       "OffsetY",
                                       "PixelFormat",
                                       "AcquisitionMode",
                                       "AcquisitionFrameRate",
                                       "AcquisitionFrameRateAbs",
                                       "AcquisitionFrameRateEnable",
                                       "ExposureTime",
                                       "ExposureTimeAbs",
                                       "Gain",
                                       "GainRaw",
                                       "TriggerSelector",
                                       "TriggerMode",
                                       "TriggerSource",
                                       "TriggerActivation",
                                       "TriggerSoftware",
                                       "PayloadSize",
                                       "GevSCPSPacketSize",
                                       "GevSCPD",
                                       "GevTimestampTickFrequency",
                                       "GevTimestampControlLatch",
                                       "GevTimestampValue",
                                       "TimestampLatch",
                                       "TimestampLatchValue",
                                       "PtpEnable",
                                       "PtpStatus",
                                       "GevIEEE1588",
                                       "GevIEEE1588Status",
                                       "ChunkModeActive",
                                       "ChunkSelector",
                                       "ChunkEnable",
                                       "ActionDeviceKey",
                                       "ActionGroupKey",
                                       "ActionGroupMask",
                                       "ActionSelector"};
  std::vector<FeatureReport> out;
  for (const char* name : kNames) {
    FeatureReport r;
    r.name = name;
    ArvGcNode* node = arv_device_get_feature(dev, name);
    GError* err = nullptr;
    r.available = node != nullptr && arv_camera_is_feature_available(camera, name, &err) != 0;
    g_clear_error(&err);
    if (r.available && ARV_IS_GC_FEATURE_NODE(node)) {
      const char* type = arv_dom_node_get_node_name(ARV_DOM_NODE(node));
      r.type = text_or_empty(type);
      switch (arv_gc_feature_node_get_actual_access_mode(ARV_GC_FEATURE_NODE(node))) {
        case ARV_GC_ACCESS_MODE_RO:
          r.access = "RO";
          break;
        case ARV_GC_ACCESS_MODE_WO:
          r.access = "WO";
          break;
        case ARV_GC_ACCESS_MODE_RW:
          r.access = "RW";
          break;
        default:
          r.access = "?";
          break;
      }
      if (!ARV_IS_GC_COMMAND(node) && r.access != "WO") {
        const char* v = arv_gc_feature_node_get_value_as_string(ARV_GC_FEATURE_NODE(node), &err);
        r.value = err != nullptr ? "(unreadable: " + take(err) + ")" : text_or_empty(v);
      }
      if (ARV_IS_GC_ENUMERATION(node)) {
        r.range = Features(camera, "aravis:" + device.id).entries(name);
      } else if (ARV_IS_GC_INTEGER(node)) {
        gint64 lo = 0;
        gint64 hi = 0;
        arv_camera_get_integer_bounds(camera, name, &lo, &hi, &err);
        if (err == nullptr) r.range = fmt::format("[{}, {}]", lo, hi);
        g_clear_error(&err);
      } else if (ARV_IS_GC_FLOAT(node)) {
        double lo = 0;
        double hi = 0;
        arv_camera_get_float_bounds(camera, name, &lo, &hi, &err);
        if (err == nullptr) r.range = fmt::format("[{}, {}]", lo, hi);
        g_clear_error(&err);
      }
    }
    out.push_back(std::move(r));
  }
  g_object_unref(camera);
  return out;
}

// ---- A camera ---------------------------------------------------------------------------------

struct AravisCamera::Impl {
  Impl(AravisOptions opts, DeviceEntry dev, CameraInfo camera_info)
      : options(std::move(opts)),
        device(std::move(dev)),
        info(std::move(camera_info)),
        name("aravis:" + info.device),
        state(name) {}

  const AravisOptions options;
  const DeviceEntry device;
  const CameraInfo info;
  const std::string name;
  CameraStateMachine state;

  // The command queue into the driver thread.
  std::thread thread;
  std::mutex mutex;
  std::condition_variable wake;
  std::deque<std::shared_ptr<std::packaged_task<void()>>> commands;
  bool quit = false;
  // Set by Aravis' threads; read by ours.
  std::atomic<bool> control_lost{false};
  std::atomic<std::uint64_t> buffers_done{0};

  mutable std::mutex stats_mutex;
  AravisCameraStats stats;
  std::atomic<bool> chunks{false};

  // ---- Driver thread only from here on ----
  ArvCamera* camera = nullptr;
  ArvStream* stream = nullptr;
  gulong lost_handler = 0;
  bool gige = false;
  CameraConfig config;
  bool has_config = false;
  std::size_t payload = 0;
  ArvChunkParser* chunk_parser = nullptr;
  BufferSource* buffers = nullptr;
  CameraListener* listener = nullptr;
  bool streaming = false;
  bool disconnected = false;
  struct Slot {
    ArvBuffer* arv = nullptr;  // wraps the pool buffer's memory; ours holds one reference
    const std::byte* memory = nullptr;
    FrameBuffer lease;  // held while the buffer is queued on the stream
  };
  std::vector<Slot> slots;  // by pool index; grows only when a new index shows up
  std::uint32_t queued = 0;
  std::uint32_t target = 0;
  std::uint64_t popped = 0;
  std::uint64_t underruns_at_frame = 0;  // Aravis' underrun count at the last SUCCESS frame
  std::uint64_t failed_since_frame = 0;  // failed buffers since the last SUCCESS frame
  std::optional<std::uint16_t> last_id;
  int skip_left = 0;                         // frames still to skip since the acquisition started
  std::optional<std::uint64_t> hw_sequence;  // hardware trigger: the last frame's pulse number
  std::int64_t hw_host_ns = 0;
  std::int64_t last_buffer_ns = 0;
  std::int64_t last_probe_ns = 0;
  std::int64_t next_reconnect_ns = 0;
  struct SentTrigger {
    std::uint64_t sequence;
    std::int64_t host_ns;
  };
  std::deque<SentTrigger> triggers;

  // ---- Running work on the driver thread ----

  template <typename F>
  auto call(F&& f) -> decltype(f()) {
    using R = decltype(f());
    if (std::this_thread::get_id() == thread.get_id()) return f();
    std::optional<R> result;
    auto task = std::make_shared<std::packaged_task<void()>>([&] { result.emplace(f()); });
    auto done = task->get_future();
    {
      std::lock_guard lock(mutex);
      commands.push_back(task);
    }
    wake.notify_all();
    done.get();
    return std::move(*result);
  }

  void start_thread() {
    {
      std::lock_guard lock(mutex);
      quit = false;
    }
    thread = std::thread([this] { run(); });
  }

  void end_thread() {
    {
      std::lock_guard lock(mutex);
      quit = true;
    }
    wake.notify_all();
    if (thread.joinable()) thread.join();
  }

  void run() {
    std::unique_lock lock(mutex);
    while (true) {
      const auto timeout = wait_time();
      wake.wait_for(lock, timeout, [this] {
        return quit || !commands.empty() || control_lost.load(std::memory_order_acquire) ||
               (streaming && buffers_done.load(std::memory_order_acquire) != popped);
      });
      if (quit && commands.empty()) return;
      auto pending = std::move(commands);
      commands.clear();
      lock.unlock();
      for (auto& task : pending) (*task)();
      service();
      lock.lock();
    }
  }

  [[nodiscard]] std::chrono::milliseconds wait_time() const {
    if (disconnected) return options.reconnect_interval;
    if (streaming)
      return queued < target ? std::chrono::milliseconds(2) : std::chrono::milliseconds(50);
    return std::chrono::milliseconds(1000);
  }

  // ---- Callbacks from Aravis' threads: only flags and a wake-up ----

  static void on_stream_event(void* user, ArvStreamCallbackType type, ArvBuffer* /*buffer*/) {
    if (type != ARV_STREAM_CALLBACK_TYPE_BUFFER_DONE) return;
    auto* self = static_cast<Impl*>(user);
    self->buffers_done.fetch_add(1, std::memory_order_acq_rel);
    { std::lock_guard lock(self->mutex); }  // no lost wake-up between the check and the wait
    self->wake.notify_all();
  }

  static void on_control_lost(ArvGvDevice* /*device*/, gpointer user) {
    auto* self = static_cast<Impl*>(user);
    self->control_lost.store(true, std::memory_order_release);
    { std::lock_guard lock(self->mutex); }
    self->wake.notify_all();
  }

  // ---- Opening and configuring (driver thread) ----

  Result<void> connect() {
    auto opened = open_arv_camera(device);
    if (!opened) return tl::unexpected(opened.error());
    camera = *opened;
    gige = arv_camera_is_gv_device(camera) != 0;
    control_lost.store(false);
    ArvDevice* dev = arv_camera_get_device(camera);
    lost_handler = g_signal_connect(dev, "control-lost", G_CALLBACK(&Impl::on_control_lost), this);
    if (gige) {
      GError* err = nullptr;
      const guint64 hz = arv_gv_device_get_timestamp_tick_frequency(ARV_GV_DEVICE(dev), &err);
      g_clear_error(&err);
      std::lock_guard lock(stats_mutex);
      stats.timestamp_tick_hz = hz;
    }
    return {};
  }

  void disconnect_device() {
    if (camera == nullptr) return;
    if (lost_handler != 0) g_signal_handler_disconnect(arv_camera_get_device(camera), lost_handler);
    lost_handler = 0;
    if (chunk_parser != nullptr) g_object_unref(chunk_parser);
    chunk_parser = nullptr;
    g_object_unref(camera);  // joins Aravis' heartbeat thread
    camera = nullptr;
  }

  Result<void> apply_config(const CameraConfig& c) {
    const Features f(camera, name);
    // Free-running first: some cameras refuse size changes while a trigger is armed.
    if (f.has("TriggerSelector") && f.has("TriggerMode")) {
      for (const std::string& selector : f.entry_list("TriggerSelector")) {
        if (auto ok = f.set_enum("TriggerSelector", selector); !ok) return ok;
        if (auto ok = f.set_enum("TriggerMode", "Off"); !ok) return ok;
      }
    }
    if (f.has("AcquisitionMode")) {
      if (auto ok = f.set_enum("AcquisitionMode", "Continuous"); !ok) return ok;
    }
    const bool offsets = f.has("OffsetX") && f.has("OffsetY");
    if (offsets) {
      if (auto ok = f.set_int("OffsetX", 0); !ok) return ok;
      if (auto ok = f.set_int("OffsetY", 0); !ok) return ok;
    }
    if (auto ok = f.set_int("Width", c.width); !ok) return ok;
    if (auto ok = f.set_int("Height", c.height); !ok) return ok;
    if (offsets) {
      // A region below the sensor's size is its centre (as the sim does), on the increments.
      GError* err = nullptr;
      gint lo = 0;
      gint hi = 0;
      arv_camera_get_x_offset_bounds(camera, &lo, &hi, &err);
      g_clear_error(&err);
      const gint xinc = std::max(1, arv_camera_get_x_offset_increment(camera, &err));
      g_clear_error(&err);
      const gint x = std::clamp((info.capabilities.max_width - c.width) / 2 / xinc * xinc, lo, hi);
      arv_camera_get_y_offset_bounds(camera, &lo, &hi, &err);
      g_clear_error(&err);
      const gint yinc = std::max(1, arv_camera_get_y_offset_increment(camera, &err));
      g_clear_error(&err);
      const gint y =
          std::clamp((info.capabilities.max_height - c.height) / 2 / yinc * yinc, lo, hi);
      if (auto ok = f.set_int("OffsetX", x); !ok) return ok;
      if (auto ok = f.set_int("OffsetY", y); !ok) return ok;
    }
    if (auto ok = f.set_enum("PixelFormat", std::string(to_string(c.pixel_format))); !ok) {
      return ok;
    }
    GError* err = nullptr;
    if (arv_camera_is_frame_rate_available(camera, &err) != 0) {
      // Aravis' setter knows the vendors' frame-rate features; it also clears the triggers.
      arv_camera_set_frame_rate(camera, c.frame_rate_hz, &err);
      if (err != nullptr) {
        return f.error("AcquisitionFrameRate",
                       fmt::format("cannot set {} fps: {}", c.frame_rate_hz, take(err)));
      }
    }
    g_clear_error(&err);
    if (arv_camera_is_exposure_time_available(camera, &err) != 0) {
      arv_camera_set_exposure_time(camera, c.exposure_us, &err);
      if (err != nullptr) {
        return f.error("ExposureTime",
                       fmt::format("cannot set {} us: {}", c.exposure_us, take(err)));
      }
    }
    g_clear_error(&err);
    if (arv_camera_is_gain_available(camera, &err) != 0) {
      arv_camera_set_gain(camera, c.gain_db, &err);
      if (err != nullptr) {
        return f.error("Gain", fmt::format("cannot set {}: {}", c.gain_db, take(err)));
      }
    }
    g_clear_error(&err);
    if (c.trigger.mode != TriggerMode::free_running) {
      const std::string source = c.trigger.mode == TriggerMode::software
                                     ? std::string("Software")
                                     : fmt::format("Line{}", c.trigger.line);
      if (auto ok = f.set_enum("TriggerSelector", "FrameStart"); !ok) return ok;
      if (auto ok = f.set_enum("TriggerMode", "On"); !ok) return ok;
      if (auto ok = f.set_enum("TriggerSource", source); !ok) return ok;
      if (c.trigger.mode == TriggerMode::hardware && f.has("TriggerActivation")) {
        const std::string edge =
            c.trigger.edge == TriggerEdge::rising ? "RisingEdge" : "FallingEdge";
        if (auto ok = f.set_enum("TriggerActivation", edge); !ok) return ok;
      }
    }
    for (const Feature& feature : options.features) {
      if (auto ok = f.set(feature.name, feature.value); !ok) return ok;
    }
    if (options.ptp) {
      const char* enable = f.has("PtpEnable") ? "PtpEnable" : "GevIEEE1588";
      if (!f.has(enable)) {
        return f.error("PtpEnable",
                       "PTP was asked for but is not available on this camera "
                       "(neither PtpEnable nor GevIEEE1588)");
      }
      if (auto ok = f.set(enable, "true"); !ok) return ok;
    }
    chunks.store(false);
    if (options.chunks) {
      const bool available = arv_camera_are_chunks_available(camera, &err) != 0;
      g_clear_error(&err);
      if (!available) {
        return f.error("ChunkModeActive",
                       "chunk timestamps and frame ids were asked for but are not available on "
                       "this camera");
      }
      arv_camera_set_chunks(camera, "Timestamp,FrameID", &err);
      if (err != nullptr) return f.error("ChunkSelector", "cannot enable chunks: " + take(err));
      if (chunk_parser == nullptr) chunk_parser = arv_camera_create_chunk_parser(camera);
      chunks.store(true);
    }
    payload = arv_camera_get_payload(camera, &err);
    if (err != nullptr) return f.error("PayloadSize", "cannot read: " + take(err));
    return {};
  }

  // ---- Streaming (driver thread) ----

  Result<void> open_stream() {
    GError* err = nullptr;
    if (gige) {
      // As root Aravis would receive through a packet socket, which sees nothing on loopback.
      arv_camera_gv_set_stream_options(camera, ARV_GV_STREAM_OPTION_PACKET_SOCKET_DISABLED);
      const StreamTuning& t = options.stream;
      if (t.packet_size > 0) {
        arv_camera_gv_set_packet_size(camera, t.packet_size, &err);
        if (err != nullptr) {
          return Features(camera, name)
              .error("GevSCPSPacketSize",
                     fmt::format("cannot set {} bytes: {}", t.packet_size, take(err)));
        }
      }
      if (t.packet_delay_ns > 0) {
        arv_camera_gv_set_packet_delay(camera, t.packet_delay_ns, &err);
        if (err != nullptr) {
          return Features(camera, name)
              .error("GevSCPD", fmt::format("cannot set {} ns: {}", t.packet_delay_ns, take(err)));
        }
      }
    }
    stream = arv_camera_create_stream(camera, &Impl::on_stream_event, this, &err);
    if (stream == nullptr) return fail(name, "cannot create the stream: " + take(err));
    if (gige && ARV_IS_GV_STREAM(stream)) {
      const StreamTuning& t = options.stream;
      if (t.socket_buffer_bytes == 0) {
        g_object_set(stream, "socket-buffer", ARV_GV_STREAM_SOCKET_BUFFER_AUTO, nullptr);
      } else {
        g_object_set(stream, "socket-buffer", ARV_GV_STREAM_SOCKET_BUFFER_FIXED,
                     "socket-buffer-size", static_cast<gint>(t.socket_buffer_bytes), nullptr);
      }
      g_object_set(
          stream, "packet-resend",
          t.packet_resend ? ARV_GV_STREAM_PACKET_RESEND_ALWAYS : ARV_GV_STREAM_PACKET_RESEND_NEVER,
          nullptr);
      if (t.packet_timeout_us > 0) {
        g_object_set(stream, "packet-timeout", static_cast<guint>(t.packet_timeout_us), nullptr);
      }
      if (t.frame_retention_us > 0) {
        g_object_set(stream, "frame-retention", static_cast<guint>(t.frame_retention_us), nullptr);
      }
    }
    buffers_done.store(0);
    popped = 0;
    underruns_at_frame = 0;
    failed_since_frame = 0;
    queued = 0;
    last_id.reset();
    skip_left = config.trigger.mode == TriggerMode::free_running ? options.skip_first_frames : 0;
    triggers.clear();
    top_up();
    arv_camera_start_acquisition(camera, &err);
    if (err != nullptr) {
      std::string why = take(err);
      close_stream();
      return fail(name, "cannot start the acquisition: " + why);
    }
    last_buffer_ns = last_probe_ns = steady_ns();
    return {};
  }

  /// Ends the stream and gives every queued buffer back: the stream's thread has ended before
  /// the pool sees them again (no write into a buffer after it went back).
  void close_stream() {
    if (stream != nullptr) {
      g_object_unref(stream);  // stops and joins the receive thread, drops its buffer refs
      stream = nullptr;
    }
    for (Slot& slot : slots) {
      slot.lease.reset();
      if (slot.arv != nullptr) g_object_unref(slot.arv);
      slot.arv = nullptr;
      slot.memory = nullptr;
    }
    queued = 0;
  }

  /// Queues free pool buffers until the stream holds `target`.
  void top_up() {
    while (stream != nullptr && queued < target) {
      FrameBuffer lease = buffers->acquire(payload);
      if (!lease) {
        std::lock_guard lock(stats_mutex);
        ++stats.no_pool_buffer;
        return;
      }
      const std::uint32_t index = lease.index();
      if (index >= slots.size()) slots.resize(index + 1);  // once per pool buffer, ever
      Slot& slot = slots[index];
      if (slot.arv == nullptr || slot.memory != lease.data().data()) {
        if (slot.arv != nullptr) g_object_unref(slot.arv);
        slot.arv =
            arv_buffer_new_full(payload, lease.data().data(), GUINT_TO_POINTER(index + 1), nullptr);
        slot.memory = lease.data().data();
      }
      slot.lease = std::move(lease);
      g_object_ref(slot.arv);  // the stream's reference (push takes it over)
      arv_stream_push_buffer(stream, slot.arv);
      ++queued;
    }
  }

  void service() {
    const std::int64_t now = steady_ns();
    if (disconnected) {
      if (now >= next_reconnect_ns) reconnect();
      return;
    }
    if (!streaming) return;
    if (control_lost.load(std::memory_order_acquire)) {
      lose("the camera stopped answering its heartbeat (Aravis control-lost)");
      return;
    }
    while (popped < buffers_done.load(std::memory_order_acquire)) {
      ArvBuffer* buffer = arv_stream_timeout_pop_buffer(stream, 20000);
      if (buffer == nullptr) break;
      ++popped;
      handle(buffer);
      g_object_unref(buffer);  // the reference pop handed us; the slot keeps its own
    }
    guint64 completed = 0;
    guint64 failures = 0;
    guint64 underruns = 0;
    arv_stream_get_statistics(stream, &completed, &failures, &underruns);
    {
      std::lock_guard lock(stats_mutex);
      stats.underrun_packets = underruns;
    }
    if (gige && ARV_IS_GV_STREAM(stream)) {
      guint64 resent = 0;
      guint64 missing = 0;
      arv_gv_stream_get_statistics(ARV_GV_STREAM(stream), &resent, &missing);
      std::lock_guard lock(stats_mutex);
      stats.resent_packets = resent;
      stats.missing_packets = missing;
    }
    top_up();
    probe_if_stalled(steady_ns());
  }

  void handle(ArvBuffer* buffer) {
    const auto index =
        static_cast<std::uint32_t>(GPOINTER_TO_UINT(arv_buffer_get_user_data(buffer)));
    if (index == 0 || index > slots.size() || slots[index - 1].arv != buffer) return;  // not ours
    Slot& slot = slots[index - 1];
    const std::int64_t host_now = steady_ns();
    last_buffer_ns = host_now;
    const ArvBufferStatus status = arv_buffer_get_status(buffer);
    // A frame answers a trigger by when it came, not by when this thread got to it: a trigger
    // sent while the buffer waited in the queue is not the one it answers.
    const std::int64_t arrived =
        status == ARV_BUFFER_STATUS_SUCCESS ? arrival_ns(buffer, host_now) : host_now;
    const std::optional<std::uint64_t> sequence = take_trigger(arrived);
    if (status != ARV_BUFFER_STATUS_SUCCESS) {
      // Its id and timestamp are those of the buffer's previous use: report the loss only.
      {
        std::lock_guard lock(stats_mutex);
        ++stats.failed_by_status[status_slot(status)];
        ++stats.failed;
      }
      ++failed_since_frame;
      listener->on_lost({1, loss_reason(status), 0});
      g_object_ref(buffer);  // back on the stream at once, lease kept
      arv_stream_push_buffer(stream, buffer);
      return;
    }
    if (skip_left > 0) {
      // Before any id is tracked: the ids the ring and the counts start from are the first
      // delivered frame's, as the ring's own id tracking does.
      --skip_left;
      {
        std::lock_guard lock(stats_mutex);
        ++stats.skipped_at_start;
      }
      g_object_ref(buffer);
      arv_stream_push_buffer(stream, buffer);
      return;
    }
    FrameInfo frame;
    std::uint64_t id = arv_buffer_get_frame_id(buffer);
    std::int64_t device_ns = static_cast<std::int64_t>(arv_buffer_get_timestamp(buffer));
    if (chunk_parser != nullptr && arv_buffer_has_chunks(buffer) != 0) {
      GError* err = nullptr;
      const gint64 chunk_ts =
          arv_chunk_parser_get_integer_value(chunk_parser, buffer, "ChunkTimestamp", &err);
      if (err == nullptr) device_ns = chunk_ts;
      g_clear_error(&err);
      const gint64 chunk_id =
          arv_chunk_parser_get_integer_value(chunk_parser, buffer, "ChunkFrameID", &err);
      if (err == nullptr) id = static_cast<std::uint64_t>(chunk_id);
      g_clear_error(&err);
    }
    const bool ids_continuous = last_id.has_value();
    std::uint32_t id_gap = 0;
    if (gige && id <= 0xffff) {
      const auto id16 = static_cast<std::uint16_t>(id);
      guint64 completed = 0;
      guint64 failures = 0;
      guint64 underruns = 0;
      arv_stream_get_statistics(stream, &completed, &failures, &underruns);
      if (last_id) {
        const std::uint32_t gap = frame_id_gap(*last_id, id16);
        if (gap < 65534) id_gap = gap;
        if (failed_since_frame > id_gap) {
          // More failed buffers than missing ids: the extra ones carried no frame of this gap.
          std::lock_guard lock(stats_mutex);
          stats.failed_outside_gaps += failed_since_frame - id_gap;
        }
        if (gap > 0 && gap < 65534) {
          // Ids the failed buffers do not explain, lost while Aravis had no buffer to fill.
          const std::uint64_t unexplained = gap - std::min<std::uint64_t>(gap, failed_since_frame);
          const bool starved = underruns > underruns_at_frame;
          {
            std::lock_guard lock(stats_mutex);
            stats.id_gaps += gap;
            if (starved) stats.no_buffer_frames += unexplained;
          }
          if (starved && unexplained > 0) {
            const std::uint64_t first = *last_id == 65535 ? 1 : *last_id + 1u;
            listener->on_lost(
                {static_cast<std::uint32_t>(unexplained), LossReason::no_buffer, first});
          }
        }
      } else if (failed_since_frame > 0) {
        // Before the first frame of this start: no id gap to belong to.
        std::lock_guard lock(stats_mutex);
        stats.failed_outside_gaps += failed_since_frame;
      }
      last_id = id16;
      underruns_at_frame = underruns;
      failed_since_frame = 0;
    }
    frame.frame_id = id;
    frame.trigger_sequence = sequence;
    if (config.trigger.mode == TriggerMode::hardware) {
      hw_sequence = hardware_trigger_sequence(hw_sequence, ids_continuous, id_gap,
                                              host_now - hw_host_ns, config.frame_rate_hz);
      hw_host_ns = host_now;
      frame.trigger_sequence = hw_sequence;
    }
    frame.device_timestamp_ns = device_ns;
    frame.host_timestamp_ns = arrived;
    frame.width = arv_buffer_get_image_width(buffer);
    frame.height = arv_buffer_get_image_height(buffer);
    const auto format = pixel_format_of(arv_buffer_get_image_pixel_format(buffer));
    frame.pixel_format = format.value_or(config.pixel_format);
    frame.stride = frame.width * static_cast<int>(bytes_per_pixel(frame.pixel_format));
    size_t size = 0;
    const void* data = arv_buffer_get_image_data(buffer, &size);
    frame.bytes_used = size;
    if (data != slot.memory || frame.width != config.width || frame.height != config.height ||
        !format) {
      {
        std::lock_guard lock(stats_mutex);
        ++stats.failed_by_status[status_slot(ARV_BUFFER_STATUS_SIZE_MISMATCH)];
        ++stats.failed;
      }
      listener->on_lost({1, LossReason::other, id});
      g_object_ref(buffer);
      arv_stream_push_buffer(stream, buffer);
      return;
    }
    {
      std::lock_guard lock(stats_mutex);
      ++stats.frames;
    }
    --queued;
    listener->on_frame(std::move(slot.lease), frame);  // the pixels are already in the pool
  }

  /// When the buffer's first packet came, on the steady clock: its system timestamp is that
  /// moment on the wall clock (`host_now` where it has none, or one in the future).
  static std::int64_t arrival_ns(ArvBuffer* buffer, std::int64_t host_now) {
    const auto system_ns = static_cast<std::int64_t>(arv_buffer_get_system_timestamp(buffer));
    const std::int64_t wall_now = g_get_real_time() * 1000;
    return system_ns > 0 && system_ns <= wall_now ? host_now - (wall_now - system_ns) : host_now;
  }

  /// Software trigger mode: the trigger a frame that came at `host_ns` answers. Frames answer
  /// triggers in order and come later than theirs (and sooner than the next trigger period): the
  /// newest trigger sent before the frame; older ones still waiting got no frame.
  std::optional<std::uint64_t> take_trigger(std::int64_t host_ns) {
    if (config.trigger.mode != TriggerMode::software) return std::nullopt;
    std::optional<std::uint64_t> out;
    std::uint64_t unanswered = 0;
    while (!triggers.empty() && triggers.front().host_ns <= host_ns) {
      if (out) ++unanswered;
      out = triggers.front().sequence;
      triggers.pop_front();
    }
    if (unanswered > 0) {
      std::lock_guard lock(stats_mutex);
      stats.triggers_without_frame += unanswered;
    }
    return out;
  }

  void probe_if_stalled(std::int64_t now) {
    if (!gige || config.trigger.mode != TriggerMode::free_running) return;
    const auto after = std::max<std::int64_t>(
        std::chrono::duration_cast<std::chrono::nanoseconds>(options.stall_probe_after).count(),
        static_cast<std::int64_t>(4e9 / config.frame_rate_hz));
    if (now - last_buffer_ns < after || now - last_probe_ns < after) return;
    last_probe_ns = now;
    guint32 value = 0;
    GError* err = nullptr;
    // The control channel privilege register (GigE Vision bootstrap 0x0A00): a camera that
    // does not answer is gone; one that answers without our control bits (exclusive 0x1,
    // control 0x2) has restarted and forgotten us, and will send nothing until we connect again.
    const bool answered =
        arv_device_read_register(arv_camera_get_device(camera), 0x0A00, &value, &err) != 0;
    const std::string why = take(err, "no answer");
    const double silent_s = static_cast<double>(now - last_buffer_ns) / 1e9;
    if (!answered) {
      lose(fmt::format("no frame for {:.1f} s and no answer to a register read ({})", silent_s,
                       why));
    } else if ((value & 0x3u) == 0) {
      lose(
          fmt::format("no frame for {:.1f} s and the camera no longer has us as its controller "
                      "(it restarted)",
                      silent_s));
    }
  }

  /// The connection is gone: free everything Aravis holds, report, and try again later.
  void lose(const std::string& why) {
    close_stream();
    disconnect_device();
    disconnected = true;
    next_reconnect_ns =
        steady_ns() +
        std::chrono::duration_cast<std::chrono::nanoseconds>(options.reconnect_interval).count();
    (void)state.apply(CameraAction::lose_connection);
    {
      std::lock_guard lock(stats_mutex);
      ++stats.disconnects;
    }
    listener->on_error(
        {true, fmt::format("{}: connection lost: {}; trying to reconnect every {} ms", name, why,
                           options.reconnect_interval.count())});
  }

  void reconnect() {
    next_reconnect_ns =
        steady_ns() +
        std::chrono::duration_cast<std::chrono::nanoseconds>(options.reconnect_interval).count();
    if (!connect()) return;
    auto ok = apply_config(config);
    if (ok) ok = open_stream();
    if (!ok) {
      close_stream();
      disconnect_device();
      return;
    }
    disconnected = false;
    (void)state.apply(CameraAction::reconnect);
    {
      std::lock_guard lock(stats_mutex);
      ++stats.reconnects;
    }
    listener->on_back();
  }

  // ---- The control calls, run on the driver thread ----

  Result<void> do_open() {
    if (auto ok = connect(); !ok) return ok;
    auto next = state.apply(CameraAction::open);
    if (!next) {
      disconnect_device();
      return tl::unexpected(next.error());
    }
    return {};
  }

  Result<void> do_configure(const CameraConfig& c) {
    if (auto ok = state.check(CameraAction::configure); !ok) return tl::unexpected(ok.error());
    if (auto ok = check_config(c, info.capabilities); !ok) {
      return fail(name + ": " + ok.error().where, ok.error().reason);
    }
    if (camera == nullptr) {  // stopped while disconnected: open it again first
      if (auto ok = connect(); !ok) return ok;
    }
    if (auto ok = apply_config(c); !ok) return ok;
    config = c;
    has_config = true;
    auto next = state.apply(CameraAction::configure);
    if (!next) return tl::unexpected(next.error());
    return {};
  }

  Result<void> do_start(BufferSource& source, CameraListener& l) {
    if (auto ok = state.check(CameraAction::start); !ok) return tl::unexpected(ok.error());
    if (camera == nullptr) {
      if (auto ok = connect(); !ok) return ok;
      if (auto ok = apply_config(config); !ok) return ok;
    }
    if (source.buffer_bytes() < payload) {
      return fail(name, fmt::format("cannot start: its buffers hold {} bytes, the camera's "
                                    "payload of a {}x{} {} frame is {}",
                                    source.buffer_bytes(), config.width, config.height,
                                    to_string(config.pixel_format), payload));
    }
    buffers = &source;
    listener = &l;
    hw_sequence.reset();  // a new take counts its pulses from 0
    target = stream_buffer_count(config.frame_rate_hz, options.stream_buffer_seconds);
    {
      std::lock_guard lock(stats_mutex);
      stats.stream_buffers = target;
    }
    if (auto ok = open_stream(); !ok) return ok;
    streaming = true;
    auto next = state.apply(CameraAction::start);
    if (!next) {
      stop_streaming();
      return tl::unexpected(next.error());
    }
    return {};
  }

  void stop_streaming() {
    if (camera != nullptr && stream != nullptr) {
      GError* err = nullptr;
      arv_camera_stop_acquisition(camera, &err);
      g_clear_error(&err);
    }
    close_stream();
    if (failed_since_frame > 0) {
      // Failed after the last frame (the one in flight when acquisition stopped): no gap follows.
      std::lock_guard lock(stats_mutex);
      stats.failed_outside_gaps += failed_since_frame;
      failed_since_frame = 0;
    }
    streaming = false;
    disconnected = false;
    triggers.clear();
  }

  Result<void> do_trigger(std::uint64_t sequence) {
    if (auto ok = state.check(CameraAction::trigger); !ok) return tl::unexpected(ok.error());
    if (config.trigger.mode != TriggerMode::software) {
      return fail(name, fmt::format("cannot trigger: the camera is in {} trigger mode; configure "
                                    "trigger.mode software first",
                                    to_string(config.trigger.mode)));
    }
    GError* err = nullptr;
    const std::int64_t sent = steady_ns();
    arv_camera_software_trigger(camera, &err);
    if (err != nullptr) return fail(name + ": feature 'TriggerSoftware'", take(err));
    triggers.push_back({sequence, sent});
    while (triggers.size() > 256) triggers.pop_front();  // a camera that answers none
    std::lock_guard lock(stats_mutex);
    ++stats.triggers;
    return {};
  }

  Result<void> do_stop() {
    if (auto ok = state.check(CameraAction::stop); !ok) return tl::unexpected(ok.error());
    stop_streaming();
    auto next = state.apply(CameraAction::stop);
    if (!next) return tl::unexpected(next.error());
    return {};
  }

  Result<void> do_close() {
    const CameraState s = state.state();
    if (s == CameraState::streaming || s == CameraState::disconnected) {
      if (auto ok = do_stop(); !ok) return ok;
    }
    auto next = state.apply(CameraAction::close);
    if (!next) return tl::unexpected(next.error());
    disconnect_device();
    has_config = false;
    return {};
  }
};

AravisCamera::AravisCamera(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

AravisCamera::~AravisCamera() {
  if (impl_->state.state() != CameraState::closed) (void)close();
  impl_->end_thread();
}

const CameraInfo& AravisCamera::info() const {
  return impl_->info;
}

CameraState AravisCamera::state() const {
  return impl_->state.state();
}

Result<void> AravisCamera::open() {
  if (auto ok = impl_->state.check(CameraAction::open); !ok) return tl::unexpected(ok.error());
  if (!impl_->thread.joinable()) impl_->start_thread();
  auto ok = impl_->call([this] { return impl_->do_open(); });
  if (!ok) impl_->end_thread();
  return ok;
}

Result<void> AravisCamera::configure(const CameraConfig& config) {
  if (!impl_->thread.joinable()) return impl_->do_configure(config);  // closed: refused
  return impl_->call([&] { return impl_->do_configure(config); });
}

Result<void> AravisCamera::start(BufferSource& buffers, CameraListener& listener) {
  if (!impl_->thread.joinable()) return impl_->state.check(CameraAction::start).map([](auto) {});
  return impl_->call([&] { return impl_->do_start(buffers, listener); });
}

Result<void> AravisCamera::trigger(std::uint64_t sequence) {
  if (auto ok = impl_->state.check(CameraAction::trigger); !ok) return tl::unexpected(ok.error());
  return impl_->call([&] { return impl_->do_trigger(sequence); });
}

Result<void> AravisCamera::stop() {
  if (auto ok = impl_->state.check(CameraAction::stop); !ok) return tl::unexpected(ok.error());
  return impl_->call([this] { return impl_->do_stop(); });
}

Result<void> AravisCamera::close() {
  if (auto ok = impl_->state.check(CameraAction::close); !ok) return tl::unexpected(ok.error());
  auto ok = impl_->call([this] { return impl_->do_close(); });
  if (ok) impl_->end_thread();
  return ok;
}

Result<void> AravisCamera::set_feature(const Feature& feature) {
  if (!impl_->thread.joinable()) return fail(impl_->name, "cannot set a feature: camera is closed");
  return impl_->call([&]() -> Result<void> {
    if (impl_->camera == nullptr) return fail(impl_->name, "not connected");
    return Features(impl_->camera, impl_->name).set(feature.name, feature.value);
  });
}

Result<std::string> AravisCamera::feature(const std::string& name) {
  if (!impl_->thread.joinable())
    return fail(impl_->name, "cannot read a feature: camera is closed");
  return impl_->call([&]() -> Result<std::string> {
    if (impl_->camera == nullptr) return fail(impl_->name, "not connected");
    return Features(impl_->camera, impl_->name).get(name);
  });
}

Result<void> AravisCamera::arm_action_trigger(std::uint32_t device_key, std::uint32_t group_key,
                                              std::uint32_t group_mask) {
  if (!impl_->thread.joinable()) return fail(impl_->name, "cannot arm: camera is closed");
  return impl_->call([&]() -> Result<void> {
    if (impl_->camera == nullptr) return fail(impl_->name, "not connected");
    const Features f(impl_->camera, impl_->name);
    // SFNC's action control: the keys first, then the trigger that listens to Action1.
    for (const Feature& step :
         std::initializer_list<Feature>{{"ActionDeviceKey", std::to_string(device_key)},
                                        {"ActionSelector", "1"},
                                        {"ActionGroupKey", std::to_string(group_key)},
                                        {"ActionGroupMask", std::to_string(group_mask)},
                                        {"TriggerSelector", "FrameStart"},
                                        {"TriggerMode", "On"},
                                        {"TriggerSource", "Action1"}}) {
      if (auto ok = f.set(step.name, step.value); !ok) return ok;
    }
    return {};
  });
}

Result<std::string> AravisCamera::ptp_status() {
  if (!impl_->thread.joinable()) return fail(impl_->name, "camera is closed");
  return impl_->call([&]() -> Result<std::string> {
    if (impl_->camera == nullptr) return fail(impl_->name, "not connected");
    const Features f(impl_->camera, impl_->name);
    for (const char* status : {"PtpStatus", "GevIEEE1588Status"}) {
      if (f.has(status)) return f.get(status);
    }
    return std::string("not available");
  });
}

bool AravisCamera::chunks_active() const {
  return impl_->chunks.load();
}

AravisCameraStats AravisCamera::stats() const {
  std::lock_guard lock(impl_->stats_mutex);
  return impl_->stats;
}

const DeviceEntry& AravisCamera::device() const {
  return impl_->device;
}

// ---- The driver -------------------------------------------------------------------------------

AravisDriver::~AravisDriver() = default;

Result<std::unique_ptr<AravisDriver>> AravisDriver::create(AravisOptions options) {
  if (!(options.stream_buffer_seconds > 0)) {
    return fail("aravis", "stream_buffer_seconds must be positive");
  }
  return std::unique_ptr<AravisDriver>(new AravisDriver(std::move(options)));
}

namespace {

Result<CameraInfo> info_of(const DeviceEntry& device, bool ptp) {
  auto opened = open_arv_camera(device);
  if (!opened) return tl::unexpected(opened.error());
  ArvCamera* camera = *opened;
  CameraInfo info;
  info.driver = "aravis";
  info.device = device.id;
  info.vendor = device.vendor;
  info.model = device.model;
  info.serial = device.serial;
  // One clock for the whole rig: PTP, or the host's wall clock, which is what Aravis' fake
  // camera stamps its frames with (each fake's own offset estimate would differ by its latency).
  const bool fake = device.vendor == "Aravis" && device.model.starts_with("Fake");
  info.capabilities = read_capabilities(camera, arv_camera_is_gv_device(camera) != 0, ptp || fake);
  g_object_unref(camera);
  return info;
}

}  // namespace

Result<std::vector<DeviceEntry>> AravisDriver::refresh() {
  auto devices = list_devices();
  if (!devices) return tl::unexpected(devices.error());
  known_ = *devices;
  return devices;
}

Result<DeviceEntry> AravisDriver::lookup(std::string_view device) {
  if (!device.empty()) {
    for (const DeviceEntry& d : known_) {
      if (d.id == device || d.serial == device || d.address == device || d.physical_id == device) {
        return d;
      }
    }
  }
  auto devices = refresh();
  if (!devices) return tl::unexpected(devices.error());
  return find_device(*devices, device);
}

Result<std::vector<CameraInfo>> AravisDriver::discover() {
  auto devices = refresh();
  if (!devices) return tl::unexpected(devices.error());
  std::vector<CameraInfo> out;
  for (const DeviceEntry& d : *devices) {
    auto info = info_of(d, options_.ptp);
    if (info) out.push_back(std::move(*info));  // e.g. another program controls it
  }
  return out;
}

Result<CameraInfo> AravisDriver::find(std::string_view device) {
  auto found = lookup(device);
  if (!found) return tl::unexpected(found.error());
  return info_of(*found, options_.ptp);
}

Result<std::unique_ptr<Camera>> AravisDriver::create(const CameraInfo& info) {
  auto camera = create_camera(info);
  if (!camera) return tl::unexpected(camera.error());
  return std::unique_ptr<Camera>(std::move(*camera));
}

Result<std::unique_ptr<AravisCamera>> AravisDriver::create_camera(
    const CameraInfo& info, std::vector<Feature> extra_features) {
  if (info.driver != "aravis") {
    return fail(fmt::format("{}:{}", info.driver, info.device), "not an Aravis camera");
  }
  auto found = lookup(info.device);
  if (!found) return tl::unexpected(found.error());
  CameraInfo full = info;
  if (full.capabilities == CameraCapabilities{}) {
    auto read = info_of(*found, options_.ptp);
    if (!read) return tl::unexpected(read.error());
    full = std::move(*read);
  }
  AravisOptions options = options_;
  for (Feature& f : extra_features) options.features.push_back(std::move(f));
  auto impl =
      std::make_unique<AravisCamera::Impl>(std::move(options), std::move(*found), std::move(full));
  return std::unique_ptr<AravisCamera>(new AravisCamera(std::move(impl)));
}

}  // namespace omnicap::drivers::aravis
