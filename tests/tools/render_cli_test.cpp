// omnicap render, run as a user runs it, on frames that `omnicap sim render` films of a small rig:
// the files and the render.json that describes them, 16-bit grey in and out, alpha dropped with a
// note, and every kind of bad input refused with exit 2, naming the file or option, leaving
// nothing behind; a failure while writing leaves no partial or half set either.

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "omnicap/config/rig.h"
#include "omnicap/core/coverage.h"
#include "omnicap/core/ring_camera.h"
#include "omnicap/pipeline/equirect.h"
#include "support/cli.h"
#include "support/small_rig.h"

namespace omnicap::test {
namespace {

using ::testing::HasSubstr;
namespace fs = std::filesystem;
using json = nlohmann::json;

constexpr int kCameras = 8;
constexpr int kSize = 128;
// 110 deg: half the field of view clears the 45 deg spacing, so the ring has stereo coverage.
config::Rig test_rig() {
  return small_rig(kCameras, kSize, 110);
}

std::vector<std::string> file_names(const fs::path& dir) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

/// One rig file and one set of frames of the indoor scene, filmed once for the whole suite.
class RenderCli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = std::make_unique<TempDir>("omnicap-render");
    ASSERT_TRUE(config::save_rig_file(test_rig(), rig_path()));
    const auto r = omnicap({"sim", "render", "--rig", rig_path().string(), "--scene",
                            std::string(OMNICAP_SOURCE_DIR) + "/config/scenes/indoor.yaml", "--out",
                            frames().string(), "--supersample", "1"});
    ASSERT_EQ(r.exit_code, 0) << r.err;
  }
  static void TearDownTestSuite() { dir_.reset(); }

  static fs::path rig_path() { return dir_->path() / "rig.yaml"; }
  static fs::path frames() { return dir_->path() / "frames"; }

  /// A copy of the frames, each passed through `convert`, in a new directory.
  static fs::path converted_frames(const std::string& name,
                                   const std::function<cv::Mat(const cv::Mat&)>& convert) {
    const fs::path out = dir_->path() / name;
    fs::create_directories(out);
    for (int i = 0; i < kCameras; ++i) {
      const std::string file = fmt::format("cam{:02d}.png", i);
      const cv::Mat image = cv::imread((frames() / file).string(), cv::IMREAD_UNCHANGED);
      EXPECT_TRUE(cv::imwrite((out / file).string(), convert(image)));
    }
    return out;
  }

  /// omnicap render of `frames_dir` into `out` with `extra` options; this rig and the preview
  /// quality unless `extra` names others.
  static ProcessResult render(const fs::path& frames_dir, const fs::path& out,
                              const std::vector<std::string>& extra = {}) {
    std::vector<std::string> args = {"render", "--frames", frames_dir.string(), "--out",
                                     out.string()};
    const auto given = [&](const std::string& option) {
      return std::find(extra.begin(), extra.end(), option) != extra.end();
    };
    if (!given("--rig")) args.insert(args.end(), {"--rig", rig_path().string()});
    if (!given("--quality")) args.insert(args.end(), {"--quality", "preview"});
    args.insert(args.end(), extra.begin(), extra.end());
    return omnicap(args);
  }

  static inline std::unique_ptr<TempDir> dir_;
};

TEST_F(RenderCli, WritesThePairTheSlicesAndARenderJsonThatDescribesThem) {
  TempDir dir("omnicap-render-out");
  const fs::path out = dir.path() / "new" / "out";  // created, parents too
  const auto r = render(frames(), out, {"--slices", "3", "--max-omega-deg", "20", "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(file_names(out),
            (std::vector<std::string>{"left.png", "render.json", "right.png", "slice_00.png",
                                      "slice_01.png", "slice_02.png", "stereo_tb.png"}))
      << "and no partial files left";
  const json info = read_json(out / "render.json");
  EXPECT_EQ(json::parse(r.out), info) << "--json prints render.json";

  const config::Rig rig = test_rig();
  const int n = static_cast<int>(std::lround(kTwoPi * rig.ideal.fy));
  EXPECT_EQ(info["schema_version"], 1);
  EXPECT_EQ(info["width"], n);
  EXPECT_EQ(info["height"], kSize);
  EXPECT_EQ(info["quality"], "preview");
  EXPECT_EQ(info["method"], "slice-mapping");
  EXPECT_EQ(info["trajectories"], "at-infinity") << "preview's";
  EXPECT_EQ(info["skip_agreeing_flow"], true);
  EXPECT_EQ(info["ipd_mm"], 64.0);
  EXPECT_EQ(info["scale"], 1.0);
  EXPECT_EQ(info["input"]["bits"], 8);
  EXPECT_EQ(info["input"]["channels"], 3);
  EXPECT_EQ(info["ideal"]["fy"].get<double>(), rig.ideal.fy);
  const double eye_deg = rad_to_deg(std::asin(0.032 / rig.radius_m));
  EXPECT_NEAR(info["eyes"]["omega_deg"].get<double>(), eye_deg, 1e-9);
  EXPECT_NEAR(info["eyes"]["left"]["column"].get<double>(),
              column_of_angle(rig.ideal, deg_to_rad(eye_deg)), 1e-9);
  EXPECT_NEAR(info["eyes"]["right"]["column"].get<double>(),
              column_of_angle(rig.ideal, -deg_to_rad(eye_deg)), 1e-9);

  // The slices in order of omega, -W .. W, each at its column.
  ASSERT_EQ(info["slices"].size(), 3u);
  const double omegas[] = {-20, 0, 20};
  for (int i = 0; i < 3; ++i) {
    const json& s = info["slices"][i];
    EXPECT_EQ(s["file"], fmt::format("slice_{:02d}.png", i));
    EXPECT_NEAR(s["omega_deg"].get<double>(), omegas[i], 1e-9);
    EXPECT_NEAR(s["column"].get<double>(), column_of_angle(rig.ideal, deg_to_rad(omegas[i])), 1e-9);
  }

  // Every image has the size render.json states; 8-bit RGB in, 8-bit RGB out.
  for (const char* name :
       {"left.png", "right.png", "slice_00.png", "slice_01.png", "slice_02.png"}) {
    const cv::Mat image = cv::imread((out / name).string(), cv::IMREAD_UNCHANGED);
    EXPECT_EQ(image.size(), cv::Size(n, kSize)) << name;
    EXPECT_EQ(image.type(), CV_8UC3) << name;
  }
  // stereo_tb is left over right, pixel for pixel.
  const cv::Mat left = cv::imread((out / "left.png").string(), cv::IMREAD_UNCHANGED);
  const cv::Mat right = cv::imread((out / "right.png").string(), cv::IMREAD_UNCHANGED);
  const cv::Mat stereo = cv::imread((out / "stereo_tb.png").string(), cv::IMREAD_UNCHANGED);
  ASSERT_EQ(stereo.size(), cv::Size(n, 2 * kSize));
  EXPECT_EQ(info["stereo"]["height"], 2 * kSize);
  EXPECT_EQ(cv::norm(stereo.rowRange(0, kSize), left, cv::NORM_INF), 0);
  EXPECT_EQ(cv::norm(stereo.rowRange(kSize, 2 * kSize), right, cv::NORM_INF), 0);
  EXPECT_GT(cv::norm(left, right, cv::NORM_INF), 0) << "the eyes differ";

  for (const char* stage : {"read", "rectify", "flow", "slice", "render", "write", "total"})
    EXPECT_GE(info["timings_ms"][stage].get<double>(), 0) << stage;

  // The coverage report: Eq. 17 for the rig's widest gap and the ideal camera's field of view.
  const json& cov = info["coverage"];
  const StereoCoverage expected =
      *minimum_visible_depth_for_spacing(deg_to_rad(45), rig.radius_m, horizontal_fov(rig.ideal));
  EXPECT_EQ(cov["stereo_coverage"], true);
  EXPECT_NEAR(cov["min_depth_from_center_m"].get<double>(), *expected.min_depth_from_center_m,
              1e-9);
  EXPECT_NEAR(cov["min_depth_from_ring_m"].get<double>(), *expected.min_depth_from_ring_m, 1e-9);
  ASSERT_EQ(cov["slices"].size(), 5u);
  EXPECT_EQ(cov["slices"][0]["file"], "left.png");
  EXPECT_EQ(cov["slices"][4]["file"], "slice_02.png");
  for (const json& s : cov["slices"]) {
    const double f = s["unsupported_fraction"].get<double>();
    const double out_of_view = s["out_of_view_fraction"].get<double>();
    EXPECT_GE(f, 0);
    EXPECT_GE(out_of_view, 0);
    EXPECT_LE(f + out_of_view, 1);
    for (const json& region : s["regions"]) {
      const int x = region["box"][0], y = region["box"][1];
      const int w = region["box"][2], h = region["box"][3];
      EXPECT_TRUE(x >= 0 && y >= 0 && w > 0 && h > 0 && x + w <= n && y + h <= kSize) << region;
      EXPECT_NEAR(region["azimuth_deg"][0].get<double>(), 360.0 * x / n, 1e-9);
      EXPECT_NEAR(region["azimuth_deg"][1].get<double>(), 360.0 * (x + w) / n, 1e-9);
    }
  }
  for (const char* field : {"strip_fraction", "flowed_fraction", "skipped_fraction"}) {
    const double f = info["flow_usage"][field].get<double>();
    EXPECT_TRUE(f >= 0 && f <= 1) << field << " " << f;
  }
  // Progress on stderr (not a terminal: whole lines), then the summary.
  EXPECT_THAT(r.err, HasSubstr("render: reading frames"));
  EXPECT_THAT(
      r.err, HasSubstr(fmt::format("-> {}: {}x{} stereo pair + 3 slices", out.string(), n, kSize)));
}

TEST_F(RenderCli, SixteenBitGreyFramesGiveSixteenBitGreyImagesAtTheWorkingScaleAndSettings) {
  const fs::path grey16 = converted_frames("grey16", [](const cv::Mat& bgr) {
    cv::Mat grey, wide;
    cv::cvtColor(bgr, grey, cv::COLOR_BGR2GRAY);
    grey.convertTo(wide, CV_16U, 257);
    return wide;
  });
  TempDir dir("omnicap-render-out");
  const auto r = render(grey16, dir.path(), {"--scale", "0.5", "--no-skip-flow", "--threads", "1"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json info = read_json(dir.path() / "render.json");
  const Intrinsics ideal = scaled_intrinsics(test_rig().ideal, 0.5);
  const int n = static_cast<int>(std::lround(kTwoPi * ideal.fy));
  EXPECT_EQ(info["scale"], 0.5);
  EXPECT_EQ(info["width"], n);
  EXPECT_EQ(info["height"], ideal.height);
  EXPECT_EQ(info["ideal"]["fx"].get<double>(), ideal.fx);
  EXPECT_EQ(info["ideal"]["cx"].get<double>(), ideal.cx);
  EXPECT_EQ(info["input"]["bits"], 16);
  EXPECT_EQ(info["input"]["channels"], 1);
  EXPECT_EQ(info["slices"].size(), 0u);
  EXPECT_EQ(info["skip_agreeing_flow"], false);
  EXPECT_EQ(info["threads"], 1);
  for (const char* name : {"left.png", "right.png"}) {
    const cv::Mat image = cv::imread((dir.path() / name).string(), cv::IMREAD_UNCHANGED);
    EXPECT_EQ(image.type(), CV_16UC1) << name;
    EXPECT_EQ(image.size(), cv::Size(n, ideal.height)) << name;
  }
  const cv::Mat stereo = cv::imread((dir.path() / "stereo_tb.png").string(), cv::IMREAD_UNCHANGED);
  EXPECT_EQ(stereo.type(), CV_16UC1);
  EXPECT_EQ(stereo.size(), cv::Size(n, 2 * ideal.height));
}

TEST_F(RenderCli, AlphaIsDroppedWithANote) {
  const fs::path bgra = converted_frames("bgra", [](const cv::Mat& bgr) {
    cv::Mat out;
    cv::cvtColor(bgr, out, cv::COLOR_BGR2BGRA);
    return out;
  });
  TempDir dir("omnicap-render-out");
  const auto r = render(bgra, dir.path(), {"--method", "nearest-camera", "--scale", "0.5"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.err, HasSubstr((bgra / "cam00.png").string() + ": 4 channels, alpha dropped"));
  EXPECT_EQ(cv::imread((dir.path() / "left.png").string(), cv::IMREAD_UNCHANGED).type(), CV_8UC3);
  EXPECT_EQ(read_json(dir.path() / "render.json")["method"], "nearest-camera");
}

/// PSNR of row `row` of two 8-bit images of one size, in dB (99 when equal).
double row_psnr(const cv::Mat& a, const cv::Mat& b, int row) {
  const double mse =
      cv::norm(a.row(row), b.row(row), cv::NORM_L2SQR) / static_cast<double>(a.cols * a.channels());
  return mse == 0 ? 99 : 10 * std::log10(255.0 * 255.0 / mse);
}

TEST_F(RenderCli, EquirectRowsScoreAsTheCylindricalRenderAgainstTheTruthAndTheRestIsBlack) {
  TempDir dir("omnicap-render-equirect");
  ASSERT_EQ(render(frames(), dir.path() / "cyl", {"--quality", "balanced"}).exit_code, 0);
  const auto r =
      render(frames(), dir.path() / "eq", {"--quality", "balanced", "--projection", "equirect"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const config::Rig rig = test_rig();
  const SliceSize slice = slice_size(rig.ideal);
  const auto projection = pipeline::EquirectProjection::create(rig.ideal, slice, 0, false);
  ASSERT_TRUE(projection);
  const pipeline::EquirectLayout& layout = projection->layout();
  EXPECT_EQ(layout.width, slice.width + slice.width % 2);
  const json info = read_json(dir.path() / "eq" / "render.json");
  EXPECT_EQ(info["projection"], "equirect");
  EXPECT_EQ(info["width"], layout.width);
  EXPECT_EQ(info["height"], layout.width / 2);
  EXPECT_EQ(info["equirect"]["rows_with_content"]["first"], layout.content.first);
  EXPECT_EQ(info["equirect"]["rows_with_content"]["count"], layout.content.count);
  EXPECT_EQ(info["equirect"]["cropped"], false);
  ASSERT_GT(layout.content.count, 0);
  ASSERT_LT(layout.content.count, layout.full_height) << "the cameras do not see the poles";

  for (const char* eye : {"left.png", "right.png"}) {
    const cv::Mat truth = cv::imread((frames() / "truth" / eye).string(), cv::IMREAD_COLOR);
    const cv::Mat cylindrical = cv::imread((dir.path() / "cyl" / eye).string(), cv::IMREAD_COLOR);
    const cv::Mat equirect = cv::imread((dir.path() / "eq" / eye).string(), cv::IMREAD_COLOR);
    ASSERT_EQ(equirect.size(), cv::Size(layout.width, layout.full_height)) << eye;
    cv::Mat truth_equirect;
    projection->project(truth, truth_equirect);
    double worst_margin_db = 99;
    for (int row = 0; row < equirect.rows; ++row) {
      const bool content =
          row >= layout.content.first && row < layout.content.first + layout.content.count;
      if (!content) {
        EXPECT_EQ(cv::norm(equirect.row(row), cv::NORM_INF), 0)
            << eye << " row " << row << " is black";
        continue;
      }
      // The slice rows this row interpolates between, and the cylindrical render's score there.
      const double k = slice_row_of_elevation(rig.ideal, equirect_row_elevation(row, layout.width));
      const int k0 = std::clamp(static_cast<int>(std::floor(k)), 0, slice.height - 1);
      const int k1 = std::min(k0 + 1, slice.height - 1);
      const double own =
          std::min(row_psnr(cylindrical, truth, k0), row_psnr(cylindrical, truth, k1));
      const double got = row_psnr(equirect, truth_equirect, row);
      EXPECT_GE(got, own - 0.5) << eye << " row " << row << " (slice rows " << k0 << ", " << k1
                                << ")";
      worst_margin_db = std::min(worst_margin_db, got - own);
    }
    RecordProperty(fmt::format("{}_worst_row_margin_db", eye), std::to_string(worst_margin_db));
  }
}

TEST_F(RenderCli, CropKeepsTheRowsWithContentGrownToEvenAndSaysWhichInRenderJson) {
  TempDir dir("omnicap-render-crop");
  ASSERT_EQ(render(frames(), dir.path() / "full", {"--projection", "equirect"}).exit_code, 0);
  const auto r = render(frames(), dir.path() / "crop", {"--projection", "equirect", "--crop"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json info = read_json(dir.path() / "crop" / "render.json");
  const json& e = info["equirect"];
  EXPECT_EQ(e["cropped"], true);
  const int first = e["rows"]["first"];
  const int count = e["rows"]["count"];
  EXPECT_EQ(count % 2, 0);
  EXPECT_LE(first, e["rows_with_content"]["first"].get<int>());
  EXPECT_LE(e["rows_with_content"]["count"].get<int>(), count);
  EXPECT_LE(count, e["rows_with_content"]["count"].get<int>() + 1);
  EXPECT_EQ(info["height"], count);
  const cv::Mat full =
      cv::imread((dir.path() / "full" / "left.png").string(), cv::IMREAD_UNCHANGED);
  const cv::Mat crop =
      cv::imread((dir.path() / "crop" / "left.png").string(), cv::IMREAD_UNCHANGED);
  ASSERT_EQ(crop.rows, count);
  EXPECT_EQ(cv::norm(crop, full.rowRange(first, first + count), cv::NORM_INF), 0);
  const cv::Mat stereo =
      cv::imread((dir.path() / "crop" / "stereo_tb.png").string(), cv::IMREAD_UNCHANGED);
  EXPECT_EQ(stereo.rows, 2 * count);
  // The bounds a video would carry: the rows cropped away, as fractions of the sphere's height.
  const double h = e["full_height"];
  EXPECT_NEAR(e["bound_top"].get<double>() / 4294967296.0, first / h, 1e-9);
  EXPECT_NEAR(e["bound_bottom"].get<double>() / 4294967296.0, (h - first - count) / h, 1e-9);

  for (const auto& [args, says] : std::vector<std::pair<std::vector<std::string>, std::string>>{
           {{"--crop"}, "--crop goes with --projection equirect"},
           {{"--projection", "equirect", "--width", "301"}, "must be even"},
           {{"--projection", "sphere"}, "unknown projection 'sphere'"},
           {{"--video", "x.mp4"}, "--video goes with --take"}}) {
    const auto bad = render(frames(), dir.path() / "bad", args);
    EXPECT_EQ(bad.exit_code, 2) << says;
    EXPECT_THAT(bad.err, HasSubstr(says));
  }
}

TEST_F(RenderCli, RefusesBadInputWithExitTwoNamingTheFileOrOptionAndWritesNothing) {
  // Frame directories with one thing wrong each.
  const auto with = [&](const std::string& name, int camera,
                        const std::function<void(const fs::path&)>& spoil) {
    const fs::path d = converted_frames(name, [](const cv::Mat& m) { return m; });
    spoil(d / fmt::format("cam{:02d}.png", camera));
    return d;
  };
  const fs::path missing = with("missing", 3, [](const fs::path& p) { fs::remove(p); });
  const fs::path garbage = with(
      "garbage", 2, [](const fs::path& p) { std::ofstream(p, std::ios::trunc) << "not a png"; });
  const fs::path small = with("small", 1, [](const fs::path& p) {
    cv::Mat image = cv::imread(p.string()), half;
    cv::resize(image, half, {kSize / 2, kSize / 2});
    cv::imwrite(p.string(), half);
  });
  const fs::path mixed = with("mixed", 5, [](const fs::path& p) {
    cv::Mat image = cv::imread(p.string()), wide;
    image.convertTo(wide, CV_16U, 257);
    cv::imwrite(p.string(), wide);
  });
  struct Case {
    fs::path frames;
    std::vector<std::string> args;
    std::string message;
  };
  const std::vector<Case> cases = {
      {missing, {}, (missing / "cam03.png").string() + ": missing"},
      {garbage, {}, (garbage / "cam02.png").string() + ": cannot be read as an image"},
      {small, {}, (small / "cam01.png").string() + ": 64x64 pixels, but camera cam01 is 128x128"},
      {mixed,
       {},
       (mixed / "cam05.png").string() + ": 16-bit RGB, but " + (mixed / "cam00.png").string() +
           " is 8-bit RGB"},
      {frames() / "nowhere",
       {},
       "--frames " + (frames() / "nowhere").string() + ": not a directory"},
      {frames(), {"--scale", "0"}, "--scale 0: must be in (0, 1]"},
      {frames(), {"--scale", "1.5"}, "--scale 1.5: must be in (0, 1]"},
      {frames(), {"--slices", "1", "--max-omega-deg", "5"}, "--slices 1: at least 2"},
      {frames(), {"--slices=-2", "--max-omega-deg", "5"}, "--slices -2: at least 2"},
      {frames(), {"--slices", "3"}, "--slices and --max-omega-deg go together"},
      {frames(), {"--max-omega-deg", "5"}, "--slices and --max-omega-deg go together"},
      {frames(),
       {"--slices", "2", "--max-omega-deg", "70"},
       "--max-omega-deg 70: omega 70.000 deg: outside the ideal camera's field of view"},
      {frames(), {"--slices", "2", "--max-omega-deg", "0"}, "--max-omega-deg 0: must be positive"},
      {frames(),
       {"--ipd-mm", "500"},
       "--ipd-mm 500: 500 mm is not less than the ring diameter 400 mm"},
      {frames(), {"--ipd-mm", "0"}, "--ipd-mm 0: must be positive"},
      {frames(), {"--quality", "fast"}, "--quality fast: "},
      {frames(), {"--method", "magic"}, "--method magic: "},
      {frames(), {"--rig", (frames() / "no-rig.yaml").string()}, "no-rig.yaml: cannot open"},
  };
  TempDir dir("omnicap-render-out");
  const fs::path out = dir.path() / "out";
  for (const Case& c : cases) {
    const auto r = render(c.frames, out, c.args);
    EXPECT_EQ(r.exit_code, 2) << c.message << "\n" << r.err;
    EXPECT_THAT(r.err, HasSubstr(c.message));
    EXPECT_FALSE(fs::exists(out)) << c.message << ": nothing is written for bad input";
  }
  // Without --rig the built-in sim16 is the rig, whose cameras are larger than these frames.
  const auto r = omnicap({"render", "--frames", frames().string(), "--out", out.string(), "--scale",
                          "0.25", "--quality", "preview"});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_THAT(r.err, HasSubstr((frames() / "cam00.png").string() +
                               ": 128x128 pixels, but camera cam00 is 1024x1024 in built-in "
                               "sim16"));
  EXPECT_FALSE(fs::exists(out));
}

TEST_F(RenderCli, AFailureWhileWritingLeavesNoPartialFileAndNoHalfSet) {
  TempDir dir("omnicap-render-out");
  // A directory where right.png should go: left.png is renamed first, then right.png fails.
  fs::create_directories(dir.path() / "right.png" / "in-the-way");
  const auto r = render(frames(), dir.path(), {"--method", "nearest-camera", "--scale", "0.5"});
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_THAT(r.err, HasSubstr("right.png"));
  EXPECT_EQ(file_names(dir.path()), (std::vector<std::string>{"right.png"}))
      << "no left.png, render.json or hidden partial directory";
}

}  // namespace
}  // namespace omnicap::test
