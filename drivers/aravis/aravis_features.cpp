// GenICam feature access (aravis_features.h): features by name, a camera's capabilities, the
// report of describe_features (aravis_driver.h), and a configuration applied through features.

#include "aravis_features.h"

#include <algorithm>
#include <utility>

#include <fmt/format.h>

#include "aravis_discovery.h"

namespace omnicap::drivers::aravis {

// ---- Features -----------------------------------------------------------------------------------

Features::Features(ArvCamera* camera, std::string camera_name)
    : camera_(camera), device_(arv_camera_get_device(camera)), name_(std::move(camera_name)) {}

bool Features::has(const char* feature) const {
  GErrorSlot error;
  return arv_camera_is_feature_available(camera_, feature, error.out()) != 0;
}

tl::unexpected<Error> Features::error(std::string_view feature, std::string reason) const {
  return fail(fmt::format("{}: feature '{}'", name_, feature), std::move(reason));
}

Result<void> Features::set(const std::string& feature, const std::string& value) const {
  ArvGcNode* node = arv_device_get_feature(device_, feature.c_str());
  if (node == nullptr) return error(feature, "the camera has no such feature");
  if (!ARV_IS_GC_FEATURE_NODE(node)) return error(feature, "not a feature node");
  GErrorSlot err;
  if (ARV_IS_GC_COMMAND(node)) {
    if (!value.empty()) return error(feature, "a command takes no value, got '" + value + "'");
    arv_gc_command_execute(ARV_GC_COMMAND(node), err.out());
    if (err.failed()) return error(feature, "cannot execute: " + err.take());
    return {};
  }
  if (ARV_IS_GC_ENUMERATION(node)) {
    // Name the entries in the message: the commonest mistake is a value the camera lacks.
    if (!has_entry(feature, value)) {
      return error(feature,
                   fmt::format("'{}' is not one of its values ({})", value, entries(feature)));
    }
  }
  arv_gc_feature_node_set_value_from_string(ARV_GC_FEATURE_NODE(node), value.c_str(), err.out());
  if (err.failed()) return error(feature, fmt::format("cannot set '{}': {}", value, err.take()));
  return {};
}

Result<std::string> Features::get(const std::string& feature) const {
  ArvGcNode* node = arv_device_get_feature(device_, feature.c_str());
  if (node == nullptr) return error(feature, "the camera has no such feature");
  if (!ARV_IS_GC_FEATURE_NODE(node) || ARV_IS_GC_COMMAND(node)) {
    return error(feature, "has no value to read");
  }
  GErrorSlot err;
  const char* value = arv_gc_feature_node_get_value_as_string(ARV_GC_FEATURE_NODE(node), err.out());
  if (err.failed()) return error(feature, "cannot read: " + err.take());
  return text_or_empty(value);
}

Result<void> Features::set_int(const char* feature, std::int64_t value) const {
  GErrorSlot err;
  arv_camera_set_integer(camera_, feature, value, err.out());
  if (err.failed()) return error(feature, fmt::format("cannot set {}: {}", value, err.take()));
  return {};
}

Result<void> Features::set_enum(const char* feature, const std::string& value) const {
  if (!has_entry(feature, value)) {
    return error(feature,
                 fmt::format("'{}' is not one of its values ({})", value, entries(feature)));
  }
  GErrorSlot err;
  arv_camera_set_string(camera_, feature, value.c_str(), err.out());
  if (err.failed()) return error(feature, fmt::format("cannot set '{}': {}", value, err.take()));
  return {};
}

bool Features::has_entry(std::string_view feature, const std::string& value) const {
  for (const std::string& e : entry_list(feature)) {
    if (e == value) return true;
  }
  return false;
}

std::vector<std::string> Features::entry_list(std::string_view feature) const {
  std::vector<std::string> out;
  guint n = 0;
  GErrorSlot err;
  const DupStrings values(arv_camera_dup_available_enumerations_as_strings(
      camera_, std::string(feature).c_str(), &n, err.out()));
  for (guint i = 0; values != nullptr && i < n; ++i) out.emplace_back(values[i]);
  return out;
}

std::string Features::entries(std::string_view feature) const {
  std::string out;
  for (const std::string& e : entry_list(feature)) out += (out.empty() ? "" : ", ") + e;
  return out.empty() ? std::string("none") : out;
}

// ---- Capabilities and the features report --------------------------------------------------

CameraCapabilities read_capabilities(ArvCamera* camera, bool gige, bool shared_clock) {
  CameraCapabilities caps;
  GErrorSlot err;
  gint lo = 0;
  gint hi = 0;
  arv_camera_get_width_bounds(camera, &lo, &hi, err.out());
  caps.max_width = hi;
  arv_camera_get_height_bounds(camera, &lo, &hi, err.out());
  caps.max_height = hi;
  guint n = 0;
  const DupStrings formats(
      arv_camera_dup_available_pixel_formats_as_strings(camera, &n, err.out()));
  for (guint i = 0; formats != nullptr && i < n; ++i) {
    if (auto f = pixel_format_of(formats[i])) caps.pixel_formats.push_back(*f);
  }
  double dlo = 0;
  double dhi = 0;
  if (arv_camera_is_frame_rate_available(camera, err.out()) != 0) {
    arv_camera_get_frame_rate_bounds(camera, &dlo, &dhi, err.out());
    caps.max_frame_rate_hz = dhi;
  }
  if (arv_camera_is_exposure_time_available(camera, err.out()) != 0) {
    arv_camera_get_exposure_time_bounds(camera, &dlo, &dhi, err.out());
    caps.min_exposure_us = dlo;
    caps.max_exposure_us = dhi;
  }
  if (arv_camera_is_gain_available(camera, err.out()) != 0) {
    arv_camera_get_gain_bounds(camera, &dlo, &dhi, err.out());
    caps.min_gain_db = dlo;
    caps.max_gain_db = dhi;
  }
  caps.software_trigger = arv_camera_is_software_trigger_supported(camera, err.out()) != 0;
  const DupStrings sources(arv_camera_dup_available_trigger_sources(camera, &n, err.out()));
  for (guint i = 0; sources != nullptr && i < n; ++i) {
    const std::string_view s = sources[i];
    if (s.starts_with("Line")) ++caps.trigger_lines;  // Line0..LineN-1 (SFNC)
  }
  // SFNC's action control: the keys, and a FrameStart trigger that listens to Action1.
  caps.action_trigger = gige &&
                        arv_camera_is_feature_available(camera, "ActionDeviceKey", nullptr) &&
                        arv_camera_is_feature_available(camera, "ActionGroupKey", nullptr);
  bool action1 = false;
  for (guint i = 0; sources != nullptr && i < n; ++i)
    action1 = action1 || std::string_view(sources[i]) == "Action1";
  caps.action_trigger = caps.action_trigger && action1;
  caps.frame_id_cycle = gige ? 65535 : 0;  // GVSP 16-bit block ids; U3V ids are 64-bit
  caps.shared_clock = shared_clock;
  return caps;
}

namespace {

/// The features describe_features reports, in its order.
constexpr const char* kReportedFeatures[] = {"DeviceVendorName",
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

std::string access_text(ArvGcAccessMode mode) {
  switch (mode) {
    case ARV_GC_ACCESS_MODE_RO:
      return "RO";
    case ARV_GC_ACCESS_MODE_WO:
      return "WO";
    case ARV_GC_ACCESS_MODE_RW:
      return "RW";
    default:
      return "?";
  }
}

/// One feature of an open camera: availability, type, access, value and range.
FeatureReport report_feature(ArvCamera* camera, const Features& features, const char* name) {
  FeatureReport r;
  r.name = name;
  ArvGcNode* node = arv_device_get_feature(arv_camera_get_device(camera), name);
  GErrorSlot err;
  r.available = node != nullptr && arv_camera_is_feature_available(camera, name, err.out()) != 0;
  if (!r.available || !ARV_IS_GC_FEATURE_NODE(node)) return r;
  r.type = text_or_empty(arv_dom_node_get_node_name(ARV_DOM_NODE(node)));
  r.access = access_text(arv_gc_feature_node_get_actual_access_mode(ARV_GC_FEATURE_NODE(node)));
  if (!ARV_IS_GC_COMMAND(node) && r.access != "WO") {
    const char* v = arv_gc_feature_node_get_value_as_string(ARV_GC_FEATURE_NODE(node), err.out());
    r.value = err.failed() ? "(unreadable: " + err.take() + ")" : text_or_empty(v);
  }
  if (ARV_IS_GC_ENUMERATION(node)) {
    r.range = features.entries(name);
  } else if (ARV_IS_GC_INTEGER(node)) {
    gint64 lo = 0;
    gint64 hi = 0;
    arv_camera_get_integer_bounds(camera, name, &lo, &hi, err.out());
    if (!err.failed()) r.range = fmt::format("[{}, {}]", lo, hi);
  } else if (ARV_IS_GC_FLOAT(node)) {
    double lo = 0;
    double hi = 0;
    arv_camera_get_float_bounds(camera, name, &lo, &hi, err.out());
    if (!err.failed()) r.range = fmt::format("[{}, {}]", lo, hi);
  }
  return r;
}

}  // namespace

Result<std::vector<FeatureReport>> describe_features(const DeviceEntry& device) {
  auto opened = open_arv_camera(device);
  if (!opened) return tl::unexpected(opened.error());
  ArvCamera* camera = opened->get();
  const Features features(camera, "aravis:" + device.id);
  std::vector<FeatureReport> out;
  for (const char* name : kReportedFeatures) out.push_back(report_feature(camera, features, name));
  return out;
}

// ---- A configuration applied ------------------------------------------------------------------

namespace {

/// Every trigger off and continuous acquisition: some cameras refuse size changes while a
/// trigger is armed.
Result<void> set_free_running(const Features& f) {
  if (f.has("TriggerSelector") && f.has("TriggerMode")) {
    for (const std::string& selector : f.entry_list("TriggerSelector")) {
      if (auto ok = f.set_enum("TriggerSelector", selector); !ok) return ok;
      if (auto ok = f.set_enum("TriggerMode", "Off"); !ok) return ok;
    }
  }
  if (f.has("AcquisitionMode")) {
    if (auto ok = f.set_enum("AcquisitionMode", "Continuous"); !ok) return ok;
  }
  return {};
}

/// Width and height; a region below the sensor's size is its centre (as the sim does), on the
/// offsets' increments.
Result<void> set_region(ArvCamera* camera, const Features& f, const CameraConfig& c,
                        const CameraCapabilities& capabilities) {
  const bool offsets = f.has("OffsetX") && f.has("OffsetY");
  if (offsets) {
    if (auto ok = f.set_int("OffsetX", 0); !ok) return ok;
    if (auto ok = f.set_int("OffsetY", 0); !ok) return ok;
  }
  if (auto ok = f.set_int("Width", c.width); !ok) return ok;
  if (auto ok = f.set_int("Height", c.height); !ok) return ok;
  if (!offsets) return {};
  GErrorSlot err;
  gint lo = 0;
  gint hi = 0;
  arv_camera_get_x_offset_bounds(camera, &lo, &hi, err.out());
  const gint xinc = std::max(1, arv_camera_get_x_offset_increment(camera, err.out()));
  const gint x = std::clamp((capabilities.max_width - c.width) / 2 / xinc * xinc, lo, hi);
  arv_camera_get_y_offset_bounds(camera, &lo, &hi, err.out());
  const gint yinc = std::max(1, arv_camera_get_y_offset_increment(camera, err.out()));
  const gint y = std::clamp((capabilities.max_height - c.height) / 2 / yinc * yinc, lo, hi);
  if (auto ok = f.set_int("OffsetX", x); !ok) return ok;
  return f.set_int("OffsetY", y);
}

Result<void> set_rate_exposure_gain(ArvCamera* camera, const Features& f, const CameraConfig& c) {
  GErrorSlot err;
  if (arv_camera_is_frame_rate_available(camera, err.out()) != 0) {
    // Aravis' setter knows the vendors' frame-rate features; it also clears the triggers.
    arv_camera_set_frame_rate(camera, c.frame_rate_hz, err.out());
    if (err.failed()) {
      return f.error("AcquisitionFrameRate",
                     fmt::format("cannot set {} fps: {}", c.frame_rate_hz, err.take()));
    }
  }
  if (arv_camera_is_exposure_time_available(camera, err.out()) != 0) {
    arv_camera_set_exposure_time(camera, c.exposure_us, err.out());
    if (err.failed()) {
      return f.error("ExposureTime",
                     fmt::format("cannot set {} us: {}", c.exposure_us, err.take()));
    }
  }
  if (arv_camera_is_gain_available(camera, err.out()) != 0) {
    arv_camera_set_gain(camera, c.gain_db, err.out());
    if (err.failed())
      return f.error("Gain", fmt::format("cannot set {}: {}", c.gain_db, err.take()));
  }
  return {};
}

/// FrameStart triggered by software, a line or action 1 (free-running leaves the triggers off).
Result<void> set_trigger(const Features& f, const CameraConfig& c) {
  if (c.trigger.mode == TriggerMode::free_running) return {};
  const std::string source = c.trigger.mode == TriggerMode::software ? std::string("Software")
                             : c.trigger.mode == TriggerMode::action
                                 ? std::string("Action1")
                                 : fmt::format("Line{}", c.trigger.line);
  if (auto ok = f.set_enum("TriggerSelector", "FrameStart"); !ok) return ok;
  if (auto ok = f.set_enum("TriggerMode", "On"); !ok) return ok;
  if (auto ok = f.set_enum("TriggerSource", source); !ok) return ok;
  if (c.trigger.mode == TriggerMode::hardware && f.has("TriggerActivation")) {
    const std::string edge = c.trigger.edge == TriggerEdge::rising ? "RisingEdge" : "FallingEdge";
    if (auto ok = f.set_enum("TriggerActivation", edge); !ok) return ok;
  }
  return {};
}

/// The standard part: camera.h's CameraConfig.
Result<void> set_standard(ArvCamera* camera, const Features& f, const CameraConfig& c,
                          const CameraCapabilities& capabilities) {
  if (auto ok = set_free_running(f); !ok) return ok;
  if (auto ok = set_region(camera, f, c, capabilities); !ok) return ok;
  if (auto ok = f.set_enum("PixelFormat", std::string(to_string(c.pixel_format))); !ok) {
    return ok;
  }
  if (auto ok = set_rate_exposure_gain(camera, f, c); !ok) return ok;
  return set_trigger(f, c);
}

}  // namespace

Result<void> set_action_keys(const Features& f, const ActionKeys& keys) {
  // SFNC's action control: the device key, then action 1's group key and mask.
  if (auto ok = f.set("ActionDeviceKey", std::to_string(keys.device_key)); !ok) return ok;
  if (f.has("ActionSelector")) {
    if (auto ok = f.set("ActionSelector", "1"); !ok) return ok;
  }
  if (auto ok = f.set("ActionGroupKey", std::to_string(keys.group_key)); !ok) return ok;
  return f.set("ActionGroupMask", std::to_string(keys.group_mask));
}

namespace {

Result<void> enable_ptp(const Features& f) {
  const char* enable = f.has("PtpEnable") ? "PtpEnable" : "GevIEEE1588";
  if (!f.has(enable)) {
    return f.error("PtpEnable",
                   "PTP was asked for but is not available on this camera "
                   "(neither PtpEnable nor GevIEEE1588)");
  }
  return f.set(enable, "true");
}

Result<void> enable_chunks(ArvCamera* camera, const Features& f,
                           GObjectPtr<ArvChunkParser>& chunk_parser) {
  GErrorSlot err;
  const bool available = arv_camera_are_chunks_available(camera, err.out()) != 0;
  if (!available) {
    return f.error("ChunkModeActive",
                   "chunk timestamps and frame ids were asked for but are not available on "
                   "this camera");
  }
  arv_camera_set_chunks(camera, "Timestamp,FrameID", err.out());
  if (err.failed()) return f.error("ChunkSelector", "cannot enable chunks: " + err.take());
  if (chunk_parser == nullptr) chunk_parser.reset(arv_camera_create_chunk_parser(camera));
  return {};
}

}  // namespace

Result<std::size_t> apply_camera_config(ArvCamera* camera, const std::string& name,
                                        const CameraConfig& c,
                                        const CameraCapabilities& capabilities,
                                        const AravisOptions& options,
                                        GObjectPtr<ArvChunkParser>& chunk_parser,
                                        std::atomic<bool>& chunks) {
  const Features f(camera, name);
  if (auto ok = set_standard(camera, f, c, capabilities); !ok) return tl::unexpected(ok.error());
  // The keys before the user's features, which may set a camera's own (a rig file's
  // ActionGroupKey for one camera).
  if (c.trigger.mode == TriggerMode::action) {
    if (auto ok = set_action_keys(f, options.action); !ok) return tl::unexpected(ok.error());
  }
  for (const Feature& feature : options.features) {
    if (auto ok = f.set(feature.name, feature.value); !ok) return tl::unexpected(ok.error());
  }
  if (options.ptp) {
    if (auto ok = enable_ptp(f); !ok) return tl::unexpected(ok.error());
  }
  chunks.store(false);
  if (options.chunks) {
    if (auto ok = enable_chunks(camera, f, chunk_parser); !ok) return tl::unexpected(ok.error());
    chunks.store(true);
  }
  GErrorSlot err;
  const std::size_t payload = arv_camera_get_payload(camera, err.out());
  if (err.failed()) return f.error("PayloadSize", "cannot read: " + err.take());
  return payload;
}

}  // namespace omnicap::drivers::aravis
