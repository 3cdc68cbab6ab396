#pragma once
// The operator's window (issue 10): GLFW + OpenGL 2.1 (what Mesa's llvmpipe under Xvfb and every
// desktop driver give) with a Dear ImGui HUD. Layout, fixed so that screenshots can be compared:
//   - the panorama on the left, the whole height but the thumbnail strip: anaglyph (red-cyan),
//     left over right (stacked), or one eye; drag to pan (it wraps at 360 degrees), scroll to
//     zoom; the coverage overlay tints where the interpolation had no support (magenta: ghosting
//     risk, objects closer than the minimum visible depth) and dims what one camera cannot see;
//   - the HUD panel on the right: rates, drops, exposure, sync skew, recording, free disk,
//     latency, the coverage and ipd / eye angle, and warnings in red;
//   - the strip of camera thumbnails along the bottom.
// Keys: 1 anaglyph, 2 stacked, 3 left eye, 4 right eye, O overlay, F fit, 0 zoom 1:1, arrows pan,
// Esc or Q close.
// Threading: every call from the one thread that opened the window (GLFW's rule: the main one).

#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "omnicap/core/error.h"
#include "omnicap/pipeline/live_preview.h"

struct GLFWwindow;

namespace omnicap::preview {

/// What the window shows: a frame of the live panorama (pipeline/live_preview.h), made in this
/// process or copied from omnicapd's shared-memory channel (pipeline/preview_channel.h).
using PreviewFrame = pipeline::PreviewFrame;

enum class ViewMode : std::uint8_t { anaglyph, stacked, left, right };

/// "anaglyph", "stacked", "left", "right".
[[nodiscard]] std::string_view to_string(ViewMode mode);
[[nodiscard]] Result<ViewMode> parse_view_mode(std::string_view name);

struct WindowOptions {
  int width = 1280;
  int height = 720;
  ViewMode mode = ViewMode::stacked;
  bool overlay = true;
  /// Panorama pixels per image pixel; 0 = fit the panorama area.
  double zoom = 0;
  std::string title = "omnicap preview";
};

struct HudCamera {
  std::string id;
  double fps = 0;
  std::uint64_t drops = 0;  ///< frames lost or missing from sets so far
  double exposure_us = 0;
  bool connected = true;
};

/// What the HUD shows besides the frame itself; filled by the caller each frame.
struct Hud {
  std::string source;  ///< "in-process: sim16", "omnicapd at http://..."
  std::vector<HudCamera> cameras;
  double skew_p99_ms = 0;
  double skew_tolerance_ms = 0;
  std::string recording = "not recording";
  std::optional<double> free_disk_gb;
  double latency_ms = 0;  ///< capture to panorama ready (mean of the last sets)
  double render_ms = 0;
  double reused_fraction = 0;      ///< of the strips, kept from the panorama before
  std::uint64_t sets_skipped = 0;  ///< newer sets replaced them before the preview took them
  double ipd_mm = 0;
  double eye_angle_deg = 0;
  double min_visible_depth_m = 0;
  /// The drift check's line (calib::drift_summary); empty when there is none.
  std::string drift;
  bool drift_warned = false;       ///< its last check warned (the line is drawn in red)
  std::uint64_t drift_checks = 0;  ///< checks done since the check began (not drawn)
  std::vector<std::string> warnings;
};

/// Where the panorama's image lies in the window (window pixels, origin top-left).
struct PanoramaPlacement {
  int x = 0, y = 0, width = 0, height = 0;  ///< the panorama area
  double zoom = 1;
  double pan_x = 0;  ///< image columns scrolled left (wraps)
  double pan_y = 0;  ///< image rows scrolled up
  int image_width = 0, image_height = 0;
};

class PreviewWindow {
 public:
  /// Opens the window. Without a display (no DISPLAY / WAYLAND_DISPLAY, or the X server refuses)
  /// fails saying so and how to run one (xvfb-run).
  [[nodiscard]] static Result<std::unique_ptr<PreviewWindow>> open(const WindowOptions& options);
  ~PreviewWindow();
  PreviewWindow(const PreviewWindow&) = delete;
  PreviewWindow& operator=(const PreviewWindow&) = delete;

  /// The user closed it (the close button, Esc or Q).
  [[nodiscard]] bool should_close() const;
  /// Draws one frame: `frame` (uploaded again only when its version changed) and the HUD, then
  /// handles input. Keeps the last frame if `frame` has none yet.
  void draw(const PreviewFrame& frame, const Hud& hud);
  /// Input or a window change (resize, expose) came since the last draw(): draw again.
  [[nodiscard]] bool needs_draw() const;
  /// Sleeps until an event comes or `timeout_s` passes. The window is drawn on demand (a new
  /// panorama, input, the HUD's refresh), not in a loop: redrawing the same panorama as fast as
  /// the CPU goes took a core under Mesa's software renderer from the capture beside it.
  void wait_events(double timeout_s);
  /// Makes the next draw() keep what it draws (read back before the buffers swap: after it, the
  /// front buffer's contents are undefined, and Mesa under Xvfb gives black).
  void keep_next_frame();
  /// Writes what the draw() after keep_next_frame() showed as a PNG, and beside it FILE.json
  /// with the set shown and the panorama's placement (docs/preview.md). The files appear whole
  /// or not at all. Fails if no frame was kept.
  [[nodiscard]] Result<void> screenshot(const std::filesystem::path& file) const;

  [[nodiscard]] PanoramaPlacement placement() const;
  [[nodiscard]] ViewMode mode() const;
  [[nodiscard]] double shown_fps() const;  ///< new panoramas drawn in the last second

  struct Impl;  // defined in the .cpp; named here for GLFW's callbacks

 private:
  explicit PreviewWindow(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace omnicap::preview
