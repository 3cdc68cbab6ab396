// Temporal reuse of the omnistereo renderer (RenderSettings::reuse, issue 31) on sim16 (16 x
// 1024 x 1024): the sim films --sets consecutive sets of a scene at 30 fps through the sim's
// sensor noise (config/scenes/moving.yaml by default: a walker crossing 1 m from the rig, a ball
// rolling far away), and every set is rendered twice, by a renderer that reuses and by one that
// does not, after both rendered the first set. Per working scale and preset it prints
//  - time per set (mean, 95th percentile; and per stage) and the share of the strips kept, with
//    and without;
//  - PSNR against the ray-traced truth, overall, on near objects (closer than --near-m), on the
//    moving objects and where they were a set before (what a kept correspondence would leave
//    stale): the mean of each, with and without, and the worst set's difference;
//  - flicker: the mean absolute difference of consecutive output sets over the pixels whose
//    truth did not change, with and without, against the sensor noise's own frame-to-frame
//    difference (the first set filmed twice through other noise).
// Writes --csv (one row per set and configuration). Not a Google Benchmark: the sets are a
// sequence. Rerun: build/bench/bench_reuse [--scene moving|indoor|FILE] [--sets 30]
//   [--start-s 0.5] [--scales 0.25,0.5] [--presets preview,balanced] [--threads N]
//   [--cache DIR] [--no-noise] [--noise-seed 0] [--pixels] [--warm]

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>
#include <CLI/CLI.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "omnicap/config/rig.h"
#include "omnicap/config/scene.h"
#include "omnicap/config/sim_setup.h"
#include "omnicap/core/ring_camera.h"
#include "omnicap/drivers/camera.h"
#include "omnicap/drivers/sim/raycast.h"
#include "omnicap/drivers/sim/render.h"
#include "omnicap/drivers/sim/sim_driver.h"
#include "omnicap/pipeline/mat_pool.h"
#include "omnicap/pipeline/omnistereo_renderer.h"
#include "support/image_quality.h"

namespace {

using namespace omnicap;
using pipeline::FlowPreset;

template <typename T>
T must(Result<T> r, const std::string& what) {
  if (!r) {
    std::fprintf(stderr, "bench_reuse: %s: %s\n", what.c_str(), r.error().message().c_str());
    std::exit(1);
  }
  if constexpr (!std::is_void_v<T>) return std::move(*r);
}

// The truth of one eye of one set at one scale.
struct EyeTruth {
  cv::Mat image, seen, near, moving;
};

EyeTruth eye_truth(const drivers::sim::SceneSnapshot& snapshot, const config::Scene& scene,
                   const config::Rig& rig, const Intrinsics& ideal, double omega, double near_m) {
  drivers::sim::RenderOptions o;
  o.supersample = 2;
  EyeTruth t;
  t.image = drivers::sim::to_bgr8(must(
      drivers::sim::render_truth_slice(snapshot, ideal, rig.radius_m, omega, o), "truth slice"));
  auto g = must(drivers::sim::truth_slice_geometry(snapshot, rig, ideal, omega), "truth geometry");
  t.seen = g.seen;
  t.near = (g.distance_m < near_m) & g.seen;
  t.moving = cv::Mat::zeros(t.image.size(), CV_8U);
  for (int y = 0; y < t.moving.rows; ++y) {
    for (int x = 0; x < t.moving.cols; ++x) {
      const auto hit = snapshot.intersect(
          drivers::sim::truth_slice_ray(ideal, rig.radius_m, omega, x + 0.5, y + 0.5));
      if (hit && !scene.objects[static_cast<std::size_t>(hit->object)].motion.is_static()) {
        t.moving.at<std::uint8_t>(y, x) = 255;
      }
    }
  }
  t.moving &= t.seen;
  return t;
}

double mean_of_eyes(const pipeline::RenderResult& r, const EyeTruth (&truth)[2],
                    const cv::Mat (&mask)[2]) {
  double sum = 0;
  int n = 0;
  for (int e = 0; e < 2; ++e) {
    const auto p = test::psnr(r.slices[static_cast<std::size_t>(e)], truth[e].image, mask[e]);
    if (p && std::isfinite(*p)) {
      sum += *p;
      ++n;
    }
  }
  return n > 0 ? sum / n : std::nan("");
}

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const auto i = static_cast<std::size_t>(std::min<double>(
      static_cast<double>(v.size() - 1), std::ceil(p * static_cast<double>(v.size())) - 1));
  return v[i];
}

double mean(const std::vector<double>& v) {
  double s = 0;
  int n = 0;
  for (const double x : v) {
    if (std::isfinite(x)) {
      s += x;
      ++n;
    }
  }
  return n > 0 ? s / n : std::nan("");
}

}  // namespace

int main(int argc, char** argv) {
  pipeline::install_mat_pool();  // as omnicap and omnicapd run the renderer
  CLI::App app{"Temporal reuse of the omnistereo renderer on sim16 (issue 31)"};
  std::string scene_name = "moving";
  int set_count = 30;
  double start_s = 0.5;
  double fps = 30;
  std::vector<double> scales{0.25, 0.5};
  std::vector<std::string> presets{"preview", "balanced"};
  unsigned threads = 0;
  double near_m = 1.5;
  int supersample = 1;
  bool no_noise = false;
  std::uint64_t noise_seed = 0;
  bool keep_pixels = false;
  bool warm = false;
  std::string cache_dir;
  std::string csv_path = OMNICAP_BENCH_OUTPUT_DIR "/reuse_bench.csv";
  app.add_option("--scene", scene_name, "moving, indoor or a scene file")->capture_default_str();
  app.add_option("--sets", set_count, "consecutive sets")
      ->capture_default_str()
      ->check(CLI::Range(2, 10000));
  app.add_option("--start-s", start_s, "scene time of the first set")->capture_default_str();
  app.add_option("--fps", fps, "sets per second of scene time")->capture_default_str();
  app.add_option("--scales", scales, "working scales")->delimiter(',')->capture_default_str();
  app.add_option("--presets", presets, "flow presets")->delimiter(',');
  app.add_option("--threads", threads, "renderer workers; 0 = one per core");
  app.add_option("--near-m", near_m, "near objects: closer than this to the centre (m)")
      ->capture_default_str();
  app.add_option("--supersample", supersample,
                 "rays per pixel side when filming (the sim driver's default is 1)")
      ->capture_default_str();
  app.add_flag("--no-noise", no_noise, "film without sensor noise");
  app.add_option("--noise-seed", noise_seed,
                 "another draw of the sensor noise: kept correspondences carry the noise of the "
                 "set they were computed on, so compare reuse over several draws")
      ->capture_default_str();
  app.add_flag("--pixels", keep_pixels,
               "the reusing renderer keeps the pixels of pairs whose correspondences were all "
               "kept too (RenderSettings::reuse_pixels, as the live preview does)");
  app.add_flag("--warm", warm,
               "the reusing renderer starts a changed DIS strip from its last flow instead of "
               "from none (RenderSettings::warm_start)");
  app.add_option("--cache", cache_dir, "keep the filmed frames here and reuse them");
  app.add_option("--csv", csv_path, "CSV, a row per set and configuration")->capture_default_str();
  CLI11_PARSE(app, argc, argv);

  const config::Rig rig = must(config::default_rig(), "sim16");
  config::Scene scene;
  if (scene_name == "indoor") {
    scene = must(config::default_scene(), "indoor scene");
  } else {
    std::filesystem::path p = scene_name;
    if (!std::filesystem::exists(p)) {
      p = std::filesystem::path(OMNICAP_SOURCE_DIR) / "config/scenes" / (scene_name + ".yaml");
    }
    scene = must(config::load_scene_file(p), p.string());
  }
  const unsigned workers =
      threads > 0 ? threads : std::max(1U, std::thread::hardware_concurrency());
  std::printf(
      "bench_reuse: sim16 (%zu cameras, %dx%d), scene '%s', %d sets at %.0f fps from t = %.2f s, "
      "%s, filmed at %d x %d rays per pixel; %u worker threads on %u cores\n",
      rig.cameras.size(), rig.ideal.width, rig.ideal.height, scene.name.c_str(), set_count, fps,
      start_s,
      no_noise ? "no sensor noise"
               : fmt::format("the sim's sensor noise (10000 e-, 5 e- read; draw {})", noise_seed)
                     .c_str(),
      supersample, supersample, workers, std::thread::hardware_concurrency());

  // The sets: frames as the sim driver makes them (RGB8 -> BGR), noise seeded per set and camera.
  drivers::CameraConfig camera;
  camera.width = rig.ideal.width;
  camera.height = rig.ideal.height;
  camera.pixel_format = drivers::PixelFormat::rgb8;
  // At the truth's levels (radiance 1 fills the well, as to_bgr8 maps it to 255): at another
  // exposure every pixel would differ from the truth by its brightness, not the rendering.
  camera.exposure_us = drivers::sim::kSimReferenceExposureUs;
  config::SimNoise noise;
  noise.enabled = !no_noise;
  drivers::sim::RenderOptions film;
  film.supersample = supersample;
  if (!cache_dir.empty()) std::filesystem::create_directories(cache_dir);
  auto filmed = [&](int k, std::uint64_t seed) {
    const double t = start_s + k / fps;
    const drivers::sim::SceneSnapshot snapshot(scene, t);
    std::vector<cv::Mat> frames;
    for (std::size_t i = 0; i < rig.cameras.size(); ++i) {
      const std::string cached =
          cache_dir.empty() ? ""
                            : fmt::format("{}/{}_t{:.4f}_ss{}_e{:.0f}_{}_s{}_{}.png", cache_dir,
                                          scene.name, t, supersample, camera.exposure_us,
                                          no_noise ? "clean" : "noisy", seed, rig.cameras[i].id);
      if (!cached.empty() && std::filesystem::exists(cached)) {
        frames.push_back(cv::imread(cached));
        continue;
      }
      const cv::Mat light =
          must(drivers::sim::render_rig_camera(snapshot, rig, i, film), rig.cameras[i].id);
      std::vector<std::byte> bytes =
          drivers::sim::make_sim_frame(light, camera, noise, seed * 100 + i);
      const cv::Mat rgb(camera.height, camera.width, CV_8UC3, bytes.data());
      cv::Mat bgr;
      cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
      if (!cached.empty()) cv::imwrite(cached, bgr);
      frames.push_back(bgr);
    }
    return frames;
  };
  const auto film_start = std::chrono::steady_clock::now();
  std::vector<std::vector<cv::Mat>> sets;
  sets.reserve(static_cast<std::size_t>(set_count));
  const std::uint64_t first_seed = noise_seed * 10'000;
  for (int k = 0; k < set_count; ++k) {
    sets.push_back(filmed(k, first_seed + static_cast<std::uint64_t>(k) + 1));
  }
  // The sensor noise's own frame-to-frame difference: the first set through other noise.
  const std::vector<cv::Mat> again = filmed(0, first_seed + 1000);
  double input_flicker = 0;
  for (std::size_t i = 0; i < again.size(); ++i) {
    input_flicker += *test::mean_abs_difference(sets[0][i], again[i]);
  }
  input_flicker /= static_cast<double>(again.size());
  std::printf(
      "filmed %d sets in %.1f s; the inputs' own frame-to-frame difference (noise) %.3f "
      "grey levels\n",
      set_count + 1,
      std::chrono::duration<double>(std::chrono::steady_clock::now() - film_start).count(),
      input_flicker);

  std::ofstream csv(csv_path);
  csv << "preset,scale,set,time_s,reuse,total_ms,reused_fraction,changed_cameras,psnr_db,"
         "psnr_near_db,psnr_moving_db,psnr_vacated_db,flicker\n";
  for (const double scale : scales) {
    const Intrinsics ideal = scaled_intrinsics(rig.ideal, scale);
    const double eye = must(eye_angle(0.064, rig.radius_m), "eye angle");
    std::vector<std::array<EyeTruth, 2>> truth;
    for (int k = 0; k < set_count; ++k) {
      const drivers::sim::SceneSnapshot snapshot(scene, start_s + k / fps);
      truth.push_back({eye_truth(snapshot, scene, rig, ideal, eye, near_m),
                       eye_truth(snapshot, scene, rig, ideal, -eye, near_m)});
    }
    std::printf("\nscale %.2f: slices %dx%d\n", scale, truth[0][0].image.cols,
                truth[0][0].image.rows);
    for (const std::string& preset_name : presets) {
      const FlowPreset preset = must(pipeline::parse_flow_preset(preset_name), preset_name);
      struct Series {
        std::unique_ptr<pipeline::OmnistereoRenderer> renderer;
        pipeline::RenderResult out, previous;
        std::vector<double> ms, rectify_ms, flow_ms, slice_ms, reused, kept_columns, all, near,
            moving, vacated, flicker;
      };
      Series kept, fresh;
      for (Series* s : {&kept, &fresh}) {
        pipeline::RenderSettings settings;
        settings.quality = preset;
        settings.scale = scale;
        settings.threads = threads;
        settings.reuse = s == &kept;
        settings.reuse_pixels = keep_pixels && s == &kept;
        settings.warm_start = warm;
        s->renderer = must(pipeline::OmnistereoRenderer::create(rig, settings), "renderer");
      }
      double worst_all = 0, worst_moving = 0, worst_vacated = 0;
      for (int k = 0; k < set_count; ++k) {
        for (Series* s : {&kept, &fresh}) {
          std::swap(s->out, s->previous);
          must(s->renderer->render(sets[static_cast<std::size_t>(k)], s->out), "render");
          if (k == 0) continue;  // both from scratch (and warm-up)
          const auto& t = truth[static_cast<std::size_t>(k)];
          const auto& before = truth[static_cast<std::size_t>(k - 1)];
          const EyeTruth eyes[2] = {t[0], t[1]};
          const cv::Mat seen[2] = {t[0].seen, t[1].seen};
          const cv::Mat near[2] = {t[0].near, t[1].near};
          const cv::Mat moving[2] = {t[0].moving, t[1].moving};
          const cv::Mat vacated[2] = {before[0].moving & ~t[0].moving & t[0].seen,
                                      before[1].moving & ~t[1].moving & t[1].seen};
          s->ms.push_back(s->out.timings.total_ms);
          s->rectify_ms.push_back(s->out.timings.rectify_ms);
          s->flow_ms.push_back(s->out.timings.flow_ms);
          s->slice_ms.push_back(s->out.timings.slice_ms);
          s->reused.push_back(s->out.flow_usage.reused_fraction);
          s->kept_columns.push_back(s->out.kept_columns_fraction);
          s->all.push_back(mean_of_eyes(s->out, eyes, seen));
          s->near.push_back(mean_of_eyes(s->out, eyes, near));
          s->moving.push_back(mean_of_eyes(s->out, eyes, moving));
          s->vacated.push_back(mean_of_eyes(s->out, eyes, vacated));
          // Flicker over the pixels whose truth stayed as it was.
          double flicker = 0;
          for (int e = 0; e < 2; ++e) {
            cv::Mat same;
            cv::absdiff(t[static_cast<std::size_t>(e)].image,
                        before[static_cast<std::size_t>(e)].image, same);
            cv::cvtColor(same, same, cv::COLOR_BGR2GRAY);
            const cv::Mat still = (same == 0) & t[static_cast<std::size_t>(e)].seen;
            flicker += 0.5 * test::mean_abs_difference(
                                 s->out.slices[static_cast<std::size_t>(e)],
                                 s->previous.slices[static_cast<std::size_t>(e)], still)
                                 .value_or(0);
          }
          s->flicker.push_back(flicker);
          csv << fmt::format(
              "{},{},{},{:.4f},{},{:.2f},{:.4f},{},{:.3f},{:.3f},{:.3f},{:.3f},{:.4f}\n",
              preset_name, scale, k, start_s + k / fps, s == &kept ? 1 : 0, s->ms.back(),
              s->reused.back(), s->out.flow_usage.changed_cameras.size(), s->all.back(),
              s->near.back(), s->moving.back(), s->vacated.back(), flicker);
        }
        if (k > 0) {
          worst_all = std::min(worst_all, kept.all.back() - fresh.all.back());
          if (std::isfinite(kept.moving.back()) && std::isfinite(fresh.moving.back())) {
            worst_moving = std::min(worst_moving, kept.moving.back() - fresh.moving.back());
          }
          if (std::isfinite(kept.vacated.back()) && std::isfinite(fresh.vacated.back())) {
            worst_vacated = std::min(worst_vacated, kept.vacated.back() - fresh.vacated.back());
          }
        }
      }
      std::printf(
          "  %-8s reuse: %6.1f ms per set (p95 %6.1f), %5.1f %% of the strips kept (%.1f-%.1f); "
          "from scratch %6.1f ms (p95 %6.1f)\n",
          preset_name.c_str(), mean(kept.ms), percentile(kept.ms, 0.95), 100 * mean(kept.reused),
          100 * *std::min_element(kept.reused.begin(), kept.reused.end()),
          100 * *std::max_element(kept.reused.begin(), kept.reused.end()), mean(fresh.ms),
          percentile(fresh.ms, 0.95));
      std::printf(
          "           stages, reuse / scratch: rectify %.1f / %.1f ms, flow %.1f / %.1f, slice "
          "%.1f / %.1f; %.1f %% of the slices' columns kept (--pixels)\n",
          mean(kept.rectify_ms), mean(fresh.rectify_ms), mean(kept.flow_ms), mean(fresh.flow_ms),
          mean(kept.slice_ms), mean(fresh.slice_ms), 100 * mean(kept.kept_columns));
      std::printf(
          "           PSNR reuse / scratch: overall %.2f / %.2f dB (worst set %+.2f), near %.2f / "
          "%.2f, moving %.2f / %.2f (worst %+.2f), vacated %.2f / %.2f (worst %+.2f)\n",
          mean(kept.all), mean(fresh.all), worst_all, mean(kept.near), mean(fresh.near),
          mean(kept.moving), mean(fresh.moving), worst_moving, mean(kept.vacated),
          mean(fresh.vacated), worst_vacated);
      std::printf(
          "           flicker of still pixels: %.3f grey levels with reuse, %.3f from scratch "
          "(the inputs' noise: %.3f)\n",
          mean(kept.flicker), mean(fresh.flicker), input_flicker);
      std::fflush(stdout);
    }
  }
  std::printf("\nwrote %s\n", csv_path.c_str());
  return 0;
}
