// Valid scene files: the example scenes load and say what their comments claim (checked by
// sampling every surface), defaults, directions and motion over time.

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "omnicap/config/rig.h"
#include "omnicap/config/scene.h"
#include "omnicap/core/coverage.h"
#include "omnicap/core/ring_camera.h"

namespace omnicap::config {
namespace {

const std::filesystem::path kScenes = std::filesystem::path(OMNICAP_SOURCE_DIR) / "config/scenes";

Scene load(const std::string& name) {
  auto scene = load_scene_file(kScenes / name);
  EXPECT_TRUE(scene) << scene.error().message();
  return scene ? *scene : Scene{};
}

/// Points sampled densely on the object's surface at time t (not for planes).
std::vector<Eigen::Vector3d> surface_points(const SceneObject& o, double t = 0) {
  std::vector<Eigen::Vector3d> local;
  constexpr int n = 60;
  switch (o.shape) {
    case ShapeKind::sphere:
      for (int i = 0; i <= n; ++i) {
        for (int j = 0; j < 2 * n; ++j) {
          const double theta = kPi * i / n, phi = kPi * j / n;
          local.push_back(o.radius * Eigen::Vector3d(std::sin(theta) * std::cos(phi),
                                                     std::cos(theta),
                                                     std::sin(theta) * std::sin(phi)));
        }
      }
      break;
    case ShapeKind::box:
      for (int i = 0; i <= n; ++i) {
        for (int j = 0; j <= n; ++j) {
          const double a = double(i) / n - 0.5, b = double(j) / n - 0.5;
          for (const double s : {-0.5, 0.5}) {
            local.push_back(o.size.cwiseProduct(Eigen::Vector3d(s, a, b)));
            local.push_back(o.size.cwiseProduct(Eigen::Vector3d(a, s, b)));
            local.push_back(o.size.cwiseProduct(Eigen::Vector3d(a, b, s)));
          }
        }
      }
      break;
    case ShapeKind::disc:
    case ShapeKind::cylinder:
      for (int i = 0; i <= n; ++i) {
        for (int j = 0; j < 2 * n; ++j) {
          const double phi = kPi * j / n, f = double(i) / n;
          const Eigen::Vector3d ring(std::cos(phi), 0, std::sin(phi));
          if (o.shape == ShapeKind::disc || o.caps) {
            const double y = o.shape == ShapeKind::disc ? 0 : o.height / 2;
            local.push_back(o.radius * f * ring + Eigen::Vector3d(0, y, 0));
            local.push_back(o.radius * f * ring - Eigen::Vector3d(0, y, 0));
          }
          if (o.shape == ShapeKind::cylinder) {
            local.push_back(o.radius * ring + Eigen::Vector3d(0, o.height * (f - 0.5), 0));
          }
        }
      }
      break;
    case ShapeKind::plane:
      break;
    case ShapeKind::board:
      for (int i = 0; i <= n; ++i) {
        for (int j = 0; j <= n; ++j) {
          local.emplace_back(o.board.width_m() * i / n, o.board.height_m() * j / n, 0);
        }
      }
      break;
  }
  const WorldFromLocal frame = o.at_time(t);
  std::vector<Eigen::Vector3d> world;
  for (const auto& p : local) world.push_back(frame.rotation * p + frame.position);
  return world;
}

struct DistanceRange {
  double min = std::numeric_limits<double>::infinity();
  double max = 0;
};
DistanceRange distances(const SceneObject& o, double t = 0) {
  DistanceRange r;
  for (const auto& p : surface_points(o, t)) {
    r.min = std::min(r.min, p.norm());
    r.max = std::max(r.max, p.norm());
  }
  return r;
}

double sim16_min_depth() {
  const Rig rig = *default_rig();
  const auto coverage = minimum_visible_depth(static_cast<int>(rig.cameras.size()), rig.radius_m,
                                              horizontal_fov(rig.ideal));
  return *coverage->min_depth_from_center_m;
}

TEST(SceneLoad, EveryExampleSceneLoads) {
  int count = 0;
  for (const auto& entry : std::filesystem::directory_iterator(kScenes)) {
    if (entry.path().extension() != ".yaml") continue;
    ++count;
    const auto scene = load_scene_file(entry.path());
    EXPECT_TRUE(scene) << scene.error().message();
  }
  EXPECT_GE(count, 3);
}

TEST(SceneLoad, IndoorHasItsObjectsBetweenHalfAMetreAndThreeMetres) {
  const Scene scene = load("indoor.yaml");
  int props = 0;
  for (const SceneObject& o : scene.objects) {
    if (o.name == "walls" || o.name == "floor" || o.name == "ceiling") continue;
    ++props;
    for (const double t : {0.0, 1.0, 2.0}) {
      const DistanceRange d = distances(o, t);
      EXPECT_GE(d.min, 0.5) << o.name << " at t = " << t;
      EXPECT_LE(d.max, 3.0) << o.name << " at t = " << t;
    }
  }
  EXPECT_GE(props, 6);
  // The room encloses the rig; at least one object moves.
  const SceneObject& walls = scene.objects[static_cast<std::size_t>(scene.object_index("walls"))];
  EXPECT_GT(distances(walls).min, 3.0);
  EXPECT_TRUE(std::any_of(scene.objects.begin(), scene.objects.end(),
                          [](const SceneObject& o) { return !o.motion.is_static(); }));
}

TEST(SceneLoad, TooCloseHasExactlyOneObjectInsideTheMinimumVisibleDepth) {
  const double min_depth = sim16_min_depth();
  EXPECT_NEAR(min_depth, 0.4275, 5e-4);
  const Scene scene = load("too_close.yaml");
  int inside = 0;
  for (const SceneObject& o : scene.objects) {
    const DistanceRange d = distances(o);
    if (d.min < min_depth) {
      ++inside;
      EXPECT_EQ(o.name, "intruder");
      EXPECT_LT(d.max, min_depth) << "wholly inside";
      EXPECT_GT(d.min, 0.2 + 0.05) << "clear of the ring of cameras";
    } else {
      EXPECT_GE(d.min, 1.0) << o.name;
    }
  }
  EXPECT_EQ(inside, 1);
}

TEST(SceneLoad, DistantIsFarExceptTheGround) {
  const Scene scene = load("distant.yaml");
  for (const SceneObject& o : scene.objects) {
    if (o.shape == ShapeKind::plane) {
      EXPECT_EQ(o.name, "ground");
      continue;
    }
    EXPECT_GE(distances(o).min, 8.0) << o.name;
  }
}

TEST(SceneLoad, DefaultsFillWhatTheFileLeavesOut) {
  const auto scene =
      parse_scene("scene: { name: s }\nobjects:\n  - { type: sphere, radius_m: 2 }\n", "s.yaml");
  ASSERT_TRUE(scene) << scene.error().message();
  EXPECT_EQ(scene->background, Color::Zero());
  EXPECT_EQ(scene->light, Light{});
  ASSERT_EQ(scene->objects.size(), 1u);
  const SceneObject& o = scene->objects[0];
  EXPECT_EQ(o.position, Eigen::Vector3d::Zero());
  EXPECT_EQ(o.rotation, Eigen::Matrix3d::Identity());
  EXPECT_EQ(o.texture, Texture{});
  EXPECT_TRUE(o.motion.is_static());
  EXPECT_EQ(o.radius, 2);
}

TEST(SceneLoad, ValuesLandInTheirFields) {
  const auto scene = parse_scene(R"({
    "scene": {"name": "json", "background": 0.25,
              "light": {"ambient": 0.2, "diffuse": 0.8, "direction": [0, -2, 0]}},
    "objects": [
      {"type": "cylinder", "name": "c", "position": [1, 2, 3], "radius_m": 0.5, "height_m": 2,
       "caps": true, "axis": [1, 0, 0],
       "texture": {"type": "stripes", "colors": [0, [1, 0.5, 0]], "period_m": 0.1,
                   "direction": [0, 0, 3], "harmonics": 5},
       "motion": {"velocity_m_s": [1, 0, 0], "angular_velocity_deg_s": [0, 90, 0]}},
      {"type": "noise_free_box_is_not_a_type_but", "size_m": [1, 1, 1]}
    ]})",
                                 "s.json");
  ASSERT_FALSE(scene);  // flow style parses: the second object's type is refused
  EXPECT_EQ(scene.error().where, "s.json:10:16: objects[1].type");

  const auto good = parse_scene(R"({
    "scene": {"name": "json", "background": 0.25,
              "light": {"ambient": 0.2, "diffuse": 0.8, "direction": [0, -2, 0]}},
    "objects": [
      {"type": "cylinder", "name": "c", "position": [1, 2, 3], "radius_m": 0.5, "height_m": 2,
       "caps": true, "axis": [1, 0, 0],
       "texture": {"type": "stripes", "colors": [0, [1, 0.5, 0]], "period_m": 0.1,
                   "direction": [0, 0, 3], "harmonics": 5},
       "motion": {"velocity_m_s": [1, 0, 0], "angular_velocity_deg_s": [0, 90, 0]}}
    ]})",
                                "s.json");
  ASSERT_TRUE(good) << good.error().message();
  EXPECT_EQ(good->background, Color(0.25, 0.25, 0.25));
  EXPECT_EQ(good->light.ambient, 0.2);
  EXPECT_TRUE(good->light.direction.isApprox(-Eigen::Vector3d::UnitY()));
  const SceneObject& c = good->objects.at(0);
  EXPECT_EQ(c.shape, ShapeKind::cylinder);
  EXPECT_EQ(c.name, "c");
  EXPECT_EQ(c.position, Eigen::Vector3d(1, 2, 3));
  EXPECT_TRUE(c.caps);
  EXPECT_TRUE((c.rotation * Eigen::Vector3d::UnitY()).isApprox(Eigen::Vector3d::UnitX(), 1e-12))
      << "axis: local +Y points along it";
  EXPECT_NEAR(c.rotation.determinant(), 1, 1e-12);
  EXPECT_EQ(c.texture.kind, TextureKind::stripes);
  EXPECT_EQ(c.texture.colors[0], Color::Zero());
  EXPECT_EQ(c.texture.colors[1], Color(1, 0.5, 0));
  EXPECT_EQ(c.texture.harmonics, 5);
  EXPECT_TRUE(c.texture.direction.isApprox(Eigen::Vector3d::UnitZ()));
  EXPECT_EQ(c.motion.velocity_m_s, Eigen::Vector3d(1, 0, 0));
  EXPECT_NEAR(c.motion.angular_velocity_rad_s.y(), kPi / 2, 1e-15);
}

TEST(SceneLoad, NormalTurnsLocalYOntoIt) {
  for (const Eigen::Vector3d& n : {Eigen::Vector3d(0, -1, 0), Eigen::Vector3d(0, 1, 0),
                                   Eigen::Vector3d(1, 2, -3), Eigen::Vector3d(0, 0, -1)}) {
    const std::string text = fmt::format(
        "scene: {{ name: s }}\nobjects:\n  - {{ type: disc, radius_m: 1, normal: [{}, {}, {}] }}\n",
        n.x(), n.y(), n.z());
    const auto scene = parse_scene(text, "s.yaml");
    ASSERT_TRUE(scene) << scene.error().message();
    const Eigen::Matrix3d& R = scene->objects[0].rotation;
    EXPECT_TRUE((R * Eigen::Vector3d::UnitY()).isApprox(n.normalized(), 1e-12)) << n.transpose();
    EXPECT_TRUE((R.transpose() * R).isIdentity(1e-12));
  }
}

TEST(SceneLoad, MotionMovesAndTurnsTheLocalFrame) {
  SceneObject o;
  o.position = Eigen::Vector3d(1, 0, 2);
  o.rotation = Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitX()).toRotationMatrix();
  o.motion.velocity_m_s = Eigen::Vector3d(0.5, -0.1, 0);
  o.motion.angular_velocity_rad_s = Eigen::Vector3d(0, 0.2, 0);
  const WorldFromLocal at0 = o.at_time(0);
  EXPECT_EQ(at0.position, o.position);
  EXPECT_TRUE(at0.rotation.isApprox(o.rotation));
  const WorldFromLocal at = o.at_time(2.5);
  EXPECT_TRUE(at.position.isApprox(Eigen::Vector3d(2.25, -0.25, 2)));
  // A local point turns about the world Y axis through the origin by 0.5 rad.
  const Eigen::Vector3d p(0.3, 0.1, -0.2);
  const Eigen::Vector3d expected =
      Eigen::AngleAxisd(0.5, Eigen::Vector3d::UnitY()) * (o.rotation * p) + at.position;
  EXPECT_TRUE((at.rotation * p + at.position).isApprox(expected, 1e-12));
}

}  // namespace
}  // namespace omnicap::config
