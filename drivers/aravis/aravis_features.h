#pragma once
// Internal to the Aravis driver: GenICam feature access by name, with errors that name the
// camera and the feature, and what a camera's features say it can do (aravis_features.cpp).
//
// Threading: the thread that owns the ArvCamera (a camera's driver thread, or discovery's caller
// while it holds the camera it opened).

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "aravis_support.h"
#include "omnicap/core/error.h"
#include "omnicap/drivers/aravis/aravis_driver.h"
#include "omnicap/drivers/camera.h"

namespace omnicap::drivers::aravis {

/// Feature access with messages that name the camera and the feature. Borrows the camera.
class Features {
 public:
  Features(ArvCamera* camera, std::string camera_name);

  [[nodiscard]] bool has(const char* feature) const;
  [[nodiscard]] tl::unexpected<Error> error(std::string_view feature, std::string reason) const;

  /// Sets `feature` from text, whatever its type: the GenICam node converts it. A command with
  /// an empty value is executed.
  [[nodiscard]] Result<void> set(const std::string& feature, const std::string& value) const;
  [[nodiscard]] Result<std::string> get(const std::string& feature) const;
  [[nodiscard]] Result<void> set_int(const char* feature, std::int64_t value) const;
  /// Sets an enumeration, refusing (with the entries named) a value it does not have.
  [[nodiscard]] Result<void> set_enum(const char* feature, const std::string& value) const;

  [[nodiscard]] bool has_entry(std::string_view feature, const std::string& value) const;
  [[nodiscard]] std::vector<std::string> entry_list(std::string_view feature) const;
  /// The enumeration's entries, comma-separated ("none" when it has none).
  [[nodiscard]] std::string entries(std::string_view feature) const;

  [[nodiscard]] const std::string& camera_name() const { return name_; }

 private:
  ArvCamera* camera_;
  ArvDevice* device_;
  std::string name_;
};

/// What discovery reports of an open camera.
[[nodiscard]] CameraCapabilities read_capabilities(ArvCamera* camera, bool gige, bool shared_clock);

/// Sets the action keys (ActionDeviceKey; ActionSelector 1: ActionGroupKey, ActionGroupMask).
[[nodiscard]] Result<void> set_action_keys(const Features& f, const ActionKeys& keys);

/// Applies `c` to an open camera (free-running first, then the region centred on the sensor,
/// pixel format, frame rate, exposure, gain and trigger, with the action keys in action mode),
/// then `options`' features, PTP and
/// chunks. With chunks asked for, `chunk_parser` is made once and kept (it is the camera's);
/// `chunks` says whether they are on. The camera's PayloadSize (the bytes of one frame's buffer)
/// afterwards; an error names the camera and the feature.
[[nodiscard]] Result<std::size_t> apply_camera_config(ArvCamera* camera, const std::string& name,
                                                      const CameraConfig& c,
                                                      const CameraCapabilities& capabilities,
                                                      const AravisOptions& options,
                                                      GObjectPtr<ArvChunkParser>& chunk_parser,
                                                      std::atomic<bool>& chunks);

}  // namespace omnicap::drivers::aravis
