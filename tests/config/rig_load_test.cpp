// Loading, the built-in rig, round trips through rig_to_yaml, JSON-style files, poses,
// and validate_rig for rigs built in code.

#include <cmath>
#include <limits>
#include <string>

#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>
#include <Eigen/Geometry>

#include "omnicap/config/rig.h"
#include "omnicap/core/ring_camera.h"

namespace omnicap::config {
namespace {

const std::string kSim16Path = std::string(OMNICAP_SOURCE_DIR) + "/config/rigs/sim16.yaml";

Rig must(Result<Rig> r) {
  EXPECT_TRUE(r) << (r ? "" : r.error().message());
  return r ? *r : Rig{};
}

TEST(Driver, NamesRoundTrip) {
  for (const Driver d : kAllDrivers) {
    const auto parsed = parse_driver(to_string(d));
    ASSERT_TRUE(parsed);
    EXPECT_EQ(*parsed, d);
  }
  EXPECT_EQ(to_string(Driver::sim), "sim");
  EXPECT_EQ(to_string(Driver::aravis), "aravis");
  EXPECT_EQ(to_string(Driver::v4l2), "v4l2");
  const auto bad = parse_driver("V4L2");
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().reason, "unknown driver 'V4L2'; expected one of sim, aravis, v4l2");
}

TEST(DefaultRig, IsSim16) {
  const Rig rig = must(default_rig());
  EXPECT_EQ(rig.name, "sim16");
  EXPECT_EQ(rig.radius_m, 0.20);
  ASSERT_EQ(rig.cameras.size(), 16u);
  const double fx = 512.0 / std::tan(deg_to_rad(40.0));
  EXPECT_TRUE(rig.ideal_given);
  for (std::size_t i = 0; i < rig.cameras.size(); ++i) {
    const CameraSpec& c = rig.cameras[i];
    EXPECT_EQ(c.id, (i < 10 ? "cam0" : "cam1") + std::to_string(i % 10));
    EXPECT_EQ(c.alpha_deg, 22.5 * static_cast<double>(i));
    EXPECT_EQ(c.source, (Source{Driver::sim, "", {}}));
    EXPECT_EQ(c.intrinsics.width, 1024);
    EXPECT_EQ(c.intrinsics.height, 1024);
    EXPECT_NEAR(c.intrinsics.fx, fx, 1e-9);
    EXPECT_EQ(c.intrinsics.fy, c.intrinsics.fx);
    EXPECT_EQ(c.intrinsics.cx, 511.5);
    EXPECT_EQ(c.intrinsics.cy, 511.5);
    // 80 degrees horizontal field of view, edge to edge of the outer pixels.
    EXPECT_NEAR(rad_to_deg(2 * std::atan(512.0 / c.intrinsics.fx)), 80.0, 1e-12);
    EXPECT_TRUE(c.distortion.is_identity());
    EXPECT_FALSE(c.pose.has_value());
    EXPECT_EQ(c.intrinsics, rig.ideal);
  }
}

TEST(DefaultRig, EqualsTheFileInTheSourceTree) {
  const Rig from_file = must(load_rig_file(kSim16Path));
  const Rig built_in = must(default_rig());
  EXPECT_EQ(built_in, from_file);
  EXPECT_FALSE(from_file.cameras.empty());
}

TEST(CamFromWorld, FallsBackToTheIdealPose) {
  Rig rig = must(default_rig());
  ASSERT_EQ(rig.cameras.size(), 16u);
  for (std::size_t i = 0; i < rig.cameras.size(); ++i) {
    const CamFromWorld expected = ideal_cam_from_world(deg_to_rad(22.5 * double(i)), 0.20);
    EXPECT_EQ(rig.cam_from_world(i), expected) << i;
  }
  // Camera 4 sits at alpha = 90 degrees: centre r (cos a, 0, -sin a) = (0, 0, -0.2), looking
  // along -Z.
  const CamFromWorld p4 = rig.cam_from_world(4);
  EXPECT_NEAR((p4.centre() - Eigen::Vector3d(0, 0, -0.2)).norm(), 0, 1e-12);
  EXPECT_NEAR(
      (p4.rotation.transpose() * Eigen::Vector3d::UnitZ() - Eigen::Vector3d(0, 0, -1)).norm(), 0,
      1e-12);

  CamFromWorld measured;
  measured.rotation = Eigen::AngleAxisd(0.1, Eigen::Vector3d::UnitY()).toRotationMatrix();
  measured.translation = Eigen::Vector3d(0.01, 0.02, -0.21);
  rig.cameras[4].pose = measured;
  EXPECT_EQ(rig.cam_from_world(4), measured);
  EXPECT_EQ(rig.cam_from_world(5), ideal_cam_from_world(deg_to_rad(112.5), 0.20));
  EXPECT_THROW((void)rig.cam_from_world(16), std::out_of_range);
}

TEST(CameraIndex, FindsIds) {
  const Rig rig = must(default_rig());
  EXPECT_EQ(rig.camera_index("cam00"), 0u);
  EXPECT_EQ(rig.camera_index("cam15"), 15u);
  EXPECT_EQ(rig.camera_index("cam16"), std::nullopt);
}

/// A rig that uses every feature: poses, distortion, all drivers, odd strings, awkward doubles.
Rig rich_rig() {
  Rig rig;
  rig.name = "lab rig: #2 \"north\"";
  rig.radius_m = 0.1 + 0.2;  // 0.30000000000000004
  rig.ideal = Intrinsics{1280, 720, 1000.0 / 3.0, 1000.0 / 3.0 + 1e-9, 639.5, 359.5};
  rig.ideal_given = true;
  const Driver drivers[] = {Driver::sim, Driver::aravis, Driver::v4l2, Driver::aravis};
  const char* devices[] = {"", "Basler-a2A1920-40112345", "/dev/video3", "12345"};
  for (int i = 0; i < 4; ++i) {
    CameraSpec c;
    c.id = "c" + std::to_string(i) + (i % 2 ? "_L" : "-r");
    c.alpha_deg = 90.0 * i + 1.0 / 7.0;
    c.source = Source{drivers[i], devices[i], {}};
    // GenICam features, in order, with values YAML would read as booleans or numbers.
    if (i == 1) c.source.features = {{"ExposureAuto", "Off"}, {"GevSCPD", "2000"}, {"X", "a b"}};
    c.intrinsics = Intrinsics{1920, 1080, 1400.123456789 + i, 1401.987654321, 959.25 - i, 540.125};
    c.distortion = Distortion{-0.123456789012345, 0.0456 * i, 1e-7, -3.3e-5, 1.0 / 3.0};
    c.distortion_given = true;
    if (i != 2) {
      const double a = deg_to_rad(c.alpha_deg);
      CamFromWorld pose = ideal_cam_from_world(a, rig.radius_m);
      const Eigen::Matrix3d wobble =
          Eigen::AngleAxisd(0.01 * (i + 1), Eigen::Vector3d(1, 2, 3).normalized())
              .toRotationMatrix();
      pose.rotation = wobble * pose.rotation;
      pose.translation += Eigen::Vector3d(1e-3, -2e-4 * i, 5e-5);
      c.pose = pose;
    }
    rig.cameras.push_back(c);
  }
  return rig;
}

TEST(RoundTrip, Sim16IsExact) {
  const Rig rig = must(load_rig_file(kSim16Path));
  const std::string yaml = rig_to_yaml(rig);
  const Rig again = must(parse_rig(yaml, "written.yaml"));
  EXPECT_EQ(again, rig) << yaml;
  // Written again, the text is stable.
  EXPECT_EQ(rig_to_yaml(again), yaml);
}

TEST(RoundTrip, PosesDistortionAndStringsAreExact) {
  const Rig rig = rich_rig();
  ASSERT_TRUE(validate_rig(rig, "rich")) << validate_rig(rig, "rich").error().message();
  const std::string yaml = rig_to_yaml(rig);
  const Rig again = must(parse_rig(yaml, "rich.yaml"));
  EXPECT_EQ(again, rig) << yaml;
  ASSERT_EQ(again.cameras.size(), 4u);
  EXPECT_EQ(again.radius_m, 0.1 + 0.2);
  EXPECT_EQ(again.name, "lab rig: #2 \"north\"");
  EXPECT_EQ(again.cameras[3].source.device, "12345");
  ASSERT_EQ(again.cameras[1].source.features.size(), 3u);
  EXPECT_EQ(again.cameras[1].source.features[0].first, "ExposureAuto");
  EXPECT_EQ(again.cameras[1].source.features[0].second, "Off");
  EXPECT_EQ(again.cameras[1].source.features[2].second, "a b");
  EXPECT_TRUE(again.cameras[0].pose.has_value());
  EXPECT_FALSE(again.cameras[2].pose.has_value());
  EXPECT_EQ(again.cameras[1].distortion.p1, 1e-7);
}

TEST(Fisheye, FieldLoadsAsTheFisheyeLensAndIsWrittenBack) {
  const std::string yaml = R"(rig: { name: wide, radius_m: 0.2 }
cameras:
  - id: a
    alpha_deg: 0
    source: { driver: sim, device: "" }
    intrinsics: { width: 1024, height: 1024, fx: 330, fy: 331, cx: 511.5, cy: 511.5 }
    fisheye: [-0.0123456789, 0.002, -1e-4, 3.3e-5]   # OpenCV's fisheye model
  - id: b
    alpha_deg: 180
    source: { driver: sim, device: "" }
    intrinsics: { width: 1024, height: 1024, fx: 330, fy: 331, cx: 511.5, cy: 511.5 }
    distortion: [-0.1, 0.01, 0, 0, 0]
)";
  const Rig rig = must(parse_rig(yaml, "wide.yaml"));
  const Distortion& lens = rig.cameras[0].distortion;
  EXPECT_EQ(lens.model, LensModel::fisheye);
  EXPECT_EQ(lens.fisheye, (std::array<double, 4>{-0.0123456789, 0.002, -1e-4, 3.3e-5}));
  EXPECT_EQ(lens.as_array(), (std::array<double, 5>{}));
  EXPECT_TRUE(rig.cameras[0].distortion_given);
  // The other camera's `distortion` keeps its meaning.
  EXPECT_EQ(rig.cameras[1].distortion, (Distortion{-0.1, 0.01, 0, 0, 0}));
  EXPECT_EQ(rig.cameras[1].distortion.model, LensModel::pinhole);

  const std::string written = rig_to_yaml(rig);
  EXPECT_NE(written.find("    fisheye: [-0.0123456789, 0.002, -0.0001, 3.3e-05]\n"),
            std::string::npos)
      << written;
  const YAML::Node doc = YAML::Load(written);
  EXPECT_FALSE(doc["cameras"][0]["distortion"]) << written;
  EXPECT_FALSE(doc["cameras"][1]["fisheye"]) << written;
  EXPECT_EQ(must(parse_rig(written, "again.yaml")), rig);

  // A fisheye lens with zero coefficients is still a fisheye (the equidistant projection) and
  // is written as one.
  Rig equidistant = rig;
  equidistant.cameras[0].distortion = Distortion::fisheye_lens({0, 0, 0, 0});
  equidistant.cameras[0].distortion_given = false;
  const std::string zero = rig_to_yaml(equidistant);
  EXPECT_NE(zero.find("    fisheye: [0.0, 0.0, 0.0, 0.0]\n"), std::string::npos) << zero;
  EXPECT_EQ(must(parse_rig(zero, "zero.yaml")).cameras[0].distortion.model, LensModel::fisheye);
}

TEST(RoundTrip, OutputIsBlockYamlWithFlowLeaves) {
  const std::string yaml = rig_to_yaml(rich_rig());
  EXPECT_NE(yaml.find("\nrig:\n  name: "), std::string::npos) << yaml;
  EXPECT_NE(yaml.find("\n  radius_m: 0.30000000000000004\n"), std::string::npos) << yaml;
  EXPECT_NE(yaml.find("\ncameras:\n  - id: c0-r\n"), std::string::npos) << yaml;
  EXPECT_NE(yaml.find("    intrinsics: { width: 1920, height: 1080, fx: "), std::string::npos);
  EXPECT_NE(yaml.find("    source: { driver: v4l2, device: /dev/video3 }"), std::string::npos);
  EXPECT_NE(yaml.find("device: \"12345\""), std::string::npos) << yaml;
  EXPECT_NE(yaml.find("    pose:\n      R: [["), std::string::npos);
  EXPECT_NE(yaml.find("      t: ["), std::string::npos);
  // A general YAML reader agrees on the structure.
  const YAML::Node doc = YAML::Load(yaml);
  EXPECT_EQ(doc["rig"]["name"].as<std::string>(), "lab rig: #2 \"north\"");
  EXPECT_EQ(doc["cameras"].size(), 4u);
  EXPECT_EQ(doc["cameras"][1]["pose"]["R"].size(), 3u);
  EXPECT_EQ(doc["cameras"][1]["distortion"].size(), 5u);
}

TEST(Ideal, DefaultsToTheMeanOfTheCameras) {
  const char* yaml = R"(
rig: { name: mean, radius_m: 1 }
cameras:
  - { id: a, alpha_deg: 0, source: { driver: sim }, intrinsics: { width: 100, height: 50, fx: 80, fy: 81, cx: 49, cy: 24 } }
  - { id: b, alpha_deg: 120, source: { driver: sim }, intrinsics: { width: 100, height: 50, fx: 90, fy: 83, cx: 50, cy: 25 } }
  - { id: c, alpha_deg: 240, source: { driver: sim }, intrinsics: { width: 100, height: 50, fx: 100, fy: 85, cx: 51, cy: 26 } }
)";
  const Rig rig = must(parse_rig(yaml, "mean.yaml"));
  EXPECT_FALSE(rig.ideal_given);
  EXPECT_EQ(rig.ideal, (Intrinsics{100, 50, 90, 83, 50, 25}));
  EXPECT_EQ(rig.cameras[0].source.device, "");
  EXPECT_FALSE(rig.cameras[0].distortion_given);
  // Written back without an ideal, it reads back the same.
  const std::string out = rig_to_yaml(rig);
  EXPECT_EQ(out.find("ideal"), std::string::npos) << out;
  EXPECT_EQ(must(parse_rig(out, "again.yaml")), rig);
}

TEST(Ideal, CodeBuiltIdealThatIsNotTheMeanIsWritten) {
  Rig rig = must(default_rig());
  rig.ideal_given = false;
  rig.ideal.fx = 500;
  const std::string out = rig_to_yaml(rig);
  EXPECT_NE(out.find("  ideal: { width: 1024, height: 1024, fx: 500.0,"), std::string::npos) << out;
  EXPECT_EQ(must(parse_rig(out, "x")).ideal, rig.ideal);
}

TEST(JsonStyle, JsonDocumentLoads) {
  const char* json = R"({
  "rig": {"name": "json rig", "radius_m": 0.25,
          "ideal": {"width": 640, "height": 480, "fx": 500.5, "fy": 501, "cx": 319.5, "cy": 239.5}},
  "cameras": [
    {"id": "left", "alpha_deg": 0, "source": {"driver": "aravis", "device": "Fake_1"},
     "intrinsics": {"width": 640, "height": 480, "fx": 500, "fy": 500, "cx": 320, "cy": 240},
     "distortion": [-0.1, 0.01, 0, 0, 0.001]},
    {"id": "right", "alpha_deg": 180.5, "source": {"driver": "v4l2", "device": "/dev/video0"},
     "intrinsics": {"width": 640, "height": 480, "fx": 502, "fy": 503, "cx": 318, "cy": 238},
     "pose": {"R": [[0, 0, 1], [0, 1, 0], [-1, 0, 0]], "t": [0, 0, -0.25]}}
  ]
})";
  const Rig rig = must(parse_rig(json, "rig.json"));
  EXPECT_EQ(rig.name, "json rig");
  EXPECT_EQ(rig.radius_m, 0.25);
  EXPECT_TRUE(rig.ideal_given);
  EXPECT_EQ(rig.ideal, (Intrinsics{640, 480, 500.5, 501, 319.5, 239.5}));
  ASSERT_EQ(rig.cameras.size(), 2u);
  EXPECT_EQ(rig.cameras[0].source, (Source{Driver::aravis, "Fake_1", {}}));
  EXPECT_EQ(rig.cameras[0].distortion, (Distortion{-0.1, 0.01, 0, 0, 0.001}));
  EXPECT_TRUE(rig.cameras[0].distortion_given);
  EXPECT_FALSE(rig.cameras[0].pose);
  EXPECT_EQ(rig.cameras[1].source, (Source{Driver::v4l2, "/dev/video0", {}}));
  ASSERT_TRUE(rig.cameras[1].pose);
  EXPECT_EQ(rig.cameras[1].pose->rotation(0, 2), 1.0);
  EXPECT_EQ(rig.cameras[1].pose->rotation(2, 0), -1.0);
  EXPECT_EQ(rig.cameras[1].pose->translation, Eigen::Vector3d(0, 0, -0.25));
  EXPECT_EQ(rig.cam_from_world(1), *rig.cameras[1].pose);
  // The block form of the same rig is the same rig.
  EXPECT_EQ(must(parse_rig(rig_to_yaml(rig), "block.yaml")), rig);
}

TEST(Pose, RotationToleranceIs1e6) {
  const auto with_r = [](const std::string& r) {
    return parse_rig(
        "rig: { name: n, radius_m: 0.2 }\n"
        "cameras:\n"
        "  - id: a\n"
        "    alpha_deg: 0\n"
        "    source: { driver: sim }\n"
        "    intrinsics: { width: 2, height: 2, fx: 1, fy: 1, cx: 0.5, cy: 0.5 }\n"
        "    pose: { R: " +
            r + ", t: [0, 0, -0.2] }\n",
        "p.yaml");
  };
  // cos/sin of 30 degrees to 10 digits: off by ~1e-11, accepted.
  const auto rounded = with_r("[[0.8660254038, 0, 0.5], [0, 1, 0], [-0.5, 0, 0.8660254038]]");
  ASSERT_TRUE(rounded) << rounded.error().message();
  EXPECT_EQ(rounded->cameras[0].pose->rotation(0, 0), 0.8660254038);
  // To 4 digits: off by ~4e-5, refused.
  const auto coarse = with_r("[[0.8660, 0, 0.5], [0, 1, 0], [-0.5, 0, 0.8660]]");
  ASSERT_FALSE(coarse);
  EXPECT_EQ(coarse.error().where, "p.yaml:7:16: cameras[0].pose.R");
  EXPECT_NE(coarse.error().reason.find("not a rotation (det = 1.00, |R^T R - I| = "),
            std::string::npos)
      << coarse.error().reason;
}

TEST(Numbers, YamlForms) {
  const auto radius = [](const std::string& text) -> Result<double> {
    const std::string yaml =
        "rig: { name: n, radius_m: " + text +
        " }\ncameras: [{ id: a, alpha_deg: 0, source: { driver: sim }, "
        "intrinsics: { width: 2, height: 2, fx: 1, fy: 1, cx: 0.5, cy: 0.5 } }]\n";
    auto rig = parse_rig(yaml, "n.yaml");
    if (!rig) return tl::unexpected(rig.error());
    return rig->radius_m;
  };
  EXPECT_EQ(radius("0.5").value_or(-1), 0.5);
  EXPECT_EQ(radius("+0.5").value_or(-1), 0.5);
  EXPECT_EQ(radius(".5").value_or(-1), 0.5);
  EXPECT_EQ(radius("5e-1").value_or(-1), 0.5);
  EXPECT_EQ(radius("1").value_or(-1), 1.0);
  EXPECT_EQ(radius("!!float 2").value_or(-1), 2.0);
  EXPECT_FALSE(radius("+-1"));
  EXPECT_FALSE(radius("nan"));
  EXPECT_FALSE(radius("0x10"));
  EXPECT_FALSE(radius("1_000"));
  EXPECT_FALSE(radius("!!str 1"));
  EXPECT_FALSE(radius(".inf"));
  EXPECT_FALSE(radius("-.inf"));
}

TEST(Validate, CodeBuiltRigsGetFieldPaths) {
  const Rig good = must(default_rig());
  EXPECT_TRUE(validate_rig(good, "built"));

  Rig reflected = good;
  CamFromWorld pose = good.cam_from_world(3);
  pose.rotation.row(1) *= -1;
  reflected.cameras[3].pose = pose;
  auto r = validate_rig(reflected, "built");
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().where, "built: cameras[3].pose.R");
  EXPECT_EQ(r.error().reason, "not a rotation (det = -1.00)");

  Rig unordered = good;
  std::swap(unordered.cameras[5].alpha_deg, unordered.cameras[6].alpha_deg);
  r = validate_rig(unordered, "");
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().where, "cameras[6].alpha_deg");
  EXPECT_NE(r.error().reason.find("strictly increasing"), std::string::npos);

  Rig nan_k = good;
  nan_k.cameras[2].distortion.p2 = std::numeric_limits<double>::quiet_NaN();
  r = validate_rig(nan_k, "built");
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().where, "built: cameras[2].distortion[3]");

  Rig nan_fisheye = good;
  nan_fisheye.cameras[2].distortion = Distortion::fisheye_lens({0.1, INFINITY, 0, 0});
  r = validate_rig(nan_fisheye, "built");
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().where, "built: cameras[2].fisheye[1]");
  EXPECT_EQ(r.error().reason, "not finite (inf)");

  Rig both = good;
  both.cameras[4].distortion = Distortion::fisheye_lens({0.1, 0, 0, 0});
  both.cameras[4].distortion.k1 = -0.2;
  r = validate_rig(both, "built");
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().where, "built: cameras[4].fisheye");
  EXPECT_NE(r.error().reason.find("not both"), std::string::npos) << r.error().reason;

  Rig bad_driver = good;
  bad_driver.cameras[1].source.driver = static_cast<Driver>(7);
  r = validate_rig(bad_driver, "built");
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().where, "built: cameras[1].source.driver");

  Rig sizes = good;
  sizes.ideal_given = false;
  sizes.cameras[9].intrinsics.width = 800;
  sizes.cameras[9].intrinsics.cx = 399.5;
  r = validate_rig(sizes, "built");
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().where, "built: cameras[9].intrinsics");
  EXPECT_NE(r.error().reason.find("give rig.ideal"), std::string::npos);
  sizes.ideal_given = true;
  EXPECT_TRUE(validate_rig(sizes, "built"));

  Rig no_cameras = good;
  no_cameras.cameras.clear();
  r = validate_rig(no_cameras, "built");
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().where, "built: cameras");

  Rig duplicate = good;
  duplicate.cameras[12].id = "cam04";
  r = validate_rig(duplicate, "built");
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().where, "built: cameras[12].id");
  EXPECT_EQ(r.error().reason, "duplicate id 'cam04' (also cameras[4].id)");
}

TEST(Validate, SameVerdictAsParsing) {
  // A value error found by parse_rig is found by validate_rig on the same values.
  Rig rig = must(default_rig());
  rig.cameras[7].intrinsics.cx = 2000;
  const auto direct = validate_rig(rig, "x.yaml");
  ASSERT_FALSE(direct);
  const auto parsed = parse_rig(rig_to_yaml(rig), "x.yaml");
  ASSERT_FALSE(parsed);
  EXPECT_EQ(direct.error().reason, parsed.error().reason);
  EXPECT_EQ(direct.error().where, "x.yaml: cameras[7].intrinsics.cx");
  // Written by rig_to_yaml: line 1 comment, 2 rig:, 3 name, 4 radius, 5 ideal, 6 cameras:, then
  // five lines per camera (id, alpha, source, intrinsics, distortion); cx is the 7th field.
  EXPECT_EQ(parsed.error().where.substr(0, 10), "x.yaml:45:");
  EXPECT_NE(parsed.error().where.find(": cameras[7].intrinsics.cx"), std::string::npos);
}

TEST(LoadRigFile, MissingFileNamesTheFile) {
  const std::string path = std::string(OMNICAP_SOURCE_DIR) + "/config/rigs/no-such-rig.yaml";
  const auto rig = load_rig_file(path);
  ASSERT_FALSE(rig);
  EXPECT_EQ(rig.error().where, path);
  EXPECT_EQ(rig.error().reason, "cannot open: No such file or directory");
}

TEST(LoadRigFile, DirectoryIsRefused) {
  const auto rig = load_rig_file(std::string(OMNICAP_SOURCE_DIR) + "/config/rigs");
  ASSERT_FALSE(rig);
  EXPECT_EQ(rig.error().where, std::string(OMNICAP_SOURCE_DIR) + "/config/rigs");
  EXPECT_NE(rig.error().reason.find("is a directory"), std::string::npos);
}

}  // namespace
}  // namespace omnicap::config
