// The operator's window (preview_window.h): GLFW, OpenGL 2.1 fixed-function drawing of textures
// composed on the CPU (the panorama is small at the preview's working scale: 958 x 512 for
// sim16 at 0.25), and Dear ImGui's GLFW + OpenGL2 backends for the HUD.

#include "omnicap/preview/preview_window.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <deque>
#include <fstream>

#include <GLFW/glfw3.h>
#include <fmt/format.h>
#include <imgui.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "backends/imgui_impl_glfw.h"
#include "backends/imgui_impl_opengl2.h"

namespace omnicap::preview {
namespace {

constexpr int kHudWidth = 340;
constexpr int kStripMargin = 18;  // room for the camera id under each thumbnail

using Clock = std::chrono::steady_clock;

class GlTexture {
 public:
  GlTexture() = default;
  ~GlTexture() {
    if (id_ != 0) glDeleteTextures(1, &id_);
  }
  GlTexture(const GlTexture&) = delete;
  GlTexture& operator=(const GlTexture&) = delete;

  /// BGR 8-bit image; nearest sampling keeps 1:1 views exact, linear smooths zoomed-out ones.
  void upload(const cv::Mat& bgr, bool repeat_x) {
    if (id_ == 0) glGenTextures(1, &id_);
    glBindTexture(GL_TEXTURE_2D, id_);
    glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
    glPixelStorei(GL_UNPACK_ROW_LENGTH, static_cast<GLint>(bgr.step / bgr.elemSize()));
    if (bgr.cols != width_ || bgr.rows != height_) {
      glTexImage2D(GL_TEXTURE_2D, 0, GL_RGB8, bgr.cols, bgr.rows, 0, GL_BGR, GL_UNSIGNED_BYTE,
                   bgr.data);
      width_ = bgr.cols;
      height_ = bgr.rows;
    } else {
      glTexSubImage2D(GL_TEXTURE_2D, 0, 0, 0, bgr.cols, bgr.rows, GL_BGR, GL_UNSIGNED_BYTE,
                      bgr.data);
    }
    glPixelStorei(GL_UNPACK_ROW_LENGTH, 0);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, repeat_x ? GL_REPEAT : GL_CLAMP_TO_EDGE);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
  }
  void filter(bool nearest) const {
    glBindTexture(GL_TEXTURE_2D, id_);
    const GLint f = nearest ? GL_NEAREST : GL_LINEAR;
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, f);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, f);
  }
  [[nodiscard]] GLuint id() const { return id_; }
  [[nodiscard]] int width() const { return width_; }
  [[nodiscard]] int height() const { return height_; }

 private:
  GLuint id_ = 0;
  int width_ = 0;
  int height_ = 0;
};

// Screen rectangle [x0, x1) x [y0, y1) textured with [u0, u1] x [v0, v1].
void draw_quad(const GlTexture& t, double x0, double y0, double x1, double y1, double u0, double v0,
               double u1, double v1) {
  glEnable(GL_TEXTURE_2D);
  glBindTexture(GL_TEXTURE_2D, t.id());
  glColor4f(1, 1, 1, 1);
  glBegin(GL_QUADS);
  glTexCoord2d(u0, v0);
  glVertex2d(x0, y0);
  glTexCoord2d(u1, v0);
  glVertex2d(x1, y0);
  glTexCoord2d(u1, v1);
  glVertex2d(x1, y1);
  glTexCoord2d(u0, v1);
  glVertex2d(x0, y1);
  glEnd();
  glDisable(GL_TEXTURE_2D);
}

// Tints `image` (BGR) where `support` says: unsupported -> half magenta, out of view -> half dark.
void apply_overlay(cv::Mat& image, const cv::Mat& support, int row_offset) {
  for (int y = 0; y < support.rows; ++y) {
    const auto* s = support.ptr<std::uint8_t>(y);
    auto* p = image.ptr<cv::Vec3b>(y + row_offset);
    for (int x = 0; x < support.cols; ++x) {
      if (s[x] == pipeline::kUnsupported) {
        p[x] = cv::Vec3b(static_cast<std::uint8_t>((p[x][0] + 255) / 2),
                         static_cast<std::uint8_t>(p[x][1] / 2),
                         static_cast<std::uint8_t>((p[x][2] + 255) / 2));
      } else if (s[x] == pipeline::kOutOfView) {
        p[x] = p[x] / 2;
      }
    }
  }
}

}  // namespace

std::string_view to_string(ViewMode mode) {
  switch (mode) {
    case ViewMode::anaglyph:
      return "anaglyph";
    case ViewMode::stacked:
      return "stacked";
    case ViewMode::left:
      return "left";
    case ViewMode::right:
      return "right";
  }
  return "?";
}

Result<ViewMode> parse_view_mode(std::string_view name) {
  for (ViewMode m : {ViewMode::anaglyph, ViewMode::stacked, ViewMode::left, ViewMode::right}) {
    if (name == to_string(m)) return m;
  }
  return fail("--mode",
              fmt::format("'{}' is not a view mode: anaglyph, stacked, left or right", name));
}

struct PreviewWindow::Impl {
  WindowOptions options;
  GLFWwindow* window = nullptr;
  bool imgui_glfw = false;
  bool imgui_gl = false;
  ViewMode mode = ViewMode::stacked;
  bool overlay = true;
  double zoom = 0;  // 0 = fit
  double pan_x = 0;
  double pan_y = 0;
  bool dragging = false;
  double drag_x = 0, drag_y = 0;
  bool dirty = true;  // the composed image must be made again (mode, overlay, new frame)
  bool input = true;  // an event since the last draw(): the window must be drawn again

  std::uint64_t shown_version = 0;
  std::uint64_t shown_sequence = 0;
  PreviewFrame frame;  // the one shown
  cv::Mat composed;
  std::unique_ptr<GlTexture> panorama = std::make_unique<GlTexture>();
  std::vector<std::unique_ptr<GlTexture>> thumbnails;
  PanoramaPlacement placed;
  std::deque<Clock::time_point> shown;  // when each new panorama came, within the last second
  bool keep_next = false;
  cv::Mat kept;  // BGR, top row first: what the kept draw() showed
  std::uint64_t kept_sequence = 0;
  PanoramaPlacement kept_placement;
  ViewMode kept_mode = ViewMode::stacked;
  bool kept_overlay = true;
  Hud kept_hud;  // what the HUD of the kept draw() said

  ~Impl() {
    if (imgui_gl) ImGui_ImplOpenGL2_Shutdown();
    if (imgui_glfw) ImGui_ImplGlfw_Shutdown();
    if (imgui_glfw || imgui_gl) ImGui::DestroyContext();
    // Textures go with the context: delete them while it is current.
    thumbnails.clear();
    panorama.reset();
    if (window != nullptr) glfwDestroyWindow(window);
    glfwTerminate();
  }

  [[nodiscard]] cv::Size image_size() const {
    if (frame.left.empty()) return {0, 0};
    const int rows = mode == ViewMode::stacked ? 2 * frame.left.rows : frame.left.rows;
    return {frame.left.cols, rows};
  }

  void compose() {
    const cv::Mat& l = frame.left;
    const cv::Mat& r = frame.right;
    switch (mode) {
      case ViewMode::stacked:
        cv::vconcat(l, r, composed);
        break;
      case ViewMode::left:
        l.copyTo(composed);
        break;
      case ViewMode::right:
        r.copyTo(composed);
        break;
      case ViewMode::anaglyph: {
        // Red-cyan colour anaglyph: red from the left eye, green and blue from the right.
        r.copyTo(composed);
        const int from_to[] = {2, 2};
        cv::mixChannels(&l, 1, &composed, 1, from_to, 1);
        break;
      }
    }
    if (overlay) {
      if (mode == ViewMode::right) {
        apply_overlay(composed, frame.right_support, 0);
      } else {
        apply_overlay(composed, frame.left_support, 0);
        if (mode == ViewMode::stacked) apply_overlay(composed, frame.right_support, l.rows);
        if (mode == ViewMode::anaglyph) apply_overlay(composed, frame.right_support, 0);
      }
    }
    panorama->upload(composed, true);
    dirty = false;
  }

  void layout(int w, int h) {
    int strip = 0;
    for (const cv::Mat& t : frame.thumbnails) strip = std::max(strip, t.rows);
    strip = strip > 0 ? static_cast<int>(std::ceil(strip * thumbnail_scale(w))) + kStripMargin : 0;
    placed.x = 0;
    placed.y = 0;
    placed.width = std::max(1, w - kHudWidth);
    placed.height = std::max(1, h - strip);
    const cv::Size img = image_size();
    placed.image_width = img.width;
    placed.image_height = img.height;
    if (img.width == 0) return;
    const double fit = std::min(static_cast<double>(placed.width) / img.width,
                                static_cast<double>(placed.height) / img.height);
    placed.zoom = zoom > 0 ? zoom : fit;
    const double rows_shown = placed.height / placed.zoom;
    pan_y = std::clamp(pan_y, 0.0, std::max(0.0, img.height - rows_shown));
    pan_x = std::fmod(pan_x, static_cast<double>(img.width));
    if (pan_x < 0) pan_x += img.width;
    placed.pan_x = pan_x;
    placed.pan_y = pan_y;
  }

  void draw_panorama() {
    const cv::Size img = image_size();
    if (img.width == 0) return;
    const double z = placed.zoom;
    const double w = std::min(static_cast<double>(placed.width), img.width * z);
    const double h = std::min(static_cast<double>(placed.height), (img.height - pan_y) * z);
    panorama->filter(z >= 1);
    draw_quad(*panorama, placed.x, placed.y, placed.x + w, placed.y + h, pan_x / img.width,
              pan_y / img.height, (pan_x + w / z) / img.width, (pan_y + h / z) / img.height);
  }

  // Every thumbnail fits the window's width: scaled down together when there are many.
  [[nodiscard]] double thumbnail_scale(int w) const {
    int total = 4;
    for (const cv::Mat& t : frame.thumbnails) total += t.cols + 4;
    return total > w ? static_cast<double>(w) / total : 1.0;
  }

  void draw_thumbnails(int w, int h) {
    const double s = thumbnail_scale(w);
    double x = 4 * s;
    for (std::size_t i = 0; i < frame.thumbnails.size(); ++i) {
      const cv::Mat& t = frame.thumbnails[i];
      if (t.empty()) continue;
      const double y = h - kStripMargin - t.rows * s;
      draw_quad(*thumbnails[i], x, y, x + t.cols * s, y + t.rows * s, 0, 0, 1, 1);
      x += (t.cols + 4) * s;
    }
  }

  void hud(const Hud& info, int w, int h, int strip) {
    ImGui::SetNextWindowPos(ImVec2(static_cast<float>(w - kHudWidth), 0));
    ImGui::SetNextWindowSize(ImVec2(static_cast<float>(kHudWidth), static_cast<float>(h - strip)));
    ImGui::Begin("omnicap", nullptr,
                 ImGuiWindowFlags_NoMove | ImGuiWindowFlags_NoResize | ImGuiWindowFlags_NoCollapse |
                     ImGuiWindowFlags_NoSavedSettings);
    const ImVec4 red(1.0F, 0.25F, 0.25F, 1.0F);
    const ImVec4 dim(0.7F, 0.7F, 0.7F, 1.0F);
    for (const std::string& warning : info.warnings) {
      ImGui::TextColored(red, "! %s", warning.c_str());
    }
    if (!info.warnings.empty()) ImGui::Separator();
    ImGui::TextColored(dim, "%s", info.source.c_str());
    ImGui::Text("view %s%s  (1-4, O, F, 0)", std::string(to_string(mode)).c_str(),
                overlay ? " + coverage" : "");
    ImGui::Text("set %llu  shown %.1f panoramas/s", static_cast<unsigned long long>(frame.sequence),
                fps());
    ImGui::Text("latency %.0f ms  render %.0f ms (%.0f %% kept)", info.latency_ms, info.render_ms,
                100 * info.reused_fraction);
    ImGui::Text("sets skipped by the preview: %llu",
                static_cast<unsigned long long>(info.sets_skipped));
    const bool skew_bad = info.skew_tolerance_ms > 0 && info.skew_p99_ms > info.skew_tolerance_ms;
    ImGui::TextColored(skew_bad ? red : ImVec4(1, 1, 1, 1), "sync skew p99 %.2f ms (tol %.2f)",
                       info.skew_p99_ms, info.skew_tolerance_ms);
    if (!info.drift.empty())
      ImGui::TextColored(info.drift_warned ? red : ImVec4(1, 1, 1, 1), "%s", info.drift.c_str());
    ImGui::Text("%s", info.recording.c_str());
    if (info.free_disk_gb) {
      ImGui::Text("free disk %.1f GB", *info.free_disk_gb);
    } else {
      ImGui::TextColored(dim, "free disk: no recording directory");
    }
    ImGui::Separator();
    double unsupported = 0;
    double out_of_view = 0;
    for (const pipeline::SliceCoverage& c : frame.coverage) {
      unsupported = std::max(unsupported, c.unsupported_fraction);
      out_of_view = std::max(out_of_view, c.out_of_view_fraction);
    }
    ImGui::Text("ipd %.0f mm  eye angle %+.1f deg", info.ipd_mm, info.eye_angle_deg);
    ImGui::Text("min visible depth %.2f m", info.min_visible_depth_m);
    ImGui::TextColored(unsupported > 0.02 ? red : ImVec4(1, 1, 1, 1),
                       "no support %.1f %%  out of view %.1f %%", 100 * unsupported,
                       100 * out_of_view);
    ImGui::Separator();
    if (ImGui::BeginTable("cameras", 4)) {
      ImGui::TableSetupColumn("camera");
      ImGui::TableSetupColumn("fps");
      ImGui::TableSetupColumn("drops");
      ImGui::TableSetupColumn("exp us");
      ImGui::TableHeadersRow();
      for (const HudCamera& c : info.cameras) {
        const ImVec4 colour = !c.connected || c.drops > 0 ? red : ImVec4(1, 1, 1, 1);
        ImGui::TableNextRow();
        ImGui::TableNextColumn();
        ImGui::TextColored(colour, "%s%s", c.id.c_str(), c.connected ? "" : " (lost)");
        ImGui::TableNextColumn();
        ImGui::Text("%.1f", c.fps);
        ImGui::TableNextColumn();
        ImGui::TextColored(colour, "%llu", static_cast<unsigned long long>(c.drops));
        ImGui::TableNextColumn();
        ImGui::Text("%.0f", c.exposure_us);
      }
      ImGui::EndTable();
    }
    ImGui::End();
    // The camera ids under the thumbnails.
    ImDrawList* fg = ImGui::GetForegroundDrawList();
    const double s = thumbnail_scale(w);
    double x = 4 * s;
    for (std::size_t i = 0; i < frame.thumbnails.size() && i < info.cameras.size(); ++i) {
      const cv::Mat& t = frame.thumbnails[i];
      if (t.empty()) continue;
      const bool bad = !info.cameras[i].connected || info.cameras[i].drops > 0;
      const auto left = static_cast<float>(x);
      fg->AddText(ImVec2(left, static_cast<float>(h - kStripMargin + 2)),
                  bad ? IM_COL32(255, 64, 64, 255) : IM_COL32(220, 220, 220, 255),
                  info.cameras[i].id.c_str());
      if (bad) {
        fg->AddRect(
            ImVec2(left, static_cast<float>(h - kStripMargin - t.rows * s)),
            ImVec2(static_cast<float>(x + t.cols * s), static_cast<float>(h - kStripMargin)),
            IM_COL32(255, 64, 64, 255), 0, 0, 2);
      }
      x += (t.cols + 4) * s;
    }
  }

  // New panoramas shown in the last second.
  // A feed that stopped reads 0 within a second (the HUD is redrawn four times a second).
  [[nodiscard]] double fps() const { return static_cast<double>(shown.size()); }

  void key(int k) {
    switch (k) {
      case GLFW_KEY_1:
        mode = ViewMode::anaglyph;
        break;
      case GLFW_KEY_2:
        mode = ViewMode::stacked;
        break;
      case GLFW_KEY_3:
        mode = ViewMode::left;
        break;
      case GLFW_KEY_4:
        mode = ViewMode::right;
        break;
      case GLFW_KEY_O:
        overlay = !overlay;
        break;
      case GLFW_KEY_F:
        zoom = 0;
        pan_y = 0;
        break;
      case GLFW_KEY_0:
        zoom = 1;
        break;
      case GLFW_KEY_LEFT:
        pan_x -= 0.05 * placed.image_width;
        break;
      case GLFW_KEY_RIGHT:
        pan_x += 0.05 * placed.image_width;
        break;
      case GLFW_KEY_UP:
        pan_y -= 0.05 * placed.image_height;
        break;
      case GLFW_KEY_DOWN:
        pan_y += 0.05 * placed.image_height;
        break;
      case GLFW_KEY_ESCAPE:
      case GLFW_KEY_Q:
        glfwSetWindowShouldClose(window, GLFW_TRUE);
        break;
      default:
        return;
    }
    dirty = true;
  }
};

namespace {

PreviewWindow::Impl* impl_of(GLFWwindow* w) {
  return static_cast<PreviewWindow::Impl*>(glfwGetWindowUserPointer(w));
}

void on_key(GLFWwindow* w, int key, int /*scancode*/, int action, int /*mods*/) {
  impl_of(w)->input = true;
  if (action != GLFW_PRESS && action != GLFW_REPEAT) return;
  if (ImGui::GetCurrentContext() != nullptr && ImGui::GetIO().WantCaptureKeyboard) return;
  impl_of(w)->key(key);
}

void on_button(GLFWwindow* w, int button, int action, int /*mods*/) {
  PreviewWindow::Impl* p = impl_of(w);
  p->input = true;
  if (button != GLFW_MOUSE_BUTTON_LEFT) return;
  double x = 0;
  double y = 0;
  glfwGetCursorPos(w, &x, &y);
  const bool inside = x < p->placed.x + p->placed.width && y < p->placed.y + p->placed.height;
  p->dragging = action == GLFW_PRESS && inside;
  p->drag_x = x;
  p->drag_y = y;
}

void on_cursor(GLFWwindow* w, double x, double y) {
  PreviewWindow::Impl* p = impl_of(w);
  p->input = true;  // ImGui's hover too
  if (!p->dragging || p->placed.zoom <= 0) return;
  p->pan_x -= (x - p->drag_x) / p->placed.zoom;
  p->pan_y -= (y - p->drag_y) / p->placed.zoom;
  p->drag_x = x;
  p->drag_y = y;
}

void on_scroll(GLFWwindow* w, double /*dx*/, double dy) {
  PreviewWindow::Impl* p = impl_of(w);
  p->input = true;
  double x = 0;
  double y = 0;
  glfwGetCursorPos(w, &x, &y);
  if (x >= p->placed.x + p->placed.width || p->placed.zoom <= 0) return;
  // Zoom about the cursor: the image point under it stays put.
  const double old_zoom = p->placed.zoom;
  const double new_zoom = std::clamp(old_zoom * std::pow(1.15, dy), 0.1, 16.0);
  p->pan_x += (x - p->placed.x) / old_zoom - (x - p->placed.x) / new_zoom;
  p->pan_y += (y - p->placed.y) / old_zoom - (y - p->placed.y) / new_zoom;
  p->zoom = new_zoom;
}

// Resized, uncovered or asked to redraw by the window system.
void on_window_change(GLFWwindow* w) {
  impl_of(w)->input = true;
}
void on_framebuffer_size(GLFWwindow* w, int /*width*/, int /*height*/) {
  impl_of(w)->input = true;
}

}  // namespace

Result<std::unique_ptr<PreviewWindow>> PreviewWindow::open(const WindowOptions& options) {
  const char* display = std::getenv("DISPLAY");
  const char* wayland = std::getenv("WAYLAND_DISPLAY");
  if ((display == nullptr || *display == '\0') && (wayland == nullptr || *wayland == '\0')) {
    return fail("preview window",
                "no display: DISPLAY is not set. Run it on a desktop, over ssh -X, or under a "
                "virtual X server: xvfb-run -a omnicap preview ...");
  }
  if (glfwInit() == GLFW_FALSE) {
    const char* why = nullptr;
    glfwGetError(&why);
    return fail("preview window", fmt::format("cannot open the display '{}': {}",
                                              display != nullptr ? display : wayland,
                                              why != nullptr ? why : "GLFW could not start"));
  }
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  impl->mode = options.mode;
  impl->overlay = options.overlay;
  impl->zoom = options.zoom;
  glfwWindowHint(GLFW_CONTEXT_VERSION_MAJOR, 2);
  glfwWindowHint(GLFW_CONTEXT_VERSION_MINOR, 1);
  glfwWindowHint(GLFW_RESIZABLE, GLFW_TRUE);
  impl->window =
      glfwCreateWindow(options.width, options.height, options.title.c_str(), nullptr, nullptr);
  if (impl->window == nullptr) {
    const char* why = nullptr;
    glfwGetError(&why);
    return fail("preview window",
                fmt::format("cannot create a {}x{} OpenGL 2.1 window: {}", options.width,
                            options.height, why != nullptr ? why : "unknown reason"));
  }
  glfwMakeContextCurrent(impl->window);
  glfwSwapInterval(0);  // the panorama's rate, not the monitor's, paces the window
  glfwSetWindowUserPointer(impl->window, impl.get());
  // Ours first: ImGui's backend chains to callbacks installed before it.
  glfwSetKeyCallback(impl->window, on_key);
  glfwSetMouseButtonCallback(impl->window, on_button);
  glfwSetCursorPosCallback(impl->window, on_cursor);
  glfwSetScrollCallback(impl->window, on_scroll);
  glfwSetWindowRefreshCallback(impl->window, on_window_change);
  glfwSetFramebufferSizeCallback(impl->window, on_framebuffer_size);
  IMGUI_CHECKVERSION();
  ImGui::CreateContext();
  ImGui::GetIO().IniFilename = nullptr;  // no imgui.ini in the working directory
  ImGui::StyleColorsDark();
  impl->imgui_glfw = ImGui_ImplGlfw_InitForOpenGL(impl->window, true);
  impl->imgui_gl = ImGui_ImplOpenGL2_Init();
  if (!impl->imgui_glfw || !impl->imgui_gl) {
    return fail("preview window", "Dear ImGui could not start on this OpenGL context");
  }
  return std::unique_ptr<PreviewWindow>(new PreviewWindow(std::move(impl)));
}

PreviewWindow::PreviewWindow(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
PreviewWindow::~PreviewWindow() = default;

bool PreviewWindow::should_close() const {
  return glfwWindowShouldClose(impl_->window) != 0;
}

bool PreviewWindow::needs_draw() const {
  return impl_->input;
}

void PreviewWindow::wait_events(double timeout_s) {
  glfwWaitEventsTimeout(timeout_s);
}

void PreviewWindow::draw(const PreviewFrame& frame, const Hud& hud) {
  Impl& p = *impl_;
  glfwPollEvents();
  p.input = false;
  if (frame.version != 0 && frame.version != p.shown_version) {
    // Copy what is shown: the caller's frame may change before the next draw.
    p.frame.version = frame.version;
    p.frame.sequence = frame.sequence;
    frame.left.copyTo(p.frame.left);
    frame.right.copyTo(p.frame.right);
    frame.left_support.copyTo(p.frame.left_support);
    frame.right_support.copyTo(p.frame.right_support);
    p.frame.coverage = frame.coverage;
    p.frame.thumbnails.resize(frame.thumbnails.size());
    while (p.thumbnails.size() < frame.thumbnails.size()) {
      p.thumbnails.push_back(std::make_unique<GlTexture>());
    }
    for (std::size_t i = 0; i < frame.thumbnails.size(); ++i) {
      frame.thumbnails[i].copyTo(p.frame.thumbnails[i]);
      if (!frame.thumbnails[i].empty()) {
        p.thumbnails[i]->upload(frame.thumbnails[i], false);
        p.thumbnails[i]->filter(false);
      }
    }
    p.shown_version = frame.version;
    p.shown_sequence = frame.sequence;
    p.dirty = true;
    p.shown.push_back(Clock::now());
  }
  while (!p.shown.empty() && Clock::now() - p.shown.front() > std::chrono::seconds(1)) {
    p.shown.pop_front();
  }
  int w = 0;
  int h = 0;
  glfwGetFramebufferSize(p.window, &w, &h);
  p.layout(w, h);
  if (p.dirty && !p.frame.left.empty()) p.compose();

  glViewport(0, 0, w, h);
  glClearColor(0.08F, 0.08F, 0.09F, 1);
  glClear(GL_COLOR_BUFFER_BIT);
  glMatrixMode(GL_PROJECTION);
  glLoadIdentity();
  glOrtho(0, w, h, 0, -1, 1);
  glMatrixMode(GL_MODELVIEW);
  glLoadIdentity();
  p.draw_panorama();
  p.draw_thumbnails(w, h);

  ImGui_ImplOpenGL2_NewFrame();
  ImGui_ImplGlfw_NewFrame();
  ImGui::NewFrame();
  p.hud(hud, w, h, h - p.placed.height);
  ImGui::Render();
  ImGui_ImplOpenGL2_RenderDrawData(ImGui::GetDrawData());
  glFinish();
  if (p.keep_next) {
    cv::Mat bottom_up(h, w, CV_8UC3);
    glPixelStorei(GL_PACK_ALIGNMENT, 1);
    glReadBuffer(GL_BACK);
    glReadPixels(0, 0, w, h, GL_BGR, GL_UNSIGNED_BYTE, bottom_up.data);
    cv::flip(bottom_up, p.kept, 0);  // OpenGL's rows go bottom-up
    p.kept_sequence = p.shown_sequence;
    p.kept_placement = p.placed;
    p.kept_mode = p.mode;
    p.kept_overlay = p.overlay;
    p.kept_hud = hud;
    p.keep_next = false;
  }
  glfwSwapBuffers(p.window);
}

void PreviewWindow::keep_next_frame() {
  impl_->keep_next = true;
}

Result<void> PreviewWindow::screenshot(const std::filesystem::path& file) const {
  const Impl& p = *impl_;
  if (p.kept.empty()) return fail(file.string(), "no frame was kept to write (internal)");
  const std::filesystem::path tmp = file.string() + ".partial.png";
  if (!cv::imwrite(tmp.string(), p.kept)) return fail(file.string(), "cannot write the PNG");
  const PanoramaPlacement& pl = p.kept_placement;
  nlohmann::json info = {{"schema", 1},
                         {"set", p.kept_sequence},
                         {"mode", std::string(to_string(p.kept_mode))},
                         {"overlay", p.kept_overlay},
                         {"window", {{"width", p.kept.cols}, {"height", p.kept.rows}}},
                         {"panorama",
                          {{"x", pl.x},
                           {"y", pl.y},
                           {"width", pl.width},
                           {"height", pl.height},
                           {"zoom", pl.zoom},
                           {"pan_x", pl.pan_x},
                           {"pan_y", pl.pan_y},
                           {"image_width", pl.image_width},
                           {"image_height", pl.image_height}}},
                         {"hud", {{"warnings", p.kept_hud.warnings}, {"drift", p.kept_hud.drift}}}};
  const std::filesystem::path json_file = file.string() + ".json";
  {
    std::ofstream out(json_file.string() + ".partial");
    out << info.dump(2) << "\n";
    if (!out) return fail(json_file.string(), "cannot write");
  }
  std::error_code ec;
  std::filesystem::rename(json_file.string() + ".partial", json_file, ec);
  if (!ec) std::filesystem::rename(tmp, file, ec);
  if (ec) return fail(file.string(), "cannot write: " + ec.message());
  return {};
}

PanoramaPlacement PreviewWindow::placement() const {
  return impl_->placed;
}
ViewMode PreviewWindow::mode() const {
  return impl_->mode;
}
double PreviewWindow::shown_fps() const {
  return impl_->fps();
}

}  // namespace omnicap::preview
