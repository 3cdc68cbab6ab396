// omnicap analyze coverage (more analyses follow in tools/src/analyze_*.cpp)

#include <iostream>
#include <memory>
#include <optional>
#include <string>

#include <fmt/core.h>
#include <nlohmann/json.hpp>

#include "cli.h"
#include "omnicap/core/coverage.h"
#include "omnicap/core/ring_camera.h"
#include "rig_source.h"

namespace omnicap::cli {
namespace {

struct CoverageOptions {
  std::string rig_path;
  std::optional<int> cameras;
  std::optional<double> radius_m;
  std::optional<double> hfov_deg;
  double ipd_mm = 64;
  std::string plot_path;
  std::vector<double> plot_hfovs_deg{60, 80, 100, 120, 150};
  bool json = false;
};

nlohmann::json optional_number(const std::optional<double>& v) {
  return v ? nlohmann::json(*v) : nlohmann::json(nullptr);
}

void run_coverage(const CoverageOptions& o) {
  const bool explicit_ring = o.cameras || o.radius_m || o.hfov_deg;
  if (explicit_ring && !(o.cameras && o.radius_m && o.hfov_deg))
    throw BadInput(
        "analyze coverage: give --cameras, --radius-m and --hfov-deg together, or --rig");

  StereoCoverage coverage;
  nlohmann::json out;
  double radius_m = 0;
  if (explicit_ring) {
    radius_m = *o.radius_m;
    coverage =
        value_or_bad_input(minimum_visible_depth(*o.cameras, *o.radius_m, deg_to_rad(*o.hfov_deg)));
    out = {{"cameras", *o.cameras}, {"radius_m", *o.radius_m}, {"hfov_deg", *o.hfov_deg}};
  } else {
    const LoadedRig loaded = load_rig_or_default(o.rig_path);
    const config::Rig& rig = loaded.rig;
    radius_m = rig.radius_m;
    const double gap = widest_ring_gap_rad(rig);
    const double hfov = narrowest_hfov_rad(rig);
    coverage = value_or_bad_input(minimum_visible_depth_for_spacing(gap, rig.radius_m, hfov));
    out = {{"rig", loaded.label},
           {"cameras", rig.cameras.size()},
           {"radius_m", rig.radius_m},
           {"hfov_deg", rad_to_deg(hfov)},
           {"widest_gap_deg", rad_to_deg(gap)}};
    const SliceSize size = slice_size(rig.ideal);
    out["panorama"] = {{"width", size.width}, {"height", size.height}};
    if (const auto w = eye_angle(o.ipd_mm / 1000, rig.radius_m)) {
      const EyeColumns eyes = eye_columns(rig.ideal, *w);
      out["eyes"] = {{"ipd_mm", o.ipd_mm},
                     {"omega_deg", rad_to_deg(*w)},
                     {"left_column", eyes.left},
                     {"right_column", eyes.right},
                     {"inside_image", eyes.left <= rig.ideal.width - 0.5 && eyes.right >= -0.5}};
    } else {
      out["eyes"] = {{"ipd_mm", o.ipd_mm}, {"error", w.error().message()}};
    }
  }
  out["stereo_coverage"] = coverage.stereo_coverage;
  out["min_depth_from_center_m"] = optional_number(coverage.min_depth_from_center_m);
  out["min_depth_from_ring_m"] = optional_number(coverage.min_depth_from_ring_m);

  if (!o.plot_path.empty()) write_coverage_plot(radius_m, o.plot_hfovs_deg, o.plot_path);

  if (o.json) {
    std::cout << out.dump() << "\n";
    return;
  }
  if (out.contains("rig"))
    fmt::print(
        "Stereo coverage of {} ({} cameras, r = {:.3f} m, narrowest hfov {:.1f} deg, widest gap "
        "{:.2f} deg)\n",
        out["rig"].get<std::string>(), out["cameras"].get<int>(), out["radius_m"].get<double>(),
        out["hfov_deg"].get<double>(), out["widest_gap_deg"].get<double>());
  else
    fmt::print(
        "Stereo coverage of an even ring ({} cameras, r = {:.3f} m, hfov {:.1f} deg, spacing "
        "{:.2f} deg)\n",
        *o.cameras, *o.radius_m, *o.hfov_deg, 360.0 / *o.cameras);
  if (coverage.stereo_coverage) {
    fmt::print("  stereo coverage         yes\n");
    fmt::print("  minimum visible depth   {:.3f} m from the centre, {:.3f} m from the ring\n",
               *coverage.min_depth_from_center_m, *coverage.min_depth_from_ring_m);
    fmt::print(
        "                          (closer objects are seen by one camera only and ghost)\n");
  } else {
    fmt::print(
        "  stereo coverage         NO: half the field of view must exceed the camera spacing\n");
  }
  if (out.contains("panorama"))
    fmt::print("  panorama slices         {} x {} px (N = round(2 pi fy))\n",
               out["panorama"]["width"].get<int>(), out["panorama"]["height"].get<int>());
  if (out.contains("eyes")) {
    const auto& eyes = out["eyes"];
    if (eyes.contains("error"))
      fmt::print("  eyes at {:.0f} mm ipd      none: {}\n", o.ipd_mm,
                 eyes["error"].get<std::string>());
    else
      fmt::print(
          "  eyes at {:.0f} mm ipd      omega = {:.2f} deg: left slice from column {:.1f}, right "
          "from {:.1f}{}\n",
          o.ipd_mm, eyes["omega_deg"].get<double>(), eyes["left_column"].get<double>(),
          eyes["right_column"].get<double>(),
          eyes["inside_image"].get<bool>() ? "" : " (OUTSIDE the image: no stereo at this ipd)");
  }
  if (!o.plot_path.empty()) fmt::print("  plot written to {}\n", o.plot_path);
}

}  // namespace

void add_analyze_commands(CLI::App& app) {
  CLI::App* analyze = app.add_subcommand("analyze", "Analyse a rig design before it is built");
  analyze->require_subcommand(1);

  auto o = std::make_shared<CoverageOptions>();
  CLI::App* coverage = analyze->add_subcommand(
      "coverage",
      "Minimum visible depth (Schroers et al. Eq. 17): the distance beyond which every direction "
      "is "
      "seen by two adjacent cameras, so that views can be interpolated. Give a rig file, or an "
      "even "
      "ring by --cameras, --radius-m and --hfov-deg; with neither, the built-in sim16 rig.");
  auto* rig_opt = coverage->add_option("--rig", o->rig_path, "Rig file to analyse");
  auto* n_opt = coverage->add_option("--cameras", o->cameras, "Number of evenly spaced cameras")
                    ->check(CLI::Range(2, 100000));
  auto* r_opt = coverage->add_option("--radius-m", o->radius_m, "Ring radius in metres")
                    ->check(CLI::NonNegativeNumber);
  auto* b_opt = coverage->add_option(
      "--hfov-deg", o->hfov_deg, "Horizontal field of view of each camera, degrees, in (0, 180)");
  for (auto* opt : {n_opt, r_opt, b_opt}) opt->excludes(rig_opt);
  coverage
      ->add_option("--ipd-mm", o->ipd_mm,
                   "Interpupillary distance for the eye columns (with a rig)")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  coverage->add_flag("--json", o->json, "Print one JSON object (shared/spec/interfaces.md)");
  coverage->add_option(
      "--plot", o->plot_path,
      "Also plot minimum depth vs number of cameras (Fig. 6) to FILE.svg or FILE.png");
  coverage->add_option("--plot-hfov-deg", o->plot_hfovs_deg, "The fields of view of the plot")
      ->delimiter(',')
      ->capture_default_str();
  coverage->callback([o] { run_coverage(*o); });

  add_schroers_commands(app, *analyze);
  add_analyze_sampling(*analyze);
  add_analyze_epipolar(*analyze);
}

}  // namespace omnicap::cli
