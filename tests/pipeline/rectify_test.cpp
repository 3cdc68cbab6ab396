// Rectification against the sim renderer's ground truth: a camera with a real pose (rotated off
// its ideal one), other intrinsics and lens distortion, filming a scene at (practically)
// infinity, rectified onto the ideal camera at its ring angle, matches what the ideal camera
// itself sees; ignoring the pose does not. Also the identity case, working scales, coverage and
// refusals.

#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include <Eigen/Geometry>
#include <opencv2/imgproc.hpp>

#include "omnicap/core/ring_camera.h"
#include "omnicap/drivers/sim/render.h"
#include "omnicap/pipeline/rectify.h"
#include "support/small_rig.h"

namespace omnicap::pipeline {
namespace {

/// A textured sphere of radius 10 km around the rig: the plane at infinity for a 0.2 m ring
/// (the parallax of the camera's offset is 2e-5 rad, 0.003 px here).
config::Scene sky() {
  config::Scene scene;
  scene.name = "sky";
  config::SceneObject dome;
  dome.shape = config::ShapeKind::sphere;
  dome.radius = 1e4;
  dome.texture.kind = config::TextureKind::noise;
  dome.texture.colors = {config::Color(0.1, 0.2, 0.3), config::Color(0.9, 0.8, 0.6)};
  dome.texture.max_frequency_per_m = 0.004;  // features of ~1.5 degrees: well sampled
  dome.texture.octaves = 3;
  scene.objects.push_back(dome);
  return scene;
}

/// PSNR (8-bit scale) of two CV_32FC3 images over `mask` (CV_8U, non-zero = counted).
double psnr(const cv::Mat& a, const cv::Mat& b, const cv::Mat& mask) {
  cv::Mat diff;
  cv::absdiff(a, b, diff);
  diff = diff.mul(diff);
  const cv::Scalar sum = cv::sum(diff.setTo(0, mask == 0));
  const double n = 3.0 * cv::countNonZero(mask);
  const double mse = (sum[0] + sum[1] + sum[2]) / n;
  return 10 * std::log10(1.0 / mse);
}

/// Camera 1 of a 4-camera rig, turned 2 degrees off its ideal pose, with its own intrinsics and
/// barrel distortion.
config::Rig off_rig() {
  config::Rig rig = test::small_rig(4, 128, 80);
  config::CameraSpec& c = rig.cameras[1];
  c.intrinsics.fx *= 0.93;
  c.intrinsics.fy *= 0.94;
  c.intrinsics.cx += 3.5;
  c.intrinsics.cy -= 2.0;
  c.distortion = {-0.12, 0.02, 0.001, -0.0005, 0};
  c.distortion_given = true;
  const CamFromWorld ideal = ideal_cam_from_world(deg_to_rad(c.alpha_deg), rig.radius_m);
  const Eigen::Matrix3d turn =
      Eigen::AngleAxisd(deg_to_rad(2.0), Eigen::Vector3d(0.3, 1, 0.2).normalized())
          .toRotationMatrix();
  CamFromWorld pose;
  pose.rotation = turn * ideal.rotation;
  pose.translation = ideal.translation + Eigen::Vector3d(0.004, -0.002, 0.003);
  c.pose = pose;
  return rig;
}

drivers::sim::RenderOptions fine() {
  drivers::sim::RenderOptions o;
  o.supersample = 3;
  return o;
}

/// What the ideal camera at camera i's ring angle sees, at the working scale.
cv::Mat truth(const drivers::sim::SceneSnapshot& scene, const config::Rig& rig, std::size_t i,
              double scale) {
  const CamFromWorld ideal =
      ideal_cam_from_world(deg_to_rad(rig.cameras[i].alpha_deg), rig.radius_m);
  return *drivers::sim::render_camera(scene, scaled_intrinsics(rig.ideal, scale), {}, ideal,
                                      fine());
}

/// The pixels at least `margin` pixels inside the area the map covers.
cv::Mat inner(const RectifyMap& map, int margin) {
  cv::Mat ones(map.input.height, map.input.width, CV_8U, cv::Scalar(255));
  cv::Mat covered;
  cv::Mat scratch;
  EXPECT_TRUE(rectify(map, ones, covered, scratch));
  cv::Mat eroded;
  cv::erode(covered == 255, eroded, cv::Mat(), cv::Point(-1, -1), margin);
  return eroded;
}

TEST(Rectify, AnIdealCameraIsLeftAsItIs) {
  const config::Rig rig = test::small_rig(4, 64);
  const auto map = make_rectify_map(rig, 2);
  ASSERT_TRUE(map) << map.error().message();
  EXPECT_DOUBLE_EQ(map->coverage, 1.0);
  cv::Mat image(64, 64, CV_8UC3);
  cv::randu(image, 0, 255);
  cv::Mat out;
  cv::Mat scratch;
  ASSERT_TRUE(rectify(*map, image, out, scratch));
  EXPECT_EQ(cv::norm(image, out, cv::NORM_INF), 0.0);
}

TEST(Rectify, APosedDistortedCameraMatchesTheIdealCameraAtInfinity) {
  const config::Rig rig = off_rig();
  const drivers::sim::SceneSnapshot scene(sky(), 0);
  const cv::Mat input = *drivers::sim::render_rig_camera(scene, rig, 1, fine());
  const cv::Mat expected = truth(scene, rig, 1, 1);

  const auto map = make_rectify_map(rig, 1);
  ASSERT_TRUE(map) << map.error().message();
  // 7 % wider than the ideal camera, plus barrel distortion: it sees all of the ideal view.
  EXPECT_DOUBLE_EQ(map->coverage, 1.0);
  cv::Mat out;
  cv::Mat scratch;
  ASSERT_TRUE(rectify(*map, input, out, scratch));
  const cv::Mat mask = inner(*map, 3);
  const double aligned = psnr(out, expected, mask);
  EXPECT_GT(aligned, 38) << "rectified vs the ideal camera";
  RecordProperty("psnr_db", std::to_string(aligned));

  // Without the measured pose (and lens) the same image is far off: the pose is what aligns it.
  config::Rig assumed = rig;
  assumed.cameras[1].pose.reset();
  const auto naive = make_rectify_map(assumed, 1);
  ASSERT_TRUE(naive);
  cv::Mat naive_out;
  ASSERT_TRUE(rectify(*naive, input, naive_out, scratch));
  const double unaligned = psnr(naive_out, expected, mask & inner(*naive, 3));
  EXPECT_LT(unaligned, aligned - 10);
  RecordProperty("psnr_without_pose_db", std::to_string(unaligned));
}

TEST(Rectify, AWorkingScaleShrinksTheInputThenRemaps) {
  const config::Rig rig = off_rig();
  const drivers::sim::SceneSnapshot scene(sky(), 0);
  const cv::Mat input = *drivers::sim::render_rig_camera(scene, rig, 1, fine());
  const auto map = make_rectify_map(rig, 1, 0.5);
  ASSERT_TRUE(map) << map.error().message();
  EXPECT_EQ(map->ideal.width, 64);
  cv::Mat out;
  cv::Mat scratch;
  ASSERT_TRUE(rectify(*map, input, out, scratch));
  ASSERT_EQ(out.size(), cv::Size(64, 64));
  EXPECT_GT(psnr(out, truth(scene, rig, 1, 0.5), inner(*map, 2)), 34);
}

// The shrink before the remap is our own block mean for the factors 2, 4 and 8 (faster than
// OpenCV's): it must give what cv::resize's area averaging gives, for every type rectify takes,
// to within one level of rounding; other factors go through cv::resize itself.
TEST(Rectify, TheShrinkAveragesLikeOpenCvsAreaResizeForEveryType) {
  const config::Rig rig = test::small_rig(4, 96);
  for (const double scale : {0.5, 0.25, 0.125, 1.0 / 3.0, 0.4}) {
    const auto map = make_rectify_map(rig, 1, scale);
    ASSERT_TRUE(map) << map.error().message();
    for (const int type : {CV_8UC1, CV_8UC3, CV_16UC1, CV_16UC3}) {
      cv::Mat input(96, 96, type);
      cv::randu(input, 0, CV_MAT_DEPTH(type) == CV_8U ? 256 : 65536);
      cv::Mat out;
      cv::Mat scratch;
      ASSERT_TRUE(rectify(*map, input, out, scratch));
      cv::Mat shrunk;
      cv::resize(input, shrunk, cv::Size(map->ideal.width, map->ideal.height), 0, 0,
                 cv::INTER_AREA);
      cv::Mat expected;
      cv::remap(shrunk, expected, map->map_xy, map->map_frac, cv::INTER_LINEAR, cv::BORDER_CONSTANT,
                cv::Scalar());
      ASSERT_EQ(out.size(), expected.size());
      ASSERT_EQ(out.type(), type);
      EXPECT_LE(cv::norm(out, expected, cv::NORM_INF), 1.0)
          << "scale " << scale << ", type " << cv::typeToString(type);
      // A mean that is off by a whole block would differ everywhere; rounding differs rarely.
      cv::Mat differs;
      cv::compare(out.reshape(1), expected.reshape(1), differs, cv::CMP_NE);
      EXPECT_LT(cv::countNonZero(differs), differs.total() / 10)
          << "scale " << scale << ", type " << cv::typeToString(type);
    }
  }
}

// Thumbnails: blocks first, then cv::resize for the rest. An exact factor gives the block mean
// itself; any other size stays within a few levels of OpenCV's area resize of the whole image
// (the blocks weigh a partly covered block as a whole), and sizes the blocks cannot reach go
// through cv::resize alone.
TEST(Rectify, ShrinkAreaMatchesOpenCvsAreaResize) {
  cv::Mat input(1024, 768, CV_8UC3);
  cv::randu(input, 0, 256);
  cv::GaussianBlur(input, input, cv::Size(0, 0), 6);  // image-like: neighbours are alike
  for (const cv::Size size : {cv::Size(96, 128), cv::Size(192, 256), cv::Size(70, 93),
                              cv::Size(700, 900), cv::Size(768, 1024)}) {
    cv::Mat out;
    cv::Mat scratch;
    shrink_area(input, size, out, scratch);
    cv::Mat expected;
    cv::resize(input, expected, size, 0, 0, cv::INTER_AREA);
    ASSERT_EQ(out.size(), size);
    ASSERT_EQ(out.type(), input.type());
    const bool exact = size == cv::Size(96, 128) || size == cv::Size(192, 256) ||
                       size == cv::Size(768, 1024) || size == cv::Size(700, 900);
    EXPECT_LE(cv::norm(out, expected, cv::NORM_INF), exact ? 1.0 : 3.0)
        << size.width << "x" << size.height;
  }
  cv::Mat mono(1024, 1024, CV_16UC1);
  cv::randu(mono, 0, 65536);
  cv::Mat out;
  cv::Mat scratch;
  shrink_area(mono, cv::Size(128, 128), out, scratch);
  cv::Mat expected;
  cv::resize(mono, expected, cv::Size(128, 128), 0, 0, cv::INTER_AREA);
  EXPECT_LE(cv::norm(out, expected, cv::NORM_INF), 1.0);
}

TEST(Rectify, AFisheyeRingMatchesTheIdealCamerasAtInfinity) {
  // Four fisheye cameras (OpenCV's fisheye model, about 130 degrees across, 128 px), each turned
  // off its ideal pose: rectified, each matches what its ideal 80-degree camera sees.
  config::Rig rig = test::small_rig(4, 128, 80);
  const drivers::sim::SceneSnapshot scene(sky(), 0);
  for (std::size_t i = 0; i < rig.cameras.size(); ++i) {
    config::CameraSpec& c = rig.cameras[i];
    c.intrinsics.fx = 70.0 + i;
    c.intrinsics.fy = 70.5 + i;
    c.intrinsics.cx += 1.5 - static_cast<double>(i);
    c.distortion = Distortion::fisheye_lens({0.02 * static_cast<double>(i), -0.01, 0.002, 0});
    c.distortion_given = true;
    const CamFromWorld ideal = ideal_cam_from_world(deg_to_rad(c.alpha_deg), rig.radius_m);
    CamFromWorld pose;
    pose.rotation =
        Eigen::AngleAxisd(deg_to_rad(1.5 + 0.5 * static_cast<double>(i)),
                          Eigen::Vector3d(0.2, 1, -0.3 * static_cast<double>(i)).normalized())
            .toRotationMatrix() *
        ideal.rotation;
    pose.translation = ideal.translation;
    c.pose = pose;
  }
  for (std::size_t i = 0; i < rig.cameras.size(); ++i) {
    const cv::Mat input = *drivers::sim::render_rig_camera(scene, rig, i, fine());
    const cv::Mat expected = truth(scene, rig, i, 1);
    const auto map = make_rectify_map(rig, i);
    ASSERT_TRUE(map) << map.error().message();
    EXPECT_DOUBLE_EQ(map->coverage, 1.0) << i;  // the fisheye sees all of the ideal view
    cv::Mat out;
    cv::Mat scratch;
    ASSERT_TRUE(rectify(*map, input, out, scratch));
    const double aligned = psnr(out, expected, inner(*map, 3));
    EXPECT_GT(aligned, 35) << "camera " << i << ": rectified vs the ideal camera";
    RecordProperty("psnr_db_" + std::to_string(i), std::to_string(aligned));

    // Read as a pinhole lens with the same K, the same image is far off: the model matters.
    config::Rig as_pinhole = rig;
    as_pinhole.cameras[i].distortion = Distortion{};
    const auto wrong = make_rectify_map(as_pinhole, i);
    ASSERT_TRUE(wrong);
    cv::Mat wrong_out;
    ASSERT_TRUE(rectify(*wrong, input, wrong_out, scratch));
    EXPECT_LT(psnr(wrong_out, expected, inner(*map, 3) & inner(*wrong, 3)), aligned - 10) << i;
  }
}

TEST(Rectify, PixelsPastTheLensFoldOrOutsideTheImageAreNotSampled) {
  config::Rig rig = test::small_rig(4, 64, 120);   // wide: the corners reach far out
  rig.cameras[0].distortion = {-0.3, 0, 0, 0, 0};  // folds at r^2 = 1/0.9
  rig.cameras[0].distortion_given = true;
  const auto map = make_rectify_map(rig, 0);
  ASSERT_TRUE(map);
  EXPECT_LT(map->coverage, 1.0);
  cv::Mat white(64, 64, CV_8U, cv::Scalar(255));
  cv::Mat out;
  cv::Mat scratch;
  ASSERT_TRUE(rectify(*map, white, out, scratch));
  EXPECT_EQ(out.at<std::uint8_t>(0, 0), 0);      // a corner: past the fold
  EXPECT_EQ(out.at<std::uint8_t>(32, 32), 255);  // the centre
}

// The rows beyond the ideal view (RectifyMap::margin_rows): the ideal view's rows are what they
// are without them, and the margins hold what the ideal camera would see there with a taller
// image; an ideal camera sees nothing there, a wider and turned one does.
TEST(Rectify, MarginRowsHoldWhatTheCameraSeesBeyondTheIdealView) {
  const config::Rig rig = off_rig();
  const drivers::sim::SceneSnapshot scene(sky(), 0);
  const cv::Mat input = *drivers::sim::render_rig_camera(scene, rig, 1, fine());
  constexpr int kMargin = 12;
  const auto plain = make_rectify_map(rig, 1);
  const auto wide = make_rectify_map(rig, 1, 1, kMargin);
  ASSERT_TRUE(plain && wide);
  EXPECT_EQ(wide->coverage, plain->coverage) << "the margins are not counted";
  cv::Mat out_plain;
  cv::Mat out_wide;
  cv::Mat scratch;
  ASSERT_TRUE(rectify(*plain, input, out_plain, scratch));
  ASSERT_TRUE(rectify(*wide, input, out_wide, scratch));
  ASSERT_EQ(out_wide.size(), cv::Size(128, 128 + 2 * kMargin));
  EXPECT_EQ(cv::norm(out_wide.rowRange(kMargin, kMargin + 128), out_plain, cv::NORM_INF), 0.0);

  // 7 % wider and turned 2 degrees: it sees some rows above and below the ideal view.
  const int used = used_margin_rows(*wide);
  EXPECT_GT(used, 2);
  EXPECT_LE(used, kMargin);
  Intrinsics taller = rig.ideal;
  taller.height += 2 * kMargin;
  taller.cy += kMargin;
  const cv::Mat expected = *drivers::sim::render_camera(
      scene, taller, {}, ideal_cam_from_world(deg_to_rad(rig.cameras[1].alpha_deg), rig.radius_m),
      fine());
  cv::Mat margins = inner(*wide, 3);
  margins.rowRange(kMargin, kMargin + 128).setTo(0);
  ASSERT_GT(cv::countNonZero(margins), 0);
  EXPECT_GT(psnr(out_wide, expected, margins), 36) << "the margins against a taller ideal camera";

  // Kept only as far as used: the same rows.
  const RectifyMap cropped = with_margin_rows(*wide, used);
  EXPECT_EQ(cropped.margin_rows, used);
  EXPECT_EQ(used_margin_rows(cropped), used);
  cv::Mat out_cropped;
  ASSERT_TRUE(rectify(cropped, input, out_cropped, scratch));
  EXPECT_EQ(
      cv::norm(out_cropped, out_wide.rowRange(kMargin - used, kMargin + 128 + used), cv::NORM_INF),
      0.0);

  // The ideal camera of a rig at its ideal poses has nothing there.
  const config::Rig ideal_rig = test::small_rig(4, 64);
  const auto ideal_map = make_rectify_map(ideal_rig, 2, 1, 8);
  ASSERT_TRUE(ideal_map);
  EXPECT_EQ(used_margin_rows(*ideal_map), 0);
  EXPECT_FALSE(make_rectify_map(ideal_rig, 2, 1, -1));
}

TEST(Rectify, RefusesABadScaleCameraOrFrameSize) {
  const config::Rig rig = test::small_rig(4, 32);
  auto bad = make_rectify_map(rig, 0, 1.5);
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().where, "scale");
  bad = make_rectify_map(rig, 9);
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().reason.find("no camera 9"), std::string::npos);
  const auto map = make_rectify_map(rig, 0);
  cv::Mat out;
  cv::Mat scratch;
  const auto refused = rectify(*map, cv::Mat(16, 16, CV_8U), out, scratch);
  ASSERT_FALSE(refused);
  EXPECT_NE(refused.error().reason.find("a 16x16 frame for a 32x32 camera"), std::string::npos);
}

}  // namespace
}  // namespace omnicap::pipeline
