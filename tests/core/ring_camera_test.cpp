// The ring camera model of shared/spec/geometry.md, checked against brute-force ray arithmetic
// and, for the distortion model, against OpenCV's own implementation.

#include "omnicap/core/ring_camera.h"

#include <cmath>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Dense>
#include <opencv2/calib3d.hpp>

#include "support/random.h"

namespace omnicap {
namespace {

const Intrinsics kSim16{1024, 1024, 610.1778394082355, 610.1778394082355, 511.5, 511.5};
constexpr double kRadius = 0.20;

// Angle between two azimuths, in (-pi, pi]: compares angles across the 0/2pi seam.
double angle_difference(double a, double b) {
  return wrap_pi(a - b);
}

// The left of a viewer looking along azimuth theta: the opposite of increasing azimuth.
Eigen::Vector3d left_of(double theta) {
  return {std::sin(theta), 0, std::cos(theta)};
}

// Distance from point p to the line through a ray.
double distance_to_ray(const Ray& ray, const Eigen::Vector3d& p) {
  return (p - ray.origin).cross(ray.direction).norm();
}

TEST(WrapAngle, StaysInHalfOpenRange) {
  EXPECT_EQ(wrap_two_pi(0.0), 0.0);
  EXPECT_EQ(wrap_two_pi(kTwoPi), 0.0);
  EXPECT_EQ(wrap_two_pi(-1e-17), 0.0);  // -1e-17 + 2 pi rounds to 2 pi: must not come back as 2 pi
  EXPECT_FALSE(std::signbit(wrap_two_pi(-0.0)));
  EXPECT_NEAR(wrap_two_pi(-kPi / 2), 1.5 * kPi, 1e-15);
  EXPECT_NEAR(wrap_two_pi(7 * kTwoPi + 1.0), 1.0, 1e-12);
  EXPECT_NEAR(wrap_pi(kPi), -kPi, 1e-15);
  EXPECT_NEAR(wrap_pi(-kPi - 0.25), kPi - 0.25, 1e-15);
  test::Random rnd;
  for (int i = 0; i < 10000; ++i) {
    const double a = rnd.uniform(-1e3, 1e3);
    const double w = wrap_two_pi(a);
    ASSERT_GE(w, 0.0);
    ASSERT_LT(w, kTwoPi);
    ASSERT_NEAR(std::remainder(a - w, kTwoPi), 0.0, 1e-12);
  }
}

TEST(IdealPose, CentreAxisAndImageXFollowTheSpec) {
  test::Random rnd;
  for (int i = 0; i < 2000; ++i) {
    const double alpha = rnd.uniform(0, kTwoPi);
    const double r = rnd.uniform(0.01, 2.0);
    const CamFromWorld pose = ideal_cam_from_world(alpha, r);
    // A rotation: orthonormal with determinant +1.
    ASSERT_LT((pose.rotation.transpose() * pose.rotation - Eigen::Matrix3d::Identity()).norm(),
              1e-14);
    ASSERT_NEAR(pose.rotation.determinant(), 1.0, 1e-14);
    // Centre C = r (cos a, 0, -sin a), found by solving R C + t = 0 rather than by formula.
    const Eigen::Vector3d centre = pose.rotation.colPivHouseholderQr().solve(-pose.translation);
    ASSERT_LT((centre - r * Eigen::Vector3d(std::cos(alpha), 0, -std::sin(alpha))).norm(), 1e-14);
    // It looks outward along azimuth alpha: a point ahead of it projects to the image centre.
    const Eigen::Vector3d ahead = centre + 3.0 * ring_outward(alpha);
    const Eigen::Vector3d x_cam = pose.apply(ahead);
    ASSERT_NEAR(x_cam.x(), 0, 1e-13);
    ASSERT_NEAR(x_cam.y(), 0, 1e-13);
    ASSERT_NEAR(x_cam.z(), 3.0, 1e-13);
    ASSERT_NEAR(angle_difference(azimuth(ring_outward(alpha)), alpha), 0, 1e-14);
    // Image x grows towards the viewer's right, which is where azimuth grows.
    const Eigen::Vector3d right_point =
        pose.rotation.transpose() * (Eigen::Vector3d(0.1, 0, 1) - pose.translation);
    ASSERT_GT(angle_difference(azimuth(right_point - centre), alpha), 0);
    // Y is shared with the world: image rows grow downwards, as world Y does.
    ASSERT_NEAR(pose.rotation(1, 1), 1.0, 0);
  }
}

TEST(Azimuth, HandlesTheSeamAndDegenerateDirections) {
  EXPECT_EQ(azimuth({1, 0, 0}), 0.0);
  EXPECT_FALSE(std::signbit(azimuth({1, 0, 0})));
  EXPECT_NEAR(azimuth({0, 0, -1}), kPi / 2, 1e-15);  // -Z is 90 degrees to the viewer's right
  EXPECT_NEAR(azimuth({-1, 0, 0}), kPi, 1e-15);
  EXPECT_NEAR(azimuth({-1, 0, -0.0}), kPi, 1e-15);
  const double just_below_seam = azimuth({1, 0, 1e-12});
  EXPECT_LT(just_below_seam, kTwoPi);
  EXPECT_NEAR(just_below_seam, kTwoPi - 1e-12, 1e-15);
  EXPECT_EQ(azimuth({0, 1, 0}), 0.0);  // straight down has no azimuth: 0 by definition
  EXPECT_NEAR(azimuth({2, -50, -2}), kPi / 4, 1e-15);  // elevation does not matter
}

TEST(Projection, BackProjectedRayPassesThroughThePoint) {
  test::Random rnd(7);
  int checked = 0;
  double worst = 0;
  for (int i = 0; i < 5000; ++i) {
    CamFromWorld pose;
    pose.rotation = rnd.rotation();
    pose.translation = rnd.vector(-2, 2);
    const Intrinsics k{640,
                       480,
                       rnd.uniform(200, 2000),
                       rnd.uniform(200, 2000),
                       rnd.uniform(200, 440),
                       rnd.uniform(150, 330)};
    // Lenses and angles (up to about 40 degrees off axis) where the model is monotone
    // (d r_distorted / d r >= 0.5): beyond its fold a pixel is the image of two rays.
    const Distortion d{rnd.uniform(-0.2, 0.2), rnd.uniform(-0.05, 0.05), rnd.uniform(-0.01, 0.01),
                       rnd.uniform(-0.01, 0.01), rnd.uniform(-0.01, 0.01)};
    const Eigen::Vector3d in_cam(rnd.uniform(-0.56, 0.56), rnd.uniform(-0.56, 0.56), 1.0);
    const Eigen::Vector3d world =
        pose.rotation.transpose() * (in_cam * rnd.uniform(0.1, 50) - pose.translation);
    const auto pixel = project_world_point(k, d, pose, world);
    ASSERT_TRUE(pixel.has_value());
    const auto ray = back_project(k, d, pose, *pixel);
    ASSERT_TRUE(ray.has_value()) << ray.error().message();
    ASSERT_NEAR(ray->direction.norm(), 1.0, 1e-14);
    const double along = (world - ray->origin).dot(ray->direction);
    ASSERT_GT(along, 0) << "the ray must point towards the point, not away";
    const double miss = distance_to_ray(*ray, world) / along;
    worst = std::max(worst, miss);
    ASSERT_LT(miss, 1e-10);
    ++checked;
  }
  EXPECT_EQ(checked, 5000);
  RecordProperty("worst_relative_miss", std::to_string(worst));
}

TEST(Projection, MatchesOpenCvProjectPoints) {
  test::Random rnd(11);
  for (int i = 0; i < 2000; ++i) {
    const Eigen::Matrix3d rotation = rnd.rotation();
    const Eigen::Vector3d translation = rnd.vector(-1, 1);
    const Intrinsics k{1024,
                       768,
                       rnd.uniform(300, 1500),
                       rnd.uniform(300, 1500),
                       rnd.uniform(400, 600),
                       rnd.uniform(300, 450)};
    const Distortion d{rnd.uniform(-0.4, 0.4), rnd.uniform(-0.2, 0.2), rnd.uniform(-0.02, 0.02),
                       rnd.uniform(-0.02, 0.02), rnd.uniform(-0.1, 0.1)};
    const Eigen::Vector3d in_cam(rnd.uniform(-0.8, 0.8), rnd.uniform(-0.8, 0.8),
                                 rnd.uniform(0.5, 20));
    const Eigen::Vector3d world = rotation.transpose() * (in_cam - translation);

    cv::Mat rmat(3, 3, CV_64F), rvec,
        tvec = (cv::Mat_<double>(3, 1) << translation.x(), translation.y(), translation.z());
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) rmat.at<double>(r, c) = rotation(r, c);
    cv::Rodrigues(rmat, rvec);
    const cv::Matx33d camera_matrix(k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1);
    const std::vector<double> coefficients{d.k1, d.k2, d.p1, d.p2, d.k3};
    std::vector<cv::Point3d> object{{world.x(), world.y(), world.z()}};
    std::vector<cv::Point2d> image;
    cv::projectPoints(object, rvec, tvec, camera_matrix, coefficients, image);

    CamFromWorld pose{rotation, translation};
    const auto pixel = project_world_point(k, d, pose, world);
    ASSERT_TRUE(pixel.has_value());
    // OpenCV goes through Rodrigues and back, which costs a few ulps of the rotation.
    ASSERT_NEAR(pixel->x(), image[0].x, 1e-7);
    ASSERT_NEAR(pixel->y(), image[0].y, 1e-7);
  }
}

TEST(Projection, UndistortAgreesWithOpenCv) {
  test::Random rnd(13);
  int refused = 0;
  for (int i = 0; i < 1000; ++i) {
    const Intrinsics k{1024, 768, 800, 800, 512, 384};
    const Distortion d{rnd.uniform(-0.25, 0.25), rnd.uniform(-0.05, 0.05),
                       rnd.uniform(-0.005, 0.005), rnd.uniform(-0.005, 0.005), 0.0};
    const cv::Point2d pixel(rnd.uniform(0, 1023), rnd.uniform(0, 767));
    std::vector<cv::Point2d> src{pixel}, dst;
    const cv::Matx33d camera_matrix(k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1);
    cv::undistortPoints(
        src, dst, camera_matrix, d.as_array(), cv::noArray(), cv::noArray(),
        cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 200, 1e-15));
    const Eigen::Vector2d distorted((pixel.x - k.cx) / k.fx, (pixel.y - k.cy) / k.fy);
    const auto ours = undistort_normalized(d, distorted);
    if (!ours) {
      // Strong barrel distortion cannot reach the far corners: no ray maps there. OpenCV still
      // answers; its answer does not distort back to the pixel, so refusing is right.
      const Eigen::Vector2d opencv_back = distort_normalized(d, {dst[0].x, dst[0].y});
      ASSERT_GT((opencv_back - distorted).norm(), 1e-6);
      ++refused;
      continue;
    }
    ASSERT_NEAR(ours->x(), dst[0].x, 1e-8);
    ASSERT_NEAR(ours->y(), dst[0].y, 1e-8);
    // And ours is exact: distorting it again gives the pixel back.
    const Eigen::Vector2d again = distort_normalized(d, *ours);
    ASSERT_NEAR(again.x() * k.fx + k.cx, pixel.x, 1e-8);
    ASSERT_NEAR(again.y() * k.fy + k.cy, pixel.y, 1e-8);
  }
  EXPECT_LT(refused, 100) << "most of these lenses reach the whole image";
}

TEST(Projection, PointsBehindOrBesideTheCameraAreNotProjected) {
  const CamFromWorld pose = ideal_cam_from_world(0.3, kRadius);
  const Eigen::Vector3d centre = pose.centre();
  EXPECT_FALSE(project_world_point(kSim16, {}, pose, centre - ring_outward(0.3)).has_value());
  EXPECT_FALSE(project_world_point(kSim16, {}, pose, centre).has_value());  // z = 0 exactly
  EXPECT_FALSE(project_camera_point(kSim16, {}, {1, 1, 0}).has_value());
  EXPECT_FALSE(project_camera_point(kSim16, {}, {1, 1, -1e-300}).has_value());
  EXPECT_FALSE(project_camera_point(kSim16, {}, {1, 1, std::nan("")}).has_value());
  EXPECT_TRUE(
      project_camera_point(kSim16, {}, {1e6, 0, 1e-3}).has_value());  // grazing but in front
}

TEST(Projection, StrongDistortionOutsideItsValidRadiusIsRefused) {
  // k1 = -0.5: r_d = r (1 - 0.5 r^2) peaks at r = 0.816 (r_d = 0.544); beyond that no ray maps
  // here.
  const Distortion barrel{-0.5, 0, 0, 0, 0};
  EXPECT_TRUE(undistort_normalized(barrel, {0.5, 0}).has_value());
  const auto refused = undistort_normalized(barrel, {0.6, 0});
  ASSERT_FALSE(refused.has_value());
  EXPECT_NE(refused.error().reason.find("distortion"), std::string::npos);
  EXPECT_FALSE(undistort_normalized(barrel, {std::nan(""), 0}).has_value());
}

TEST(Projection, MirroredBranchOfTheLensIsRefused) {
  // k1 = -0.3: r (1 - 0.3 r^2) folds at r = 1.054 and is negative beyond 1.826, where the
  // Jacobian's determinant is positive again. A distorted point like (-1.2, -1) has a root
  // there (r ~ 2.1, pointing away from the pixel); it is not a ray of the lens.
  const Distortion barrel{-0.3, 0, 0, 0, 0};
  for (const Eigen::Vector2d& distorted :
       {Eigen::Vector2d(-1.2, -1.0), Eigen::Vector2d(0.9, 0.9), Eigen::Vector2d(-1.19, 1.19)}) {
    const auto r = undistort_normalized(barrel, distorted);
    if (r) {
      // If anything comes back it must be on the valid branch: same direction, inside the fold.
      EXPECT_GT(r->dot(distorted), 0);
      EXPECT_LT(r->norm(), 1.0541);
    }
  }
  // Every answer it gives for a dense grid of pixels is on the rising branch.
  for (double x = -1.5; x <= 1.5; x += 0.01) {
    for (double y = -1.5; y <= 1.5; y += 0.05) {
      const auto r = undistort_normalized(barrel, {x, y});
      if (!r) continue;
      ASSERT_LT(r->squaredNorm(), 1.0 / 0.9 + 1e-9) << x << " " << y;
      ASSERT_GE(r->dot(Eigen::Vector2d(x, y)), 0) << x << " " << y;
    }
  }
}

TEST(PhiSpace, RaysThroughAColumnHaveAzimuthAlphaPlusOmega) {
  test::Random rnd(17);
  // Ring angles near the seam on purpose: alpha + omega wraps past 0 and 2 pi.
  const std::vector<double> alphas{0.0, 1e-9, kTwoPi - 1e-9, 0.01, kTwoPi - 0.3, 3.0};
  for (const double alpha : alphas) {
    const CamFromWorld pose = ideal_cam_from_world(alpha, kRadius);
    for (const double u : {-0.5, 0.0, 100.25, kSim16.cx, 900.0, 1023.0, 1023.5}) {
      const double v = rnd.uniform(-0.5, 1023.5);
      const auto ray = back_project(kSim16, {}, pose, {u, v});
      ASSERT_TRUE(ray.has_value());
      const double expected = wrap_two_pi(alpha + column_angle(kSim16, u));
      ASSERT_NEAR(angle_difference(azimuth(ray->direction), expected), 0, 1e-13) << "u=" << u;
      // s = fy tan(elevation) with fx = fy; elevation grows downwards, as Y does.
      const double horizontal = std::hypot(ray->direction.x(), ray->direction.z());
      const PhiPoint p = to_phi_space(kSim16, {u, v});
      ASSERT_NEAR(p.s, kSim16.fy * ray->direction.y() / horizontal, 1e-9);
    }
  }
}

TEST(PhiSpace, RoundTripsUpToGrazingColumns) {
  test::Random rnd(19);
  // A very wide ideal camera so that edge columns sit near omega = +-90 degrees.
  const Intrinsics wide{4000, 1000, 2.0, 2.0, 1999.5, 499.5};
  EXPECT_GT(rad_to_deg(column_angle(wide, 3999.5)), 89.9);
  for (int i = 0; i < 20000; ++i) {
    const Intrinsics& k = (i % 2) ? kSim16 : wide;
    const Eigen::Vector2d pixel(rnd.uniform(-0.5, k.width - 0.5),
                                rnd.uniform(-0.5, k.height - 0.5));
    const PhiPoint p = to_phi_space(k, pixel);
    ASSERT_LT(std::abs(p.omega), kPi / 2);
    const Eigen::Vector2d back = from_phi_space(k, p);
    ASSERT_NEAR(back.x(), pixel.x(), 1e-9 * k.width);
    ASSERT_NEAR(back.y(), pixel.y(), 1e-9 * k.height);
    // And the other way: omega in the open interval maps to a column and back.
    const double omega = rnd.uniform(-1.5707, 1.5707);
    ASSERT_NEAR(column_angle(k, column_of_angle(k, omega)), omega, 1e-12);
  }
}

TEST(Slices, SizeIsSquarePixelCircumference) {
  const SliceSize size = slice_size(kSim16);
  EXPECT_EQ(size.width, 3834);  // round(2 pi 610.194)
  EXPECT_EQ(size.height, 1024);
  EXPECT_EQ(slice_size(Intrinsics{10, 20, 1, 1.0 / kTwoPi * 100.4, 4.5, 9.5}).width, 100);
}

TEST(Slices, ColumnsMapToAzimuthAndBackAcrossTheSeam) {
  const int n = slice_size(kSim16).width;
  EXPECT_NEAR(slice_column_azimuth(0, n), kPi / n, 1e-15);
  EXPECT_NEAR(slice_column_azimuth(n - 1, n), kTwoPi - kPi / n, 1e-13);
  for (int c = 0; c < n; ++c) {
    const double theta = slice_column_azimuth(c, n);
    ASSERT_GE(theta, 0);
    ASSERT_LT(theta, kTwoPi);
    ASSERT_NEAR(slice_column_of_azimuth(theta, n), c, 1e-9);
  }
  // The ring angle that supplies a column wraps into [0, 2 pi).
  const double omega = deg_to_rad(9);
  const double alpha0 = slice_ring_angle(0, n, omega);
  EXPECT_GE(alpha0, 0);
  EXPECT_NEAR(alpha0, kTwoPi + kPi / n - omega, 1e-12);
  EXPECT_NEAR(slice_ring_angle(n - 1, n, -omega), omega - kPi / n, 1e-12);
}

TEST(Slices, PointsAtInfinitySitAtTheirAzimuthAndElevationInEverySlice) {
  test::Random rnd(23);
  const int n = slice_size(kSim16).width;
  for (int i = 0; i < 3000; ++i) {
    const double theta = rnd.uniform(0, kTwoPi);
    const double elevation = rnd.uniform(-0.6, 0.6);  // positive is below the horizon (Y down)
    const Eigen::Vector3d direction(std::cos(theta) * std::cos(elevation), std::sin(elevation),
                                    -std::sin(theta) * std::cos(elevation));
    const Eigen::Vector3d far_point = 1e9 * direction;
    const double omega = rnd.uniform(-0.6, 0.6);
    const double column = slice_column_of_azimuth(theta, n);
    const double alpha = slice_ring_angle(column, n, omega);
    const auto pixel =
        project_world_point(kSim16, {}, ideal_cam_from_world(alpha, kRadius), far_point);
    ASSERT_TRUE(pixel.has_value());
    // Seen through the slice's column u(omega)...
    ASSERT_NEAR(pixel->x(), column_of_angle(kSim16, omega), 1e-5);
    // ...on the slice row of its elevation, whatever omega: s = fy tan(elevation).
    const double row = slice_row_of_source_row(kSim16, pixel->y(), omega);
    ASSERT_NEAR(row, kSim16.cy + kSim16.fy * std::tan(elevation), 1e-5);
    ASSERT_NEAR(slice_source_row(kSim16, row, omega), pixel->y(), 1e-9);
  }
}

TEST(Eyes, EyeAngleGivesTheViewingCircleOfTheIpd) {
  const auto w = eye_angle(0.064, kRadius);
  ASSERT_TRUE(w.has_value());
  EXPECT_NEAR(2 * kRadius * std::sin(*w), 0.064, 1e-15);
  EXPECT_NEAR(rad_to_deg(*w), 9.20690, 1e-5);  // asin(0.16)
  const EyeColumns eyes = eye_columns(kSim16, *w);
  EXPECT_GT(eyes.left, kSim16.cx);
  EXPECT_NEAR(eyes.left - kSim16.cx, kSim16.cx - eyes.right, 1e-9);

  EXPECT_FALSE(eye_angle(0.0, kRadius).has_value());
  EXPECT_FALSE(eye_angle(-0.064, kRadius).has_value());
  EXPECT_FALSE(eye_angle(0.064, 0.0).has_value());
  EXPECT_FALSE(eye_angle(0.4, kRadius).has_value());  // ipd = ring diameter: omega would be 90 deg
  const auto too_wide = eye_angle(0.5, kRadius);
  ASSERT_FALSE(too_wide.has_value());
  EXPECT_NE(too_wide.error().reason.find("400 mm"), std::string::npos) << too_wide.error().reason;
  EXPECT_FALSE(eye_angle(std::nan(""), kRadius).has_value());
}

TEST(Eyes, LeftColumnRaysPassTheCentreOnTheViewersLeft) {
  test::Random rnd(29);
  for (int i = 0; i < 5000; ++i) {
    const double alpha = rnd.uniform(0, kTwoPi);
    const double u = rnd.uniform(-0.5, 1023.5);
    const auto ray = back_project(kSim16, {}, ideal_cam_from_world(alpha, kRadius), {u, kSim16.cy});
    ASSERT_TRUE(ray.has_value());
    // The closest point of the ray's line to the centre O, and on which side of O it lies.
    const Eigen::Vector3d closest = ray->origin - ray->origin.dot(ray->direction) * ray->direction;
    const double signed_distance = closest.dot(left_of(azimuth(ray->direction)));
    ASSERT_NEAR(signed_distance, kRadius * std::sin(column_angle(kSim16, u)), 1e-13);
    if (u > kSim16.cx) {
      ASSERT_GT(signed_distance, 0) << "a left-eye column must pass O on the left";
    }
  }
}

TEST(ScaledIntrinsics, FollowTheRenderScaleOfTheInterfacesSpec) {
  const Intrinsics k{1024, 1024, 610.18, 610.18, 511.5, 511.5};
  const Intrinsics q = scaled_intrinsics(k, 0.25);
  EXPECT_EQ(q.width, 256);
  EXPECT_EQ(q.height, 256);
  EXPECT_DOUBLE_EQ(q.fx, 610.18 * 0.25);
  EXPECT_DOUBLE_EQ(q.cx, 127.5);  // (511.5 + 0.5) * 0.25 - 0.5: pixel centres stay centred
  EXPECT_EQ(scaled_intrinsics(k, 1.0), k);
  EXPECT_EQ(scaled_intrinsics(k, 1e-6).width, 1);
}

TEST(DistortionMonotonic, AgreesWithTheSlopeOfTheDistortedRadius) {
  // Brute force: the distorted radius along a ray must grow with the undistorted one.
  for (const Distortion& d : {Distortion{-0.3, 0, 0, 0, 0}, Distortion{-0.2, 0.05, 0, 0, -0.01},
                              Distortion{0.1, 0, 0, 0, 0}}) {
    for (double r = 0.05; r < 3; r += 0.05) {
      const Eigen::Vector2d xy(r * 0.6, r * 0.8);
      // The signed radial position of the distorted point (negative: mirrored through the centre).
      const Eigen::Vector2d along = xy / r;
      const auto radial = [&](double rr) { return distort_normalized(d, along * rr).dot(along); };
      const double h = 1e-6;
      const double slope = (radial(r + h) - radial(r)) / h;
      const double factor = radial(r) / r;
      if (std::abs(slope) < 1e-4) continue;  // at the fold itself
      EXPECT_EQ(distortion_is_monotonic_at(d, xy), slope > 0 && factor > 0) << d.k1 << " r " << r;
    }
  }
}

}  // namespace
}  // namespace omnicap
