// The Rig value type, drivers, the built-in default rig, and helpers shared by the rig sources.

#include "omnicap/config/rig.h"

#include <algorithm>
#include <limits>
#include <stdexcept>
#include <string>

#include <fmt/format.h>

#include "omnicap/core/coverage.h"
#include "omnicap/core/ring_camera.h"
#include "rig_internal.h"

namespace omnicap::config {

std::string_view to_string(Driver driver) {
  switch (driver) {
    case Driver::sim:
      return "sim";
    case Driver::aravis:
      return "aravis";
    case Driver::v4l2:
      return "v4l2";
  }
  return "?";
}

Result<Driver> parse_driver(std::string_view name) {
  for (const Driver d : kAllDrivers) {
    if (to_string(d) == name) return d;
  }
  std::string valid;
  for (const Driver d : kAllDrivers) {
    if (!valid.empty()) valid += ", ";
    valid += to_string(d);
  }
  return fail("", fmt::format("unknown driver '{}'; expected one of {}", name, valid));
}

CamFromWorld Rig::cam_from_world(std::size_t i) const {
  const CameraSpec& camera = cameras.at(i);
  if (camera.pose) return *camera.pose;
  return ideal_cam_from_world(deg_to_rad(camera.alpha_deg), radius_m);
}

std::optional<std::size_t> Rig::camera_index(std::string_view id) const {
  for (std::size_t i = 0; i < cameras.size(); ++i) {
    if (cameras[i].id == id) return i;
  }
  return std::nullopt;
}

Result<Rig> default_rig() {
  static constexpr const char* kText =
#include "default_rig_text.inc"
      ;
  static const Result<Rig> rig = parse_rig(kText, OMNICAP_DEFAULT_RIG_PATH);
  return rig;
}

double widest_ring_gap_rad(const Rig& rig) {
  const auto& cams = rig.cameras;
  if (cams.size() < 2) return kTwoPi;
  // Ring order is enforced by the loader: alpha strictly increasing in [0, 360).
  double widest = deg_to_rad(cams.front().alpha_deg + 360.0 - cams.back().alpha_deg);
  for (std::size_t i = 1; i < cams.size(); ++i) {
    widest = std::max(widest, deg_to_rad(cams[i].alpha_deg - cams[i - 1].alpha_deg));
  }
  return widest;
}

double narrowest_hfov_rad(const Rig& rig) {
  double narrowest = std::numeric_limits<double>::infinity();
  for (const auto& cam : rig.cameras)
    narrowest = std::min(narrowest, horizontal_fov(cam.intrinsics, cam.distortion));
  return narrowest;
}

Result<void> validate_rig(const Rig& rig, std::string_view source_name) {
  return detail::check_rig(rig, detail::Locations{}, source_name);
}

namespace detail {

Intrinsics mean_intrinsics(const std::vector<CameraSpec>& cameras) {
  Intrinsics mean;
  if (cameras.empty()) return mean;
  mean.width = cameras.front().intrinsics.width;
  mean.height = cameras.front().intrinsics.height;
  for (const CameraSpec& c : cameras) {
    mean.fx += c.intrinsics.fx;
    mean.fy += c.intrinsics.fy;
    mean.cx += c.intrinsics.cx;
    mean.cy += c.intrinsics.cy;
  }
  const auto n = static_cast<double>(cameras.size());
  mean.fx /= n;
  mean.fy /= n;
  mean.cx /= n;
  mean.cy /= n;
  return mean;
}

}  // namespace detail

Intrinsics mean_intrinsics(const std::vector<CameraSpec>& cameras) {
  return detail::mean_intrinsics(cameras);
}

}  // namespace omnicap::config
