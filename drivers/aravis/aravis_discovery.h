#pragma once
// Internal to the Aravis driver: opening a device Aravis lists (aravis_discovery.cpp, which
// also holds the device list, find_device and the AravisDriver).
//
// Threading: any thread (takes the library lock); the camera returned belongs to the caller's
// thread until it hands it over.

#include "aravis_support.h"
#include "omnicap/core/error.h"
#include "omnicap/drivers/aravis/aravis_driver.h"

namespace omnicap::drivers::aravis {

/// Opens `device`: by address first for GigE (a unicast discovery, which also finds a camera
/// that came back since the last device list), then by id. Range and access checks are on: an
/// out-of-range or read-only write is refused, not clamped or ignored. Takes the library lock.
[[nodiscard]] Result<GObjectPtr<ArvCamera>> open_arv_camera(const DeviceEntry& device);

}  // namespace omnicap::drivers::aravis
