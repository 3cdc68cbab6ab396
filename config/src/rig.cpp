// The Rig value type, drivers, the built-in default rig, and helpers shared by the rig sources.

#include "omnicap/config/rig.h"

#include <cctype>
#include <charconv>
#include <cmath>
#include <stdexcept>
#include <string>
#include <system_error>

#include <fmt/format.h>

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

Result<void> validate_rig(const Rig& rig, std::string_view source_name) {
  return detail::check_rig(rig, detail::Locations{}, source_name);
}

namespace detail {

std::string Locations::where(std::string_view source, std::string_view path) const {
  std::string_view key = path;
  while (!key.empty()) {
    if (const auto it = positions_.find(key); it != positions_.end()) {
      const TextPos pos = it->second;
      if (path.empty()) return fmt::format("{}:{}:{}", source, pos.line, pos.column);
      return fmt::format("{}:{}:{}: {}", source, pos.line, pos.column, path);
    }
    const std::size_t cut = key.find_last_of(".[");
    key = cut == std::string_view::npos ? std::string_view{} : key.substr(0, cut);
  }
  if (source.empty()) return std::string(path);
  if (path.empty()) return std::string(source);
  return fmt::format("{}: {}", source, path);
}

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

bool parse_yaml_float(std::string_view text, double& value) {
  bool negative = false;
  std::string_view body = text;
  if (!body.empty() && (body.front() == '+' || body.front() == '-')) {
    negative = body.front() == '-';
    body.remove_prefix(1);
  }
  if (body == ".inf" || body == ".Inf" || body == ".INF") {
    value = negative ? -HUGE_VAL : HUGE_VAL;
    return true;
  }
  if (text == ".nan" || text == ".NaN" || text == ".NAN") {
    value = std::nan("");
    return true;
  }
  // Only decimal numbers: from_chars alone would also take "nan", "inf" and "infinity".
  if (body.empty() || !(std::isdigit(static_cast<unsigned char>(body.front())) ||
                        (body.front() == '.' && body.size() > 1 &&
                         std::isdigit(static_cast<unsigned char>(body[1]))))) {
    return false;
  }
  double parsed = 0;
  const char* const end = body.data() + body.size();
  const auto [ptr, ec] = std::from_chars(body.data(), end, parsed, std::chars_format::general);
  if (ptr != end) return false;
  if (ec == std::errc::result_out_of_range) {
    // from_chars leaves `parsed` alone here. Overflow reads as infinity (then refused as not
    // finite), underflow (a negative exponent, or no exponent and a zero integer part) as zero.
    const std::size_t e = body.find_first_of("eE");
    const bool underflow = e != std::string_view::npos
                               ? (e + 1 < body.size() && body[e + 1] == '-')
                               : body.find_first_not_of("0") == body.find('.');
    parsed = underflow ? 0.0 : HUGE_VAL;
  } else if (ec != std::errc{}) {
    return false;
  }
  value = negative ? -parsed : parsed;
  return true;
}

bool plain_scalar_is_not_string(std::string_view text) {
  static constexpr std::string_view kWords[] = {
      "", "~", "null", "Null", "NULL", "true", "True", "TRUE", "false", "False", "FALSE",
      // YAML 1.1 booleans, which many readers still resolve.
      "yes", "Yes", "YES", "no", "No", "NO", "on", "On", "ON", "off", "Off", "OFF", "y", "Y", "n",
      "N"};
  for (const std::string_view w : kWords) {
    if (text == w) return true;
  }
  double ignored = 0;
  if (parse_yaml_float(text, ignored)) return true;
  std::string_view body = text;
  if (!body.empty() && (body.front() == '+' || body.front() == '-')) body.remove_prefix(1);
  return body.starts_with("0x") || body.starts_with("0o");
}

}  // namespace detail
}  // namespace omnicap::config
