// omnicap ibr end to end (the real binary): a database along a camera path (PATH.csv and its
// frames, ray-traced by the sim) and the rig's ring (frames from `omnicap sim render`), the view
// it writes against the library's and the ray-traced one, a view partly outside the database
// (black columns named, exit 1, the image still written) and bad input (exit 2, named).

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "omnicap/config/rig.h"
#include "omnicap/config/scene.h"
#include "omnicap/config/virtual_view.h"
#include "omnicap/core/ring_camera.h"
#include "omnicap/drivers/sim/render.h"
#include "omnicap/pipeline/virtual_view.h"
#include "support/cli.h"
#include "support/image_quality.h"
#include "support/small_rig.h"

namespace omnicap::test {
namespace {

using ::testing::HasSubstr;
namespace fs = std::filesystem;
using json = nlohmann::json;

constexpr int kPathCameras = 21;
constexpr int kFrameSize = 120;

config::Scene wall_scene() {
  config::Scene scene;
  scene.name = "wall";
  config::SceneObject wall;
  wall.shape = config::ShapeKind::box;
  wall.position = {0, 0, 5.1};
  wall.size = {20, 12, 0.2};  // its face at z = 5
  wall.texture.kind = config::TextureKind::noise;
  wall.texture.colors = {config::Color(0.1, 0.3, 0.5), config::Color(0.7, 0.8, 0.6)};
  wall.texture.max_frequency_per_m = 3;
  scene.objects.push_back(wall);
  return scene;
}

cv::Mat film(const drivers::sim::SceneSnapshot& scene, const PlanarPinhole& camera, int width,
             int height) {
  auto image = drivers::sim::render_camera(
      scene, {width, height, camera.f, camera.f, 0.5 * (width - 1), 0.5 * (height - 1)}, {},
      cam_from_world(camera.pose));
  EXPECT_TRUE(image) << image.error().message();
  return drivers::sim::to_bgr8(*image);
}

/// A dolly along x in [-0.8, 0.8] at z = 0 looking along +Z, filmed once for the suite, and a
/// ring rig with frames of the indoor scene from `omnicap sim render`.
class IbrCli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = std::make_unique<TempDir>("omnicap-ibr");
    snapshot_ = std::make_unique<drivers::sim::SceneSnapshot>(wall_scene(), 0);
    fs::create_directories(db());
    std::string csv = "file,tx,tz,phi_deg,f_px\n";
    for (int j = 0; j < kPathCameras; ++j) {
      const PlanarPinhole camera{{-0.8 + 1.6 * j / (kPathCameras - 1), 0, 0}, 100};
      const std::string file = fmt::format("frame_{:02d}.png", j);
      ASSERT_TRUE(cv::imwrite((db() / file).string(),
                              film(*snapshot_, camera, kFrameSize, kFrameSize + 40)));
      csv += fmt::format("{},{},{},0,100\n", file, camera.pose.tx, camera.pose.tz);
    }
    dir_->write("path.csv", csv);

    ASSERT_TRUE(config::save_rig_file(small_rig(16, 96, 90), rig_path()));
    const auto r = omnicap({"sim", "render", "--rig", rig_path().string(), "--scene",
                            std::string(OMNICAP_SOURCE_DIR) + "/config/scenes/indoor.yaml", "--out",
                            ring_frames().string(), "--supersample", "1"});
    ASSERT_EQ(r.exit_code, 0) << r.err;
  }
  static void TearDownTestSuite() {
    snapshot_.reset();
    dir_.reset();
  }

  static fs::path db() { return dir_->path() / "db"; }
  static fs::path path_csv() { return dir_->path() / "path.csv"; }
  static fs::path rig_path() { return dir_->path() / "rig.yaml"; }
  static fs::path ring_frames() { return dir_->path() / "ring"; }

  /// A view file: 1 m behind the dolly at x, looking along +Z, the wall as focal surface and proxy.
  static fs::path view(const std::string& name, double tx, double tz = -1, double phi_deg = 0) {
    return dir_->write(name, fmt::format("tx: {}\ntz: {}\nphi_deg: {}\nf_px: 100\nwidth: 100\n"
                                         "height: 80\nfocal_surface: {{depth_m: {}}}\n",
                                         tx, tz, phi_deg, 5 - tz));
  }

  static ProcessResult ibr_path(const fs::path& view_file, const fs::path& out,
                                const std::vector<std::string>& extra = {}) {
    std::vector<std::string> args = {"ibr",
                                     "--db",
                                     db().string(),
                                     "--path",
                                     path_csv().string(),
                                     "--view",
                                     view_file.string(),
                                     "--out",
                                     out.string()};
    args.insert(args.end(), extra.begin(), extra.end());
    return omnicap(args);
  }

  static inline std::unique_ptr<TempDir> dir_;
  static inline std::unique_ptr<drivers::sim::SceneSnapshot> snapshot_;
};

TEST_F(IbrCli, RendersTheViewBehindACameraPathAsTheLibraryDoesAndCloseToTheTruth) {
  const fs::path out = dir_->path() / "view.png";
  const auto r = ibr_path(view("view.yaml", 0), out, {"--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json info = json::parse(r.out);
  EXPECT_EQ(info["database"]["cameras"], kPathCameras);
  EXPECT_EQ(info["database"]["ring"], false);
  EXPECT_EQ(info["columns_rendered"], 100);
  EXPECT_TRUE(info["missing_columns"].empty());
  EXPECT_EQ(info["black_pixels"], 0);
  EXPECT_EQ(info["scaling"], true);
  EXPECT_THAT(r.err, HasSubstr("100 of 100 columns"));
  const cv::Mat image = cv::imread(out.string(), cv::IMREAD_UNCHANGED);
  ASSERT_EQ(image.size(), cv::Size(100, 80));
  EXPECT_FALSE(fs::exists(dir_->path() / ".view.partial.png"));

  // The library's view from the same files, pixel for pixel.
  const auto path = config::load_camera_path(path_csv());
  ASSERT_TRUE(path);
  pipeline::RayDatabase database;
  std::vector<cv::Mat> frames;
  for (const config::PathFrame& f : *path) {
    database.cameras.push_back(f.camera);
    frames.push_back(cv::imread((db() / f.file).string(), cv::IMREAD_UNCHANGED));
  }
  database.frame_size = frames[0].size();
  database.principal = {0.5 * (kFrameSize - 1), 0.5 * (kFrameSize + 40 - 1)};
  const auto spec = config::load_virtual_view(dir_->path() / "view.yaml");
  ASSERT_TRUE(spec);
  auto renderer = pipeline::VirtualViewRenderer::create(database, *spec);
  ASSERT_TRUE(renderer);
  cv::Mat expected;
  ASSERT_TRUE(renderer->render(frames, expected));
  EXPECT_EQ(cv::norm(image, expected, cv::NORM_INF), 0);

  // And the ray-traced view from the same pose.
  const cv::Mat truth = film(*snapshot_, spec->camera, 100, 80);
  const cv::Mat all(truth.size(), CV_8U, cv::Scalar(255));
  const double scaled_db = test::psnr(image, truth, all).value_or(99);
  const fs::path unscaled_out = dir_->path() / "unscaled.png";
  ASSERT_EQ(ibr_path(dir_->path() / "view.yaml", unscaled_out, {"--no-scaling"}).exit_code, 0);
  const double unscaled_db = test::psnr(cv::imread(unscaled_out.string()), truth, all).value_or(99);
  std::printf("[ figures  ] omnicap ibr, dolly: %.2f dB scaled, %.2f dB with --no-scaling\n",
              scaled_db, unscaled_db);
  EXPECT_GT(scaled_db, 32);
  EXPECT_GT(scaled_db, unscaled_db + 3);
}

TEST_F(IbrCli, RendersAPerspectiveViewFromInsideTheRing) {
  const fs::path view_file =
      dir_->write("ring_view.yaml",
                  "tx: 0.05\ntz: 0\nphi_deg: 120\nf_px: 80\nwidth: 120\nheight: 90\n"
                  "focal_surface: {depth_m: 3}\n");
  const fs::path out = dir_->path() / "ring_view.png";
  const auto r = omnicap({"ibr", "--rig", rig_path().string(), "--frames", ring_frames().string(),
                          "--view", view_file.string(), "--out", out.string(), "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json info = json::parse(r.out);
  EXPECT_EQ(info["database"]["ring"], true);
  EXPECT_EQ(info["database"]["cameras"], 16);
  EXPECT_EQ(info["columns_rendered"], 120);
  const cv::Mat image = cv::imread(out.string(), cv::IMREAD_UNCHANGED);
  ASSERT_EQ(image.size(), cv::Size(120, 90));
  // Against the view ray-traced in the indoor scene (a room, not the 3 m plane of the proxy,
  // and 16 cameras of 96 pixels: a coarse database, so a loose bound).
  const auto indoor =
      config::load_scene_file(std::string(OMNICAP_SOURCE_DIR) + "/config/scenes/indoor.yaml");
  ASSERT_TRUE(indoor) << indoor.error().message();
  const drivers::sim::SceneSnapshot room(*indoor, 0);
  const PlanarPinhole camera{{0.05, 0, deg_to_rad(120)}, 80};
  const cv::Mat truth = film(room, camera, 120, 90);
  const double db =
      test::psnr(image, truth, cv::Mat(truth.size(), CV_8U, cv::Scalar(255))).value_or(99);
  std::printf("[ figures  ] omnicap ibr, ring of 16 x 96 px, indoor: %.2f dB\n", db);
  EXPECT_GT(db, 20);
}

TEST_F(IbrCli, AViewOutsideTheDatabaseIsWrittenWithItsBlackColumnsNamedAndFails) {
  // 1.2 m to the right: the columns right of x = 0.8 at z = 0 have no camera.
  const fs::path out = dir_->path() / "outside.png";
  const auto r = ibr_path(view("outside.yaml", 1.2), out, {"--json"});
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_THAT(r.err, HasSubstr("are outside the database and left black"));
  EXPECT_THAT(r.err, HasSubstr("the line of these columns does not cross it"));
  const json info = json::parse(r.out);
  ASSERT_FALSE(info["missing_columns"].empty());
  const int first = info["missing_columns"][0]["first"];
  const int last = info["missing_columns"].back()["last"];
  EXPECT_EQ(last, 99);
  EXPECT_THAT(r.err, HasSubstr(fmt::format("columns {}-99:", first)));
  const cv::Mat image = cv::imread(out.string(), cv::IMREAD_UNCHANGED);
  ASSERT_FALSE(image.empty()) << "written anyway";
  EXPECT_EQ(cv::countNonZero(image.colRange(first, 100).reshape(1)), 0);
  EXPECT_GT(cv::countNonZero(image.colRange(0, first).reshape(1)), 0);
}

TEST_F(IbrCli, RefusesBadInputNamingTheFileAndTheReason) {
  const fs::path out = dir_->path() / "bad.png";
  const fs::path good_view = view("good.yaml", 0);
  auto r = ibr_path(dir_->path() / "missing.yaml", out);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.err, HasSubstr("missing.yaml: cannot open"));

  const fs::path bad_csv = dir_->write("bad.csv",
                                       "file,tx,tz,phi_deg,f_px\nframe_00.png,0,0,0,"
                                       "100\nframe_01.png,0,zero,0,100\n");
  r = omnicap({"ibr", "--db", db().string(), "--path", bad_csv.string(), "--view",
               good_view.string(), "--out", out.string()});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.err, HasSubstr("bad.csv:3: tz: 'zero' is not a finite number"));

  const fs::path gone_csv = dir_->write("gone.csv",
                                        "file,tx,tz,phi_deg,f_px\nframe_00.png,0,0,0,"
                                        "100\nnope.png,0.1,0,0,100\n");
  r = omnicap({"ibr", "--db", db().string(), "--path", gone_csv.string(), "--view",
               good_view.string(), "--out", out.string()});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.err, HasSubstr("nope.png: missing (the frame of " + gone_csv.string() + ":3)"));

  r = omnicap({"ibr", "--db", db().string(), "--path", path_csv().string(), "--rig",
               rig_path().string(), "--frames", ring_frames().string(), "--view",
               good_view.string(), "--out", out.string()});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.err, HasSubstr("give either --db DIR --path PATH.csv"));

  r = ibr_path(good_view, dir_->path() / "no" / "such" / "dir" / "v.png");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.err, HasSubstr("is not a directory"));
  EXPECT_FALSE(fs::exists(out));
}

}  // namespace
}  // namespace omnicap::test
