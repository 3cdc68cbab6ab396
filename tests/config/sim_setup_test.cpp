// The sim setup file (docs/sim-format.md): the documented example loads with every value, each
// broken file is refused with its exact location and reason, relative scene paths follow the
// file, and a setup naming a camera the rig lacks is refused.

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "omnicap/config/sim_setup.h"
#include "support/broken_files.h"

namespace omnicap::config {
namespace {

namespace fs = std::filesystem;

/// The first ```yaml block of docs/sim-format.md after the heading "## Sim setup file (YAML)".
std::string documented_example() {
  std::ifstream in(fs::path(OMNICAP_SOURCE_DIR) / "docs" / "sim-format.md");
  std::stringstream all;
  all << in.rdbuf();
  const std::string text = all.str();
  const auto section = text.find("## Sim setup file (YAML)");
  const auto start = text.find("```yaml\n", section);
  const auto end = text.find("```", start + 8);
  return text.substr(start + 8, end - start - 8);
}

TEST(SimSetup, TheDocumentedExampleLoadsWithEveryValue) {
  const auto setup = parse_sim_setup(documented_example(), "sim-format.md");
  ASSERT_TRUE(setup) << setup.error().message();
  EXPECT_EQ(setup->scene, fs::path("../scenes/indoor.yaml"));
  EXPECT_EQ(setup->cached_frames, 1);
  EXPECT_DOUBLE_EQ(setup->transfer_latency_us, 2000);
  EXPECT_EQ(setup->onboard_frames, 4);
  EXPECT_EQ(setup->first_frame_id, 1u);
  EXPECT_EQ(setup->frame_id_cycle, 65535u);
  EXPECT_TRUE(setup->noise.enabled);
  EXPECT_DOUBLE_EQ(setup->noise.read_noise_e, 5);
  ASSERT_EQ(setup->cameras.size(), 1u);
  const SimCameraSetup& c = setup->cameras[0];
  EXPECT_EQ(c.id, "cam03");
  EXPECT_DOUBLE_EQ(c.clock_offset_ms, 12.5);
  EXPECT_DOUBLE_EQ(c.drift_ppm, 40);
  ASSERT_EQ(c.faults.size(), 5u);
  EXPECT_EQ(c.faults[0], (SimFault{SimFaultKind::drop, 30, 2, 0}));
  EXPECT_EQ(c.faults[1], (SimFault{SimFaultKind::corrupt, 60, 1, 0}));
  EXPECT_EQ(c.faults[2], (SimFault{SimFaultKind::stall, 90, 1, 200}));
  EXPECT_EQ(c.faults[3], (SimFault{SimFaultKind::disconnect, 150, 1, 500}));
  EXPECT_EQ(c.faults[4], (SimFault{SimFaultKind::knock, 300, 1, 0, 0.5, 0, 0}));
  EXPECT_EQ(setup->camera("cam07"), (SimCameraSetup{"cam07", 0, 0, 0, 0, {}}));
}

TEST(SimSetup, AnEmptyMapIsAPerfectRigAndFlowStyleLoads) {
  const auto empty = parse_sim_setup("{}", "s.yaml");
  ASSERT_TRUE(empty) << empty.error().message();
  EXPECT_EQ(*empty, SimSetup{});
  const auto flow = parse_sim_setup(
      R"({"sim": {"noise": {"enabled": false}}, "cameras": {"a": {"faults": [{"at_frame": 3, "kind": "drop"}]}}})",
      "s.json");
  ASSERT_TRUE(flow) << flow.error().message();
  EXPECT_FALSE(flow->noise.enabled);
  EXPECT_EQ(flow->cameras.at(0).faults.at(0), (SimFault{SimFaultKind::drop, 3, 1, 0}));
}

const test::BaseLines kBase = {
    /*  1 */ "sim:",
    /*  2 */ "  supersample: 1",
    /*  3 */ "  frame_id: { first: 1, cycle: 65535 }",
    /*  4 */ "  noise: { read_noise_e: 5 }",
    /*  5 */ "cameras:",
    /*  6 */ "  cam01:",
    /*  7 */ "    drift_ppm: 40",
    /*  8 */ "    faults:",
    /*  9 */ "      - { at_frame: 30, kind: drop, frames: 2 }",
    /* 10 */ "      - { at_frame: 60, kind: stall, duration_ms: 200 }",
};

std::vector<test::BrokenFile> broken_setups() {
  return {
      {"Syntax", kBase.replaced(3, "  frame_id: { first: 1"), "s.yaml:4:8", "YAML syntax error"},
      {"UnknownTopField", kBase.inserted_after(10, "camera: {}"), "s.yaml:11:1: camera",
       "unknown field 'camera'; expected one of sim, cameras (did you mean 'cameras'?)"},
      {"UnknownSimField", kBase.replaced(2, "  supersampel: 1"), "s.yaml:2:3: sim.supersampel",
       "unknown field 'supersampel'"},
      {"SupersampleRange", kBase.replaced(2, "  supersample: 17"), "s.yaml:2:16: sim.supersample",
       "must be an integer in [1, 16], got 17"},
      {"SupersampleNotANumber", kBase.replaced(2, "  supersample: two"),
       "s.yaml:2:16: sim.supersample", "expected an integer"},
      {"FirstIdZeroForGigE", kBase.replaced(3, "  frame_id: { first: 0, cycle: 65535 }"),
       "s.yaml:3:22: sim.frame_id.first", "must be in [1, 65535] (GigE Vision ids skip 0), got 0"},
      {"CycleOne", kBase.replaced(3, "  frame_id: { first: 0, cycle: 1 }"),
       "s.yaml:3:32: sim.frame_id.cycle", "must be 0 (no wrap), 65535 (GigE Vision) or at least 2"},
      {"NegativeReadNoise", kBase.replaced(4, "  noise: { read_noise_e: -1 }"),
       "s.yaml:4:26: sim.noise.read_noise_e", "must be in [0, 1e5] electrons, got -1"},
      {"NoiseEnabledNotBool", kBase.replaced(4, "  noise: { enabled: yes }"),
       "s.yaml:4:21: sim.noise.enabled", "expected true or false"},
      {"CamerasNotAMap", kBase.replaced(5, 10, "cameras: [cam01]"), "s.yaml:5:10: cameras",
       "expected a map from camera id to its settings, got a sequence"},
      {"UnknownCameraField", kBase.replaced(7, "    drift_pmm: 40"),
       "s.yaml:7:5: cameras.cam01.drift_pmm",
       "unknown field 'drift_pmm' for camera cam01; expected one of clock_offset_ms, drift_ppm"},
      {"DriftNotFinite", kBase.replaced(7, "    drift_ppm: .inf"),
       "s.yaml:7:16: cameras.cam01.drift_ppm", "must be in [-1e4, 1e4], got inf"},
      {"DuplicateCamera", kBase.inserted_after(10, "  cam01: {}"), "s.yaml:11:3: cameras.cam01",
       "duplicate field 'cam01' (first given at line 6)"},
      {"FaultsNotASequence", kBase.replaced(8, 10, "    faults: drop"),
       "s.yaml:8:13: cameras.cam01.faults", "expected a sequence of faults"},
      {"FaultNotAMap", kBase.replaced(9, "      - drop"), "s.yaml:9:9: cameras.cam01.faults[0]",
       "expected a fault {at_frame, kind, frames | duration_ms | pitch_deg, yaw_deg, roll_deg}, "
       "got "
       "'drop'"},
      {"UnknownFaultKind",
       kBase.replaced(10, "      - { at_frame: 60, kind: stal, duration_ms: 2 }"),
       "s.yaml:10:31: cameras.cam01.faults[1].kind",
       "unknown fault 'stal'; expected one of drop, corrupt, stall, disconnect, knock (did you "
       "mean 'stall'?)"},
      {"KnockTooFar", kBase.replaced(10, "      - { at_frame: 60, kind: knock, roll_deg: 60 }"),
       "s.yaml:10:48: cameras.cam01.faults[1].roll_deg", "must be in [-45, 45] degrees, got 60"},
      {"KnockWithoutATurn", kBase.replaced(10, "      - { at_frame: 60, kind: knock }"),
       "s.yaml:10:9: cameras.cam01.faults[1]",
       "a knock turns the camera: give pitch_deg, yaw_deg or roll_deg"},
      {"FramesOnAKnock",
       kBase.replaced(10, "      - { at_frame: 60, kind: knock, yaw_deg: 1, frames: 2 }"),
       "s.yaml:10:50: cameras.cam01.faults[1].frames",
       "unknown field 'frames' for a knock fault; expected one of at_frame, kind, pitch_deg, "
       "yaw_deg, roll_deg"},
      {"MissingFaultKind", kBase.replaced(9, "      - { at_frame: 30 }"),
       "s.yaml:9:9: cameras.cam01.faults[0].kind", "missing required field 'kind'"},
      {"MissingAtFrame", kBase.replaced(9, "      - { kind: drop }"),
       "s.yaml:9:9: cameras.cam01.faults[0].at_frame", "missing required field 'at_frame'"},
      {"DurationOnADrop", kBase.replaced(9, "      - { at_frame: 30, kind: drop, duration_ms: 5 }"),
       "s.yaml:9:37: cameras.cam01.faults[0].duration_ms",
       "unknown field 'duration_ms' for a drop fault; expected one of at_frame, kind, frames"},
      {"StallWithoutDuration", kBase.replaced(10, "      - { at_frame: 60, kind: stall }"),
       "s.yaml:10:9: cameras.cam01.faults[1].duration_ms", "missing required field 'duration_ms'"},
      {"NegativeDuration",
       kBase.replaced(10, "      - { at_frame: 60, kind: stall, duration_ms: -5 }"),
       "s.yaml:10:51: cameras.cam01.faults[1].duration_ms", "must be in [0, 3.6e6] ms, got -5"},
      {"ZeroFrames", kBase.replaced(9, "      - { at_frame: 30, kind: drop, frames: 0 }"),
       "s.yaml:9:45: cameras.cam01.faults[0].frames", "must be an integer in [1, 1000000], got 0"},
      {"FaultsOutOfOrder",
       kBase.replaced(10, "      - { at_frame: 6, kind: stall, duration_ms: 2 }"),
       "s.yaml:10:21: cameras.cam01.faults[1].at_frame",
       "faults must be in at_frame order: 6 comes after 30"},
      {"SceneNotAString", kBase.inserted_after(1, "  scene: 12"), "s.yaml:2:10: sim.scene",
       "expected a string"},
  };
}

class BrokenSimSetupTest : public ::testing::TestWithParam<test::BrokenFile> {};

TEST(SimSetupErrors, BaseIsValid) {
  const auto setup = parse_sim_setup(kBase.text(), "s.yaml");
  ASSERT_TRUE(setup) << setup.error().message();
  EXPECT_EQ(setup->cameras.at(0).faults.size(), 2u);
}

TEST_P(BrokenSimSetupTest, IsRefusedWithLocationAndReason) {
  test::expect_refused(parse_sim_setup(GetParam().yaml, "s.yaml"), GetParam());
}

INSTANTIATE_TEST_SUITE_P(SimSetup, BrokenSimSetupTest, ::testing::ValuesIn(broken_setups()),
                         test::case_name);

TEST(SimSetupErrors, CaseNamesAreUnique) {
  test::expect_unique_names(broken_setups());
}

TEST(SimSetupErrors, ACameraTheRigLacksIsNamedWithTheRig) {
  const auto rig = default_rig();
  ASSERT_TRUE(rig);
  SimSetup setup;
  setup.cameras.push_back({"cam99", 0, 0, 0, 0, {}});
  const auto checked = check_sim_setup(setup, *rig, "sim.yaml");
  ASSERT_FALSE(checked);
  EXPECT_EQ(checked.error().message(), "sim.yaml: cameras.cam99: no camera 'cam99' in rig 'sim16'");
  setup.cameras[0].id = "cam03";
  EXPECT_TRUE(check_sim_setup(setup, *rig, "sim.yaml"));
}

TEST(SimSetupErrors, LoadingFollowsRelativeScenePathsAndNamesAMissingFile) {
  const fs::path dir = fs::temp_directory_path() / "omnicap-sim-setup-test";
  fs::create_directories(dir / "sub");
  {
    std::ofstream(dir / "sub" / "sim.yaml") << "sim: { scene: ../scene.yaml }\n";
    std::ofstream(dir / "sub" / "abs.yaml") << "sim: { scene: /x/scene.yaml }\n";
  }
  const auto setup = load_sim_setup_file(dir / "sub" / "sim.yaml");
  ASSERT_TRUE(setup) << setup.error().message();
  EXPECT_EQ(setup->scene, dir / "sub" / ".." / "scene.yaml");
  EXPECT_EQ(load_sim_setup_file(dir / "sub" / "abs.yaml")->scene, fs::path("/x/scene.yaml"));
  const auto missing = load_sim_setup_file(dir / "nope.yaml");
  ASSERT_FALSE(missing);
  EXPECT_EQ(missing.error().where, (dir / "nope.yaml").string());
  EXPECT_EQ(missing.error().reason, "cannot open: No such file or directory");
  const auto directory = load_sim_setup_file(dir);
  ASSERT_FALSE(directory);
  EXPECT_EQ(directory.error().reason, "cannot read: is a directory, not a sim setup file");
  fs::remove_all(dir);
}

}  // namespace
}  // namespace omnicap::config
