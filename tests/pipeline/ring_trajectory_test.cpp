// ring_trajectory.h against brute force: world points projected into ideal ring cameras
// (core/ring_camera.h) give the matches; the point triangulated from them must land where
// project_to_slice (core/omnistereo.h, itself checked against ray casting) puts it in a slice,
// and where the ring camera at any angle between the two sees it. The phi-space interpolation
// at infinity (Eq. 8-9) is measured beside it: what the exact trajectory removes.

#include "omnicap/pipeline/ring_trajectory.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <optional>
#include <vector>

#include "omnicap/core/omnistereo.h"
#include "omnicap/core/ring_camera.h"

namespace omnicap::pipeline {
namespace {

// sim16's ideal camera at scale 1 (80 degrees across), on its ring.
constexpr double kRadius = 0.2;
constexpr int kCameras = 16;
const Intrinsics& ideal() {
  static const Intrinsics k = [] {
    Intrinsics i;
    i.width = 1024;
    i.height = 1024;
    i.fx = i.fy = 0.5 * i.width / std::tan(deg_to_rad(40));
    i.cx = i.cy = 511.5;
    return i;
  }();
  return k;
}

// A world point at azimuth theta, horizontal distance d from the centre and height y (down).
Eigen::Vector3d world_point(double theta, double d, double y) {
  return {d * std::cos(theta), y, -d * std::sin(theta)};
}

// The (omega, s) at which the ideal ring camera at alpha sees X (geometry.md), if it does.
struct Phi {
  double omega = 0, s = 0;
};
std::optional<Phi> seen_from(double alpha, const Eigen::Vector3d& x) {
  const auto px =
      project_world_point(ideal(), Distortion{}, ideal_cam_from_world(alpha, kRadius), x);
  if (!px || (*px)[0] < 0 || (*px)[0] > ideal().width - 1 || (*px)[1] < 0 ||
      (*px)[1] > ideal().height - 1) {
    return std::nullopt;
  }
  const double omega = column_angle(ideal(), (*px)[0]);
  return Phi{omega, ((*px)[1] - ideal().cy) * std::cos(omega)};
}

struct Match {
  Phi i, j;  // the point as cameras i and j see it
};

RingPointOf<float> triangulate(const Match& m, double dalpha, bool forward, bool& ok) {
  const Phi& own = forward ? m.i : m.j;
  const Phi& other = forward ? m.j : m.i;
  RingPointOf<float> p{};
  ok = ring_point(ring_pair(dalpha, forward), static_cast<float>(std::cos(own.omega)),
                  static_cast<float>(std::sin(own.omega)), static_cast<float>(own.omega),
                  static_cast<float>(own.s), static_cast<float>(std::cos(other.omega)),
                  static_cast<float>(std::sin(other.omega)), static_cast<float>(other.s), p);
  return p;
}

TEST(RingTrajectory, PlacesTriangulatedPointsWhereTheSliceAndEveryRingCameraSeeThem) {
  const double dalpha = kTwoPi / kCameras;
  const double alpha_i = deg_to_rad(40);
  const double alpha_j = alpha_i + dalpha;
  const double columns_per_radian = std::round(kTwoPi * ideal().fy) / kTwoPi;
  const double eye = std::asin(0.032 / kRadius);
  // Worst errors in pixels of the slice (columns, rows) and of the view (columns, rows), exact
  // and linear in phi space.
  std::array<double, 4> exact{}, linear{};
  int placed = 0;
  for (const double d : {0.5, 0.8, 1.0, 1.5, 3.0, 10.0, 100.0}) {
    for (const double elevation : {-0.5, -0.2, 0.0, 0.3}) {
      for (int a = 0; a <= 20; ++a) {
        const double theta = alpha_i - deg_to_rad(10) + a * (dalpha + deg_to_rad(20)) / 20;
        const Eigen::Vector3d x = world_point(theta, d, elevation * d);
        const auto in_i = seen_from(alpha_i, x);
        const auto in_j = seen_from(alpha_j, x);
        if (!in_i || !in_j) continue;
        const Match m{*in_i, *in_j};
        const double parallax = m.i.omega - m.j.omega;
        for (const bool forward : {true, false}) {
          bool ok = false;
          const RingPointOf<float> p = triangulate(m, dalpha, forward, ok);
          ASSERT_TRUE(ok) << "d " << d;
          for (const double omega_u : {eye, -eye, 0.6}) {
            const SliceProjection truth = project_to_slice(ideal(), kRadius, omega_u, x);
            ASSERT_TRUE(truth.point);
            const double at = wrap_pi(truth.point->ring_angle - alpha_i) / dalpha;
            if (at < -0.5 || at > 1.5) continue;
            const SliceTime<float> got = place_in_slice(
                p, static_cast<float>(omega_u), static_cast<float>(std::sin(omega_u)),
                static_cast<float>(std::cos(omega_u)), static_cast<float>(1 / dalpha));
            exact[0] = std::max(exact[0], std::abs(got.t - at) * dalpha * columns_per_radian);
            exact[1] = std::max(exact[1], std::abs(ideal().cy + got.s - truth.point->row));
            // Eq. 8-9: omega(t) = omega_a - t d is omega_u, s linear in t.
            const double t_lin = (m.i.omega - omega_u) / parallax;
            const double s_lin = (1 - t_lin) * m.i.s + t_lin * m.j.s;
            linear[0] = std::max(linear[0], std::abs(t_lin - at) * dalpha * columns_per_radian);
            linear[1] = std::max(linear[1], std::abs(ideal().cy + s_lin - truth.point->row));
            ++placed;
          }
          for (const double t : {0.0, 0.3, 0.7, 1.0}) {
            const auto view = seen_from(alpha_i + t * dalpha, x);
            if (!view) continue;
            const ViewPoint<float> got = place_in_view(
                p, static_cast<float>(t), static_cast<float>(dalpha),
                static_cast<float>(std::cos(t * dalpha)), static_cast<float>(std::sin(t * dalpha)));
            exact[2] = std::max(exact[2], std::abs(got.omega - view->omega) * ideal().fx);
            exact[3] = std::max(exact[3], std::abs(got.s - view->s));
            const double omega_lin = (1 - t) * m.i.omega + t * m.j.omega;
            const double s_lin = (1 - t) * m.i.s + t * m.j.s;
            linear[2] = std::max(linear[2], std::abs(omega_lin - view->omega) * ideal().fx);
            linear[3] = std::max(linear[3], std::abs(s_lin - view->s));
          }
        }
      }
    }
  }
  std::printf(
      "[ figures  ] %d slice placements, 0.5-100 m: worst error exact %.4f / %.4f px (column / "
      "row), linear in phi space %.2f / %.2f px; in the ring cameras' views exact %.4f / %.4f px, "
      "linear %.2f / %.2f px\n",
      placed, exact[0], exact[1], linear[0], linear[1], exact[2], exact[3], linear[2], linear[3]);
  ASSERT_GT(placed, 500);
  // Float arithmetic on a 1024-pixel camera: thousandths of a pixel.
  for (const double e : exact) EXPECT_LT(e, 0.01);
  // The approximation it replaces is off by pixels at these depths.
  EXPECT_GT(linear[0], 1.0);
  EXPECT_GT(linear[1], 1.0);
}

// A measured rig's cameras sit a few millimetres off the ring: turned to their ideal
// orientation by the rectification, but not moved. Their matches, crossed from where they
// are, must still land where the slice sees the point; crossed as if they were on the ring,
// near points land off by pixels.
TEST(RingTrajectory, CrossesTheRaysOfCamerasOffTheRingFromWhereTheyAre) {
  const double dalpha = kTwoPi / kCameras;
  const double alpha_i = deg_to_rad(200);
  const double alpha_j = alpha_i + dalpha;
  const double columns_per_radian = std::round(kTwoPi * ideal().fy) / kTwoPi;
  // 3 mm out and 2 mm along for i, 2 mm in, 3 mm back and 2 mm up for j (units of r = 0.2 m).
  const RingOffset off_i{0.015, 0.010, 0.0};
  const RingOffset off_j{-0.010, -0.015, -0.010};
  // The camera at ring angle alpha with its ideal orientation, its centre moved by `off`.
  auto seen_off = [&](double alpha, const RingOffset& off,
                      const Eigen::Vector3d& x) -> std::optional<Phi> {
    CamFromWorld pose = ideal_cam_from_world(alpha, kRadius);
    const Eigen::Vector3d along(std::cos(alpha), 0, -std::sin(alpha));
    const Eigen::Vector3d across(std::cos(alpha + kPi / 2), 0, -std::sin(alpha + kPi / 2));
    const Eigen::Vector3d centre =
        pose.centre() +
        kRadius * (off.along * along + off.across * across + off.down * Eigen::Vector3d::UnitY());
    pose.translation = -pose.rotation * centre;
    const auto px = project_world_point(ideal(), Distortion{}, pose, x);
    if (!px || (*px)[0] < 0 || (*px)[0] > ideal().width - 1 || (*px)[1] < 0 ||
        (*px)[1] > ideal().height - 1) {
      return std::nullopt;
    }
    const double omega = column_angle(ideal(), (*px)[0]);
    return Phi{omega, ((*px)[1] - ideal().cy) * std::cos(omega)};
  };
  double worst_measured = 0, worst_on_ring = 0;
  int placed = 0;
  for (const double d : {0.6, 1.0, 2.0, 10.0}) {
    for (const double elevation : {-0.3, 0.0, 0.2}) {
      for (int a = 0; a <= 10; ++a) {
        const double theta = alpha_i + a * dalpha / 10;
        const Eigen::Vector3d x = world_point(theta, d, elevation * d);
        const auto in_i = seen_off(alpha_i, off_i, x);
        const auto in_j = seen_off(alpha_j, off_j, x);
        if (!in_i || !in_j) continue;
        for (const bool forward : {true, false}) {
          const Phi& own = forward ? *in_i : *in_j;
          const Phi& other = forward ? *in_j : *in_i;
          const double fy = ideal().fy;
          for (const bool measured : {true, false}) {
            const RingPair rp = measured ? ring_pair(dalpha, forward, forward ? off_i : off_j,
                                                     forward ? off_j : off_i, fy)
                                         : ring_pair(dalpha, forward);
            RingPointOf<float> p{};
            const bool ok = ring_point(
                rp, static_cast<float>(std::cos(own.omega)),
                static_cast<float>(std::sin(own.omega)), static_cast<float>(own.omega),
                static_cast<float>(own.s), static_cast<float>(std::cos(other.omega)),
                static_cast<float>(std::sin(other.omega)), static_cast<float>(other.s), p);
            ASSERT_TRUE(ok) << "d " << d;
            for (const double omega_u : {0.16, -0.16}) {
              const SliceProjection truth = project_to_slice(ideal(), kRadius, omega_u, x);
              ASSERT_TRUE(truth.point);
              const double at = wrap_pi(truth.point->ring_angle - alpha_i) / dalpha;
              const SliceTime<float> got = place_in_slice(
                  p, static_cast<float>(omega_u), static_cast<float>(std::sin(omega_u)),
                  static_cast<float>(std::cos(omega_u)), static_cast<float>(1 / dalpha));
              const double err = std::max(std::abs(got.t - at) * dalpha * columns_per_radian,
                                          std::abs(ideal().cy + got.s - truth.point->row));
              (measured ? worst_measured : worst_on_ring) =
                  std::max(measured ? worst_measured : worst_on_ring, err);
              placed += measured ? 1 : 0;
            }
          }
        }
      }
    }
  }
  std::printf(
      "[ figures  ] %d slice placements from cameras 2-4 mm off the ring, 0.6-10 m: worst error "
      "%.4f px crossed from where they are, %.2f px as if on the ring\n",
      placed, worst_measured, worst_on_ring);
  ASSERT_GT(placed, 100);
  EXPECT_LT(worst_measured, 0.01);
  EXPECT_GT(worst_on_ring, 1.0);
  // Cameras on the ring: the offsets' terms change nothing.
  EXPECT_FALSE(ring_pair(dalpha, true, RingOffset{}, RingOffset{}, ideal().fy).off_ring);
}

// point_on_slice_ray, which the fill uses to sample both cameras at a neighbour's parallax:
// from a point's slice column and its parallax, where cameras i and j see it.
TEST(RingTrajectory, FindsThePointOfASliceRayWithAGivenParallaxWhereBothCamerasSeeIt) {
  const double dalpha = kTwoPi / kCameras;
  const double alpha_i = deg_to_rad(100);
  double worst_omega = 0, worst_s = 0;
  int found = 0;
  for (const double d : {0.45, 0.7, 1.0, 2.0, 8.0, 60.0}) {
    for (const double elevation : {-0.4, 0.0, 0.25}) {
      for (int a = 0; a <= 16; ++a) {
        const double theta = alpha_i + a * dalpha / 16;
        const Eigen::Vector3d x = world_point(theta, d, elevation * d);
        const auto in_i = seen_from(alpha_i, x);
        const auto in_j = seen_from(alpha_i + dalpha, x);
        if (!in_i || !in_j) continue;
        for (const double omega_u : {0.16, -0.16, -0.5}) {
          const SliceProjection sp = project_to_slice(ideal(), kRadius, omega_u, x);
          ASSERT_TRUE(sp.point);
          const double t = wrap_pi(sp.point->ring_angle - alpha_i) / dalpha;
          const double s = sp.point->row - ideal().cy;
          const SliceRayPoint got =
              point_on_slice_ray(slice_ray_geometry(dalpha, omega_u, t), in_i->omega - in_j->omega);
          ASSERT_TRUE(got.ok) << "d " << d << " t " << t;
          // Columns cx + fx tan(omega).
          worst_omega =
              std::max({worst_omega, std::abs(got.tan_i - std::tan(in_i->omega)) * ideal().fx,
                        std::abs(got.tan_j - std::tan(in_j->omega)) * ideal().fx});
          worst_s = std::max(
              {worst_s, std::abs(got.scale_i * s - in_i->s), std::abs(got.scale_j * s - in_j->s)});
          ++found;
        }
      }
    }
  }
  std::printf(
      "[ figures  ] %d points found on their slice rays: worst %.2g px in column, %.2g px in s\n",
      found, worst_omega, worst_s);
  ASSERT_GT(found, 300);
  EXPECT_LT(worst_omega, 1e-6);
  EXPECT_LT(worst_s, 1e-6);
  // At infinity it is the phi-space column; less parallax than that has no point.
  const SliceRayGeometry g = slice_ray_geometry(dalpha, 0.16, 0.4);
  const SliceRayPoint far = point_on_slice_ray(g, dalpha);
  ASSERT_TRUE(far.ok);
  EXPECT_NEAR(far.tan_i, std::tan(0.16 + 0.4 * dalpha), 1e-12);
  EXPECT_NEAR(far.tan_j, std::tan(0.16 - 0.6 * dalpha), 1e-12);
  EXPECT_EQ(far.scale_i, 1.0);
  EXPECT_FALSE(point_on_slice_ray(g, 0.9 * dalpha).ok);
}

TEST(RingTrajectory, FourLanesGiveWhatOneAtATimeGives) {
  const double dalpha = kTwoPi / kCameras;
  const double alpha_i = 0.3;
  std::array<Match, 4> matches;
  const std::array<double, 4> depths{0.7, 1.3, 4.0, 40.0};
  for (int k = 0; k < 4; ++k) {
    const Eigen::Vector3d x = world_point(alpha_i + 0.2 * k * dalpha, depths[k], 0.1 * k - 0.15);
    const auto in_i = seen_from(alpha_i, x);
    const auto in_j = seen_from(alpha_i + dalpha, x);
    ASSERT_TRUE(in_i && in_j);
    matches[k] = {*in_i, *in_j};
  }
  for (const bool forward : {true, false}) {
    auto lane = [&](auto field) {
      lanes::F4 v;
      for (int k = 0; k < 4; ++k) {
        const Phi& own = forward ? matches[k].i : matches[k].j;
        const Phi& other = forward ? matches[k].j : matches[k].i;
        v[k] = static_cast<float>(field(own, other));
      }
      return v;
    };
    RingPointOf<lanes::F4> p4{};
    const lanes::I4 ok4 =
        ring_point(ring_pair(dalpha, forward),
                   lane([](const Phi& o, const Phi&) { return std::cos(o.omega); }),
                   lane([](const Phi& o, const Phi&) { return std::sin(o.omega); }),
                   lane([](const Phi& o, const Phi&) { return o.omega; }),
                   lane([](const Phi& o, const Phi&) { return o.s; }),
                   lane([](const Phi&, const Phi& m) { return std::cos(m.omega); }),
                   lane([](const Phi&, const Phi& m) { return std::sin(m.omega); }),
                   lane([](const Phi&, const Phi& m) { return m.s; }), p4);
    const SliceTime<lanes::F4> slice4 =
        place_in_slice(p4, 0.16F, std::sin(0.16F), std::cos(0.16F), static_cast<float>(1 / dalpha));
    for (int k = 0; k < 4; ++k) {
      bool ok = false;
      const RingPointOf<float> p = triangulate(matches[k], dalpha, forward, ok);
      EXPECT_EQ(ok, ok4[k] != 0);
      const SliceTime<float> slice = place_in_slice(p, 0.16F, std::sin(0.16F), std::cos(0.16F),
                                                    static_cast<float>(1 / dalpha));
      // The lanes' square roots are SSE's estimate with a Newton step: a few float ulps apart.
      EXPECT_NEAR(slice4.t[k], slice.t, 1e-6) << "lane " << k;
      EXPECT_NEAR(slice4.s[k], slice.s, 1e-3) << "lane " << k;
      EXPECT_NEAR(p4.ru[k], p.ru, 1e-6) << "lane " << k;
    }
  }
}

// Wrong matches: a parallax below that of infinity is taken as infinity (the phi-space
// placement), and one whose rays cross at the ring (a centimetre in front of camera i, where no
// two cameras see anything sharp) is refused.
TEST(RingTrajectory, TakesMatchesBeyondInfinityAsInfinityAndRefusesPointsAtTheRing) {
  const double dalpha = kTwoPi / kCameras;
  const double omega_i = 0.25;
  // At infinity camera j sees the direction at omega_i - dalpha; a little less parallax than that.
  const Match beyond{{omega_i, 40}, {omega_i - dalpha + 0.01, 40}};
  bool ok = false;
  const RingPointOf<float> p = triangulate(beyond, dalpha, true, ok);
  ASSERT_TRUE(ok);
  EXPECT_EQ(p.ru, 0.0F);
  const SliceTime<float> at =
      place_in_slice(p, 0.16F, std::sin(0.16F), std::cos(0.16F), static_cast<float>(1 / dalpha));
  EXPECT_NEAR(at.t, (omega_i - 0.16) / dalpha, 1e-6);
  EXPECT_NEAR(at.s, 40, 1e-4);

  // In the ring plane (azimuth frame, camera i at angle 0): the point 1 cm along camera i's ray
  // at omega_i, and the angle at which camera j (at dalpha) would see it.
  const Eigen::Vector2d c_i(kRadius, 0);
  const Eigen::Vector2d c_j = kRadius * Eigen::Vector2d(std::cos(dalpha), std::sin(dalpha));
  const Eigen::Vector2d x = c_i + 0.01 * Eigen::Vector2d(std::cos(omega_i), std::sin(omega_i));
  const Eigen::Vector2d to_x = x - c_j;
  const Match at_ring{{omega_i, 0}, {std::atan2(to_x.y(), to_x.x()) - dalpha, 0}};
  const RingPointOf<float> q = triangulate(at_ring, dalpha, true, ok);
  EXPECT_FALSE(ok) << "r / D " << q.ru;
  // Five centimetres out it is placed.
  const Eigen::Vector2d x5 = c_i + 0.05 * Eigen::Vector2d(std::cos(omega_i), std::sin(omega_i));
  const Eigen::Vector2d to_x5 = x5 - c_j;
  const Match near_ring{{omega_i, 0}, {std::atan2(to_x5.y(), to_x5.x()) - dalpha, 0}};
  const RingPointOf<float> q5 = triangulate(near_ring, dalpha, true, ok);
  EXPECT_TRUE(ok);
  EXPECT_NEAR(q5.ru, kRadius / x5.norm(), 1e-5);
}

}  // namespace
}  // namespace omnicap::pipeline
