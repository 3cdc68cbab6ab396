// omnicap preview: the live low-resolution stereo panorama of a rig in a window (issue 10),
// in-process: the rig's cameras run here through the frame ring, whose latest-only consumer
// feeds the renderer's preview preset (preview/live_preview.h), shown by preview/preview_window.h.
// With --screenshot FILE --after-seconds S it writes what the window shows and exits (CI, bug
// reports); --save-set DIR writes the set behind that screenshot as <id>.png (omnicap render's
// input), so the panorama can be checked against a render of the very same frames.

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "cli.h"
#include "frame_files.h"
#include "omnicap/core/ring_camera.h"
#include "omnicap/preview/live_preview.h"
#include "omnicap/preview/preview_window.h"
#include "sim_rig.h"

namespace omnicap::cli {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

struct PreviewArgs {
  SimRigArgs rig;
  std::string mode = "stacked";
  bool no_overlay = false;
  double zoom = 0;
  std::string window_size = "1280x720";
  double scale = 0.25;
  std::string quality = "preview";
  double ipd_mm = 64;
  unsigned threads = 0;
  std::string screenshot;
  double after_seconds = 3;
  std::string save_set;
  double seconds = 0;
  bool json = false;
};

/// What the window showed: its frame rate and each new panorama's latency from the set's
/// exposure (its mean rig time, on the host's steady clock) to the swap that put it on screen.
struct ShownStats {
  std::uint64_t draws = 0;
  std::vector<double> latency_ms;  // one per panorama shown
  double seconds = 0;
};

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1))];
}

std::pair<int, int> parse_window_size(const std::string& text) {
  int w = 0;
  int h = 0;
  char x = 0;
  if (std::sscanf(text.c_str(), "%d%c%d", &w, &x, &h) != 3 || x != 'x' || w < 320 || h < 240 ||
      w > 16384 || h > 16384) {
    throw BadInput(
        fmt::format("--window-size '{}': expected WIDTHxHEIGHT, at least 320x240", text));
  }
  return {w, h};
}

/// The HUD's figures from the ring's counters, with rates over the time since the last call.
class HudBuilder {
 public:
  HudBuilder(const SimRig& rig, const preview::LivePreview& live, double ipd_mm)
      : rig_(rig), live_(live), ipd_mm_(ipd_mm) {}

  const preview::Hud& update() {
    const auto now = Clock::now();
    // Rates over a second at least: a quarter second holds 2 or 3 frames at 10 fps.
    if (now - last_ < std::chrono::seconds(1) && !hud_.cameras.empty()) return hud_;
    const pipeline::RingStats st = rig_.session->ring().stats();
    const double dt = std::chrono::duration<double>(now - last_).count();
    const bool first = frames_.empty();
    frames_.resize(st.cameras.size());
    hud_ = {};
    hud_.source = "in-process: " + rig_.rig.label;
    const auto& configs = rig_.session->configs();
    for (std::size_t i = 0; i < st.cameras.size(); ++i) {
      const pipeline::CameraStats& c = st.cameras[i];
      preview::HudCamera h;
      h.id = c.id;
      h.fps = first || dt <= 0 ? 0 : static_cast<double>(c.frames - frames_[i]) / dt;
      h.drops = c.id_gaps + c.driver_lost + c.missing_in_sets + c.overflow + c.late;
      h.exposure_us = i < configs.size() ? configs[i].exposure_us : 0;
      h.connected = c.connected;
      frames_[i] = c.frames;
      if (!h.connected) hud_.warnings.push_back(h.id + " is not connected");
      if (h.drops > 0) hud_.warnings.push_back(fmt::format("{} dropped {} frames", h.id, h.drops));
      hud_.cameras.push_back(h);
    }
    hud_.skew_p99_ms = 1e-6 * static_cast<double>(st.skew_p99_ns);
    hud_.skew_tolerance_ms = 1e-6 * static_cast<double>(tolerance_ns());
    if (hud_.skew_tolerance_ms > 0 && hud_.skew_p99_ms > hud_.skew_tolerance_ms) {
      hud_.warnings.push_back(
          fmt::format("sync skew p99 {:.2f} ms exceeds the tolerance", hud_.skew_p99_ms));
    }
    for (const pipeline::ConsumerStats& c : st.consumers) {
      if (!c.lossless) hud_.sets_skipped = c.skipped + c.incomplete_skipped;
    }
    const preview::LivePreviewStats ps = live_.stats();
    hud_.latency_ms = ps.latency_ms_mean;
    hud_.render_ms = ps.render_ms_mean;
    if (ps.render_errors > 0) hud_.warnings.push_back("render failed: " + ps.last_error);
    if (ps.latency_ms_mean > 100) {
      hud_.warnings.push_back(fmt::format("latency {:.0f} ms (over 100)", ps.latency_ms_mean));
    }
    hud_.recording = "not recording (in-process preview)";
    hud_.ipd_mm = ipd_mm_;
    hud_.eye_angle_deg = rad_to_deg(live_.renderer().eye_angle_rad());
    hud_.min_visible_depth_m = live_.minimum_visible_depth_m();
    last_ = now;
    return hud_;
  }

 private:
  [[nodiscard]] std::int64_t tolerance_ns() const {
    if (rig_.settings.tolerance_ns > 0) return rig_.settings.tolerance_ns;
    // The ring's own default (CaptureSettings): min(2 ms, a quarter frame).
    const double period_ns = 1e9 / rig_.settings.camera.frame_rate_hz;
    return static_cast<std::int64_t>(std::min(2e6, period_ns / 4));
  }

  const SimRig& rig_;
  const preview::LivePreview& live_;
  double ipd_mm_;
  preview::Hud hud_;
  std::vector<std::uint64_t> frames_;
  Clock::time_point last_ = Clock::now();
};

void save_set(const fs::path& dir, const config::Rig& rig, const preview::PreviewFrame& frame) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec)
    throw BadInput(fmt::format("--save-set {}: cannot create: {}", dir.string(), ec.message()));
  for (std::size_t i = 0; i < frame.inputs.size(); ++i) {
    const fs::path file = dir / (rig.cameras[i].id + ".png");
    const fs::path tmp = dir / (rig.cameras[i].id + ".partial.png");
    if (!cv::imwrite(tmp.string(), frame.inputs[i])) {
      throw BadInput(fmt::format("--save-set {}: cannot write", file.string()));
    }
    fs::rename(tmp, file, ec);
    if (ec)
      throw BadInput(fmt::format("--save-set {}: cannot write: {}", file.string(), ec.message()));
  }
}

void run_preview(const PreviewArgs& a) {
  const auto [width, height] = parse_window_size(a.window_size);
  preview::WindowOptions wo;
  wo.width = width;
  wo.height = height;
  wo.mode = value_or_bad_input(preview::parse_view_mode(a.mode));
  wo.overlay = !a.no_overlay;
  wo.zoom = a.zoom;
  const bool capture_screen = !a.screenshot.empty();
  if (!a.save_set.empty() && !capture_screen) {
    throw BadInput("--save-set: needs --screenshot (it saves the set the screenshot shows)");
  }
  preview::LivePreviewOptions lo;
  lo.scale = a.scale;
  lo.quality = value_or_bad_input(pipeline::parse_flow_preset(a.quality));
  lo.ipd_m = a.ipd_mm / 1000;
  lo.threads = a.threads;
  lo.keep_inputs = !a.save_set.empty();

  // The window first: without a display, say so before seconds of setting up the rig.
  auto window = preview::PreviewWindow::open(wo);
  if (!window) {
    std::fprintf(stderr, "omnicap preview: %s\n", window.error().message().c_str());
    throw Failed();
  }
  ProgressLine progress("preview");
  progress.show("setting up", "opening the rig's cameras");
  SimRig rig = open_sim_rig(a.rig, {}, {pipeline::LatestOptions{"preview", true}});
  progress.show("setting up", "preparing the renderer");
  auto live = value_or_bad_input(
      preview::LivePreview::create(rig.rig.rig, rig.session->ring().latest(0), lo));
  progress.end();
  if (auto ok = rig.session->start(); !ok) {
    std::fprintf(stderr, "omnicap preview: %s\n", ok.error().message().c_str());
    throw Failed();
  }
  live->start();
  HudBuilder hud(rig, *live, a.ipd_mm);
  preview::PreviewFrame frame;
  const auto started = Clock::now();
  auto seconds_since_start = [&] {
    return std::chrono::duration<double>(Clock::now() - started).count();
  };
  // A screenshot waits for a panorama at most this long after --after-seconds.
  constexpr double kPanoramaWaitS = 60;
  bool shot = false;
  ShownStats shown;
  const auto steady_ns = [] {
    return std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch())
        .count();
  };
  while (!(*window)->should_close()) {
    const bool fresh = live->latest(frame);
    (*window)->draw(frame, hud.update());
    ++shown.draws;
    if (fresh)
      shown.latency_ms.push_back(1e-6 * static_cast<double>(steady_ns() - frame.capture_ns));
    const double t = seconds_since_start();
    if (capture_screen && t >= a.after_seconds && frame.version != 0) {
      // Draw once more, keeping what is drawn: the frame just taken, whole.
      (*window)->keep_next_frame();
      (*window)->draw(frame, hud.update());
      if (auto ok = (*window)->screenshot(a.screenshot); !ok) throw BadInput(ok.error());
      if (!a.save_set.empty()) save_set(a.save_set, rig.rig.rig, frame);
      shot = true;
      break;
    }
    if (capture_screen && t >= a.after_seconds + kPanoramaWaitS) break;
    if (a.seconds > 0 && t >= a.seconds) break;
    if (!fresh) std::this_thread::sleep_for(std::chrono::milliseconds(4));
  }
  shown.seconds = seconds_since_start();
  live->stop();
  rig.session->stop();
  const pipeline::RingStats ring = rig.session->ring().stats();
  std::uint64_t skipped = 0;
  for (const pipeline::ConsumerStats& c : ring.consumers)
    skipped += c.skipped + c.incomplete_skipped;
  const double fps = shown.seconds > 0 ? static_cast<double>(shown.draws) / shown.seconds : 0;
  const double panoramas =
      shown.seconds > 0 ? static_cast<double>(shown.latency_ms.size()) / shown.seconds : 0;
  if (a.json) {
    nlohmann::json j = {{"seconds", shown.seconds},
                        {"frames_drawn", shown.draws},
                        {"fps_shown", fps},
                        {"panoramas_shown", shown.latency_ms.size()},
                        {"panoramas_per_second", panoramas},
                        {"sets_skipped", skipped},
                        {"latency_ms",
                         {{"p50", percentile(shown.latency_ms, 0.5)},
                          {"p95", percentile(shown.latency_ms, 0.95)},
                          {"max", percentile(shown.latency_ms, 1.0)}}},
                        {"render_ms_mean", live->stats().render_ms_mean}};
    if (shot) j["screenshot"] = a.screenshot;
    std::printf("%s\n", j.dump(2).c_str());
  } else {
    std::fprintf(stderr,
                 "preview: %.1f s, %.1f frames/s drawn, %.1f panoramas/s (%llu sets skipped), "
                 "latency capture to screen p50 %.0f ms, p95 %.0f ms\n",
                 shown.seconds, fps, panoramas, static_cast<unsigned long long>(skipped),
                 percentile(shown.latency_ms, 0.5), percentile(shown.latency_ms, 0.95));
  }
  if (capture_screen && !shot) {
    const preview::LivePreviewStats ps = live->stats();
    std::fprintf(stderr,
                 "omnicap preview: no panorama was rendered within %.0f s of --after-seconds "
                 "(%llu render errors%s%s)\n",
                 kPanoramaWaitS, static_cast<unsigned long long>(ps.render_errors),
                 ps.last_error.empty() ? "" : ": ", ps.last_error.c_str());
    throw Failed();
  }
  if (shot && !a.json) {
    std::printf("wrote %s (set %llu, %s) and %s.json\n", a.screenshot.c_str(),
                static_cast<unsigned long long>(frame.sequence), a.mode.c_str(),
                a.screenshot.c_str());
    if (!a.save_set.empty()) {
      std::printf("wrote the set's frames to %s\n", a.save_set.c_str());
    }
  }
}

}  // namespace

void add_preview_command(CLI::App& app) {
  auto args = std::make_shared<PreviewArgs>();
  CLI::App* cmd = app.add_subcommand(
      "preview",
      "Live low-resolution stereo panorama of a rig in a window, with camera thumbnails, a HUD "
      "and the stereo coverage. Keys: 1 anaglyph, 2 stacked, 3 left, 4 right, O coverage "
      "overlay, F fit, 0 zoom 1:1, arrows or drag to pan, scroll to zoom, Esc to quit.");
  add_sim_rig_options(cmd, args->rig);
  cmd->add_option("--mode", args->mode, "anaglyph, stacked (left over right), left or right")
      ->check(CLI::IsMember({"anaglyph", "stacked", "left", "right"}))
      ->capture_default_str();
  cmd->add_flag("--no-overlay", args->no_overlay, "Start without the coverage overlay");
  cmd->add_option("--zoom", args->zoom, "Screen pixels per panorama pixel (default: fit)")
      ->check(CLI::Range(0.1, 16.0));
  cmd->add_option("--window-size", args->window_size, "WIDTHxHEIGHT")->capture_default_str();
  cmd->add_option("--scale", args->scale, "The renderer's working scale")
      ->check(CLI::Range(0.05, 1.0))
      ->capture_default_str();
  cmd->add_option("--quality", args->quality, "preview, balanced or best")
      ->check(CLI::IsMember({"preview", "balanced", "best"}))
      ->capture_default_str();
  cmd->add_option("--ipd-mm", args->ipd_mm, "Interpupillary distance")
      ->check(CLI::Range(1.0, 200.0))
      ->capture_default_str();
  cmd->add_option("--threads", args->threads, "Renderer threads (default: one per core)");
  cmd->add_option("--screenshot", args->screenshot,
                  "Write what the window shows to this PNG (and FILE.json) and exit");
  cmd->add_option("--after-seconds", args->after_seconds, "When to take the screenshot")
      ->check(CLI::Range(0.0, 3600.0))
      ->capture_default_str();
  cmd->add_option("--save-set", args->save_set,
                  "With --screenshot: write the shown set's frames as DIR/<id>.png");
  cmd->add_option("--seconds", args->seconds, "Close after this long (default: when closed)")
      ->check(CLI::Range(0.0, 1e6));
  cmd->add_flag("--json", args->json,
                "At the end print the figures (frame rate drawn, panoramas shown, latency from "
                "capture to screen) as JSON on stdout");
  cmd->callback([args] { run_preview(*args); });
}

}  // namespace omnicap::cli
