// Schroers Eq. 17 (minimum visible depth) against brute force: place points at a distance from
// the centre and count the ideal ring cameras whose horizontal field of view contains them.

#include "omnicap/core/coverage.h"

#include <cmath>

#include <gtest/gtest.h>

#include "omnicap/core/ring_camera.h"
#include "support/random.h"

namespace omnicap {
namespace {

// The fewest cameras (of n ideal ones) that see any point on the circle of radius distance around
// O in the ring plane, over a fine sweep of azimuths.
int fewest_cameras_seeing(int n, double radius, double hfov, double distance) {
  int fewest = n;
  constexpr int kSteps = 20000;
  for (int s = 0; s < kSteps; ++s) {
    const double theta = kTwoPi * s / kSteps;
    const Eigen::Vector3d point = distance * ring_outward(theta);
    int seeing = 0;
    for (int i = 0; i < n; ++i) {
      const Eigen::Vector3d x_cam = ideal_cam_from_world(kTwoPi * i / n, radius).apply(point);
      if (x_cam.z() > 0 && std::abs(std::atan2(x_cam.x(), x_cam.z())) <= hfov / 2) ++seeing;
    }
    fewest = std::min(fewest, seeing);
  }
  return fewest;
}

TEST(Coverage, HorizontalFovCoversPixelEdges) {
  const Intrinsics sim16{1024, 1024, 512 / std::tan(deg_to_rad(40)), 1, 511.5, 511.5};
  EXPECT_NEAR(rad_to_deg(horizontal_fov(sim16)), 80.0, 1e-12);
  const Intrinsics off_centre{100, 100, 50, 50, 20, 50};
  EXPECT_NEAR(horizontal_fov(off_centre), std::atan(20.5 / 50) + std::atan(79.5 / 50), 1e-15);
}

TEST(Coverage, MinimumDepthMatchesBruteForce) {
  test::Random rnd(31);
  int with_coverage = 0;
  for (int trial = 0; trial < 40; ++trial) {
    const int n = rnd.integer(5, 24);  // 4 cameras would need more than 180 degrees
    const double radius = rnd.uniform(0.05, 1.0);
    const double hfov =
        rnd.uniform(2 * kTwoPi / n + 0.05, std::min(kPi - 0.05, 2 * kTwoPi / n + 1.5));
    const auto coverage = minimum_visible_depth(n, radius, hfov);
    ASSERT_TRUE(coverage.has_value());
    ASSERT_TRUE(coverage->stereo_coverage);
    const double d = *coverage->min_depth_from_center_m;
    EXPECT_NEAR(*coverage->min_depth_from_ring_m, d - radius, 1e-15);
    EXPECT_GE(fewest_cameras_seeing(n, radius, hfov, d * (1 + 1e-6)), 2)
        << "n=" << n << " r=" << radius << " hfov=" << hfov;
    EXPECT_LT(fewest_cameras_seeing(n, radius, hfov, d * (1 - 1e-3)), 2)
        << "n=" << n << " r=" << radius << " hfov=" << hfov;
    ++with_coverage;
  }
  EXPECT_EQ(with_coverage, 40);
}

TEST(Coverage, Sim16Figures) {
  const auto c = minimum_visible_depth(16, 0.20, deg_to_rad(80));
  ASSERT_TRUE(c.has_value());
  // r sin 40 / sin(40 - 22.5) = 0.2 * 0.642788 / 0.300706.
  EXPECT_NEAR(*c->min_depth_from_center_m, 0.42751, 1e-5);
}

TEST(Coverage, NoCoverageWhenHalfFovDoesNotExceedTheSpacing) {
  for (const double hfov_deg : {45.0, 44.0, 10.0}) {  // n = 16: theta = 22.5 degrees
    const auto c = minimum_visible_depth(16, 0.2, deg_to_rad(hfov_deg));
    ASSERT_TRUE(c.has_value());
    EXPECT_FALSE(c->stereo_coverage);
    EXPECT_FALSE(c->min_depth_from_center_m.has_value());
    EXPECT_FALSE(c->min_depth_from_ring_m.has_value());
  }
  // Brute force agrees: even very far away some direction is seen by one camera only.
  EXPECT_LT(fewest_cameras_seeing(16, 0.2, deg_to_rad(44.0), 1e6), 2);
}

TEST(Coverage, SingleCentreAndBadInput) {
  const auto centre = minimum_visible_depth(8, 0.0, deg_to_rad(120));
  ASSERT_TRUE(centre.has_value());
  EXPECT_EQ(*centre->min_depth_from_center_m, 0.0);
  EXPECT_FALSE(minimum_visible_depth(1, 0.2, 1.0).has_value());
  EXPECT_FALSE(minimum_visible_depth(8, -0.1, 1.0).has_value());
  EXPECT_FALSE(minimum_visible_depth(8, std::nan(""), 1.0).has_value());
  EXPECT_FALSE(minimum_visible_depth(8, 0.2, kPi).has_value());
  EXPECT_FALSE(minimum_visible_depth(8, 0.2, 0.0).has_value());
  const auto bad = minimum_visible_depth(8, 0.2, deg_to_rad(200));
  ASSERT_FALSE(bad.has_value());
  EXPECT_EQ(bad.error().where, "hfov");
}

}  // namespace
}  // namespace omnicap
