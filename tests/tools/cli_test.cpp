// The omnicap CLI run as a real process: exit codes, help, errors, logs on stderr and results on
// stdout.

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "support/cli.h"

namespace omnicap {
namespace {

using test::omnicap;
using test::TempDir;

using ::testing::HasSubstr;
using ::testing::Not;
namespace fs = std::filesystem;

const std::string kSim16Path = std::string(OMNICAP_SOURCE_DIR) + "/config/rigs/sim16.yaml";

TEST(Cli, VersionAndHelp) {
  const auto version = omnicap({"--version"});
  EXPECT_EQ(version.exit_code, 0);
  EXPECT_THAT(version.out, HasSubstr("omnicap 0."));

  const auto help = omnicap({"--help"});
  EXPECT_EQ(help.exit_code, 0);
  for (const char* word : {"rig", "analyze", "--log-level", "--version", "exit code"})
    EXPECT_THAT(help.out, HasSubstr(word));
}

TEST(Cli, EverySubcommandHasHelp) {
  const std::vector<std::vector<std::string>> commands{
      {"rig"}, {"rig", "check"}, {"rig", "show"}, {"analyze"}, {"analyze", "coverage"}};
  for (auto args : commands) {
    args.push_back("--help");
    const auto r = omnicap(args);
    EXPECT_EQ(r.exit_code, 0) << args[0];
    EXPECT_THAT(r.out, HasSubstr("Usage"));
    EXPECT_GT(r.out.size(), 150u) << "help for " << args.back() << " says too little";
  }
  EXPECT_THAT(omnicap({"analyze", "coverage", "--help"}).out, HasSubstr("Eq. 17"));
}

TEST(Cli, BadCommandLinesExitWithTwo) {
  for (const auto& args : std::vector<std::vector<std::string>>{
           {},
           {"frobnicate"},
           {"--no-such-option"},
           {"rig", "check"},
           {"rig", "check", kSim16Path, "--bogus"},
           {"analyze", "coverage", "--cameras", "sixteen"},
           {"analyze", "coverage", "--cameras", "16"},
           {"analyze", "coverage", "--rig", kSim16Path, "--cameras", "16"},
           {"--log-level", "loud", "analyze", "coverage"}}) {
    const auto r = omnicap(args);
    EXPECT_EQ(r.exit_code, 2) << ::testing::PrintToString(args);
    EXPECT_FALSE(r.err.empty());
    EXPECT_TRUE(r.out.empty()) << r.out;
  }
  EXPECT_THAT(omnicap({"rig", "check", kSim16Path, "--bogus"}).err, HasSubstr("--bogus"));
}

TEST(Cli, RigCheckSummarisesAValidRig) {
  const auto r = omnicap({"rig", "check", kSim16Path});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("OK"));
  EXPECT_THAT(r.out, HasSubstr("16 cameras on a 0.200 m ring"));
  EXPECT_THAT(r.out, HasSubstr("hfov 80.0 deg"));
  EXPECT_THAT(r.out, HasSubstr("sim x16"));
}

TEST(Cli, RigCheckNamesFileFieldAndReason) {
  TempDir dir;
  const auto missing = omnicap({"rig", "check", (dir.path() / "nope.yaml").string()});
  EXPECT_EQ(missing.exit_code, 2);
  EXPECT_THAT(missing.err, HasSubstr("nope.yaml"));

  const fs::path mirrored = dir.write("mirrored.yaml", R"(rig: {name: m, radius_m: 0.2}
cameras:
  - id: a
    alpha_deg: 0
    source: {driver: sim, device: ""}
    intrinsics: {width: 64, height: 64, fx: 50, fy: 50, cx: 31.5, cy: 31.5}
    pose:
      R: [[1, 0, 0], [0, 1, 0], [0, 0, -1]]
      t: [0, 0, 0]
)");
  const auto r = omnicap({"rig", "check", mirrored.string()});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.err, HasSubstr("mirrored.yaml:8:"));
  EXPECT_THAT(r.err, HasSubstr("cameras[0].pose.R"));
  EXPECT_THAT(r.err, HasSubstr("not a rotation"));
  EXPECT_TRUE(r.out.empty());
}

TEST(Cli, RigShowPrintsARigFileThatChecksBack) {
  TempDir dir;
  const auto shown = omnicap({"rig", "show"});
  ASSERT_EQ(shown.exit_code, 0) << shown.err;
  const fs::path copy = dir.write("copy.yaml", shown.out);
  const auto checked = omnicap({"rig", "check", copy.string()});
  EXPECT_EQ(checked.exit_code, 0) << checked.err;
  EXPECT_THAT(checked.out, HasSubstr("16 cameras"));
}

TEST(Cli, CoverageJsonMatchesEquation17) {
  const auto r = omnicap({"analyze", "coverage", "--cameras", "16", "--radius-m", "0.2",
                          "--hfov-deg", "80", "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  const double expected = 0.2 * std::sin(40 * M_PI / 180) / std::sin(17.5 * M_PI / 180);
  EXPECT_NEAR(j.at("min_depth_from_center_m").get<double>(), expected, 1e-12);
  EXPECT_NEAR(j.at("min_depth_from_ring_m").get<double>(), expected - 0.2, 1e-12);
  EXPECT_TRUE(j.at("stereo_coverage").get<bool>());
}

TEST(Cli, CoverageWithoutStereoGivesNulls) {
  const auto r = omnicap({"analyze", "coverage", "--cameras", "16", "--radius-m", "0.2",
                          "--hfov-deg", "40", "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_FALSE(j.at("stereo_coverage").get<bool>());
  EXPECT_TRUE(j.at("min_depth_from_center_m").is_null());
  EXPECT_TRUE(j.at("min_depth_from_ring_m").is_null());
  const auto table =
      omnicap({"analyze", "coverage", "--cameras", "16", "--radius-m", "0.2", "--hfov-deg", "40"});
  EXPECT_THAT(table.out, HasSubstr("NO"));
}

TEST(Cli, CoverageOfTheDefaultRigWithLogsOnStderr) {
  const auto r = omnicap({"--log-level", "debug", "analyze", "coverage", "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.err, HasSubstr("built-in default rig"));
  const auto j = nlohmann::json::parse(r.out);  // stdout holds the JSON and nothing else
  EXPECT_EQ(j.at("cameras").get<int>(), 16);
  EXPECT_NEAR(j.at("hfov_deg").get<double>(), 80.0, 1e-9);
  EXPECT_NEAR(j.at("eyes").at("omega_deg").get<double>(), std::asin(0.064 / 0.4) * 180 / M_PI,
              1e-9);

  const auto quiet = omnicap({"analyze", "coverage"});
  EXPECT_EQ(quiet.exit_code, 0);
  EXPECT_THAT(quiet.err, Not(HasSubstr("built-in default rig")));
  EXPECT_THAT(quiet.out, HasSubstr("minimum visible depth   0.428 m from the centre"));
}

}  // namespace
}  // namespace omnicap
