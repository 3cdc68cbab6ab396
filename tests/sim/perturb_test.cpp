// perturbed_rig: the ideal poses plus seeded noise of at most the given magnitudes.

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <string>

#include <gtest/gtest.h>

#include "omnicap/config/rig.h"
#include "omnicap/core/ring_camera.h"
#include "omnicap/drivers/sim/perturb.h"
#include "sim_test_support.h"

namespace omnicap::drivers::sim {
namespace {

struct PoseError {
  double rotation_rad;
  double offset_m;
};
PoseError pose_error(const config::Rig& rig, std::size_t i) {
  const CamFromWorld ideal =
      ideal_cam_from_world(deg_to_rad(rig.cameras[i].alpha_deg), rig.radius_m);
  const CamFromWorld pose = rig.cam_from_world(i);
  const double c = ((pose.rotation * ideal.rotation.transpose()).trace() - 1) / 2;
  return {std::acos(std::clamp(c, -1.0, 1.0)), (pose.centre() - ideal.centre()).norm()};
}

TEST(Perturb, PosesAreIdealPlusNoiseOfAtMostTheMagnitudes) {
  const config::Rig ideal = *config::default_rig();
  const double max_rotation = deg_to_rad(0.5), max_offset = 0.002;
  const config::Rig rig = perturbed_rig(ideal, max_rotation, max_offset, 42);
  ASSERT_TRUE(config::validate_rig(rig, ""));
  double worst_rotation = 0, worst_offset = 0;
  for (std::size_t i = 0; i < rig.cameras.size(); ++i) {
    ASSERT_TRUE(rig.cameras[i].pose.has_value());
    const PoseError e = pose_error(rig, i);
    EXPECT_LE(e.rotation_rad, max_rotation + 1e-12);
    EXPECT_LE(e.offset_m, max_offset + 1e-15);
    worst_rotation = std::max(worst_rotation, e.rotation_rad);
    worst_offset = std::max(worst_offset, e.offset_m);
    // Everything else is kept.
    EXPECT_EQ(rig.cameras[i].id, ideal.cameras[i].id);
    EXPECT_EQ(rig.cameras[i].intrinsics, ideal.cameras[i].intrinsics);
    EXPECT_EQ(rig.cameras[i].distortion, ideal.cameras[i].distortion);
    EXPECT_EQ(rig.cameras[i].alpha_deg, ideal.cameras[i].alpha_deg);
  }
  // 16 uniform draws: the largest is near the bound.
  EXPECT_GT(worst_rotation, 0.6 * max_rotation);
  EXPECT_GT(worst_offset, 0.6 * max_offset);
  EXPECT_EQ(rig.ideal, ideal.ideal);
  EXPECT_EQ(rig.radius_m, ideal.radius_m);
}

TEST(Perturb, SameSeedSameRigOtherSeedOtherRig) {
  const config::Rig ideal = test::small_rig();
  const config::Rig a = perturbed_rig(ideal, 0.01, 0.003, 7);
  EXPECT_EQ(a, perturbed_rig(ideal, 0.01, 0.003, 7));
  EXPECT_NE(a, perturbed_rig(ideal, 0.01, 0.003, 8));
}

TEST(Perturb, ZeroNoiseGivesTheIdealPosesAndReplacesMeasuredOnes) {
  config::Rig ideal = test::small_rig(4);
  ideal.cameras[2].pose = ideal_cam_from_world(1.0, 0.5);  // some measured pose: replaced
  const config::Rig rig = perturbed_rig(ideal, 0, 0, 1);
  for (std::size_t i = 0; i < rig.cameras.size(); ++i) {
    const PoseError e = pose_error(rig, i);
    EXPECT_LT(e.rotation_rad, 1e-7);
    EXPECT_LT(e.offset_m, 1e-15);
  }
}

TEST(Perturb, SavedRigLoadsBackTheSame) {
  const config::Rig rig = perturbed_rig(test::small_rig(), deg_to_rad(1), 0.005, 3);
  const std::filesystem::path path = std::filesystem::temp_directory_path() /
                                     ("omnicap-perturb-" + std::to_string(::getpid()) + ".yaml");
  ASSERT_TRUE(config::save_rig_file(rig, path));
  const auto loaded = config::load_rig_file(path);
  std::filesystem::remove(path);
  ASSERT_TRUE(loaded) << loaded.error().message();
  EXPECT_EQ(*loaded, rig);
}

}  // namespace
}  // namespace omnicap::drivers::sim
