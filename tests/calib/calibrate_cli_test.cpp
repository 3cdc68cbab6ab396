// omnicap calibrate board | intrinsics run as a user runs them: the printed board's PNG and its
// metadata, a two-camera rig calibrated from the sim's chessboard views (the written rig, the
// --json report, the coverage pictures), and bad input refused with exit 2 naming the camera,
// file or field, with nothing written.

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "board_views.h"
#include "omnicap/calib/board.h"
#include "omnicap/calib/intrinsics.h"
#include "omnicap/config/rig.h"
#include "support/cli.h"

namespace omnicap::test {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;
using ::testing::HasSubstr;
using ::testing::Not;

constexpr int kViews = kCalibViews;

/// The nominal rig: two cameras of the truth lens's size with round-number intrinsics.
config::Rig nominal_rig() {
  config::Rig rig;
  rig.name = "pair";
  rig.radius_m = 0.2;
  for (int i = 0; i < 2; ++i) {
    config::CameraSpec c;
    c.id = i == 0 ? "cam00" : "cam01";
    c.alpha_deg = 180.0 * i;
    c.intrinsics = {640, 480, 620.0, 620.0, 319.5, 239.5};
    rig.cameras.push_back(c);
  }
  rig.ideal = config::mean_intrinsics(rig.cameras);
  return rig;
}

std::vector<unsigned char> file_bytes(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), {}};
}

/// The data of the first chunk of this type in a PNG file, or nothing.
std::string png_chunk(const std::vector<unsigned char>& png, const char* type) {
  for (std::size_t at = 8; at + 12 <= png.size();) {
    const std::uint32_t length =
        (std::uint32_t(png[at]) << 24) | (png[at + 1] << 16) | (png[at + 2] << 8) | png[at + 3];
    if (std::memcmp(&png[at + 4], type, 4) == 0) {
      return std::string(png.begin() + static_cast<long>(at) + 8,
                         png.begin() + static_cast<long>(at + 8 + length));
    }
    at += 12 + length;
  }
  return {};
}

std::string file_text(const fs::path& path) {
  const std::vector<unsigned char> bytes = file_bytes(path);
  return {bytes.begin(), bytes.end()};
}

class CalibrateCli : public ::testing::Test {
 protected:
  void SetUp() override {
    board_ = dir_.write("board.yaml", config::board_to_yaml(chessboard()));
    rig_ = dir_.path() / "rig.yaml";
    const auto saved = config::save_rig_file(nominal_rig(), rig_);
    ASSERT_TRUE(saved) << saved.error().message();
    images_ = dir_.path() / "views";
    for (const char* id : {"cam00", "cam01"}) {
      fs::create_directories(images_ / id);
      for (const auto& f : cached_views(chessboard(), kViews))
        fs::copy(f, images_ / id / f.filename());
    }
    out_ = dir_.path() / "calibrated.yaml";
  }

  ProcessResult intrinsics(std::vector<std::string> extra = {}) const {
    std::vector<std::string> args = {"calibrate", "intrinsics",     "--board", board_.string(),
                                     "--images",  images_.string(), "--rig",   rig_.string(),
                                     "--out",     out_.string()};
    args.insert(args.end(), extra.begin(), extra.end());
    return omnicap(args);
  }

  /// Exit 2 with the message, and no rig or coverage pictures written.
  void expect_refused(const ProcessResult& r, const std::string& message) const {
    EXPECT_EQ(r.exit_code, 2) << r.err;
    EXPECT_THAT(r.err, HasSubstr(message));
    EXPECT_FALSE(fs::exists(out_));
    EXPECT_FALSE(fs::exists(dir_.path() / "calibrated.coverage"));
  }

  TempDir dir_{"omnicap-calibrate"};
  fs::path board_, rig_, images_, out_;
};

TEST_F(CalibrateCli, CalibratesTheRigAndReports) {
  const auto r = intrinsics({"--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json report = json::parse(r.out);
  ASSERT_EQ(report["cameras"].size(), 2u);
  EXPECT_GT(report["seconds"].get<double>(), 0);
  EXPECT_LT(report["rms_px"].get<double>(), 0.3);
  const auto rig = config::load_rig_file(out_);
  ASSERT_TRUE(rig) << rig.error().message();
  const Intrinsics truth = truth_intrinsics();
  for (std::size_t i = 0; i < 2; ++i) {
    const json& c = report["cameras"][i];
    EXPECT_EQ(c["id"], nominal_rig().cameras[i].id);
    EXPECT_EQ(c["views_used"], kViews);
    EXPECT_TRUE(c["views_rejected"].empty()) << c["views_rejected"];
    EXPECT_EQ(c["views"].size(), static_cast<std::size_t>(kViews));
    EXPECT_LT(c["rms_px"].get<double>(), 0.3);
    EXPECT_FALSE(c["coverage"]["poor"].get<bool>());
    EXPECT_TRUE(fs::exists(c["coverage"]["picture"].get<std::string>()));
    const config::CameraSpec& cam = rig->cameras[i];
    EXPECT_NEAR(cam.intrinsics.fx / truth.fx, 1, 0.002);
    EXPECT_NEAR(cam.intrinsics.fy / truth.fy, 1, 0.002);
    EXPECT_NEAR(cam.intrinsics.cx, truth.cx, 2);
    EXPECT_NEAR(cam.intrinsics.cy, truth.cy, 2);
    EXPECT_LT(calib::max_model_difference_px(truth, truth_distortion(), cam.intrinsics,
                                             cam.distortion, 8),
              0.5);
    EXPECT_DOUBLE_EQ(c["intrinsics"]["fx"].get<double>(), cam.intrinsics.fx);
    // Everything else is kept.
    EXPECT_EQ(cam.id, nominal_rig().cameras[i].id);
    EXPECT_EQ(cam.alpha_deg, nominal_rig().cameras[i].alpha_deg);
    EXPECT_EQ(cam.pose, nominal_rig().cameras[i].pose);
  }
  EXPECT_EQ(rig->name, "pair");
  const cv::Mat picture = cv::imread((dir_.path() / "calibrated.coverage" / "cam00.png").string());
  EXPECT_EQ(picture.cols, 640);
  // Without --json the report is text on stdout.
  const auto text = intrinsics();
  ASSERT_EQ(text.exit_code, 0) << text.err;
  EXPECT_THAT(text.out, HasSubstr("cam01: rms"));
  EXPECT_THAT(text.out, HasSubstr("coverage: "));
}

TEST_F(CalibrateCli, ViewsWithoutABoardAreRejectedAndTooFewFail) {
  // cam01 keeps 5 views with the board; the others show none.
  int kept = 0;
  for (const auto& e : fs::directory_iterator(images_ / "cam01")) {
    if (++kept <= 5) continue;
    cv::imwrite(e.path().string(), cv::Mat(480, 640, CV_8U, cv::Scalar(128)));
  }
  const auto r = intrinsics();
  expect_refused(r, fmt::format("cam01: 5 usable views of {}; at least 8 are needed", kViews));
  EXPECT_THAT(r.out, HasSubstr(": board not found"));
  // With a lower bar the same views do: the empty ones are listed with the reason.
  const auto low = intrinsics({"--min-views", "5", "--json"});
  ASSERT_EQ(low.exit_code, 0) << low.err;
  const json report = json::parse(low.out);
  const json& cam01 = report["cameras"][1];
  EXPECT_EQ(cam01["views_used"], 5);
  ASSERT_EQ(cam01["views_rejected"].size(), static_cast<std::size_t>(kViews - 5));
  EXPECT_THAT(cam01["views_rejected"][0]["reason"].get<std::string>(),
              HasSubstr("board not found"));
}

TEST_F(CalibrateCli, RefusesImagesOfTheWrongSize) {
  const fs::path bad = images_ / "cam01" / "view_03.png";
  cv::imwrite(bad.string(), cv::Mat(240, 320, CV_8U, cv::Scalar(128)));
  expect_refused(intrinsics(), bad.string() + ": 320 x 240 px, but camera cam01 of");
}

TEST_F(CalibrateCli, RefusesAMissingOrAnUnknownCameraFolder) {
  fs::rename(images_ / "cam01", images_ / "cam09");
  expect_refused(intrinsics(), "folder 'cam09' is not a camera of");
  fs::remove_all(images_ / "cam09");
  expect_refused(intrinsics(), "camera cam01 of " + rig_.string() + ": no folder");
}

TEST_F(CalibrateCli, RefusesAnImpossibleBoard) {
  dir_.write("board.yaml",
             "{ type: charuco, cols: 9, rows: 6, square_m: 0.04, marker_m: 0.05, "
             "dictionary: DICT_5X5_100 }");
  expect_refused(intrinsics(), "marker_m: 0.05 must be smaller than square_m 0.04");
}

TEST_F(CalibrateCli, FisheyeModelWritesTheFisheyeFieldAndPinholeTheDistortion) {
  // One fisheye camera of about 150 degrees (board_views.h), whose rig file still holds a
  // pinhole `distortion`: --model fisheye replaces it with `fisheye`.
  const Intrinsics truth = fisheye_truth_intrinsics();
  const Distortion truth_d = fisheye_truth_distortion();
  config::Rig rig = nominal_rig();
  rig.cameras.resize(1);
  rig.cameras[0].intrinsics = {1024, 1024, 550.0, 550.0, 511.5, 511.5};
  rig.cameras[0].distortion = Distortion{-0.1, 0.01, 0, 0, 0};
  rig.cameras[0].distortion_given = true;
  rig.ideal = config::mean_intrinsics(rig.cameras);
  ASSERT_TRUE(config::save_rig_file(rig, rig_));
  fs::remove_all(images_);
  fs::create_directories(images_ / "cam00");
  for (const auto& f : cached_views(chessboard(), 20, truth, truth_d))
    fs::copy(f, images_ / "cam00" / f.filename());

  const auto r = intrinsics({"--model", "fisheye", "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json report = json::parse(r.out);
  EXPECT_EQ(report["model"], "fisheye");
  ASSERT_EQ(report["cameras"].size(), 1u);
  const json& c = report["cameras"][0];
  EXPECT_EQ(c["model"], "fisheye");
  EXPECT_EQ(c["fisheye"].size(), 4u);
  EXPECT_FALSE(c.contains("distortion")) << c;
  EXPECT_LT(c["rms_px"].get<double>(), 0.3);
  const std::string text = file_text(out_);
  EXPECT_THAT(text, HasSubstr("    fisheye: ["));
  EXPECT_THAT(text, ::testing::Not(HasSubstr("distortion:")));
  const auto written = config::load_rig_file(out_);
  ASSERT_TRUE(written) << written.error().message();
  const config::CameraSpec& cam = written->cameras[0];
  EXPECT_EQ(cam.distortion.model, LensModel::fisheye);
  EXPECT_EQ(cam.distortion.fisheye[0], c["fisheye"][0].get<double>());
  EXPECT_NEAR(cam.intrinsics.fx / truth.fx, 1, 0.002);
  EXPECT_NEAR(cam.intrinsics.fy / truth.fy, 1, 0.002);
  EXPECT_NEAR(cam.intrinsics.cx, truth.cx, 2);
  EXPECT_NEAR(cam.intrinsics.cy, truth.cy, 2);
  EXPECT_LT(calib::max_model_difference_px(truth, truth_d, cam.intrinsics, cam.distortion, 8), 0.5);

  // And back: a camera whose rig holds `fisheye`, calibrated with --model pinhole from the
  // pinhole lens' views, gets `distortion` and loses `fisheye`.
  config::Rig pinhole = nominal_rig();
  pinhole.cameras.resize(1);
  pinhole.cameras[0].distortion = Distortion::fisheye_lens({0.01, 0, 0, 0});
  pinhole.ideal = config::mean_intrinsics(pinhole.cameras);
  ASSERT_TRUE(config::save_rig_file(pinhole, rig_));
  fs::remove_all(images_);
  fs::create_directories(images_ / "cam00");
  for (const auto& f : cached_views(chessboard(), kViews))
    fs::copy(f, images_ / "cam00" / f.filename());
  fs::remove(out_);
  const auto p = intrinsics({"--model", "pinhole", "--json"});
  ASSERT_EQ(p.exit_code, 0) << p.err;
  const json pinhole_report = json::parse(p.out);
  EXPECT_EQ(pinhole_report["model"], "pinhole");
  EXPECT_EQ(pinhole_report["cameras"][0]["distortion"].size(), 5u);
  EXPECT_FALSE(pinhole_report["cameras"][0].contains("fisheye"));
  const std::string pinhole_text = file_text(out_);
  EXPECT_THAT(pinhole_text, HasSubstr("    distortion: ["));
  EXPECT_THAT(pinhole_text, ::testing::Not(HasSubstr("fisheye:")));
  const auto back = config::load_rig_file(out_);
  ASSERT_TRUE(back) << back.error().message();
  EXPECT_EQ(back->cameras[0].distortion.model, LensModel::pinhole);
  EXPECT_LT(
      calib::max_model_difference_px(truth_intrinsics(), truth_distortion(),
                                     back->cameras[0].intrinsics, back->cameras[0].distortion, 8),
      0.5);
}

TEST(CalibrateBoardCli, WritesAPrintableBoardWithItsSize) {
  TempDir dir("omnicap-board-png");
  for (const config::Board& board : {chessboard(), charuco_board()}) {
    const auto board_file = dir.write("b.yaml", config::board_to_yaml(board));
    const fs::path png = dir.path() / "board.png";
    const auto r = omnicap({"calibrate", "board", "--board", board_file.string(), "--out",
                            png.string(), "--dpi", "150"});
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_THAT(r.err, HasSubstr("printed at 150 dpi"));
    EXPECT_THAT(r.err, Not(HasSubstr("warning")));
    const std::vector<unsigned char> bytes = file_bytes(png);
    const std::string phys = png_chunk(bytes, "pHYs");
    ASSERT_EQ(phys.size(), 9u);
    const auto be32 = [&](std::size_t at) {
      return (std::uint32_t(static_cast<unsigned char>(phys[at])) << 24) |
             (std::uint32_t(static_cast<unsigned char>(phys[at + 1])) << 16) |
             (std::uint32_t(static_cast<unsigned char>(phys[at + 2])) << 8) |
             std::uint32_t(static_cast<unsigned char>(phys[at + 3]));
    };
    EXPECT_EQ(be32(0), 5906u);  // round(150 / 0.0254)
    EXPECT_EQ(be32(4), 5906u);
    EXPECT_EQ(phys[8], 1);  // per metre
    EXPECT_THAT(png_chunk(bytes, "tEXt"), HasSubstr("printed at 150 dpi"));
    // The picture is the board: OpenCV finds all its corners, a square is square_m at the dpi.
    const cv::Mat image = cv::imread(png.string(), cv::IMREAD_GRAYSCALE);
    const int square = static_cast<int>(std::lround(board.square_m * 5906));
    EXPECT_EQ(image.cols, (board.cols + 2) * square);
    EXPECT_EQ(image.rows, (board.rows + 2) * square);
    const auto corners = calib::detect_board(board, image);
    ASSERT_TRUE(corners) << corners.error().reason;
    EXPECT_EQ(static_cast<int>(corners->ids.size()), board.inner_cols() * board.inner_rows());
    EXPECT_NEAR(corners->image.front().x, 2 * square - 0.5, 0.6);
  }
  // Markers 0.75 of the square: written, with a warning that names the file and the field.
  config::Board thin = charuco_board();
  thin.marker_m = 0.75 * thin.square_m;
  const auto thin_file = dir.write("thin.yaml", config::board_to_yaml(thin));
  const auto warned = omnicap({"calibrate", "board", "--board", thin_file.string(), "--out",
                               (dir.path() / "thin.png").string()});
  EXPECT_EQ(warned.exit_code, 0) << warned.err;
  EXPECT_THAT(warned.err, HasSubstr("warning: " + thin_file.string() + ": marker_m"));
  EXPECT_THAT(warned.err, HasSubstr("0.75 of square_m"));
  const auto unwritable =
      omnicap({"calibrate", "board", "--board",
               dir.write("c.yaml", config::board_to_yaml(chessboard())).string(), "--out",
               "/nonexistent/dir/board.png"});
  EXPECT_EQ(unwritable.exit_code, 2);
  EXPECT_THAT(unwritable.err, HasSubstr("--out /nonexistent/dir/board.png: the directory"));
}

}  // namespace
}  // namespace omnicap::test
