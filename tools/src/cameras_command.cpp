// omnicap cameras [--json] [--features]: the GigE Vision and USB3 Vision cameras Aravis finds
// now (a GVCP discovery broadcast on every network interface; about a second), and with
// --features the state of the features the driver uses, each camera opened briefly; then the
// V4L2 capture devices (/dev/video*, drivers/v4l2), interface "V4L2", with the formats they offer.

#include <iostream>
#include <memory>
#include <stdexcept>
#include <string>

#include <fmt/core.h>
#include <nlohmann/json.hpp>

#include "cli.h"
#include "omnicap/drivers/aravis/aravis_driver.h"
#include "omnicap/drivers/v4l2/v4l2_driver.h"

namespace omnicap::cli {
namespace {

using json = nlohmann::json;
namespace arv = drivers::aravis;

struct CamerasArgs {
  bool json = false;
  bool features = false;
};

/// "Mono8, RGB8 up to 1280x720, 60 fps": what a V4L2 device gives.
std::string offers(const drivers::CameraCapabilities& c) {
  std::string formats;
  for (const drivers::PixelFormat f : c.pixel_formats) {
    formats += (formats.empty() ? "" : ", ") + std::string(drivers::to_string(f));
  }
  return fmt::format("{} up to {}x{}, {:g} fps", formats, c.max_width, c.max_height,
                     c.max_frame_rate_hz);
}

void run_cameras(const CamerasArgs& a) {
  auto listed = arv::list_devices();
  if (!listed) throw CommandFailed(listed.error().message());
  const std::vector<arv::DeviceEntry>& devices = *listed;
  drivers::v4l2::V4l2Driver v4l2;
  auto found = v4l2.discover();
  if (!found) throw CommandFailed(found.error().message());
  const std::vector<drivers::CameraInfo>& video = *found;
  std::vector<std::vector<arv::FeatureReport>> features(devices.size());
  std::vector<std::string> feature_errors(devices.size());
  if (a.features) {
    for (std::size_t i = 0; i < devices.size(); ++i) {
      auto described = arv::describe_features(devices[i]);
      if (described) {
        features[i] = std::move(*described);
      } else {
        feature_errors[i] = described.error().message();
      }
    }
  }
  if (a.json) {
    json cameras = json::array();
    for (std::size_t i = 0; i < devices.size(); ++i) {
      const arv::DeviceEntry& d = devices[i];
      json c = {{"id", d.id},
                {"vendor", d.vendor},
                {"model", d.model},
                {"serial", d.serial},
                {"address", d.address},
                {"physical_id", d.physical_id},
                {"interface", d.interface}};
      if (a.features) {
        json list = json::array();
        for (const arv::FeatureReport& f : features[i]) {
          json entry = {{"name", f.name}, {"available", f.available}};
          if (f.available) {
            entry["type"] = f.type;
            entry["access"] = f.access;
            entry["value"] = f.value;
            if (!f.range.empty()) entry["range"] = f.range;
          }
          list.push_back(std::move(entry));
        }
        c["features"] = std::move(list);
        if (!feature_errors[i].empty()) c["features_error"] = feature_errors[i];
      }
      cameras.push_back(std::move(c));
    }
    for (const drivers::CameraInfo& v : video) {
      // A rig's source: {driver: v4l2, device: <id>} takes the node's path.
      cameras.push_back({{"id", v.device},
                         {"vendor", v.vendor},
                         {"model", v.model},
                         {"serial", v.serial},
                         {"address", v.device},
                         {"interface", "V4L2"},
                         {"offers", offers(v.capabilities)}});
    }
    std::cout << json{{"cameras", cameras}}.dump(2) << "\n";
    return;
  }
  if (devices.empty() && video.empty()) {
    fmt::print("no GigE Vision, USB3 Vision or V4L2 camera found\n");
    return;
  }
  fmt::print("{:<28} {:<12} {:<16} {:<14} {:<16} {}\n", "id", "interface", "model", "serial",
             "address", "vendor");
  for (std::size_t i = 0; i < devices.size(); ++i) {
    const arv::DeviceEntry& d = devices[i];
    fmt::print("{:<28} {:<12} {:<16} {:<14} {:<16} {}\n", d.id, d.interface, d.model, d.serial,
               d.address, d.vendor);
    if (!a.features) continue;
    if (!feature_errors[i].empty()) fmt::print("  features: {}\n", feature_errors[i]);
    for (const arv::FeatureReport& f : features[i]) {
      if (!f.available) {
        fmt::print("  {:<28} not available\n", f.name);
      } else {
        fmt::print("  {:<28} {:<12} {:<3} {}{}\n", f.name, f.type, f.access, f.value,
                   f.range.empty() ? "" : "  " + f.range);
      }
    }
  }
  for (const drivers::CameraInfo& v : video) {
    fmt::print("{:<28} {:<12} {:<16} {:<14} {:<16} {}\n", v.device, "V4L2", v.model, v.serial,
               v.device, v.vendor);
    if (a.features) fmt::print("  offers {}\n", offers(v.capabilities));
  }
}

}  // namespace

void add_cameras_command(CLI::App& app) {
  auto a = std::make_shared<CamerasArgs>();
  CLI::App* cmd = app.add_subcommand(
      "cameras",
      "List the GigE Vision and USB3 Vision cameras Aravis finds now (a rig's source: {driver: "
      "aravis, device: ID} takes the id, serial or address), then the V4L2 capture devices "
      "(source: {driver: v4l2, device: /dev/videoN}). --features also opens each Aravis camera "
      "and prints the features the driver uses (not available ones say so).");
  cmd->add_flag("--json", a->json,
                "Print {\"cameras\": [{\"id\", \"model\", \"serial\", \"address\", "
                "\"interface\", ...}]}");
  cmd->add_flag("--features", a->features, "Also report each camera's features");
  cmd->callback([a] { run_cameras(*a); });
}

}  // namespace omnicap::cli
