// Intrinsics from board views the sim filmed with a known lens (fx = 600, k1 = -0.2, k2 = 0.05,
// 640 x 480), in process: the estimate against the truth (issue 26: fx, fy within 0.2 %, cx, cy
// within 2 px, the lens model within 0.5 px over the whole image) for a chessboard and a ChArUco
// board, and the views that are refused with their reasons.

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "board_views.h"
#include "omnicap/calib/intrinsics.h"

namespace omnicap::test {
namespace {

using ::testing::HasSubstr;
using ::testing::StartsWith;

constexpr int kViews = kCalibViews;

/// What the rig file says before calibration: the lens's nominal values, a few % off.
Intrinsics nominal() {
  return {640, 480, 620.0, 620.0, 319.5, 239.5};
}

std::vector<calib::ViewDetection> detect_all(const config::Board& board,
                                             const calib::IntrinsicsOptions& options = {}) {
  std::vector<calib::ViewDetection> views;
  for (const auto& file : cached_views(board, kViews)) {
    const cv::Mat grey = cv::imread(file.string(), cv::IMREAD_GRAYSCALE);
    views.push_back(calib::detect_view(board, file.filename().string(), grey, nominal(), options));
  }
  return views;
}

class Intrinsics_ : public ::testing::TestWithParam<config::Board> {};

TEST_P(Intrinsics_, RecoversTheTruthLens) {
  const config::Board board = GetParam();
  std::vector<calib::ViewDetection> views = detect_all(board);
  for (const auto& v : views) EXPECT_EQ(v.rejected, "") << v.name;
  const auto estimate = calib::calibrate_intrinsics("cam00", board, views, nominal(), {});
  ASSERT_TRUE(estimate) << estimate.error().message();
  const Intrinsics truth = truth_intrinsics();
  const Intrinsics& k = estimate->intrinsics;
  EXPECT_EQ(k.width, truth.width);
  EXPECT_EQ(k.height, truth.height);
  EXPECT_NEAR(k.fx / truth.fx, 1, 0.002);
  EXPECT_NEAR(k.fy / truth.fy, 1, 0.002);
  EXPECT_NEAR(k.cx, truth.cx, 2);
  EXPECT_NEAR(k.cy, truth.cy, 2);
  const double model =
      calib::max_model_difference_px(truth, truth_distortion(), k, estimate->distortion, 8);
  EXPECT_LT(model, 0.5);
  EXPECT_LT(estimate->rms_px, 0.3);
  EXPECT_EQ(estimate->views.size() + estimate->dropped.size(), static_cast<std::size_t>(kViews));
  EXPECT_FALSE(estimate->coverage.poor) << estimate->coverage.summary;
  std::printf(
      "%s: fx %.3f (%.4f %%) fy %.3f (%.4f %%) cx %.3f (%+.3f) cy %.3f (%+.3f) model "
      "%.3f px rms %.3f px views %zu\n",
      std::string(to_string(board.type)).c_str(), k.fx, 100 * (k.fx / truth.fx - 1), k.fy,
      100 * (k.fy / truth.fy - 1), k.cx, k.cx - truth.cx, k.cy, k.cy - truth.cy, model,
      estimate->rms_px, estimate->views.size());
}

INSTANTIATE_TEST_SUITE_P(Both, Intrinsics_, ::testing::Values(chessboard(), charuco_board()),
                         [](const auto& p) { return std::string(to_string(p.param.type)); });

TEST(IntrinsicsViews, RefusesBlurredObliqueAndEmptyViewsWithTheReason) {
  const config::Board board = chessboard();
  const cv::Mat sharp =
      cv::imread(cached_views(board, kViews).front().string(), cv::IMREAD_GRAYSCALE);
  const calib::ViewDetection good = calib::detect_view(board, "good", sharp, nominal(), {});
  EXPECT_EQ(good.rejected, "");
  EXPECT_LT(good.edge_width_px, 3.0);

  cv::Mat blurred;
  cv::GaussianBlur(sharp, blurred, cv::Size(), 3.0);
  const calib::ViewDetection soft = calib::detect_view(board, "soft", blurred, nominal(), {});
  EXPECT_THAT(soft.rejected, StartsWith("blurred: edges")) << soft.rejected;

  const cv::Mat empty(480, 640, CV_8U, cv::Scalar(120));
  EXPECT_THAT(calib::detect_view(board, "empty", empty, nominal(), {}).rejected,
              StartsWith("board not found"));

  // Turned 72 degrees about its vertical axis: found, but past the 70 degree limit... or, at
  // such a slant, not found at all. Either way it is refused.
  BoardPose pose;
  const Eigen::Vector3d centre(board.width_m() / 2, board.height_m() / 2, 0);
  pose.rotation = Eigen::AngleAxisd(deg_to_rad(72), Eigen::Vector3d::UnitY()).toRotationMatrix();
  pose.translation = Eigen::Vector3d(0, 0, 0.45) - pose.rotation * centre;
  const cv::Mat slanted =
      render_board_view(board, pose, truth_intrinsics(), truth_distortion(), 3, 1.0);
  const calib::ViewDetection oblique = calib::detect_view(board, "oblique", slanted, nominal(), {});
  EXPECT_NE(oblique.rejected, "");
  if (oblique.edge_width_px > 0) {
    EXPECT_THAT(oblique.rejected, HasSubstr("too oblique"));
  }

  // A stricter limit refuses a view the default accepts, and says why.
  calib::IntrinsicsOptions strict;
  strict.max_tilt_deg = 10;
  const calib::ViewDetection tilted = calib::detect_view(board, "tilted", sharp, nominal(), strict);
  EXPECT_THAT(tilted.rejected, HasSubstr("too oblique: board turned"));
}

TEST(IntrinsicsViews, TooFewCornersOnAPartlySeenChArUcoBoard) {
  const config::Board board = charuco_board();
  // View 1 aims the board at the image's top-left corner: part of it is outside.
  const cv::Mat view = cv::imread(cached_views(board, kViews)[1].string(), cv::IMREAD_GRAYSCALE);
  calib::IntrinsicsOptions options;
  options.min_corners = 100;  // more than the board has
  const calib::ViewDetection v = calib::detect_view(board, "v", view, nominal(), options);
  int seen = 0;
  ASSERT_EQ(std::sscanf(v.rejected.c_str(), "too few corners: %d (at least 100)", &seen), 1)
      << v.rejected;
  EXPECT_GT(seen, 8);
  EXPECT_LT(seen, board.inner_cols() * board.inner_rows());
}

TEST(IntrinsicsViews, TooFewViewsFailNamingTheCamera) {
  const config::Board board = chessboard();
  std::vector<calib::ViewDetection> views = detect_all(board);
  views.resize(5);
  const auto estimate = calib::calibrate_intrinsics("cam07", board, views, nominal(), {});
  ASSERT_FALSE(estimate);
  EXPECT_EQ(estimate.error().where, "cam07");
  EXPECT_EQ(estimate.error().reason, "5 usable views of 5; at least 8 are needed");
}

TEST(IntrinsicsViews, CoverageSaysWhereNoCornersFell) {
  const config::Board board = chessboard();
  std::vector<calib::ViewDetection> views = detect_all(board);
  const calib::Coverage all = calib::coverage_of(views, 640, 480);
  EXPECT_FALSE(all.poor) << all.summary;
  EXPECT_TRUE(all.empty_corners.empty()) << all.summary;
  // The views aimed at the centre only (spread_poses aims views 0 and 13-16 near it).
  std::vector<calib::ViewDetection> middle = {views[0], views[15], views[16]};
  const calib::Coverage centre = calib::coverage_of(middle, 640, 480);
  EXPECT_TRUE(centre.poor);
  EXPECT_EQ(centre.empty_corners.size(), 4u) << centre.summary;
  EXPECT_THAT(centre.summary, HasSubstr("no corners in the image's top-left"));
  const cv::Mat picture = calib::coverage_image(middle, 640, 480, "cam00");
  EXPECT_EQ(picture.cols, 640);
  EXPECT_GT(picture.rows, 480);
  // An empty corner cell is tinted red; a cell with corners is not.
  const cv::Vec3b corner = picture.at<cv::Vec3b>(10, 10);
  EXPECT_GT(corner[2], corner[1] + 40);
}

TEST(LensModel, DifferenceOfALensWithItselfIsZero) {
  EXPECT_LT(calib::max_model_difference_px(truth_intrinsics(), truth_distortion(),
                                           truth_intrinsics(), truth_distortion()),
            1e-9);
  Intrinsics shifted = truth_intrinsics();
  shifted.cx += 1;
  EXPECT_NEAR(calib::max_model_difference_px(truth_intrinsics(), truth_distortion(), shifted,
                                             truth_distortion()),
              1, 1e-9);
}

}  // namespace
}  // namespace omnicap::test

namespace omnicap::test {
namespace {

TEST(IntrinsicsViews, FisheyeModelFitsToo) {
  // OpenCV's fisheye model is not the lens the sim filmed (that is the 5-parameter one), but
  // over a 56 degree field it fits it closely.
  const config::Board board = chessboard();
  std::vector<calib::ViewDetection> views = detect_all(board);
  calib::IntrinsicsOptions options;
  options.model = LensModel::fisheye;
  const auto estimate = calib::calibrate_intrinsics("cam00", board, views, nominal(), options);
  ASSERT_TRUE(estimate) << estimate.error().message();
  EXPECT_EQ(estimate->distortion.model, LensModel::fisheye);
  EXPECT_LT(estimate->rms_px, 0.5);
  EXPECT_EQ(estimate->distortion.as_array(), (std::array<double, 5>{}));
  EXPECT_NE(estimate->distortion.fisheye[0], 0.0);
  EXPECT_NEAR(estimate->intrinsics.cx, truth_intrinsics().cx, 3);
}

constexpr int kFisheyeViews = 20;

/// The fisheye's nominal values before calibration: a few % off, centred.
Intrinsics fisheye_nominal() {
  return {1024, 1024, 550.0, 550.0, 511.5, 511.5};
}

TEST(IntrinsicsFisheye, RecoversTheTruthFisheyeLens) {
  // The sim films a fisheye of about 150 degrees across the diagonal (board_views.h); the
  // estimate meets issue 26's bar for it as for the pinhole lens.
  const config::Board board = chessboard();
  const Intrinsics truth = fisheye_truth_intrinsics();
  const Distortion truth_d = fisheye_truth_distortion();
  calib::IntrinsicsOptions options;
  options.model = LensModel::fisheye;
  std::vector<calib::ViewDetection> views;
  for (const auto& file : cached_views(board, kFisheyeViews, truth, truth_d)) {
    const cv::Mat grey = cv::imread(file.string(), cv::IMREAD_GRAYSCALE);
    views.push_back(
        calib::detect_view(board, file.filename().string(), grey, fisheye_nominal(), options));
  }
  std::size_t usable = 0;
  for (const auto& v : views) {
    usable += v.rejected.empty();
    EXPECT_EQ(v.rejected, "") << v.name;
  }
  const auto estimate =
      calib::calibrate_intrinsics("cam00", board, views, fisheye_nominal(), options);
  ASSERT_TRUE(estimate) << estimate.error().message();
  EXPECT_EQ(estimate->distortion.model, LensModel::fisheye);
  const Intrinsics& k = estimate->intrinsics;
  EXPECT_NEAR(k.fx / truth.fx, 1, 0.002);
  EXPECT_NEAR(k.fy / truth.fy, 1, 0.002);
  EXPECT_NEAR(k.cx, truth.cx, 2);
  EXPECT_NEAR(k.cy, truth.cy, 2);
  // Over the whole image, out to 75 degrees off the axis in its corners.
  const double model = calib::max_model_difference_px(truth, truth_d, k, estimate->distortion, 8);
  EXPECT_LT(model, 0.5);
  EXPECT_LT(estimate->rms_px, 0.3);
  EXPECT_FALSE(estimate->coverage.poor) << estimate->coverage.summary;
  const auto& c = estimate->distortion.fisheye;
  std::printf(
      "fisheye: fx %.3f (%.4f %%) fy %.3f (%.4f %%) cx %.3f (%+.3f) cy %.3f (%+.3f) k %.5f %.5f "
      "%.5f %.5f model %.3f px rms %.3f px views %zu of %zu usable\n",
      k.fx, 100 * (k.fx / truth.fx - 1), k.fy, 100 * (k.fy / truth.fy - 1), k.cx, k.cx - truth.cx,
      k.cy, k.cy - truth.cy, c[0], c[1], c[2], c[3], model, estimate->rms_px,
      estimate->views.size(), usable);
}

TEST(IntrinsicsFisheye, ModelDifferenceComparesAcrossModels) {
  // The measure follows each lens' own model: a fisheye against itself is 0, against a pinhole
  // lens without distortion and the same K it is the fisheye's whole bending, large at the rim.
  const Intrinsics k = fisheye_truth_intrinsics();
  const Distortion d = fisheye_truth_distortion();
  EXPECT_LT(calib::max_model_difference_px(k, d, k, d), 1e-9);
  Intrinsics shifted = k;
  shifted.cy += 0.5;
  EXPECT_NEAR(calib::max_model_difference_px(k, d, shifted, d), 0.5, 1e-9);
  EXPECT_GT(calib::max_model_difference_px(k, d, k, Distortion{}), 100);
}

}  // namespace
}  // namespace omnicap::test
