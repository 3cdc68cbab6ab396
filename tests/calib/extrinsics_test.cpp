// calib::calibrate_extrinsics against the sim's truth (issue 26): sim16 filmed with a perturbed
// rig (rotations up to 1 degree, centres up to 4 mm), calibrated from the nominal rig, and the
// estimate compared with the true poses after the best global rotation (errors in rotation do
// not depend on the world frame's origin or scale); hard cases (a camera 3 degrees off, a
// textureless scene, a camera swapped, a 12-camera rig) and bad input.

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <opencv2/core.hpp>

#include "film.h"
#include "omnicap/calib/extrinsics.h"
#include "omnicap/config/rig.h"
#include "omnicap/config/scene.h"
#include "omnicap/drivers/sim/perturb.h"
#include "omnicap/drivers/sim/render.h"
#include "support/small_rig.h"

namespace omnicap::test {
namespace {

using ::testing::HasSubstr;
constexpr double kDeg = M_PI / 180;

std::vector<double> rotation_errors_deg(const config::Rig& estimate, const config::Rig& truth) {
  return calib::rotation_differences_deg(estimate, truth);
}

double median(std::vector<double> v) {
  std::nth_element(v.begin(), v.begin() + static_cast<long>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

TEST(Extrinsics, Sim16FromOneSetRecoversEveryRotationToHundredthsOfADegree) {
  const config::Rig nominal = *config::default_rig();
  const config::Rig truth = drivers::sim::perturbed_rig(nominal, 1 * kDeg, 0.004, 7);
  const std::vector<calib::FrameSet> sets = {film(truth, scene_file("textured.yaml"))};
  const auto before = rotation_errors_deg(nominal, truth);
  auto r = calib::calibrate_extrinsics(nominal, sets);
  ASSERT_TRUE(r) << r.error().message();
  const auto errors = rotation_errors_deg(r->rig, truth);
  const double worst = *std::max_element(errors.begin(), errors.end());
  std::printf(
      "rotation error: nominal rig median %.4f max %.4f deg; calibrated median %.4f max "
      "%.4f deg; rms %.3f px; %.1f s\n",
      median(before), *std::max_element(before.begin(), before.end()), median(errors), worst,
      r->rms_px, r->seconds);
  EXPECT_LE(median(errors), 0.03) << "before: median " << median(before);
  EXPECT_THAT(r->warnings, ::testing::IsEmpty());
  EXPECT_LE(worst, 0.1);
  // The world frame of geometry.md: centroid at the origin, ring plane Y = 0, the radius.
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (std::size_t c = 0; c < r->rig.cameras.size(); ++c)
    centroid += r->rig.cam_from_world(c).centre() / static_cast<double>(r->rig.cameras.size());
  EXPECT_LT(centroid.norm(), 1e-9);
  double mean_radius = 0, worst_y = 0;
  for (std::size_t c = 0; c < r->rig.cameras.size(); ++c) {
    const Eigen::Vector3d at = r->rig.cam_from_world(c).centre();
    mean_radius += at.norm() / static_cast<double>(r->rig.cameras.size());
    worst_y = std::max(worst_y, std::abs(at.y()));
  }
  EXPECT_NEAR(mean_radius, nominal.radius_m, 1e-9);
  EXPECT_LT(worst_y, 0.005) << "the perturbation moves centres by 4 mm at most";
  for (const auto& p : r->pairs) {
    if (p.b != (p.a + 1) % r->rig.cameras.size()) continue;
    EXPECT_LT(p.vertical_residual_px, p.vertical_residual_before_px)
        << r->rig.cameras[p.a].id << "-" << r->rig.cameras[p.b].id;
  }
  // The reported uncertainty along the ring holds the true error: each centre's error along the
  // ring (truth's frame, after the best similarity), cam00's taken off as the report's is relative
  // to it, within 3 sigma.
  const calib::RingFrame to_truth = calib::best_similarity(r->rig, truth);
  const auto along_error_mm = [&](std::size_t c) {
    const Eigen::Vector3d at = truth.cam_from_world(c).centre();
    const Eigen::Vector3d tangent = Eigen::Vector3d(-at.z(), 0, at.x()).normalized();
    return 1e3 * tangent.dot(to_truth.apply(r->rig.cam_from_world(c)).centre() - at);
  };
  const double cam00_error = along_error_mm(0);
  for (std::size_t c = 1; c < r->rig.cameras.size(); ++c) {
    const double sigma = r->cameras[c].along_ring_sigma_mm;
    const double error = along_error_mm(c) - cam00_error;
    std::printf("%s: along the ring %+.2f mm, sigma %.2f mm\n", r->rig.cameras[c].id.c_str(), error,
                sigma);
    EXPECT_GT(sigma, 0) << r->rig.cameras[c].id;
    EXPECT_LT(std::abs(error), 3 * sigma) << r->rig.cameras[c].id;
  }
}

TEST(Extrinsics, OneCameraThreeDegreesOffIsFoundFromTheNominalRig) {
  const config::Rig nominal = *config::default_rig();
  config::Rig truth = drivers::sim::perturbed_rig(nominal, 1 * kDeg, 0.004, 11);
  // cam05 turned 3 degrees more, about an oblique axis (mostly the vertical: the turn two views
  // alone would trade for depth).
  CamFromWorld p = truth.cam_from_world(5);
  const Eigen::Matrix3d knock =
      Eigen::AngleAxisd(3 * kDeg, Eigen::Vector3d(0.3, 1, 0.2).normalized()).toRotationMatrix();
  const Eigen::Vector3d centre = p.centre();
  p.rotation = knock * p.rotation;
  p.translation = -p.rotation * centre;
  truth.cameras[5].pose = p;
  const std::vector<calib::FrameSet> sets = {film(truth, scene_file("textured.yaml"))};
  auto r = calib::calibrate_extrinsics(nominal, sets);
  ASSERT_TRUE(r) << r.error().message();
  const auto errors = rotation_errors_deg(r->rig, truth);
  std::printf("sim16, cam05 3 deg off: error median %.4f max %.4f deg (cam05 %.4f)\n",
              median(errors), *std::max_element(errors.begin(), errors.end()), errors[5]);
  EXPECT_LE(median(errors), 0.03);
  EXPECT_LE(*std::max_element(errors.begin(), errors.end()), 0.1);
  EXPECT_GT(r->cameras[5].rotation_change_deg, 2.5) << "the report shows the knock";
}

/// A 12-camera ring of 640 x 640 cameras (faster to film than sim16), perturbed like sim16's.
class TwelveCameras : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    nominal_ = small_rig(12, 640, 80);
    truth_ = drivers::sim::perturbed_rig(nominal_, 1 * kDeg, 0.004, 3);
  }
  static inline config::Rig nominal_, truth_;
};

TEST_F(TwelveCameras, ACameraSwappedInTheRigFileIsNamed) {
  calib::FrameSet set = film(truth_, scene_file("textured.yaml"));
  std::swap(set[4], set[9]);  // the rig file names cam04's images cam09 and back
  auto r = calib::calibrate_extrinsics(nominal_, std::vector<calib::FrameSet>{set});
  ASSERT_FALSE(r);
  EXPECT_THAT(r.error().where, ::testing::AnyOf("cam04", "cam09"));
  EXPECT_THAT(r.error().reason, HasSubstr("swapped"));
}

TEST(Extrinsics, RotationDifferencesIgnoreTheWorldFrameAndShowEachCamerasOwnTurn) {
  const config::Rig a = *config::default_rig();
  config::Rig b = a;
  // b: a's world turned by 20 degrees about an oblique axis and moved, and cam02 turned 0.5
  // degree more about its own axis.
  const Eigen::Matrix3d world =
      Eigen::AngleAxisd(20 * kDeg, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  for (std::size_t c = 0; c < b.cameras.size(); ++c) {
    CamFromWorld p = a.cam_from_world(c);
    CamFromWorld q;
    q.rotation = p.rotation * world.transpose();
    if (c == 2) q.rotation = Eigen::AngleAxisd(0.5 * kDeg, Eigen::Vector3d::UnitZ()) * q.rotation;
    q.translation = -q.rotation * (world * p.centre() + Eigen::Vector3d(0.1, 0, 0.2));
    b.cameras[c].pose = q;
  }
  const auto d = calib::rotation_differences_deg(a, b);
  ASSERT_EQ(d.size(), a.cameras.size());
  EXPECT_NEAR(d[2], 0.5 * 15 / 16, 0.01) << "the global fit takes 1/16 of it";
  for (std::size_t c = 0; c < d.size(); ++c) {
    if (c != 2) {
      EXPECT_NEAR(d[c], 0.5 / 16, 0.01) << c;
    }
  }
}

TEST(Extrinsics, TheBestSimilarityCarriesOneWorldFrameOntoAnother) {
  // b: a perturbed rig seen in a world turned by 30 degrees, moved and 1.5 times as large.
  const config::Rig a = drivers::sim::perturbed_rig(*config::default_rig(), 1 * kDeg, 0.004, 4);
  config::Rig b = a;
  const Eigen::Matrix3d world =
      Eigen::AngleAxisd(30 * kDeg, Eigen::Vector3d(3, -1, 2).normalized()).toRotationMatrix();
  const Eigen::Vector3d shift(0.3, -0.1, 2);
  for (std::size_t c = 0; c < b.cameras.size(); ++c) {
    const CamFromWorld p = a.cam_from_world(c);
    CamFromWorld q;
    q.rotation = p.rotation * world.transpose();
    q.translation = -q.rotation * (1.5 * world * p.centre() + shift);
    b.cameras[c].pose = q;
  }
  const calib::RingFrame f = calib::best_similarity(a, b);
  EXPECT_NEAR(f.scale, 1.5, 1e-9);
  for (std::size_t c = 0; c < a.cameras.size(); ++c) {
    const CamFromWorld moved = f.apply(a.cam_from_world(c));
    EXPECT_LT((moved.rotation - b.cam_from_world(c).rotation).norm(), 1e-9) << c;
    EXPECT_LT((moved.centre() - b.cam_from_world(c).centre()).norm(), 1e-9) << c;
  }
}

TEST(Extrinsics, Sim16AtHalfTheResolutionCalibratesEndToEnd) {
  // Small enough to run under the sanitizers (the accuracy cases above run in the release build
  // only; scripts/test): sim16's ring at half the resolution, 16 cameras of 512 x 512. (Coarser
  // rings, 10 or 12 cameras of 320-640 px, do not calibrate yet: docs/calibration.md.)
  const config::Rig nominal = small_rig(16, 512, 80);
  const config::Rig truth = drivers::sim::perturbed_rig(nominal, 1 * kDeg, 0.004, 2);
  const std::vector<calib::FrameSet> sets = {film(truth, scene_file("textured.yaml"))};
  auto r = calib::calibrate_extrinsics(nominal, sets);
  ASSERT_TRUE(r) << r.error().message();
  const auto before = rotation_errors_deg(nominal, truth);
  const auto errors = rotation_errors_deg(r->rig, truth);
  std::printf("16 cameras of 512 px: error median %.4f max %.4f deg (nominal %.4f / %.4f)\n",
              median(errors), *std::max_element(errors.begin(), errors.end()), median(before),
              *std::max_element(before.begin(), before.end()));
  EXPECT_LT(median(errors), median(before) / 3);
  EXPECT_LT(r->rms_px, 0.5);
  ASSERT_EQ(r->cameras.size(), nominal.cameras.size());
}

TEST(Extrinsics, ATwelveCameraRingCalibratesToHundredthsOfADegree) {
  // 12 cameras of 1024 px and 90 degrees, 30 degrees apart (a common build): the issue's
  // 12-camera hard case, to the same targets as sim16.
  const config::Rig nominal = small_rig(12, 1024, 90);
  const config::Rig truth = drivers::sim::perturbed_rig(nominal, 1 * kDeg, 0.004, 3);
  auto r = calib::calibrate_extrinsics(
      nominal, std::vector<calib::FrameSet>{film(truth, scene_file("textured.yaml"))});
  ASSERT_TRUE(r) << r.error().message();
  const auto errors = rotation_errors_deg(r->rig, truth);
  const double worst = *std::max_element(errors.begin(), errors.end());
  std::printf("12 cameras of 1024 px, 90 deg: error median %.4f max %.4f deg, %.1f s\n",
              median(errors), worst, r->seconds);
  EXPECT_LE(median(errors), 0.03);
  EXPECT_LE(worst, 0.1);
}

TEST(Extrinsics, ATwelveCameraRingAtLowResolutionCalibratesEndToEnd) {
  // The same ring coarser, 480 px and 100 degrees: small enough for the sanitizers.
  const config::Rig nominal = small_rig(12, 480, 100);
  const config::Rig truth = drivers::sim::perturbed_rig(nominal, 1 * kDeg, 0.004, 2);
  auto r = calib::calibrate_extrinsics(
      nominal, std::vector<calib::FrameSet>{film(truth, scene_file("textured.yaml"))});
  ASSERT_TRUE(r) << r.error().message();
  const auto before = rotation_errors_deg(nominal, truth);
  const auto errors = rotation_errors_deg(r->rig, truth);
  std::printf("12 cameras of 480 px, 100 deg: error median %.4f max %.4f deg (nominal %.4f)\n",
              median(errors), *std::max_element(errors.begin(), errors.end()), median(before));
  EXPECT_LT(median(errors), 0.1);
  EXPECT_LT(*std::max_element(errors.begin(), errors.end()), 0.15);
}

TEST(Extrinsics, AFisheyeRigIsRefusedNamingTheCamera) {
  // Not yet calibrated through the fisheye model (extrinsics.cpp): refused, never a rig that
  // only looks calibrated.
  config::Rig rig = small_rig(4, 64, 100);
  rig.cameras[2].distortion = Distortion::fisheye_lens({0.02, -0.005, 0.001, 0});
  const calib::FrameSet set(4, cv::Mat(64, 64, CV_8UC3, cv::Scalar(100)));
  auto r = calib::calibrate_extrinsics(rig, std::vector<calib::FrameSet>{set});
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().where, "cam02");
  EXPECT_THAT(r.error().reason, HasSubstr("fisheye"));
}

TEST_F(TwelveCameras, NarrowLensesLeaveFewPointsSeenByThreeCamerasAndAreWarnedAbout) {
  // 12 cameras of 80 degrees, 30 degrees apart: next-but-one neighbours share a sliver, few
  // points are seen by three cameras, and the turns about the vertical are poorly pinned
  // (docs/calibration.md). The result must say so, naming the cameras.
  auto r = calib::calibrate_extrinsics(
      nominal_, std::vector<calib::FrameSet>{film(truth_, scene_file("textured.yaml"))});
  ASSERT_TRUE(r) << r.error().message();
  EXPECT_THAT(r->warnings, ::testing::Contains(HasSubstr("points seen by three cameras")));
}

TEST(Extrinsics, ImagesOfTheWrongSizeAreRefusedNamingTheCamera) {
  const config::Rig nominal = *config::default_rig();
  calib::FrameSet set(nominal.cameras.size(), cv::Mat(1024, 1024, CV_8UC3, cv::Scalar(90)));
  set[3] = cv::Mat(512, 512, CV_8UC3, cv::Scalar(90));
  auto r = calib::calibrate_extrinsics(nominal, std::vector<calib::FrameSet>{set});
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().where, "cam03");
  EXPECT_THAT(r.error().reason, HasSubstr("512x512"));
}

TEST(Extrinsics, ATexturelessSceneIsRefusedNamingAPairAndTheBoard) {
  const config::Rig nominal = *config::default_rig();
  const calib::FrameSet set(nominal.cameras.size(), cv::Mat(1024, 1024, CV_8UC3, cv::Scalar(120)));
  auto r = calib::calibrate_extrinsics(nominal, std::vector<calib::FrameSet>{set});
  ASSERT_FALSE(r);
  EXPECT_THAT(r.error().message(), HasSubstr("--board"));
}

}  // namespace
}  // namespace omnicap::test
