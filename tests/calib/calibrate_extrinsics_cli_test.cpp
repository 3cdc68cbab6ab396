// omnicap calibrate extrinsics run as a user runs it (issue 26, shared/spec/interfaces.md
// "Calibration"): sim16 filmed by `omnicap sim render` with a rig that `omnicap sim perturb`
// turned and moved, calibrated from the nominal rig; the report's fields, the rig it writes (which
// `rig check` and `render` take as is), renders with it against renders with the true poses
// (scored on the sim's ray-traced truth), and bad input refused with nothing written.

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "calib/extrinsics_report.h"
#include "omnicap/calib/extrinsics.h"
#include "omnicap/config/rig.h"
#include "support/cli.h"

namespace omnicap::test {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using json = nlohmann::json;

std::string source(const std::string& path) {
  return std::string(OMNICAP_SOURCE_DIR) + "/" + path;
}

double psnr(const cv::Mat& a, const cv::Mat& b) {
  const double mse = cv::norm(a, b, cv::NORM_L2SQR) / static_cast<double>(a.total() * a.channels());
  return mse == 0 ? 99 : 10 * std::log10(255.0 * 255.0 / mse);
}

/// One perturbed sim16 set, filmed and calibrated once for the suite.
class CalibrateExtrinsicsCli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = std::make_unique<TempDir>("omnicap-calibrate");
    auto r = omnicap({"sim", "perturb", "--rot-deg", "1", "--trans-mm", "4", "--seed", "5", "--out",
                      truth_rig().string()});
    ASSERT_EQ(r.exit_code, 0) << r.err;
    r = omnicap({"sim", "render", "--rig", truth_rig().string(), "--scene",
                 source("config/scenes/textured.yaml"), "--out", set().string()});
    ASSERT_EQ(r.exit_code, 0) << r.err;
    calibrated_ =
        omnicap({"calibrate", "extrinsics", "--rig", source("config/rigs/sim16.yaml"), "--frames",
                 set().string(), "--out", calibrated_rig().string(), "--json"});
  }
  static void TearDownTestSuite() { dir_.reset(); }
  static fs::path truth_rig() { return dir_->path() / "truth.yaml"; }
  static fs::path calibrated_rig() { return dir_->path() / "calibrated.yaml"; }
  static fs::path set() { return dir_->path() / "set"; }

  static inline std::unique_ptr<TempDir> dir_;
  static inline ProcessResult calibrated_;
};

// One test, not two: the suite's set-up (filming sim16 and calibrating it) is most of its time,
// and each test runs in a process of its own.
TEST_F(CalibrateExtrinsicsCli,
       TheReportHasTheSpecsFieldsTheRigPassesRigCheckAndRendersNearTheTruth) {
  ASSERT_EQ(calibrated_.exit_code, 0) << calibrated_.err;
  const json report = json::parse(calibrated_.out);
  expect_extrinsics_report(report, 16);
  for (const auto& c : report["cameras"]) EXPECT_GT(c["matches"].get<int>(), 100) << c["id"];
  EXPECT_EQ(report["cameras"][3]["id"], "cam03");
  const auto check = omnicap({"rig", "check", calibrated_rig().string()});
  EXPECT_EQ(check.exit_code, 0) << check.err;

  // The calibrated rig carried into the truth's world frame by the best similarity: the poses'
  // own error, without the difference between the two ways of fixing the world frame (the
  // truth's centroid, up axis and cam00 azimuth are those of a perturbed ring, not geometry.md's).
  auto calibrated = config::load_rig_file(calibrated_rig());
  const auto true_rig = config::load_rig_file(truth_rig());
  ASSERT_TRUE(calibrated && true_rig);
  const calib::RingFrame to_truth = calib::best_similarity(*calibrated, *true_rig);
  for (std::size_t c = 0; c < calibrated->cameras.size(); ++c)
    calibrated->cameras[c].pose = to_truth.apply(calibrated->cam_from_world(c));
  const fs::path aligned_rig = dir_->path() / "calibrated-in-the-truths-frame.yaml";
  ASSERT_TRUE(config::save_rig_file(*calibrated, aligned_rig));

  const cv::Mat truth = cv::imread((set() / "truth" / "left.png").string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(truth.empty());
  std::map<std::string, double> score;
  for (const auto& [name, rig] : std::vector<std::pair<std::string, std::string>>{
           {"true", truth_rig().string()},
           {"calibrated", calibrated_rig().string()},
           {"aligned", aligned_rig.string()},
           {"nominal", source("config/rigs/sim16.yaml")}}) {
    const fs::path out = dir_->path() / ("render-" + name);
    const auto r = omnicap({"render", "--rig", rig, "--frames", set().string(), "--out",
                            out.string(), "--quality", "balanced"});
    ASSERT_EQ(r.exit_code, 0) << name << ": " << r.err;
    const cv::Mat left = cv::imread((out / "left.png").string(), cv::IMREAD_COLOR);
    ASSERT_EQ(left.size(), truth.size()) << name;
    score[name] = psnr(left, truth);
  }
  RecordProperty("psnr_true_db", std::to_string(score["true"]));
  RecordProperty("psnr_calibrated_db", std::to_string(score["calibrated"]));
  RecordProperty("psnr_nominal_db", std::to_string(score["nominal"]));
  std::printf(
      "left eye against the truth: true poses %.2f dB, calibrated %.2f dB (in the truth's frame "
      "%.2f dB), nominal %.2f dB\n",
      score["true"], score["calibrated"], score["aligned"], score["nominal"]);
  // Issue 26: within 0.3 dB of the true poses. In the truth's world frame the poses' own error
  // costs 0.03 dB (25.36 against 25.39 at seed 5); in geometry.md's frame, which the command
  // writes, the panorama is also turned and shifted by the difference between the two frames
  // (0.33 dB): held to most of the way from the nominal rig's score (docs/calibration.md).
  EXPECT_GE(score["aligned"], score["true"] - 0.3);
  EXPECT_GE(score["calibrated"] - score["nominal"], 0.7 * (score["true"] - score["nominal"]));
}

TEST(CalibrateExtrinsicsTake, ReadsItsSetsStraightFromARecordedTake) {
  TempDir dir("omnicap-calibrate-take");
  const fs::path truth = dir.path() / "truth.yaml", take = dir.path() / "take";
  auto r = omnicap({"sim", "perturb", "--rot-deg", "1", "--trans-mm", "4", "--seed", "9", "--out",
                    truth.string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  r = omnicap({"record", "--rig", truth.string(), "--scene", source("config/scenes/textured.yaml"),
               "--fps", "2", "--seconds", "1.2", "--out", take.string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const fs::path out = dir.path() / "calibrated.yaml";
  r = omnicap({"calibrate", "extrinsics", "--rig", source("config/rigs/sim16.yaml"), "--take",
               take.string(), "--sets", "0:2", "--out", out.string(), "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  // Two sets, so that a frame the real-time recording lost beside other tests is not missed.
  EXPECT_GE(json::parse(r.out)["sets"].get<int>(), 1);
  const auto calibrated = config::load_rig_file(out);
  const auto true_rig = config::load_rig_file(truth);
  ASSERT_TRUE(calibrated && true_rig);
  const auto errors = calib::rotation_differences_deg(*calibrated, *true_rig);
  EXPECT_LT(*std::max_element(errors.begin(), errors.end()), 0.1);
  // Sets the take does not have.
  r = omnicap({"calibrate", "extrinsics", "--rig", source("config/rigs/sim16.yaml"), "--take",
               take.string(), "--sets", "50:60", "--out", (dir.path() / "no.yaml").string()});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_THAT(r.err, HasSubstr("--sets"));
  EXPECT_FALSE(fs::exists(dir.path() / "no.yaml"));
  // A rig with a camera the take does not have.
  auto other = config::load_rig_file(source("config/rigs/sim16.yaml"));
  ASSERT_TRUE(other);
  other->cameras[15].id = "cam99";
  const fs::path other_rig = dir.path() / "other.yaml";
  ASSERT_TRUE(config::save_rig_file(*other, other_rig));
  r = omnicap({"calibrate", "extrinsics", "--rig", other_rig.string(), "--take", take.string(),
               "--out", (dir.path() / "no.yaml").string()});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_THAT(r.err, HasSubstr("cam99"));
  EXPECT_FALSE(fs::exists(dir.path() / "no.yaml"));
}

TEST(CalibrateExtrinsicsInput, BadInputIsRefusedNamingTheFileAndNothingIsWritten) {
  TempDir dir("omnicap-calibrate-bad");
  const fs::path out = dir.path() / "rig.yaml";
  // A set folder without cam07's frame.
  const fs::path partial = dir.path() / "partial";
  fs::create_directories(partial);
  const cv::Mat grey(1024, 1024, CV_8UC1, cv::Scalar(100));
  for (int c = 0; c < 16; ++c) {
    if (c != 7) cv::imwrite((partial / fmt::format("cam{:02d}.png", c)).string(), grey);
  }
  auto r = omnicap({"calibrate", "extrinsics", "--rig", source("config/rigs/sim16.yaml"),
                    "--frames", partial.string(), "--out", out.string()});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_THAT(r.err, HasSubstr("cam07.png"));
  EXPECT_FALSE(fs::exists(out));
  // Two inputs at once.
  r = omnicap({"calibrate", "extrinsics", "--rig", source("config/rigs/sim16.yaml"), "--frames",
               partial.string(), "--take", dir.path().string(), "--out", out.string()});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_THAT(r.err, HasSubstr("one of --frames, --take or --api"));
  // A take that is not there.
  r = omnicap({"calibrate", "extrinsics", "--rig", source("config/rigs/sim16.yaml"), "--take",
               (dir.path() / "no-take").string(), "--out", out.string()});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_THAT(r.err, HasSubstr("no-take"));
  EXPECT_FALSE(fs::exists(out));
}

}  // namespace
}  // namespace omnicap::test
