// `omnicap sim render` and `omnicap sim perturb` run as real processes: the files they write, what
// they refuse, and a marker that lands in the written truth where `omnicap project` says.

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "omnicap/config/rig.h"
#include "omnicap/core/ring_camera.h"
#include "sim_test_support.h"
#include "support/cli.h"

namespace omnicap {
namespace {

using ::testing::HasSubstr;
namespace fs = std::filesystem;
using json = nlohmann::json;

using test::omnicap;
using test::TempDir;

const std::string kIndoor = std::string(OMNICAP_SOURCE_DIR) + "/config/scenes/indoor.yaml";

/// A 4-camera 64 x 64 rig saved in dir.
fs::path small_rig_file(const TempDir& dir) {
  const fs::path path = dir.path() / "rig.yaml";
  EXPECT_TRUE(config::save_rig_file(test::small_rig(4, 64), path));
  return path;
}

std::vector<std::string> file_names(const fs::path& dir) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

TEST(SimCli, RenderWritesEveryCameraAndTheTruth) {
  TempDir dir("omnicap-sim");
  const fs::path rig = small_rig_file(dir);
  const fs::path out = dir.path() / "out";
  const auto r = omnicap({"sim", "render", "--rig", rig.string(), "--scene", kIndoor, "--out",
                          out.string(), "--truth-slices", "3", "--max-omega-deg", "10",
                          "--supersample", "1", "--time", "0.5"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(file_names(out), (std::vector<std::string>{"cam00.png", "cam01.png", "cam02.png",
                                                       "cam03.png", "truth"}));
  EXPECT_EQ(file_names(out / "truth"),
            (std::vector<std::string>{"left.png", "right.png", "slice_00.png", "slice_01.png",
                                      "slice_02.png", "truth.json"}))
      << "and no temporary files left";
  const Intrinsics ideal = test::small_rig(4, 64).ideal;
  const int n = slice_size(ideal).width;
  for (int i = 0; i < 4; ++i) {
    const cv::Mat image = cv::imread((out / fmt::format("cam{:02d}.png", i)).string());
    ASSERT_FALSE(image.empty());
    EXPECT_EQ(image.size(), cv::Size(64, 64));
    double lo = 0, hi = 0;
    cv::minMaxLoc(image.reshape(1), &lo, &hi);
    EXPECT_GT(hi - lo, 50) << "the room is in view";
  }
  for (const char* name : {"left.png", "right.png", "slice_00.png", "slice_02.png"}) {
    const cv::Mat image = cv::imread((out / "truth" / name).string());
    EXPECT_EQ(image.size(), cv::Size(n, 64)) << name;
  }
  for (int k = 1; k <= 9; ++k) EXPECT_THAT(r.err, HasSubstr(fmt::format("[{}/9]", k)));

  std::ifstream in(out / "truth" / "truth.json");
  const json info = json::parse(in);
  EXPECT_EQ(info["time_s"], 0.5);
  EXPECT_EQ(info["width"], n);
  EXPECT_NEAR(info["eyes"]["omega_deg"].get<double>(), rad_to_deg(std::asin(0.032 / 0.2)), 1e-9);
  ASSERT_EQ(info["slices"].size(), 3u);
  EXPECT_EQ(info["slices"][0]["file"], "slice_00.png");
  EXPECT_NEAR(info["slices"][0]["omega_deg"].get<double>(), -10, 1e-12);
  EXPECT_NEAR(info["slices"][1]["omega_deg"].get<double>(), 0, 1e-12);
  EXPECT_NEAR(info["slices"][2]["omega_deg"].get<double>(), 10, 1e-12);
}

/// The centroid of the bright pixels of an 8-bit image around `at`.
std::optional<Eigen::Vector2d> centroid_near(const cv::Mat& bgr, const Eigen::Vector2d& at) {
  const cv::Rect region = test::around(at, 8) & cv::Rect(0, 0, bgr.cols, bgr.rows);
  cv::Mat radiance;
  bgr(region).convertTo(radiance, CV_32FC3, 1 / 255.0);
  return test::centroid(radiance, region.tl());
}

TEST(SimCli, MarkerLandsInTheWrittenTruthWhereOmnicapProjectSays) {
  TempDir dir("omnicap-sim");
  const fs::path rig_path = small_rig_file(dir);
  const config::Rig rig = *config::load_rig_file(rig_path);
  const Eigen::Vector3d point(1.159, -0.12, -0.163);  // azimuth 8 deg, 1.17 m out
  const double radius = 2.0 * point.norm() / rig.ideal.fx;
  const fs::path scene = dir.write(
      "marker.yaml",
      fmt::format("scene: {{ name: marker }}\nobjects:\n  - {{ type: sphere, position: [{}, {}, "
                  "{}], radius_m: {}, texture: {{ type: solid, color: 1 }} }}\n",
                  point.x(), point.y(), point.z(), radius));
  const fs::path out = dir.path() / "out";
  const auto r = omnicap({"sim", "render", "--rig", rig_path.string(), "--scene", scene.string(),
                          "--out", out.string(), "--supersample", "3", "--truth-ipd-mm", "64"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::ifstream in(out / "truth" / "truth.json");
  const json info = json::parse(in);
  const double eye_deg = info["eyes"]["omega_deg"].get<double>();
  for (const auto& [file, omega_deg] :
       {std::pair{"left.png", eye_deg}, std::pair{"right.png", -eye_deg}}) {
    const auto project = omnicap(
        {"project", "--rig", rig_path.string(), "--omega-deg", fmt::format("{:.17g}", omega_deg),
         "--point", fmt::format("{},{},{}", point.x(), point.y(), point.z()), "--json"});
    ASSERT_EQ(project.exit_code, 0) << project.err;
    const json p = json::parse(project.out);
    ASSERT_TRUE(p["visible"].get<bool>());
    const Eigen::Vector2d expected(p["column"].get<double>(), p["row"].get<double>());
    const auto c = centroid_near(cv::imread((out / "truth" / file).string()), expected);
    ASSERT_TRUE(c) << file;
    // 8-bit pixels of a 2 px blob: pixel locking and rounding, a few hundredths of a pixel.
    EXPECT_LT((*c - expected).norm(), 0.08) << file << " at " << expected.transpose();
  }
  // And in the camera that sees it (cam00, looking along azimuth 0).
  const Eigen::Vector2d expected =
      *project_world_point(rig.cameras[0].intrinsics, {}, rig.cam_from_world(0), point);
  const auto c = centroid_near(cv::imread((out / "cam00.png").string()), expected);
  ASSERT_TRUE(c);
  // Plus the sphere's perspective bias, tan(theta) r^2 / f = 0.02 px at f = 38 px.
  EXPECT_LT((*c - expected).norm(), 0.1);
}

TEST(SimCli, RenderRefusesBadInputWithExitTwoAndWritesNothing) {
  TempDir dir("omnicap-sim");
  const fs::path rig = small_rig_file(dir);
  const fs::path broken = dir.write(
      "broken.yaml", "scene: { name: b }\nobjects:\n  - type: sphere\n    radius_m: -1\n");
  const fs::path out = dir.path() / "out";
  struct Case {
    std::vector<std::string> args;
    std::string message;
  };
  const std::vector<Case> cases = {
      {{"--scene", broken.string()},
       broken.string() + ":4:15: objects[0].radius_m: must be positive"},
      {{"--scene", (dir.path() / "missing.yaml").string()}, "cannot open"},
      {{"--scene", kIndoor, "--truth-slices", "3"},
       "--truth-slices and --max-omega-deg go together"},
      {{"--scene", kIndoor, "--truth-slices", "1", "--max-omega-deg", "5"}, "at least 2"},
      {{"--scene", kIndoor, "--truth-slices", "2", "--max-omega-deg", "60"},
       "outside the ideal camera's field of view"},
      {{"--scene", kIndoor, "--truth-ipd-mm", "500"}, "not less than the ring diameter"},
      {{"--scene", kIndoor, "--supersample", "0"}, "--supersample"},
  };
  for (const Case& c : cases) {
    std::vector<std::string> args = {"sim", "render", "--rig", rig.string(), "--out", out.string()};
    args.insert(args.end(), c.args.begin(), c.args.end());
    const auto r = omnicap(args);
    EXPECT_EQ(r.exit_code, 2) << c.message;
    EXPECT_THAT(r.err, HasSubstr(c.message));
    EXPECT_FALSE(fs::exists(out)) << c.message;
  }
}

TEST(SimCli, PerturbWritesARigWithNoisyPoses) {
  TempDir dir("omnicap-sim");
  const fs::path out = dir.path() / "noisy.yaml";
  const auto r = omnicap({"sim", "perturb", "--rot-deg", "0.5", "--trans-mm", "2", "--seed", "9",
                          "--out", out.string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr(out.string()));
  const auto rig = config::load_rig_file(out);
  ASSERT_TRUE(rig) << rig.error().message();
  ASSERT_EQ(rig->cameras.size(), 16u);
  for (std::size_t i = 0; i < rig->cameras.size(); ++i) {
    ASSERT_TRUE(rig->cameras[i].pose);
    const CamFromWorld ideal =
        ideal_cam_from_world(deg_to_rad(rig->cameras[i].alpha_deg), rig->radius_m);
    EXPECT_LE((rig->cam_from_world(i).centre() - ideal.centre()).norm(), 0.002 + 1e-12);
    const double c =
        ((rig->cam_from_world(i).rotation * ideal.rotation.transpose()).trace() - 1) / 2;
    EXPECT_LE(std::acos(std::min(c, 1.0)), deg_to_rad(0.5) + 1e-9);
  }
  // The same seed writes the same file.
  const fs::path again = dir.path() / "again.yaml";
  ASSERT_EQ(omnicap({"sim", "perturb", "--rot-deg", "0.5", "--trans-mm", "2", "--seed", "9",
                     "--out", again.string()})
                .exit_code,
            0);
  std::stringstream a, b;
  a << std::ifstream(out).rdbuf();
  b << std::ifstream(again).rdbuf();
  EXPECT_EQ(a.str(), b.str());
  // Bad input: exit 2.
  const auto bad = omnicap({"sim", "perturb", "--rot-deg", "-1", "--out", out.string()});
  EXPECT_EQ(bad.exit_code, 2);
  const auto no_dir =
      omnicap({"sim", "perturb", "--out", (dir.path() / "no/such/dir.yaml").string()});
  EXPECT_EQ(no_dir.exit_code, 2);
  EXPECT_THAT(no_dir.err, HasSubstr("no/such/dir.yaml"));
}

TEST(SimCli, HelpNamesTheCommands) {
  for (const std::vector<std::string>& args : {std::vector<std::string>{"sim", "--help"},
                                               {"sim", "render", "--help"},
                                               {"sim", "perturb", "--help"}}) {
    const auto r = omnicap(args);
    EXPECT_EQ(r.exit_code, 0);
    EXPECT_FALSE(r.out.empty());
  }
}

}  // namespace
}  // namespace omnicap
