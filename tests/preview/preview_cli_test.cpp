// omnicap preview (issue 10) run as a user runs it: the real window under a real X server
// (Xvfb + Mesa), on a small sim rig. The screenshot's panorama is checked pixel for pixel
// against the renderer's preview output for the very set the window showed (--save-set), with
// the coverage overlay's tint where that render had no support.

#include <stdlib.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "omnicap/config/rig.h"
#include "omnicap/pipeline/omnistereo_renderer.h"
#include "preview/overlay_tint.h"
#include "support/cli.h"
#include "support/small_rig.h"
#include "support/xvfb.h"

namespace omnicap::test {
namespace {

namespace fs = std::filesystem;

// 12 cameras of 90 degrees: stereo beyond 0.55 m, so the indoor scene's nearest objects show
// the unsupported areas the overlay marks.
constexpr int kCameras = 12;
constexpr int kSize = 256;
constexpr double kScale = 0.5;

class PreviewCli : public ::testing::Test {
 protected:
  void SetUp() override {
    rig_ = small_rig(kCameras, kSize, 90);
    rig_path_ = dir_.path() / "rig.yaml";
    ASSERT_TRUE(config::save_rig_file(rig_, rig_path_));
  }

  // Runs omnicap preview on the rig under `display`, taking a screenshot after a second and
  // saving the set it shows.
  ProcessResult run(const std::string& display, const std::vector<std::string>& extra) {
    if (display.empty()) {
      ::unsetenv("DISPLAY");
    } else {
      ::setenv("DISPLAY", display.c_str(), 1);
    }
    ::unsetenv("WAYLAND_DISPLAY");
    no_leak_check_of_windows();
    std::vector<std::string> args = {"preview",
                                     "--rig",
                                     rig_path_.string(),
                                     "--scale",
                                     std::to_string(kScale),
                                     "--threads",
                                     "1",
                                     "--fps",
                                     "10",
                                     "--zoom",
                                     "1",
                                     "--screenshot",
                                     shot().string(),
                                     "--after-seconds",
                                     "1",
                                     "--save-set",
                                     set_dir().string()};
    args.insert(args.end(), extra.begin(), extra.end());
    return omnicap(args);
  }

  [[nodiscard]] fs::path shot() const { return dir_.path() / "shot.png"; }
  [[nodiscard]] fs::path set_dir() const { return dir_.path() / "set"; }

  // The renderer's preview output for the saved set, as the window shows it (8-bit BGR).
  void render_saved_set(cv::Mat& left, cv::Mat& right, cv::Mat& left_support,
                        cv::Mat& right_support) {
    std::vector<cv::Mat> frames;
    for (const config::CameraSpec& c : rig_.cameras) {
      frames.push_back(cv::imread((set_dir() / (c.id + ".png")).string(), cv::IMREAD_UNCHANGED));
      ASSERT_FALSE(frames.back().empty()) << c.id;
    }
    pipeline::RenderSettings s;
    s.quality = pipeline::FlowPreset::balanced;  // the preview's default
    s.scale = kScale;
    s.ipd_m = 0.064;
    s.threads = 1;
    auto renderer = pipeline::OmnistereoRenderer::create(rig_, s);
    ASSERT_TRUE(renderer) << renderer.error().message();
    pipeline::RenderResult out;
    ASSERT_TRUE((*renderer)->render(frames, out));
    cv::cvtColor(out.slices[0], left, cv::COLOR_GRAY2BGR);
    cv::cvtColor(out.slices[1], right, cv::COLOR_GRAY2BGR);
    left_support = out.support[0];
    right_support = out.support[1];
  }

  nlohmann::json placement() const {
    std::ifstream in(shot().string() + ".json");
    return nlohmann::json::parse(in);
  }

  TempDir dir_{"omnicap-preview"};
  config::Rig rig_;
  fs::path rig_path_;
};

TEST_F(PreviewCli, WithoutADisplaySaysSoAndWritesNothing) {
  const auto r = run("", {});
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_NE(r.err.find("no display"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("xvfb-run"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(shot()));
  EXPECT_FALSE(fs::exists(set_dir()));
}

TEST_F(PreviewCli, StackedScreenshotIsTheRenderersPanoramaOfTheSetShownWithTheCoverageTint) {
  XvfbServer x;
  ASSERT_FALSE(x.display().empty()) << x.error();
  const auto r = run(x.display(), {"--mode", "stacked"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const cv::Mat screen = cv::imread(shot().string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(screen.empty());
  const nlohmann::json p = placement();
  EXPECT_EQ(p["mode"], "stacked");
  EXPECT_EQ(p["overlay"], true);
  EXPECT_EQ(p["window"]["width"], screen.cols);
  EXPECT_EQ(p["window"]["height"], screen.rows);

  cv::Mat left, right, left_support, right_support;
  render_saved_set(left, right, left_support, right_support);
  cv::Mat expected, support;
  cv::vconcat(left, right, expected);
  cv::vconcat(left_support, right_support, support);
  const nlohmann::json& pano = p["panorama"];
  EXPECT_EQ(pano["zoom"], 1.0);
  EXPECT_EQ(pano["image_width"], expected.cols);
  EXPECT_EQ(pano["image_height"], expected.rows);
  // At 1:1 from the top-left corner: as much of the image as the panorama area holds.
  const int w = std::min(pano["width"].get<int>(), expected.cols);
  const int h = std::min(pano["height"].get<int>(), expected.rows);
  ASSERT_GT(w, expected.cols / 2);
  ASSERT_EQ(h, expected.rows);
  const cv::Mat shown = screen(cv::Rect(pano["x"].get<int>(), pano["y"].get<int>(), w, h));

  // Not a blank image: the indoor scene has texture everywhere.
  cv::Scalar mean, stddev;
  cv::meanStdDev(shown, mean, stddev);
  EXPECT_GT(stddev[0], 20);
  std::size_t unsupported = 0, out_of_view = 0, wrong = 0;
  for (int y = 0; y < h; ++y) {
    for (int x0 = 0; x0 < w; ++x0) {
      const std::uint8_t s = support.at<std::uint8_t>(y, x0);
      unsupported += s == pipeline::kUnsupported ? 1 : 0;
      out_of_view += s == pipeline::kOutOfView ? 1 : 0;
      const cv::Vec3b want = test::with_overlay(expected.at<cv::Vec3b>(y, x0), s);
      const cv::Vec3b& got = shown.at<cv::Vec3b>(y, x0);
      if (got != want) {
        if (wrong < 5) {
          ADD_FAILURE() << "pixel (" << x0 << ", " << y << "): shown " << got << ", expected "
                        << want << " (support " << int(s) << ")";
        }
        ++wrong;
      }
    }
  }
  EXPECT_EQ(wrong, 0u) << "of " << w * h << " pixels";
  // The case the overlay exists for: some of the scene is nearer than stereo reaches.
  EXPECT_GT(unsupported, 100u);
  EXPECT_GT(static_cast<std::size_t>(w * h) - unsupported - out_of_view,
            static_cast<std::size_t>(w * h / 2));
}

TEST_F(PreviewCli, AnaglyphTakesRedFromTheLeftEyeAndGreenAndBlueFromTheRight) {
  XvfbServer x;
  ASSERT_FALSE(x.display().empty()) << x.error();
  const auto r = run(x.display(), {"--mode", "anaglyph", "--no-overlay", "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  // Drawn on demand: each new panorama, the HUD four times a second and the screenshot's
  // extra draw; a window redrawing in a loop would draw hundreds of frames a second here.
  const nlohmann::json figures = nlohmann::json::parse(r.out);
  const double seconds = figures["seconds"].get<double>();
  EXPECT_GT(figures["panoramas_shown"].get<int>(), 0);
  EXPECT_LE(figures["frames_drawn"].get<double>(),
            figures["panoramas_shown"].get<double>() + 4 * seconds + 3)
      << figures;
  const cv::Mat screen = cv::imread(shot().string(), cv::IMREAD_COLOR);
  const nlohmann::json p = placement();
  EXPECT_EQ(p["mode"], "anaglyph");
  EXPECT_EQ(p["overlay"], false);
  cv::Mat left, right, left_support, right_support;
  render_saved_set(left, right, left_support, right_support);
  const nlohmann::json& pano = p["panorama"];
  EXPECT_EQ(pano["image_height"], left.rows);
  const int w = std::min(pano["width"].get<int>(), left.cols);
  const cv::Mat shown = screen(cv::Rect(pano["x"].get<int>(), pano["y"].get<int>(), w, left.rows));
  std::size_t wrong = 0;
  std::size_t eyes_differ = 0;
  for (int y = 0; y < left.rows; ++y) {
    for (int x0 = 0; x0 < w; ++x0) {
      const cv::Vec3b l = left.at<cv::Vec3b>(y, x0);
      const cv::Vec3b rr = right.at<cv::Vec3b>(y, x0);
      const cv::Vec3b& got = shown.at<cv::Vec3b>(y, x0);
      if (got != cv::Vec3b(rr[0], rr[1], l[2])) ++wrong;
      if (l[2] != rr[1]) ++eyes_differ;
    }
  }
  EXPECT_EQ(wrong, 0u);
  EXPECT_GT(eyes_differ, static_cast<std::size_t>(w * left.rows / 10));  // a real stereo pair
}

}  // namespace
}  // namespace omnicap::test
