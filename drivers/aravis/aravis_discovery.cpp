// Discovery (aravis_driver.h, aravis_discovery.h): the devices Aravis lists, finding one by id,
// serial or address, opening it, and the AravisDriver that discovers, finds and creates cameras.

#include "aravis_discovery.h"

#include <algorithm>
#include <utility>

#include <fmt/format.h>

#include "aravis_camera_impl.h"
#include "aravis_features.h"

namespace omnicap::drivers::aravis {

Result<GObjectPtr<ArvCamera>> open_arv_camera(const DeviceEntry& device) {
  std::lock_guard lock(library_mutex());
  GErrorSlot error;
  GObjectPtr<ArvCamera> camera;
  if (device.interface == "GigEVision" && !device.address.empty()) {
    camera.reset(arv_camera_new(device.address.c_str(), error.out()));
  }
  if (camera == nullptr) camera.reset(arv_camera_new(device.id.c_str(), error.out()));
  if (camera == nullptr) {
    return fail("aravis:" + device.id, "cannot open the camera: " + error.take());
  }
  // Refuse out-of-range and read-only writes instead of letting the camera clamp or ignore them.
  arv_camera_set_range_check_policy(camera.get(), ARV_RANGE_CHECK_POLICY_ENABLE);
  arv_camera_set_access_check_policy(camera.get(), ARV_ACCESS_CHECK_POLICY_ENABLE);
  return camera;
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

// ---- The driver -------------------------------------------------------------------------------

namespace {

Result<CameraInfo> info_of(const DeviceEntry& device, const AravisOptions& options) {
  auto opened = open_arv_camera(device);
  if (!opened) return tl::unexpected(opened.error());
  ArvCamera* camera = opened->get();
  CameraInfo info;
  info.driver = "aravis";
  info.device = device.id;
  info.vendor = device.vendor;
  info.model = device.model;
  info.serial = device.serial;
  // One clock by construction only where the user says so; PTP cameras join it once locked
  // (AravisCamera::clock_state).
  info.capabilities = read_capabilities(camera, arv_camera_is_gv_device(camera) != 0,
                                        options.shared_clock && !options.ptp);
  return info;
}

}  // namespace

AravisDriver::~AravisDriver() = default;

Result<std::unique_ptr<AravisDriver>> AravisDriver::create(AravisOptions options) {
  if (!(options.stream_buffer_seconds > 0)) {
    return fail("aravis", "stream_buffer_seconds must be positive");
  }
  return std::unique_ptr<AravisDriver>(new AravisDriver(std::move(options)));
}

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
    auto info = info_of(d, options_);
    if (info) out.push_back(std::move(*info));  // e.g. another program controls it
  }
  return out;
}

Result<CameraInfo> AravisDriver::find(std::string_view device) {
  auto found = lookup(device);
  if (!found) return tl::unexpected(found.error());
  return info_of(*found, options_);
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
    auto read = info_of(*found, options_);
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
