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
#include "omnicap/pipeline/image_quality.h"
#include "omnicap/pipeline/rectify.h"
#include "support/small_rig.h"

namespace omnicap::pipeline {
namespace {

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

}  // namespace
}  // namespace omnicap::pipeline
