// The omnicap CLI against real fake cameras: `omnicap cameras --json [--features]` lists them as
// shared/spec/interfaces.md says, and `omnicap capture` runs a rig whose cameras are
// `source: {driver: aravis, device: ...}` through the capture core, refusing a bad feature with
// exit 2 and a message that names the camera and the feature.

#include <unistd.h>

#include <gtest/gtest.h>

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "aravis/fake_camera.h"
#include "omnicap/drivers/aravis/aravis_driver.h"
#include "omnicap/record/take.h"
#include "support/process.h"

namespace omnicap::test {
namespace {

using json = nlohmann::json;
using drivers::aravis::automatic_socket_buffer_bytes;
using drivers::aravis::host_rmem_max;

constexpr std::size_t kMiB = std::size_t{1} << 20;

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
  // Two 64 KiB frames want the least receive buffer, 1 MiB: a host that grants it hears nothing.
  if (host_rmem_max() >= automatic_socket_buffer_bytes(256 * 256, 20)) {
    EXPECT_EQ(r.err.find("receive buffer"), std::string::npos) << r.err;
  }
}

TEST_F(CliWithFakes, CaptureWarnsOfAReceiveBufferTheHostCut) {
  // 2048 x 2048 Mono8 at 5 fps: the receive buffer wants two frames, 8 MiB (a tenth of a second
  // is less than one frame), more than this host's net.core.rmem_max grants.
  const std::size_t wanted = automatic_socket_buffer_bytes(2048 * 2048, 5);
  ASSERT_EQ(wanted, 8 * kMiB);
  const std::size_t rmem_max = host_rmem_max();
  if (rmem_max == 0 || rmem_max >= wanted) {
    GTEST_SKIP() << "net.core.rmem_max is " << rmem_max << ": the host grants the whole buffer";
  }
  const ProcessResult r =
      run_process(OMNICAP_CLI_PATH, {"capture", "--rig", rig_, "--seconds", "1", "--fps", "5",
                                     "--width", "2048", "--height", "2048", "--shared-clock"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  for (const char* id : {"cam00", "cam01"}) {
    const std::string expected = fmt::format(
        "capture: warning: {}: the GigE receive buffer is {:.2f} MiB, the host's "
        "net.core.rmem_max, of the 8.00 MiB it wants",
        id, static_cast<double>(rmem_max) / kMiB);
    EXPECT_NE(r.err.find(expected), std::string::npos) << expected << "\n" << r.err;
  }
  EXPECT_NE(r.err.find("sysctl -w net.core.rmem_max=8388608"), std::string::npos) << r.err;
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

/// Three of our GigE Vision emulators (tests/support/gv_emulator), their clocks milliseconds
/// apart, in a rig file whose third camera gets `third_camera` ("ActionGroupKey: 9").
class CliWithEmulators : public ::testing::Test {
 protected:
  void start(const std::vector<std::string>& third_options, const std::string& third_features) {
    if (!private_network_ready()) GTEST_SKIP() << private_network_problem();
    rig_ = std::string(std::getenv("TMPDIR") ? std::getenv("TMPDIR") : "/tmp") +
           "/omnicap-emulator-rig-" + std::to_string(::getpid()) + ".yaml";
    std::ofstream out(rig_);
    out << "rig: {name: three-emulators, radius_m: 0.2}\ncameras:\n";
    for (int i = 0; i < 3; ++i) {
      std::vector<std::string> options = {
          "--width", "256", "--height",          "256",
          "--fps",   "10",  "--clock-offset-ms", std::to_string(2 * i - 2)};
      if (i == 2) options.insert(options.end(), third_options.begin(), third_options.end());
      const std::string serial = "EMU0" + std::to_string(i + 1);
      emulators_.push_back(std::make_unique<EmulatedCamera>(test_address(i + 1), serial, options));
      out << "  - id: cam0" << i << "\n    alpha_deg: " << 120 * i
          << "\n    source: {driver: aravis, device: " << serial
          << (i == 2 ? third_features : std::string()) << "}\n"
          << "    intrinsics: {width: 256, height: 256, fx: 200, fy: 200, cx: 127.5, cy: 127.5}\n";
    }
  }
  void TearDown() override {
    if (!rig_.empty()) std::remove(rig_.c_str());
  }
  [[nodiscard]] std::vector<std::string> capture_args(std::vector<std::string> more) const {
    // A lead of most of a period at 10 fps (the default is 30 ms): on a loaded machine a
    // command now and then reached an emulator after its time (issue 27's soak), and a late
    // command exposes at once, off its set.
    std::vector<std::string> args = {
        "capture", "--rig", rig_,        "--ptp", "--trigger", "action", "--action-lead-ms", "80",
        "--fps",   "10",    "--seconds", "2",     "--width",   "256",    "--height",         "256"};
    args.insert(args.end(), more.begin(), more.end());
    return args;
  }

  std::vector<std::unique_ptr<EmulatedCamera>> emulators_;
  std::string rig_;
};

// --trigger action --ptp: one clock once the three lock, every camera's frame of a set at the
// same device time; the camera set to another action group acknowledges none and exposes
// nothing, and the report names it.
TEST_F(CliWithEmulators, CaptureOnScheduledActionsNamesTheCameraThatIgnoresThem) {
  start({}, ", features: {ActionGroupKey: 9}");
  if (IsSkipped()) return;
  const ProcessResult r = run_process(OMNICAP_CLI_PATH, capture_args({"--json"}));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json j = json::parse(r.out);
  EXPECT_EQ(j.at("trigger"), "action");
  EXPECT_EQ(j.at("clock").at("shared"), true) << j.at("clock").dump();
  EXPECT_EQ(j.at("clock").at("unlocked").size(), 0U);
  const int sent = j.at("triggers_sent").get<int>();
  EXPECT_GE(sent, 10) << r.out;
  const json& cameras = j.at("cameras");
  ASSERT_EQ(cameras.size(), 3U);
  for (int i = 0; i < 2; ++i) {
    // An acknowledge later than a quarter period (a loaded host, ASan) counts as unanswered.
    EXPECT_LE(cameras[i].at("actions_unanswered").get<int>(), sent / 10) << cameras[i].dump();
    EXPECT_GE(cameras[i].at("frames").get<int>(), sent - 2) << cameras[i].dump();
    EXPECT_EQ(cameras[i].at("clock").at("state"), "shared") << cameras[i].dump();
  }
  EXPECT_EQ(cameras[2].at("actions_unanswered"), sent) << cameras[2].dump();
  EXPECT_EQ(cameras[2].at("frames"), 0) << cameras[2].dump();
  EXPECT_LT(j.at("skew_us").at("max").get<double>(), 10.0) << r.out;

  // The report says so in words, and --strict fails on it.
  const ProcessResult text = run_process(OMNICAP_CLI_PATH, capture_args({"--strict"}));
  EXPECT_EQ(text.exit_code, 1) << text.err;
  EXPECT_NE(text.out.find("omnicap-GVEmulator-EMU03: "), std::string::npos) << text.out;
  EXPECT_NE(text.out.find("action commands not acknowledged"), std::string::npos) << text.out;
  EXPECT_NE(text.err.find("action commands not acknowledged"), std::string::npos) << text.err;
}

// The take says so too: `omnicap record --ptp --trigger action`, read back frame by frame, holds
// each set's frames at one time (their image stamps, the rig time a take keeps per frame) and
// each set's members' device times in its own message.
TEST_F(CliWithEmulators, ARecordedTakeOnScheduledActionsHoldsEachSetAtOneTime) {
  start({}, "");
  if (IsSkipped()) return;
  const std::string take = rig_ + ".take";
  std::vector<std::string> args = capture_args({"--out", take});
  args[0] = "record";
  const ProcessResult r = run_process(OMNICAP_CLI_PATH, args);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::map<std::uint64_t, std::vector<std::uint64_t>> stamps;  // set -> its frames' stamps
  record::SetWalk walk;
  walk.on_frame = [&](const record::TakeFrame& f) {
    stamps[f.set_sequence].push_back(f.image.timestamp_ns);
    return true;
  };
  const auto walked = record::walk_sets(std::filesystem::path(take), walk);
  ASSERT_TRUE(walked) << walked.error().message();
  std::size_t whole = 0;
  for (const auto& [set, times] : stamps) {
    if (times.size() != 3) continue;  // a set cut at the take's start or stop
    ++whole;
    const auto [lo, hi] = std::minmax_element(times.begin(), times.end());
    EXPECT_LT(*hi - *lo, 10'000U) << "set " << set;
  }
  EXPECT_GE(whole, 10U) << "sets recorded with all three cameras";
  std::filesystem::remove_all(take);
}

// A camera that never locks: named with its PTP state, the rig captured on per-camera clocks
// (clock.shared false), and --strict refuses the take as not on one clock.
TEST_F(CliWithEmulators, ACameraThatNeverLocksIsNamedAndStrictRefusesTheRig) {
  start({"--ptp", "never"}, "");
  if (IsSkipped()) return;
  const ProcessResult r =
      run_process(OMNICAP_CLI_PATH, capture_args({"--json", "--ptp-lock-timeout-s", "6"}));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json j = json::parse(r.out);
  EXPECT_EQ(j.at("clock").at("shared"), false);
  EXPECT_EQ(j.at("clock").at("unlocked"), json::array({"omnicap-GVEmulator-EMU03"}));
  EXPECT_NE(j.at("clock")
                .at("why")
                .at("omnicap-GVEmulator-EMU03")
                .get<std::string>()
                .find("PtpStatus Listening after"),
            std::string::npos)
      << j.at("clock").dump();
  EXPECT_NE(r.err.find("the rig is not on one clock: omnicap-GVEmulator-EMU03"), std::string::npos)
      << r.err;

  const ProcessResult strict =
      run_process(OMNICAP_CLI_PATH, capture_args({"--strict", "--ptp-lock-timeout-s", "6"}));
  EXPECT_EQ(strict.exit_code, 1) << strict.err;
  EXPECT_NE(strict.out.find("clock: per camera"), std::string::npos) << strict.out;
  EXPECT_NE(strict.err.find("not on one clock: omnicap-GVEmulator-EMU03 (PtpStatus Listening"),
            std::string::npos)
      << strict.err;
}

}  // namespace
}  // namespace omnicap::test
