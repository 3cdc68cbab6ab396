// The sim renderer (drivers/sim): rays per second, and the time to render one 16-camera set of
// sim16 (the built-in rig, 16 x 1024 x 1024) with its truth slices (left and right eyes at 64 mm,
// 3834 x 1024 each), filming config/scenes/indoor.yaml, on 2 threads (the CI machines' cores).
// Rerun: build/bench/bench_sim_render (Google Benchmark prints the machine; the counters say what
// was rendered). `omnicap sim render` does the same work from the command line.

#include <cstdio>
#include <string>

#include <benchmark/benchmark.h>

#include "omnicap/config/rig.h"
#include "omnicap/config/scene.h"
#include "omnicap/core/ring_camera.h"
#include "omnicap/drivers/sim/render.h"

namespace {

using namespace omnicap;
using drivers::sim::RenderOptions;
using drivers::sim::SceneSnapshot;

constexpr unsigned kThreads = 2;

const config::Scene& scene(const std::string& name) {
  static const config::Scene indoor =
      *config::load_scene_file(std::string(OMNICAP_SOURCE_DIR) + "/config/scenes/indoor.yaml");
  static const config::Scene distant =
      *config::load_scene_file(std::string(OMNICAP_SOURCE_DIR) + "/config/scenes/distant.yaml");
  return name == "distant" ? distant : indoor;
}

/// Rays per second: one sim16 camera, one sample per pixel, on kThreads threads.
void BM_CameraRays(benchmark::State& state, const std::string& scene_name) {
  const config::Rig rig = *config::default_rig();
  const SceneSnapshot snapshot(scene(scene_name), 0);
  RenderOptions o;
  o.supersample = 1;
  o.threads = kThreads;
  std::size_t camera = 0;
  for (auto _ : state) {
    auto image = drivers::sim::render_rig_camera(snapshot, rig, camera, o);
    benchmark::DoNotOptimize(image);
    camera = (camera + 1) % rig.cameras.size();
  }
  const double rays = 1024.0 * 1024.0;
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations() * rays));
  state.counters["rays_per_s"] = benchmark::Counter(rays * static_cast<double>(state.iterations()),
                                                    benchmark::Counter::kIsRate);
  state.SetLabel(scene_name + ", sim16 camera 1024x1024, 1 ray/px, 2 threads");
}
BENCHMARK_CAPTURE(BM_CameraRays, indoor, std::string("indoor"))
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK_CAPTURE(BM_CameraRays, distant, std::string("distant"))
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

/// Rays per second of a truth slice (its rays cost a ring pose each).
void BM_TruthSliceRays(benchmark::State& state) {
  const config::Rig rig = *config::default_rig();
  const SceneSnapshot snapshot(scene("indoor"), 0);
  RenderOptions o;
  o.supersample = 1;
  o.threads = kThreads;
  const double eye = *eye_angle(0.064, rig.radius_m);
  for (auto _ : state) {
    auto image = drivers::sim::render_truth_slice(snapshot, rig, eye, o);
    benchmark::DoNotOptimize(image);
  }
  const SliceSize size = slice_size(rig.ideal);
  const double rays = double(size.width) * size.height;
  state.counters["rays_per_s"] = benchmark::Counter(rays * static_cast<double>(state.iterations()),
                                                    benchmark::Counter::kIsRate);
  state.SetLabel("indoor, sim16 left-eye slice 3834x1024, 1 ray/px, 2 threads");
}
BENCHMARK(BM_TruthSliceRays)->Unit(benchmark::kMillisecond)->UseRealTime();

/// One 16-camera set of sim16 and its truth (left and right eye slices), supersample S x S.
void BM_Sim16SetWithTruth(benchmark::State& state) {
  const config::Rig rig = *config::default_rig();
  const SceneSnapshot snapshot(scene("indoor"), 0);
  RenderOptions o;
  o.supersample = static_cast<int>(state.range(0));
  o.threads = kThreads;
  const double eye = *eye_angle(0.064, rig.radius_m);
  for (auto _ : state) {
    for (std::size_t i = 0; i < rig.cameras.size(); ++i) {
      auto image = drivers::sim::render_rig_camera(snapshot, rig, i, o);
      benchmark::DoNotOptimize(image);
    }
    for (const double omega : {eye, -eye}) {
      auto image = drivers::sim::render_truth_slice(snapshot, rig, omega, o);
      benchmark::DoNotOptimize(image);
    }
  }
  const SliceSize size = slice_size(rig.ideal);
  const double rays =
      (16.0 * 1024 * 1024 + 2.0 * size.width * size.height) * o.supersample * o.supersample;
  state.counters["rays_per_s"] = benchmark::Counter(rays * static_cast<double>(state.iterations()),
                                                    benchmark::Counter::kIsRate);
  state.SetLabel("indoor, 16 cameras 1024x1024 + left/right truth 3834x1024, " +
                 std::to_string(o.supersample * o.supersample) + " rays/px, 2 threads");
}
BENCHMARK(BM_Sim16SetWithTruth)
    ->ArgName("supersample")
    ->Arg(1)
    ->Arg(2)
    ->Iterations(1)
    ->Unit(benchmark::kSecond)
    ->UseRealTime();

}  // namespace
