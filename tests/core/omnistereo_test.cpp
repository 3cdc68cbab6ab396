// Schroers et al. Sec. 5 against brute force: slice projection (Eq. 13-16) against a scan over
// ring angles, parallax (Fig. 5) against projecting both eyes, and the phi-space interpolation
// error (Sec. 5.4) against the exact cylinder interpolation phi_d of Eq. 6.

#include "omnicap/core/omnistereo.h"

#include <cmath>
#include <cstdio>

#include <gtest/gtest.h>

#include "omnicap/core/coverage.h"
#include "omnicap/core/ring_camera.h"
#include "support/random.h"

namespace omnicap {
namespace {

const Intrinsics kSim16{1024, 1024, 610.1778394082355, 610.1778394082355, 511.5, 511.5};
constexpr double kRadius = 0.20;

// Column (x) of world point X in the ideal camera at ring angle alpha, in long double, and its
// depth z_cam.
struct LongProjection {
  long double u, v, z;
};
LongProjection project_long(const Intrinsics& k, long double r, long double alpha,
                            const Eigen::Vector3d& X) {
  const long double s = std::sin(alpha), c = std::cos(alpha);
  const long double xc = -s * X.x() - c * X.z(), yc = X.y(), zc = c * X.x() - s * X.z() - r;
  return {k.fx * xc / zc + k.cx, k.fy * yc / zc + k.cy, zc};
}

// Every ring angle at which column u sees X in front of the camera, by scanning alpha and
// bisecting each sign change of the column residual (long double).
std::vector<long double> brute_force_ring_angles(const Intrinsics& k, double r, double u,
                                                 const Eigen::Vector3d& X) {
  std::vector<long double> found;
  constexpr int kSteps = 2000;
  auto residual = [&](long double a) {
    const LongProjection p = project_long(k, r, a, X);
    return p.z > 0 ? p.u - u : std::nanl("");
  };
  const long double two_pi = 2 * 3.141592653589793238462643383279L;
  for (int i = 0; i < kSteps; ++i) {
    long double a0 = two_pi * i / kSteps, a1 = two_pi * (i + 1) / kSteps;
    long double f0 = residual(a0), f1 = residual(a1);
    if (std::isnan(f0) || std::isnan(f1) || (f0 > 0) == (f1 > 0)) continue;
    // A sign change through a pole (z -> 0) is not a root: the column diverges there.
    if (std::abs(f0) > 1e4 || std::abs(f1) > 1e4) continue;
    for (int it = 0; it < 80; ++it) {  // 2 pi / 2000 / 2^80: below long double's ulp
      const long double m = (a0 + a1) / 2, fm = residual(m);
      if ((fm > 0) == (f0 > 0)) {
        a0 = m;
        f0 = fm;
      } else {
        a1 = m;
      }
    }
    found.push_back((a0 + a1) / 2);
  }
  return found;
}

TEST(SchroersProjection, RootsSolveTheRingAngleEquation) {
  test::Random rnd(41);
  for (int i = 0; i < 10000; ++i) {
    const RingAngleEquation e{rnd.uniform(-5, 5), rnd.uniform(-5, 5), rnd.uniform(-8, 8)};
    const RingAngleRoots roots = solve_ring_angles(e);
    if (std::abs(e.c) > std::hypot(e.a, e.b)) {
      ASSERT_EQ(roots.count, 0);
      continue;
    }
    ASSERT_GE(roots.count, 1);
    for (int r = 0; r < roots.count; ++r) {
      ASSERT_GE(roots.alpha[r], 0);
      ASSERT_LT(roots.alpha[r], kTwoPi);
      ASSERT_NEAR(e.a * std::sin(roots.alpha[r]) + e.b * std::cos(roots.alpha[r]), e.c, 1e-12);
    }
  }
  EXPECT_EQ(solve_ring_angles({0, 0, 0}).count, 0);  // every angle: reported, not made up
  EXPECT_EQ(solve_ring_angles({0, 0, 1}).count, 0);
  EXPECT_EQ(solve_ring_angles({3, 4, 5}).count, 1);  // tangent: one double root
  EXPECT_EQ(solve_ring_angles({std::nan(""), 1, 0}).count, 0);
}

TEST(SchroersProjection, MatchesBruteForceRingAngleScan) {
  test::Random rnd(43);
  double worst_alpha = 0, worst_row = 0;
  for (int i = 0; i < 1000; ++i) {
    const Intrinsics k{800,
                       600,
                       rnd.uniform(300, 900),
                       rnd.uniform(300, 900),
                       rnd.uniform(350, 450),
                       rnd.uniform(250, 350)};
    const double r = rnd.uniform(0.05, 1.0);
    const double omega = rnd.uniform(-0.6, 0.6);
    const double azimuth = rnd.uniform(0, kTwoPi);
    const double distance = r * rnd.uniform(1.01, 100);  // horizontal, outside the ring
    const Eigen::Vector3d X(distance * std::cos(azimuth), rnd.uniform(-2, 2) * distance * 0.3,
                            -distance * std::sin(azimuth));
    const SliceProjection p = project_to_slice(k, r, omega, X);
    ASSERT_TRUE(p.point.has_value()) << describe(p.miss);
    const double u = column_of_angle(k, omega);
    const auto brute = brute_force_ring_angles(k, r, u, X);
    ASSERT_EQ(brute.size(), 1u) << "exactly one ring camera sees a point outside the ring";
    const double alpha_error =
        std::abs(wrap_pi(p.point->ring_angle - static_cast<double>(brute[0])));
    worst_alpha = std::max(worst_alpha, alpha_error);
    ASSERT_LT(alpha_error, 1e-9);
    const LongProjection truth = project_long(k, r, brute[0], X);
    const double row = k.cy + (static_cast<double>(truth.v) - k.cy) * std::cos(omega);
    worst_row = std::max(worst_row, std::abs(p.point->row - row) / std::max(1.0, std::abs(row)));
    ASSERT_NEAR(p.point->row, row, 1e-6 * std::max(1.0, std::abs(row)));
    ASSERT_NEAR(p.point->source_pixel.x(), u, 1e-12);
    // The column is the azimuth of the ray that sees it: alpha + omega.
    const int n = slice_size(k).width;
    ASSERT_NEAR(p.point->column,
                slice_column_of_azimuth(wrap_two_pi(p.point->ring_angle + omega), n), 1e-9);
  }
  std::printf(
      "slice projection vs brute force: largest ring-angle error %.3g rad, largest relative row "
      "error %.3g\n",
      worst_alpha, worst_row);
}

TEST(SchroersProjection, PapersSignOfCDoesNotProject) {
  // Eq. 15c prints C = -r (x - cx). With Eq. 2-3 as printed the roots of that equation are rays
  // through the mirrored column; our derivation's +r (x - cx) is the one the scan agrees with.
  const double omega = 0.3;
  const Eigen::Vector3d X(2.0, 0.1, -1.0);
  const double u = column_of_angle(kSim16, omega);
  RingAngleEquation paper = ring_angle_equation(kSim16, kRadius, u, X);
  paper.c = -paper.c;
  const RingAngleRoots roots = solve_ring_angles(paper);
  ASSERT_EQ(roots.count, 2);
  for (int i = 0; i < 2; ++i) {
    const LongProjection p = project_long(kSim16, kRadius, roots.alpha[i], X);
    EXPECT_GT(std::abs(static_cast<double>(p.u) - u), 1.0) << "root " << i;
  }
}

TEST(SchroersProjection, HardCasesAreReportedNotInvented) {
  const double omega = deg_to_rad(9.2);
  const double circle = kRadius * std::sin(omega);
  // Inside the viewing circle: no root.
  auto p = project_to_slice(kSim16, kRadius, omega, {0.5 * circle, 0.3, 0.2 * circle});
  EXPECT_FALSE(p.point.has_value());
  EXPECT_EQ(p.miss, SliceMiss::inside_viewing_circle);
  // Between the viewing circle and the ring: roots exist, but both are behind their cameras.
  p = project_to_slice(kSim16, kRadius, omega, {0.5 * kRadius, 0, 0});
  EXPECT_FALSE(p.point.has_value());
  EXPECT_EQ(p.miss, SliceMiss::behind_cameras);
  // On the axis.
  p = project_to_slice(kSim16, kRadius, omega, {0, 1.0, 0});
  EXPECT_FALSE(p.point.has_value());
  EXPECT_EQ(p.miss, SliceMiss::on_axis);
  p = project_to_slice(kSim16, kRadius, 0.0, {0, 1.0, 0});
  EXPECT_EQ(p.miss, SliceMiss::on_axis);
  p = project_to_slice(kSim16, kRadius, omega, {std::nan(""), 0, 1});
  EXPECT_EQ(p.miss, SliceMiss::not_finite);
  // Just outside the ring, grazing: still found, with a finite row.
  p = project_to_slice(kSim16, kRadius, omega, {kRadius * 1.0001, 0.0, 0.0});
  ASSERT_TRUE(p.point.has_value());
  EXPECT_TRUE(std::isfinite(p.point->row));
  // Points at infinity sit at their azimuth in every slice, across the 0/2 pi seam.
  const int n = slice_size(kSim16).width;
  for (const double theta : {1e-7, kTwoPi - 1e-7, 3.0}) {
    for (const double w : {-0.5, 0.0, 0.5}) {
      const auto far = project_to_slice(kSim16, kRadius, w, 1e9 * ring_outward(theta));
      ASSERT_TRUE(far.point.has_value());
      const double expected = slice_column_of_azimuth(theta, n);
      EXPECT_NEAR(std::remainder(far.point->column - expected, n), 0, 1e-4) << theta << " " << w;
    }
  }
}

TEST(SchroersParallax, MatchesProjectingBothEyes) {
  test::Random rnd(47);
  const double w = *eye_angle(0.064, kRadius);
  const int n = slice_size(kSim16).width;
  double worst = 0;
  for (int i = 0; i < 3000; ++i) {
    const double depth = kRadius * rnd.uniform(1.001, 200);
    const double theta = rnd.uniform(0, kTwoPi);
    const Eigen::Vector3d X = depth * ring_outward(theta);
    const auto left = project_to_slice(kSim16, kRadius, w, X);
    const auto right = project_to_slice(kSim16, kRadius, -w, X);
    ASSERT_TRUE(left.point && right.point);
    const double measured = std::remainder(left.point->column - right.point->column, n);
    const auto predicted = horizontal_parallax_px(depth, kRadius, w, n);
    ASSERT_TRUE(predicted.has_value());
    // Left shows it to the right of its azimuth by asin(r sin w / d), right to the left.
    const double azimuth_column = slice_column_of_azimuth(theta, n);
    ASSERT_NEAR(std::remainder(left.point->column - azimuth_column, n), *predicted / 2, 1e-6);
    worst = std::max(worst, std::abs(measured - *predicted) / *predicted);
    ASSERT_NEAR(measured, *predicted, 1e-6 * std::max(1.0, *predicted));
  }
  std::printf("parallax vs projecting both eyes: largest relative error %.3g\n", worst);
  EXPECT_FALSE(horizontal_parallax_px(kRadius * std::sin(w), kRadius, w, n).has_value());
  EXPECT_FALSE(horizontal_parallax_px(0.0, kRadius, w, n).has_value());
  EXPECT_FALSE(horizontal_parallax_px(INFINITY, kRadius, w, n).has_value());
  EXPECT_NEAR(*horizontal_parallax_px(1e12, kRadius, w, n), 0, 1e-9);
}

// Eq. 6 with the true cylinder radius d: back-project onto the cylinder of horizontal radius d,
// interpolate linearly in (angle, height), project. Exact for a point at that radius, so it checks
// the true trajectory our error is measured against.
Eigen::Vector2d phi_d_interpolate(const Intrinsics& k, double r, double d, double alpha_j,
                                  const Eigen::Vector2d& xi, const Eigen::Vector2d& xj, double t) {
  auto to_cylinder = [&](double alpha, const Eigen::Vector2d& x) {
    const Ray ray = *back_project(k, {}, ideal_cam_from_world(alpha, r), x);
    // |origin + l dir|_horizontal = d: a quadratic in l; the far root lies ahead of the camera.
    const Eigen::Vector2d o(ray.origin.x(), ray.origin.z()),
        v(ray.direction.x(), ray.direction.z());
    const double a = v.squaredNorm(), b = 2 * o.dot(v), c = o.squaredNorm() - d * d;
    const double l = (-b + std::sqrt(b * b - 4 * a * c)) / (2 * a);
    const Eigen::Vector3d p = ray.origin + l * ray.direction;
    // Angle relative to the camera's own ring angle: the rotating-point view of Sec. 4.2.
    return Eigen::Vector2d(wrap_pi(azimuth(p) - alpha), p.y());
  };
  const Eigen::Vector2d ci = to_cylinder(0, xi), cj = to_cylinder(alpha_j, xj);
  const Eigen::Vector2d c = (1 - t) * ci + t * cj;
  const double alpha = t * alpha_j;
  const double theta = alpha + c.x();
  const Eigen::Vector3d p(d * std::cos(theta), c.y(), -d * std::sin(theta));
  return *project_world_point(k, {}, ideal_cam_from_world(alpha, r), p);
}

TEST(SchroersInterpolation, TrueTrajectoryIsTheExactCylinderInterpolation) {
  test::Random rnd(53);
  const Intrinsics k{2000,  2000, 1000 / std::tan(deg_to_rad(50)), 1000 / std::tan(deg_to_rad(50)),
                     999.5, 999.5};
  const double spacing = kTwoPi / 20;
  for (int i = 0; i < 500; ++i) {
    const double d = rnd.uniform(1.0, 20.0);
    const double elevation = rnd.uniform(-0.4, 0.4);
    const double theta = rnd.uniform(0.1, spacing - 0.1);
    const Eigen::Vector3d X(d * std::cos(elevation) * std::cos(theta), d * std::sin(elevation),
                            -d * std::cos(elevation) * std::sin(theta));
    const double horizontal = d * std::cos(elevation);
    const auto xi = project_world_point(k, {}, ideal_cam_from_world(0, kRadius), X);
    const auto xj = project_world_point(k, {}, ideal_cam_from_world(spacing, kRadius), X);
    ASSERT_TRUE(xi && xj);
    const double t = rnd.uniform(0, 1);
    const auto truth = project_world_point(k, {}, ideal_cam_from_world(t * spacing, kRadius), X);
    const Eigen::Vector2d exact = phi_d_interpolate(k, kRadius, horizontal, spacing, *xi, *xj, t);
    ASSERT_LT((exact - *truth).norm(), 1e-7);
  }
}

InterpolationErrorQuery paper_query(int cameras, double hfov_deg, double depth,
                                    double elevation_deg) {
  const double f = 1000 / std::tan(deg_to_rad(hfov_deg / 2));
  InterpolationErrorQuery q;
  q.cameras = cameras;
  q.radius_m = kRadius;
  q.ideal = {2000, 2000, f, f, 999.5, 999.5};
  q.depth_m = depth;
  q.elevation_rad = deg_to_rad(elevation_deg);
  return q;
}

TEST(SchroersInterpolation, ErrorBehavesAsFigure7Says) {
  // Falls towards zero with depth.
  double previous = INFINITY;
  for (const double d : {1.0, 2.0, 4.0, 8.0, 16.0, 64.0}) {
    const auto e = interpolation_error(paper_query(20, 100, d, 0));
    ASSERT_TRUE(e.has_value()) << e.error().message();
    EXPECT_LT(e->max_px, previous) << "depth " << d;
    EXPECT_LE(e->at_bisector_px, e->max_px + 1e-12);
    previous = e->max_px;
  }
  const auto far = interpolation_error(paper_query(20, 100, 1e7, 0));
  ASSERT_TRUE(far.has_value());
  EXPECT_LT(far->max_px, 1e-3);
  // Smaller with more cameras (Fig. 7b).
  const auto few = interpolation_error(paper_query(12, 100, 2, 0));
  const auto many = interpolation_error(paper_query(30, 100, 2, 0));
  ASSERT_TRUE(few && many);
  EXPECT_GT(few->max_px, many->max_px);
  // Larger off the ring plane (Fig. 7c).
  const auto level = interpolation_error(paper_query(20, 100, 2, 0));
  const auto raised = interpolation_error(paper_query(20, 100, 2, 30));
  ASSERT_TRUE(level && raised);
  EXPECT_GT(raised->max_px, level->max_px);
  std::printf(
      "interp error, 20 cameras, 100 deg, 2000 px, r = 0.2 m, d = 2 m: %.3f px at 0 deg, %.3f px "
      "at 30 deg\n",
      level->max_px, raised->max_px);
}

TEST(SchroersInterpolation, HardCasesFailWithAReason) {
  // Below the minimum visible depth only the directions between the cameras are seen by both...
  const auto c = minimum_visible_depth(20, kRadius, deg_to_rad(100));
  ASSERT_TRUE(c.has_value());
  const auto inside =
      interpolation_error(paper_query(20, 100, *c->min_depth_from_center_m * 0.9, 0));
  const auto outside =
      interpolation_error(paper_query(20, 100, *c->min_depth_from_center_m * 1.1, 0));
  ASSERT_TRUE(inside && outside);
  EXPECT_LT(inside->azimuths_seen, outside->azimuths_seen);
  // ...and just outside the ring none is.
  const auto close = interpolation_error(paper_query(20, 100, kRadius * 1.01, 0));
  ASSERT_FALSE(close.has_value());
  EXPECT_NE(close.error().reason.find("not seen by two"), std::string::npos);
  const auto no_overlap = interpolation_error(paper_query(8, 40, 5, 0));
  ASSERT_FALSE(no_overlap.has_value());
  EXPECT_EQ(no_overlap.error().where, "hfov");
  EXPECT_FALSE(interpolation_error(paper_query(20, 100, 5, 90)).has_value());
  EXPECT_FALSE(interpolation_error(paper_query(20, 100, std::nan(""), 0)).has_value());
  EXPECT_FALSE(interpolation_error(paper_query(1, 100, 5, 0)).has_value());
}

}  // namespace
}  // namespace omnicap
