// The renderer's first two stages on sim16 (16 cameras, 1024 x 1024, the indoor scene), per
// working scale and flow preset: rectifying all 16 frames onto the ideal cameras, and the flow
// between every pair of neighbours in both directions (32 flows), or the depth-based baseline's
// SGBM correspondences for the same 32 (Schroers Sec. 6), on one thread each (DESIGN.md:
// one pair per core beats OpenCV's own threading), so a 2-core machine runs two at a time.
// Prints the time per set for each stage (the Time column: one set, one core); issue 6's target is
// 30 sets/s for the whole preview pipeline at scale 0.25. The accuracy of these stages against
// ground truth is tested in tests/pipeline (rectify_test, flow_test, depth_correspondence_test).
// Rerun: build/bench/bench_rectify_flow   (Google Benchmark prints the machine).

#include <memory>
#include <string>
#include <vector>

#include <benchmark/benchmark.h>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "omnicap/config/rig.h"
#include "omnicap/config/sim_setup.h"
#include "omnicap/core/ring_camera.h"
#include "omnicap/drivers/sim/render.h"
#include "omnicap/pipeline/depth_correspondence.h"
#include "omnicap/pipeline/flow.h"
#include "omnicap/pipeline/rectify.h"

namespace {

using namespace omnicap;

/// sim16's 16 camera images (8-bit BGR), rendered once for all benchmarks.
const std::vector<cv::Mat>& frames() {
  static const std::vector<cv::Mat> images = [] {
    const config::Rig rig = *config::default_rig();
    const drivers::sim::SceneSnapshot scene(*config::default_scene(), 0);
    drivers::sim::RenderOptions o;
    o.supersample = 1;
    std::vector<cv::Mat> out;
    for (std::size_t i = 0; i < rig.cameras.size(); ++i) {
      out.push_back(drivers::sim::to_bgr8(*drivers::sim::render_rig_camera(scene, rig, i, o)));
    }
    return out;
  }();
  return images;
}

double scale_of(const benchmark::State& state) {
  return static_cast<double>(state.range(0)) / 100.0;
}

/// sim16's frames rectified at `scale` (outside the timing of the stages that take them).
std::vector<cv::Mat> rectified_frames(const config::Rig& rig, double scale) {
  std::vector<cv::Mat> rectified(rig.cameras.size());
  cv::Mat scratch;
  for (std::size_t i = 0; i < rig.cameras.size(); ++i) {
    (void)pipeline::rectify(*pipeline::make_rectify_map(rig, i, scale), frames()[i], rectified[i],
                            scratch);
  }
  return rectified;
}

void BM_Rectify16(benchmark::State& state) {
  cv::setNumThreads(1);
  const config::Rig rig = *config::default_rig();
  const double scale = scale_of(state);
  std::vector<pipeline::RectifyMap> maps;
  for (std::size_t i = 0; i < rig.cameras.size(); ++i) {
    maps.push_back(*pipeline::make_rectify_map(rig, i, scale));
  }
  std::vector<cv::Mat> out(maps.size());
  cv::Mat scratch;
  (void)frames();  // rendered once, outside the timing
  for (auto _ : state) {
    for (std::size_t i = 0; i < maps.size(); ++i) {
      (void)pipeline::rectify(maps[i], frames()[i], out[i], scratch);
    }
  }
  state.counters["scale"] = scale;
}
BENCHMARK(BM_Rectify16)->Arg(25)->Arg(50)->Arg(100)->Unit(benchmark::kMillisecond);

// The live preview's 16 camera thumbnails (96 px wide) per set: pipeline::shrink_area (Arg 1)
// against one cv::resize INTER_AREA of the whole frame (Arg 0).
void BM_Thumbnails16(benchmark::State& state) {
  cv::setNumThreads(1);
  const bool blocks_first = state.range(0) == 1;
  cv::Mat out;
  cv::Mat scratch;
  (void)frames();
  for (auto _ : state) {
    for (const cv::Mat& f : frames()) {
      if (blocks_first) {
        pipeline::shrink_area(f, cv::Size(96, 96), out, scratch);
      } else {
        cv::resize(f, out, cv::Size(96, 96), 0, 0, cv::INTER_AREA);
      }
    }
  }
}
BENCHMARK(BM_Thumbnails16)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

void BM_NeighbourFlow32(benchmark::State& state) {
  cv::setNumThreads(1);
  const config::Rig rig = *config::default_rig();
  const double scale = scale_of(state);
  const auto preset = static_cast<pipeline::FlowPreset>(state.range(1));
  const std::vector<cv::Mat> rectified = rectified_frames(rig, scale);
  const Intrinsics ideal = scaled_intrinsics(rig.ideal, scale);
  pipeline::NeighbourFlow flow(preset);
  cv::Mat field;
  const std::size_t n = rig.cameras.size();
  for (auto _ : state) {
    for (std::size_t i = 0; i < n; ++i) {
      const std::size_t j = (i + 1) % n;
      const double ai = deg_to_rad(rig.cameras[i].alpha_deg);
      const double aj = deg_to_rad(rig.cameras[j].alpha_deg);
      (void)flow.compute(rectified[i], rectified[j], pipeline::ring_homography(ideal, ai, aj),
                         field);
      (void)flow.compute(rectified[j], rectified[i], pipeline::ring_homography(ideal, aj, ai),
                         field);
    }
  }
  state.SetLabel(std::string(pipeline::to_string(preset)));
  state.counters["scale"] = scale;
}
BENCHMARK(BM_NeighbourFlow32)
    ->Args({25, 0})
    ->Args({50, 0})
    ->Args({50, 1})
    ->Args({100, 1})
    ->Args({100, 2})
    ->Unit(benchmark::kMillisecond);

// One SgbmCorrespondence for all 32 directions, as one worker would run them: every call has a
// new geometry, so the rectification maps are rebuilt each time (part of the figure).
void BM_SgbmCorrespondence32(benchmark::State& state) {
  cv::setNumThreads(1);
  const config::Rig rig = *config::default_rig();
  const double scale = scale_of(state);
  const std::vector<cv::Mat> rectified = rectified_frames(rig, scale);
  const Intrinsics ideal = scaled_intrinsics(rig.ideal, scale);
  pipeline::SgbmCorrespondence sgbm;
  cv::Mat field;
  const std::size_t n = rig.cameras.size();
  for (auto _ : state) {
    for (std::size_t i = 0; i < n; ++i) {
      const std::size_t j = (i + 1) % n;
      const double ai = deg_to_rad(rig.cameras[i].alpha_deg);
      const double aj = deg_to_rad(rig.cameras[j].alpha_deg);
      (void)sgbm.compute(rectified[i], rectified[j], ideal, rig.radius_m, ai, aj, field);
      (void)sgbm.compute(rectified[j], rectified[i], ideal, rig.radius_m, aj, ai, field);
    }
  }
  state.counters["scale"] = scale;
}
BENCHMARK(BM_SgbmCorrespondence32)->Arg(25)->Arg(50)->Unit(benchmark::kMillisecond);

}  // namespace
