// The real omnicapd on a rig of fake GigE Vision cameras (arv-fake-gv-camera-0.8 over UDP, in
// this test process's private network namespace: tests/aravis/fake_camera.h), driven through
// the CLI: it streams them, sets a GenICam feature live, records a take that verifies, and
// finalizes it on SIGTERM. A binary of its own (test_daemon_aravis, CTest names daemon/...):
// the namespace would hide the host's addresses from the remote-client test of test_daemon.

#include <gtest/gtest.h>

#include <chrono>
#include <csignal>
#include <cstddef>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>

#include <fmt/format.h>

#include "aravis/fake_camera.h"
#include "daemon/daemon_support.h"
#include "omnicap/drivers/aravis/aravis_driver.h"
#include "support/xvfb.h"

namespace omnicap::test {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;
using namespace std::chrono_literals;

TEST(DaemonAravis, StreamsSetsAFeatureAndRecordsFakeGigECameras) {
  if (!private_network_ready()) GTEST_SKIP() << private_network_problem();
  FakeCamera a(test_address(1), "GV01");
  FakeCamera b(test_address(2), "GV02");
  TempDir dir;
  dir.write("rig.yaml",
            "rig: {name: two-fakes, radius_m: 0.2}\n"
            "cameras:\n"
            "  - id: cam00\n"
            "    alpha_deg: 0\n"
            "    source: {driver: aravis, device: GV01}\n"
            "    intrinsics: {width: 256, height: 256, fx: 200, fy: 200, cx: 127.5, cy: 127.5}\n"
            "  - id: cam01\n"
            "    alpha_deg: 180\n"
            "    source: {driver: aravis, device: GV02}\n"
            "    intrinsics: {width: 256, height: 256, fx: 200, fy: 200, cx: 127.5, cy: 127.5}\n");
  auto config = [&](const std::string& features) {
    return dir.write("omnicapd.yaml",
                     "rig: rig.yaml\n"
                     "cameras:\n"
                     "  fps: 20\n"
                     "  width: 256\n"
                     "  height: 256\n"
                     "  features: " +
                         features +
                         "\n"
                         "recording: {dir: takes}\n"
                         "api: {address: \"127.0.0.1:0\"}\n");
  };
  const fs::path cfg = config("[{name: TestRegister, value: 7}]");
  NotifySocket notify(dir.path() / "notify.sock");
  DaemonProcess d({"--config", cfg.string()}, {"NOTIFY_SOCKET=" + notify.path()});
  ASSERT_TRUE(notify.wait_for("READY=1", 30s)) << d.log();
  const std::string api = d.api();

  json s;
  ASSERT_TRUE(eventually(
      [&] {
        s = status_of(api);
        return s.is_object() && s["cameras"][1]["fps"].get<double>() > 15;
      },
      10s))
      << s.dump() << d.log();
  for (const json& c : s["cameras"]) {
    EXPECT_EQ(c["driver"], "aravis") << c.dump();
    EXPECT_EQ(c["state"], "streaming") << c.dump();
  }

  // The feature of the config is set; the API sets another value live and reads it back.
  const auto set = omnicap({"set", "cam01", "TestRegister", "9", "--api", api});
  EXPECT_EQ(set.exit_code, 0) << set.err;
  EXPECT_EQ(set.out, "cam01: TestRegister = 9\n");
  const auto bad = omnicap({"set", "cam01", "NoSuchFeature", "1", "--api", api});
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.err.find("(422)"), std::string::npos) << bad.err;
  EXPECT_NE(bad.err.find("NoSuchFeature"), std::string::npos) << bad.err;

  // SIGHUP sets the config's features again; one the camera refuses is said, and it streams on.
  config("[{camera: cam00, name: TestRegister, value: 5}]");
  d.signal(SIGHUP);
  EXPECT_TRUE(eventually(
      [&] {
        return d.log().find("SIGHUP: reloaded cameras.features (1 set)") != std::string::npos;
      },
      5s))
      << d.log();
  config("[{camera: cam00, name: NoSuchFeature, value: 5}]");
  d.signal(SIGHUP);
  EXPECT_TRUE(eventually(
      [&] { return d.log().find("SIGHUP: cameras.features[0]: ") != std::string::npos; }, 5s))
      << d.log();
  EXPECT_EQ(status_of(api)["state"], "streaming");

  ASSERT_EQ(omnicap({"record", "start", "gige", "--api", api}).exit_code, 0);
  ASSERT_TRUE(eventually(
      [&] {
        const json t = status_of(api)["recorder"]["take"];
        return t.is_object() && t["sets_written"].get<int>() >= 20;
      },
      10s));
  d.signal(SIGTERM);
  EXPECT_EQ(d.wait(30s), 0) << d.log();
  EXPECT_TRUE(notify.wait_for("STOPPING=1", 1s));
  const auto v = omnicap({"take", "verify", (dir.path() / "takes" / "gige").string(), "--json"});
  const json j = json::parse(v.out, nullptr, false);
  EXPECT_EQ(j["ok"], true) << v.out << v.err;
  EXPECT_EQ(j["cameras"], 2);
  EXPECT_GE(j["sets"].get<int>(), 20);
}

// A GigE camera whose receive buffer the host cut is warned of in the journal when the cameras
// start, naming it (docs/daemon.md): 2048 x 2048 fakes at 5 fps want two frames, 8 MiB.
TEST(DaemonAravis, WarnsOfAReceiveBufferTheHostCutWhenTheCamerasStart) {
  if (!private_network_ready()) GTEST_SKIP() << private_network_problem();
  const std::size_t rmem_max = drivers::aravis::host_rmem_max();
  if (rmem_max == 0 || rmem_max >= drivers::aravis::automatic_socket_buffer_bytes(2048 * 2048, 5)) {
    GTEST_SKIP() << "net.core.rmem_max is " << rmem_max << ": the host grants the whole buffer";
  }
  FakeCamera a(test_address(1), "GV01");
  TempDir dir;
  dir.write("rig.yaml",
            "rig: {name: one-fake, radius_m: 0.2}\n"
            "cameras:\n"
            "  - id: cam00\n"
            "    alpha_deg: 0\n"
            "    source: {driver: aravis, device: GV01}\n"
            "    intrinsics: {width: 2048, height: 2048, fx: 1600, fy: 1600, cx: 1023.5, cy: "
            "1023.5}\n");
  const fs::path cfg = dir.write("omnicapd.yaml",
                                 "rig: rig.yaml\n"
                                 "cameras: {fps: 5, width: 2048, height: 2048}\n"
                                 "preview: {enabled: false}\n"
                                 "drift: {enabled: false}\n"
                                 "recording: {dir: takes}\n"
                                 "api: {address: \"127.0.0.1:0\"}\n");
  DaemonProcess d({"--config", cfg.string()});
  const std::string warning = fmt::format(
      "[warning] cam00: the GigE receive buffer is {:.2f} MiB, the host's net.core.rmem_max, of "
      "the 8.00 MiB it wants",
      static_cast<double>(rmem_max) / (1 << 20));
  EXPECT_TRUE(eventually([&] { return d.log().find(warning) != std::string::npos; }, 30s))
      << warning << "\n"
      << d.log();
  d.signal(SIGTERM);
  EXPECT_EQ(d.wait(30s), 0) << d.log();
}

/// A rig file of `n` emulators (EMU01.. on 127.0.0.2..) and a daemon config with PTP and the
/// action trigger, waiting `lock_timeout_s` for the lock.
std::string write_ptp_rig(TempDir& dir, int n, double lock_timeout_s) {
  std::string rig = "rig: {name: emulators, radius_m: 0.2}\ncameras:\n";
  for (int i = 0; i < n; ++i) {
    rig += "  - id: cam0" + std::to_string(i) + "\n    alpha_deg: " + std::to_string(180 * i) +
           "\n    source: {driver: aravis, device: EMU0" + std::to_string(i + 1) +
           "}\n    intrinsics: {width: 256, height: 256, fx: 200, fy: 200, cx: 127.5, cy: 127.5}\n";
  }
  dir.write("rig.yaml", rig);
  return dir
      .write("omnicapd.yaml",
             "rig: rig.yaml\n"
             "cameras: {fps: 10, width: 256, height: 256, ptp: true, trigger: action, "
             "ptp_lock_timeout_s: " +
                 std::to_string(lock_timeout_s) +
                 "}\n"
                 "preview: {scale: 0.25, rate_hz: 1}\n"
                 "drift: {enabled: false}\n"
                 "recording: {dir: takes}\n"
                 "api: {address: \"127.0.0.1:0\"}\n")
      .string();
}

// omnicapd on PTP with the action trigger: the status, the metrics and the log say whether the
// rig is one clock and which camera is not locked.
TEST(DaemonAravis, OnPtpTheStatusAndMetricsSayWhetherTheRigIsOneClock) {
  if (!private_network_ready()) GTEST_SKIP() << private_network_problem();
  EmulatedCamera a(test_address(1), "EMU01", {"--width", "256", "--height", "256", "--fps", "10"});
  EmulatedCamera b(test_address(2), "EMU02",
                   {"--width", "256", "--height", "256", "--fps", "10", "--ptp", "never"});
  TempDir dir;
  const std::string cfg = write_ptp_rig(dir, 2, 5);
  NotifySocket notify(dir.path() / "notify.sock");
  DaemonProcess d({"--config", cfg}, {"NOTIFY_SOCKET=" + notify.path()});
  ASSERT_TRUE(notify.wait_for("READY=1", 30s)) << d.log();
  const std::string api = d.api();
  const json s = status_of(api);
  ASSERT_TRUE(s.is_object()) << d.log();
  EXPECT_EQ(s["state"], "streaming") << s.dump();
  EXPECT_EQ(s["clock"]["shared"], false) << s["clock"].dump();
  EXPECT_EQ(s["clock"]["ptp"], true);
  EXPECT_EQ(s["clock"]["unlocked"], json::array({"cam01"}));
  EXPECT_NE(s["clock"]["why"].get<std::string>().find("PtpStatus Listening after"),
            std::string::npos)
      << s["clock"].dump();
  const HttpReply m = http(d.port(), "GET", "/metrics");
  EXPECT_NE(m.body.find("omnicap_clock_shared 0"), std::string::npos) << m.body;
  EXPECT_NE(m.body.find("omnicap_camera_clock_shared{camera=\"cam00\"} 1"), std::string::npos);
  EXPECT_NE(m.body.find("omnicap_camera_clock_shared{camera=\"cam01\"} 0"), std::string::npos);
  EXPECT_NE(d.log().find("the rig is not on one clock: omnicap-GVEmulator-EMU02"),
            std::string::npos)
      << d.log();
  // The preview's HUD warns, from the daemon's status.
  XvfbServer x;
  ASSERT_FALSE(x.display().empty()) << x.error();
  x.open_windows_here();
  const fs::path shot = dir.path() / "shot.png";
  const auto r =
      omnicap({"preview", "--api", api, "--screenshot", shot.string(), "--after-seconds", "1"});
  ASSERT_EQ(r.exit_code, 0) << r.err << d.log();
  std::ifstream hud_file(shot.string() + ".json");
  const json hud = json::parse(hud_file, nullptr, false)["hud"];
  bool warned = false;
  for (const auto& w : hud["warnings"]) {
    warned = warned || w.get<std::string>().find(
                           "not on one clock (per-camera timing): "
                           "cam01") != std::string::npos;
  }
  EXPECT_TRUE(warned) << hud.dump();
  d.signal(SIGTERM);
  EXPECT_EQ(d.wait(30s), 0) << d.log();
}

// A stop while the start waits for a camera that never locks ends the wait at once: the daemon
// exits as soon as it is told, not after the lock timeout.
TEST(DaemonAravis, SigtermDuringThePtpLockWaitExitsAtOnce) {
  if (!private_network_ready()) GTEST_SKIP() << private_network_problem();
  EmulatedCamera a(test_address(1), "EMU01",
                   {"--width", "256", "--height", "256", "--fps", "10", "--ptp", "never"});
  TempDir dir;
  const std::string cfg = write_ptp_rig(dir, 1, 60);
  DaemonProcess d({"--config", cfg});
  const std::string api = d.api();
  // Starting: the camera is configured and the wait for its lock has begun.
  ASSERT_TRUE(eventually(
      [&] {
        const json s = status_of(api);
        return s.is_object() && s["state"] == "starting";
      },
      10s))
      << d.log();
  std::this_thread::sleep_for(2s);  // well into the 60 s wait
  const auto signalled = std::chrono::steady_clock::now();
  d.signal(SIGTERM);
  EXPECT_EQ(d.wait(30s), 0) << d.log();
  const double took_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - signalled).count();
  EXPECT_LT(took_s, 2.0) << d.log();
  EXPECT_EQ(d.log().find("fault"), std::string::npos) << "a stop, not a fault: " << d.log();
}

}  // namespace
}  // namespace omnicap::test
