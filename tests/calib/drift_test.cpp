// calib::check_drift against the sim's truth (issue 26, point 5): a rig that fits its cameras
// raises nothing, a camera knocked on set (turned a fraction of a degree after calibration) is
// named, a pair that cannot be checked is counted rather than warned about, and bad input is
// refused naming the camera. Filmed at half sim16's resolution so that it runs under the
// sanitizers too.

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <opencv2/core.hpp>

#include "film.h"
#include "omnicap/calib/drift.h"
#include "omnicap/config/rig.h"
#include "omnicap/config/scene.h"
#include "omnicap/drivers/sim/perturb.h"
#include "omnicap/drivers/sim/render.h"
#include "support/small_rig.h"

namespace omnicap::test {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::IsEmpty;
constexpr double kDeg = M_PI / 180;

void print(const char* what, const config::Rig& rig, const calib::DriftReport& r) {
  std::printf("%s: %.2f s;", what, r.seconds);
  for (const auto& p : r.pairs) {
    std::printf(" %s-%s %.2f px (%zu)", rig.cameras[p.a].id.c_str(), rig.cameras[p.b].id.c_str(),
                p.vertical_residual_px, p.matches);
  }
  std::printf("\n");
}

/// The perturbed truth of a 16-camera ring of 512 px, and one set filmed with it.
struct Filmed {
  config::Rig truth;
  calib::FrameSet set;
};

const Filmed& filmed() {
  static const Filmed f = [] {
    Filmed out;
    out.truth = drivers::sim::perturbed_rig(small_rig(16, 512, 80), 1 * kDeg, 0.004, 3);
    out.set = film(out.truth, scene_file("textured.yaml"));
    return out;
  }();
  return f;
}

TEST(Drift, TheRigTheCamerasWereFilmedWithRaisesNothing) {
  const Filmed& f = filmed();
  auto r = calib::check_drift(f.truth, f.set);
  ASSERT_TRUE(r) << r.error().message();
  print("true rig", f.truth, *r);
  ASSERT_EQ(r->pairs.size(), 16u);
  EXPECT_EQ(r->unchecked, 0u);
  for (const auto& p : r->pairs) {
    EXPECT_TRUE(p.checked) << p.a;
    EXPECT_LT(p.vertical_residual_px, 0.4) << p.a;
  }
  EXPECT_THAT(r->suspects, IsEmpty());
  EXPECT_THAT(r->warnings, IsEmpty());
}

TEST(Drift, ACameraKnockedAfterCalibrationIsNamed) {
  // The rig in use is the one the cameras were calibrated to; cam05 was then knocked.
  const Filmed& f = filmed();
  struct Knock {
    const char* name;
    double pitch_deg, yaw_deg, roll_deg;
  };
  for (const Knock& k : {Knock{"pitch", 0.3, 0, 0}, Knock{"roll", 0, 0, 1.0},
                         Knock{"pitch and yaw", 0.25, 0.5, 0}}) {
    calib::FrameSet set = f.set;
    config::Rig moved = f.truth;
    moved.cameras[5].pose = drivers::sim::turned_on_mount(
        f.truth.cam_from_world(5), k.pitch_deg * kDeg, k.yaw_deg * kDeg, k.roll_deg * kDeg);
    set[5] = film(moved, scene_file("textured.yaml"))[5];
    auto r = calib::check_drift(f.truth, set);
    ASSERT_TRUE(r) << r.error().message();
    print(k.name, f.truth, *r);
    EXPECT_THAT(r->suspects, ElementsAre(5u)) << k.name;
    ASSERT_EQ(r->warnings.size(), 1u) << k.name;
    EXPECT_THAT(r->warnings[0], HasSubstr("cam05 looks moved")) << k.name;
    EXPECT_THAT(r->warnings[0], HasSubstr("cam04")) << k.name;
    EXPECT_THAT(r->warnings[0], HasSubstr("cam06")) << k.name;
    // Matched at three quarters of the size, as a camera wider than working_width is: the same
    // camera, and residuals still in the camera's own pixels.
    calib::DriftOptions smaller;
    smaller.working_width = 384;
    auto h = calib::check_drift(f.truth, set, smaller);
    ASSERT_TRUE(h) << h.error().message();
    print("  at 3/4 of the size", f.truth, *h);
    EXPECT_THAT(h->suspects, ElementsAre(5u)) << k.name << " at 3/4 of the size";
    const double full = r->pairs[5].vertical_residual_px;
    EXPECT_NEAR(h->pairs[5].vertical_residual_px, full, 0.3 * full) << k.name;
  }
}

TEST(Drift, AnUncalibratedRigIsSeenForWhatItIs) {
  // The nominal rig under frames of the perturbed one (up to 1 degree off): most pairs exceed.
  const Filmed& f = filmed();
  auto r = calib::check_drift(small_rig(16, 512, 80), f.set);
  ASSERT_TRUE(r) << r.error().message();
  print("nominal rig", f.truth, *r);
  const auto exceeded = std::count_if(r->pairs.begin(), r->pairs.end(),
                                      [](const calib::PairDrift& p) { return p.exceeded; });
  EXPECT_GE(exceeded, 8);
  EXPECT_THAT(r->warnings, ::testing::Not(IsEmpty()));
}

TEST(Drift, AFisheyeRingIsCheckedThroughItsOwnLens) {
  // 12 fisheye cameras (OpenCV's fisheye model, 100 degrees across, 512 px), perturbed and
  // filmed: under their true rig the pairs agree, a knocked camera is named, and the same frames
  // read as pinhole lenses with the same K do not agree.
  config::Rig nominal = small_rig(12, 512, 80);
  for (config::CameraSpec& c : nominal.cameras) {
    c.intrinsics.fx = c.intrinsics.fy = 256 / deg_to_rad(50.0);
    c.distortion = Distortion::fisheye_lens({0.02, -0.005, 0.001, 0});
    c.distortion_given = true;
  }
  const config::Rig truth = drivers::sim::perturbed_rig(nominal, 1 * kDeg, 0.004, 5);
  const config::Scene scene = scene_file("textured.yaml");
  const calib::FrameSet set = film(truth, scene, 1);
  auto r = calib::check_drift(truth, set);
  ASSERT_TRUE(r) << r.error().message();
  print("fisheye true rig", truth, *r);
  EXPECT_EQ(r->unchecked, 0u);
  for (const auto& p : r->pairs) EXPECT_LT(p.vertical_residual_px, 0.5) << p.a;
  EXPECT_THAT(r->suspects, IsEmpty());

  config::Rig moved = truth;
  moved.cameras[3].pose = drivers::sim::turned_on_mount(truth.cam_from_world(3), 0.4 * kDeg, 0, 0);
  drivers::sim::RenderOptions once;
  once.supersample = 1;
  calib::FrameSet knocked = set;
  knocked[3] = drivers::sim::to_bgr8(
      *drivers::sim::render_rig_camera(drivers::sim::SceneSnapshot(scene, 0), moved, 3, once));
  auto k = calib::check_drift(truth, knocked);
  ASSERT_TRUE(k) << k.error().message();
  print("fisheye cam03 knocked", truth, *k);
  EXPECT_THAT(k->suspects, ElementsAre(3u));

  config::Rig as_pinhole = truth;
  for (config::CameraSpec& c : as_pinhole.cameras) c.distortion = Distortion{};
  auto w = calib::check_drift(as_pinhole, set);
  ASSERT_TRUE(w) << w.error().message();
  print("fisheye read as pinhole", truth, *w);
  const auto agreeing = std::count_if(w->pairs.begin(), w->pairs.end(), [](const auto& p) {
    return p.checked && p.vertical_residual_px < 0.5;
  });
  EXPECT_LT(agreeing, 6);
}

TEST(Drift, APlainSceneLeavesPairsUncheckedWithoutFalseAlarms) {
  const config::Rig rig = small_rig(8, 256, 80);
  const calib::FrameSet set(rig.cameras.size(), cv::Mat(256, 256, CV_8UC3, cv::Scalar(120)));
  auto r = calib::check_drift(rig, set);
  ASSERT_TRUE(r) << r.error().message();
  EXPECT_EQ(r->unchecked, r->pairs.size());
  EXPECT_THAT(r->warnings, IsEmpty());
  for (const auto& p : r->pairs) EXPECT_LT(p.vertical_residual_px, 0);
}

TEST(Drift, ACancelledCheckGivesUpSayingSo) {
  // What lets omnicapd stop at once while a check runs (DriftMonitor::stop sets the flag).
  const config::Rig rig = small_rig(8, 256, 80);
  const calib::FrameSet set(rig.cameras.size(), cv::Mat(256, 256, CV_8UC3, cv::Scalar(120)));
  std::atomic<bool> cancel{true};
  auto r = calib::check_drift(rig, set, {}, &cancel);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().reason, "cancelled");
  cancel.store(false);
  EXPECT_TRUE(calib::check_drift(rig, set, {}, &cancel));
}

TEST(Drift, BadInputIsRefusedNamingTheCamera) {
  const config::Rig rig = small_rig(4, 64, 80);
  calib::FrameSet set(4, cv::Mat(64, 64, CV_8UC3, cv::Scalar::all(90)));
  set[2] = cv::Mat(32, 64, CV_8UC3);
  auto r = calib::check_drift(rig, set);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().where, rig.cameras[2].id);
  EXPECT_THAT(r.error().reason, HasSubstr("64x32"));
  set[2] = cv::Mat();
  r = calib::check_drift(rig, set);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().where, rig.cameras[2].id);
  set.pop_back();
  EXPECT_FALSE(calib::check_drift(rig, set));
}

}  // namespace
}  // namespace omnicap::test
