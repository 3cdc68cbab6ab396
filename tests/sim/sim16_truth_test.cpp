// Issue 4, item 5: render sim16 (the built-in rig) and check the ground truth against core/.
// A known 3D point lands where the camera model (project_world_point) says in each of the 16
// camera images, and where `omnicap project` (project_to_slice) says in the truth slices of the
// eyes and of other omegas. Regions around the points are rendered, at the rig's resolution and
// at 16 times it (see sim_test_support.h for why both).

#include <cmath>

#include <gtest/gtest.h>

#include "omnicap/config/rig.h"
#include "omnicap/core/ring_camera.h"
#include "omnicap/drivers/sim/render.h"
#include "sim_test_support.h"
#include "support/random.h"

namespace omnicap::drivers::sim {
namespace {

// sim16's f = 610 px: perspective bias of a 2 px sphere is below 0.01 px.
constexpr test::Look kSim16Native{2.0, 1, 8, 0.04};
constexpr test::Look kSim16Fine{0.4, 16, 4, 0.003};

TEST(Sim16Truth, KnownPointsLandWhereTheCameraModelSaysInEveryCamera) {
  const config::Rig rig = *config::default_rig();
  ASSERT_EQ(rig.cameras.size(), 16u);
  for (const test::Look& look : {kSim16Native, kSim16Fine}) {
    test::Random random(16);
    test::Errors errors;
    for (std::size_t i = 0; i < rig.cameras.size(); ++i) {
      const CamFromWorld pose = rig.cam_from_world(i);
      const Intrinsics& k = rig.cameras[i].intrinsics;
      const Eigen::Vector3d world = test::seen_at(
          pose, k, {random.uniform(80, 944), random.uniform(80, 944)}, random.uniform(0.5, 5));
      const auto e = test::camera_error(k, rig.cameras[i].distortion, pose, world, look);
      ASSERT_TRUE(e) << rig.cameras[i].id;
      EXPECT_LT(e->norm(), look.tolerance_px) << rig.cameras[i].id << ", scale " << look.scale;
      errors.add(*e);
    }
    RecordProperty(fmt::format("worst_px_at_scale_{}", look.scale), std::to_string(errors.worst));
  }
}

TEST(Sim16Truth, KnownPointsLandWhereOmnicapProjectSaysInTheTruthSlices) {
  const config::Rig rig = *config::default_rig();
  const double eye = *eye_angle(0.064, rig.radius_m);
  for (const test::Look& look : {kSim16Native, kSim16Fine}) {
    test::Random random(61);
    test::Errors errors;
    for (const double omega : {eye, -eye, 0.0, deg_to_rad(30), deg_to_rad(-35)}) {
      for (int n = 0; n < test::points(4); ++n) {
        // Beyond the minimum visible depth, all around, up to 30 degrees up or down.
        const double theta = random.uniform(deg_to_rad(5), deg_to_rad(355));
        const double depth = random.uniform(0.45, 6);
        const double height = depth * std::tan(random.uniform(-0.5, 0.5));
        const Eigen::Vector3d world(depth * std::cos(theta), height, -depth * std::sin(theta));
        const auto e = test::slice_error(rig.ideal, rig.radius_m, omega, world, look);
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

TEST(Sim16Truth, TruthSliceColumnsAtACameraAngleAreThatCamerasColumn) {
  // sim16's cameras sit at their ideal poses without distortion, so the slice column whose ring
  // angle is exactly a camera's alpha shows that camera's column u(omega), row for row.
  const config::Rig rig = *config::default_rig();
  const int n = slice_size(rig.ideal).width;
  for (const double omega : {0.16, -0.3}) {
    for (std::size_t i = 0; i < rig.cameras.size(); ++i) {
      const double alpha = deg_to_rad(rig.cameras[i].alpha_deg);
      const double column = slice_column_of_azimuth(wrap_two_pi(alpha + omega), n);
      for (const double row : {0.0, 300.0, 511.5, 1023.0}) {
        const Ray truth = truth_slice_ray(rig.ideal, rig.radius_m, omega, column, row);
        const Eigen::Vector2d pixel(column_of_angle(rig.ideal, omega),
                                    slice_source_row(rig.ideal, row, omega));
        const auto ray = lens_ray(rig.cameras[i].intrinsics, rig.cameras[i].distortion,
                                  rig.cam_from_world(i), pixel);
        ASSERT_TRUE(ray);
        EXPECT_LT((truth.origin - ray->origin).norm(), 1e-12) << rig.cameras[i].id;
        EXPECT_LT((truth.direction - ray->direction).norm(), 1e-12) << rig.cameras[i].id;
      }
    }
  }
}

}  // namespace
}  // namespace omnicap::drivers::sim
