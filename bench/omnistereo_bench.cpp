// Speed against error of the omnistereo renderer (issue 6): sim16 (16 x 1024 x 1024) films a
// scene; for each working scale, each flow preset of the slice-mapping method, the reference
// mode and each baseline, one set is rendered (after a warm-up render) and its stereo pair is
// scored against the ground-truth slices ray-traced from the scene:
//  - time per set per stage (median of --repeat renders, on --threads workers),
//  - PSNR and SSIM over the whole pair and over near objects (closer than --near-m to the
//    centre),
//  - the vertical disparity between the eyes (Huang Cor. 2.3: about zero), beside the truth's,
//  - the unsupported fraction and how much of the images needed flow.
// Prints a table and the targets, writes --csv and --plot (PSNR on near objects against
// time per set; by default omnistereo_bench.csv and .svg in the build folder, never the current
// directory). Rerun: build/bench/bench_omnistereo [--scene indoor|distant|too_close|FILE]
//                    [--scales 0.25,0.5,1] [--reference-scales 0.25] [--repeat 3]
//                    [--perturb DEG,MM,SEED [--calibrated]]

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>
#include <CLI/CLI.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "omnicap/config/rig.h"
#include "omnicap/config/scene.h"
#include "omnicap/config/sim_setup.h"
#include "omnicap/core/ring_camera.h"
#include "omnicap/drivers/sim/perturb.h"
#include "omnicap/drivers/sim/render.h"
#include "omnicap/pipeline/mat_pool.h"
#include "omnicap/pipeline/omnistereo_renderer.h"
#include "plot.h"
#include "support/image_quality.h"

namespace {

using namespace omnicap;
using pipeline::FlowPreset;
using pipeline::RenderMethod;

struct Masks {
  cv::Mat seen, near;
};

struct Truth {
  cv::Mat left, right;  // 8-bit BGR
  Masks left_masks, right_masks;
  double vertical_median_px = 0;
};

struct Row {
  std::string method;
  std::string preset;
  double scale = 0;
  pipeline::StageTimings time;
  double cpu_ms = 0;  // CPU time of the whole process per render: less sensitive to load
  double psnr_all = 0, psnr_near = 0, ssim_all = 0, ssim_near = 0;
  double vdisp_median = 0, vdisp_p90 = 0;
  double unsupported = 0;
  pipeline::FlowUsage flow;
  std::string trajectories;  // as resolved for the row's preset
};

template <typename T>
T must(Result<T> r, const std::string& what) {
  if (!r) {
    std::fprintf(stderr, "bench_omnistereo: %s: %s\n", what.c_str(), r.error().message().c_str());
    std::exit(1);
  }
  if constexpr (!std::is_void_v<T>) return std::move(*r);
}

// The scoring masks of a truth slice: the pixels both interpolating cameras see, and those of
// them on near objects.
Masks truth_masks(const drivers::sim::SceneSnapshot& scene, const config::Rig& rig,
                  const Intrinsics& ideal, double omega, double near_m) {
  auto g = must(drivers::sim::truth_slice_geometry(scene, rig, ideal, omega), "truth geometry");
  cv::Mat near = (g.distance_m < near_m) & g.seen;
  return {g.seen, near};
}

double mean_of(std::optional<double> a, std::optional<double> b) {
  if (a && b) return 0.5 * (*a + *b);
  return a ? *a : (b ? *b : std::nan(""));
}

// CPU time used by all of this process's threads (the renderer's workers included).
double process_cpu_ms() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return 1e3 * static_cast<double>(t.tv_sec) + 1e-6 * static_cast<double>(t.tv_nsec);
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

}  // namespace

int main(int argc, char** argv) {
  // As omnicap and omnicapd run it: OpenCV's images from the Mat pool (mat_pool.h).
  pipeline::install_mat_pool();
  CLI::App app{"Speed against error of the omnistereo renderer on sim16 (issue 6)"};
  std::string scene_name = "indoor";
  std::vector<double> scales{0.25, 0.5, 1};
  std::vector<double> reference_scales{0.25};
  std::vector<std::string> presets{"preview", "balanced", "best"};
  std::vector<std::string> baselines{"homography-only", "nearest-camera", "depth-sgbm"};
  int repeat = 3;
  unsigned threads = 0;
  double near_m = 1.5;
  std::string csv_path = OMNICAP_BENCH_OUTPUT_DIR "/omnistereo_bench.csv";
  std::string plot_path = OMNICAP_BENCH_OUTPUT_DIR "/omnistereo_bench.svg";
  std::string save_dir;
  app.add_option("--scene", scene_name, "indoor, distant, too_close or a scene file")
      ->capture_default_str();
  app.add_option("--scales", scales, "working scales")->delimiter(',')->capture_default_str();
  app.add_option("--reference-scales", reference_scales,
                 "scales at which to run the (slow) reference mode, per preset")
      ->delimiter(',')
      ->capture_default_str();
  app.add_option("--presets", presets, "flow presets of slice mapping")->delimiter(',');
  app.add_option("--baselines", baselines, "baselines to run")->delimiter(',');
  app.add_option("--repeat", repeat, "timed renders per configuration (median)")
      ->capture_default_str();
  app.add_option("--threads", threads, "renderer workers; 0 = one per core");
  app.add_option("--near-m", near_m, "near objects: closer than this to the centre (m)")
      ->capture_default_str();
  app.add_option("--csv", csv_path, "CSV of the table")->capture_default_str();
  app.add_option("--plot", plot_path, "plot (.svg or .png): PSNR on near objects vs time")
      ->capture_default_str();
  app.add_option("--save", save_dir, "write every rendered pair and the truth as PNGs here");
  std::string cache_dir;
  std::string trajectories_name = "by-preset";
  app.add_option("--trajectories", trajectories_name,
                 "at-depth (Eq. 6 at each match's depth), at-infinity (Eq. 8-9, the paper's "
                 "approximation) or by-preset (at-infinity for preview only)")
      ->capture_default_str();
  std::vector<double> perturb;
  app.add_option("--perturb", perturb,
                 "DEG,MM,SEED: film with every camera turned by up to DEG degrees and moved by up "
                 "to MM millimetres (drivers/sim/perturb.h), render with the nominal rig: the "
                 "calibration error a real rig has")
      ->delimiter(',')
      ->expected(3);
  bool calibrated = false;
  app.add_flag("--calibrated", calibrated,
               "with --perturb: render with the rig as it was filmed (its poses known, as after "
               "calibration), which tells the calibration's share of the error from the "
               "interpolation's");
  app.add_option("--cache", cache_dir,
                 "keep the rendered input frames here and reuse them on the next run (the same "
                 "scene only)");
  CLI11_PARSE(app, argc, argv);
  if (calibrated && perturb.empty()) {
    std::fprintf(stderr, "bench_omnistereo: --calibrated needs --perturb (the rig to know)\n");
    return 2;
  }

  const pipeline::Trajectories trajectories =
      must(pipeline::parse_trajectories(trajectories_name), "--trajectories");
  const config::Rig rig = must(config::default_rig(), "sim16");
  config::Scene scene_file;
  if (scene_name == "indoor") {
    scene_file = must(config::default_scene(), "indoor scene");
  } else {
    std::filesystem::path p = scene_name;
    if (!std::filesystem::exists(p)) {
      p = std::filesystem::path(OMNICAP_SOURCE_DIR) / "config/scenes" / (scene_name + ".yaml");
    }
    scene_file = must(config::load_scene_file(p), p.string());
  }
  const drivers::sim::SceneSnapshot scene(scene_file, 0);
  config::Rig filmed = rig;
  if (!perturb.empty()) {
    filmed = drivers::sim::perturbed_rig(rig, deg_to_rad(perturb[0]), perturb[1] / 1000,
                                         static_cast<std::uint64_t>(perturb[2]));
    std::printf(
        "filming with a perturbed rig: rotations up to %.2f deg, translations up to %.1f "
        "mm (seed %.0f); rendering with the %s\n",
        perturb[0], perturb[1], perturb[2],
        calibrated ? "filmed one (its poses known)" : "nominal one");
  }
  const unsigned workers =
      threads > 0 ? threads : std::max(1U, std::thread::hardware_concurrency());
  std::printf(
      "bench_omnistereo: sim16 (%zu cameras, %dx%d, r = %.2f m), scene '%s', %u worker "
      "threads on %u cores, %d timed renders each (median), trajectories %s\n",
      rig.cameras.size(), rig.ideal.width, rig.ideal.height, rig.radius_m, scene_file.name.c_str(),
      workers, std::thread::hardware_concurrency(), repeat,
      std::string(pipeline::to_string(trajectories)).c_str());

  drivers::sim::RenderOptions ro;
  ro.supersample = 2;
  auto t0 = std::chrono::steady_clock::now();
  std::vector<cv::Mat> frames;
  if (!cache_dir.empty()) std::filesystem::create_directories(cache_dir);
  for (std::size_t i = 0; i < rig.cameras.size(); ++i) {
    const std::string cached =
        perturb.empty() ? fmt::format("{}/{}_{}.png", cache_dir, scene_file.name, rig.cameras[i].id)
                        : fmt::format("{}/{}_p{}_{}_{}_{}.png", cache_dir, scene_file.name,
                                      perturb[0], perturb[1], perturb[2], rig.cameras[i].id);
    if (!cache_dir.empty() && std::filesystem::exists(cached)) {
      frames.push_back(cv::imread(cached));
      continue;
    }
    frames.push_back(drivers::sim::to_bgr8(
        must(drivers::sim::render_rig_camera(scene, filmed, i, ro), rig.cameras[i].id)));
    if (!cache_dir.empty()) cv::imwrite(cached, frames.back());
  }
  std::printf("rendered the 16 input frames in %.1f s (2x2 supersampled)\n",
              std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  if (!save_dir.empty()) std::filesystem::create_directories(save_dir);

  std::vector<Row> rows;
  for (const double scale : scales) {
    const Intrinsics ideal = scaled_intrinsics(rig.ideal, scale);
    const double eye = must(eye_angle(0.064, rig.radius_m), "eye angle");
    Truth truth;
    truth.left = drivers::sim::to_bgr8(
        must(drivers::sim::render_truth_slice(scene, ideal, rig.radius_m, eye, ro), "truth"));
    truth.right = drivers::sim::to_bgr8(
        must(drivers::sim::render_truth_slice(scene, ideal, rig.radius_m, -eye, ro), "truth"));
    truth.left_masks = truth_masks(scene, rig, ideal, eye, near_m);
    truth.right_masks = truth_masks(scene, rig, ideal, -eye, near_m);
    const auto tv = test::vertical_disparity(truth.left, truth.right);
    truth.vertical_median_px = tv ? tv->median_px : std::nan("");
    const double total = static_cast<double>(truth.left.total());
    std::printf(
        "\nscale %.2f: slices %dx%d; scored: the %.1f %% of the left slice both "
        "interpolating cameras see, of which near objects %.1f %%; truth's vertical "
        "disparity median %.3f px\n",
        scale, truth.left.cols, truth.left.rows,
        100 * cv::countNonZero(truth.left_masks.seen) / total,
        100 * cv::countNonZero(truth.left_masks.near) / total, truth.vertical_median_px);
    if (!save_dir.empty()) {
      cv::imwrite(fmt::format("{}/truth_{:.2f}_left.png", save_dir, scale), truth.left);
      cv::imwrite(fmt::format("{}/truth_{:.2f}_right.png", save_dir, scale), truth.right);
      // The scored pixels (grey) and the near objects among them (white), for reading the pairs.
      for (const auto& [eye_name, masks] :
           {std::pair{"left", &truth.left_masks}, std::pair{"right", &truth.right_masks}}) {
        const cv::Mat scored = (masks->seen / 2) | masks->near;
        cv::imwrite(fmt::format("{}/truth_{:.2f}_{}_scored.png", save_dir, scale, eye_name),
                    scored);
      }
    }

    struct Config {
      RenderMethod method;
      FlowPreset preset;
    };
    std::vector<Config> configs;
    configs.reserve(presets.size() * 2 + baselines.size());
    for (const auto& p : presets) {
      configs.push_back({RenderMethod::slice_mapping, must(pipeline::parse_flow_preset(p), p)});
    }
    if (std::find(reference_scales.begin(), reference_scales.end(), scale) !=
        reference_scales.end()) {
      for (const auto& p : presets) {
        configs.push_back({RenderMethod::reference, must(pipeline::parse_flow_preset(p), p)});
      }
    }
    for (const auto& b : baselines) {
      if (b.empty()) continue;
      configs.push_back({must(pipeline::parse_render_method(b), b), FlowPreset::balanced});
    }
    for (const Config& c : configs) {
      pipeline::RenderSettings s;
      s.method = c.method;
      s.quality = c.preset;
      s.trajectories = trajectories;
      s.scale = scale;
      s.threads = threads;
      auto renderer =
          must(pipeline::OmnistereoRenderer::create(calibrated ? filmed : rig, s), "renderer");
      pipeline::RenderResult out;
      const int runs = c.method == RenderMethod::reference ? 1 : repeat;
      std::vector<pipeline::StageTimings> times;
      std::vector<double> cpu;
      for (int r = 0; r < runs + (c.method == RenderMethod::reference ? 0 : 1); ++r) {
        const double cpu_before = process_cpu_ms();
        must(renderer->render(frames, out), "render");
        cpu.push_back(process_cpu_ms() - cpu_before);
        times.push_back(out.timings);
      }
      if (times.size() > 1) {  // the warm-up
        times.erase(times.begin());
        cpu.erase(cpu.begin());
      }
      Row row;
      row.method = std::string(pipeline::to_string(c.method));
      row.trajectories =
          std::string(pipeline::to_string(pipeline::resolve(trajectories, s.quality)));
      const bool has_preset =
          c.method == RenderMethod::slice_mapping || c.method == RenderMethod::reference;
      row.preset = has_preset ? std::string(pipeline::to_string(c.preset)) : "-";
      row.scale = scale;
      auto med = [&](double pipeline::StageTimings::*field) {
        std::vector<double> v;
        v.reserve(times.size());
        for (const auto& t : times) v.push_back(t.*field);
        return median(v);
      };
      row.time = {med(&pipeline::StageTimings::rectify_ms), med(&pipeline::StageTimings::flow_ms),
                  med(&pipeline::StageTimings::slice_ms), med(&pipeline::StageTimings::total_ms)};
      row.cpu_ms = median(cpu);
      const cv::Mat& l = out.slices[0];
      const cv::Mat& r = out.slices[1];
      const Masks& ml = truth.left_masks;
      const Masks& mr = truth.right_masks;
      row.psnr_all =
          mean_of(test::psnr(l, truth.left, ml.seen), test::psnr(r, truth.right, mr.seen));
      row.psnr_near =
          mean_of(test::psnr(l, truth.left, ml.near), test::psnr(r, truth.right, mr.near));
      row.ssim_all =
          mean_of(test::ssim(l, truth.left, ml.seen), test::ssim(r, truth.right, mr.seen));
      row.ssim_near =
          mean_of(test::ssim(l, truth.left, ml.near), test::ssim(r, truth.right, mr.near));
      const auto v = test::vertical_disparity(l, r);
      row.vdisp_median = v ? v->median_px : std::nan("");
      row.vdisp_p90 = v ? v->p90_px : std::nan("");
      row.unsupported =
          0.5 * (out.coverage[0].unsupported_fraction + out.coverage[1].unsupported_fraction);
      row.flow = out.flow_usage;
      rows.push_back(row);
      std::printf(
          "  %-15s %-8s total %9.1f ms (rectify %6.1f, flow %8.1f, slice %8.1f; cpu %8.1f)  PSNR "
          "%5.2f / near %5.2f dB  SSIM %.4f / near %.4f  vdisp %.3f px  unsupported "
          "%.2f %%  flowed %.1f %% (skipped %.1f %% of strips)\n",
          row.method.c_str(), row.preset.c_str(), row.time.total_ms, row.time.rectify_ms,
          row.time.flow_ms, row.time.slice_ms, row.cpu_ms, row.psnr_all, row.psnr_near,
          row.ssim_all, row.ssim_near, row.vdisp_median, 100 * row.unsupported,
          100 * row.flow.flowed_fraction, 100 * row.flow.skipped_fraction);
      std::fflush(stdout);
      if (!save_dir.empty()) {
        const std::string base =
            fmt::format("{}/{}_{}_{:.2f}", save_dir, row.method, row.preset, scale);
        cv::imwrite(base + "_left.png", l);
        cv::imwrite(base + "_right.png", r);
        cv::imwrite(base + "_left_support.png", out.support[0]);
        cv::imwrite(base + "_right_support.png", out.support[1]);
      }
    }
  }

  // The targets.
  std::printf("\ntargets (issue 6), on this machine:\n");
  auto find = [&](const std::string& m, const std::string& p, double s) -> const Row* {
    for (const Row& r : rows) {
      if (r.method == m && r.preset == p && r.scale == s) return &r;
    }
    return nullptr;
  };
  if (const Row* r = find("slice-mapping", "preview", 0.25)) {
    std::printf(
        "  preview at 0.25: %.1f sets/s from scratch (issue 6's target >= 30), near objects "
        "%.2f dB\n",
        1000 / r->time.total_ms, r->psnr_near);
  }
  // The live preview renders balanced and computes again only what changed (temporal reuse):
  // a changed band gets this accuracy; its rate is bench_reuse's and scripts/bench-preview's.
  if (const Row* r = find("slice-mapping", "balanced", 0.25)) {
    std::printf(
        "  the live preview's correspondence (balanced) at 0.25: near objects %.2f dB (issue "
        "31's target >= 33), %.0f ms per set from scratch\n",
        r->psnr_near, r->time.total_ms);
  }
  if (const Row* r = find("slice-mapping", "balanced", 1)) {
    std::printf("  balanced at 1: %.2f s per set (target < 2)\n", r->time.total_ms / 1000);
  }
  if (const Row* r = find("slice-mapping", "best", 1)) {
    std::printf("  best at 1: %.2f s per set (report)\n", r->time.total_ms / 1000);
  }
  for (const Row& ref : rows) {
    if (ref.method != "reference") continue;
    if (const Row* r = find("slice-mapping", ref.preset, ref.scale)) {
      std::printf(
          "  slice mapping vs reference, %s at %.2f: %+.3f dB (target within 0.2), "
          "%.1fx faster in the slice stage, %.1fx overall (target >= 20x)\n",
          ref.preset.c_str(), ref.scale, r->psnr_all - ref.psnr_all,
          ref.time.slice_ms / r->time.slice_ms, ref.time.total_ms / r->time.total_ms);
    }
  }
  for (const double s : scales) {
    const Row* best_baseline = nullptr;
    for (const Row& r : rows) {
      if (r.scale != s || r.preset != "-") continue;
      if (!best_baseline || r.psnr_near > best_baseline->psnr_near) best_baseline = &r;
    }
    if (best_baseline == nullptr) continue;
    if (!std::isfinite(best_baseline->psnr_near)) {
      std::printf("  near objects at %.2f: none in this scene (closer than %.2f m)\n", s, near_m);
      continue;
    }
    // Every preset that ran, against the baseline best on near objects at this scale.
    for (const char* preset : {"preview", "balanced", "best"}) {
      const Row* ours = find("slice-mapping", preset, s);
      if (ours == nullptr) continue;
      std::printf(
          "  near objects at %.2f: slice mapping (%s) %.2f dB vs best baseline %s %.2f dB "
          "(%+.2f dB)\n",
          s, preset, ours->psnr_near, best_baseline->method.c_str(), best_baseline->psnr_near,
          ours->psnr_near - best_baseline->psnr_near);
    }
  }

  std::ofstream csv(csv_path);
  csv << "method,preset,scale,rectify_ms,flow_ms,slice_ms,total_ms,cpu_ms,psnr_db,psnr_near_db,"
         "ssim,"
         "ssim_near,vdisp_median_px,vdisp_p90_px,unsupported_fraction,strip_fraction,"
         "flowed_fraction,skipped_fraction,trajectories\n";
  for (const Row& r : rows) {
    csv << fmt::format(
        "{},{},{},{:.2f},{:.2f},{:.2f},{:.2f},{:.2f},{:.3f},{:.3f},{:.5f},{:.5f},{:.4f},"
        "{:.4f},{:.5f},{:.4f},{:.4f},{:.4f},{}\n",
        r.method, r.preset, r.scale, r.time.rectify_ms, r.time.flow_ms, r.time.slice_ms,
        r.time.total_ms, r.cpu_ms, r.psnr_all, r.psnr_near, r.ssim_all, r.ssim_near, r.vdisp_median,
        r.vdisp_p90, r.unsupported, r.flow.strip_fraction, r.flow.flowed_fraction,
        r.flow.skipped_fraction, r.trajectories);
  }
  cli::PlotSpec plot;
  plot.title =
      fmt::format("omnistereo renderer on sim16, scene {}: error against time", scene_file.name);
  plot.x_label = "time per stereo set (ms, log)";
  plot.y_label = "PSNR on near objects (dB)";
  plot.log_x = true;
  std::map<std::string, cli::PlotSeries> series;
  for (const Row& r : rows) {
    const std::string label = r.preset == "-" ? r.method : r.method + " " + r.preset;
    auto& s = series[label];
    s.x.push_back(r.time.total_ms);
    s.y.push_back(r.psnr_near);
  }
  for (auto& [label, s] : series) {
    s.label = label;
    plot.series.push_back(s);
  }
  cli::write_plot(plot, plot_path);
  std::printf("\nwrote %s and %s (one point per scale on each line)\n", csv_path.c_str(),
              plot_path.c_str());
  return 0;
}
