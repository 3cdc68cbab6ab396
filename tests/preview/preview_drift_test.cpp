// The drift check in the live preview's HUD (issue 26, point 5), both ways the preview runs:
// in-process (`omnicap preview --rig`, the check on its own thread beside the renderer) and
// against omnicapd (`omnicap preview --api`, the HUD from /status). The sim knocks cam05 a
// second or two into the stream (docs/sim-format.md, fault `knock`); the screenshot's record of
// the HUD (FILE.json "hud") must name it, and the drift line must say the check ran.

#include <stdlib.h>
#include <sys/mman.h>

#include <csignal>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "daemon/daemon_support.h"
#include "support/xvfb.h"

namespace omnicap::test {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;
using namespace std::chrono_literals;

class PreviewDrift : public ::testing::Test {
 protected:
  void SetUp() override {
    // 16 cameras of 512 px (the drift check's matches need a ring this fine; coarse rings leave
    // pairs unchecked: docs/calibration.md). cam05 pitched by 1 degree at its 15th exposure.
    rig_ = small_rig_file(dir_, 16, 512);
    std::ofstream(dir_.path() / "sim.yaml")
        << "cameras:\n  cam05:\n    faults:\n      - { at_frame: 15, kind: knock, pitch_deg: 1 }\n";
    ASSERT_FALSE(x_.display().empty()) << x_.error();
    x_.open_windows_here();
  }

  /// The HUD as the screenshot's FILE.json recorded it.
  json hud_of(const fs::path& shot) const {
    std::ifstream in(shot.string() + ".json");
    return json::parse(in, nullptr, false)["hud"];
  }

  static void expect_cam05_named(const json& hud) {
    ASSERT_TRUE(hud.is_object());
    bool named = false;
    for (const auto& w : hud["warnings"]) {
      const std::string text = w.get<std::string>();
      if (text.find("cam05 looks moved") != std::string::npos) named = true;
      EXPECT_EQ(text.find("cam04 looks moved"), std::string::npos) << text;
      EXPECT_EQ(text.find("cam06 looks moved"), std::string::npos) << text;
    }
    EXPECT_TRUE(named) << hud.dump();
    EXPECT_NE(hud["drift"].get<std::string>().find("pairs over 1.0 px"), std::string::npos)
        << hud.dump();
  }

  TempDir dir_{"omnicap-preview-drift"};
  XvfbServer x_;
  std::string rig_;
};

TEST_F(PreviewDrift, InProcessTheHudNamesTheKnockedCamera) {
  const fs::path shot = dir_.path() / "shot.png";
  // The third check begins 3 s or more into the stream, on a set after the knock at 1.5 s,
  // however late a loaded machine runs the checks (they run one after the other).
  const std::string scene = std::string(OMNICAP_SOURCE_DIR) + "/config/scenes/textured.yaml";
  const std::string sim = (dir_.path() / "sim.yaml").string();
  std::vector<std::string> args = {"preview", "--rig", rig_, "--sim",   sim,   "--scene",
                                   scene,     "--fps", "10", "--scale", "0.25"};
  args.insert(args.end(), {"--threads", "1", "--drift-interval", "1", "--screenshot", shot.string(),
                           "--after-seconds", "3", "--after-drift-checks", "3"});
  const auto r = omnicap(args);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  expect_cam05_named(hud_of(shot));
}

// The daemon's check of the first set after the knock: one check took 22 s with two busy loops and
// two builds beside the test.
constexpr auto kDriftWait = 120s;

TEST_F(PreviewDrift, AgainstOmnicapdTheHudShowsTheDaemonsCheck) {
  std::ofstream(dir_.path() / "omnicapd.yaml")
      << "rig: " << rig_ << "\nsim: sim.yaml\nscene: " << OMNICAP_SOURCE_DIR
      << "/config/scenes/textured.yaml\ncameras: { fps: 10 }\n"
      << "preview: { scale: 0.25, rate_hz: 2 }\ndrift: { interval_s: 1 }\n"
      << "api: { address: 127.0.0.1:0 }\nrecording: { dir: takes }\n";
  DaemonProcess d({"--config", (dir_.path() / "omnicapd.yaml").string()});
  const int port = d.port();
  ASSERT_GT(port, 0) << d.log();
  const std::string api = "http://127.0.0.1:" + std::to_string(port);
  json s;
  ASSERT_TRUE(eventually(
      [&] {
        s = status_of(api);
        return s.is_object() && !s["drift"]["suspects"].empty() &&
               s["preview"]["renders"].get<int>() >= 1;
      },
      kDriftWait))
      << s.dump() << d.log();
  // A failed assertion ends the test with the daemon SIGKILLed, which leaves its segment behind.
  struct UnlinkAtEnd {
    std::string name;
    ~UnlinkAtEnd() { ::shm_unlink(name.c_str()); }
  } unlink_at_end{s["preview"]["shm"].is_string() ? s["preview"]["shm"].get<std::string>() : ""};
  const fs::path shot = dir_.path() / "shot.png";
  const auto r =
      omnicap({"preview", "--api", api, "--screenshot", shot.string(), "--after-seconds", "1"});
  ASSERT_EQ(r.exit_code, 0) << r.err << d.log();
  expect_cam05_named(hud_of(shot));
  d.signal(SIGTERM);
  EXPECT_EQ(d.wait(30s), 0) << d.log();
}

}  // namespace
}  // namespace omnicap::test
