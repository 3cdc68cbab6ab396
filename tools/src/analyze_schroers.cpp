// omnicap analyze parallax | interp-error, omnicap project (Schroers et al. Sec. 5), and the
// minimum-depth plot of analyze coverage (Fig. 6).

#include <cmath>
#include <iostream>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <fmt/core.h>
#include <nlohmann/json.hpp>

#include "cli.h"
#include "omnicap/core/coverage.h"
#include "omnicap/core/omnistereo.h"
#include "omnicap/core/ring_camera.h"
#include "plot.h"
#include "rig_source.h"

namespace omnicap::cli {
namespace {

using nlohmann::json;

// Log-spaced depths from lo to hi, for plots.
std::vector<double> log_space(double lo, double hi, int count) {
  std::vector<double> out;
  for (int i = 0; i < count; ++i) out.push_back(lo * std::pow(hi / lo, double(i) / (count - 1)));
  return out;
}

// ---------------------------------------------------------------------------------------------
// analyze parallax

struct ParallaxOptions {
  std::string rig_path;
  double ipd_mm = 64;
  std::vector<double> depths_m{0.5, 1, 2, 5, 10};
  std::vector<double> plot_ipds_mm{40, 64, 80, 120};
  std::string plot_path;
  bool json_out = false;
};

json parallax_row(double depth, double radius, double w, const SliceSize& size, double min_depth) {
  json row{{"depth_m", depth}};
  if (depth <= radius) {
    // Inside the ring, rays through the point leave the ring away from it (project_to_slice).
    row["valid"] = false;
    row["reason"] = "inside the ring: no camera looks at it";
    return row;
  }
  const auto px = horizontal_parallax_px(depth, radius, w, size.width);
  row["parallax_px"] = *px;  // depth > radius > r sin(w), so it exists
  row["parallax_pct_height"] = 100.0 * *px / size.height;
  row["below_min_visible_depth"] = depth < min_depth;
  return row;
}

void run_parallax(const ParallaxOptions& o) {
  const LoadedRig loaded = load_rig_or_default(o.rig_path);
  const config::Rig& rig = loaded.rig;
  const double w = value_or_bad_input(eye_angle(o.ipd_mm / 1000, rig.radius_m));
  const SliceSize size = slice_size(rig.ideal);
  const auto coverage = minimum_visible_depth_for_spacing(widest_ring_gap_rad(rig), rig.radius_m,
                                                          narrowest_hfov_rad(rig));
  // Infinite without stereo coverage: every depth is then "below" it.
  const double min_depth =
      coverage ? coverage->min_depth_from_center_m.value_or(INFINITY) : INFINITY;
  json out{{"rig", loaded.label}, {"ipd_mm", o.ipd_mm},    {"omega_deg", rad_to_deg(w)},
           {"width", size.width}, {"height", size.height}, {"rows", json::array()}};
  for (const double d : o.depths_m) {
    if (!(d > 0) || !std::isfinite(d))
      throw BadInput(fmt::format("--depth-m: {} is not a positive depth", d));
    out["rows"].push_back(parallax_row(d, rig.radius_m, w, size, min_depth));
  }

  if (!o.plot_path.empty()) {
    PlotSpec plot{fmt::format("Horizontal parallax vs depth, {} (r = {:.2f} m, panorama {} x {})",
                              rig.name, rig.radius_m, size.width, size.height),
                  "depth from the rig centre (m)",
                  "horizontal parallax (px)",
                  true,
                  true,
                  {}};
    const std::vector<double> depths = log_space(rig.radius_m * 1.05, 100, 200);
    for (const double ipd : o.plot_ipds_mm) {
      const auto wi = eye_angle(ipd / 1000, rig.radius_m);
      if (!wi) throw BadInput(fmt::format("--plot-ipd-mm {}: {}", ipd, wi.error().message()));
      PlotSeries series{
          fmt::format("ipd {:g} mm (VCB {:.1f} deg)", ipd, rad_to_deg(2 * *wi)), depths, {}};
      for (const double d : depths)
        series.y.push_back(horizontal_parallax_px(d, rig.radius_m, *wi, size.width).value_or(NAN));
      plot.series.push_back(std::move(series));
    }
    write_plot(plot, o.plot_path);
  }

  if (o.json_out) {
    std::cout << out.dump() << "\n";
    return;
  }
  fmt::print(
      "Stereo parallax of {} at ipd {:g} mm: eye angle omega = {:.3f} deg (VCB {:.3f} deg), "
      "panorama {} x {}\n",
      loaded.label, o.ipd_mm, rad_to_deg(w), rad_to_deg(2 * w), size.width, size.height);
  fmt::print("  {:>10}  {:>12}  {:>10}  {}\n", "depth (m)", "parallax px", "% height", "");
  for (const auto& row : out["rows"]) {
    if (row.contains("valid")) {
      fmt::print("  {:>10.3f}  {:>12}  {:>10}  {}\n", row["depth_m"].get<double>(), "-", "-",
                 row["reason"].get<std::string>());
      continue;
    }
    fmt::print(
        "  {:>10.3f}  {:>12.2f}  {:>10.3f}  {}\n", row["depth_m"].get<double>(),
        row["parallax_px"].get<double>(), row["parallax_pct_height"].get<double>(),
        row["below_min_visible_depth"].get<bool>() ? "closer than the minimum visible depth" : "");
  }
  if (!o.plot_path.empty()) fmt::print("plot written to {}\n", o.plot_path);
}

// ---------------------------------------------------------------------------------------------
// analyze interp-error

struct InterpOptions {
  std::string rig_path;
  std::vector<int> cameras;
  std::vector<double> hfovs_deg;
  std::optional<double> radius_m;
  std::optional<int> size_px;
  std::vector<double> elevations_deg{0};
  std::vector<double> depths_m{0.5, 1, 2, 5, 10, 20};
  std::string plot_path;
  std::string plot_measure = "worst";
  bool json_out = false;
};

void run_interp_error(const InterpOptions& o) {
  const LoadedRig loaded = load_rig_or_default(o.rig_path);
  const config::Rig& rig = loaded.rig;
  const double radius = o.radius_m.value_or(rig.radius_m);
  Intrinsics base = rig.ideal;
  if (o.size_px) {  // a square image of that size, same field of view
    const double fov = horizontal_fov(base);
    base = {*o.size_px, *o.size_px, 0, 0, (*o.size_px - 1) / 2.0, (*o.size_px - 1) / 2.0};
    base.fx = base.fy = (*o.size_px / 2.0) / std::tan(fov / 2);
  }
  const std::vector<int> cameras =
      o.cameras.empty() ? std::vector<int>{int(rig.cameras.size())} : o.cameras;
  const std::vector<double> hfovs =
      o.hfovs_deg.empty() ? std::vector<double>{rad_to_deg(horizontal_fov(base))} : o.hfovs_deg;

  json out{{"rig", loaded.label},
           {"radius_m", radius},
           {"width", base.width},
           {"height", base.height},
           {"series", json::array()}};
  PlotSpec plot{fmt::format("Phi-space interpolation error vs depth (r = {:.2f} m, {} x {} px)",
                            radius, base.width, base.height),
                "distance from the rig centre (m)",
                o.plot_measure == "worst" ? "worst interpolation error (px)"
                                          : "interpolation error midway (px)",
                true,
                true,
                {}};
  for (const int n : cameras) {
    for (const double hfov : hfovs) {
      if (!(hfov > 0 && hfov < 180))
        throw BadInput(fmt::format("--hfov-deg: {} is not in (0, 180)", hfov));
      Intrinsics k = base;
      k.fx = k.fy = ((k.cx + 0.5)) / std::tan(deg_to_rad(hfov) / 2);
      for (const double elevation : o.elevations_deg) {
        json series{{"cameras", n},
                    {"hfov_deg", hfov},
                    {"elevation_deg", elevation},
                    {"rows", json::array()}};
        auto query = [&](double depth) {
          InterpolationErrorQuery q;
          q.cameras = n;
          q.radius_m = radius;
          q.ideal = k;
          q.depth_m = depth;
          q.elevation_rad = deg_to_rad(elevation);
          return interpolation_error(q);
        };
        for (const double d : o.depths_m) {
          const auto e = query(d);
          json row{{"depth_m", d}};
          if (!e && e.error().where != "depth") throw BadInput(e.error());
          if (e) {
            row["error_px"] = e->max_px;
            row["error_pct_height"] = 100.0 * e->max_px / k.height;
            row["at_bisector_px"] = e->at_bisector_px;
          } else {
            row["valid"] = false;
            row["reason"] = e.error().reason;
          }
          series["rows"].push_back(row);
        }
        out["series"].push_back(series);
        if (!o.plot_path.empty()) {
          PlotSeries line{fmt::format("{} cams, {:g} fov, {:g} elev", n, hfov, elevation),
                          log_space(radius * 1.5, 100, 120),
                          {}};
          for (const double d : line.x) {
            const auto e = query(d);
            line.y.push_back(!e ? NAN : o.plot_measure == "worst" ? e->max_px : e->at_bisector_px);
          }
          plot.series.push_back(std::move(line));
        }
      }
    }
  }
  if (!o.plot_path.empty()) write_plot(plot, o.plot_path);

  if (o.json_out) {
    std::cout << out.dump() << "\n";
    return;
  }
  fmt::print(
      "Phi-space interpolation error (Schroers Sec. 5.4): worst distance, in source pixels of a {} "
      "x {} image,\n"
      "between the linear phi-space path and the true path of a point between two adjacent cameras "
      "(r = {:.3f} m)\n",
      base.width, base.height, radius);
  for (const auto& series : out["series"]) {
    fmt::print("\n  {} cameras, hfov {:g} deg, elevation {:g} deg\n", series["cameras"].get<int>(),
               series["hfov_deg"].get<double>(), series["elevation_deg"].get<double>());
    fmt::print("  {:>10}  {:>10}  {:>10}  {:>12}\n", "depth (m)", "worst px", "% height",
               "midway px");
    for (const auto& row : series["rows"]) {
      if (row.contains("valid"))
        fmt::print("  {:>10.3f}  {:>10}  {:>10}  {:>12}  {}\n", row["depth_m"].get<double>(), "-",
                   "-", "-", row["reason"].get<std::string>());
      else
        fmt::print("  {:>10.3f}  {:>10.3f}  {:>10.4f}  {:>12.3f}\n", row["depth_m"].get<double>(),
                   row["error_px"].get<double>(), row["error_pct_height"].get<double>(),
                   row["at_bisector_px"].get<double>());
    }
  }
  if (!o.plot_path.empty()) fmt::print("\nplot written to {}\n", o.plot_path);
}

// ---------------------------------------------------------------------------------------------
// project

struct ProjectOptions {
  std::string rig_path;
  double omega_deg = 0;
  std::vector<double> point;
  bool json_out = false;
};

void run_project(const ProjectOptions& o) {
  const LoadedRig loaded = load_rig_or_default(o.rig_path);
  const config::Rig& rig = loaded.rig;
  const Intrinsics& k = rig.ideal;
  const double omega = deg_to_rad(o.omega_deg);
  const double u = column_of_angle(k, omega);
  if (!(std::abs(omega) < kPi / 2) || u < -0.5 || u > k.width - 0.5)
    throw BadInput(
        fmt::format("--omega-deg {:g}: outside the ideal camera's field of view "
                    "(columns -0.5 .. {:g} span {:.2f} .. {:.2f} deg)",
                    o.omega_deg, k.width - 0.5, rad_to_deg(column_angle(k, -0.5)),
                    rad_to_deg(column_angle(k, k.width - 0.5))));
  const Eigen::Vector3d world(o.point[0], o.point[1], o.point[2]);
  const SliceProjection p = project_to_slice(k, rig.radius_m, omega, world);
  json out;
  if (p.point) {
    out = {{"visible", true},
           {"column", p.point->column},
           {"row", p.point->row},
           {"ring_angle_deg", rad_to_deg(p.point->ring_angle)},
           {"source_column", p.point->source_pixel.x()},
           {"source_row", p.point->source_pixel.y()},
           {"in_frame", p.point->row >= -0.5 && p.point->row <= k.height - 0.5}};
  } else {
    out = {{"visible", false}, {"reason", std::string(describe(p.miss))}};
  }
  if (o.json_out) {
    std::cout << out.dump() << "\n";
    return;
  }
  const SliceSize size = slice_size(k);
  fmt::print(
      "Point ({:g}, {:g}, {:g}) m in the slice at omega = {:g} deg (column u = {:.2f}) of {}, {} x "
      "{}:\n",
      world.x(), world.y(), world.z(), o.omega_deg, u, loaded.label, size.width, size.height);
  if (p.point)
    fmt::print(
        "  column {:.3f}, row {:.3f}{}\n  seen by the ring camera at alpha = {:.3f} deg, source "
        "pixel ({:.3f}, {:.3f})\n",
        p.point->column, p.point->row,
        out["in_frame"].get<bool>() ? "" : " (above or below the frame)",
        rad_to_deg(p.point->ring_angle), p.point->source_pixel.x(), p.point->source_pixel.y());
  else
    fmt::print("  not visible: {}\n", describe(p.miss));
}

}  // namespace

void write_coverage_plot(double radius_m, const std::vector<double>& hfovs_deg,
                         const std::string& path) {
  PlotSpec plot{fmt::format("Minimum visible depth vs number of cameras (r = {:.2f} m)", radius_m),
                "number of cameras",
                "minimum visible depth from the ring (m)",
                false,
                true,
                {}};
  for (const double hfov : hfovs_deg) {
    PlotSeries s{fmt::format("hfov {:g} deg", hfov), {}, {}};
    for (int n = 3; n <= 40; ++n) {
      const auto c = minimum_visible_depth(n, radius_m, deg_to_rad(hfov));
      if (!c) throw BadInput(fmt::format("--plot-hfov-deg {}: {}", hfov, c.error().message()));
      s.x.push_back(n);
      s.y.push_back(c->min_depth_from_ring_m.value_or(NAN));
    }
    plot.series.push_back(std::move(s));
  }
  write_plot(plot, path);
}

void add_schroers_commands(CLI::App& app, CLI::App& analyze) {
  {
    auto o = std::make_shared<ParallaxOptions>();
    CLI::App* c = analyze.add_subcommand(
        "parallax",
        "Horizontal stereo parallax vs depth (Schroers et al. Fig. 5) for a point on the ring "
        "plane "
        "at a horizontal distance from the rig centre, in panorama pixels and % of its height.");
    c->add_option("--rig", o->rig_path, "Rig file; the built-in sim16 rig when omitted");
    c->add_option("--ipd-mm", o->ipd_mm, "Interpupillary distance (the viewing circle's diameter)")
        ->check(CLI::PositiveNumber)
        ->capture_default_str();
    c->add_option("--depth-m", o->depths_m, "Depths, comma-separated, in metres")
        ->delimiter(',')
        ->capture_default_str();
    c->add_option("--plot", o->plot_path,
                  "Also plot parallax vs depth for several ipds to FILE.svg or FILE.png");
    c->add_option("--plot-ipd-mm", o->plot_ipds_mm, "The ipds of the plot, comma-separated")
        ->delimiter(',')
        ->capture_default_str();
    c->add_flag("--json", o->json_out, "Print one JSON object (shared/spec/interfaces.md)");
    c->callback([o] { run_parallax(*o); });
  }
  {
    auto o = std::make_shared<InterpOptions>();
    CLI::App* c = analyze.add_subcommand(
        "interp-error",
        "Error of interpolating views in phi space (Schroers et al. Sec. 5.4, Fig. 7): the worst "
        "distance in source pixels between the linear phi-space path and the true path of a point "
        "at "
        "a depth and elevation, over every position two adjacent cameras both see. The ring comes "
        "from --rig (default: built-in sim16); --cameras, --hfov-deg, --radius-m and --size-px "
        "override it, and lists give one series each (e.g. --hfov-deg 60,80,100 for Fig. 7a).");
    c->add_option("--rig", o->rig_path, "Rig file; the built-in sim16 rig when omitted");
    c->add_option("--cameras", o->cameras, "Numbers of evenly spaced cameras, comma-separated")
        ->delimiter(',')
        ->check(CLI::Range(2, 10000));
    c->add_option("--hfov-deg", o->hfovs_deg, "Horizontal fields of view, comma-separated")
        ->delimiter(',');
    c->add_option("--radius-m", o->radius_m, "Ring radius in metres")
        ->check(CLI::NonNegativeNumber);
    c->add_option("--size-px", o->size_px, "Square source image size, e.g. 2000 as in the paper")
        ->check(CLI::Range(2, 100000));
    c->add_option("--elevation-deg", o->elevations_deg,
                  "Elevations above/below the ring plane, comma-separated")
        ->delimiter(',')
        ->check(CLI::Range(-89.9, 89.9))
        ->capture_default_str();
    c->add_option("--depth-m", o->depths_m,
                  "Distances from the rig centre, comma-separated, in metres")
        ->delimiter(',')
        ->check(CLI::PositiveNumber)
        ->capture_default_str();
    c->add_option("--plot", o->plot_path,
                  "Also plot error vs depth for every series to FILE.svg or FILE.png");
    c->add_option(
         "--plot-measure", o->plot_measure,
         "What the plot shows: the worst error over every position both cameras see, or the "
         "error of a point midway between them (the trend of the paper's Fig. 7a)")
        ->check(CLI::IsMember({"worst", "midway"}))
        ->capture_default_str();
    c->add_flag("--json", o->json_out, "Print one JSON object");
    c->callback([o] { run_interp_error(*o); });
  }
  {
    auto o = std::make_shared<ProjectOptions>();
    CLI::App* c = app.add_subcommand(
        "project",
        "Where a world point lands in the panorama slice of eye angle omega (Schroers et al. "
        "Eq. 13-16): fractional column and row, or why no ring camera's column sees it (inside the "
        "viewing circle, inside the ring). World frame: shared/spec/geometry.md (Y down, ring in Y "
        "= 0).");
    c->add_option("--rig", o->rig_path, "Rig file; the built-in sim16 rig when omitted");
    c->add_option("--omega-deg", o->omega_deg, "Column angle of the slice; +omega is the left eye")
        ->required();
    c->add_option("--point", o->point, "World point X,Y,Z in metres")
        ->delimiter(',')
        ->expected(3)
        ->required();
    c->add_flag("--json", o->json_out, "Print one JSON object (shared/spec/interfaces.md)");
    c->callback([o] { run_project(*o); });
  }
}

}  // namespace omnicap::cli
