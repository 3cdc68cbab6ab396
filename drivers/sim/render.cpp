#include "omnicap/drivers/sim/render.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <functional>
#include <limits>
#include <thread>
#include <vector>

#include <fmt/format.h>

#include "omnicap/core/ring_camera.h"

namespace omnicap::drivers::sim {
namespace {

constexpr int kMaxSupersample = 16;

/// Runs row(r) for every r in [0, rows) on `threads` threads, rows handed out one at a time.
void parallel_rows(int rows, unsigned threads, const std::function<void(int)>& row) {
  std::atomic<int> next{0};
  const auto work = [&] {
    for (int r = next.fetch_add(1, std::memory_order_relaxed); r < rows;
         r = next.fetch_add(1, std::memory_order_relaxed)) {
      row(r);
    }
  };
  const unsigned n = std::min<unsigned>(threads, static_cast<unsigned>(std::max(rows, 1)));
  if (n <= 1) {
    work();
    return;
  }
  std::vector<std::thread> pool;
  pool.reserve(n - 1);
  for (unsigned i = 1; i < n; ++i) pool.emplace_back(work);
  work();
  for (std::thread& t : pool) t.join();
}

/// The region to render of a width x height image, or the error naming the option.
Result<cv::Rect> resolve(const RenderOptions& options, int width, int height) {
  if (options.supersample < 1 || options.supersample > kMaxSupersample) {
    return fail("supersample",
                fmt::format("must be in [1, {}], got {}", kMaxSupersample, options.supersample));
  }
  const cv::Rect full(0, 0, width, height);
  if (options.region.empty()) return full;
  if ((options.region & full) != options.region) {
    return fail("region", fmt::format("{}x{} at ({}, {}) is not inside the {}x{} image",
                                      options.region.width, options.region.height, options.region.x,
                                      options.region.y, width, height));
  }
  return options.region;
}

/// Renders the region: pixel (x, y) of the image averages sample(x + dx, y + dy) over the
/// supersampling grid.
template <typename Sample>
cv::Mat render(const cv::Rect& region, const RenderOptions& options, const Sample& sample) {
  cv::Mat image(region.height, region.width, CV_32FC3);
  const int s = options.supersample;
  std::vector<double> offsets;
  offsets.reserve(static_cast<std::size_t>(std::max(s, 0)));
  for (int i = 0; i < s; ++i) offsets.push_back((i + 0.5) / s - 0.5);
  const double weight = 1.0 / (s * s);
  parallel_rows(region.height, render_threads(options), [&](int r) {
    auto* out = image.ptr<cv::Vec3f>(r);
    const double y = region.y + r;
    for (int c = 0; c < region.width; ++c) {
      const double x = region.x + c;
      config::Color sum = config::Color::Zero();
      for (const double dy : offsets) {
        for (const double dx : offsets) sum += sample(x + dx, y + dy);
      }
      sum *= weight;
      out[c] = cv::Vec3f(static_cast<float>(sum.z()), static_cast<float>(sum.y()),
                         static_cast<float>(sum.x()));
    }
  });
  return image;
}

}  // namespace

std::optional<Ray> lens_ray(const Intrinsics& k, const Distortion& d,
                            const CamFromWorld& cam_from_world, const Eigen::Vector2d& pixel) {
  auto ray = back_project(k, d, cam_from_world, pixel);
  if (!ray) return std::nullopt;
  // The fisheye inverse stays on the centre's branch by construction (undistort_normalized).
  if (!d.is_identity() && !d.is_fisheye()) {
    // back_project's inverse can land on the far branch of the radial polynomial, where
    // 1 + k1 r^2 + k2 r^4 + k3 r^6 < 0 mirrors the point through the centre (and the Jacobian's
    // determinant is positive again): no lens images a ray there.
    const Eigen::Vector3d in_camera = cam_from_world.rotation * ray->direction;
    if (!(in_camera.z() > 0)) return std::nullopt;
    const double r2 = in_camera.head<2>().squaredNorm() / (in_camera.z() * in_camera.z());
    if (!(1 + r2 * (d.k1 + r2 * (d.k2 + r2 * d.k3)) > 0)) return std::nullopt;
  }
  return *ray;
}

unsigned render_threads(const RenderOptions& options) {
  if (options.threads > 0) return options.threads;
  return std::max(1u, std::thread::hardware_concurrency());
}

Result<cv::Mat> render_camera(const SceneSnapshot& scene, const Intrinsics& k, const Distortion& d,
                              const CamFromWorld& cam_from_world, const RenderOptions& options) {
  auto region = resolve(options, k.width, k.height);
  if (!region) return tl::unexpected(region.error());
  return render(*region, options, [&](double u, double v) -> config::Color {
    const auto ray = lens_ray(k, d, cam_from_world, Eigen::Vector2d(u, v));
    if (!ray) return config::Color::Zero();
    return scene.trace(*ray);
  });
}

Result<cv::Mat> render_rig_camera(const SceneSnapshot& scene, const config::Rig& rig,
                                  std::size_t camera, const RenderOptions& options) {
  if (camera >= rig.cameras.size()) {
    return fail("camera", fmt::format("no camera {} in a rig of {}", camera, rig.cameras.size()));
  }
  const config::CameraSpec& c = rig.cameras[camera];
  return render_camera(scene, c.intrinsics, c.distortion, rig.cam_from_world(camera), options);
}

Ray truth_slice_ray(const Intrinsics& ideal, double radius_m, double omega_rad, double column,
                    double row) {
  const int n = slice_size(ideal).width;
  const double alpha = slice_ring_angle(column, n, omega_rad);
  const Eigen::Vector2d pixel(column_of_angle(ideal, omega_rad),
                              slice_source_row(ideal, row, omega_rad));
  // No distortion: back_project cannot fail.
  return *back_project(ideal, Distortion{}, ideal_cam_from_world(alpha, radius_m), pixel);
}

Result<cv::Mat> render_truth_slice(const SceneSnapshot& scene, const Intrinsics& ideal,
                                   double radius_m, double omega_rad,
                                   const RenderOptions& options) {
  if (!(std::abs(omega_rad) < kPi / 2)) {
    return fail("omega",
                fmt::format("must be inside (-90, 90) degrees, got {:g}", rad_to_deg(omega_rad)));
  }
  if (!(radius_m > 0)) return fail("radius", fmt::format("must be positive, got {}", radius_m));
  const SliceSize size = slice_size(ideal);
  auto region = resolve(options, size.width, size.height);
  if (!region) return tl::unexpected(region.error());
  return render(*region, options, [&](double column, double row) {
    return scene.trace(truth_slice_ray(ideal, radius_m, omega_rad, column, row));
  });
}

Result<cv::Mat> render_truth_slice(const SceneSnapshot& scene, const config::Rig& rig,
                                   double omega_rad, const RenderOptions& options) {
  return render_truth_slice(scene, rig.ideal, rig.radius_m, omega_rad, options);
}

Result<TruthSliceGeometry> truth_slice_geometry(const SceneSnapshot& scene, const config::Rig& rig,
                                                const Intrinsics& ideal, double omega_rad,
                                                const RenderOptions& options) {
  if (!(std::abs(omega_rad) < kPi / 2)) {
    return fail("omega",
                fmt::format("must be inside (-90, 90) degrees, got {:g}", rad_to_deg(omega_rad)));
  }
  if (rig.cameras.size() < 2) return fail("rig", "needs at least 2 cameras");
  const SliceSize size = slice_size(ideal);
  TruthSliceGeometry g{
      cv::Mat(size.height, size.width, CV_32F, cv::Scalar(std::numeric_limits<float>::infinity())),
      cv::Mat(size.height, size.width, CV_8U, cv::Scalar(0))};
  const std::size_t n = rig.cameras.size();
  auto sees = [&](std::size_t i, const Eigen::Vector3d& x) {
    const Intrinsics& k = rig.cameras[i].intrinsics;
    const auto p = project_world_point(k, rig.cameras[i].distortion, rig.cam_from_world(i), x);
    return p && p->x() > -0.5 && p->y() > -0.5 && p->x() < k.width - 0.5 && p->y() < k.height - 0.5;
  };
  // The pair whose ring angles bracket each column's (cameras in ring order, angles increasing).
  std::vector<std::size_t> pair_of_column(static_cast<std::size_t>(size.width));
  for (int c = 0; c < size.width; ++c) {
    const double alpha = slice_ring_angle(c, size.width, omega_rad);
    std::size_t i = n - 1;
    for (std::size_t j = 0; j + 1 < n; ++j) {
      if (alpha >= deg_to_rad(rig.cameras[j].alpha_deg) &&
          alpha < deg_to_rad(rig.cameras[j + 1].alpha_deg)) {
        i = j;
      }
    }
    pair_of_column[static_cast<std::size_t>(c)] = i;
  }
  const unsigned threads = std::min<unsigned>(render_threads(options), size.height);
  std::atomic<int> next{0};
  auto work = [&] {
    for (int k = next++; k < size.height; k = next++) {
      for (int c = 0; c < size.width; ++c) {
        const Ray ray = truth_slice_ray(ideal, rig.radius_m, omega_rad, c, k);
        const auto hit = scene.intersect(ray);
        if (!hit) continue;
        const Eigen::Vector3d p = ray.origin + hit->distance * ray.direction;
        g.distance_m.at<float>(k, c) = static_cast<float>(std::hypot(p.x(), p.z()));
        const std::size_t i = pair_of_column[static_cast<std::size_t>(c)];
        if (sees(i, p) && sees((i + 1) % n, p)) g.seen.at<std::uint8_t>(k, c) = 255;
      }
    }
  };
  std::vector<std::thread> pool;
  for (unsigned t = 1; t < threads; ++t) pool.emplace_back(work);
  work();
  for (std::thread& t : pool) t.join();
  return g;
}

cv::Mat to_bgr8(const cv::Mat& radiance) {
  cv::Mat out;
  radiance.convertTo(out, CV_8UC3, 255.0);  // rounds and saturates
  return out;
}

}  // namespace omnicap::drivers::sim
