// Huang Sec. 2 (the polycentric panorama and its epipolar curves) against brute force: both
// panoramas are built explicitly as rotating line cameras in 3D (long double), the source pixel is
// cast as a ray, points along it are projected into the destination by finding numerically the
// rotation angles whose line sees them, and the closed forms must give the same rows.

#include "omnicap/core/polycentric.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <tuple>
#include <utility>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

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

// A rotating line camera built from its description, not from Huang's formulas: a turntable turns
// about the frame's Y axis; at turn angle a the optical centre is the point at distance R along
// the turned Z axis, the optical axis is Z turned by a + omega (the line sensor at angle omega to
// the circle's normal), and the sensor line is parallel to Y at focal distance f. The frame sits
// in the world at `origin`, its axes being the columns of world_from_cam.
struct LineCamera {
  LD radius = 0;
  LD focal = 1;
  LD omega = 0;
  int width = 1;
  M3 world_from_cam = M3::Identity();
  V3 origin = V3::Zero();

  LD angle(LD x) const { return 2 * kPiL * x / width; }
  V3 centre(LD a) const { return origin + world_from_cam * turn_about_y(a, V3(0, 0, radius)); }
  V3 axis(LD a) const { return world_from_cam * turn_about_y(a + omega, V3::UnitZ()); }
  V3 up() const { return world_from_cam * V3::UnitY(); }
  V3 plane_normal(LD a) const { return axis(a).cross(up()); }

  // The ray through sensor pixel (x, y): from the centre through the sensor point f * axis + y *
  // up.
  LineRay ray(LD x, LD y) const {
    const LD a = angle(x);
    return {centre(a), (focal * axis(a) + y * up()).normalized()};
  }

  struct Seen {
    LD x;
    LD y;
  };
  // Every pixel that sees world point p: the turn angles whose column plane holds p, found by a
  // scan and bisection, kept where p is in front of the line camera.
  std::vector<Seen> project(const V3& world_point) const {
    constexpr int kScan = 128;
    // In the camera's own frame (origin O, unturned axes), where the turntable turns.
    const V3 p = world_from_cam.transpose() * (world_point - origin);
    auto local_centre = [&](LD a) { return turn_about_y(a, V3(0, 0, radius)); };
    auto local_axis = [&](LD a) { return turn_about_y(a + omega, V3::UnitZ()); };
    auto g = [&](LD a) { return (p - local_centre(a)).dot(local_axis(a).cross(V3::UnitY())); };
    // The scan and most of the bisection in double (fast), the last steps in long double.
    const Eigen::Vector3d pd = p.cast<double>();
    const double rd = double(radius), wd = double(omega);
    auto g_double = [&](double a) {
      return (pd.x() - rd * std::sin(a)) * -std::cos(a + wd) +
             (pd.z() - rd * std::cos(a)) * std::sin(a + wd);
    };
    auto bisect = [](auto f, auto lo, auto hi, int steps) {
      const bool negative_lo = f(lo) < 0;
      for (int it = 0; it < steps; ++it) {
        const auto mid = (lo + hi) / 2;
        if (mid == lo || mid == hi) break;
        if ((f(mid) < 0) == negative_lo) {
          lo = mid;
        } else {
          hi = mid;
        }
      }
      return std::pair{lo, hi};
    };
    std::vector<Seen> seen;
    double a0 = 0, g0 = g_double(0);
    for (int i = 1; i <= kScan; ++i) {
      const double a1 = kTwoPi * i / kScan;
      const double g1 = g_double(a1);
      if ((g0 < 0) != (g1 < 0)) {
        // Widen the double bracket by its rounding before refining in long double.
        const auto [dlo, dhi] = bisect(g_double, a0, a1, 40);
        const LD margin = 1e-12L;
        LD lo = dlo - margin, hi = dhi + margin;
        if ((g(lo) < 0) == (g(hi) < 0)) {
          lo = a0;
          hi = a1;
        }
        if ((g(lo) < 0) != (g(hi) < 0)) {
          std::tie(lo, hi) = bisect(g, lo, hi, 40);
          const LD a = (lo + hi) / 2;
          const V3 rel = p - local_centre(a);
          const LD z = rel.dot(local_axis(a));
          LD x = std::fmod(a * width / (2 * kPiL), LD(width));
          if (x < 0) x += width;
          if (z > 0) seen.push_back({x, focal * rel.y() / z});
        }
      }
      a0 = a1;
      g0 = g1;
    }
    return seen;
  }

  struct ColumnHit {
    bool parallel = false;
    LD lambda = 0;  // along the ray
    LD z = 0;       // depth in front of the line camera of column x
    LD y = 0;
  };
  // Casts ray r into the plane of column x and projects the intersection into that column.
  ColumnHit intersect_column(const LineRay& r, LD x) const {
    const LD a = angle(x);
    const V3 n = plane_normal(a);
    ColumnHit h;
    const LD den = r.direction.dot(n);
    if (den == 0) {
      h.parallel = true;
      return h;
    }
    h.lambda = (centre(a) - r.origin).dot(n) / den;
    const V3 rel = r.origin + h.lambda * r.direction - centre(a);
    h.z = rel.dot(axis(a));
    h.y = focal * rel.dot(up()) / h.z;
    return h;
  }
};

LD wrapped_difference(LD a, LD b, int width) {
  LD d = std::fmod(a - b, LD(width));
  if (d > width / 2.0L) d -= width;
  if (d < -width / 2.0L) d += width;
  return d;
}

struct TestPair {
  PanoramicPair pair;
  LineCamera source;
  LineCamera destination;
};

TestPair make_test_pair(double r1, double f1, double w1, int width1, double r2, double f2,
                        double w2, int width2, const Eigen::Matrix3d& rotation,
                        const Eigen::Vector3d& translation) {
  auto p1 = PolycentricPanorama::make(r1, f1, w1, width1);
  auto p2 = PolycentricPanorama::make(r2, f2, w2, width2);
  EXPECT_TRUE(p1 && p2);
  auto pair = PanoramicPair::make(*p1, *p2, RelativePose{rotation, translation});
  EXPECT_TRUE(pair.has_value()) << pair.error().message();
  LineCamera s{r1, f1, w1, width1};
  // P_dst = R (P_src - T): the destination frame's axes in source coordinates are R's rows.
  LineCamera d{r2, f2, w2, width2, rotation.transpose().cast<LD>(), translation.cast<LD>()};
  return {*pair, s, d};
}

double random_omega(test::Random& rnd) {
  switch (rnd.integer(0, 9)) {
    case 0:
      return 0;
    case 1:
      return kPi;
    case 2:
      return kPi / 2;
    default:
      return rnd.uniform(0, kTwoPi);
  }
}

double random_radius(test::Random& rnd) {
  return rnd.integer(0, 9) == 0 ? 0.0 : rnd.uniform(0.05, 2);
}

Eigen::Matrix3d leveled_rotation(double phi) {
  Eigen::Matrix3d r;
  r << std::cos(phi), 0, -std::sin(phi), 0, 1, 0, std::sin(phi), 0, std::cos(phi);
  return r;
}

enum class Pose { general, leveled, co_axis, concentric, symmetric };

TestPair random_pair(test::Random& rnd, Pose pose) {
  const double r1 = random_radius(rnd);
  const double f1 = rnd.uniform(200, 3000);
  const double w1 = random_omega(rnd);
  const int width1 = rnd.integer(360, 6000);
  double r2 = random_radius(rnd), f2 = rnd.uniform(200, 3000), w2 = random_omega(rnd);
  int width2 = rnd.integer(360, 6000);
  Eigen::Matrix3d rotation = rnd.rotation();
  Eigen::Vector3d t = rnd.vector(-3, 3);
  if (pose != Pose::general) rotation = leveled_rotation(rnd.uniform(-kPi, kPi));
  if (pose == Pose::co_axis) t = {0, t.y(), 0};
  if (pose == Pose::concentric || pose == Pose::symmetric) t.setZero();
  if (pose == Pose::symmetric) {
    rotation.setIdentity();
    r2 = r1;
    f2 = f1;
    w2 = kTwoPi - w1;
    width2 = width1;
  }
  return make_test_pair(r1, f1, w1, width1, r2, f2, w2, width2, rotation, t);
}

struct MaxError {
  double value = 0;
  void add(double e) { value = std::max(value, e); }
};

TEST(Polycentric, ModelMatchesAnExplicitLineCamera) {
  test::Random rnd(101);
  MaxError ray_error, project_error;
  int projections = 0;
  for (int trial = 0; trial < 1000; ++trial) {
    const double r = random_radius(rnd), f = rnd.uniform(100, 3000), w = random_omega(rnd);
    const int width = rnd.integer(8, 20000);
    const auto p = PolycentricPanorama::make(r, f, w, width);
    ASSERT_TRUE(p.has_value());
    const LineCamera camera{r, f, w, width};
    EXPECT_NEAR(p->angular_unit(), kTwoPi / width, 1e-18);

    const double x = rnd.uniform(0, width), y = rnd.uniform(-3 * f, 3 * f);
    const auto ray = p->ray(x, y);
    ASSERT_TRUE(ray.has_value());
    const LineRay expected = camera.ray(x, y);
    ray_error.add((ray->origin.cast<LD>() - expected.origin).norm() / std::max(1.0, r));
    ray_error.add((ray->direction.cast<LD>() - expected.direction).norm());

    // Points anywhere, also inside the base circle and the inner cylinder.
    const Eigen::Vector3d point = rnd.vector(-1, 1) * (r + 1) * rnd.uniform(0.1, 5);
    const auto seen = p->project(point);
    ASSERT_TRUE(seen.has_value());
    const auto brute = camera.project(point.cast<LD>());
    // The scan can miss two roots closer than a step (a point near the inner cylinder).
    const bool close_pair =
        seen->size() == 2 &&
        std::abs(wrapped_difference((*seen)[0].x, (*seen)[1].x, width)) < 2.0 * width / 128;
    if (!close_pair) {
      EXPECT_EQ(seen->size(), brute.size()) << "trial " << trial;
    }
    for (const auto& b : brute) {
      const auto match = std::find_if(seen->begin(), seen->end(), [&](const auto& s) {
        return std::abs(wrapped_difference(s.x, b.x, width)) < 1e-6 * width;
      });
      ASSERT_NE(match, seen->end()) << "trial " << trial;
      project_error.add(double(std::abs(wrapped_difference(match->x, b.x, width)) / width));
      project_error.add(double(std::abs(match->y - b.y) / std::max<LD>(1, std::abs(b.y))));
      ++projections;
    }
  }
  std::printf(
      "[ Huang ] model: largest ray error %.3g, projection relative error %.3g (%d pixels)\n",
      ray_error.value, project_error.value, projections);
  EXPECT_LT(ray_error.value, 1e-13);
  EXPECT_LT(project_error.value, 1e-9);
  EXPECT_GT(projections, 800);
}

// Theorem 2.1 vs brute force over random general pairs (R = 0 and omega = 0, 90, 180 degrees
// among them): every point sampled along the source ray that the destination sees must lie on the
// curve, and at the column where it is seen the closed form must match casting the ray into the
// column's plane.
TEST(Polycentric, GeneralCurveMatchesBruteForce) {
  test::Random rnd(202);
  // lambda = num / den loses digits where the ray is nearly parallel to the column's plane (den
  // small): its error is reported relative to |lambda| (1 + |lambda| / scale), the conditioning.
  MaxError y_error, lambda_error, lambda_raw_error, seen_error;
  int compared = 0, behind = 0;
  // Trial 0 is Example 1 of Huang Sec. 2.1 (R1 = 500 mm, omega1 = 45 deg, R2 = 250 mm,
  // omega2 = 65 deg, gamma = 0.36 deg, T = (2000, 300, 1500) mm, R = Rx(-1) Ry(-1) Rz(2) deg),
  // with f = 35 mm taken as 3500 pixels of 10 um.
  const Eigen::Matrix3d example_rotation =
      (Eigen::AngleAxisd(deg_to_rad(-1), Eigen::Vector3d::UnitX()) *
       Eigen::AngleAxisd(deg_to_rad(-1), Eigen::Vector3d::UnitY()) *
       Eigen::AngleAxisd(deg_to_rad(2), Eigen::Vector3d::UnitZ()))
          .toRotationMatrix();
  for (int trial = 0; trial < 2000; ++trial) {
    const TestPair tp =
        trial == 0 ? make_test_pair(500, 3500, deg_to_rad(45), 1000, 250, 3500, deg_to_rad(65),
                                    1000, example_rotation, Eigen::Vector3d(2000, 300, 1500))
                   : random_pair(rnd, Pose::general);
    const double f1 = tp.pair.source().focal();
    const double x1 = rnd.uniform(0, tp.pair.source().width());
    const double y1 = rnd.uniform(-2 * f1, 2 * f1);
    const LineRay ray = tp.source.ray(x1, y1);
    const LD scale = 1 + tp.source.radius + tp.destination.radius + tp.destination.origin.norm();
    auto add_lambda_error = [&](double lambda, LD expected) {
      const LD error = std::abs(lambda - expected);
      lambda_raw_error.add(double(error / std::max(scale, std::abs(expected))));
      lambda_error.add(
          double(error / (std::max(scale, std::abs(expected)) * (1 + std::abs(expected) / scale))));
    };
    for (int s = 0; s < 10; ++s) {
      const LD lambda = scale * std::pow(10.0L, -2 + 7 * (s + rnd.uniform(0, 1)) / 10);
      const V3 point = ray.origin + lambda * ray.direction;
      for (const auto& seen : tp.destination.project(point)) {
        const double x2 = double(seen.x);
        const auto cf = epipolar_point_general(tp.pair, x1, y1, x2);
        ASSERT_TRUE(cf.has_value());
        const auto bf = tp.destination.intersect_column(ray, x2);
        ASSERT_EQ(cf->status, EpipolarStatus::defined)
            << "trial " << trial << " lambda " << double(lambda) << " x2 " << x2;
        const double y2 = *cf->y2;
        y_error.add(double(std::abs(y2 - bf.y) / std::max<LD>(1, std::abs(bf.y))));
        add_lambda_error(*cf->source_distance, bf.lambda);
        // The sampled depth itself, up to the rounding of x2 to double.
        seen_error.add(double(std::abs(y2 - seen.y) / std::max<LD>(1, std::abs(seen.y))));
        ++compared;
      }
    }
    // Integer columns, as the CLI reports them: behind_destination exactly where the cast ray
    // meets the column's plane behind the line camera.
    for (int c = 0; c < 8; ++c) {
      const int x2 = rnd.integer(0, tp.pair.destination().width() - 1);
      const auto cf = epipolar_point_general(tp.pair, x1, y1, x2);
      ASSERT_TRUE(cf.has_value());
      const auto bf = tp.destination.intersect_column(ray, x2);
      if (cf->status == EpipolarStatus::parallel) continue;
      const LD z_scale = scale + std::abs(bf.lambda);
      if (std::abs(bf.z) < 1e-9L * z_scale) continue;  // on the focal plane: either answer
      ASSERT_EQ(cf->status == EpipolarStatus::defined, bf.z > 0) << "trial " << trial;
      add_lambda_error(*cf->source_distance, bf.lambda);
      if (cf->y2) {
        y_error.add(double(std::abs(*cf->y2 - bf.y) / std::max<LD>(1, std::abs(bf.y))));
        ++compared;
      } else {
        ++behind;
      }
    }
  }
  std::printf(
      "[ Huang ] Theorem 2.1 vs brute force: largest relative error y2 %.3g, lambda %.3g "
      "(%.3g relative to its conditioning), y2 at the sampled depth %.3g (%d points, %d columns "
      "behind)\n",
      y_error.value, lambda_raw_error.value, lambda_error.value, seen_error.value, compared,
      behind);
  EXPECT_GT(compared, 10000);
  EXPECT_GT(behind, 500);
  EXPECT_LT(y_error.value, 1e-8);
  EXPECT_LT(lambda_error.value, 1e-9);
  EXPECT_LT(seen_error.value, 1e-6);
}

// Cor. 2.1, 2.2, Eq. 10 and Cor. 2.3 give Theorem 2.1's answer at every column of pairs of their
// kind, and the pair is recognised as that kind (so epipolar_point takes the fast path).
TEST(Polycentric, FastPathsAgreeWithTheGeneralCurve) {
  test::Random rnd(303);
  MaxError y_error, lambda_error;
  int compared = 0;
  for (const Pose pose : {Pose::leveled, Pose::co_axis, Pose::concentric, Pose::symmetric}) {
    for (int trial = 0; trial < 150; ++trial) {
      const TestPair tp = random_pair(rnd, pose);
      const PanoramicPair& pair = tp.pair;
      ASSERT_EQ(int(pair.kind()), int(pose)) << to_string(pair.kind());
      const double x1 = rnd.uniform(0, pair.source().width());
      const double f1 = pair.source().focal();
      const double y1 = rnd.uniform(-2 * f1, 2 * f1);
      const Eigen::Vector3d& t = pair.relative().translation;
      for (int c = 0; c < 400; ++c) {
        // Random columns, and a run of neighbours where the curve may turn.
        const int x2 = c < 300 ? rnd.integer(0, pair.destination().width() - 1) : c - 300;
        const auto general = epipolar_point_general(pair, x1, y1, x2);
        ASSERT_TRUE(general.has_value());
        std::vector<Result<EpipolarPoint>> fast{
            epipolar_point(pair, x1, y1, x2),
            epipolar_point_leveled(pair.source(), pair.destination(), pair.phi(), t, x1, y1, x2)};
        if (pose != Pose::leveled)
          fast.push_back(epipolar_point_co_axis(pair.source(), pair.destination(), pair.phi(),
                                                t.y(), x1, y1, x2));
        if (pose == Pose::concentric || pose == Pose::symmetric)
          fast.push_back(
              epipolar_point_concentric(pair.source(), pair.destination(), pair.phi(), x1, y1, x2));
        if (pose == Pose::symmetric)
          fast.push_back(epipolar_point_symmetric(pair.source(), x1, y1, x2));
        for (const auto& f : fast) {
          ASSERT_TRUE(f.has_value());
          ASSERT_EQ(f->status, general->status)
              << to_string(pair.kind()) << " trial " << trial << " x2 " << x2;
          if (f->source_distance) {
            lambda_error.add(std::abs(*f->source_distance - *general->source_distance) /
                             std::max(1.0, std::abs(*general->source_distance)));
          }
          if (f->y2) {
            y_error.add(std::abs(*f->y2 - *general->y2) / std::max(1.0, std::abs(*general->y2)));
            ++compared;
          }
        }
      }
    }
  }
  std::printf(
      "[ Huang ] fast paths vs Theorem 2.1: largest relative error y2 %.3g, lambda %.3g "
      "(%d points)\n",
      y_error.value, lambda_error.value, compared);
  EXPECT_GT(compared, 50000);
  EXPECT_LT(y_error.value, 1e-8);
  EXPECT_LT(lambda_error.value, 1e-8);
}

TEST(Polycentric, PairKindsAreRecognised) {
  const auto p = *PolycentricPanorama::make(0.1, 700, deg_to_rad(30), 5000);
  const auto mirror = *PolycentricPanorama::make(0.1, 700, deg_to_rad(330), 5000);
  const auto other = *PolycentricPanorama::make(0.2, 700, deg_to_rad(30), 5000);
  auto kind = [](const PolycentricPanorama& a, const PolycentricPanorama& b,
                 const Eigen::Matrix3d& r, const Eigen::Vector3d& t) {
    return PanoramicPair::make(a, b, {r, t})->kind();
  };
  const Eigen::Matrix3d id = Eigen::Matrix3d::Identity();
  EXPECT_EQ(kind(p, mirror, id, Eigen::Vector3d::Zero()), PairKind::symmetric);
  EXPECT_EQ(kind(p, p, id, Eigen::Vector3d::Zero()), PairKind::concentric);
  EXPECT_EQ(kind(p, other, id, Eigen::Vector3d::Zero()), PairKind::concentric);
  EXPECT_EQ(kind(p, mirror, leveled_rotation(0.3), Eigen::Vector3d::Zero()), PairKind::concentric);
  EXPECT_EQ(kind(p, mirror, id, {0, 0.5, 0}), PairKind::co_axis);
  EXPECT_EQ(kind(p, mirror, leveled_rotation(-2), {1, 0.5, 0}), PairKind::leveled);
  EXPECT_EQ(kind(p, mirror, leveled_rotation(1e-14), {1e-15, 0, 0}), PairKind::symmetric);
  const Eigen::Matrix3d tilted =
      Eigen::AngleAxisd(1e-6, Eigen::Vector3d::UnitX()).toRotationMatrix();
  EXPECT_EQ(kind(p, mirror, tilted, Eigen::Vector3d::Zero()), PairKind::general);
  const PanoramicPair leveled = *PanoramicPair::make(p, p, {leveled_rotation(-2.5), {1, 2, 3}});
  EXPECT_NEAR(leveled.phi(), -2.5, 1e-15);

  // Bad poses are refused with the field and the reason.
  Eigen::Matrix3d mirrored = id;
  mirrored(2, 2) = -1;
  const auto bad = PanoramicPair::make(p, p, {mirrored, Eigen::Vector3d::Zero()});
  ASSERT_FALSE(bad.has_value());
  EXPECT_EQ(bad.error().where, "relative.R");
  EXPECT_NE(bad.error().reason.find("det = -1.00"), std::string::npos) << bad.error().reason;
  Eigen::Matrix3d sheared = id;
  sheared(0, 1) = 0.1;
  EXPECT_EQ(PanoramicPair::make(p, p, {sheared, Eigen::Vector3d::Zero()}).error().where,
            "relative.R");
  EXPECT_EQ(PanoramicPair::make(p, p, {id, {0, NAN, 0}}).error().where, "relative.t");

  EXPECT_EQ(PolycentricPanorama::make(-1, 700, 0, 100).error().where, "R");
  EXPECT_EQ(PolycentricPanorama::make(1, 0, 0, 100).error().where, "f");
  EXPECT_EQ(PolycentricPanorama::make(1, 700, INFINITY, 100).error().where, "omega");
  EXPECT_EQ(PolycentricPanorama::make(1, 700, 0, 0).error().where, "width");
  EXPECT_NEAR(PolycentricPanorama::make(1, 700, -kPi / 2, 100)->principal_angle(), 1.5 * kPi,
              1e-15);
}

// Cor. 2.3: a symmetric pair's epipolar curves are its rows, defined exactly where the point is in
// front of the source camera; brute force: the source ray and the ray of (x2, y1) meet.
TEST(Polycentric, SymmetricCurvesAreRows) {
  test::Random rnd(404);
  int checked = 0;
  MaxError miss;
  for (int trial = 0; trial < 200; ++trial) {
    const TestPair tp = random_pair(rnd, Pose::symmetric);
    const double x1 = rnd.uniform(0, tp.pair.source().width());
    const double y1 = rnd.uniform(-1000, 1000);
    const auto curve = epipolar_curve(tp.pair, x1, y1);
    ASSERT_TRUE(curve.has_value());
    ASSERT_EQ(curve->size(), std::size_t(tp.pair.destination().width()));
    const LineRay source_ray = tp.source.ray(x1, y1);
    for (const auto& p : *curve) {
      if (p.status == EpipolarStatus::parallel) continue;
      EXPECT_EQ(p.status == EpipolarStatus::defined, *p.source_distance > 0)
          << "x2 " << p.x2 << " lambda " << *p.source_distance;
      if (!p.y2) continue;
      EXPECT_EQ(*p.y2, y1);
      if (tp.source.radius == 0) continue;
      const LineRay dest_ray = tp.destination.ray(p.x2, y1);
      // Closest approach of the two lines, relative to how far the meeting point is.
      const V3 n = source_ray.direction.cross(dest_ray.direction);
      if (n.norm() < 1e-9L) continue;
      const LD gap = std::abs((dest_ray.origin - source_ray.origin).dot(n)) / n.norm();
      miss.add(double(gap / (tp.source.radius + std::abs(*p.source_distance))));
      ++checked;
    }
  }
  std::printf(
      "[ Huang ] Cor. 2.3: rays of (x1, y1) and (x2, y1) miss by at most %.3g (relative, %d "
      "pairs)\n",
      miss.value, checked);
  EXPECT_GT(checked, 50000);
  EXPECT_LT(miss.value, 1e-12);
}

// Example 2 of Huang Sec. 2.1 (single-centre panoramas, R = 0, the pose of Example 1): every
// epipolar curve passes through the epipole, the destination's image of the source centre.
TEST(Polycentric, SingleCentreCurvesMeetAtTheEpipole) {
  const Eigen::Matrix3d rotation = (Eigen::AngleAxisd(deg_to_rad(-1), Eigen::Vector3d::UnitX()) *
                                    Eigen::AngleAxisd(deg_to_rad(-1), Eigen::Vector3d::UnitY()) *
                                    Eigen::AngleAxisd(deg_to_rad(2), Eigen::Vector3d::UnitZ()))
                                       .toRotationMatrix();
  const Eigen::Vector3d t(2000, 300, 1500);
  const int width = 1000;  // gamma = 0.36 degrees
  const TestPair tp =
      make_test_pair(0, 35, deg_to_rad(45), width, 0, 35, deg_to_rad(65), width, rotation, t);
  const auto epipoles = tp.pair.destination().project(rotation * (-t));
  ASSERT_TRUE(epipoles.has_value());
  ASSERT_EQ(epipoles->size(), 1u);
  const auto epipole = epipoles->front();
  test::Random rnd(505);
  for (int i = 0; i < 20; ++i) {
    const double x1 = rnd.uniform(0, width), y1 = rnd.uniform(-30, 30);
    const auto p = epipolar_point_general(tp.pair, x1, y1, epipole.x);
    ASSERT_TRUE(p.has_value());
    ASSERT_EQ(p->status, EpipolarStatus::defined);
    EXPECT_NEAR(*p->y2, epipole.y, 1e-9 * (1 + std::abs(epipole.y)));
    EXPECT_NEAR(*p->source_distance, 0, 1e-9);
  }
}

// Zero denominators, nearly parallel rays, omega = 0 or 180 degrees, R = 0 and wild input: an
// honest status, never inf or NaN.
TEST(Polycentric, HardCasesAreAnsweredHonestly) {
  // A ray exactly parallel to a column's plane: symmetric pair, omega = 90 degrees, x1 = 0: the
  // column W/2 faces the same way as the ray.
  const TestPair sym = make_test_pair(1, 500, kPi / 2, 4000, 1, 500, 1.5 * kPi, 4000,
                                      Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero());
  ASSERT_EQ(sym.pair.kind(), PairKind::symmetric);
  for (const auto& p :
       {epipolar_point(sym.pair, 0, 10, 2000), epipolar_point_general(sym.pair, 0, 10, 2000)}) {
    ASSERT_TRUE(p.has_value());
    EXPECT_EQ(p->status, EpipolarStatus::parallel);
    EXPECT_FALSE(p->y2.has_value());
    EXPECT_FALSE(p->source_distance.has_value());
  }
  // Column x2 = x1 (omega = 30 degrees): the ray meets it at the shared optical centre, Z_c = 0.
  const TestPair sym30 = make_test_pair(1, 500, kPi / 6, 4000, 1, 500, kTwoPi - kPi / 6, 4000,
                                        Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero());
  ASSERT_EQ(sym30.pair.kind(), PairKind::symmetric);
  for (const auto& p : {epipolar_point(sym30.pair, 100, 10, 100),
                        epipolar_point_general(sym30.pair, 100, 10, 100)}) {
    ASSERT_TRUE(p.has_value());
    EXPECT_EQ(p->status, EpipolarStatus::behind_destination);
    EXPECT_FALSE(p->y2.has_value());
  }

  // Nearly parallel columns of a general pair: y2 stays finite and tends to the vanishing point;
  // brute force projects points far along the ray.
  test::Random rnd(606);
  MaxError near_error;
  int near_points = 0;
  for (int trial = 0; trial < 200; ++trial) {
    const TestPair tp = random_pair(rnd, Pose::general);
    const double x1 = rnd.uniform(0, tp.pair.source().width());
    const double y1 = rnd.uniform(-500, 500);
    const LineRay ray = tp.source.ray(x1, y1);
    for (const LD lambda : {1e6L, 1e9L, 1e12L, 1e15L}) {
      for (const auto& seen : tp.destination.project(ray.origin + lambda * ray.direction)) {
        const auto p = epipolar_point_general(tp.pair, x1, y1, double(seen.x));
        ASSERT_TRUE(p.has_value());
        if (p->status == EpipolarStatus::parallel) continue;  // within 64 ulp of parallel
        ASSERT_EQ(p->status, EpipolarStatus::defined);
        ASSERT_TRUE(std::isfinite(*p->y2) && std::isfinite(*p->source_distance));
        near_error.add(double(std::abs(*p->y2 - seen.y) / std::max<LD>(1, std::abs(seen.y))));
        const auto fast = epipolar_point(tp.pair, x1, y1, double(seen.x));
        ASSERT_TRUE(fast.has_value() && fast->y2.has_value());
        ++near_points;
      }
    }
  }
  std::printf(
      "[ Huang ] nearly parallel columns (points 1e6..1e15 away): largest relative error "
      "%.3g (%d points)\n",
      near_error.value, near_points);
  EXPECT_GT(near_points, 300);
  EXPECT_LT(near_error.value, 1e-5);

  // omega = 0 / 180 degrees, R = 0, and extreme rows: every column answered, nothing non-finite.
  for (const double w : {0.0, kPi}) {
    for (const double r : {0.0, 1.0}) {
      const TestPair tp = make_test_pair(r, 700, w, 720, r, 700, kTwoPi - w, 720,
                                         Eigen::Matrix3d::Identity(), Eigen::Vector3d(0.5, 0.1, 0));
      for (const double y1 : {0.0, 1e-300, 1e300, -1e12}) {
        const auto curve = epipolar_curve(tp.pair, 10, y1);
        ASSERT_TRUE(curve.has_value());
        for (const auto& p : *curve) {
          if (p.y2) {
            EXPECT_TRUE(std::isfinite(*p.y2));
          }
          if (p.source_distance) {
            EXPECT_TRUE(std::isfinite(*p.source_distance));
          }
          EXPECT_EQ(p.y2.has_value(), p.status == EpipolarStatus::defined);
        }
      }
    }
  }
  // R = 0, t = 0: every point of the ray is at the shared centre's column; no integer column of
  // the destination holds the ray, so nothing is defined there.
  const TestPair single = make_test_pair(0, 700, 0.3, 360, 0, 700, 0.3, 360,
                                         Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero());
  const auto single_curve = epipolar_curve(single.pair, 10.5, 3);
  ASSERT_TRUE(single_curve.has_value());
  for (const auto& p : *single_curve) EXPECT_FALSE(p.y2.has_value());

  EXPECT_FALSE(epipolar_point(sym.pair, NAN, 0, 0).has_value());
  EXPECT_FALSE(epipolar_point_general(sym.pair, 0, INFINITY, 0).has_value());
  EXPECT_FALSE(epipolar_curve(sym.pair, 0, NAN).has_value());
  EXPECT_FALSE(sym.pair.source().ray(NAN, 0).has_value());
  EXPECT_FALSE(sym.pair.source().project({0, NAN, 1}).has_value());
  EXPECT_TRUE(sym.pair.source().project({0, 5, 0})->empty());  // on the axis
}

}  // namespace
}  // namespace omnicap
