// Ichimura's virtual 1D cameras (core/include/omnicap/core/virtual_camera.h) against brute force:
// each camera is rebuilt in 3D in long double from a rotation about Y (Eigen's AngleAxis, not
// Eq. 5), a virtual column's view plane is the plane through the camera centre that holds the
// column's pixel ray and the Y axis, polylines are intersected with it by the parametric
// segment-plane formula, and points are projected with plain pinhole arithmetic
// (u = f X/Z, v = f Y/Z). Every test prints the largest relative error it found.

#include "omnicap/core/virtual_camera.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <limits>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "omnicap/core/ring_camera.h"
#include "support/random.h"

namespace omnicap {
namespace {

using LD = long double;
using Vec3L = Eigen::Matrix<LD, 3, 1>;
using Mat3L = Eigen::Matrix<LD, 3, 3>;

// Largest error seen by a test, printed (and recorded) when the test ends.
class Worst {
 public:
  explicit Worst(std::string what) : what_(std::move(what)) {}
  Worst(const Worst&) = delete;
  Worst& operator=(const Worst&) = delete;
  ~Worst() {
    std::printf("[ VirtualCamera ] largest %s: %.3g\n", what_.c_str(), worst_);
    ::testing::Test::RecordProperty(what_, std::to_string(worst_));
  }
  double add(double e) {
    worst_ = std::max(worst_, e);
    return e;
  }
  [[nodiscard]] double value() const { return worst_; }

 private:
  std::string what_;
  double worst_ = 0;
};

// ---------------------------------------------------------------------------------------------
// Brute force in long double

struct BruteCamera {
  Vec3L centre;
  Mat3L world_from_cam;  // columns: image x, image y (= world Y), optical axis
  LD f = 0;
};

BruteCamera brute(const PlanarPose& pose, double f) {
  BruteCamera c;
  c.centre = Vec3L(pose.tx, 0, pose.tz);
  c.world_from_cam =
      Eigen::AngleAxis<LD>(static_cast<LD>(pose.phi), Vec3L::UnitY()).toRotationMatrix();
  c.f = f;
  return c;
}
BruteCamera brute(const PlanarPinhole& camera) {
  return brute(camera.pose, camera.f);
}

Vec3L to_cam(const BruteCamera& c, const Vec3L& world) {
  return c.world_from_cam.transpose() * (world - c.centre);
}

// Pixel offsets from the principal point: (f X/Z, f Y/Z).
struct Pixel {
  LD x = 0, v = 0, depth = 0;
};
Pixel project(const BruteCamera& c, const Vec3L& world) {
  const Vec3L p = to_cam(c, world);
  return {c.f * p.x() / p.z(), c.f * p.y() / p.z(), p.z()};
}

// The world direction of the pixel ray through column x (row 0).
Vec3L column_ray(const BruteCamera& c, LD x) {
  return c.world_from_cam * Vec3L(x, 0, c.f);
}

// The view plane of column x: through the centre, holding the column's ray and the Y axis.
struct BrutePlane {
  Vec3L point;
  Vec3L normal;
  Vec3L direction;  // the column ray, unit
};
BrutePlane view_plane(const BruteCamera& c, LD x) {
  const Vec3L r = column_ray(c, x).normalized();
  return {c.centre, r.cross(Vec3L::UnitY()).normalized(), r};
}

struct BruteHit {
  int segment = 0;
  LD u = 0;
  Vec3L point;
};

// Parametric segment-plane intersection: p(u) = p0 + u (p1 - p0), n . (p(u) - o) = 0.
// `ambiguous` is set when a hit lies within 1e-9 of a vertex or a segment is within 1e-9 of
// parallel, where the count of hits depends on rounding.
std::vector<BruteHit> brute_hits(const BrutePlane& plane, const std::vector<PlanePoint>& polyline,
                                 LD y, bool* ambiguous) {
  std::vector<BruteHit> hits;
  for (std::size_t j = 0; j + 1 < polyline.size(); ++j) {
    const Vec3L p0(polyline[j].x(), y, polyline[j].y());
    const Vec3L p1(polyline[j + 1].x(), y, polyline[j + 1].y());
    const LD denominator = plane.normal.dot(p1 - p0);
    const LD numerator = plane.normal.dot(plane.point - p0);
    if (std::abs(denominator) <= 1e-9L * (p1 - p0).norm()) {
      *ambiguous = true;
      continue;
    }
    const LD u = numerator / denominator;
    if (std::abs(u) < 1e-9L || std::abs(u - 1) < 1e-9L) *ambiguous = true;
    if (u >= 0 && u <= 1) hits.push_back({static_cast<int>(j), u, p0 + u * (p1 - p0)});
  }
  return hits;
}

Vec3L lift(const PlanePoint& p, LD y) {
  return {p.x(), y, p.y()};
}

PlanarPose random_pose(test::Random& rnd, double extent) {
  PlanarPose pose{rnd.uniform(-extent, extent), rnd.uniform(-extent, extent),
                  rnd.uniform(-kPi, kPi)};
  switch (rnd.integer(0, 9)) {  // the angles where the printed Eq. 11 breaks, now and then
    case 0:
      pose.phi = deg_to_rad(90);
      break;
    case 1:
      pose.phi = -deg_to_rad(90);
      break;
    case 2:
      pose.phi = 0;
      break;
    case 3:
      pose.phi = kPi;
      break;
    default:
      break;
  }
  return pose;
}

std::vector<PlanePoint> random_polyline(test::Random& rnd, int vertices, double extent) {
  std::vector<PlanePoint> p;
  for (int j = 0; j < vertices; ++j)
    p.emplace_back(rnd.uniform(-extent, extent), rnd.uniform(-extent, extent));
  return p;
}

double rel(LD a, LD b, LD scale) {
  return static_cast<double>(std::abs(a - b) / scale);
}

// ---------------------------------------------------------------------------------------------
// Eq. 5-9

TEST(VirtualCameraViewPlane, ConventionOfInterfacesMd) {
  // phi = 0 looks along +Z with image x along +X; phi = 90 degrees looks along +X.
  const PlanarPose ahead{1, 2, 0};
  EXPECT_GT(to_camera(ahead, {1, 3}).z, 0);
  EXPECT_EQ(to_camera(ahead, {1, 3}).x, 0);
  EXPECT_GT(to_camera(ahead, {2, 2}).x, 0);
  const PlanarPose side{1, 2, deg_to_rad(90)};
  EXPECT_NEAR(to_camera(side, {2, 2}).z, 1, 1e-15);
  EXPECT_NEAR(to_camera(side, {2, 2}).x, 0, 1e-15);
  EXPECT_NEAR(to_camera(side, {1, 1}).x, 1, 1e-15);  // image x points to -Z
  EXPECT_NEAR(view_plane_residual(side, {7, 2}), 0, 1e-15);
  // The brute-force rotation is the same convention: its optical axis and image x.
  const BruteCamera b = brute(side, 1);
  // (deg_to_rad(90) is pi/2 to double precision: cos of it is 6e-17.)
  EXPECT_NEAR(static_cast<double>((b.world_from_cam.col(2) - Vec3L(1, 0, 0)).norm()), 0, 1e-16);
  EXPECT_NEAR(static_cast<double>((b.world_from_cam.col(0) - Vec3L(0, 0, -1)).norm()), 0, 1e-16);
  EXPECT_NEAR(static_cast<double>((b.world_from_cam.col(1) - Vec3L(0, 1, 0)).norm()), 0, 1e-16);
}

TEST(VirtualCameraViewPlane, CameraCoordinatesAndResidualMatchBruteForce) {
  Worst worst("relative error of Eq. 6/8/9 vs 3D camera frame");
  Worst worst_printed("relative error of the printed (expanded) Eq. 6/8 vs 3D camera frame");
  test::Random rnd(101);
  for (int i = 0; i < 5000; ++i) {
    const PlanarPose pose = random_pose(rnd, 10);
    const PlanePoint p(rnd.uniform(-10, 10), rnd.uniform(-10, 10));
    const LD y = rnd.uniform(-3, 3);
    const Vec3L c = to_cam(brute(pose, 1), lift(p, y));
    const PlanarCameraPoint mine = to_camera(pose, p);
    const LD scale = std::max<LD>((p - pose.centre()).norm(), 1e-3L);
    ASSERT_LT(worst.add(rel(mine.x, c.x(), scale)), 1e-14);
    ASSERT_LT(worst.add(rel(mine.z, c.z(), scale)), 1e-14);
    ASSERT_NEAR(static_cast<double>(c.y()), static_cast<double>(y), 1e-15);  // Eq. 7
    ASSERT_EQ(view_plane_residual(pose, p), mine.x);
    // The printed forms, expanded (Eq. 6, 8 and Eq. 9 as left - right).
    const double cs = std::cos(pose.phi), sn = std::sin(pose.phi);
    const double eq6 = p.x() * cs - p.y() * sn - pose.tx * cs + pose.tz * sn;
    const double eq8 = p.x() * sn + p.y() * cs - pose.tx * sn - pose.tz * cs;
    const double eq9 = (p.x() * cs - p.y() * sn) - (pose.tx * cs - pose.tz * sn);
    const LD big = 1 + p.norm() + pose.centre().norm();  // they cancel at this scale
    worst_printed.add(rel(eq6, c.x(), big));
    worst_printed.add(rel(eq8, c.z(), big));
    ASSERT_LT(rel(eq9, c.x(), big), 1e-14);
  }
}

TEST(VirtualCameraViewPlane, ColumnCameraIsThePinholeColumn) {
  Worst worst_dir("direction error of column_camera vs pixel ray (rad)");
  Worst worst_row("relative error of 1D rows vs pinhole rows");
  test::Random rnd(102);
  for (int i = 0; i < 5000; ++i) {
    const PlanarPinhole cam{random_pose(rnd, 10), rnd.uniform(100, 3000)};
    const double x = rnd.uniform(-1.5, 1.5) * cam.f;
    const auto k = column_camera(cam, x);
    ASSERT_TRUE(k.has_value()) << k.error().message();
    const BruteCamera b = brute(cam);
    const Vec3L r = column_ray(b, x).normalized();
    const Vec3L mine(std::sin(k->pose.phi), 0, std::cos(k->pose.phi));
    ASSERT_LT(worst_dir.add(static_cast<double>((mine - r).norm())), 1e-15);
    ASSERT_EQ(k->pose.tx, cam.pose.tx);
    ASSERT_EQ(k->pose.tz, cam.pose.tz);
    // A point on the column's view plane at depth t along the ray and height y: the pinhole row
    // f Y/Z equals the 1D row f_k y / t.
    const LD t = rnd.uniform(0.1, 50), y = rnd.uniform(-5, 5);
    const Pixel px = project(b, b.centre + t * r + Vec3L(0, y, 0));
    ASSERT_LT(rel(px.x, x, cam.f), 1e-13);
    ASSERT_LT(worst_row.add(rel(k->f * y / t, px.v, std::abs(px.v))), 1e-14);
  }
  EXPECT_FALSE(column_camera({{0, 0, 0}, 0}, 1).has_value());
  EXPECT_FALSE(column_camera({{0, 0, 0}, 500}, std::nan("")).has_value());
  EXPECT_FALSE(
      column_camera({{0, 0, std::numeric_limits<double>::infinity()}, 500}, 1).has_value());
}

// ---------------------------------------------------------------------------------------------
// View plane against polyline

TEST(VirtualCameraIntersect, MatchesParametricSegmentPlaneIntersection) {
  Worst worst("relative error of polyline hits vs long-double segment-plane intersection");
  Worst worst_conditioned("same, divided by the conditioning 1/sin(angle to the plane)");
  test::Random rnd(103);
  int compared = 0, skipped = 0, hits_total = 0;
  for (int i = 0; i < 4000; ++i) {
    const PlanarPinhole view{random_pose(rnd, 5), rnd.uniform(200, 2000)};
    const double x = rnd.uniform(-1, 1) * view.f;
    const std::vector<PlanePoint> polyline = random_polyline(rnd, rnd.integer(2, 12), 10);
    const auto column = column_camera(view, x);
    ASSERT_TRUE(column.has_value());
    const auto mine = intersect_view_plane(column->pose, polyline);
    ASSERT_TRUE(mine.has_value()) << mine.error().message();
    bool ambiguous = false;
    const LD y = rnd.uniform(-2, 2);  // the plane is vertical: any height gives the same hits
    const BrutePlane plane = view_plane(brute(view), x);
    const std::vector<BruteHit> expected = brute_hits(plane, polyline, y, &ambiguous);
    if (ambiguous) {
      ++skipped;
      continue;
    }
    ++compared;
    ASSERT_EQ(mine->size(), expected.size()) << "config " << i;
    LD scale = 1 + view.pose.centre().norm();
    for (const PlanePoint& p : polyline) scale = std::max<LD>(scale, p.norm());
    for (std::size_t h = 0; h < expected.size(); ++h) {
      const PolylineHit& m = (*mine)[h];
      const BruteHit& e = expected[h];
      ASSERT_EQ(m.segment, e.segment);
      ASSERT_FALSE(m.vertex.has_value());
      const PlanePoint& p0 = polyline[static_cast<std::size_t>(e.segment)];
      const PlanePoint& p1 = polyline[static_cast<std::size_t>(e.segment) + 1];
      const Vec3L seg = lift(p1, 0) - lift(p0, 0);
      const LD cond = seg.norm() / std::abs(plane.normal.dot(seg));
      const double err =
          worst.add(static_cast<double>((lift(m.point, y) - e.point).norm() / scale));
      ASSERT_LT(worst_conditioned.add(err / static_cast<double>(cond)), 1e-14);
      ASSERT_LT(std::abs(m.u - static_cast<double>(e.u)), 1e-12 * static_cast<double>(cond));
      const LD lambda = (e.point - plane.point).dot(plane.direction);
      ASSERT_LT(rel(m.lambda, lambda, scale), 1e-13 * static_cast<double>(cond));
      // The hit is on the 3D view plane and, when in front, projects onto column x.
      if (lambda > 1e-3L * scale) {
        const Pixel px = project(brute(view), lift(m.point, y));
        ASSERT_LT(rel(px.x, x, view.f), 1e-10 * static_cast<double>(cond));
      }
      ++hits_total;
    }
  }
  EXPECT_GT(compared, 3900);
  EXPECT_GT(hits_total, 4000);
  std::printf(
      "[ VirtualCamera ] polyline configs compared %d, near a vertex or parallel %d, hits %d\n",
      compared, skipped, hits_total);
}

TEST(VirtualCameraIntersect, ParallelSegmentsNeverDivideByZero) {
  const PlanarPose line{0, 0, 0};  // the plane x = 0
  // Parallel and apart: nothing.
  auto hits = intersect_view_plane(line, std::vector<PlanePoint>{{1, 0}, {1, 5}});
  ASSERT_TRUE(hits.has_value());
  EXPECT_TRUE(hits->empty());
  // Lying in the plane: both ends, flagged, and no crossing reported on the neighbours.
  hits = intersect_view_plane(line, std::vector<PlanePoint>{{-1, 0}, {0, 1}, {0, 3}, {1, 4}});
  ASSERT_TRUE(hits.has_value());
  ASSERT_EQ(hits->size(), 2u);
  EXPECT_EQ((*hits)[0].vertex, 1);
  EXPECT_EQ((*hits)[1].vertex, 2);
  EXPECT_TRUE((*hits)[0].collinear && (*hits)[1].collinear);
  EXPECT_EQ((*hits)[0].point, PlanePoint(0, 1));
  EXPECT_EQ((*hits)[0].lambda, 1);
  EXPECT_EQ((*hits)[1].lambda, 3);
  // A repeated vertex on the plane (a zero-length segment): both copies, finite.
  hits = intersect_view_plane(line, std::vector<PlanePoint>{{-1, 0}, {0, 2}, {0, 2}, {1, 4}});
  ASSERT_TRUE(hits.has_value());
  ASSERT_EQ(hits->size(), 2u);
  EXPECT_EQ((*hits)[0].point, (*hits)[1].point);
  // Nearly parallel, crossing: exact answers where brute force divides by 2e-10.
  hits = intersect_view_plane(line, std::vector<PlanePoint>{{-1e-10, 0}, {1e-10, 1000}});
  ASSERT_TRUE(hits.has_value());
  ASSERT_EQ(hits->size(), 1u);
  EXPECT_EQ((*hits)[0].u, 0.5);
  EXPECT_EQ((*hits)[0].point.y(), 500);
  EXPECT_EQ((*hits)[0].point.x(), 0);
  EXPECT_FALSE((*hits)[0].vertex.has_value());
  // Within the rounding of its coordinates of the plane, the segment lies in it: both ends.
  hits = intersect_view_plane(line, std::vector<PlanePoint>{{-1e-300, 0}, {1e-300, 1000}});
  ASSERT_TRUE(hits.has_value());
  ASSERT_EQ(hits->size(), 2u);
  EXPECT_TRUE((*hits)[0].collinear && (*hits)[1].collinear);
  EXPECT_EQ((*hits)[1].point.y(), 1000);
  // Nearly parallel at random small angles, against long double.
  Worst worst("relative error of nearly parallel hits vs long double (conditioning removed)");
  test::Random rnd(104);
  int collinear = 0;
  for (int i = 0; i < 3000; ++i) {
    const PlanarPose pose = random_pose(rnd, 5);
    const double angle = std::pow(10.0, rnd.uniform(-15, -6)) * (rnd.integer(0, 1) ? 1 : -1);
    const double along = rnd.uniform(-5, 5), half = rnd.uniform(0.5, 20),
                 at = rnd.uniform(-0.9, 0.9);
    // A segment through the ray point at `along`, tilted by `angle` from the ray.
    const double a = pose.phi + angle;
    const PlanePoint centre =
        pose.centre() + along * PlanePoint(std::sin(pose.phi), std::cos(pose.phi));
    const PlanePoint dir(std::sin(a), std::cos(a));
    const std::vector<PlanePoint> seg{centre - (1 + at) * half * dir,
                                      centre + (1 - at) * half * dir};
    const auto h = intersect_view_plane(pose, seg);
    ASSERT_TRUE(h.has_value());
    bool ambiguous = false;
    const BrutePlane plane = view_plane(brute(pose, 1), 0);
    const auto e = brute_hits(plane, seg, 0, &ambiguous);
    ASSERT_LE(h->size(), 2u);
    if (h->size() == 2) {  // within rounding of the plane: both ends, as a collinear segment
      ASSERT_TRUE((*h)[0].collinear && (*h)[1].collinear);
      ++collinear;
    }
    for (const PolylineHit& hit : *h) {
      ASSERT_TRUE(hit.point.allFinite() && std::isfinite(hit.lambda) && std::isfinite(hit.u));
      ASSERT_GE(hit.u, 0);
      ASSERT_LE(hit.u, 1);
    }
    if (ambiguous || e.size() != 1 || h->size() != 1) continue;
    const Vec3L s = lift(seg[1], 0) - lift(seg[0], 0);
    const LD cond = s.norm() / std::abs(plane.normal.dot(s));
    const LD scale = 1 + seg[0].norm() + seg[1].norm() + pose.centre().norm();
    ASSERT_LT(
        worst.add(static_cast<double>((lift((*h)[0].point, 0) - e[0].point).norm() / scale / cond)),
        1e-14);
  }
  std::printf(
      "[ VirtualCamera ] nearly parallel segments within rounding of the plane: %d of 3000\n",
      collinear);
}

TEST(VirtualCameraIntersect, VertexHitsComeBackOnce) {
  const PlanarPose line{0, 0, 0};
  // The plane crosses the polyline at a vertex.
  auto hits = intersect_view_plane(line, std::vector<PlanePoint>{{-1, 2}, {0, 3}, {1, 4}});
  ASSERT_TRUE(hits.has_value());
  ASSERT_EQ(hits->size(), 1u);
  EXPECT_EQ((*hits)[0].vertex, 1);
  EXPECT_EQ((*hits)[0].segment, 1);
  EXPECT_EQ((*hits)[0].u, 0);
  EXPECT_EQ((*hits)[0].polyline_index(), 1);
  EXPECT_FALSE((*hits)[0].collinear);
  // It touches the polyline at a vertex without crossing: still one hit.
  hits = intersect_view_plane(line, std::vector<PlanePoint>{{-1, 2}, {0, 3}, {-1, 4}});
  ASSERT_TRUE(hits.has_value());
  ASSERT_EQ(hits->size(), 1u);
  EXPECT_EQ((*hits)[0].vertex, 1);
  // At the first and the last vertex.
  hits = intersect_view_plane(line, std::vector<PlanePoint>{{0, -2}, {1, 3}, {0, 4}});
  ASSERT_TRUE(hits.has_value());
  ASSERT_EQ(hits->size(), 2u);
  EXPECT_EQ((*hits)[0].vertex, 0);
  EXPECT_EQ((*hits)[0].lambda, -2);  // behind the camera: the whole line is intersected
  EXPECT_EQ((*hits)[1].vertex, 2);
  EXPECT_EQ((*hits)[1].segment, 1);
  EXPECT_EQ((*hits)[1].u, 1);
  EXPECT_EQ((*hits)[1].polyline_index(), 2);
  EXPECT_EQ(nearest_hit_ahead(*hits)->vertex, 2);
  // phi = 90 degrees and a vertex at z = t_z: cos(pi/2) is 6e-17 in double, so the vertex is on
  // the plane only up to rounding; it must come back once, at the vertex.
  const PlanarPose side{0.5, 2, deg_to_rad(90)};
  hits = intersect_view_plane(side, std::vector<PlanePoint>{{3, 1}, {4, 2}, {5, 3}});
  ASSERT_TRUE(hits.has_value());
  ASSERT_EQ(hits->size(), 1u);
  EXPECT_NEAR(((*hits)[0].point - PlanePoint(4, 2)).norm(), 0, 1e-15);
  EXPECT_NEAR((*hits)[0].lambda, 3.5, 1e-15);
  EXPECT_NEAR((*hits)[0].polyline_index(), 1, 1e-15);
  // Random polylines whose vertices are put on the plane: each vertex comes back exactly once.
  test::Random rnd(105);
  for (int i = 0; i < 2000; ++i) {
    const PlanarPose pose{rnd.uniform(-3, 3), rnd.uniform(-3, 3), rnd.uniform(-kPi, kPi)};
    std::vector<PlanePoint> polyline = random_polyline(rnd, rnd.integer(3, 8), 6);
    const std::size_t on =
        static_cast<std::size_t>(rnd.integer(0, static_cast<int>(polyline.size()) - 1));
    polyline[on] =
        pose.centre() + rnd.uniform(-5, 5) * PlanePoint(std::sin(pose.phi), std::cos(pose.phi));
    const auto h = intersect_view_plane(pose, polyline);
    ASSERT_TRUE(h.has_value());
    int near_vertex = 0;
    for (const PolylineHit& hit : *h) {
      if ((hit.point - polyline[on]).norm() < 1e-9) {
        ++near_vertex;
        ASSERT_EQ(hit.vertex, static_cast<int>(on)) << "config " << i;
        ASSERT_EQ(hit.point, polyline[on]);
      }
    }
    ASSERT_EQ(near_vertex, 1) << "config " << i;
  }
}

TEST(VirtualCameraIntersect, NoIntersectionAndBadInput) {
  const PlanarPose line{0, 0, 0};
  auto hits = intersect_view_plane(line, std::vector<PlanePoint>{{1, 0}, {2, 5}, {3, -1}});
  ASSERT_TRUE(hits.has_value());
  EXPECT_TRUE(hits->empty());
  EXPECT_FALSE(nearest_hit_ahead(*hits).has_value());
  // Only behind the camera: hits, but none ahead.
  hits = intersect_view_plane(line, std::vector<PlanePoint>{{-1, -3}, {1, -3}});
  ASSERT_TRUE(hits.has_value());
  ASSERT_EQ(hits->size(), 1u);
  EXPECT_EQ((*hits)[0].lambda, -3);
  EXPECT_FALSE(nearest_hit_ahead(*hits).has_value());
  EXPECT_FALSE(intersect_view_plane(line, std::vector<PlanePoint>{}).has_value());
  EXPECT_FALSE(intersect_view_plane(line, std::vector<PlanePoint>{{1, 1}}).has_value());
  const auto nan_vertex =
      intersect_view_plane(line, std::vector<PlanePoint>{{1, 1}, {std::nan(""), 0}});
  ASSERT_FALSE(nan_vertex.has_value());
  EXPECT_EQ(nan_vertex.error().where, "polyline[1]");
  EXPECT_FALSE(intersect_view_plane({0, 0, std::nan("")}, std::vector<PlanePoint>{{1, 1}, {2, 2}})
                   .has_value());
  const auto overflow =
      intersect_view_plane({0, 0, 0.7}, std::vector<PlanePoint>{{1.7e308, -1.7e308}, {0, 1}});
  EXPECT_FALSE(overflow.has_value());
}

TEST(VirtualCameraIntersect, FacingPlane) {
  const PlanarPose view{1, 2, deg_to_rad(90)};
  const auto plane = facing_plane(view, 3, 10);
  ASSERT_TRUE(plane.has_value());
  ASSERT_EQ(plane->size(), 2u);
  EXPECT_NEAR(((*plane)[0] - PlanePoint(4, 12)).norm(), 0, 1e-14);  // left: against image x
  EXPECT_NEAR(((*plane)[1] - PlanePoint(4, -8)).norm(), 0, 1e-14);
  for (const PlanePoint& p : *plane) EXPECT_NEAR(to_camera(view, p).z, 3, 1e-14);
  EXPECT_FALSE(facing_plane(view, 0, 1).has_value());
  EXPECT_FALSE(facing_plane(view, 1, -1).has_value());
  EXPECT_FALSE(facing_plane(view, std::numeric_limits<double>::infinity(), 1).has_value());
}

// ---------------------------------------------------------------------------------------------
// Eq. 10-12

// The printed Eq. 11 with its one-argument arctangent.
double printed_tau(const PlanarPose& cam, const PlanePoint& p) {
  const double a = (p.x() - cam.tx) / (p.y() - cam.tz);
  return std::atan((a - std::tan(cam.phi)) / (1 + a * std::tan(cam.phi)));
}

TEST(VirtualCameraColumn, TauAndColumnMatchPinholeProjection) {
  Worst worst_d("relative error of d_ik (Eq. 12) vs pinhole projection, per max(|d|, f)");
  Worst worst_d_cond("same, divided by the conditioning |p - t| / z_cam");
  Worst worst_tau("error of tau_ik (Eq. 11) vs long double (rad)");
  Worst worst_printed("deviation of the printed Eq. 11 from it where well-conditioned (rad)");
  test::Random rnd(106);
  int in_front = 0;
  for (int i = 0; i < 6000; ++i) {
    const PlanarPinhole cam{random_pose(rnd, 10), rnd.uniform(40, 3000)};
    PlanePoint p(rnd.uniform(-10, 10), rnd.uniform(-10, 10));
    if (rnd.integer(0, 9) == 0) p.y() = cam.pose.tz;  // z_f = t_z exactly
    const auto col = column_of_point(cam, p);
    const Vec3L c = to_cam(brute(cam), lift(p, 0));
    const auto tau = ray_angle(cam.pose, p);
    ASSERT_TRUE(tau.has_value());
    ASSERT_LT(worst_tau.add(static_cast<double>(std::abs(*tau - std::atan2(c.x(), c.z())))), 1e-14);
    // Eq. 10 holds for the two-argument tau.
    const double phi_t = cam.pose.phi + *tau;
    ASSERT_NEAR(std::cos(phi_t) * (p.x() - cam.pose.tx), std::sin(phi_t) * (p.y() - cam.pose.tz),
                1e-13 * (1 + (p - cam.pose.centre()).norm()));
    if (c.z() < -1e-12L * c.norm()) {
      ASSERT_FALSE(col.has_value()) << "a point behind the camera has no column";
      continue;
    }
    if (c.z() <= 1e-12L * c.norm()) {  // beside it: a refusal or a finite (huge) column
      if (col) {
        ASSERT_TRUE(std::isfinite(col->column));
      }
      continue;
    }
    ASSERT_TRUE(col.has_value()) << col.error().message();
    ++in_front;
    const Pixel px = project(brute(cam), lift(p, 0));
    // d = f x / z loses accuracy as the point nears the side of the camera: cond = |p - t| / z.
    const double d_err = worst_d.add(rel(col->column, px.x, std::max<LD>(std::abs(px.x), cam.f)));
    ASSERT_LT(worst_d_cond.add(d_err / static_cast<double>(c.norm() / c.z())), 1e-15);
    ASSERT_EQ(col->tau, *tau);
    ASSERT_LT(rel(col->depth, c.z(), c.norm()), 1e-14);
    // The printed form agrees where its ratios are tame (and the point is in front).
    if (std::abs(std::cos(cam.pose.phi)) > 0.1 && std::abs(p.y() - cam.pose.tz) > 0.1 &&
        std::abs(c.z()) > 0.1L * c.norm()) {
      ASSERT_LT(worst_printed.add(std::abs(printed_tau(cam.pose, p) - *tau)), 1e-12);
    }
  }
  EXPECT_GT(in_front, 2500);
}

TEST(VirtualCameraColumn, HardCasesOfEq11) {
  // phi_i = 90 degrees and z_f = t_z: the printed Eq. 11 is inf/inf = NaN; the point is straight
  // ahead, tau = 0 (up to the 6e-17 of cos(pi/2) in double).
  const PlanarPinhole cam{{1, 2, deg_to_rad(90)}, 480};
  const PlanePoint ahead(4, 2);
  EXPECT_TRUE(std::isnan(printed_tau(cam.pose, ahead)));
  auto col = column_of_point(cam, ahead);
  ASSERT_TRUE(col.has_value());
  EXPECT_NEAR(col->tau, 0, 1e-15);
  EXPECT_NEAR(col->column, 0, 1e-12);
  EXPECT_NEAR(col->depth, 3, 1e-15);
  // phi_i = 90 degrees, the point 45 degrees to image x (towards -Z).
  col = column_of_point(cam, {4, -1});
  ASSERT_TRUE(col.has_value());
  EXPECT_NEAR(col->tau, kPi / 4, 1e-15);
  EXPECT_NEAR(col->column, 480, 1e-12);
  // z_f = t_z with phi = 0: the point is beside the camera (Eq. 11's a = inf, tau = 90 degrees):
  // no column, where Eq. 12 would be f tan(pi/2).
  const PlanarPinhole front{{1, 2, 0}, 480};
  EXPECT_NEAR(*ray_angle(front.pose, {3, 2}), kPi / 2, 1e-15);
  EXPECT_FALSE(column_of_point(front, {3, 2}).has_value());
  // Behind the camera: the printed Eq. 11 folds it onto a column in front; we refuse.
  const PlanePoint behind(2, 1);
  EXPECT_NEAR(printed_tau(front.pose, behind), -kPi / 4, 1e-15);
  EXPECT_NEAR(*ray_angle(front.pose, behind), 3 * kPi / 4, 1e-15);
  const auto refused = column_of_point(front, behind);
  ASSERT_FALSE(refused.has_value());
  EXPECT_NE(refused.error().reason.find("behind"), std::string::npos);
  // 1 + a tan(phi) = 0 (Eq. 11's denominator): the point is beside the camera.
  const PlanarPinhole turned{{0, 0, deg_to_rad(45)}, 480};
  EXPECT_NEAR(std::abs(*ray_angle(turned.pose, {1, -1})), kPi / 2, 1e-15);
  EXPECT_FALSE(column_of_point(turned, {1, -1}).has_value());
  // The camera centre itself.
  EXPECT_FALSE(ray_angle(front.pose, front.pose.centre()).has_value());
  EXPECT_FALSE(column_of_point(front, front.pose.centre()).has_value());
  // Nearly beside: a huge but finite column, or a refusal, never inf.
  const auto nearly = column_of_point(front, {1 + 1e300, 2 + 1e-300});
  if (nearly) {
    EXPECT_TRUE(std::isfinite(nearly->column));
  }
  EXPECT_FALSE(column_of_point({{0, 0, 0}, -1}, {0, 1}).has_value());
}

// ---------------------------------------------------------------------------------------------
// Eq. 13-17

// The scaling factor by brute force: the ratio of the rows at which the virtual pinhole camera
// and the database camera see the point (x_g, y, z_g).
LD brute_scale(const PlanarPinhole& view, const PlanarPinhole& source, const PlanePoint& p, LD y) {
  return project(brute(view), lift(p, y)).v / project(brute(source), lift(p, y)).v;
}

TEST(VirtualCameraScaling, MatchesRowRatioOfPinholeProjections) {
  Worst worst("relative error of s_k (Eq. 13-17) vs pinhole row ratio");
  Worst worst_polar("error of polar z_ik + z_k (Eq. 19-20) vs Eq. 14/17, relative to the radii");
  Worst worst_polar_s("relative error of polar s_k (Eq. 19-20) vs pinhole row ratio");
  Worst worst_printed("relative deviation of Eq. 13 with the pinhole f_i, f_k from the row ratio");
  test::Random rnd(107);
  int checked = 0;
  for (int i = 0; i < 6000; ++i) {
    const PlanarPinhole view{random_pose(rnd, 5), rnd.uniform(100, 3000)};
    const double x = rnd.uniform(-1, 1) * view.f;
    const PlanarPinhole source{random_pose(rnd, 5), rnd.uniform(40, 3000)};
    const std::vector<PlanePoint> proxy = random_polyline(rnd, rnd.integer(2, 6), 12);
    const auto column = column_camera(view, x);
    ASSERT_TRUE(column.has_value());
    const auto hits = intersect_view_plane(column->pose, proxy);
    ASSERT_TRUE(hits.has_value());
    const auto hit = nearest_hit_ahead(*hits);
    if (!hit) continue;
    const PlanePoint& p = hit->point;
    const auto s = scaling_factor(*column, source, p);
    const auto sp = scaling_factor_polar(*column, source, p);
    const Vec3L in_source = to_cam(brute(source), lift(p, 0));
    if (in_source.z() <= 0) {
      ASSERT_FALSE(s.has_value());
      ASSERT_FALSE(sp.has_value());
      continue;
    }
    // Keep to points a little away from either centre and from beside the source camera.
    if (hit->lambda < 1e-3 || in_source.z() < 1e-3L * in_source.norm() || in_source.norm() < 1e-3L)
      continue;
    ASSERT_TRUE(s.has_value()) << s.error().message();
    ASSERT_TRUE(sp.has_value()) << sp.error().message();
    const LD y = rnd.uniform(0.1, 3) * (rnd.integer(0, 1) ? 1 : -1);
    const LD expected = brute_scale(view, source, p, y);
    ASSERT_LT(worst.add(rel(s->s, expected, expected)), 1e-11) << "config " << i;
    // Eq. 13 with the pinhole focal lengths, as printed: off by cos(omega_k) / cos(tau'_ik).
    const double printed = view.f * s->z_ik / (source.f * s->z_k);
    worst_printed.add(rel(printed, expected, expected));
    ASSERT_LT(
        rel(printed, expected * std::cos(std::atan2(x, view.f)) / std::cos(s->tau_prime), expected),
        1e-11);
    const LD scale = 1 + p.norm() + source.pose.centre().norm() + view.pose.centre().norm();
    // The polar form cancels at the scale of the radii: compare at that scale.
    ASSERT_LT(worst_polar.add(rel(sp->z_ik, s->z_ik, scale) + rel(sp->z_k, s->z_k, scale)), 1e-11);
    ASSERT_LT(worst_polar_s.add(rel(sp->s, expected, expected)), 1e-6);
    // The terms: tau' is the angle of p in the source, z_ik its distance, z_k its depth.
    ASSERT_NEAR(s->tau_prime,
                std::atan2(static_cast<double>(in_source.x()), static_cast<double>(in_source.z())),
                1e-14);
    ASSERT_LT(rel(s->z_ik, in_source.norm(), in_source.norm()), 1e-13);
    ASSERT_LT(rel(s->f_i, std::hypot(source.f, source.f * std::tan(s->tau_prime)), s->f_i), 1e-12);
    ++checked;
  }
  EXPECT_GT(checked, 1000);
  std::printf("[ VirtualCamera ] scaling configurations checked: %d\n", checked);
}

TEST(VirtualCameraScaling, PrintedEq15NeedsTauPrime) {
  // Focal surface and proxy apart: Eq. 15 as printed (phi'_i = phi_i + tau_ik, with tau_ik of the
  // focal point) measures z_ik along a direction that misses the proxy point; with tau'_ik
  // (Eq. 16) it is the proxy point's distance and s matches the projections.
  Worst worst("relative deviation of the printed Eq. 15 from the pinhole row ratio");
  test::Random rnd(108);
  for (int i = 0; i < 500; ++i) {
    const PlanarPinhole view{{rnd.uniform(-1, 1), rnd.uniform(-3, -2), rnd.uniform(-0.3, 0.3)},
                             960};
    const PlanarPinhole source{{rnd.uniform(-1, 1), 0, rnd.uniform(-0.3, 0.3)}, 480};
    const auto column = column_camera(view, rnd.uniform(-300, 300));
    ASSERT_TRUE(column.has_value());
    const PlanePoint dir(std::sin(column->pose.phi), std::cos(column->pose.phi));
    const PlanePoint focal = view.pose.centre() + rnd.uniform(5, 7) * dir;
    const PlanePoint proxy = view.pose.centre() + rnd.uniform(9, 14) * dir;
    const auto tau = column_of_point(source, focal);
    const auto s = scaling_factor(*column, source, proxy);
    ASSERT_TRUE(tau && s);
    const LD expected = brute_scale(view, source, proxy, 1);
    ASSERT_LT(rel(s->s, expected, expected), 1e-12);
    const double phi_printed = source.pose.phi + tau->tau;
    const double z_ik_printed = (proxy.x() - source.pose.tx) * std::sin(phi_printed) +
                                (proxy.y() - source.pose.tz) * std::cos(phi_printed);
    const double s_printed = s->s * z_ik_printed / s->z_ik;
    worst.add(rel(s_printed, expected, expected));
    // Where the two surfaces meet, the printed form is the same.
    const auto same = scaling_factor(*column, source, focal);
    const double z_same = (focal.x() - source.pose.tx) * std::sin(phi_printed) +
                          (focal.y() - source.pose.tz) * std::cos(phi_printed);
    ASSERT_NEAR(z_same / same->z_ik, 1, 1e-14);
  }
  EXPECT_GT(worst.value(), 1e-4) << "the printed Eq. 15 should visibly disagree";
}

TEST(VirtualCameraScaling, PaperNumbersAndTheSliceRowScale) {
  // Sec. 4: f_i = 480 and f_k = 960 (POV-Ray), f_i = 46 and f_k = 91 (Cambodia). A virtual
  // camera at a database camera's pose zooms by f_k / f_i in every column.
  for (const auto& [fi, fk] : {std::pair{480.0, 960.0}, std::pair{46.0, 91.0}}) {
    const PlanarPose pose{0.3, -0.2, deg_to_rad(90)};
    const PlanarPinhole source{pose, fi}, view{pose, fk};
    for (const double x : {-400.0, -37.5, 0.0, 12.0, 400.0}) {
      const auto column = column_camera(view, x);
      const PlanePoint p =
          pose.centre() + 5.0 * PlanePoint(std::sin(column->pose.phi), std::cos(column->pose.phi));
      const auto s = scaling_factor(*column, source, p);
      ASSERT_TRUE(s.has_value());
      EXPECT_NEAR(s->s, fk / fi, 1e-13 * fk / fi) << "x = " << x;
      EXPECT_NEAR(column_of_point(source, p)->column, x * fi / fk, 1e-10);
    }
  }
  // geometry.md: a slice's row k = cy + (v - cy) cos(omega) is Eq. 13 for a cylindrical 1D
  // camera of focal length fy sharing its centre and direction with the source column.
  // (With the pinhole f_i in Eq. 13 as printed, s would be 1.)
  const Intrinsics ideal{1024, 1024, 610.0, 610.0, 511.5, 511.5};
  for (const double omega_deg : {-40.0, -10.0, 0.0, 25.0, 44.0}) {
    const double omega = deg_to_rad(omega_deg);
    const PlanarPinhole source{{0.2, 0.1, 0.7}, ideal.fx};
    const Camera1D cylinder{{0.2, 0.1, 0.7 + omega}, ideal.fy};
    const PlanePoint p =
        source.pose.centre() + 3.0 * PlanePoint(std::sin(0.7 + omega), std::cos(0.7 + omega));
    const auto s = scaling_factor(cylinder, source, p);
    ASSERT_TRUE(s.has_value());
    const double v = 900;
    EXPECT_NEAR(s->s, (slice_row_of_source_row(ideal, v, omega) - ideal.cy) / (v - ideal.cy),
                1e-14);
  }
}

TEST(VirtualCameraScaling, HardCases) {
  const PlanarPinhole source{{0, 0, 0}, 480};
  const Camera1D column{{0, -2, 0}, 960};
  // The proxy point at the virtual camera (z_k = 0) or behind it.
  EXPECT_FALSE(scaling_factor(column, source, {0, -2}).has_value());
  EXPECT_FALSE(scaling_factor(column, source, {0, -3}).has_value());
  // At the source camera, beside it, behind it.
  EXPECT_FALSE(scaling_factor(column, source, {0, 0}).has_value());
  EXPECT_FALSE(scaling_factor({{-2, 0, deg_to_rad(90)}, 960}, source, {1, 0}).has_value());
  const auto behind = scaling_factor({{0, 2, kPi}, 960}, source, {0, -1});
  ASSERT_FALSE(behind.has_value());
  EXPECT_NE(behind.error().reason.find("database camera"), std::string::npos);
  // Bad cameras.
  EXPECT_FALSE(scaling_factor({{0, -2, 0}, 0}, source, {0, 1}).has_value());
  EXPECT_FALSE(scaling_factor(column, {{0, 0, 0}, std::nan("")}, {0, 1}).has_value());
  EXPECT_FALSE(scaling_factor(column, source, {std::nan(""), 1}).has_value());
  // phi = 90 degrees for both and z_g = t_z: fine.
  const auto side =
      scaling_factor({{-2, 1, deg_to_rad(90)}, 960}, {{0, 1, deg_to_rad(90)}, 480}, {3, 1});
  ASSERT_TRUE(side.has_value());
  EXPECT_NEAR(side->s, 960.0 * 3 / (480.0 * 5), 1e-14);
  // Every outcome on the polar side too.
  EXPECT_FALSE(scaling_factor_polar(column, source, {0, -2}).has_value());
  EXPECT_FALSE(scaling_factor_polar(column, source, {0, 0}).has_value());
}

// ---------------------------------------------------------------------------------------------
// Appendix A

// Where the line of a 1D camera leaves the circle |p| = radius going forward (long double).
std::optional<PlanePoint> exit_of_circle(const PlanarPose& pose, LD radius) {
  const LD ox = pose.tx, oz = pose.tz, dx = std::sin(static_cast<LD>(pose.phi)),
           dz = std::cos(static_cast<LD>(pose.phi));
  const LD b = ox * dx + oz * dz, c = ox * ox + oz * oz - radius * radius;
  const LD disc = b * b - c;
  if (disc < 0) return std::nullopt;
  const LD t = -b + std::sqrt(disc);
  if (t <= 0) return std::nullopt;
  return PlanePoint(static_cast<double>(ox + t * dx), static_cast<double>(oz + t * dz));
}

TEST(VirtualCameraPolar, AgreesWithGeneralOnAnExactCircle) {
  // A continuous circular ray database (concentric mosaics): for a virtual column inside the
  // circle the source camera sits where the ray leaves the circle, at xi, looking outward
  // (phi = xi), along a tangent (phi = xi + 90 deg) or obliquely; the proxy is a facing plane.
  Worst worst("relative error of polar vs general s_k on an exact circle");
  Worst worst_bf("relative error of polar s_k vs pinhole row ratio on an exact circle");
  test::Random rnd(109);
  int checked = 0;
  for (int i = 0; i < 4000; ++i) {
    const double radius = rnd.uniform(0.2, 3);
    const double r0 = rnd.uniform(0, 0.9) * radius, a0 = rnd.uniform(-kPi, kPi);
    const PlanarPinhole view{{r0 * std::sin(a0), r0 * std::cos(a0), rnd.uniform(-kPi, kPi)},
                             rnd.uniform(200, 2000)};
    const auto column = column_camera(view, rnd.uniform(-0.8, 0.8) * view.f);
    const auto at = exit_of_circle(column->pose, radius);
    ASSERT_TRUE(at.has_value());
    const double xi = std::atan2(at->x(), at->y());
    const double turn =
        std::array{0.0, deg_to_rad(90), -deg_to_rad(90),
                   rnd.uniform(-1.2, 1.2)}[static_cast<std::size_t>(rnd.integer(0, 3))];
    const PlanarPinhole source{{at->x(), at->y(), xi + turn}, rnd.uniform(200, 2000)};
    const auto plane = facing_plane(view.pose, rnd.uniform(1.5, 6) * radius, 1e3 * radius);
    const auto hit = nearest_hit_ahead(*intersect_view_plane(column->pose, *plane));
    ASSERT_TRUE(hit.has_value());
    const auto s = scaling_factor(*column, source, hit->point);
    const auto sp = scaling_factor_polar(*column, source, hit->point);
    if (!s) {
      ASSERT_FALSE(sp.has_value());
      continue;
    }
    ASSERT_TRUE(sp.has_value());
    ASSERT_LT(worst.add(rel(sp->s, s->s, s->s)), 1e-11) << "config " << i;
    const LD expected = brute_scale(view, source, hit->point, 0.7L);
    ASSERT_LT(worst_bf.add(rel(sp->s, expected, expected)), 1e-11);
    ++checked;
  }
  EXPECT_GT(checked, 2000);
}

TEST(VirtualCameraPolar, AgreesWithGeneralOnACircleApproximatingPolyline) {
  // 360 cameras on a circle looking outward, as the vertices of the camera path; the virtual view
  // inside; focal surface and proxy a 720-gon of a larger circle. The scale of every source from
  // plan_virtual_column equals the polar form with R_i the radius and xi_i the camera's angle.
  Worst worst("relative error of polar vs general s_k on a 360-gon path");
  const double radius = 0.5;
  std::vector<PlanarPinhole> path;
  for (int j = 0; j < 361; ++j) {  // closed: the last camera repeats the first
    const double xi = kTwoPi * j / 360;
    path.push_back({{radius * std::sin(xi), radius * std::cos(xi), xi}, 480});
  }
  std::vector<PlanePoint> scene;
  for (int j = 0; j <= 720; ++j)
    scene.emplace_back(4 * std::sin(kTwoPi * j / 720), 4 * std::cos(kTwoPi * j / 720));
  test::Random rnd(110);
  int checked = 0;
  for (int i = 0; i < 300; ++i) {
    const PlanarPinhole view{
        {rnd.uniform(-0.15, 0.15), rnd.uniform(-0.15, 0.15), rnd.uniform(-kPi, kPi)}, 960};
    const double x = rnd.uniform(-500, 500);
    ColumnPlanOptions options;
    options.source_half_width = 400;
    const auto plan = plan_virtual_column(view, x, path, scene, scene, options);
    ASSERT_TRUE(plan.has_value()) << plan.error().message();
    EXPECT_GT(plan->path_hit.lambda, 0);  // the crossing ahead: the one behind looks away
    for (const ColumnSource& src : plan->sources) {
      const PlanarPinhole& cam = path[static_cast<std::size_t>(src.camera)];
      const auto sp = scaling_factor_polar(plan->camera, cam, *plan->proxy_point);
      ASSERT_TRUE(sp.has_value());
      ASSERT_LT(worst.add(rel(sp->s, src.scale, src.scale)), 1e-12);
      const LD expected = brute_scale(view, cam, *plan->proxy_point, -1.3L);
      ASSERT_LT(rel(src.scale, expected, expected), 1e-12);
      ++checked;
    }
  }
  EXPECT_GT(checked, 600);
}

TEST(VirtualCameraPolar, RootChoiceAndOrigin) {
  // Inward-looking cameras on a circle (an object rig), proxy point near the centre: the polar
  // depth needs the negative root, which the printed Eq. 19 (always +) misses.
  const double radius = 2;
  const double xi = 0.4;
  const PlanarPinhole source{{radius * std::sin(xi), radius * std::cos(xi), xi + kPi}, 480};
  // Between the camera and the centre: ahead of the camera, behind the origin along phi'.
  const PlanePoint p(0.5 * std::sin(xi + 0.3), 0.5 * std::cos(xi + 0.3));
  const auto dir = ray_angle({0, -5, 0.1}, p);
  ASSERT_TRUE(dir.has_value());
  const Camera1D column{{0, -5, 0.1 + *dir}, 960};  // the 1D camera whose ray passes through p
  const auto general = scaling_factor(column, source, p);
  const auto polar = scaling_factor_polar(column, source, p);
  ASSERT_TRUE(general && polar);
  EXPECT_NEAR(polar->z_ik, general->z_ik, 1e-14);
  EXPECT_NEAR(polar->s, general->s, 1e-14);
  const double printed =
      std::sqrt(std::pow(p.norm(), 2) - std::pow(radius * std::sin(xi - general->phi_prime), 2)) -
      radius * std::cos(xi - general->phi_prime);
  EXPECT_GT(std::abs(printed - general->z_ik), 0.1) << "the + root is wrong here";
  // The proxy point at the origin: Eq. 19 divides by d_k = 0; the polar form here does not.
  const auto at_origin = scaling_factor_polar({{0, -5, 0}, 960}, {{0, 2, kPi}, 480}, {0, 0});
  ASSERT_TRUE(at_origin.has_value());
  EXPECT_NEAR(at_origin->z_ik, 2, 1e-15);
  EXPECT_NEAR(at_origin->z_k, 5, 1e-15);
  EXPECT_NEAR(at_origin->s, 960.0 * 2 / (480.0 * 5), 1e-15);
  // A camera at the origin (R_i = 0, xi_i undefined): z_ik = d_k.
  EXPECT_NEAR(polar_depth({3, 4}, 0, 0, std::atan2(3, 4)), 5, 1e-15);
}

// ---------------------------------------------------------------------------------------------
// Steps 1-8

// Checks one planned column against brute force: the path crossing is on the ray, each source's
// column sees the focal point, each scale is the pinhole row ratio, the weights are the Gaussian
// of Step 8 and, where the focal surface is the proxy, a virtual pixel read through the plan lands
// on the same scene point as the virtual pixel itself. Returns the largest relative error.
double check_plan(const VirtualColumn& plan, const PlanarPinhole& view, double x,
                  const std::vector<PlanarPinhole>& path, bool focal_is_proxy) {
  double worst = 0;
  const BruteCamera v = brute(view);
  const BrutePlane plane = view_plane(v, x);
  const LD scale = 1 + view.pose.centre().norm() + plan.focal_point.norm();
  // Steps 2, 3, 6: the points lie on the column's view plane.
  EXPECT_LT(std::abs(plane.normal.dot(lift(plan.path_hit.point, 0) - plane.point)) / scale, 1e-13L);
  EXPECT_LT(std::abs(plane.normal.dot(lift(plan.focal_point, 0) - plane.point)) / scale, 1e-13L);
  EXPECT_NEAR(static_cast<double>(project(v, lift(plan.focal_point, 0)).x), x, 1e-9 * view.f);
  double total = 0;
  const double q = plan.path_hit.polyline_index();
  for (const ColumnSource& src : plan.sources) {
    const PlanarPinhole& cam = path[static_cast<std::size_t>(src.camera)];
    const BruteCamera c = brute(cam);
    // Steps 4-5.
    const Pixel f_px = project(c, lift(plan.focal_point, 0));
    EXPECT_GT(f_px.depth, 0);
    worst = std::max(worst, rel(src.column, f_px.x, std::max<LD>(std::abs(f_px.x), c.f)));
    // Step 7.
    if (plan.proxy_point) {
      const LD expected = brute_scale(view, cam, *plan.proxy_point, 0.9L);
      worst = std::max(worst, rel(src.scale, expected, expected));
    }
    // Step 8: weights in proportion to exp(-(j - q)^2 / 8).
    EXPECT_NEAR(
        src.weight / plan.sources.front().weight,
        std::exp(-(std::pow(src.camera - q, 2) - std::pow(plan.sources.front().camera - q, 2)) / 8),
        1e-12);
    total += src.weight;
    if (focal_is_proxy && plan.proxy_point) {
      // Render: virtual pixel (x, v) reads source pixel (column, v / scale); both rays meet the
      // same scene point (x_g, y, z_g) of the proxy.
      const LD vrow = 123.25L;
      const Vec3L r_virtual = v.world_from_cam * Vec3L(x, vrow, v.f);
      const Vec3L r_source = c.world_from_cam * Vec3L(src.column, vrow / src.scale, c.f);
      // Where each ray crosses the vertical line through the proxy point.
      const auto height_at = [&](const BruteCamera& b, const Vec3L& r) {
        const Vec3L to = lift(*plan.proxy_point, 0) - b.centre;
        const LD t = (to.x() * r.x() + to.z() * r.z()) / (r.x() * r.x() + r.z() * r.z());
        return (b.centre + t * r).y();
      };
      const LD y_virtual = height_at(v, r_virtual), y_source = height_at(c, r_source);
      worst = std::max(worst, rel(y_source, y_virtual, std::abs(y_virtual)));
    }
  }
  EXPECT_NEAR(total, 1, 1e-14);
  return worst;
}

TEST(VirtualCameraPlan, LinearPathWithTheViewBehindAndInFront) {
  // Fig. 1: cameras on a line (x in [-1, 1], z = 0) looking along +Z, f_i = 480; the virtual
  // camera (f_k = 960) behind the path and, as in Fig. 5, moved forward past it.
  Worst worst("relative error of planned columns (linear path) vs brute force");
  std::vector<PlanarPinhole> path;
  for (int j = 0; j <= 200; ++j) path.push_back({{-1 + 0.01 * j, 0, 0}, 480});
  ColumnPlanOptions options;
  options.source_half_width = 320;
  for (const double tz : {-1.5, -0.4, 0.3, 1.2}) {
    const PlanarPinhole view{{0.1, tz, 0.05}, 960};
    const auto plane = facing_plane(view.pose, 4, 100);
    for (double x = -480; x <= 480; x += 16) {
      const auto plan = plan_virtual_column(view, x, path, *plane, *plane, options);
      ASSERT_TRUE(plan.has_value()) << "tz " << tz << " x " << x << ": " << plan.error().message();
      ASSERT_EQ(plan->sources.size(), 3u);
      EXPECT_EQ(plan->path_hit.lambda<0, tz> 0);  // in front of the path: the crossing is behind
      EXPECT_NEAR(plan->path_hit.point.y(), 0, 1e-15);
      EXPECT_EQ(plan->nearest_camera,
                static_cast<int>(std::floor(plan->path_hit.polyline_index() + 0.5)));
      worst.add(check_plan(*plan, view, x, path, true));
    }
  }
  EXPECT_LT(worst.value(), 1e-11);
}

TEST(VirtualCameraPlan, SinePathOfTheExperiment) {
  // Sec. 4: a sine camera path (depth changes between the cameras and the scene), focal surface
  // and proxy planes at the scene's depth, f_i = 480, f_k = 960, the view moved forward. The
  // chosen crossing is the valid one nearest the view, which brute force re-derives.
  Worst worst("relative error of planned columns (sine path) vs brute force");
  std::vector<PlanarPinhole> path;
  for (int j = 0; j <= 900; ++j) {
    const double px = -3 + 6.0 * j / 900;
    path.push_back({{px, 0.3 * std::sin(3 * px), 0}, 480});
  }
  std::vector<PlanePoint> scene{{-50, 5}, {50, 5}};
  std::vector<PlanePoint> focal{{-50, 4}, {50, 4}};
  ColumnPlanOptions options;
  options.source_half_width = 320;
  test::Random rnd(111);
  int planned = 0;
  for (int i = 0; i < 400; ++i) {
    const PlanarPinhole view{{rnd.uniform(-1, 1), rnd.uniform(-1.5, 1.5), rnd.uniform(-0.3, 0.3)},
                             960};
    const double x = rnd.uniform(-480, 480);
    const auto plan = plan_virtual_column(view, x, path, focal, scene, options);
    if (!plan) {
      EXPECT_FALSE(plan.error().reason.empty());
      continue;
    }
    ++planned;
    worst.add(check_plan(*plan, view, x, path, false));
    // Re-derive the choice: among crossings whose nearest camera sees the focal point (in front,
    // within the half width, before it along the ray), the smallest |lambda|.
    std::vector<PlanePoint> vertices;
    for (const auto& c : path) vertices.push_back(c.pose.centre());
    const auto hits = intersect_view_plane(plan->camera.pose, vertices);
    double best = std::numeric_limits<double>::infinity();
    for (const PolylineHit& h : *hits) {
      const auto& cam = path[static_cast<std::size_t>(std::floor(h.polyline_index() + 0.5))];
      const Pixel px = project(brute(cam), lift(plan->focal_point, 0));
      const PlanePoint dir(std::sin(plan->camera.pose.phi), std::cos(plan->camera.pose.phi));
      const double before = (cam.pose.centre() - view.pose.centre()).dot(dir);
      const double focal_lambda = (plan->focal_point - view.pose.centre()).dot(dir);
      if (px.depth > 0 && std::abs(px.x) <= 320 && before < focal_lambda)
        best = std::min(best, std::abs(h.lambda));
    }
    EXPECT_EQ(std::abs(plan->path_hit.lambda), best);
  }
  EXPECT_GT(planned, 300);
  EXPECT_LT(worst.value(), 1e-11);
}

TEST(VirtualCameraPlan, ApertureAtThePathEnds) {
  std::vector<PlanarPinhole> path;
  for (int j = 0; j < 5; ++j) path.push_back({{0.1 * j, 0, 0}, 500});
  const auto plane = facing_plane({0, 0, 0}, 3, 10);
  // The column's ray crosses the path at its first camera: cameras 0, 1, 2.
  const PlanarPinhole view{{0, -1, 0}, 800};
  auto plan = plan_virtual_column(view, 0, path, *plane, *plane);
  ASSERT_TRUE(plan.has_value()) << plan.error().message();
  ASSERT_EQ(plan->sources.size(), 3u);
  EXPECT_EQ(plan->path_hit.vertex, 0);
  EXPECT_EQ(plan->sources[0].camera, 0);
  EXPECT_EQ(plan->sources[2].camera, 2);
  EXPECT_NEAR(plan->sources[1].weight / plan->sources[0].weight, std::exp(-1.0 / 8), 1e-15);
  EXPECT_NEAR(plan->sources[2].weight / plan->sources[0].weight, std::exp(-4.0 / 8), 1e-15);
  EXPECT_NEAR(plan->sources[0].column, 0, 1e-12);
  EXPECT_NEAR(plan->sources[0].scale, 800.0 * 3 / (500.0 * 4), 1e-14);
  // One camera, huge and tiny variances: weights stay finite and sum to 1.
  ColumnPlanOptions options;
  options.aperture = 1;
  plan = plan_virtual_column(view, 0, path, *plane, *plane, options);
  ASSERT_TRUE(plan.has_value());
  ASSERT_EQ(plan->sources.size(), 1u);
  EXPECT_EQ(plan->sources[0].weight, 1);
  options.aperture = 5;
  options.aperture_variance = 1e-300;
  plan = plan_virtual_column(view, 0, path, *plane, *plane, options);
  ASSERT_TRUE(plan.has_value());
  EXPECT_EQ(plan->sources.size(), 5u);
  EXPECT_EQ(plan->sources[0].weight, 1);
  for (const auto& s : plan->sources) EXPECT_TRUE(std::isfinite(s.weight));
  options.aperture_variance = 1e300;
  plan = plan_virtual_column(view, 0, path, *plane, *plane, options);
  ASSERT_TRUE(plan.has_value());
  for (const auto& s : plan->sources) EXPECT_NEAR(s.weight, 0.2, 1e-15);
}

TEST(VirtualCameraPlan, HardCasesAnsweredWithReasons) {
  std::vector<PlanarPinhole> path;
  for (int j = 0; j <= 20; ++j) path.push_back({{-1 + 0.1 * j, 0, 0}, 480});
  const PlanarPinhole view{{0, -1, 0}, 960};
  const auto plane = facing_plane(view.pose, 4, 100);
  const auto reason = [](const Result<VirtualColumn>& r) {
    return r ? std::string() : r.error().message();
  };
  // The ray runs along the camera path (phi = 90 degrees, on its line; cos(pi/2) is 6e-17 in
  // double, so the path lies a hair beside the plane): every camera there would see the focal
  // point beside it.
  const PlanarPinhole along{{-2, 0, deg_to_rad(90)}, 960};
  auto plan = plan_virtual_column(along, 0, path, *facing_plane(along.pose, 4, 100),
                                  *facing_plane(along.pose, 4, 100));
  ASSERT_FALSE(plan.has_value());
  EXPECT_NE(reason(plan).find("camera path"), std::string::npos) << reason(plan);
  // The ray runs exactly along a camera path whose cameras look along it: every vertex is a
  // collinear hit; the one nearest the view supplies the column.
  std::vector<PlanarPinhole> line;
  for (int j = 0; j <= 10; ++j) line.push_back({{0, -0.5 + 0.25 * j, 0}, 480});
  plan = plan_virtual_column(view, 0, line, *plane, *plane);
  ASSERT_TRUE(plan.has_value()) << reason(plan);
  EXPECT_TRUE(plan->path_hit.collinear);
  EXPECT_EQ(plan->path_hit.vertex, 0);
  EXPECT_EQ(plan->nearest_camera, 0);
  ASSERT_EQ(plan->sources.size(), 3u);
  for (const auto& s : plan->sources) {
    EXPECT_EQ(s.column, 0);
    const double z_cam = line[static_cast<std::size_t>(s.camera)].pose.tz;
    EXPECT_NEAR(s.scale, 960.0 * (3 - z_cam) / (480.0 * 4), 1e-14);
  }
  // A ray that misses the path.
  const std::vector<PlanarPinhole> short_path{{{0.5, 0, 0}, 480}, {{0.6, 0, 0}, 480}};
  plan = plan_virtual_column(view, 0, short_path, *plane, *plane);
  ASSERT_FALSE(plan.has_value());
  EXPECT_NE(reason(plan).find("does not cross"), std::string::npos) << reason(plan);
  // A proxy the ray misses; without scaling, the proxy is not needed.
  const std::vector<PlanePoint> narrow{{1, 3}, {2, 3}};
  plan = plan_virtual_column(view, 0, path, *plane, narrow);
  ASSERT_FALSE(plan.has_value());
  EXPECT_NE(reason(plan).find("proxy"), std::string::npos) << reason(plan);
  ColumnPlanOptions no_scaling;
  no_scaling.scaling = false;
  plan = plan_virtual_column(view, 0, path, *plane, narrow, no_scaling);
  ASSERT_TRUE(plan.has_value()) << reason(plan);
  EXPECT_FALSE(plan->proxy_point.has_value());
  for (const auto& s : plan->sources) EXPECT_EQ(s.scale, 1);
  // The focal surface behind the view.
  const std::vector<PlanePoint> behind{{-5, -3}, {5, -3}};
  plan = plan_virtual_column(view, 0, path, behind, *plane);
  ASSERT_FALSE(plan.has_value());
  EXPECT_NE(reason(plan).find("focal surface"), std::string::npos) << reason(plan);
  // The focal point between the view and the path: no camera lies before it along the ray.
  const std::vector<PlanePoint> near{{-5, -0.5}, {5, -0.5}};
  EXPECT_FALSE(plan_virtual_column(view, 0, path, near, *plane).has_value());
  // A column outside every database frame.
  ColumnPlanOptions narrow_frames;
  narrow_frames.source_half_width = 10;
  EXPECT_FALSE(plan_virtual_column(view, 900, path, *plane, *plane, narrow_frames).has_value());
  // The proxy point at a source camera: that camera drops out, the others remain.
  const std::vector<PlanePoint> through_camera{{-5, 0}, {5, 0}};
  plan = plan_virtual_column(view, 0, path, *plane, through_camera);
  ASSERT_FALSE(plan.has_value());  // every camera of the path lies on that proxy: z_cam = 0
  // Bad options and inputs.
  ColumnPlanOptions bad;
  bad.aperture = 0;
  EXPECT_FALSE(plan_virtual_column(view, 0, path, *plane, *plane, bad).has_value());
  bad = {};
  bad.aperture_variance = 0;
  EXPECT_FALSE(plan_virtual_column(view, 0, path, *plane, *plane, bad).has_value());
  bad = {};
  bad.source_half_width = -1;
  EXPECT_FALSE(plan_virtual_column(view, 0, path, *plane, *plane, bad).has_value());
  EXPECT_FALSE(plan_virtual_column(view, 0, std::vector<PlanarPinhole>{path[0]}, *plane, *plane)
                   .has_value());
  EXPECT_FALSE(plan_virtual_column(view, std::nan(""), path, *plane, *plane).has_value());
  EXPECT_FALSE(plan_virtual_column({{0, -1, 0}, -5}, 0, path, *plane, *plane).has_value());
  EXPECT_FALSE(
      plan_virtual_column(view, 0, path, std::vector<PlanePoint>{{1, 1}}, *plane).has_value());
}

// ---------------------------------------------------------------------------------------------
// Never inf or NaN

bool finite(const PolylineHit& h) {
  return h.point.allFinite() && std::isfinite(h.lambda) && std::isfinite(h.u);
}
bool finite(const ScalingFactor& s) {
  return std::isfinite(s.s) && std::isfinite(s.tau_prime) && std::isfinite(s.phi_prime) &&
         std::isfinite(s.z_ik) && std::isfinite(s.z_k) && std::isfinite(s.f_i) && s.s > 0;
}

// The planar pose is geometry.md's camera: its transform sends the viewing direction to +z and
// image x to +x, and a ring camera's planar pose is exactly the ideal pose of its ring angle.
TEST(VirtualCameraPose, AsACameraTransformAndOnTheRing) {
  const PlanarPose pose{0.3, -1.2, deg_to_rad(35)};
  const CamFromWorld t = cam_from_world(pose);
  EXPECT_LT((t.centre() - Eigen::Vector3d(0.3, 0, -1.2)).norm(), 1e-15);
  const Eigen::Vector3d ahead =
      t.apply(Eigen::Vector3d(0.3 + std::sin(pose.phi), 0.5, -1.2 + std::cos(pose.phi)));
  EXPECT_LT((ahead - Eigen::Vector3d(0, 0.5, 1)).norm(), 1e-12);
  const PlanePoint p(2, 3);
  const PlanarCameraPoint planar = to_camera(pose, p);
  const Eigen::Vector3d cam = t.apply(Eigen::Vector3d(p.x(), 0, p.y()));
  EXPECT_NEAR(cam.x(), planar.x, 1e-12);
  EXPECT_NEAR(cam.z(), planar.z, 1e-12);
  for (const double alpha_deg : {0.0, 22.5, 90.0, 200.0, 359.0}) {
    const CamFromWorld ring = cam_from_world(ring_pose(deg_to_rad(alpha_deg), 0.2));
    const CamFromWorld ideal = ideal_cam_from_world(deg_to_rad(alpha_deg), 0.2);
    EXPECT_LT((ring.rotation - ideal.rotation).norm(), 1e-12) << alpha_deg;
    EXPECT_LT((ring.translation - ideal.translation).norm(), 1e-12) << alpha_deg;
  }
}

// A ring of cameras is a closed path: a ray that leaves the ring between the last camera and
// the first crosses the segment that joins them, and its aperture takes cameras from both sides
// of the join. As an open polyline the same ring has no such segment, and the ray's only other
// crossing (behind the view) has cameras looking away.
TEST(VirtualCameraPlan, AClosedRingIsCrossedBetweenItsLastAndFirstCameras) {
  constexpr int kCameras = 8;
  constexpr double kRadius = 0.2;
  std::vector<PlanarPinhole> ring;
  for (int k = 0; k < kCameras; ++k) {
    const double alpha = 2 * kPi * k / kCameras;  // geometry.md: centre r (cos a, 0, -sin a)
    ring.push_back({{kRadius * std::cos(alpha), -kRadius * std::sin(alpha), alpha + kPi / 2}, 300});
  }
  // From the centre, towards azimuth -22.5 degrees: between camera 7 and camera 0.
  const PlanarPinhole view{{0, 0, deg_to_rad(-22.5) + kPi / 2}, 300};
  const auto plane = facing_plane(view.pose, 5, 50);
  ASSERT_TRUE(plane);
  ColumnPlanOptions options;
  options.closed_path = true;
  const auto plan = plan_virtual_column(view, 0, ring, *plane, *plane, options);
  ASSERT_TRUE(plan) << plan.error().message();
  EXPECT_EQ(plan->nearest_camera, 0);
  EXPECT_NEAR(plan->path_hit.polyline_index(), 7.5, 1e-9);
  ASSERT_EQ(plan->sources.size(), 3U);
  std::vector<int> cameras;
  for (const ColumnSource& source : plan->sources) cameras.push_back(source.camera);
  EXPECT_NE(std::find(cameras.begin(), cameras.end(), 7), cameras.end());
  EXPECT_NE(std::find(cameras.begin(), cameras.end(), 0), cameras.end());
  double weight_7 = 0;
  double weight_0 = 0;
  for (const ColumnSource& source : plan->sources) {
    if (source.camera == 7) weight_7 = source.weight;
    if (source.camera == 0) weight_0 = source.weight;
  }
  EXPECT_NEAR(weight_7, weight_0, 1e-12);  // both half a camera from the crossing

  // The polar form gives the same scales.
  options.polar_scaling = true;
  const auto polar = plan_virtual_column(view, 0, ring, *plane, *plane, options);
  ASSERT_TRUE(polar) << polar.error().message();
  ASSERT_EQ(polar->sources.size(), plan->sources.size());
  for (std::size_t i = 0; i < plan->sources.size(); ++i) {
    EXPECT_NEAR(polar->sources[i].scale, plan->sources[i].scale, 1e-9);
  }

  options = {};
  const auto open = plan_virtual_column(view, 0, ring, *plane, *plane, options);
  ASSERT_FALSE(open);
  EXPECT_EQ(open.error().where, "camera path");
}

TEST(VirtualCameraRobustness, NoInfOrNaNForAnyInput) {
  test::Random rnd(112);
  const double inf = std::numeric_limits<double>::infinity();
  const auto value = [&](double reference) {
    switch (rnd.integer(0, 11)) {
      case 0:
        return 0.0;
      case 1:
        return reference;  // equal to another coordinate: z_f = t_z, a point at a centre
      case 2:
        return reference + 1e-300;
      case 3:
        return 1e300 * (rnd.integer(0, 1) ? 1 : -1);
      case 4:
        return 1e-300;
      case 5:
        return rnd.integer(0, 20) == 0 ? std::nan("") : inf;
      case 6:
        return deg_to_rad(90) * rnd.integer(-4, 4);
      default:
        return rnd.uniform(-10, 10);
    }
  };
  int answered = 0, refused = 0;
  for (int i = 0; i < 20000; ++i) {
    const PlanarPinhole cam{{value(0), value(0), value(0)},
                            rnd.integer(0, 5) ? rnd.uniform(1, 2000) : value(1)};
    const PlanarPinhole other{{value(cam.pose.tx), value(cam.pose.tz), value(cam.pose.phi)},
                              rnd.uniform(1, 2000)};
    const PlanePoint p(value(cam.pose.tx), value(cam.pose.tz));
    std::vector<PlanePoint> polyline{
        p, {value(p.x()), value(p.y())}, {value(cam.pose.tx), value(p.y())}};
    const auto column = column_camera(cam, value(0));
    if (column) {
      ASSERT_TRUE(std::isfinite(column->pose.phi) && std::isfinite(column->f) && column->f > 0);
    }
    const PlanarPose ray = column ? column->pose : cam.pose;
    const auto hits = intersect_view_plane(ray, polyline);
    if (hits) {
      for (const auto& h : *hits) ASSERT_TRUE(finite(h)) << "config " << i;
    }
    const auto tau = ray_angle(cam.pose, p);
    if (tau) {
      ASSERT_TRUE(std::isfinite(*tau));
    }
    const auto col = column_of_point(cam, p);
    if (col) {
      ASSERT_TRUE(std::isfinite(col->tau) && std::isfinite(col->column) &&
                  std::isfinite(col->depth));
    }
    if (column) {
      const auto s = scaling_factor(*column, other, p);
      const auto sp = scaling_factor_polar(*column, other, p);
      if (s) {
        ASSERT_TRUE(finite(*s)) << "config " << i;
      }
      if (sp) {
        ASSERT_TRUE(finite(*sp)) << "config " << i;
      }
      (s ? answered : refused) += 1;
      if (!s) {
        ASSERT_FALSE(s.error().reason.empty());
      }
    }
    const auto plane = facing_plane(cam.pose, value(1), value(1));
    if (plane) {
      for (const auto& q : *plane) ASSERT_TRUE(q.allFinite());
    }
    std::vector<PlanarPinhole> path{cam, other, {{value(0), value(0), value(0)}, 500}};
    const auto plan = plan_virtual_column(cam, value(0), path, polyline, polyline);
    if (plan) {
      ASSERT_TRUE(finite(plan->path_hit) && plan->focal_point.allFinite());
      for (const auto& s : plan->sources)
        ASSERT_TRUE(std::isfinite(s.weight) && std::isfinite(s.column) && std::isfinite(s.scale) &&
                    std::isfinite(s.tau));
    } else {
      ASSERT_FALSE(plan.error().message().empty());
    }
  }
  std::printf("[ VirtualCamera ] degenerate scaling inputs answered %d, refused %d\n", answered,
              refused);
}

}  // namespace
}  // namespace omnicap
