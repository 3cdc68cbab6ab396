// The renderer against core's camera model: a small bright sphere lands where
// project_world_point says in each camera image (real poses, lens distortion) and where
// project_to_slice says in the truth slices; motion at a time; options and threading.

#include <cmath>
#include <optional>
#include <vector>

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "omnicap/core/omnistereo.h"
#include "omnicap/core/ring_camera.h"
#include "omnicap/drivers/sim/perturb.h"
#include "omnicap/drivers/sim/render.h"
#include "sim_test_support.h"
#include "support/random.h"

namespace omnicap::drivers::sim {
namespace {

using test::camera_error;
using test::Errors;
using test::kFine;
using test::kNative;
using test::Look;
using test::marker_scene;
using test::seen_at;
using test::slice_error;

TEST(Render, MarkerLandsWhereTheCameraModelSaysWithRealPoses) {
  const config::Rig rig = perturbed_rig(test::small_rig(), deg_to_rad(3), 0.01, 17);
  for (const Look& look : {kNative, kFine}) {
    test::Random random(3);
    Errors errors;
    for (std::size_t i = 0; i < rig.cameras.size(); ++i) {
      const CamFromWorld pose = rig.cam_from_world(i);
      const Intrinsics& k = rig.cameras[i].intrinsics;
      for (int n = 0; n < test::points(3); ++n) {
        const Eigen::Vector3d world = seen_at(
            pose, k, {random.uniform(15, 112), random.uniform(15, 112)}, random.uniform(0.5, 3));
        const auto e = camera_error(k, {}, pose, world, look);
        ASSERT_TRUE(e) << "camera " << i;
        EXPECT_LT(e->norm(), look.tolerance_px) << "camera " << i << ", scale " << look.scale;
        errors.add(*e);
      }
    }
    EXPECT_EQ(errors.count, 8 * test::points(3));
    if (errors.enough_for_mean()) {
      EXPECT_LT(errors.mean_norm(), look.tolerance_px / 4) << "no systematic offset";
    }
    RecordProperty(fmt::format("worst_px_at_scale_{}", look.scale), std::to_string(errors.worst));
  }
}

TEST(Render, LensDistortionIsHonoured) {
  config::Rig rig = test::small_rig(4);
  config::CameraSpec& cam = rig.cameras[1];
  cam.distortion = {-0.28, 0.09, 0.0015, -0.001, -0.01};
  cam.distortion_given = true;
  const CamFromWorld pose = rig.cam_from_world(1);
  const Intrinsics& k = cam.intrinsics;
  for (const Look& look : {kNative, kFine}) {
    test::Random random(8);
    for (int n = 0; n < test::points(6); ++n) {
      // Off-axis, where the lens moves points by pixels.
      const double angle = random.uniform(0, kTwoPi);
      const Eigen::Vector2d ideal_pixel =
          Eigen::Vector2d(k.cx, k.cy) +
          random.uniform(35, 50) * Eigen::Vector2d(std::cos(angle), std::sin(angle));
      const Eigen::Vector3d world = seen_at(pose, k, ideal_pixel, random.uniform(0.8, 2));
      const Eigen::Vector2d distorted = *project_world_point(k, cam.distortion, pose, world);
      const Eigen::Vector2d undistorted = *project_world_point(k, {}, pose, world);
      ASSERT_GT((distorted - undistorted).norm(), 2.0);
      const auto e = camera_error(k, cam.distortion, pose, world, look);
      ASSERT_TRUE(e);
      // The lens bends the blob a little too: a little more room at the native resolution.
      EXPECT_LT(e->norm(), look.tolerance_px * (look.scale == 1 ? 1.5 : 1))
          << distorted.transpose() << ", scale " << look.scale;
    }
  }
}

TEST(Render, AFisheyeLensIsHonouredOutToItsRim) {
  // OpenCV's fisheye model, 140 degrees across 128 px: markers 33 to 60 degrees off the axis
  // land where core's fisheye projection says, far from where a pinhole reading would put them.
  config::Rig rig = test::small_rig(4);
  config::CameraSpec& cam = rig.cameras[1];
  cam.intrinsics.fx = cam.intrinsics.fy = 64 / deg_to_rad(70.0);
  cam.distortion = Distortion::fisheye_lens({0.03, -0.01, 0.002, 0});
  cam.distortion_given = true;
  const CamFromWorld pose = rig.cam_from_world(1);
  const Intrinsics& k = cam.intrinsics;
  test::Random random(9);
  for (int n = 0; n < test::points(6); ++n) {
    const double angle = random.uniform(0, kTwoPi);
    const Eigen::Vector2d pixel =
        Eigen::Vector2d(k.cx, k.cy) +
        random.uniform(30, 52) * Eigen::Vector2d(std::cos(angle), std::sin(angle));
    const Ray ray = *back_project(k, cam.distortion, pose, pixel);
    const Eigen::Vector3d world = ray.origin + random.uniform(0.8, 2) * ray.direction;
    ASSERT_LT((*project_world_point(k, cam.distortion, pose, world) - pixel).norm(), 1e-9);
    const auto as_pinhole = project_world_point(k, {}, pose, world);
    ASSERT_TRUE(!as_pinhole || (*as_pinhole - pixel).norm() > 2.0);
    const auto e = camera_error(k, cam.distortion, pose, world, kFine);
    ASSERT_TRUE(e);
    EXPECT_LT(e->norm(), 2 * kFine.tolerance_px) << pixel.transpose();
  }
  // Past 90 degrees there is no ray: a lens too wide for its image films its corners black.
  config::Rig wide = test::small_rig(2, 64, 100);
  wide.cameras[0].intrinsics.fx = wide.cameras[0].intrinsics.fy = 16;
  wide.cameras[0].distortion = Distortion::fisheye_lens({0, 0, 0, 0});
  config::Scene white;
  white.name = "white";
  white.background = config::Color(1, 1, 1);
  RenderOptions o;
  o.supersample = 1;
  const cv::Mat image = *render_rig_camera(SceneSnapshot(white, 0), wide, 0, o);
  EXPECT_EQ(image.at<cv::Vec3f>(32, 32), cv::Vec3f(1, 1, 1));
  EXPECT_EQ(image.at<cv::Vec3f>(0, 0), cv::Vec3f(0, 0, 0));  // 2.0 rad off the axis
}

TEST(Render, MarkerLandsWhereProjectToSliceSaysInTheTruthSlices) {
  const config::Rig rig = test::small_rig();
  const Intrinsics& ideal = rig.ideal;
  const double eye = *eye_angle(0.064, rig.radius_m);
  for (const Look& look : {kNative, kFine}) {
    test::Random random(11);
    Errors errors;
    for (const double omega : {-deg_to_rad(25), -eye, 0.0, eye, deg_to_rad(30)}) {
      for (int n = 0; n < test::points(6); ++n) {
        const double theta = random.uniform(deg_to_rad(20), deg_to_rad(340));
        const double depth = random.uniform(0.6, 4);
        const double height = depth * std::tan(random.uniform(-0.35, 0.35));
        const Eigen::Vector3d world(depth * std::cos(theta), height, -depth * std::sin(theta));
        const auto e = slice_error(ideal, rig.radius_m, omega, world, look);
        ASSERT_TRUE(e) << "omega " << rad_to_deg(omega) << " point " << world.transpose();
        EXPECT_LT(e->norm(), look.tolerance_px) << "omega " << rad_to_deg(omega) << " point "
                                                << world.transpose() << ", scale " << look.scale;
        errors.add(*e);
      }
    }
    if (errors.enough_for_mean()) {
      EXPECT_LT(errors.mean_norm(), look.tolerance_px / 4) << "no systematic offset";
    }
    RecordProperty(fmt::format("worst_px_at_scale_{}", look.scale), std::to_string(errors.worst));
  }
}

TEST(Render, TruthSliceRayFollowsTheGeometrySpec) {
  const Intrinsics ideal = test::small_rig().ideal;
  const double omega = 0.2, r = 0.2;
  const int n = slice_size(ideal).width;
  for (const double column : {0.0, 17.25, n - 1.0}) {
    for (const double row : {0.0, 40.5, 127.0}) {
      const Ray ray = truth_slice_ray(ideal, r, omega, column, row);
      const double alpha = slice_column_azimuth(column, n) - omega;
      // The camera centre on the ring at alpha, and the ray's azimuth alpha + omega.
      EXPECT_TRUE(ray.origin.isApprox(r * ring_outward(alpha), 1e-12));
      EXPECT_NEAR(wrap_pi(azimuth(ray.direction) - slice_column_azimuth(column, n)), 0, 1e-12);
      // Cylindrical height: s = k - cy = fy * tan(elevation).
      const double elevation =
          std::atan2(ray.direction.y(), std::hypot(ray.direction.x(), ray.direction.z()));
      EXPECT_NEAR(ideal.fy * std::tan(elevation), row - ideal.cy, 1e-9);
    }
  }
}

TEST(Render, MotionMovesTheMarkerByVelocityTimesTime) {
  const config::Rig rig = test::small_rig(4);
  const CamFromWorld pose = rig.cam_from_world(0);
  const Eigen::Vector3d world = seen_at(pose, rig.ideal, {40, 70}, 1.5);
  config::Motion motion;
  motion.velocity_m_s = Eigen::Vector3d(0.01, -0.02, 0.15);
  for (const double time : {0.0, 1.5, 3.0}) {
    const auto e = camera_error(rig.ideal, {}, pose, world, kNative, motion, time);
    ASSERT_TRUE(e) << "t = " << time;
    EXPECT_LT(e->norm(), kNative.tolerance_px) << "t = " << time;
  }
  // And it did move: at t = 3 it is pixels away from where it started.
  const Eigen::Vector2d start = *project_world_point(rig.ideal, {}, pose, world);
  const Eigen::Vector2d end =
      *project_world_point(rig.ideal, {}, pose, world + 3.0 * motion.velocity_m_s);
  EXPECT_GT((end - start).norm(), 5);
}

TEST(Render, TurningObjectAtTimeTIsTheStaticObjectAtItsPoseThen) {
  const config::Rig rig = test::small_rig(4);
  config::Scene turning;
  turning.name = "turning";
  config::SceneObject box;
  box.shape = config::ShapeKind::box;
  box.size = Eigen::Vector3d(0.5, 0.4, 0.3);
  box.position = Eigen::Vector3d(1.2, 0.1, -0.1);
  box.texture.kind = config::TextureKind::stripes;
  box.texture.period_m = 0.1;
  box.texture.direction = Eigen::Vector3d(1, 1, 0);
  box.motion.velocity_m_s = Eigen::Vector3d(0, 0, 0.05);
  box.motion.angular_velocity_rad_s = Eigen::Vector3d(0.1, 0.6, 0);
  turning.objects.push_back(box);
  const double time = 1.3;
  config::Scene posed = turning;
  const config::WorldFromLocal frame = box.at_time(time);
  posed.objects[0].position = frame.position;
  posed.objects[0].rotation = frame.rotation;
  posed.objects[0].motion = {};
  RenderOptions o;
  o.supersample = 1;
  const cv::Mat a = *render_rig_camera(SceneSnapshot(turning, time), rig, 0, o);
  const cv::Mat b = *render_rig_camera(SceneSnapshot(posed, 0), rig, 0, o);
  const cv::Mat at0 = *render_rig_camera(SceneSnapshot(turning, 0), rig, 0, o);
  EXPECT_LT(cv::norm(a, b, cv::NORM_INF), 1e-5);
  EXPECT_GT(cv::norm(a, at0, cv::NORM_INF), 0.1) << "it did move";
}

TEST(Render, ThreadsAndRegionsGiveTheSamePixels) {
  const config::Rig rig = test::small_rig(4);
  config::Scene scene = marker_scene(Eigen::Vector3d(1, 0, 0.1), 0.2);
  scene.objects[0].texture.kind = config::TextureKind::noise;
  scene.objects[0].texture.max_frequency_per_m = 20;
  RenderOptions one;
  one.threads = 1;
  one.supersample = 1;
  RenderOptions many;
  many.threads = 5;
  many.supersample = 1;
  const SceneSnapshot snapshot(scene, 0);
  const cv::Mat a = *render_rig_camera(snapshot, rig, 0, one);
  const cv::Mat b = *render_rig_camera(snapshot, rig, 0, many);
  ASSERT_EQ(a.size(), cv::Size(128, 128));
  ASSERT_EQ(a.type(), CV_32FC3);
  EXPECT_EQ(cv::norm(a, b, cv::NORM_INF), 0);
  many.region = cv::Rect(30, 50, 40, 20);
  const cv::Mat part = *render_rig_camera(snapshot, rig, 0, many);
  EXPECT_EQ(cv::norm(part, a(many.region), cv::NORM_INF), 0);
  EXPECT_GT(cv::norm(a, cv::NORM_INF), 0.1);

  const cv::Mat slice = *render_truth_slice(snapshot, rig, 0.1, one);
  EXPECT_EQ(slice.size(), cv::Size(slice_size(rig.ideal).width, 128));
  const cv::Mat bytes = to_bgr8(slice);
  EXPECT_EQ(bytes.type(), CV_8UC3);
}

TEST(Render, BadOptionsAreRefused) {
  const config::Rig rig = test::small_rig(2);
  const SceneSnapshot snapshot(marker_scene(Eigen::Vector3d(1, 0, 0), 0.1), 0);
  RenderOptions o;
  o.supersample = 0;
  auto r = render_rig_camera(snapshot, rig, 0, o);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().where, "supersample");
  o.supersample = 1;
  o.region = cv::Rect(120, 0, 20, 20);
  r = render_rig_camera(snapshot, rig, 0, o);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().where, "region");
  EXPECT_FALSE(render_rig_camera(snapshot, rig, 2, {}));
  EXPECT_FALSE(render_truth_slice(snapshot, rig, deg_to_rad(90), {}));
}

TEST(Render, PixelsTheLensCannotBackProjectAreBlack) {
  config::Rig rig = test::small_rig(2, 64, 100);
  // r_d = r (1 - 0.3 r^2) peaks at r_d = 0.70: the corners (r_d = 1.7) have no ray.
  rig.cameras[0].distortion = {-0.3, 0, 0, 0, 0};
  config::Scene scene;
  scene.name = "white";
  scene.background = config::Color(1, 1, 1);
  RenderOptions o;
  o.supersample = 1;
  const cv::Mat image = *render_rig_camera(SceneSnapshot(scene, 0), rig, 0, o);
  EXPECT_EQ(image.at<cv::Vec3f>(32, 32), cv::Vec3f(1, 1, 1));
  EXPECT_EQ(image.at<cv::Vec3f>(0, 0), cv::Vec3f(0, 0, 0));
  // Where the lens has rays, they go back to their pixel.
  const CamFromWorld pose = rig.cam_from_world(0);
  for (const Eigen::Vector2d& pixel : {Eigen::Vector2d(32, 32), Eigen::Vector2d(40, 20)}) {
    const auto ray = lens_ray(rig.ideal, rig.cameras[0].distortion, pose, pixel);
    ASSERT_TRUE(ray);
    const auto back = project_world_point(rig.ideal, rig.cameras[0].distortion, pose,
                                          ray->origin + 2.0 * ray->direction);
    EXPECT_LT((*back - pixel).norm(), 1e-6);
  }
  EXPECT_FALSE(lens_ray(rig.ideal, rig.cameras[0].distortion, pose, {0, 0}));
}

}  // namespace
}  // namespace omnicap::drivers::sim
