// Huang Sec. 3 (spatial sampling of a symmetric panorama pair) against brute force: the rays of
// both panoramas are built explicitly (long double), intersected, and the distances between the
// intersection points measured; and against the paper's own numbers (W = 5000, R = 0.1 m,
// omega = 45 degrees, f = 35 mm, mu = 0.01 mm).

#include "omnicap/core/spatial_sampling.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <set>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "omnicap/core/ring_camera.h"
#include "support/long_geometry.h"
#include "support/random.h"

namespace omnicap {
namespace {

using test::kPiL;
using test::LD;
using test::LineRay;
using test::M3;
using test::turn_about_y;
using test::V3;

// The symmetric pair as two rotating line cameras on one turntable: column c has its optical
// centre at R along Z turned by c gamma; the right camera's axis is Z turned by c gamma + omega,
// the left one's by c gamma - omega; image row j (pixels of size mu) sees f * axis + j mu Y.
struct SymmetricRig {
  LD radius = 1;
  LD omega = 0;
  int width = 1;
  LD focal = 1;
  LD pixel = 0;

  LD angle(LD column) const { return 2 * kPiL * column / width; }
  V3 centre(int c) const { return turn_about_y(angle(c), V3(0, 0, radius)); }
  LineRay right(int c, LD row) const {
    const V3 axis = turn_about_y(angle(c) + omega, V3::UnitZ());
    return {centre(c), (focal * axis + row * pixel * V3::UnitY()).normalized()};
  }
  LineRay left(int c, LD row) const {
    const V3 axis = turn_about_y(angle(c) - omega, V3::UnitZ());
    return {centre(c), (focal * axis + row * pixel * V3::UnitY()).normalized()};
  }
};

using Meeting = test::RayApproach;

// Closest approach of two rays; parallel when their directions are within 1e-10 rad (the double
// omega of the pair is known to 1e-16 only, so exactly parallel rays come out nearly so).
Meeting intersect(const LineRay& a, const LineRay& b) {
  return test::closest_approach(a, b, 1e-10L);
}

// Sample (i, j, k) is where the right ray of column c meets the left ray of column c + k.
Meeting sample(const SymmetricRig& rig, int c, int k, LD row) {
  return intersect(rig.right(c, row), rig.left(c + k, row));
}

struct MaxError {
  double value = 0;
  void add(double e) { value = std::max(value, e); }
};

double relative(LD value, LD expected) {
  return double(std::abs(value - expected) / std::max<LD>(std::abs(expected), 1e-300L));
}

TEST(SpatialSampling, LayersMatchBruteForce) {
  test::Random rnd(707);
  // Raw relative errors, and the same divided by the conditioning of sin(omega - k gamma / 2)
  // near k_max (q / (q - k), q = 2 omega / gamma): omega in double is known to 1e-16 only.
  MaxError depth_error, ray_error, g_error, h_error, u_error, conditioned, gap;
  int layers = 0, u_layers = 0;
  for (int trial = 0; trial < 2000; ++trial) {
    const int width = rnd.integer(8, 20000);
    const double omega = trial % 10 == 0 ? kPi / 2 : rnd.uniform(0.001, kPi - 0.001);
    const double radius = rnd.uniform(0.01, 10);
    const SensorScale scale{rnd.uniform(1, 100), rnd.uniform(1e-3, 0.1)};
    const auto pair = SymmetricPair::make(width, rnd.integer(1, 5000), radius, omega, scale);
    ASSERT_TRUE(pair.has_value()) << pair.error().message();
    EXPECT_EQ(pair->sampling_case(),
              omega <= kPi / 2 ? SamplingCase::outward : SamplingCase::inward);
    const int kmax = pair->k_max();
    if (kmax < 1) continue;
    const SymmetricRig rig{radius, omega, width, scale.focal, scale.pixel};
    const double q = omega * width / kPi;
    for (const int k : {1, kmax, std::max(1, kmax - 2), rnd.integer(1, kmax)}) {
      const DepthLayer layer = pair->layer(k);
      const int c = rnd.integer(0, width - 1);
      const LD row = rnd.integer(-500, 500);
      const Meeting m = sample(rig, c, k, 0);
      if (!layer.valid) {
        // Only a layer of parallel or collinear rays may be missing.
        EXPECT_TRUE(m.parallel) << "W " << width << " omega " << omega << " k " << k;
        continue;
      }
      ASSERT_TRUE(m.meets()) << "W " << width << " omega " << omega << " k " << k;
      // sin(omega - k gamma / 2) = sin((q - k) gamma / 2) carries omega's rounding amplified by
      // q / (q - k), for the deepest layer involved (k + 2 for U_k).
      auto conditioning = [&](int deepest) { return 1 + q / std::max(q - deepest, 1e-9); };
      auto check = [&](MaxError& raw, double value, LD expected, int deepest) {
        const double e = relative(value, expected);
        raw.add(e);
        conditioned.add(e / conditioning(deepest));
      };
      const LD depth = std::hypot(m.point.x(), m.point.z());
      check(depth_error, layer.depth, depth, k);
      check(ray_error, layer.ray_distance, (m.point - rig.centre(c)).norm(), k);
      // Horizontally adjacent (i + 2, j, k), at any row j.
      const Meeting at_row = sample(rig, c, k, row);
      const Meeting next = sample(rig, c + 1, k, row);
      ASSERT_TRUE(at_row.meets() && next.meets());
      gap.add(double(at_row.gap / (radius + depth)));  // Cor. 2.3: row j meets row j
      check(g_error, layer.horizontal, (next.point - at_row.point).norm(), k);
      // Vertically adjacent (i, j + 1, k).
      const Meeting above = sample(rig, c, k, row + 1);
      ASSERT_TRUE(above.meets());
      ASSERT_TRUE(layer.vertical.has_value());
      check(h_error, *layer.vertical, (above.point - at_row.point).norm(), k);
      // Depth-adjacent (i, j, k + 2): right column c - 1, left column c + k + 1. U_k is a
      // difference of depths: near an inward pair's tangent point it is small, and the brute force
      // measures it to long double's rounding of the depth.
      const Meeting deeper = sample(rig, c - 1, k + 2, 0);
      if (layer.depth_step) {
        ASSERT_TRUE(deeper.meets());
        const LD step = (deeper.point - m.point).norm();
        u_error.add(relative(*layer.depth_step, step));
        conditioned.add(double(std::abs(*layer.depth_step - step) / (step + 1e-12L * depth) /
                               conditioning(k + 2)));
        ++u_layers;
      } else {
        EXPECT_TRUE(k + 2 > kmax || !pair->layer(k + 2).valid) << "k " << k;
      }
      ++layers;
    }
  }
  std::printf(
      "[ Huang ] layers vs brute force: largest relative error D_k %.3g, S_k %.3g, G_k %.3g, "
      "H_k %.3g, U_k %.3g (%.3g relative to their conditioning; %d layers, %d with U_k); rows "
      "meet to %.3g\n",
      depth_error.value, ray_error.value, g_error.value, h_error.value, u_error.value,
      conditioned.value, layers, u_layers, gap.value);
  EXPECT_GT(layers, 6000);
  EXPECT_GT(u_layers, 4000);
  EXPECT_LT(conditioned.value, 1e-10);
  EXPECT_LT(gap.value, 1e-15);
}

// k_max and Theorem 3.1 by counting: every pair of a right and a left horizontal ray that meet in
// front of both is a sample (times H rows, which meet row by row).
TEST(SpatialSampling, ResolutionCountsTheRayIntersections) {
  test::Random rnd(808);
  int integer_quotients = 0, collinear_layers = 0;
  for (int trial = 0; trial < 80; ++trial) {
    const int width = rnd.integer(6, 120);
    const int height = rnd.integer(1, 9);
    // Every third one at a whole number of half angular units (2 omega / gamma an integer).
    const double omega = trial % 3 == 0 ? deg_to_rad(180.0 * rnd.integer(1, width - 1) / width)
                                        : rnd.uniform(0.01, kPi - 0.01);
    const auto pair = SymmetricPair::make(width, height, 1.5, omega);
    ASSERT_TRUE(pair.has_value());
    const SymmetricRig rig{1.5, omega, width, 1, 1};
    std::int64_t meetings = 0;
    std::set<int> offsets;
    int parallel_offsets = 0;
    for (int c = 0; c < width; ++c) {
      for (int k = 0; k < width; ++k) {
        const Meeting m = sample(rig, c, k, 0);
        if (m.parallel && c == 0) ++parallel_offsets;
        if (!m.meets() || m.parallel) continue;
        ++meetings;
        offsets.insert(k);
      }
    }
    const int kmax = pair->k_max();
    EXPECT_EQ(kmax, int(std::floor(omega * width / kPi + 1e-9))) << "W " << width;
    // The offsets that meet are exactly 1 .. k_max, less the parallel one at k_max.
    std::set<int> expected;
    for (int k = 1; k <= kmax; ++k) {
      if (pair->layer(k).valid) {
        expected.insert(k);
      } else if (k < kmax) {
        ++collinear_layers;  // an inward layer whose two rays share a segment
        EXPECT_THAT(pair->layer(k).reason, ::testing::HasSubstr("one line"));
      }
    }
    EXPECT_EQ(offsets, expected) << "W " << width << " omega " << rad_to_deg(omega) << " kmax "
                                 << kmax << " trial " << trial;
    EXPECT_EQ(meetings * height, pair->finite_resolution());
    EXPECT_EQ(pair->resolution(), std::int64_t{width} * height * kmax);  // Theorem 3.1
    if (pair->finite_resolution() < pair->resolution()) {
      ++integer_quotients;
      EXPECT_GE(parallel_offsets, 1);
    }
  }
  EXPECT_GT(integer_quotients, 15);
  EXPECT_GT(collinear_layers, 3);
}

TEST(SpatialSampling, SampleFreeRadiusMatchesTheRays) {
  test::Random rnd(909);
  for (int trial = 0; trial < 300; ++trial) {
    const int width = rnd.integer(50, 5000);
    const double omega = rnd.uniform(0.01, kPi - 0.01);
    const double radius = rnd.uniform(0.1, 5);
    const auto pair = SymmetricPair::make(width, 100, radius, omega);
    ASSERT_TRUE(pair.has_value());
    const auto free_radius = pair->sample_free_radius();
    ASSERT_TRUE(free_radius.has_value());
    // The closest any (horizontal) half-line of either camera comes to O.
    const SymmetricRig rig{radius, omega, width, 1, 1};
    LD closest = 1e300L;
    for (int c = 0; c < width; c += std::max(1, width / 50)) {
      for (const LineRay& r : {rig.right(c, 0), rig.left(c, 0)}) {
        const LD t = std::max<LD>(0, -r.origin.dot(r.direction));
        closest = std::min(closest, (r.origin + t * r.direction).norm());
      }
    }
    EXPECT_NEAR(*free_radius, double(closest), 1e-12 * radius) << "omega " << omega;
    // No sample inside it, and (inward) samples as close as the angular unit allows.
    double nearest = 1e300;
    for (int k = 1; k <= pair->k_max(); ++k) {
      const DepthLayer layer = pair->layer(k);
      if (layer.valid) nearest = std::min(nearest, layer.depth);
    }
    EXPECT_GE(nearest, *free_radius * (1 - 1e-12));
    if (pair->sampling_case() == SamplingCase::inward && pair->k_max() > 4) {
      EXPECT_LE(nearest, *free_radius / std::cos(pair->angular_unit()));
    }
  }
}

// Sec. 3.3's depth forms G(D), H(D), U(D) against the layer forms, which brute force checked:
// they hold past the point where the rays touch the inner surface (all of an outward pair); before
// it (inward layers still approaching O) Huang's H(D) and U(D) take the wrong root.
TEST(SpatialSampling, DepthFormsHoldPastTheTangentPoint) {
  test::Random rnd(1010);
  MaxError error;
  int checked = 0, before_tangent = 0;
  for (int trial = 0; trial < 500; ++trial) {
    const int width = rnd.integer(20, 20000);
    const double omega = rnd.uniform(0.01, kPi - 0.01);
    const auto pair =
        SymmetricPair::make(width, 10, rnd.uniform(0.1, 3), omega,
                            SensorScale{rnd.uniform(5, 50), rnd.uniform(0.001, 0.01)});
    ASSERT_TRUE(pair.has_value());
    for (int i = 0; i < 6 && pair->k_max() > 0; ++i) {
      const int k = rnd.integer(1, pair->k_max());
      const DepthLayer layer = pair->layer(k);
      if (!layer.valid) continue;
      const auto forms = pair->distances_at_depth(layer.depth);
      ASSERT_TRUE(forms.horizontal.has_value());
      error.add(relative(*forms.horizontal, layer.horizontal));
      const bool past_tangent = omega - k * pair->angular_unit() / 2 <= kPi / 2;
      if (past_tangent) {
        ASSERT_TRUE(forms.vertical.has_value());
        error.add(relative(*forms.vertical, *layer.vertical));
        EXPECT_EQ(forms.depth_step.has_value(), layer.depth_step.has_value()) << "k " << k;
        // U(D) = D R sin w / (...) - D cancels where U_k << D_k: error relative to U_k + 1e-12 D_k.
        if (forms.depth_step && layer.depth_step)
          error.add(std::abs(*forms.depth_step - *layer.depth_step) /
                    (*layer.depth_step + 1e-12 * layer.depth));
        ++checked;
      } else if (layer.depth > pair->off_axis() * std::sin(omega) * 1.01) {
        ++before_tangent;
        EXPECT_GT(relative(*forms.vertical, *layer.vertical), 1e-6);
      }
    }
  }
  std::printf(
      "[ Huang ] depth forms G(D), H(D), U(D) vs layer forms: largest relative error %.3g "
      "(%d layers; %d inward layers before the tangent point where H(D) does not hold)\n",
      error.value, checked, before_tangent);
  EXPECT_GT(checked, 1000);
  EXPECT_GT(before_tangent, 50);
  EXPECT_LT(error.value, 1e-6);
}

// The paper's example (Sec. 3.3.2-3.3.4): W = 5000, R = 0.1 m, omega = 45 degrees, f = 35 mm,
// mu = 0.01 mm.
TEST(SpatialSampling, ReproducesThePapersNumbers) {
  const auto pair =
      SymmetricPair::make(5000, 2500, 0.1, deg_to_rad(45), SensorScale{0.035, 0.00001});
  ASSERT_TRUE(pair.has_value());
  EXPECT_NEAR(rad_to_deg(pair->angular_unit()), 0.072, 1e-15);  // gamma = 360 / 5000
  EXPECT_EQ(pair->sampling_case(), SamplingCase::outward);
  EXPECT_EQ(pair->k_max(), 1250);  // "The number of depth layers is equal to 1,250"
  EXPECT_EQ(pair->resolution(), std::int64_t{5000} * 2500 * 1250);  // Theorem 3.1
  // Layer 1250 is where the rays are parallel: no sample at a finite depth.
  EXPECT_FALSE(pair->layer(1250).valid);
  EXPECT_FALSE(pair->layer(1251).valid);
  EXPECT_EQ(pair->finite_resolution(), std::int64_t{5000} * 2500 * 1249);
  EXPECT_NEAR(*pair->sample_free_radius(), 0.1, 1e-17);

  // Brute force for the last layers.
  const SymmetricRig rig{0.1L, deg_to_rad(45), 5000, 0.035L, 0.00001L};
  for (const int k : {1, 600, 1200, 1248, 1249}) {
    const Meeting m = sample(rig, 17, k, 0);
    ASSERT_TRUE(m.meets());
    EXPECT_NEAR(pair->layer(k).depth, double(std::hypot(m.point.x(), m.point.z())),
                1e-11 * pair->layer(k).depth);
  }
  EXPECT_TRUE(sample(rig, 17, 1250, 0).parallel);

  // Fig. 3.12: "G_k very small for k < 1200", "the maximum value of G_k is less than 7 cm, and
  // there is no sample anymore if the distance D_k is greater than 60 m (approximately)". The
  // figures stop at k = 1248 ("we do not include G_k for k = 1249 or 1250"); there G_1248 =
  // R sin(omega) / cos(gamma / 2) = 7.07 cm at D_1248 = 56.3 m. The text's "less than 7 cm" is
  // rounded: G_k < 7 cm holds up to k = 1247 (4.7 cm).
  double g_max = 0, d_max = 0;
  for (int k = 1; k <= 1248; ++k) {
    const DepthLayer layer = pair->layer(k);
    ASSERT_TRUE(layer.valid) << k;
    g_max = std::max(g_max, layer.horizontal);
    d_max = std::max(d_max, layer.depth);
    if (k < 1200) {
      EXPECT_LT(layer.horizontal, 0.003) << k;
    }
    if (k <= 1247) {
      EXPECT_LT(layer.horizontal, 0.07) << k;
    }
    // Fig. 3.13: "vertical sample distances are always smaller than horizontal sample distances".
    EXPECT_LT(*layer.vertical, layer.horizontal) << k;
    // U_k grows with depth (Fig. 3.14).
    if (layer.depth_step && k > 1) {
      EXPECT_GT(*layer.depth_step, *pair->layer(k - 1).depth_step);
    }
  }
  EXPECT_NEAR(g_max, 0.1 * std::sin(kPi / 4) / std::cos(deg_to_rad(0.036)), 1e-15);
  EXPECT_GT(g_max, 0.07);
  EXPECT_LT(g_max, 0.0708);
  EXPECT_GT(d_max, 55);
  EXPECT_LT(d_max, 60);
  // The sample the figures leave out: layer 1249 at R sin(omega) / sin(gamma / 2) = 112.5 m.
  EXPECT_NEAR(pair->layer(1249).depth, 0.1 * std::sin(kPi / 4) / std::sin(deg_to_rad(0.036)), 1e-9);
  std::printf(
      "[ Huang ] paper example: gamma = %.3f deg, k_max = %d, max G_k (k <= 1248) = %.4f m "
      "at D = %.2f m, D_1249 = %.1f m, layer 1250 at infinity\n",
      rad_to_deg(pair->angular_unit()), pair->k_max(), g_max, d_max, pair->layer(1249).depth);
}

// omega = 0 or 180 degrees (Prop. 3.1), R = 0, one column, nearly parallel rays and bad input:
// honest answers, never inf or NaN.
TEST(SpatialSampling, HardCasesAreAnsweredHonestly) {
  for (const double omega : {0.0, kPi, deg_to_rad(180)}) {
    const auto pair = SymmetricPair::make(5000, 100, 0.1, omega);
    ASSERT_TRUE(pair.has_value());
    EXPECT_EQ(pair->k_max(), 0);
    EXPECT_EQ(pair->resolution(), 0);
    EXPECT_EQ(pair->finite_resolution(), 0);
    EXPECT_FALSE(pair->sample_free_radius().has_value());
    ASSERT_TRUE(pair->no_samples_reason().has_value());
    EXPECT_NE(pair->no_samples_reason()->find("Prop. 3.1"), std::string::npos);
    EXPECT_FALSE(pair->layer(1).valid);
    EXPECT_FALSE(pair->layer(1).reason.empty());
  }
  EXPECT_EQ(SymmetricPair::make(5000, 1, 1, kPi)->sampling_case(), SamplingCase::inward);
  EXPECT_EQ(SymmetricPair::make(5000, 1, 1, 0)->sampling_case(), SamplingCase::outward);

  // R = 0: a single centre; every ray meets every other there only.
  const auto single = SymmetricPair::make(360, 10, 0, deg_to_rad(30));
  ASSERT_TRUE(single.has_value());
  EXPECT_EQ(single->k_max(), 60);
  EXPECT_EQ(single->resolution(), 360 * 10 * 60);  // Theorem 3.1 counts index triples
  EXPECT_EQ(single->finite_resolution(), 0);
  EXPECT_FALSE(single->sample_free_radius().has_value());
  EXPECT_FALSE(single->layer(10).valid);
  EXPECT_NE(single->no_samples_reason()->find("R = 0"), std::string::npos);

  // Below half an angular unit: no two rays meet.
  const auto tiny = SymmetricPair::make(360, 10, 1, deg_to_rad(0.4));
  EXPECT_EQ(tiny->k_max(), 0);
  EXPECT_TRUE(tiny->no_samples_reason().has_value());
  // One column: W = 1, gamma = 360 degrees.
  const auto one = SymmetricPair::make(1, 1, 1, deg_to_rad(170));
  EXPECT_EQ(one->k_max(), 0);

  // Nearly parallel rays: 2 omega / gamma just above an integer; layer k_max is far but finite,
  // and brute force agrees.
  for (const double above : {1e-3, 1e-6, 1e-9}) {
    const int width = 1000;
    const double omega = (250 + above) * kPi / width;
    const auto pair = SymmetricPair::make(width, 10, 1, omega);
    ASSERT_TRUE(pair.has_value());
    ASSERT_EQ(pair->k_max(), 250);
    const DepthLayer last = pair->layer(250);
    ASSERT_TRUE(last.valid);
    EXPECT_TRUE(std::isfinite(last.depth) && std::isfinite(last.horizontal));
    EXPECT_FALSE(last.depth_step.has_value());
    EXPECT_FALSE(pair->layer(249).depth_step.has_value());
    const SymmetricRig rig{1, omega, width, 1, 1};
    const Meeting m = sample(rig, 3, 250, 0);
    if (!m.parallel) {
      ASSERT_TRUE(m.meets());
      EXPECT_NEAR(last.depth, double(std::hypot(m.point.x(), m.point.z())),
                  1e-15 * width / above * last.depth);
    }
  }
  // Every layer of random pairs: finite numbers or valid = false.
  test::Random rnd(1111);
  for (int trial = 0; trial < 200; ++trial) {
    const int width = rnd.integer(1, 3000);
    const double omega =
        trial % 4 == 0 ? kPi * rnd.integer(0, 2 * width) / (2 * width) : rnd.uniform(0, kPi);
    const auto pair =
        SymmetricPair::make(width, 3, rnd.uniform(0, 2), std::min(omega, kPi), SensorScale{1, 1});
    ASSERT_TRUE(pair.has_value());
    for (int k = -1; k <= pair->k_max() + 2; ++k) {
      const DepthLayer layer = pair->layer(k);
      if (!layer.valid) {
        EXPECT_FALSE(layer.reason.empty());
        continue;
      }
      EXPECT_TRUE(std::isfinite(layer.depth) && layer.depth > 0);
      EXPECT_TRUE(std::isfinite(layer.horizontal) && std::isfinite(*layer.vertical));
      if (layer.depth_step) {
        EXPECT_TRUE(std::isfinite(*layer.depth_step) && *layer.depth_step >= 0);
      }
    }
  }

  EXPECT_EQ(SymmetricPair::make(0, 10, 1, 1).error().where, "width");
  EXPECT_EQ(SymmetricPair::make(10, 0, 1, 1).error().where, "height");
  EXPECT_EQ(SymmetricPair::make(10, 10, -1, 1).error().where, "radius");
  EXPECT_EQ(SymmetricPair::make(10, 10, NAN, 1).error().where, "radius");
  EXPECT_EQ(SymmetricPair::make(10, 10, 1, deg_to_rad(181)).error().where, "omega");
  EXPECT_EQ(SymmetricPair::make(10, 10, 1, -0.1).error().where, "omega");
  EXPECT_EQ(SymmetricPair::make(10, 10, 1, 1, SensorScale{0, 1}).error().where, "focal");
  EXPECT_EQ(SymmetricPair::make(10, 10, 1, 1, SensorScale{1, -1}).error().where, "pixel");
}

}  // namespace
}  // namespace omnicap
