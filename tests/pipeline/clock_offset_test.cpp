// The clock offset estimator of a free-running camera, on a drifting clock with jitter.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>

#include <gtest/gtest.h>

#include "omnicap/pipeline/clock_offset.h"

namespace omnicap::pipeline {
namespace {

TEST(ClockOffsetEstimator, TracksADriftingClockThroughJitter) {
  // Device clock: 200 ppm fast, arbitrary epoch; latency 0.3..2.3 ms, jittered.
  std::mt19937 rng(3);
  std::uniform_int_distribution<std::int64_t> latency(300'000, 2'300'000);
  for (double ppm : {200.0, -200.0}) {
    ClockOffsetEstimator est;
    std::int64_t worst = 0;
    for (int i = 0; i < 3000; ++i) {
      const std::int64_t true_ns = 1'000'000'000 + i * 33'333'333LL;
      const auto device =
          static_cast<std::int64_t>(static_cast<double>(true_ns) * (1 + ppm * 1e-6)) + 777'000;
      const std::int64_t host = true_ns + latency(rng);
      const std::int64_t mapped = est.update(device, host);
      // mapped should be the true exposure time plus the smallest latency, within the jitter
      if (i > 100) worst = std::max(worst, std::abs(mapped - (true_ns + 300'000)));
    }
    EXPECT_LT(worst, 1'000'000) << ppm << " ppm";
  }
}

// A host busy for a while delivers a stretch of frames 30 ms late: the estimate stays with the
// prompt frames (it rose by a 64th of the lateness per frame, 9 ms over the stretch, and the
// frames after it were mapped that far off until a prompt one came). A clock 500 ppm slow, half
// the rise allowed, is still tracked.
TEST(ClockOffsetEstimator, AStretchOfLateFramesDoesNotLiftTheEstimate) {
  std::mt19937 rng(5);
  std::uniform_int_distribution<std::int64_t> latency(300'000, 2'300'000);
  for (double ppm : {0.0, -500.0}) {
    ClockOffsetEstimator est;
    std::int64_t worst = 0;
    for (int i = 0; i < 600; ++i) {
      const std::int64_t true_ns = 1'000'000'000 + i * 10'000'000LL;  // 100 fps
      const auto device =
          static_cast<std::int64_t>(static_cast<double>(true_ns) * (1 + ppm * 1e-6)) + 555'000;
      const bool late = i >= 200 && i < 230;
      const std::int64_t host = true_ns + latency(rng) + (late ? 30'000'000 : 0);
      const std::int64_t mapped = est.update(device, host);
      if (i > 100) worst = std::max(worst, std::abs(mapped - (true_ns + 300'000)));
    }
    EXPECT_LT(worst, 1'000'000) << ppm << " ppm";
  }
}

}  // namespace
}  // namespace omnicap::pipeline
