// The sim backend's ray casting and textures against brute force: every analytic intersection
// against marching the ray through the shape's implicit function, the scene's nearest hit
// against the nearest of all shapes, and the textures' band limit against their spectrum.

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "omnicap/core/ring_camera.h"
#include "omnicap/drivers/sim/raycast.h"
#include "omnicap/drivers/sim/texture.h"
#include "sim_test_support.h"
#include "support/random.h"

namespace omnicap::drivers::sim {
namespace {

using config::SceneObject;
using config::ShapeKind;

/// The shape as an implicit function g(p) (a crossing is a sign change) and whether a point of
/// the zero set belongs to the surface: signed distances for solids, the carrier surface with a
/// validity test for open ones.
struct Implicit {
  double value;
  bool valid;
};
Implicit implicit(const SceneObject& o, const Eigen::Vector3d& p) {
  switch (o.shape) {
    case ShapeKind::sphere:
      return {p.norm() - o.radius, true};
    case ShapeKind::box: {
      const Eigen::Vector3d q = p.cwiseAbs() - o.size / 2;
      return {q.cwiseMax(0.0).norm() + std::min(q.maxCoeff(), 0.0), true};
    }
    case ShapeKind::plane:
      return {p.y(), true};
    case ShapeKind::disc:
      return {p.y(), std::hypot(p.x(), p.z()) <= o.radius};
    case ShapeKind::cylinder: {
      const double radial = std::hypot(p.x(), p.z()) - o.radius;
      const double axial = std::abs(p.y()) - o.height / 2;
      if (!o.caps) return {radial, axial <= 0};
      return {std::min(std::max(radial, axial), 0.0) +
                  std::hypot(std::max(radial, 0.0), std::max(axial, 0.0)),
              true};
    }
    case ShapeKind::board: {
      const double m = o.board_margin_m();
      return {p.z(), p.x() >= -m && p.x() <= o.board.width_m() + m && p.y() >= -m &&
                         p.y() <= o.board.height_m() + m};
    }
  }
  return {0, false};
}

/// The first crossing of the ray with the surface found by stepping `step` along it and
/// bisecting each sign change; nullopt when none is found in (t_min, t_max).
std::optional<double> march(const SceneObject& o, const Eigen::Vector3d& origin,
                            const Eigen::Vector3d& d, double t_min, double t_max, double step) {
  double t0 = t_min;
  Implicit g0 = implicit(o, origin + t0 * d);
  for (double t1 = t_min + step; t0 < t_max; t1 += step) {
    t1 = std::min(t1, t_max);
    const Implicit g1 = implicit(o, origin + t1 * d);
    if ((g0.value < 0) != (g1.value < 0)) {
      double lo = t0, hi = t1;
      for (int i = 0; i < 100; ++i) {
        const double mid = (lo + hi) / 2;
        ((implicit(o, origin + mid * d).value < 0) == (g0.value < 0) ? lo : hi) = mid;
      }
      const double t = (lo + hi) / 2;
      if (implicit(o, origin + t * d).valid && t > t_min) return t;
    }
    t0 = t1;
    g0 = g1;
  }
  return std::nullopt;
}

std::vector<SceneObject> test_shapes() {
  std::vector<SceneObject> shapes;
  SceneObject s;
  s.shape = ShapeKind::sphere;
  s.radius = 0.7;
  shapes.push_back(s);
  s.shape = ShapeKind::box;
  s.size = Eigen::Vector3d(0.4, 1.2, 0.9);
  shapes.push_back(s);
  s.shape = ShapeKind::plane;
  shapes.push_back(s);
  s.shape = ShapeKind::disc;
  s.radius = 0.8;
  shapes.push_back(s);
  s.shape = ShapeKind::cylinder;
  s.radius = 0.5;
  s.height = 1.4;
  s.caps = false;
  shapes.push_back(s);
  s.caps = true;
  shapes.push_back(s);
  return shapes;
}

TEST(Intersect, AgreesWithRayMarchingForEveryShape) {
  test::Random random(41);
  constexpr double kStep = test::kSlowBuild ? 5e-3 : 2e-3, kMax = 8.0;
  for (const SceneObject& o : test_shapes()) {
    const std::string name = std::string(config::to_string(o.shape)) + (o.caps ? " with caps" : "");
    int hits = 0, misses = 0, from_inside = 0, marched = 0;
    const int rays = test::points(300);  // fewer in sanitizer builds: the bounds below scale
    for (int i = 0; i < rays; ++i) {
      // Origins outside and inside; directions at the shape half of the time.
      const Eigen::Vector3d origin =
          i % 3 == 0 ? random.vector(-0.15, 0.15) : random.vector(-2.5, 2.5);
      Eigen::Vector3d d = i % 2 == 0 ? Eigen::Vector3d(random.vector(-1, 1))
                                     : Eigen::Vector3d(random.vector(-0.7, 0.7) - origin);
      if (d.norm() < 1e-3) continue;
      d.normalize();
      const auto analytic = intersect_shape(o, origin, d, kMinHitDistance, kMax);
      const auto brute = march(o, origin, d, kMinHitDistance, kMax, kStep);
      if (brute) {
        ++marched;
        ASSERT_TRUE(analytic) << name << ": ray marching hits at " << *brute;
        EXPECT_LE(analytic->distance, *brute + 1e-7) << name;
      }
      if (!analytic) {
        ++misses;
        continue;
      }
      ++hits;
      from_inside += implicit(o, origin).value < 0;
      const Eigen::Vector3d p = origin + analytic->distance * d;
      const Implicit g = implicit(o, p);
      EXPECT_NEAR(g.value, 0, 1e-9) << name << ": the hit is on the surface";
      EXPECT_TRUE(g.valid || std::abs(std::hypot(p.x(), p.z()) - o.radius) < 1e-9 ||
                  std::abs(std::abs(p.y()) - o.height / 2) < 1e-9)
          << name;
      if (brute) {
        // Ray marching can step over a grazing crossing, never over a whole chord.
        EXPECT_NEAR(analytic->distance, *brute, 1e-7) << name;
      }
      // The normal is the implicit function's gradient (outward), by central differences.
      const double h = 1e-6;
      Eigen::Vector3d gradient;
      for (int k = 0; k < 3; ++k) {
        Eigen::Vector3d e = Eigen::Vector3d::Zero();
        e[k] = h;
        gradient[k] = (implicit(o, p + e).value - implicit(o, p - e).value) / (2 * h);
      }
      if (gradient.norm() > 0.5 &&
          (o.shape != ShapeKind::box || (p.cwiseAbs() - o.size / 2).cwiseAbs().minCoeff() < 1e-9)) {
        const double agreement = std::abs(gradient.normalized().dot(analytic->normal));
        EXPECT_NEAR(analytic->normal.norm(), 1, 1e-12) << name;
        EXPECT_GT(agreement, 1 - 1e-4) << name << " normal " << analytic->normal.transpose()
                                       << " vs gradient " << gradient.transpose();
      }
    }
    EXPECT_GT(hits, rays / 5) << name;
    EXPECT_GT(marched, hits * 9 / 10) << name << ": ray marching finds nearly every hit";
    EXPECT_GT(misses, rays / 30) << name;
    if (o.shape != ShapeKind::plane && o.shape != ShapeKind::disc) {
      EXPECT_GT(from_inside, 0) << name;
    }
  }
}

TEST(Intersect, RespectsTheDistanceWindow) {
  SceneObject ball;
  ball.radius = 1;
  const Eigen::Vector3d origin(-5, 0, 0), d(1, 0, 0);
  EXPECT_NEAR(intersect_shape(ball, origin, d, 0, 100)->distance, 4, 1e-12);
  EXPECT_NEAR(intersect_shape(ball, origin, d, 4.5, 100)->distance, 6, 1e-12) << "the far wall";
  EXPECT_FALSE(intersect_shape(ball, origin, d, 0, 3.9));
  EXPECT_FALSE(intersect_shape(ball, origin, d, 6.1, 100));
  EXPECT_FALSE(intersect_shape(ball, origin, -d, 0, 100)) << "behind the origin";
}

TEST(Intersect, DistantSphereIsPrecise) {
  SceneObject ball;
  ball.radius = 0.01;
  const Eigen::Vector3d origin(-1e4, 0.005, 0), d(1, 0, 0);
  const auto hit = intersect_shape(ball, origin, d, 0, 1e5);
  ASSERT_TRUE(hit);
  EXPECT_NEAR(hit->distance, 1e4 - std::sqrt(0.01 * 0.01 - 0.005 * 0.005), 1e-9);
}

TEST(Snapshot, NearestHitIsTheNearestOfAllObjectsInWorldFrames) {
  test::Random random(7);
  config::Scene scene;
  scene.name = "random";
  std::vector<SceneObject> shapes = test_shapes();
  for (int i = 0; i < 12; ++i) {
    SceneObject o = shapes[static_cast<std::size_t>(i) % shapes.size()];
    o.position = random.vector(-3, 3);
    o.rotation = random.rotation();
    o.motion.velocity_m_s = random.vector(-0.2, 0.2);
    o.motion.angular_velocity_rad_s = random.vector(-0.5, 0.5);
    if (o.shape == ShapeKind::plane) o.position.y() = 6;  // keep most of the space clear
    scene.objects.push_back(o);
  }
  ASSERT_TRUE(config::validate_scene(scene, ""));
  const double time = 1.7;
  const SceneSnapshot snapshot(scene, time);
  int hits = 0;
  for (int i = 0; i < 400; ++i) {
    const Ray ray{random.vector(-1, 1), Eigen::Vector3d(random.vector(-1, 1)).normalized()};
    std::optional<double> nearest;
    int nearest_object = -1;
    for (std::size_t k = 0; k < scene.objects.size(); ++k) {
      const config::WorldFromLocal frame = scene.objects[k].at_time(time);
      const auto hit = intersect_shape(
          scene.objects[k], frame.rotation.transpose() * (ray.origin - frame.position),
          frame.rotation.transpose() * ray.direction, kMinHitDistance, 1e9);
      if (hit && (!nearest || hit->distance < *nearest)) {
        nearest = hit->distance;
        nearest_object = static_cast<int>(k);
      }
    }
    const auto hit = snapshot.intersect(ray);
    ASSERT_EQ(hit.has_value(), nearest.has_value());
    if (!hit) continue;
    ++hits;
    EXPECT_EQ(hit->object, nearest_object);
    EXPECT_NEAR(hit->distance, *nearest, 1e-9);
    const config::WorldFromLocal frame =
        scene.objects[static_cast<std::size_t>(hit->object)].at_time(time);
    EXPECT_TRUE((frame.rotation * hit->point_local + frame.position)
                    .isApprox(ray.origin + hit->distance * ray.direction, 1e-9));
  }
  EXPECT_GT(hits, 200);
}

TEST(Snapshot, ShadingIsViewIndependentAndBackgroundFillsMisses) {
  config::Scene scene;
  scene.name = "lit";
  scene.background = config::Color(0.1, 0.2, 0.3);
  scene.light = {0.3, 0.7, Eigen::Vector3d(0, -1, 0)};
  SceneObject floor;
  floor.shape = ShapeKind::plane;
  floor.position = Eigen::Vector3d(0, 1, 0);
  floor.texture.kind = config::TextureKind::solid;
  floor.texture.colors[0] = config::Color(0.5, 0.5, 0.5);
  scene.objects.push_back(floor);
  const SceneSnapshot snapshot(scene, 0);
  // Seen from above, a floor facing up is lit fully, whatever the viewing angle.
  for (const Eigen::Vector3d& d : {Eigen::Vector3d(0, 1, 0), Eigen::Vector3d(1, 1, 0.3)}) {
    const config::Color c = snapshot.trace({Eigen::Vector3d::Zero(), d.normalized()});
    EXPECT_TRUE(c.isApprox(config::Color(0.5, 0.5, 0.5))) << c.transpose();
  }
  // Seen from below, its underside faces away from the light: ambient only.
  const config::Color under =
      snapshot.trace({Eigen::Vector3d(0, 2, 0), Eigen::Vector3d(0.2, -1, 0).normalized()});
  EXPECT_TRUE(under.isApprox(config::Color(0.15, 0.15, 0.15))) << under.transpose();
  EXPECT_EQ(snapshot.trace({Eigen::Vector3d::Zero(), Eigen::Vector3d(0, -1, 0)}), scene.background);
}

// --- textures

TEST(Texture, SquareWaveIsNormalisedAndSymmetric) {
  for (const int h : {1, 2, 3, 8, 32}) {
    EXPECT_NEAR(band_limited_square(0, h), 1, 1e-12);
    EXPECT_NEAR(band_limited_square(kPi, h), -1, 1e-12);
    EXPECT_NEAR(band_limited_square(kPi / 2, h), 0, 1e-12);
    EXPECT_NEAR(band_limited_square(0.4, h), band_limited_square(-0.4, h), 1e-12);
  }
  // Many harmonics approach the square wave away from its jumps, with little ringing.
  EXPECT_NEAR(band_limited_square(0.6, 32), 1, 0.02);
  EXPECT_NEAR(band_limited_square(2.4, 32), -1, 0.02);
  double peak = 0;
  for (double phase = 0; phase < kPi; phase += 1e-3) {
    peak = std::max(peak, band_limited_square(phase, 32));
  }
  EXPECT_LT(peak, 1.03) << "Lanczos sigma keeps most of Gibbs' 9% overshoot away";
}

std::vector<config::Texture> test_textures() {
  std::vector<config::Texture> out;
  config::Texture t;
  t.kind = config::TextureKind::stripes;
  t.period_m = 0.3;
  t.direction = Eigen::Vector3d(1, 2, 0.5);
  t.harmonics = 4;
  out.push_back(t);
  t.kind = config::TextureKind::checker;
  t.period_m = 0.2;
  t.harmonics = 3;
  out.push_back(t);
  t.kind = config::TextureKind::sinusoids;
  t.waves = {{Eigen::Vector3d(1, 0, 0), 3, 0.2, 0.1}, {Eigen::Vector3d(0, 1, 1), 11, 0.1, 1.0}};
  out.push_back(t);
  t.kind = config::TextureKind::noise;
  t.max_frequency_per_m = 9;
  t.octaves = 4;
  t.seed = 99;
  out.push_back(t);
  return out;
}

TEST(Texture, SpectrumAlongAnyLineStaysBelowTheBandLimit) {
  test::Random random(5);
  for (const config::Texture& t : test_textures()) {
    const TextureField field(t);
    const double f_max = field.highest_frequency_per_m();
    ASSERT_GT(f_max, 0);
    for (int line = 0; line < 3; ++line) {
      const Eigen::Vector3d origin = random.vector(-1, 1);
      const Eigen::Vector3d u = Eigen::Vector3d(random.vector(-1, 1)).normalized();
      constexpr int n = 4096;
      const double spacing = 1 / (8 * f_max);  // 4x the Nyquist rate of the band limit
      cv::Mat samples(1, n, CV_64F);
      double mean = 0;
      for (int i = 0; i < n; ++i) {
        samples.at<double>(i) = field.value(origin + i * spacing * u);
        mean += samples.at<double>(i) / n;
      }
      for (int i = 0; i < n; ++i) {
        // Blackman-Harris window: leakage below -92 dB.
        const double x = kTwoPi * i / (n - 1);
        const double w =
            0.35875 - 0.48829 * std::cos(x) + 0.14128 * std::cos(2 * x) - 0.01168 * std::cos(3 * x);
        samples.at<double>(i) = (samples.at<double>(i) - mean) * w;
      }
      cv::Mat spectrum;
      cv::dft(samples, spectrum, cv::DFT_COMPLEX_OUTPUT);
      double below = 0, above = 0;
      const double bin_hz = 1 / (n * spacing);
      for (int k = 1; k < n / 2; ++k) {
        const cv::Vec2d c = spectrum.at<cv::Vec2d>(k);
        const double power = c[0] * c[0] + c[1] * c[1];
        (k * bin_hz > f_max + 6 * bin_hz ? above : below) += power;
      }
      EXPECT_GT(below, 0);
      EXPECT_LT(above, 1e-7 * below) << config::to_string(t.kind) << " line " << line;
    }
  }
}

TEST(Texture, ColorsBlendByValueAndCheckerShowsFullContrastOnAPlaneThroughTheOrigin) {
  config::Texture t;
  t.kind = config::TextureKind::checker;
  t.colors = {config::Color(0, 0, 0), config::Color(1, 0.5, 0.25)};
  t.period_m = 0.1;
  t.harmonics = 8;
  const TextureField field(t);
  // Cell centres on the plane y = 0: (0.05, 0, 0.05) is white-ish (+ + +), (0.15, 0, 0.05) dark.
  EXPECT_NEAR(field.value({0.0, 0, 0.0}), 1, 1e-9);
  EXPECT_NEAR(field.value({0.1, 0, 0.0}), 0, 1e-9);
  EXPECT_NEAR(field.value({0.1, 0, 0.1}), 1, 1e-9);
  const Eigen::Vector3d p(0.03, 0, 0.012);
  EXPECT_TRUE(field.color(p).isApprox(t.colors[0] + field.value(p) * (t.colors[1] - t.colors[0])));
  config::Texture solid;
  solid.colors[0] = config::Color(0.1, 0.2, 0.3);
  EXPECT_EQ(TextureField(solid).color(p), solid.colors[0]);
  EXPECT_EQ(TextureField(solid).highest_frequency_per_m(), 0);
}

TEST(Texture, WaveSumsAreTheFormulaOfTheSceneFormat) {
  test::Random random(12);
  config::Texture t;
  t.kind = config::TextureKind::sinusoids;
  for (int i = 0; i < 6; ++i) {
    t.waves.push_back({Eigen::Vector3d(random.vector(-1, 1)), random.uniform(0, 300),
                       random.uniform(-0.3, 0.3), random.uniform(-10, 10)});
  }
  const TextureField field(t);
  for (int n = 0; n < 2000; ++n) {
    const Eigen::Vector3d p = random.vector(-50, 50);
    double expected = 0.5;
    for (const config::Wave& w : t.waves) {
      expected +=
          w.amplitude *
          std::sin(kTwoPi * w.frequency_per_m * w.direction.normalized().dot(p) + w.phase_rad);
    }
    ASSERT_NEAR(field.value(p), expected, 1e-7) << p.transpose();
  }
}

TEST(Texture, NoiseIsReproducibleAndHasTheAskedContrast) {
  config::Texture t;
  t.kind = config::TextureKind::noise;
  t.max_frequency_per_m = 5;
  t.octaves = 3;
  t.seed = 1234;
  const auto a = noise_waves(t);
  const auto b = noise_waves(t);
  ASSERT_EQ(a.size(), 24u);
  EXPECT_EQ(a, b);
  t.seed = 1235;
  EXPECT_NE(noise_waves(t), a);
  double variance = 0;
  for (const config::Wave& w : a) {
    EXPECT_LE(w.frequency_per_m, 5);
    EXPECT_GE(w.frequency_per_m, 5.0 / 8);
    EXPECT_NEAR(w.direction.norm(), 1, 1e-12);
    variance += w.amplitude * w.amplitude / 2;
  }
  EXPECT_NEAR(std::sqrt(variance), 0.18, 1e-12);
}

}  // namespace
}  // namespace omnicap::drivers::sim
