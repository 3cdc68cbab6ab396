// omnicap analyze parallax | interp-error | coverage --plot and omnicap project, run as real
// processes; numbers are checked against the formulas of geometry.md computed here.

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

using test::json_of;
using test::omnicap;

using ::testing::HasSubstr;
namespace fs = std::filesystem;

const double kFx = 512 / std::tan(40 * M_PI / 180);  // sim16: 80 degrees over 1024 px

TEST(SchroersCli, ParallaxJsonFollowsTheSpec) {
  const auto j =
      json_of({"analyze", "parallax", "--ipd-mm", "64", "--depth-m", "0.5,1,2,5", "--json"});
  const double w = std::asin(0.064 / 0.4);
  EXPECT_NEAR(j.at("omega_deg").get<double>(), w * 180 / M_PI, 1e-12);
  const int n = j.at("width").get<int>();
  EXPECT_EQ(n, static_cast<int>(std::lround(2 * M_PI * kFx)));
  ASSERT_EQ(j.at("rows").size(), 4u);
  for (const auto& row : j.at("rows")) {
    const double d = row.at("depth_m").get<double>();
    const double expected = n / M_PI * std::asin(0.2 * std::sin(w) / d);
    EXPECT_NEAR(row.at("parallax_px").get<double>(), expected, 1e-9);
    EXPECT_NEAR(row.at("parallax_pct_height").get<double>(), 100 * expected / 1024, 1e-9);
  }
  // sim16's minimum visible depth is 0.43 m from the centre.
  EXPECT_FALSE(j["rows"][0].at("below_min_visible_depth").get<bool>());
  const auto close = json_of({"analyze", "parallax", "--depth-m", "0.3", "--json"});
  EXPECT_TRUE(close["rows"][0].at("below_min_visible_depth").get<bool>());
}

TEST(SchroersCli, ParallaxInsideTheRingIsInvalidNotANumber) {
  const auto j = json_of({"analyze", "parallax", "--depth-m", "0.1", "--json"});
  EXPECT_FALSE(j["rows"][0].at("valid").get<bool>());
  EXPECT_FALSE(j["rows"][0].contains("parallax_px"));
  const auto bad = omnicap({"analyze", "parallax", "--ipd-mm", "500"});
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_THAT(bad.err, HasSubstr("ring diameter"));
}

TEST(SchroersCli, ProjectFindsThePointOrSaysWhyNot) {
  const auto j = json_of({"project", "--omega-deg", "0", "--point", "3,0,0", "--json"});
  ASSERT_TRUE(j.at("visible").get<bool>());
  // omega = 0: the point straight ahead of the camera at alpha = 0, column of azimuth 0.
  EXPECT_NEAR(j.at("column").get<double>(), -0.5, 1e-9);
  EXPECT_NEAR(j.at("row").get<double>(), 511.5, 1e-9);
  const auto inside = json_of({"project", "--omega-deg", "9.2", "--point", "0.01,0,0", "--json"});
  EXPECT_FALSE(inside.at("visible").get<bool>());
  EXPECT_THAT(inside.at("reason").get<std::string>(), HasSubstr("viewing circle"));
  const auto outside_fov = omnicap({"project", "--omega-deg", "60", "--point", "1,0,0"});
  EXPECT_EQ(outside_fov.exit_code, 2);
  EXPECT_THAT(outside_fov.err, HasSubstr("--omega-deg"));
  EXPECT_EQ(omnicap({"project", "--omega-deg", "5", "--point", "1,0"}).exit_code, 2);
}

TEST(SchroersCli, InterpErrorSeriesShrinkWithDepth) {
  const auto j =
      json_of({"analyze", "interp-error", "--cameras", "20", "--hfov-deg", "100", "--size-px",
               "2000", "--depth-m", "0.202,1,4,16", "--elevation-deg", "0,30", "--json"});
  ASSERT_EQ(j.at("series").size(), 2u);
  for (const auto& series : j["series"]) {
    const auto& rows = series.at("rows");
    EXPECT_FALSE(rows[0].at("valid").get<bool>()) << "just outside the ring no two cameras see it";
    double previous = INFINITY;
    for (std::size_t i = 1; i < rows.size(); ++i) {
      const double e = rows[i].at("error_px").get<double>();
      EXPECT_LT(e, previous);
      EXPECT_NEAR(rows[i].at("error_pct_height").get<double>(), 100 * e / 2000, 1e-12);
      previous = e;
    }
  }
}

TEST(SchroersCli, PlotsAreWrittenAsSvgAndPng) {
  const fs::path dir = fs::temp_directory_path() / ("omnicap-plots-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::vector<std::pair<std::vector<std::string>, std::string>> cases{
      {{"analyze", "coverage"}, "coverage"},
      {{"analyze", "parallax"}, "parallax"},
      {{"analyze", "interp-error", "--hfov-deg", "80,100"}, "interp"}};
  for (const auto& [args, name] : cases) {
    for (const std::string ext : {".svg", ".png"}) {
      auto full = args;
      full.push_back("--plot");
      full.push_back((dir / (name + ext)).string());
      const auto r = omnicap(full);
      ASSERT_EQ(r.exit_code, 0) << name << ext << ": " << r.err;
      ASSERT_TRUE(fs::exists(dir / (name + ext)));
      EXPECT_GT(fs::file_size(dir / (name + ext)), 2000u);
    }
    std::ifstream svg(dir / (name + ".svg"));
    const std::string text((std::istreambuf_iterator<char>(svg)), std::istreambuf_iterator<char>());
    EXPECT_THAT(text, HasSubstr("<polyline"));
    EXPECT_THAT(text, HasSubstr("(m)"));  // the axis says its unit
  }
  const auto bad_ext = omnicap({"analyze", "coverage", "--plot", (dir / "x.gif").string()});
  EXPECT_EQ(bad_ext.exit_code, 2);
  EXPECT_THAT(bad_ext.err, HasSubstr("x.gif"));
  const auto bad_dir = omnicap({"analyze", "coverage", "--plot", "/nonexistent-dir/x.svg"});
  EXPECT_EQ(bad_dir.exit_code, 2);
  EXPECT_FALSE(fs::exists("/nonexistent-dir/.x.svg.partial"));
  fs::remove_all(dir);
}

}  // namespace
}  // namespace omnicap
