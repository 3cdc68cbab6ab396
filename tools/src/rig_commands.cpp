// omnicap rig check | show

#include <iostream>
#include <map>
#include <memory>
#include <string>

#include <fmt/core.h>

#include "cli.h"
#include "omnicap/core/coverage.h"
#include "omnicap/core/ring_camera.h"
#include "rig_source.h"

namespace omnicap::cli {
namespace {

void print_summary(const LoadedRig& loaded) {
  const config::Rig& rig = loaded.rig;
  const Intrinsics& k = rig.ideal;
  std::map<std::string, int> drivers;
  int measured_poses = 0, distorted = 0, fisheye = 0;
  for (const auto& cam : rig.cameras) {
    ++drivers[std::string(config::to_string(cam.source.driver))];
    measured_poses += cam.pose.has_value();
    distorted += !cam.distortion.is_identity();
    fisheye += cam.distortion.is_fisheye();
  }
  std::string driver_list;
  for (const auto& [name, count] : drivers)
    driver_list += fmt::format("{}{} x{}", driver_list.empty() ? "" : ", ", name, count);

  fmt::print("{}: OK\n", loaded.label);
  fmt::print("  rig        {}, {} cameras on a {:.3f} m ring\n", rig.name, rig.cameras.size(),
             rig.radius_m);
  fmt::print(
      "  ideal      {} x {}, fx {:.2f}, fy {:.2f}, cx {:.2f}, cy {:.2f} (hfov {:.1f} deg){}\n",
      k.width, k.height, k.fx, k.fy, k.cx, k.cy, rad_to_deg(horizontal_fov(k)),
      rig.ideal_given ? "" : ", the mean of the cameras'");
  fmt::print("  cameras    {} .. {}, ring angles {:.1f} .. {:.1f} deg, widest gap {:.2f} deg\n",
             rig.cameras.front().id, rig.cameras.back().id, rig.cameras.front().alpha_deg,
             rig.cameras.back().alpha_deg, rad_to_deg(widest_ring_gap_rad(rig)));
  fmt::print("  sources    {}\n", driver_list);
  fmt::print("  poses      {} ideal, {} measured; {} with lens distortion{}\n",
             rig.cameras.size() - measured_poses, measured_poses, distorted,
             fisheye > 0 ? fmt::format(" ({} of them fisheye)", fisheye) : "");
}

}  // namespace

void add_rig_commands(CLI::App& app) {
  CLI::App* rig =
      app.add_subcommand("rig", "Check or print a rig file (shared/spec/interfaces.md)");
  rig->require_subcommand(1);

  auto check_path = std::make_shared<std::string>();
  CLI::App* check = rig->add_subcommand(
      "check",
      "Validate a rig file and print a short summary. Exit 0 when it is valid; otherwise print the "
      "file, line, field and reason and exit 2.");
  check->add_option("RIG", *check_path, "The rig file (YAML; JSON-style YAML works too)")
      ->required();
  check->callback([check_path] { print_summary(load_rig_or_default(*check_path)); });

  auto show_path = std::make_shared<std::string>();
  CLI::App* show = rig->add_subcommand(
      "show",
      "Print a rig as a normalised rig file: the built-in default without RIG, so it can be copied "
      "and edited.");
  show->add_option("RIG", *show_path, "The rig file; the built-in sim16 rig when omitted");
  show->callback(
      [show_path] { std::cout << config::rig_to_yaml(load_rig_or_default(*show_path).rig); });
}

}  // namespace omnicap::cli
