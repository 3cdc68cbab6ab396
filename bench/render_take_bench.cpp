// Rendering a take end to end against the renderer alone (issue 25): for each QUALITY:SCALE,
//  - own: the take's sets read into memory first, then each rendered by one OmnistereoRenderer
//    after a warm-up render, nothing else running: the renderer's own time per set (mean and
//    median) for exactly these sets;
//  - end to end: render::render_take of the same sets into an H.264 MP4 (equirect, --crop, the
//    x264 preset given), the take decoded, rendered, projected and encoded as the pipeline
//    overlaps them: frames per second of the pipeline (set-up excluded), each stage's busy time
//    per set, and the ratio to the renderer's own rate (issue 25's target: at least 0.9; and
//    preview at 0.25 at least 15 sets/s). The take is read once before (the renderer's sets),
//    so the end-to-end runs read it from the page cache.
// Not a Google Benchmark: a take is needed (scripts/bench-render-take records one of sim16).
//
// Rerun: scripts/bench-render-take [SETS] [DIR] [BUILD_DIR], or
//   build/bench/bench_render_take --take TAKE [--configs preview:0.25,balanced:0.5,balanced:1]
//     [--preset medium] [--crf 18] [--threads N] [--out DIR]

#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <fmt/core.h>
#include <CLI/CLI.hpp>

#include "omnicap/pipeline/flow.h"
#include "omnicap/pipeline/mat_pool.h"
#include "omnicap/pipeline/omnistereo_renderer.h"
#include "omnicap/render/take_render.h"
#include "omnicap/render/take_sets.h"
#include "omnicap/render/video.h"

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using namespace omnicap;

double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// The process's CPU time (all threads), ms: what the renderer alone leaves of the cores.
double cpu_ms() {
  timespec t{};
  ::clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) * 1e3 + static_cast<double>(t.tv_nsec) / 1e6;
}

std::string cpu_model() {
  std::ifstream in("/proc/cpuinfo");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("model name", 0) == 0) return line.substr(line.find(':') + 2);
  }
  return "?";
}

}  // namespace

int main(int argc, char** argv) {
  pipeline::install_mat_pool();
  render::log_ffmpeg_errors_only();
  CLI::App app{"Rendering a take end to end against the renderer alone"};
  std::string take_dir, configs = "preview:0.25,balanced:0.5,balanced:1", preset = "medium";
  std::string out_dir = "/tmp";
  int crf = 18;
  unsigned threads = 0;
  app.add_option("--take", take_dir, "A recorded take")->required();
  app.add_option("--configs", configs, "QUALITY:SCALE,...")->capture_default_str();
  app.add_option("--preset", preset, "x264 preset")->capture_default_str();
  app.add_option("--crf", crf, "x264 rate factor")->capture_default_str();
  app.add_option("--threads", threads, "The renderer's worker threads (0: one per core)")
      ->capture_default_str();
  app.add_option("--out", out_dir, "Where the videos go (removed after)")->capture_default_str();
  CLI11_PARSE(app, argc, argv);

  auto take = render::open_take_source(record::TakeLocation(take_dir), std::nullopt, "");
  if (!take) {
    fmt::print(stderr, "bench_render_take: {}\n", take.error().message());
    return 2;
  }
  std::vector<render::TakeSet> sets;
  const auto read_start = Clock::now();
  (void)render::read_sets(*take, 0, take->sets(), [&](render::TakeSet&& s) {
    if (s.complete()) sets.push_back(std::move(s));
    return true;
  });
  const double read_alone_ms =
      ms_since(read_start) / static_cast<double>(std::max<std::size_t>(1, sets.size()));
  fmt::print(
      "bench_render_take: {} cores, {}; take {}: {} sets of {} cameras ({}x{}), {} complete; "
      "the take's first read alone (from the disk, which the recorder writes O_DIRECT; CRCs, "
      "copies): {:.1f} ms a set\n",
      std::thread::hardware_concurrency(), cpu_model(), take_dir, take->sets(),
      take->rig.cameras.size(), take->rig.cameras[0].intrinsics.width,
      take->rig.cameras[0].intrinsics.height, sets.size(), read_alone_ms);
  fmt::print("{:<14} {:>5} {:>9} {:>9} {:>8} {:>9} {:>9} {:>6} {:>8} {:>9} {:>8} {:>8} {:>10}\n",
             "config", "sets", "own_mean", "own_med", "own_cpu", "own_set/s", "e2e_set/s", "ratio",
             "read_ms", "render_ms", "proj_ms", "enc_ms", "frame");
  std::stringstream list(configs);
  std::string cfg;
  while (std::getline(list, cfg, ',')) {
    const auto colon = cfg.find(':');
    const std::string quality = cfg.substr(0, colon);
    const double scale = std::stod(cfg.substr(colon + 1));
    pipeline::RenderSettings settings;
    settings.quality = *pipeline::parse_flow_preset(quality);
    settings.scale = scale;
    settings.threads = threads;
    auto renderer = pipeline::OmnistereoRenderer::create(take->rig, settings);
    if (!renderer) {
      fmt::print(stderr, "{}: {}\n", cfg, renderer.error().message());
      return 1;
    }
    pipeline::RenderResult result;
    (void)(*renderer)->render(sets.front().frames, result);  // warm-up
    std::vector<double> ms;
    const double cpu_start = cpu_ms();
    for (const auto& s : sets) {
      const auto t0 = Clock::now();
      (void)(*renderer)->render(s.frames, result);
      ms.push_back(ms_since(t0));
    }
    const double own_cpu = (cpu_ms() - cpu_start) / static_cast<double>(sets.size());
    renderer->reset();  // its memory back before the end-to-end run makes its own
    double mean = 0;
    for (const double m : ms) mean += m / static_cast<double>(ms.size());
    std::sort(ms.begin(), ms.end());
    const double median = ms[ms.size() / 2];

    const fs::path out =
        fs::path(out_dir) / fmt::format("bench-render-take-{}-{}", ::getpid(), cfg);
    render::TakeRenderOptions o;
    o.settings = settings;
    o.range = {0, take->sets()};
    o.crop = true;
    o.out_dir = out;
    o.video = render::VideoOutput{out / "take.mp4", render::VideoCodec::h264, crf, preset};
    o.fingerprint = cfg;
    // Every set on its own, as the renderer alone above: what the pipeline costs, not what the
    // temporal reuse saves (bench_reuse).
    o.reuse_sets = 1;
    const std::atomic<bool> stop{false};
    auto report = render::render_take(*take, o, {}, stop);
    std::error_code ec;
    fs::remove_all(out, ec);
    if (!report) {
      fmt::print(stderr, "{}: {}\n", cfg, report.error().message());
      return 1;
    }
    const double n = static_cast<double>(report->frames);
    fmt::print(
        "{:<14} {:>5} {:>9.0f} {:>9.0f} {:>8.0f} {:>9.2f} {:>9.2f} {:>6.2f} {:>8.0f} {:>9.0f} "
        "{:>8.0f} "
        "{:>8.0f} {:>10}\n",
        cfg, report->frames, mean, median, own_cpu, 1000 / mean, report->sets_per_s(),
        report->sets_per_s() / (1000 / mean), report->read_ms / n, report->render_ms / n,
        report->project_ms / n, report->encode_ms / n,
        fmt::format("{}x{}", report->frame_width, report->frame_height));
  }
  fmt::print(
      "own: the renderer alone on the take's sets held in memory (warm; ms per set; own_cpu: "
      "CPU ms per set, all threads); e2e: "
      "render_take into H.264 (preset {}, crf {}), frames/s of the pipeline; read, render, "
      "project, encode: busy ms per set within it (read and encode beside render). The "
      "renderer's threads: {}.\n",
      preset, crf, threads == 0 ? "one per core" : std::to_string(threads));
  return 0;
}
