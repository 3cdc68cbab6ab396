// The clock offset estimator of a free-running camera, on a drifting clock with jitter.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
#include <random>

#include <gtest/gtest.h>

#include "omnicap/pipeline/clock_offset.h"

namespace omnicap::pipeline {
namespace {

/// The worst error, after the first 100 frames, of the estimator's mapping of `frames` frames
/// `period_ns` apart from a device clock `ppm` off (arbitrary epoch) with a latency of 0.3..2.3 ms,
/// jittered, plus `extra_latency_ns(i)`: the mapping should be the true exposure time plus the
/// smallest latency, within the jitter.
std::int64_t worst_error(double ppm, int frames, std::int64_t period_ns, unsigned seed,
                         const std::function<std::int64_t(int)>& extra_latency_ns) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<std::int64_t> latency(300'000, 2'300'000);
  ClockOffsetEstimator est;
  std::int64_t worst = 0;
  for (int i = 0; i < frames; ++i) {
    const std::int64_t true_ns = 1'000'000'000 + i * period_ns;
    const auto device =
        static_cast<std::int64_t>(static_cast<double>(true_ns) * (1 + ppm * 1e-6)) + 777'000;
    const std::int64_t host = true_ns + latency(rng) + extra_latency_ns(i);
    const std::int64_t mapped = est.update(device, host);
    if (i > 100) worst = std::max(worst, std::abs(mapped - (true_ns + 300'000)));
  }
  return worst;
}

TEST(ClockOffsetEstimator, TracksADriftingClockThroughJitter) {
  for (double ppm : {200.0, -200.0}) {
    EXPECT_LT(worst_error(ppm, 3000, 33'333'333, 3, [](int) { return 0; }), 1'000'000)
        << ppm << " ppm";
  }
}

// A host busy for a while delivers a stretch of frames 30 ms late: the estimate stays with the
// prompt frames (one that rose by a 64th of the lateness per frame would end the stretch
// milliseconds off, and map the frames after it that far off until a prompt one came). A clock
// 500 ppm slow, half the rise allowed, is still tracked.
TEST(ClockOffsetEstimator, AStretchOfLateFramesDoesNotLiftTheEstimate) {
  for (double ppm : {0.0, -500.0}) {
    const auto late = [](int i) -> std::int64_t { return i >= 200 && i < 230 ? 30'000'000 : 0; };
    EXPECT_LT(worst_error(ppm, 600, 10'000'000, 5, late), 1'000'000) << ppm << " ppm";  // 100 fps
  }
}

}  // namespace
}  // namespace omnicap::pipeline
