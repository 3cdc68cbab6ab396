// The omnicap CLI against real fake cameras: `omnicap cameras --json [--features]` lists them as
// shared/spec/interfaces.md says, and `omnicap capture` runs a rig whose cameras are
// `source: {driver: aravis, device: ...}` through the capture core, refusing a bad feature with
// exit 2 and a message that names the camera and the feature.

#include <unistd.h>

#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <string>

#include <nlohmann/json.hpp>

#include "aravis/fake_camera.h"
#include "support/process.h"

namespace omnicap::test {
namespace {

using json = nlohmann::json;

class CliWithFakes : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!private_network_ready()) GTEST_SKIP() << private_network_problem();
    a_ = std::make_unique<FakeCamera>(test_address(1), "GV01");
    b_ = std::make_unique<FakeCamera>(test_address(2), "GV02");
    rig_ = std::string(std::getenv("TMPDIR") ? std::getenv("TMPDIR") : "/tmp") +
           "/omnicap-aravis-rig-" + std::to_string(::getpid()) + ".yaml";
    std::ofstream out(rig_);
    // One camera by serial, one by address.
    out << "rig: {name: two-fakes, radius_m: 0.2}\n"
           "cameras:\n"
           "  - id: cam00\n"
           "    alpha_deg: 0\n"
           "    source: {driver: aravis, device: GV01}\n"
           "    intrinsics: {width: 256, height: 256, fx: 200, fy: 200, cx: 127.5, cy: 127.5}\n"
           "  - id: cam01\n"
           "    alpha_deg: 180\n"
           "    source: {driver: aravis, device: \""
        << test_address(2)
        << "\"}\n"
           "    intrinsics: {width: 256, height: 256, fx: 200, fy: 200, cx: 127.5, cy: 127.5}\n";
  }
  void TearDown() override {
    if (!rig_.empty()) std::remove(rig_.c_str());
  }

  std::unique_ptr<FakeCamera> a_;
  std::unique_ptr<FakeCamera> b_;
  std::string rig_;
};

TEST_F(CliWithFakes, CamerasJsonListsEveryFakeWithItsFields) {
  const ProcessResult r = run_process(OMNICAP_CLI_PATH, {"cameras", "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json j = json::parse(r.out);
  ASSERT_EQ(j.at("cameras").size(), 2u) << r.out;
  const json& first = j["cameras"][0];
  EXPECT_EQ(first.at("id"), "Aravis-Fake-GV01");
  EXPECT_EQ(first.at("model"), "Fake");
  EXPECT_EQ(first.at("serial"), "GV01");
  EXPECT_EQ(first.at("address"), test_address(1));
  EXPECT_EQ(first.at("interface"), "GigEVision");
  EXPECT_EQ(j["cameras"][1].at("address"), test_address(2));
  EXPECT_FALSE(first.contains("features"));
}

TEST_F(CliWithFakes, CamerasFeaturesReportsValuesAndWhatIsNotAvailable) {
  const ProcessResult r = run_process(OMNICAP_CLI_PATH, {"cameras", "--json", "--features"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json j = json::parse(r.out);
  ASSERT_EQ(j.at("cameras").size(), 2u);
  bool width = false;
  bool ptp = false;
  for (const json& f : j["cameras"][0].at("features")) {
    if (f.at("name") == "Width") {
      width = true;
      EXPECT_TRUE(f.at("available").get<bool>());
      EXPECT_EQ(f.at("access"), "RW");
      EXPECT_EQ(f.at("range"), "[1, 2048]");
    }
    if (f.at("name") == "PtpEnable") {
      ptp = true;
      EXPECT_FALSE(f.at("available").get<bool>());  // the fake has no PTP
    }
  }
  EXPECT_TRUE(width);
  EXPECT_TRUE(ptp);
}

TEST_F(CliWithFakes, CaptureRunsARigOfAravisCamerasIntoSets) {
  const ProcessResult r = run_process(
      OMNICAP_CLI_PATH,
      {"capture", "--rig", rig_, "--seconds", "2", "--fps", "20", "--json", "--width", "256",
       "--height", "256", "--tolerance-ms", "12", "--feature", "TestRegister=7", "--shared-clock"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json j = json::parse(r.out);
  // The fakes stamp the host's wall clock, as --shared-clock declared.
  EXPECT_EQ(j.at("clock").at("shared"), true) << r.out;
  EXPECT_EQ(j.at("clock").at("unlocked").size(), 0U) << r.out;
  // A fake begins to send when its process next polls the acquisition register: on a busy
  // machine one began 200 ms (4 sets) after the other, a late start the sets count as missing.
  EXPECT_GE(j.at("sets_complete").get<int>(), 30) << r.out;
  EXPECT_LE(j.at("sets_incomplete").get<int>(), 6) << r.out;
  int missing = 0;
  constexpr int kLossShareOnALoadedMachine = 10;
  ASSERT_EQ(j.at("cameras").size(), 2u);
  for (const json& c : j["cameras"]) {
    missing += c.at("missing_in_sets").get<int>();
    EXPECT_GE(c.at("frames").get<int>(), 33) << c.dump();
    // Every loss is named: a dropped frame is a gap in the camera's block ids or a ring
    // overflow, and two cameras at 20 fps never overflow the ring. The fake (a process of its
    // own) can lose a frame when the receiving thread is not scheduled in time (seen in CI: 1
    // of 39); a tenth is a stream that works, as in AravisCamera's wrap test.
    EXPECT_EQ(c.at("overflow").get<int>(), 0) << c.dump();
    EXPECT_EQ(c.at("dropped").get<int>(), c.at("id_gaps").get<int>()) << c.dump();
    EXPECT_LE(c.at("dropped").get<int>(), c.at("frames").get<int>() / kLossShareOnALoadedMachine)
        << c.dump();
  }
  EXPECT_GE(missing, j.at("sets_incomplete").get<int>()) << "an incomplete set lacks a camera";
  EXPECT_EQ(j["cameras"][0].at("id"), "Aravis-Fake-GV01");
  EXPECT_EQ(j["cameras"][1].at("id"), "Aravis-Fake-GV02");
}

TEST_F(CliWithFakes, CaptureRefusesABadFeatureNamingTheCameraAndTheFeature) {
  const ProcessResult r =
      run_process(OMNICAP_CLI_PATH, {"capture", "--rig", rig_, "--seconds", "1", "--width", "256",
                                     "--height", "256", "--feature", "GainRaw=99"});
  EXPECT_EQ(r.exit_code, 2) << r.out << r.err;
  EXPECT_NE(r.err.find("aravis:Aravis-Fake-GV01: feature 'GainRaw'"), std::string::npos) << r.err;
}

// The rig file's own GenICam features (source.features) reach that camera only: a value out of
// range on cam01 is refused naming cam01's device and the feature, while the same rig with a
// good value captures.
TEST_F(CliWithFakes, RigFileFeaturesAreSetOnTheirCamera) {
  auto write_rig = [&](const std::string& gain) {
    std::ofstream(rig_) << "rig: {name: two-fakes, radius_m: 0.2}\n"
                           "cameras:\n"
                           "  - id: cam00\n"
                           "    alpha_deg: 0\n"
                           "    source: {driver: aravis, device: GV01}\n"
                           "    intrinsics: {width: 256, height: 256, fx: 200, fy: 200, cx: 127.5, "
                           "cy: 127.5}\n"
                           "  - id: cam01\n"
                           "    alpha_deg: 180\n"
                           "    source: {driver: aravis, device: GV02, features: {TestRegister: 7, "
                           "GainRaw: "
                        << gain
                        << "}}\n"
                           "    intrinsics: {width: 256, height: 256, fx: 200, fy: 200, cx: 127.5, "
                           "cy: 127.5}\n";
  };
  write_rig("99");
  const ProcessResult bad = run_process(
      OMNICAP_CLI_PATH,
      {"capture", "--rig", rig_, "--seconds", "1", "--width", "256", "--height", "256"});
  EXPECT_EQ(bad.exit_code, 2) << bad.out << bad.err;
  EXPECT_NE(bad.err.find("aravis:Aravis-Fake-GV02: feature 'GainRaw'"), std::string::npos)
      << bad.err;
  write_rig("2");
  const ProcessResult good = run_process(
      OMNICAP_CLI_PATH, {"capture", "--rig", rig_, "--seconds", "1", "--fps", "20", "--json",
                         "--width", "256", "--height", "256", "--tolerance-ms", "12"});
  ASSERT_EQ(good.exit_code, 0) << good.err;
  EXPECT_GE(json::parse(good.out).at("sets_complete").get<int>(), 10) << good.out;
}

TEST_F(CliWithFakes, CaptureNamesARigCameraWhoseDeviceIsNotConnected) {
  std::ofstream(rig_) << "rig: {name: missing, radius_m: 0.2}\n"
                         "cameras:\n"
                         "  - id: cam00\n"
                         "    alpha_deg: 0\n"
                         "    source: {driver: aravis, device: GV77}\n"
                         "    intrinsics: {width: 256, height: 256, fx: 200, fy: 200, cx: 127.5, "
                         "cy: 127.5}\n";
  const ProcessResult r =
      run_process(OMNICAP_CLI_PATH, {"capture", "--rig", rig_, "--seconds", "1"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(
      r.err.find("cameras[0] (cam00): aravis:GV77: no camera with this id, serial or address"),
      std::string::npos)
      << r.err;
  EXPECT_NE(r.err.find("Aravis-Fake-GV01"), std::string::npos) << r.err;  // what was found
}

}  // namespace
}  // namespace omnicap::test
