// omnicap preview against a running omnicapd (issue 10), both real processes: the daemon on a
// small sim rig publishing its preview into shared memory, the window under a real X server
// (Xvfb + Mesa). The screenshot's panorama is checked pixel for pixel against the daemon's own
// /snapshot.png (another path out of the daemon: HTTP and PNG); the sim's scene is static and
// noise-free, so every set's panorama is the same image, and the set the screenshot names is
// checked against the sets the daemon reported before and after. The channel, read by the test
// as well, holds the same panorama, and the overlay's tint follows its support masks.

#include <stdlib.h>
#include <sys/mman.h>
#include <sys/stat.h>

#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "daemon/daemon_support.h"
#include "omnicap/pipeline/omnistereo_renderer.h"
#include "omnicap/pipeline/preview_channel.h"
#include "preview/overlay_tint.h"
#include "support/xvfb.h"

namespace omnicap::test {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;
using namespace std::chrono_literals;

TEST(PreviewDaemon, ScreenshotIsTheDaemonsPanoramaOfTheSetItNamesAndPreviewOffIsSaid) {
  TempDir dir{"omnicap-preview-daemon"};
  ASSERT_TRUE(config::save_rig_file(small_rig(8, 128), dir.path() / "rig.yaml"));
  auto write_config = [&](const std::string& preview) {
    return dir.write("omnicapd.yaml",
                     "rig: rig.yaml\ncameras:\n  fps: 10\nrecording:\n  dir: takes\napi:\n"
                     "  address: 127.0.0.1:0\npreview:\n  scale: 0.5\n  rate_hz: 4\n" +
                         preview);
  };
  const fs::path cfg = write_config("");
  DaemonProcess d({"--config", cfg.string()});
  const int port = d.port();
  ASSERT_NE(port, 0) << d.log();
  const std::string api = "http://127.0.0.1:" + std::to_string(port);
  json s;
  ASSERT_TRUE(eventually(
      [&] {
        s = status_of(api);
        return s.is_object() && s["preview"]["renders"].get<int>() >= 2 &&
               s["preview"]["shm"].is_string();
      },
      30s))
      << s.dump() << d.log();
  const std::string shm = s["preview"]["shm"];
  // A failed assertion ends the test with the daemon SIGKILLed, which leaves its segment behind.
  struct UnlinkAtEnd {
    std::string name;
    ~UnlinkAtEnd() { ::shm_unlink(name.c_str()); }
  } unlink_at_end{shm};
  EXPECT_EQ(shm, "/omnicap-preview-" + std::to_string(port));
  EXPECT_GE(s["preview"]["frames_published"].get<int>(), 2);
  struct stat st {};
  ASSERT_EQ(::stat(("/dev/shm" + shm).c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0644u);  // readable by the operator's user
  const std::uint64_t before = s["preview"]["sequence"];

  XvfbServer x;
  ASSERT_FALSE(x.display().empty()) << x.error();
  x.open_windows_here();
  const fs::path shot = dir.path() / "shot.png";
  const auto r = omnicap({"preview", "--api", api, "--mode", "stacked", "--no-overlay", "--zoom",
                          "1", "--screenshot", shot.string(), "--after-seconds", "0.5", "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err << d.log();
  const json out = json::parse(r.out, nullptr, false);
  ASSERT_TRUE(out.is_object()) << r.out;
  const std::uint64_t after = status_of(api)["preview"]["sequence"];
  EXPECT_EQ(out["source"], "omnicapd");
  const std::uint64_t set = out["set"];
  EXPECT_GE(set, before);
  EXPECT_LE(set, after);
  // Capture to screen across the two processes (CLOCK_MONOTONIC is system-wide).
  EXPECT_GT(out["latency_ms"]["p50"].get<double>(), 0);
  EXPECT_LT(out["latency_ms"]["p50"].get<double>(), 10000);

  std::ifstream placement_file(shot.string() + ".json");
  const json p = json::parse(placement_file, nullptr, false);
  ASSERT_TRUE(p.is_object());
  EXPECT_EQ(p["set"], set);
  EXPECT_EQ(p["mode"], "stacked");
  EXPECT_EQ(p["overlay"], false);

  const HttpReply snap = http(port, "GET", "/snapshot.png");
  ASSERT_EQ(snap.status, 200) << snap.body;
  const std::vector<unsigned char> bytes(snap.body.begin(), snap.body.end());
  const cv::Mat expected = cv::imdecode(bytes, cv::IMREAD_COLOR);  // grey: three equal channels
  ASSERT_FALSE(expected.empty());
  const json& pano = p["panorama"];
  EXPECT_EQ(pano["zoom"], 1.0);
  EXPECT_EQ(pano["image_width"], expected.cols);
  EXPECT_EQ(pano["image_height"], expected.rows);
  const cv::Mat screen = cv::imread(shot.string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(screen.empty());
  // At 1:1 from the top-left corner: as much of the image as the panorama area holds.
  const int w = std::min(pano["width"].get<int>(), expected.cols);
  const int h = std::min(pano["height"].get<int>(), expected.rows);
  ASSERT_GT(w, expected.cols / 2);
  ASSERT_EQ(h, expected.rows);
  const cv::Mat shown = screen(cv::Rect(pano["x"].get<int>(), pano["y"].get<int>(), w, h));
  const cv::Mat want = expected(cv::Rect(0, 0, w, h));
  cv::Scalar mean, stddev;
  cv::meanStdDev(want, mean, stddev);
  EXPECT_GT(stddev[0], 10);  // the indoor scene, not a blank image
  cv::Mat diff;
  cv::absdiff(shown, want, diff);
  EXPECT_EQ(cv::countNonZero(diff.reshape(1)), 0) << "of " << w * h * 3 << " samples";

  // The channel, read here too, holds that very panorama; with the coverage overlay on, the
  // window tints it where the channel's support masks say (as in preview_cli_test.cpp).
  auto reader = pipeline::PreviewChannelReader::open(shm);
  ASSERT_TRUE(reader) << reader.error().message();
  pipeline::PreviewFrame frame;
  ASSERT_TRUE(
      eventually([&] { return (*reader)->read(frame) == pipeline::ChannelRead::fresh; }, 5s));
  cv::Mat channel_pano, support;
  cv::vconcat(frame.left, frame.right, channel_pano);
  cv::vconcat(frame.left_support, frame.right_support, support);
  ASSERT_EQ(channel_pano.size(), expected.size());
  cv::absdiff(channel_pano, expected, diff);
  EXPECT_EQ(cv::countNonZero(diff.reshape(1)), 0);
  const auto tinted = omnicap({"preview", "--api", api, "--mode", "stacked", "--zoom", "1",
                               "--screenshot", shot.string(), "--after-seconds", "0.2"});
  ASSERT_EQ(tinted.exit_code, 0) << tinted.err;
  const cv::Mat screen2 = cv::imread(shot.string(), cv::IMREAD_COLOR);
  const cv::Mat shown2 = screen2(cv::Rect(pano["x"].get<int>(), pano["y"].get<int>(), w, h));
  std::size_t unsupported = 0, out_of_view = 0, wrong = 0;
  for (int y = 0; y < h; ++y) {
    for (int x0 = 0; x0 < w; ++x0) {
      const std::uint8_t sup = support.at<std::uint8_t>(y, x0);
      unsupported += sup == pipeline::kUnsupported ? 1 : 0;
      out_of_view += sup == pipeline::kOutOfView ? 1 : 0;
      const cv::Vec3b px = test::with_overlay(expected.at<cv::Vec3b>(y, x0), sup);
      wrong += shown2.at<cv::Vec3b>(y, x0) == px ? 0 : 1;
    }
  }
  EXPECT_EQ(wrong, 0u) << "of " << w * h << " pixels";
  EXPECT_GT(unsupported + out_of_view, 100u);  // the overlay has something to show
  std::printf("overlay: %zu unsupported, %zu out of view of %d pixels\n", unsupported, out_of_view,
              w * h);

  // The preview turned off (SIGHUP): the segment goes, and omnicap preview says why.
  write_config("  enabled: false\n");
  d.signal(SIGHUP);
  ASSERT_TRUE(eventually([&] { return status_of(api)["preview"]["enabled"] == false; }, 10s))
      << d.log();
  EXPECT_NE(::stat(("/dev/shm" + shm).c_str(), &st), 0);
  EXPECT_EQ((*reader)->read(frame), pipeline::ChannelRead::replaced);  // closed for its readers
  const auto off = omnicap({"preview", "--api", api, "--seconds", "1"});
  EXPECT_EQ(off.exit_code, 1) << off.err;
  EXPECT_NE(off.err.find("has its preview off (preview.enabled: false"), std::string::npos)
      << off.err;
  d.signal(SIGTERM);
  EXPECT_EQ(d.wait(20s), 0) << d.log();
}

TEST(PreviewDaemon, WithoutADaemonNamesTheUrlAndConflictingOptionsAreRefused) {
  ::unsetenv("DISPLAY");  // the daemon is asked before any window opens
  const auto r = omnicap({"preview", "--api", "http://127.0.0.1:1", "--seconds", "1"});
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_NE(r.err.find("cannot reach omnicapd at http://127.0.0.1:1"), std::string::npos) << r.err;
  const auto both =
      omnicap({"preview", "--rig", "rig.yaml", "--scale", "0.5", "--api", "http://127.0.0.1:1"});
  EXPECT_EQ(both.exit_code, 2) << both.err;
  EXPECT_NE(both.err.find("--rig, --scale: only for the in-process preview"), std::string::npos)
      << both.err;
  // Waiting for drift checks is for a screenshot, and needs a check that runs.
  const auto no_shot = omnicap({"preview", "--after-drift-checks", "2", "--seconds", "1"});
  EXPECT_EQ(no_shot.exit_code, 2) << no_shot.err;
  EXPECT_NE(no_shot.err.find("--after-drift-checks: needs --screenshot"), std::string::npos)
      << no_shot.err;
  const auto no_check = omnicap(
      {"preview", "--screenshot", "x.png", "--after-drift-checks", "1", "--drift-interval", "0"});
  EXPECT_EQ(no_check.exit_code, 2) << no_check.err;
  EXPECT_NE(no_check.err.find("--after-drift-checks: the drift check is off"), std::string::npos)
      << no_check.err;
}

}  // namespace
}  // namespace omnicap::test
