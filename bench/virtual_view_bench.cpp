// bench_virtual_view: Ichimura's virtual view of the rig's ring (pipeline/virtual_view.h), the
// call a live preview makes per set: time per rendered view against its error from the view
// ray-traced by the sim, with and without the aspect-ratio correction, for views moved forward
// and back inside the ring. sim16 (16 x 1024x1024) films the indoor scene once (--cache keeps the
// frames, shared with bench_omnistereo); the frames are rectified once, as a live pipeline does
// per set before the renderers. Rerun: build/bench/bench_virtual_view --cache
// /tmp/omnistereo-frames

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <type_traits>
#include <vector>

#include <fmt/format.h>
#include <CLI/CLI.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "omnicap/config/rig.h"
#include "omnicap/config/scene.h"
#include "omnicap/config/sim_setup.h"
#include "omnicap/core/ring_camera.h"
#include "omnicap/drivers/sim/render.h"
#include "omnicap/pipeline/rectify.h"
#include "omnicap/pipeline/virtual_view.h"
#include "support/image_quality.h"

namespace {

using namespace omnicap;
using Clock = std::chrono::steady_clock;

template <typename T>
T must(Result<T> r, const std::string& what) {
  if (!r) {
    std::fprintf(stderr, "bench_virtual_view: %s: %s\n", what.c_str(), r.error().message().c_str());
    std::exit(1);
  }
  if constexpr (!std::is_void_v<T>) return std::move(*r);
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Time against error of Ichimura's virtual view of the sim16 ring (issue 11)"};
  std::string cache_dir;
  int width = 640;
  int height = 480;
  double hfov_deg = 70;
  double azimuth_deg = 30;
  double proxy_m = 2.5;
  std::vector<double> offsets{0, 0.1, -0.1};
  int repeat = 20;
  app.add_option("--cache", cache_dir, "Directory keeping the 16 filmed frames between runs");
  app.add_option("--width", width)->capture_default_str();
  app.add_option("--height", height)->capture_default_str();
  app.add_option("--hfov-deg", hfov_deg, "The view's horizontal field of view")
      ->capture_default_str();
  app.add_option("--azimuth-deg", azimuth_deg, "Where the view looks")->capture_default_str();
  app.add_option("--proxy-m", proxy_m, "Distance of the focal surface and proxy plane")
      ->capture_default_str();
  app.add_option("--offsets", offsets, "View positions along its axis from the ring centre, m")
      ->delimiter(',');
  app.add_option("--repeat", repeat, "Timed renders per configuration (median)")
      ->capture_default_str();
  CLI11_PARSE(app, argc, argv);

  const config::Rig rig = must(config::default_rig(), "sim16");
  const config::Scene indoor = must(config::default_scene(), "indoor scene");
  const drivers::sim::SceneSnapshot scene(indoor, 0);
  const auto film_start = Clock::now();
  if (!cache_dir.empty()) std::filesystem::create_directories(cache_dir);
  std::vector<cv::Mat> frames;
  for (std::size_t i = 0; i < rig.cameras.size(); ++i) {
    const std::string cached =
        fmt::format("{}/{}_{}.png", cache_dir, indoor.name, rig.cameras[i].id);
    cv::Mat frame;
    if (!cache_dir.empty() && std::filesystem::exists(cached)) frame = cv::imread(cached);
    if (frame.empty()) {
      frame = drivers::sim::to_bgr8(must(drivers::sim::render_rig_camera(scene, rig, i), "film"));
      if (!cache_dir.empty()) cv::imwrite(cached, frame);
    }
    auto map = must(pipeline::make_rectify_map(rig, i, 1), "rectify map");
    cv::Mat rectified;
    cv::Mat scratch;
    must(pipeline::rectify(map, frame, rectified, scratch), "rectify");
    frames.push_back(rectified);
  }
  const double film_s = std::chrono::duration<double>(Clock::now() - film_start).count();
  const auto db = must(pipeline::ring_database(rig), "ring database");
  const double f = 0.5 * width / std::tan(deg_to_rad(hfov_deg / 2));
  std::printf(
      "bench_virtual_view: sim16 (%zu cameras, %dx%d, r = %.2f m), indoor scene, filmed "
      "and rectified in %.1f s; view %dx%d, %.0f deg wide, towards azimuth %.0f deg, "
      "focal surface and proxy %.2f m ahead; one thread, %d timed renders (median)\n\n",
      rig.cameras.size(), rig.ideal.width, rig.ideal.height, rig.radius_m, film_s, width, height,
      hfov_deg, azimuth_deg, proxy_m, repeat);
  std::printf("%9s %8s %9s %11s %9s %9s %8s %8s\n", "offset_m", "scaling", "plan_ms", "render_ms",
              "views/s", "PSNR_dB", "SSIM", "black_%");
  const double phi = deg_to_rad(azimuth_deg) + kPi / 2;  // core's ring_pose convention
  for (const double offset : offsets) {
    config::VirtualViewSpec view;
    view.camera = {{offset * std::sin(phi), offset * std::cos(phi), phi}, f};
    view.width = width;
    view.height = height;
    view.focal_surface.depth_m = proxy_m;
    view.focal_surface.polyline =
        must(facing_plane(view.camera.pose, proxy_m, 4 * proxy_m), "plane");
    view.proxy = view.focal_surface;
    drivers::sim::RenderOptions ro;
    ro.supersample = 2;
    const cv::Mat truth = drivers::sim::to_bgr8(must(
        drivers::sim::render_camera(scene,
                                    {width, height, f, f, 0.5 * (width - 1), 0.5 * (height - 1)},
                                    {}, cam_from_world(view.camera.pose), ro),
        "truth view"));
    const cv::Mat all(truth.size(), CV_8U, cv::Scalar(255));
    for (const bool scaling : {true, false}) {
      pipeline::VirtualViewSettings settings;
      settings.scaling = scaling;
      const auto plan_start = Clock::now();
      const auto renderer = must(pipeline::VirtualViewRenderer::create(db, view, settings), "plan");
      const double plan_ms =
          std::chrono::duration<double, std::milli>(Clock::now() - plan_start).count();
      cv::Mat out;
      std::vector<double> times;
      pipeline::VirtualViewStats stats;
      for (int r = 0; r <= repeat; ++r) {
        const auto t0 = Clock::now();
        stats = must(renderer.render(frames, out), "render");
        if (r > 0)
          times.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
      }
      const double ms = median(times);
      std::printf(
          "%9.2f %8s %9.2f %11.2f %9.1f %9.2f %8.4f %8.2f\n", offset, scaling ? "yes" : "no",
          plan_ms, ms, 1e3 / ms, test::psnr(out, truth, all).value_or(99),
          test::ssim(out, truth, all).value_or(0),
          100.0 * static_cast<double>(stats.black_pixels) / static_cast<double>(out.total()));
    }
  }
  return 0;
}
