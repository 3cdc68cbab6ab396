// bench_calib_extrinsics: seconds for sim16's ring poses from 1 and from 5 sets (issue 26), as
// `omnicap calibrate extrinsics` finds them, beside the estimate's error against the truth. The
// rig is sim16 perturbed (rotations up to 1 degree, centres up to 4 mm; --seed), filming
// config/scenes/textured.yaml at 0.2 s apart (one of its balls moves); the calibration starts from
// the nominal sim16. Rotation errors are after the best global rotation
// (calib::rotation_differences_deg). Target: one set in at most 30 s on 2 cores.
// Then the drift check on set (calib::check_drift, one thread, as omnicapd and the preview run
// it): its seconds at the default working width and at full size, the worst pair's vertical
// residual under the true rig, and the two pairs of cam05 once it is pitched by 0.1 and 0.25
// degree.
//
//   build/bench/bench_calib_extrinsics [--seed 7] [--sets 1,5] [--threads 0]

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>
#include <CLI/CLI.hpp>

#include "omnicap/calib/drift.h"
#include "omnicap/calib/extrinsics.h"
#include "omnicap/config/rig.h"
#include "omnicap/config/scene.h"
#include "omnicap/drivers/sim/perturb.h"
#include "omnicap/drivers/sim/render.h"

int main(int argc, char** argv) {
  using namespace omnicap;
  CLI::App app{"sim16's ring poses from scene frames, timed, against the truth"};
  std::uint64_t seed = 7;
  std::string counts = "1,5";
  unsigned threads = 0;
  app.add_option("--seed", seed, "The perturbation's seed")->capture_default_str();
  app.add_option("--sets", counts, "Numbers of sets to calibrate from")->capture_default_str();
  app.add_option("--threads", threads, "Threads (0: one per core)")->capture_default_str();
  CLI11_PARSE(app, argc, argv);

  const config::Rig nominal = *config::default_rig();
  const config::Rig truth = drivers::sim::perturbed_rig(nominal, M_PI / 180, 0.004, seed);
  auto scene =
      config::load_scene_file(std::string(OMNICAP_SOURCE_DIR) + "/config/scenes/textured.yaml");
  if (!scene) {
    fmt::print(stderr, "{}\n", scene.error().message());
    return 1;
  }
  std::vector<std::size_t> wanted;
  std::stringstream list(counts);
  for (std::string item; std::getline(list, item, ',');) wanted.push_back(std::stoul(item));
  const std::size_t most = *std::max_element(wanted.begin(), wanted.end());
  fmt::print(
      "bench_calib_extrinsics: {} cores; sim16 perturbed (1 deg, 4 mm, seed {}), "
      "textured.yaml; filming {} sets...\n",
      std::thread::hardware_concurrency(), seed, most);
  std::vector<calib::FrameSet> sets;
  drivers::sim::RenderOptions render;
  render.supersample = 2;
  for (std::size_t s = 0; s < most; ++s) {
    const drivers::sim::SceneSnapshot snapshot(*scene, 0.2 * static_cast<double>(s));
    calib::FrameSet set;
    for (std::size_t c = 0; c < truth.cameras.size(); ++c)
      set.push_back(
          drivers::sim::to_bgr8(*drivers::sim::render_rig_camera(snapshot, truth, c, render)));
    sets.push_back(std::move(set));
  }
  const auto median = [](std::vector<double> v) {
    std::nth_element(v.begin(), v.begin() + static_cast<long>(v.size() / 2), v.end());
    return v[v.size() / 2];
  };
  const auto before = calib::rotation_differences_deg(nominal, truth);
  fmt::print("nominal rig: rotation error median {:.4f}, max {:.4f} deg\n", median(before),
             *std::max_element(before.begin(), before.end()));
  fmt::print("{:>5} {:>9} {:>12} {:>12} {:>8} {:>10}\n", "sets", "seconds", "median_deg", "max_deg",
             "rms_px", "tracks_obs");
  for (const std::size_t n : wanted) {
    calib::ExtrinsicsOptions o;
    o.threads = threads;
    const auto t0 = std::chrono::steady_clock::now();
    auto r =
        calib::calibrate_extrinsics(nominal, std::span<const calib::FrameSet>(sets.data(), n), o);
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (!r) {
      fmt::print(stderr, "{} sets: {}\n", n, r.error().message());
      return 1;
    }
    const auto errors = calib::rotation_differences_deg(r->rig, truth);
    std::size_t observations = 0;
    for (const auto& c : r->cameras) observations += c.matches;
    fmt::print("{:>5} {:>9.1f} {:>12.4f} {:>12.4f} {:>8.3f} {:>10}\n", n, seconds, median(errors),
               *std::max_element(errors.begin(), errors.end()), r->rms_px, observations);
  }
  fmt::print("drift check (one thread), sim16 1024 px, set 0:\n");
  fmt::print("{:>14} {:>14} {:>9} {:>12} {:>13} {:>13}\n", "working_width", "knock_pitch",
             "seconds", "worst_px", "cam04-cam05", "cam05-cam06");
  for (const double pitch_deg : {0.0, 0.1, 0.25}) {
    calib::FrameSet set = sets[0];
    if (pitch_deg > 0) {
      config::Rig knocked = truth;
      knocked.cameras[5].pose =
          drivers::sim::turned_on_mount(truth.cam_from_world(5), pitch_deg * M_PI / 180, 0, 0);
      const drivers::sim::SceneSnapshot snapshot(*scene, 0);
      set[5] =
          drivers::sim::to_bgr8(*drivers::sim::render_rig_camera(snapshot, knocked, 5, render));
    }
    for (const int width : {640, 0}) {
      calib::DriftOptions o;
      o.working_width = width;
      auto r = calib::check_drift(truth, set, o);
      if (!r) {
        fmt::print(stderr, "drift check: {}\n", r.error().message());
        return 1;
      }
      double worst = 0;
      for (const auto& p : r->pairs) worst = std::max(worst, p.vertical_residual_px);
      fmt::print("{:>14} {:>14.2f} {:>9.2f} {:>12.2f} {:>13.2f} {:>13.2f}{}\n",
                 width == 0 ? std::string("full") : std::to_string(width), pitch_deg, r->seconds,
                 worst, r->pairs[4].vertical_residual_px, r->pairs[5].vertical_residual_px,
                 r->suspects.empty() ? "" : "  (cam05 named)");
    }
  }
  fmt::print("rerun: build/bench/bench_calib_extrinsics --seed {} --sets {}\n", seed, counts);
  return 0;
}
