// omnicap capture, run as a user runs it: the JSON report of a sim rig, faults from a sim setup
// file counted on their camera, --strict, the progress line, Ctrl-C, and clear refusals of bad
// input (a sim file with its line and column, a camera the sim cannot drive, a bad exposure).

#include <gtest/gtest.h>

#include <string>

#include "omnicap/config/rig.h"
#include "support/cli.h"
#include "support/small_rig.h"

namespace omnicap::test {
namespace {

/// A 4-camera rig of 32x32 sensors written into dir.
std::string small_rig_file(const TempDir& dir, const config::Rig& rig = small_rig(4, 32)) {
  const auto path = dir.path() / "rig.yaml";
  EXPECT_TRUE(config::save_rig_file(rig, path));
  return path.string();
}

TEST(CaptureCli, ReportsCompleteSetsAndEveryCameraAsJson) {
  TempDir dir;
  const auto j =
      json_of({"capture", "--rig", small_rig_file(dir), "--seconds", "1", "--fps", "50", "--json"});
  EXPECT_GE(j["sets_complete"].get<int>(), 40);
  EXPECT_EQ(j["sets_incomplete"], 0);
  EXPECT_EQ(j["skew_us"]["max"], 0.0);
  EXPECT_TRUE(j["skew_us"].contains("p50"));
  EXPECT_TRUE(j["skew_us"].contains("p99"));
  ASSERT_EQ(j["cameras"].size(), 4u);
  for (const auto& c : j["cameras"]) {
    EXPECT_GE(c["frames"].get<int>(), 40) << c["id"];
    EXPECT_EQ(c["dropped"], 0) << c["id"];
    EXPECT_EQ(c["late"], 0) << c["id"];
  }
  EXPECT_EQ(j["cameras"][2]["id"], "cam02");
  EXPECT_EQ(j["interrupted"], false);
}

TEST(CaptureCli, FaultsFromTheSimFileAreCountedOnTheirCameraAndStrictFails) {
  TempDir dir;
  const auto sim = dir.write("sim.yaml",
                             "cameras:\n"
                             "  cam01:\n"
                             "    faults: [{ at_frame: 10, kind: drop, frames: 3 }]\n");
  const std::vector<std::string> args = {
      "capture", "--rig", small_rig_file(dir), "--seconds", "1", "--fps",
      "50",      "--sim", sim.string(),        "--json"};
  const auto j = json_of(args);
  EXPECT_EQ(j["cameras"][1]["dropped"], 3);
  EXPECT_EQ(j["cameras"][1]["id_gaps"], 3);
  EXPECT_GE(j["cameras"][1]["missing_in_sets"].get<int>(), 3);
  EXPECT_EQ(j["cameras"][0]["dropped"], 0);
  EXPECT_GE(j["sets_incomplete"].get<int>(), 3);

  auto strict = args;
  strict.push_back("--strict");
  const auto r = omnicap(strict);
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_NE(r.err.find("--strict: "), std::string::npos) << r.err;
  EXPECT_NE(r.err.find(" frames dropped, late or rejected"), std::string::npos) << r.err;
}

TEST(CaptureCli, TriggeredRigsGroupByTriggerAndShowAProgressLine) {
  TempDir dir;
  for (const std::string trigger : {"software", "hardware"}) {
    const auto r = omnicap({"capture", "--rig", small_rig_file(dir), "--seconds", "1.2", "--fps",
                            "40", "--trigger", trigger, "--json"});
    EXPECT_EQ(r.exit_code, 0) << trigger << ": " << r.err;
    const auto j = nlohmann::json::parse(r.out);
    EXPECT_GE(j["sets_complete"].get<int>(), 30) << trigger;
    // The trigger box pulses every camera at one instant; software triggers go out one camera
    // after another, so only the hardware skew is nil even on a loaded machine.
    if (trigger == "hardware") {
      EXPECT_EQ(j["skew_us"]["max"], 0.0);
    }
    // Not a terminal: one progress line a second (at 0 s and about 1 s).
    std::size_t lines = 0;
    for (auto at = r.err.find("/1.2 s  sets "); at != std::string::npos;
         at = r.err.find("/1.2 s  sets ", at + 1)) {
      ++lines;
    }
    EXPECT_EQ(lines, 2u) << r.err;
  }
}

TEST(CaptureCli, InterruptStopsEarlyAndStillReports) {
  TempDir dir;
  const auto r =
      omnicap({"capture", "--rig", small_rig_file(dir), "--seconds", "60", "--fps", "50", "--json"},
              SignalAfter{SIGINT, 1500});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["interrupted"], true);
  EXPECT_LT(j["seconds"].get<double>(), 30);
  EXPECT_GT(j["sets_complete"].get<int>(), 0);
}

TEST(CaptureCli, BadInputIsRefusedWithTheFileFieldOrCamera) {
  TempDir dir;
  const std::string rig = small_rig_file(dir);
  const auto sim =
      dir.write("bad.yaml",
                "cameras:\n  cam01:\n    faults: [{ at_frame: 1, kind: stal, duration_ms: 3 }]\n");
  auto r = omnicap({"capture", "--rig", rig, "--sim", sim.string(), "--seconds", "1"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find(sim.string() + ":3:35: cameras.cam01.faults[0].kind: unknown fault 'stal'"),
            std::string::npos)
      << r.err;

  const auto other = dir.write("other.yaml", "cameras: { cam09: { drift_ppm: 3 } }\n");
  r = omnicap({"capture", "--rig", rig, "--sim", other.string(), "--seconds", "1"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find(other.string() + ": cameras.cam09: no camera 'cam09' in rig 'small'"),
            std::string::npos)
      << r.err;

  r = omnicap({"capture", "--rig", rig, "--seconds", "1", "--fps", "30", "--exposure-us", "50000"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("sim:cam00: exposure_us: 50000 is longer than a frame at 30 fps"),
            std::string::npos)
      << r.err;

  config::Rig mixed = small_rig(4, 32);
  mixed.cameras[2].source = {config::Driver::aravis, "GV-1234", {}};
  // An Aravis camera is looked for (tests/aravis streams from real fake ones); none is here.
  r = omnicap({"capture", "--rig", small_rig_file(dir, mixed), "--seconds", "1"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("cameras[2] (cam02): aravis:GV-1234: no camera with this id, serial or "
                       "address"),
            std::string::npos)
      << r.err;
  config::Rig uvc = small_rig(4, 32);
  // A V4L2 camera is opened by its node (tests/drivers streams from a scripted fake device);
  // no /dev/video* exists here.
  uvc.cameras[1].source = {config::Driver::v4l2, "/dev/video97", {}};
  r = omnicap({"capture", "--rig", small_rig_file(dir, uvc), "--seconds", "1"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("cameras[1] (cam01): /dev/video97: cannot open: No such file or directory"),
            std::string::npos)
      << r.err;
  // ...unless the whole rig is simulated: a rehearsal before the cameras arrive.
  r = omnicap({"capture", "--rig", small_rig_file(dir, mixed), "--seconds", "0.5", "--simulate"});
  EXPECT_EQ(r.exit_code, 0) << r.err;

  r = omnicap({"capture", "--rig", rig, "--seconds", "0"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--seconds 0: must be positive"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace omnicap::test
