// The drift check in the real omnicapd (issue 26, point 5): the sim knocks one camera a few
// seconds into the stream (docs/sim-format.md, fault `knock`); before, /status says nothing is
// wrong; after, within a few checks, /status, /metrics and the journal (its log) name that
// camera, and only that one.

#include <gtest/gtest.h>

#include <csignal>
#include <fstream>
#include <iterator>
#include <string>

#include "daemon_support.h"

namespace omnicap::test {
namespace {

using json = nlohmann::json;
using namespace std::chrono_literals;

TEST(DaemonDrift, ACameraKnockedOnSetIsNamedInStatusMetricsAndTheLog) {
  TempDir dir;
  const std::string rig = small_rig_file(dir, 16, 512);
  // cam03 is pitched by 1 degree at its 60th exposure (6 s at 10 fps): 5 px at f = 305 px.
  {
    std::ofstream sim(dir.path() / "sim.yaml");
    sim << "cameras:\n  cam03:\n    faults:\n      - { at_frame: 60, kind: knock, pitch_deg: 1 }\n";
    std::ofstream conf(dir.path() / "omnicapd.yaml");
    conf << "rig: " << rig << "\nsim: sim.yaml\nscene: " << OMNICAP_SOURCE_DIR
         << "/config/scenes/textured.yaml\ncameras: { fps: 10 }\npreview: { enabled: false }\n"
         << "drift: { interval_s: 1, threshold_px: 1 }\napi: { address: 127.0.0.1:0 }\n"
         << "recording: { dir: takes }\n";
  }
  DaemonProcess daemon({"--config", (dir.path() / "omnicapd.yaml").string()});
  const int port = daemon.port();
  ASSERT_GT(port, 0) << daemon.log();
  json drift;
  const auto checked = [&](const std::function<bool(const json&)>& done) {
    return eventually(
        [&] {
          drift = http(port, "GET", "/status").json()["drift"];
          return drift.is_object() && done(drift);
        },
        30s);
  };
  // Before the knock: checks run and find every pair within the threshold.
  ASSERT_TRUE(checked([](const json& d) { return d["checks"].get<int>() >= 1; }))
      << drift.dump() << daemon.log();
  EXPECT_TRUE(drift["enabled"].get<bool>());
  EXPECT_EQ(drift["interval_s"], 1.0);
  EXPECT_EQ(drift["pairs"].size(), 16u) << drift.dump();
  EXPECT_TRUE(drift["suspects"].empty()) << drift.dump();
  EXPECT_TRUE(drift["warnings"].empty()) << drift.dump();
  EXPECT_NE(drift["summary"].get<std::string>().find("16 pairs within 1.0 px"), std::string::npos)
      << drift.dump();
  for (const auto& p : drift["pairs"]) {
    ASSERT_FALSE(p["vertical_residual_px"].is_null()) << drift.dump();
    EXPECT_LT(p["vertical_residual_px"].get<double>(), 0.5) << p.dump();
  }
  // After it: cam03 named, between cam02 and cam04.
  ASSERT_TRUE(checked([](const json& d) { return !d["suspects"].empty(); }))
      << drift.dump() << daemon.log();
  EXPECT_EQ(drift["suspects"], json::array({"cam03"})) << drift.dump();
  ASSERT_EQ(drift["warnings"].size(), 1u) << drift.dump();
  const std::string warning = drift["warnings"][0].get<std::string>();
  EXPECT_NE(warning.find("cam03 looks moved"), std::string::npos) << warning;
  EXPECT_NE(warning.find("cam02"), std::string::npos) << warning;
  EXPECT_NE(warning.find("cam04"), std::string::npos) << warning;

  const std::string metrics = http(port, "GET", "/metrics").body;
  EXPECT_NE(metrics.find("omnicap_drift_camera_moved{camera=\"cam03\"} 1"), std::string::npos)
      << metrics;
  EXPECT_NE(metrics.find("omnicap_drift_camera_moved{camera=\"cam02\"} 0"), std::string::npos);
  EXPECT_NE(metrics.find("omnicap_drift_vertical_residual_pixels{a=\"cam02\",b=\"cam03\"}"),
            std::string::npos);
  EXPECT_NE(metrics.find("# TYPE omnicap_drift_checks_total counter"), std::string::npos);
  EXPECT_TRUE(eventually(
      [&] { return daemon.log().find("drift: cam03 looks moved") != std::string::npos; }, 5s))
      << daemon.log();

  // The check is the daemon's own business: the sets went on, none lost to it.
  const json status = http(port, "GET", "/status").json();
  EXPECT_EQ(status["sets"]["incomplete"], 0) << status.dump();

  // Turned off by a reload (SIGHUP), at once.
  {
    std::ifstream in(dir.path() / "omnicapd.yaml");
    std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    text.replace(text.find("drift: {"), 8, "drift: { enabled: false,");
    std::ofstream(dir.path() / "omnicapd.yaml") << text;
  }
  daemon.signal(SIGHUP);
  ASSERT_TRUE(checked([](const json& d) { return !d["enabled"].get<bool>(); }))
      << drift.dump() << daemon.log();
  EXPECT_EQ(drift["checks"], 0);
  EXPECT_TRUE(drift["suspects"].empty());
  EXPECT_EQ(drift["summary"], "drift check: off (drift.enabled: false)");
  daemon.signal(SIGTERM);
  EXPECT_EQ(daemon.wait(30s), 0) << daemon.log();
}

}  // namespace
}  // namespace omnicap::test
