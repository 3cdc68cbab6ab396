// Throughput of the ring camera model's per-pixel operations, the inner loops of rectification
// and slice sampling. Rerun: build/bench/bench_ring_camera (Google Benchmark prints the machine).

#include <vector>

#include <benchmark/benchmark.h>

#include "omnicap/core/ring_camera.h"

namespace {

using namespace omnicap;

const Intrinsics kSim16{1024, 1024, 610.1778394082355, 610.1778394082355, 511.5, 511.5};
const Distortion kLens{-0.21, 0.05, 0.001, -0.0005, -0.004};

void BM_ProjectWithDistortion(benchmark::State& state) {
  const CamFromWorld pose = ideal_cam_from_world(0.7, 0.2);
  Eigen::Vector3d point = pose.centre() + 3.0 * ring_outward(0.75) + Eigen::Vector3d(0, 0.4, 0);
  for (auto _ : state) {
    auto pixel = project_world_point(kSim16, kLens, pose, point);
    benchmark::DoNotOptimize(pixel);
    point.y() += 1e-9;
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_ProjectWithDistortion);

void BM_BackProjectWithDistortion(benchmark::State& state) {
  const CamFromWorld pose = ideal_cam_from_world(0.7, 0.2);
  Eigen::Vector2d pixel(800.25, 300.5);
  for (auto _ : state) {
    auto ray = back_project(kSim16, kLens, pose, pixel);
    benchmark::DoNotOptimize(ray);
    pixel.x() += 1e-9;
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_BackProjectWithDistortion);

void BM_SliceColumnToSource(benchmark::State& state) {
  const int n = slice_size(kSim16).width;
  const double omega = 0.16;
  double column = 0;
  for (auto _ : state) {
    const double alpha = slice_ring_angle(column, n, omega);
    const double v = slice_source_row(kSim16, 700, omega);
    benchmark::DoNotOptimize(alpha);
    benchmark::DoNotOptimize(v);
    column = column < n - 1 ? column + 1 : 0;
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_SliceColumnToSource);

}  // namespace
