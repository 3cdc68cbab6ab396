// OpenCV's fisheye (equidistant) lens model in core's projection: the hard cases of its inverse
// (the centre, grazing rays, the fold, 90 degrees), round trips over a whole image, and agreement
// with cv::fisheye on random points.

#include <cmath>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Dense>
#include <opencv2/calib3d.hpp>

#include "omnicap/core/coverage.h"
#include "omnicap/core/lens.h"
#include "omnicap/core/ring_camera.h"
#include "support/random.h"

namespace omnicap {
namespace {

// A 1024 x 1024 fisheye of about 150 degrees across the diagonal.
const Intrinsics kCamera{1024, 1024, 560, 558, 515.3, 508.7};
const Distortion kLens = Distortion::fisheye_lens({-0.02, 0.004, -0.0007, 0.0001});

double degrees_from_axis(const Eigen::Vector3d& d) {
  return rad_to_deg(std::atan2(d.head<2>().norm(), d.z()));
}

TEST(FisheyeLens, ZeroCoefficientsAreTheEquidistantProjectionNotTheIdentity) {
  const Distortion equidistant = Distortion::fisheye_lens({0, 0, 0, 0});
  EXPECT_FALSE(equidistant.is_identity());
  EXPECT_TRUE(Distortion{}.is_identity());
  // 45 degrees from the axis: r = 1, theta_d = pi / 4.
  const Eigen::Vector2d d = distort_normalized(equidistant, {1, 0});
  EXPECT_NEAR(d.x(), kPi / 4, 1e-15);
  EXPECT_EQ(d.y(), 0);
}

TEST(FisheyeLens, TheImageCentreIsTheOpticalAxis) {
  EXPECT_EQ(distort_normalized(kLens, {0, 0}), Eigen::Vector2d(0, 0));
  const auto centre = undistort_normalized(kLens, {0, 0});
  ASSERT_TRUE(centre) << centre.error().reason;
  EXPECT_EQ(*centre, Eigen::Vector2d(0, 0));
  const auto ray = back_project(kCamera, kLens, CamFromWorld{}, {kCamera.cx, kCamera.cy});
  ASSERT_TRUE(ray);
  EXPECT_NEAR((ray->direction - Eigen::Vector3d::UnitZ()).norm(), 0, 1e-15);
  const auto pixel = project_camera_point(kCamera, kLens, {0, 0, 3});
  ASSERT_TRUE(pixel);
  EXPECT_EQ(*pixel, Eigen::Vector2d(kCamera.cx, kCamera.cy));
  // Across the switch to the series near the axis (r^2 = 1e-14) the map stays smooth: the
  // scale theta_d / r agrees on both sides to double precision.
  for (const double r : {0.99999e-7, 1.00001e-7, 1e-9, 1e-6}) {
    const Eigen::Vector2d d = distort_normalized(kLens, {r, 0});
    const double theta = std::atan(r);
    const double t2 = theta * theta;
    const auto& k = kLens.fisheye;
    const double exact = theta * (1 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3])))) / r;
    EXPECT_NEAR(d.x() / r, exact, 2e-16) << r;
    const auto back = undistort_normalized(kLens, d);
    ASSERT_TRUE(back);
    EXPECT_NEAR(back->x(), r, 1e-22 + 1e-15 * r) << r;
  }
}

TEST(FisheyeLens, ProjectionRoundTripsOverTheWholeImage) {
  int count = 0;
  double widest = 0;
  for (int v = 0; v < kCamera.height; v += 7) {
    for (int u = 0; u < kCamera.width; u += 7) {
      const Eigen::Vector2d pixel(u, v);
      const auto ray = back_project(kCamera, kLens, CamFromWorld{}, pixel);
      ASSERT_TRUE(ray) << u << " " << v << ": " << ray.error().reason;
      widest = std::max(widest, degrees_from_axis(ray->direction));
      const auto again = project_camera_point(kCamera, kLens, ray->direction * 2.5);
      ASSERT_TRUE(again) << u << " " << v;
      ASSERT_NEAR((*again - pixel).norm(), 0, 1e-9) << u << " " << v;
      ++count;
    }
  }
  EXPECT_GT(count, 21000);
  // The corners see about 75 degrees off the axis: a 150-degree diagonal field.
  EXPECT_GT(widest, 72);
  EXPECT_LT(widest, 80);
}

TEST(FisheyeLens, GrazingRaysUpToNinetyDegreesRoundTrip) {
  for (const double degrees : {80.0, 88.0, 89.9, 89.999}) {
    const double theta = deg_to_rad(degrees);
    for (const double phi : {0.0, 0.7, 2.5, -1.9}) {
      const Eigen::Vector3d x_cam(std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi),
                                  std::cos(theta));
      const auto pixel = project_camera_point(kCamera, kLens, x_cam);
      ASSERT_TRUE(pixel);
      const auto ray = back_project(kCamera, kLens, CamFromWorld{}, *pixel);
      ASSERT_TRUE(ray) << degrees << ": " << ray.error().reason;
      // The direction to 1e-12 rad, though tan(theta) is 57 000 at 89.999 degrees.
      EXPECT_NEAR((ray->direction - x_cam).norm(), 0, 1e-12) << degrees << " " << phi;
    }
  }
}

TEST(FisheyeLens, RaysAtOrBeyondNinetyDegreesAreRefused) {
  // theta_d(90 deg) is the farthest distorted radius the normalised form reaches.
  const double theta_d_90 = fisheye_radius(kLens, kPi / 2).value;
  EXPECT_TRUE(undistort_normalized(kLens, {theta_d_90 * 0.999, 0}));
  for (const double beyond : {theta_d_90 * 1.0001, theta_d_90 * 1.5, 10.0}) {
    const auto refused = undistort_normalized(kLens, {0, beyond});
    ASSERT_FALSE(refused) << beyond;
    EXPECT_NE(refused.error().reason.find("90 degrees"), std::string::npos)
        << refused.error().reason;
    EXPECT_NE(refused.error().reason.find("out of scope"), std::string::npos);
  }
  EXPECT_FALSE(undistort_normalized(kLens, {std::nan(""), 0}));
  EXPECT_FALSE(undistort_normalized(kLens, {INFINITY, 0}));
}

TEST(FisheyeLens, FoldOverIsRefusedAndNeverAnsweredFromTheFarBranch) {
  // k1 = -0.3: theta_d = theta (1 - 0.3 theta^2) rises until theta = 1/sqrt(0.9) = 1.054 rad
  // (60.4 degrees, theta_d = 0.7027) and falls beyond: no ray maps past 0.7027.
  const Distortion folding = Distortion::fisheye_lens({-0.3, 0, 0, 0});
  const double fold = 1 / std::sqrt(0.9);
  const auto inside = undistort_normalized(folding, {0.70, 0});
  ASSERT_TRUE(inside) << inside.error().reason;
  EXPECT_LT(std::atan(inside->norm()), fold);
  EXPECT_NEAR(distort_normalized(folding, *inside).x(), 0.70, 1e-14);
  const auto refused = undistort_normalized(folding, {0.5, 0.5});  // |.| = 0.707
  ASSERT_FALSE(refused);
  EXPECT_NE(refused.error().reason.find("folds over"), std::string::npos) << refused.error().reason;
  // Every answer over a dense grid is on the branch connected to the centre.
  for (double x = -1.2; x <= 1.2; x += 0.01) {
    for (double y = -1.2; y <= 1.2; y += 0.03) {
      const auto r = undistort_normalized(folding, {x, y});
      if (!r) continue;
      ASSERT_LT(std::atan(r->norm()), fold + 1e-12) << x << " " << y;
      ASSERT_GE(r->dot(Eigen::Vector2d(x, y)), 0) << x << " " << y;
    }
  }
  // distortion_is_monotonic_at sees the fold where the distorted radius stops growing.
  EXPECT_TRUE(distortion_is_monotonic_at(folding, {std::tan(fold - 0.01), 0}));
  EXPECT_FALSE(distortion_is_monotonic_at(folding, {std::tan(fold + 0.01), 0}));
}

TEST(FisheyeLens, MonotonicAgreesWithTheSlopeOfTheDistortedRadius) {
  test::Random rnd(5);
  for (int i = 0; i < 2000; ++i) {
    const Distortion d =
        Distortion::fisheye_lens({rnd.uniform(-0.4, 0.2), rnd.uniform(-0.1, 0.1),
                                  rnd.uniform(-0.05, 0.05), rnd.uniform(-0.01, 0.01)});
    const double r = rnd.uniform(0.01, 6);
    const double h = 1e-6;
    const double slope =
        (distort_normalized(d, {r + h, 0}).x() - distort_normalized(d, {r - h, 0}).x()) / (2 * h);
    const double value = distort_normalized(d, {r, 0}).x();
    if (std::abs(slope) < 1e-6) continue;  // too close to the fold to tell numerically
    EXPECT_EQ(distortion_is_monotonic_at(d, {r * 0.6, r * 0.8}), slope > 0 && value >= 0)
        << r << " " << slope;
  }
}

TEST(FisheyeLens, HorizontalFieldOfViewFollowsTheModel) {
  // Equidistant: the angle is the pixel distance over f, edge to edge.
  const Distortion equidistant = Distortion::fisheye_lens({0, 0, 0, 0});
  EXPECT_NEAR(horizontal_fov(kCamera, equidistant), 1024 / kCamera.fx, 1e-12);
  EXPECT_EQ(horizontal_fov(kCamera, Distortion{}), horizontal_fov(kCamera));
  // A lens too wide for its image: its edges lie past 90 degrees, which caps each side.
  const Intrinsics wide{1024, 1024, 250, 250, 511.5, 511.5};
  EXPECT_NEAR(horizontal_fov(wide, equidistant), kPi, 1e-9);
}

cv::Mat coefficients(const Distortion& d) {
  return (cv::Mat_<double>(1, 4) << d.fisheye[0], d.fisheye[1], d.fisheye[2], d.fisheye[3]);
}

TEST(FisheyeLens, MatchesOpenCvFisheyeProjectPoints) {
  test::Random rnd(17);
  for (int i = 0; i < 2000; ++i) {
    const Eigen::Matrix3d rotation = rnd.rotation();
    const Eigen::Vector3d translation = rnd.vector(-1, 1);
    const Intrinsics k{1024,
                       1024,
                       rnd.uniform(250, 700),
                       rnd.uniform(250, 700),
                       rnd.uniform(450, 570),
                       rnd.uniform(450, 570)};
    const Distortion d =
        Distortion::fisheye_lens({rnd.uniform(-0.1, 0.1), rnd.uniform(-0.03, 0.03),
                                  rnd.uniform(-0.01, 0.01), rnd.uniform(-0.002, 0.002)});
    // Up to about 80 degrees off the axis.
    const Eigen::Vector3d in_cam(rnd.uniform(-4, 4), rnd.uniform(-4, 4), rnd.uniform(0.7, 5));
    const Eigen::Vector3d world = rotation.transpose() * (in_cam - translation);
    cv::Mat rmat(3, 3, CV_64F), rvec;
    const cv::Mat tvec =
        (cv::Mat_<double>(3, 1) << translation.x(), translation.y(), translation.z());
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) rmat.at<double>(r, c) = rotation(r, c);
    cv::Rodrigues(rmat, rvec);
    const cv::Matx33d camera_matrix(k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1);
    std::vector<cv::Point3d> object{{world.x(), world.y(), world.z()}};
    std::vector<cv::Point2d> image;
    cv::fisheye::projectPoints(object, image, rvec, tvec, camera_matrix, coefficients(d));
    const auto pixel = project_world_point(k, d, CamFromWorld{rotation, translation}, world);
    ASSERT_TRUE(pixel);
    // OpenCV goes through Rodrigues and back, which costs a few ulps of the rotation.
    ASSERT_NEAR(pixel->x(), image[0].x, 1e-7);
    ASSERT_NEAR(pixel->y(), image[0].y, 1e-7);
  }
}

TEST(FisheyeLens, UndistortAgreesWithOpenCvFisheyeUndistortPoints) {
  test::Random rnd(19);
  const cv::Matx33d camera_matrix(kCamera.fx, 0, kCamera.cx, 0, kCamera.fy, kCamera.cy, 0, 0, 1);
  for (int i = 0; i < 2000; ++i) {
    const cv::Point2d pixel(rnd.uniform(0, kCamera.width - 1), rnd.uniform(0, kCamera.height - 1));
    std::vector<cv::Point2d> src{pixel}, dst;
    cv::fisheye::undistortPoints(
        src, dst, camera_matrix, coefficients(kLens), cv::noArray(), cv::noArray(),
        cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 100, 1e-15));
    const Eigen::Vector2d distorted((pixel.x - kCamera.cx) / kCamera.fx,
                                    (pixel.y - kCamera.cy) / kCamera.fy);
    const auto ours = undistort_normalized(kLens, distorted);
    ASSERT_TRUE(ours) << ours.error().reason;
    // Relative: at 75 degrees a normalised coordinate is near 4.
    ASSERT_NEAR(ours->x(), dst[0].x, 1e-9 * (1 + std::abs(dst[0].x)));
    ASSERT_NEAR(ours->y(), dst[0].y, 1e-9 * (1 + std::abs(dst[0].y)));
  }
}

TEST(FisheyeLens, TheTemplatedFormulaIsTheProjection) {
  // apply_lens (what Ceres differentiates in calib/) and distort_normalized are one formula.
  test::Random rnd(23);
  for (int i = 0; i < 100; ++i) {
    const Eigen::Vector2d xy(rnd.uniform(-3, 3), rnd.uniform(-3, 3));
    double xd = 0, yd = 0;
    apply_lens(kLens, xy.x(), xy.y(), xd, yd);
    EXPECT_EQ(Eigen::Vector2d(xd, yd), distort_normalized(kLens, xy));
  }
}

}  // namespace
}  // namespace omnicap
