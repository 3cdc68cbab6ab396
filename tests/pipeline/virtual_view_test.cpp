// Virtual views from a ray database (Ichimura), against views ray-traced by the sim renderer:
// a sine-shaped dolly path with the virtual camera behind it (the paper's experiment), the rig's
// ring seen from its centre, and the hard cases: a view partly outside the database, phi = 90
// degrees, a path that doubles back, and a focal surface behind the database cameras.

#include "omnicap/pipeline/virtual_view.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "omnicap/core/ring_camera.h"
#include "omnicap/drivers/sim/render.h"
#include "omnicap/pipeline/rectify.h"
#include "support/image_quality.h"
#include "support/small_rig.h"

namespace omnicap::pipeline {
namespace {

using test::psnr;

const config::Color kRed(0.9, 0.1, 0.1);

config::SceneObject textured_box(const Eigen::Vector3d& centre, const Eigen::Vector3d& size,
                                 std::uint64_t seed) {
  config::SceneObject box;
  box.shape = config::ShapeKind::box;
  box.position = centre;
  box.size = size;
  box.texture.kind = config::TextureKind::noise;
  box.texture.colors = {config::Color(0.15, 0.3, 0.45), config::Color(0.65, 0.75, 0.85)};
  box.texture.max_frequency_per_m = 3;
  box.texture.seed = seed;
  return box;
}

config::SceneObject red_ball(const Eigen::Vector3d& centre, double radius) {
  config::SceneObject ball;
  ball.shape = config::ShapeKind::sphere;
  ball.position = centre;
  ball.radius = radius;
  ball.texture.kind = config::TextureKind::solid;
  ball.texture.colors = {kRed, kRed};
  return ball;
}

Intrinsics pinhole(int width, int height, double f) {
  return {width, height, f, f, 0.5 * (width - 1), 0.5 * (height - 1)};
}

cv::Mat render_view(const drivers::sim::SceneSnapshot& scene, const PlanarPinhole& camera,
                    int width, int height) {
  drivers::sim::RenderOptions options;
  options.supersample = 2;
  auto image = drivers::sim::render_camera(scene, pinhole(width, height, camera.f), {},
                                           cam_from_world(camera.pose), options);
  EXPECT_TRUE(image) << image.error().message();
  return drivers::sim::to_bgr8(*image);
}

/// The database: every camera's frame, ray-traced.
std::vector<cv::Mat> film(const drivers::sim::SceneSnapshot& scene,
                          const std::vector<PlanarPinhole>& path, cv::Size size) {
  std::vector<cv::Mat> frames;
  for (const PlanarPinhole& c : path)
    frames.push_back(render_view(scene, c, size.width, size.height));
  return frames;
}

config::VirtualViewSpec view_at(const PlanarPinhole& camera, int width, int height,
                                std::vector<PlanePoint> surface) {
  config::VirtualViewSpec v;
  v.camera = camera;
  v.width = width;
  v.height = height;
  v.focal_surface.polyline = surface;
  v.proxy.polyline = std::move(surface);
  return v;
}

/// The red ball's bounding box (BGR 8-bit: red high, green and blue low): width / height.
double ball_aspect(const cv::Mat& image) {
  cv::Mat mask;
  cv::inRange(image, cv::Scalar(0, 0, 150), cv::Scalar(90, 90, 255), mask);
  const cv::Rect box = cv::boundingRect(mask);
  return box.height > 0 ? static_cast<double>(box.width) / box.height : 0;
}

double psnr_all(const cv::Mat& a, const cv::Mat& b) {
  return psnr(a, b, cv::Mat(a.size(), CV_8U, cv::Scalar(255))).value_or(99);
}

// The paper's experiment: cameras along a sine-shaped dolly path, all looking ahead (+Z), and
// the virtual camera 1 m behind the path. With the focal surface and the proxy at the depth of
// the scene, the scaled view matches the ray-traced one; without Step 7 the rows of everything
// come out magnified by the database cameras' being nearer (about 6/5 here).
TEST(VirtualView, ASineDollyPathRendersTheViewBehindItAndScalingKeepsTheAspectRatio) {
  config::Scene scene;
  scene.name = "dolly";
  scene.objects.push_back(textured_box({0, 0, 5.6}, {16, 10, 0.2}, 3));  // front face at 5.5
  scene.objects.push_back(red_ball({0.5, 0.3, 5.0}, 0.45));
  const drivers::sim::SceneSnapshot snapshot(scene, 0);

  std::vector<PlanarPinhole> path;
  constexpr int kCameras = 33;
  for (int j = 0; j < kCameras; ++j) {
    const double x = -1.2 + 2.4 * j / (kCameras - 1);
    path.push_back({{x, 0.15 * std::sin(2 * kPi * x / 1.2), 0}, 170});
  }
  // Taller than the view: the database cameras, nearer the scene, need more rows to cover it.
  const cv::Size frame_size(200, 200);
  const std::vector<cv::Mat> frames = film(snapshot, path, frame_size);
  RayDatabase db;
  db.cameras = path;
  db.frame_size = frame_size;
  db.principal = cv::Point2d(0.5 * (frame_size.width - 1), 0.5 * (frame_size.height - 1));

  const PlanarPinhole view_camera{{0, -1, 0}, 170};
  const auto plane = facing_plane(view_camera.pose, 6, 20);  // the ball's depth, z = 5
  ASSERT_TRUE(plane);
  const config::VirtualViewSpec view = view_at(view_camera, 200, 150, *plane);
  const cv::Mat truth = render_view(snapshot, view_camera, 200, 150);

  cv::Mat scaled;
  cv::Mat unscaled;
  for (const bool scaling : {true, false}) {
    VirtualViewSettings settings;
    settings.scaling = scaling;
    auto renderer = VirtualViewRenderer::create(db, view, settings);
    ASSERT_TRUE(renderer) << renderer.error().message();
    EXPECT_TRUE(renderer->missing_columns().empty()) << renderer->missing_columns()[0].reason;
    auto stats = renderer->render(frames, scaling ? scaled : unscaled);
    ASSERT_TRUE(stats) << stats.error().message();
    EXPECT_EQ(stats->black_pixels, 0U);
  }
  const double scaled_db = psnr_all(scaled, truth);
  const double unscaled_db = psnr_all(unscaled, truth);
  const double truth_aspect = ball_aspect(truth);
  const double scaled_aspect = ball_aspect(scaled);
  const double unscaled_aspect = ball_aspect(unscaled);
  std::printf(
      "[ figures  ] sine dolly: PSNR %.2f dB scaled, %.2f dB unscaled; ball aspect "
      "%.3f truth, %.3f scaled, %.3f unscaled\n",
      scaled_db, unscaled_db, truth_aspect, scaled_aspect, unscaled_aspect);
  RecordProperty("psnr_scaled_db", std::to_string(scaled_db));
  RecordProperty("psnr_unscaled_db", std::to_string(unscaled_db));
  EXPECT_GT(scaled_db, 28);
  EXPECT_GT(scaled_db, unscaled_db + 6);
  EXPECT_NEAR(scaled_aspect, truth_aspect, 0.05);
  EXPECT_LT(unscaled_aspect, truth_aspect - 0.1);  // stretched tall
}

/// A circle of `radius` around the origin as a closed polyline.
std::vector<PlanePoint> circle(double radius, int vertices) {
  std::vector<PlanePoint> out;
  for (int i = 0; i <= vertices; ++i) {
    const double a = 2 * kPi * i / vertices;
    out.emplace_back(radius * std::cos(a), radius * std::sin(a));
  }
  return out;
}

/// A sine dolly like the experiment's, smaller: `cameras` along x in [-1.2, 1.2] looking along
/// phi, with their frames.
struct Dolly {
  std::vector<PlanarPinhole> path;
  RayDatabase db;
  std::vector<cv::Mat> frames;
};

Dolly film_dolly(const drivers::sim::SceneSnapshot& scene, std::vector<PlanarPinhole> path,
                 cv::Size size) {
  Dolly d;
  d.path = std::move(path);
  d.db.cameras = d.path;
  d.db.frame_size = size;
  d.db.principal = cv::Point2d(0.5 * (size.width - 1), 0.5 * (size.height - 1));
  d.frames = film(scene, d.path, size);
  return d;
}

config::Scene wall_and_ball(const Eigen::Vector3d& wall_centre, const Eigen::Vector3d& wall_size,
                            const Eigen::Vector3d& ball) {
  config::Scene scene;
  scene.name = "wall";
  scene.objects.push_back(textured_box(wall_centre, wall_size, 5));
  scene.objects.push_back(red_ball(ball, 0.4));
  return scene;
}

// The rig's own ring as the database (frames rectified onto the ideal ring cameras): a
// perspective view from the ring's centre, looking out between cameras and across the join of the
// last camera and the first, against the view ray-traced from the centre. The focal surface and
// proxy are the room's round wall.
TEST(VirtualView, TheRingSeenFromInsideMatchesTheRayTracedViewAsTheViewMovesForwardAndBack) {
  config::Scene scene;
  scene.name = "round room";
  config::SceneObject wall;
  wall.shape = config::ShapeKind::cylinder;
  wall.radius = 3;
  wall.height = 6;
  wall.texture = textured_box({0, 0, 0}, {1, 1, 1}, 9).texture;
  scene.objects.push_back(wall);
  const drivers::sim::SceneSnapshot snapshot(scene, 0);

  const config::Rig rig = test::small_rig(24, 160, 80, 0.2);
  std::vector<cv::Mat> frames;
  for (std::size_t i = 0; i < rig.cameras.size(); ++i) {
    drivers::sim::RenderOptions options;
    options.supersample = 2;
    auto image = drivers::sim::render_rig_camera(snapshot, rig, i, options);
    ASSERT_TRUE(image) << image.error().message();
    auto map = make_rectify_map(rig, i, 1);
    ASSERT_TRUE(map) << map.error().message();
    cv::Mat rectified;
    cv::Mat scratch;
    ASSERT_TRUE(rectify(*map, drivers::sim::to_bgr8(*image), rectified, scratch));
    frames.push_back(rectified);
  }
  auto db = ring_database(rig);
  ASSERT_TRUE(db) << db.error().message();

  // Towards azimuth 350 degrees: the view's 60 degrees span cameras 22, 23, 0 and 1. As in the
  // paper's experiments the view also moves forward and back (here 12 cm either way along its
  // axis, inside the 20 cm ring).
  const double phi = deg_to_rad(350) + kPi / 2;
  const double f = 0.5 * 120 / std::tan(deg_to_rad(30));
  for (const double offset : {0.0, 0.12, -0.12}) {
    const PlanarPinhole camera{{offset * std::sin(phi), offset * std::cos(phi), phi}, f};
    const config::VirtualViewSpec view = view_at(camera, 120, 90, circle(3, 360));
    const cv::Mat truth = render_view(snapshot, camera, 120, 90);
    double scaled_db = 0;
    double unscaled_db = 0;
    for (const bool scaling : {true, false}) {
      VirtualViewSettings settings;
      settings.scaling = scaling;
      auto renderer = VirtualViewRenderer::create(*db, view, settings);
      ASSERT_TRUE(renderer) << renderer.error().message();
      EXPECT_EQ(renderer->planned_columns(), 120);
      cv::Mat out;
      auto stats = renderer->render(frames, out);
      ASSERT_TRUE(stats) << stats.error().message();
      EXPECT_EQ(stats->black_pixels, 0U);
      (scaling ? scaled_db : unscaled_db) = psnr_all(out, truth);
    }
    std::printf(
        "[ figures  ] ring of 24, view %+.2f m along its axis: PSNR %.2f dB scaled, "
        "%.2f dB unscaled\n",
        offset, scaled_db, unscaled_db);
    EXPECT_GT(scaled_db, 30) << offset;
    EXPECT_GT(scaled_db, unscaled_db + 3) << offset;
  }
}

// A view turned so that its left columns look past the end of the path: those columns are
// listed with the reason and left black (nothing invented), the rest is rendered.
TEST(VirtualView, ColumnsOutsideTheDatabaseAreListedAndLeftBlack) {
  const drivers::sim::SceneSnapshot snapshot(wall_and_ball({0, 0, 5.6}, {30, 10, 0.2}, {0, 0, 5}),
                                             0);
  std::vector<PlanarPinhole> path;
  for (int j = 0; j < 13; ++j) path.push_back({{0.1 * j, 0, 0}, 100});  // x in [0, 1.2]
  const Dolly d = film_dolly(snapshot, path, cv::Size(100, 120));
  // The ray of column u crosses z = 0 at x = 0.2 + (u - 49.5) / 100: left of the path's first
  // camera (x = 0) for u < 29.5, so columns 0 .. 29 have no camera (about: the first cameras
  // also need the focal point inside their view).
  const PlanarPinhole camera{{0.2, -1, 0}, 100};
  const auto plane = facing_plane(camera.pose, 6, 20);
  ASSERT_TRUE(plane);
  auto renderer = VirtualViewRenderer::create(d.db, view_at(camera, 100, 80, *plane));
  ASSERT_TRUE(renderer) << renderer.error().message();
  const auto& missing = renderer->missing_columns();
  ASSERT_FALSE(missing.empty());
  int missing_count = 0;
  for (const MissingColumns& m : missing) {
    missing_count += m.last - m.first + 1;
    EXPECT_NE(m.reason.find("these columns"), std::string::npos) << m.reason;
    std::printf("[ figures  ] columns %d-%d missing: %s\n", m.first, m.last, m.reason.c_str());
  }
  EXPECT_EQ(missing.front().first, 0);
  EXPECT_EQ(missing.back().last, 29);
  EXPECT_EQ(missing_count, 100 - renderer->planned_columns());
  cv::Mat out;
  auto stats = renderer->render(d.frames, out);
  ASSERT_TRUE(stats);
  for (const MissingColumns& m : missing) {
    EXPECT_EQ(cv::countNonZero(out.colRange(m.first, m.last + 1).reshape(1)), 0);
  }
  EXPECT_EQ(stats->black_pixels, static_cast<std::size_t>(missing_count) * 80);
  // And what is rendered is right.
  const cv::Mat truth = render_view(snapshot, camera, 100, 80);
  const int planned_from = missing.front().last + 1;
  const int planned_to = missing.size() > 1 ? missing[1].first : 100;
  const cv::Rect inside(planned_from, 0, planned_to - planned_from, 80);
  const double inside_db = psnr_all(out(inside).clone(), truth(inside).clone());
  EXPECT_GT(inside_db, 30) << "columns " << planned_from << " .. " << planned_to - 1;
}

// Cameras looking along +X (phi = 90 degrees, where the printed Eq. 11 divides by zero) on a
// path along Z that doubles back (out at z in [-0.6, 0.6], back 0.1 m further from the scene):
// the view behind renders as the ray-traced one.
TEST(VirtualView, LooksAlongPlusXFromAPathThatDoublesBack) {
  const drivers::sim::SceneSnapshot snapshot(
      wall_and_ball({5.6, 0, 0}, {0.2, 10, 30}, {5, 0.2, 0.3}), 0);
  std::vector<PlanarPinhole> path;
  for (int j = 0; j <= 24; ++j) path.push_back({{0, -0.6 + 0.05 * j, deg_to_rad(90)}, 100});
  for (int j = 24; j >= 0; --j) path.push_back({{-0.1, -0.6 + 0.05 * j, deg_to_rad(90)}, 100});
  const Dolly d = film_dolly(snapshot, path, cv::Size(100, 130));
  const PlanarPinhole camera{{-1, 0, deg_to_rad(90)}, 100};
  const auto plane = facing_plane(camera.pose, 6, 20);
  ASSERT_TRUE(plane);
  auto renderer = VirtualViewRenderer::create(d.db, view_at(camera, 80, 80, *plane));
  ASSERT_TRUE(renderer) << renderer.error().message();
  EXPECT_EQ(renderer->planned_columns(), 80);
  cv::Mat out;
  ASSERT_TRUE(renderer->render(d.frames, out));
  const double db = psnr_all(out, render_view(snapshot, camera, 80, 80));
  std::printf("[ figures  ] phi = 90 deg, path doubling back: PSNR %.2f dB\n", db);
  EXPECT_GT(db, 30);
}

// A focal surface between the view and the path (behind every database camera): no camera
// recorded the rays through it in front of itself, so every column is refused with that reason.
TEST(VirtualView, AFocalSurfaceBehindTheCamerasIsRefusedColumnByColumn) {
  std::vector<PlanarPinhole> path;
  for (int j = 0; j < 9; ++j) path.push_back({{-0.4 + 0.1 * j, 0, 0}, 100});
  RayDatabase db;
  db.cameras = path;
  db.frame_size = cv::Size(100, 100);
  db.principal = cv::Point2d(49.5, 49.5);
  const PlanarPinhole camera{{0, -1, 0}, 100};
  const auto plane = facing_plane(camera.pose, 0.5, 20);  // z = -0.5, before the path at z = 0
  ASSERT_TRUE(plane);
  auto renderer = VirtualViewRenderer::create(db, view_at(camera, 40, 30, *plane));
  ASSERT_TRUE(renderer) << renderer.error().message();
  EXPECT_EQ(renderer->planned_columns(), 0);
  ASSERT_EQ(renderer->missing_columns().size(), 1U);
  EXPECT_EQ(renderer->missing_columns()[0].first, 0);
  EXPECT_EQ(renderer->missing_columns()[0].last, 39);
  EXPECT_NE(renderer->missing_columns()[0].reason.find("sees the focal point"), std::string::npos)
      << renderer->missing_columns()[0].reason;
  // Bad frames are refused, naming the frame.
  std::vector<cv::Mat> frames(9, cv::Mat(100, 100, CV_8UC3, cv::Scalar::all(0)));
  frames[4] = cv::Mat(100, 90, CV_8UC3);
  cv::Mat out;
  const auto refused = renderer->render(frames, out);
  ASSERT_FALSE(refused);
  EXPECT_EQ(refused.error().where, "frame 4");
}

// The centre column's ray runs along a segment of the path (the path steps 0.2 m forward at
// x = 0, exactly on the view's axis): the view plane holds that whole segment. The column is
// still planned from the cameras at its ends, and the view matches the ray-traced one.
TEST(VirtualView, ARayAlongAPathSegmentIsPlannedFromItsEnds) {
  const drivers::sim::SceneSnapshot snapshot(wall_and_ball({0, 0, 5.6}, {30, 10, 0.2}, {0.3, 0, 5}),
                                             0);
  std::vector<PlanarPinhole> path;
  for (int j = 0; j <= 6; ++j) path.push_back({{-0.6 + 0.1 * j, 0, 0}, 100});  // to (0, 0)
  path.push_back({{0, 0.1, 0}, 100});
  path.push_back({{0, 0.2, 0}, 100});  // the segment along x = 0
  for (int j = 1; j <= 6; ++j) path.push_back({{0.1 * j, 0.2, 0}, 100});
  const Dolly d = film_dolly(snapshot, path, cv::Size(100, 130));
  const PlanarPinhole camera{{0, -1, 0}, 100};
  const auto plane = facing_plane(camera.pose, 6, 20);
  ASSERT_TRUE(plane);
  auto renderer = VirtualViewRenderer::create(d.db, view_at(camera, 61, 60, *plane));
  ASSERT_TRUE(renderer) << renderer.error().message();
  EXPECT_EQ(renderer->planned_columns(), 61);  // column 30 is the axis, x = 0
  cv::Mat out;
  auto stats = renderer->render(d.frames, out);
  ASSERT_TRUE(stats);
  EXPECT_EQ(stats->black_pixels, 0U);
  const cv::Mat truth = render_view(snapshot, camera, 61, 60);
  const double all_db = psnr_all(out, truth);
  const double axis_db = psnr_all(out.colRange(29, 32).clone(), truth.colRange(29, 32).clone());
  std::printf("[ figures  ] ray along a path segment: PSNR %.2f dB, %.2f dB on the axis columns\n",
              all_db, axis_db);
  EXPECT_GT(all_db, 30);
  EXPECT_GT(axis_db, 30);
}

}  // namespace
}  // namespace omnicap::pipeline
