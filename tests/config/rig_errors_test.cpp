// Broken rig files: each is refused with the exact location (file:line:col: field path) and a
// reason, and nothing else comes back.

#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "omnicap/config/rig.h"
#include "support/broken_files.h"

namespace omnicap::config {
namespace {

// A valid two-camera rig; the cases below edit its lines (numbered from 1).
const test::BaseLines kBase = {
    /*  1 */ "rig:",
    /*  2 */ "  name: test",
    /*  3 */ "  radius_m: 0.2",
    /*  4 */ "cameras:",
    /*  5 */ "  - id: a",
    /*  6 */ "    alpha_deg: 0",
    /*  7 */ "    source: { driver: sim, device: \"\" }",
    /*  8 */ "    intrinsics: { width: 640, height: 480, fx: 500, fy: 500, cx: 319.5, cy: 239.5 }",
    /*  9 */ "  - id: b",
    /* 10 */ "    alpha_deg: 180",
    /* 11 */ "    source: { driver: sim, device: \"\" }",
    /* 12 */ "    intrinsics: { width: 640, height: 480, fx: 500, fy: 500, cx: 319.5, cy: 239.5 }",
};

const std::string kPose =
    "    pose:\n      R: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n      t: [0, 0, -0.2]";

std::vector<test::BrokenFile> broken_rigs() {
  const std::string kCam0Source = "    source: { driver: sim, device: \"\" }";
  return {
      // --- YAML syntax and document shape
      {"SyntaxUnclosedFlowMap", kBase.replaced(8, "    intrinsics: { width: 640, height: 480"),
       "t.yaml:9:7", "YAML syntax error: end of map flow not found"},
      {"SyntaxTab", kBase.replaced(3, "\tradius_m: 0.2"), "t.yaml:3:1",
       "YAML syntax error: illegal tab"},
      {"SyntaxBadIndentation", kBase.inserted_after(3, " x: 1"), "t.yaml:4:2",
       "YAML syntax error: end of map not found"},
      {"EmptyFile", "", "t.yaml:1:1", "empty rig file"},
      {"OnlyComments", "# nothing here\n", "t.yaml:1:1", "empty rig file"},
      {"TwoDocuments", kBase.inserted_after(12, "---\nrig: {}"), "t.yaml:14:1",
       "2 YAML documents; a rig file holds one"},
      {"TopLevelSequence", "- rig\n- cameras\n", "t.yaml:1:1",
       "expected a map with fields rig, cameras, got a sequence"},
      {"TopLevelScalar", "hello\n", "t.yaml:1:1",
       "expected a map with fields rig, cameras, got 'hello'"},
      // --- missing required fields
      {"MissingRig", kBase.replaced(1, 3, ""), "t.yaml:1:1: rig", "missing required field 'rig'"},
      {"MissingRigName", kBase.replaced(2, ""), "t.yaml:2:3: rig.name",
       "missing required field 'name'"},
      {"MissingRadius", kBase.replaced(3, ""), "t.yaml:2:3: rig.radius_m",
       "missing required field 'radius_m'"},
      {"MissingCameras", kBase.replaced(4, 12, ""), "t.yaml:1:1: cameras",
       "missing required field 'cameras'"},
      {"MissingId", kBase.replaced(9, 10, "  - alpha_deg: 180"), "t.yaml:9:5: cameras[1].id",
       "missing required field 'id'"},
      {"MissingAlpha", kBase.replaced(6, ""), "t.yaml:5:5: cameras[0].alpha_deg",
       "missing required field 'alpha_deg'"},
      {"MissingSource", kBase.replaced(11, ""), "t.yaml:9:5: cameras[1].source",
       "missing required field 'source'"},
      {"MissingDriver", kBase.replaced(7, "    source: { device: \"\" }"),
       "t.yaml:7:13: cameras[0].source.driver", "missing required field 'driver'"},
      {"MissingIntrinsics", kBase.replaced(12, ""), "t.yaml:9:5: cameras[1].intrinsics",
       "missing required field 'intrinsics'"},
      {"MissingCy",
       kBase.replaced(8,
                      "    intrinsics: { width: 640, height: 480, fx: 500, fy: 500, cx: 319.5 }"),
       "t.yaml:8:17: cameras[0].intrinsics.cy", "missing required field 'cy'"},
      {"MissingPoseT",
       kBase.inserted_after(8, "    pose:\n      R: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]"),
       "t.yaml:10:7: cameras[0].pose.t", "missing required field 't'"},
      {"MissingIdealHeight", kBase.inserted_after(3, "  ideal: { width: 640 }"),
       "t.yaml:4:10: rig.ideal.height", "missing required field 'height'"},
      // --- wrong types
      {"RadiusQuoted", kBase.replaced(3, "  radius_m: \"0.2\""), "t.yaml:3:13: rig.radius_m",
       "expected a number, got the string \"0.2\""},
      {"RadiusWord", kBase.replaced(3, "  radius_m: abc"), "t.yaml:3:13: rig.radius_m",
       "expected a number, got 'abc'"},
      {"RadiusEmpty", kBase.replaced(3, "  radius_m:"), "t.yaml:3:3: rig.radius_m",
       "expected a number, got an empty value"},
      {"WidthFloat",
       kBase.replaced(
           12,
           "    intrinsics: { width: 640.5, height: 480, fx: 500, fy: 500, cx: 319.5, cy: 239.5 }"),
       "t.yaml:12:26: cameras[1].intrinsics.width", "expected an integer, got '640.5'"},
      {"HeightHuge",
       kBase.replaced(
           8,
           "    intrinsics: { width: 640, height: 99999999999, fx: 500, fy: 500, cx: 319.5, "
           "cy: 239.5 }"),
       "t.yaml:8:39: cameras[0].intrinsics.height", "integer out of range"},
      {"SourceSequence", kBase.replaced(7, "    source: [sim, \"\"]"),
       "t.yaml:7:13: cameras[0].source",
       "expected a map with fields driver, device, features, got a sequence"},
      // --- GenICam features of a source
      {"FeaturesOnASimCamera",
       kBase.replaced(7, "    source: { driver: sim, device: \"\", features: { Gain: 3 } }"),
       "t.yaml:7:50: cameras[0].source.features",
       "only aravis cameras take GenICam features; this one's driver is sim"},
      {"FeaturesNotAMap",
       kBase.replaced(7, "    source: { driver: aravis, device: X, features: [Gain] }"),
       "t.yaml:7:52: cameras[0].source.features",
       "expected a map of GenICam features (NAME: VALUE), got a sequence"},
      {"FeatureBadName",
       kBase.replaced(7, "    source: { driver: aravis, device: X, features: { 3D: 1 } }"),
       "t.yaml:7:58: cameras[0].source.features.3D",
       "'3D' is not a GenICam feature name ([A-Za-z][A-Za-z0-9_]*)"},
      {"FeatureDuplicate",
       kBase.replaced(7,
                      "    source: { driver: aravis, device: X, features: { Gain: 1, Gain: 2 } }"),
       "t.yaml:7:63: cameras[0].source.features.Gain",
       "duplicate name 'Gain' (first given at line 7)"},
      {"FeatureValueMap",
       kBase.replaced(7, "    source: { driver: aravis, device: X, features: { Gain: { a: 1 } } }"),
       "t.yaml:7:60: cameras[0].source.features.Gain", "expected"},
      {"IntrinsicsScalar", kBase.replaced(12, "    intrinsics: 640x480"),
       "t.yaml:12:17: cameras[1].intrinsics", "expected a map with fields width, height"},
      {"CamerasMap", kBase.replaced(4, 12, "cameras: { id: a }"), "t.yaml:4:10: cameras",
       "expected a sequence of cameras, got a map"},
      {"CameraNotMap", kBase.replaced(9, 12, "  - b"), "t.yaml:9:5: cameras[1]",
       "expected a map with fields id, alpha_deg, source, intrinsics, distortion, fisheye, pose, "
       "got 'b'"},
      {"IdSequence", kBase.replaced(9, "  - id: [b]"), "t.yaml:9:9: cameras[1].id",
       "expected a string, got a sequence"},
      {"DeviceNumber", kBase.replaced(7, "    source: { driver: sim, device: 42 }"),
       "t.yaml:7:36: cameras[0].source.device", "expected a string, got '42'; quote it"},
      {"DeviceSequence", kBase.replaced(7, "    source: { driver: sim, device: [a] }"),
       "t.yaml:7:36: cameras[0].source.device", "expected a string, got a sequence"},
      // --- unknown and duplicate fields
      {"UnknownRadiusTypo", kBase.replaced(3, "  radius: 0.2"), "t.yaml:3:3: rig.radius",
       "unknown field 'radius'; expected one of name, radius_m, ideal (did you mean 'radius_m'?)"},
      {"UnknownCameraField", kBase.replaced(6, "    alpha: 0"), "t.yaml:6:5: cameras[0].alpha",
       "unknown field 'alpha'; expected one of id, alpha_deg, source, intrinsics, distortion, "
       "fisheye, pose"},
      {"UnknownTopLevel", kBase.inserted_after(12, "extra: 1"), "t.yaml:13:1: extra",
       "unknown field 'extra'; expected one of rig, cameras"},
      {"UnknownIntrinsicsField",
       kBase.replaced(
           8, "    intrinsics: { width: 640, height: 480, f: 500, fy: 500, cx: 319.5, cy: 239.5 }"),
       "t.yaml:8:44: cameras[0].intrinsics.f", "unknown field 'f'"},
      {"DuplicateField", kBase.inserted_after(3, "  radius_m: 0.3"), "t.yaml:4:3: rig.radius_m",
       "duplicate field 'radius_m' (first given at line 3)"},
      // --- cameras and ids
      {"EmptyCameras", kBase.replaced(4, 12, "cameras: []"), "t.yaml:4:10: cameras", "no cameras"},
      {"IdWithSpace", kBase.replaced(9, "  - id: cam 1"), "t.yaml:9:9: cameras[1].id",
       "malformed id 'cam 1': use only [A-Za-z0-9_-]"},
      {"IdWithSlash", kBase.replaced(5, "  - id: a/b"), "t.yaml:5:9: cameras[0].id",
       "malformed id 'a/b'"},
      {"IdEmpty", kBase.replaced(5, "  - id: \"\""), "t.yaml:5:9: cameras[0].id", "empty id"},
      {"IdTooLong", kBase.replaced(5, "  - id: " + std::string(65, 'x')),
       "t.yaml:5:9: cameras[0].id", "id longer than 64 characters"},
      {"DuplicateId", kBase.replaced(9, "  - id: a"), "t.yaml:9:9: cameras[1].id",
       "duplicate id 'a' (also cameras[0].id)"},
      // --- ring order and angles
      {"AlphaNotIncreasing", kBase.replaced(10, "    alpha_deg: 0"),
       "t.yaml:10:16: cameras[1].alpha_deg",
       "0 is not greater than cameras[0].alpha_deg = 0: alpha_deg must be strictly increasing"},
      {"AlphaDecreasing", kBase.replaced(6, "    alpha_deg: 200"),
       "t.yaml:10:16: cameras[1].alpha_deg", "180 is not greater than cameras[0].alpha_deg = 200"},
      {"Alpha360", kBase.replaced(10, "    alpha_deg: 360"), "t.yaml:10:16: cameras[1].alpha_deg",
       "must be in [0, 360), got 360"},
      {"AlphaNegative", kBase.replaced(6, "    alpha_deg: -10"),
       "t.yaml:6:16: cameras[0].alpha_deg", "must be in [0, 360), got -10"},
      // --- radius
      {"RadiusZero", kBase.replaced(3, "  radius_m: 0"), "t.yaml:3:13: rig.radius_m",
       "must be positive, got 0"},
      {"RadiusNegative", kBase.replaced(3, "  radius_m: -0.2"), "t.yaml:3:13: rig.radius_m",
       "must be positive, got -0.2"},
      {"RadiusAbsurd", kBase.replaced(3, "  radius_m: 150"), "t.yaml:3:13: rig.radius_m",
       "absurd ring radius 150 m (at most 100 m)"},
      {"RadiusNan", kBase.replaced(3, "  radius_m: .nan"), "t.yaml:3:13: rig.radius_m",
       "not finite"},
      {"RadiusOverflow", kBase.replaced(3, "  radius_m: 1e400"), "t.yaml:3:13: rig.radius_m",
       "not finite (inf)"},
      // --- intrinsics
      {"FxInf",
       kBase.replaced(
           8,
           "    intrinsics: { width: 640, height: 480, fx: .inf, fy: 500, cx: 319.5, cy: 239.5 }"),
       "t.yaml:8:48: cameras[0].intrinsics.fx", "not finite (inf)"},
      {"WidthZero",
       kBase.replaced(
           8, "    intrinsics: { width: 0, height: 480, fx: 500, fy: 500, cx: 319.5, cy: 239.5 }"),
       "t.yaml:8:26: cameras[0].intrinsics.width", "width must be in [1, 65536] pixels, got 0"},
      {"WidthTooLarge",
       kBase.replaced(
           8,
           "    intrinsics: { width: 70000, height: 480, fx: 500, fy: 500, cx: 319.5, cy: 239.5 }"),
       "t.yaml:8:26: cameras[0].intrinsics.width", "got 70000"},
      {"FxNegative",
       kBase.replaced(
           8,
           "    intrinsics: { width: 640, height: 480, fx: -500, fy: 500, cx: 319.5, cy: 239.5 }"),
       "t.yaml:8:48: cameras[0].intrinsics.fx", "fx must be > 0 and < 1e6 pixels, got -500"},
      {"FyAbsurd",
       kBase.replaced(
           8,
           "    intrinsics: { width: 640, height: 480, fx: 500, fy: 1e7, cx: 319.5, cy: 239.5 }"),
       "t.yaml:8:57: cameras[0].intrinsics.fy", "fy must be > 0 and < 1e6 pixels"},
      {"CxOutsideImage",
       kBase.replaced(
           8, "    intrinsics: { width: 640, height: 480, fx: 500, fy: 500, cx: 700, cy: 239.5 }"),
       "t.yaml:8:66: cameras[0].intrinsics.cx",
       "principal point outside the image: cx must be in [-0.5, 639.5], got 700"},
      {"CyOutsideImage",
       kBase.replaced(
           8, "    intrinsics: { width: 640, height: 480, fx: 500, fy: 500, cx: 319.5, cy: -1 }"),
       "t.yaml:8:77: cameras[0].intrinsics.cy", "cy must be in [-0.5, 479.5], got -1"},
      // --- distortion
      {"DistortionFour", kBase.inserted_after(8, "    distortion: [0, 0, 0, 0]"),
       "t.yaml:9:17: cameras[0].distortion", "expected 5 numbers [k1, k2, p1, p2, k3], got 4"},
      {"DistortionMap", kBase.inserted_after(8, "    distortion: { k1: 0 }"),
       "t.yaml:9:17: cameras[0].distortion", "expected a sequence of 5 numbers"},
      {"DistortionNan", kBase.inserted_after(8, "    distortion: [0, 0, .nan, 0, 0]"),
       "t.yaml:9:24: cameras[0].distortion[2]", "not finite (nan)"},
      {"DistortionAbsurd", kBase.inserted_after(12, "    distortion: [0, 2000, 0, 0, 0]"),
       "t.yaml:13:21: cameras[1].distortion[1]", "absurd distortion coefficient 2000"},
      {"DistortionString", kBase.inserted_after(8, "    distortion: [0, zero, 0, 0, 0]"),
       "t.yaml:9:21: cameras[0].distortion[1]", "expected a number, got 'zero'"},
      // --- fisheye (OpenCV's fisheye model k1 k2 k3 k4)
      {"FisheyeAndDistortion",
       kBase.inserted_after(8, "    distortion: [0, 0, 0, 0, 0]\n    fisheye: [0, 0, 0, 0]"),
       "t.yaml:10:14: cameras[0].fisheye",
       "a camera has `distortion` (OpenCV's k1 k2 p1 p2 k3 model) or `fisheye` (OpenCV's fisheye "
       "model k1 k2 k3 k4), not both"},
      {"FisheyeAndDistortionFisheyeFirst",
       kBase.inserted_after(12, "    fisheye: [0, 0, 0, 0]\n    distortion: [0, 0, 0, 0, 0]"),
       "t.yaml:13:14: cameras[1].fisheye", "not both"},
      {"FisheyeFive", kBase.inserted_after(8, "    fisheye: [0, 0, 0, 0, 0]"),
       "t.yaml:9:14: cameras[0].fisheye", "expected 4 numbers [k1, k2, k3, k4], got 5"},
      {"FisheyeThree", kBase.inserted_after(8, "    fisheye: [0.1, 0, 0]"),
       "t.yaml:9:14: cameras[0].fisheye", "expected 4 numbers [k1, k2, k3, k4], got 3"},
      {"FisheyeMap", kBase.inserted_after(8, "    fisheye: { k1: 0 }"),
       "t.yaml:9:14: cameras[0].fisheye", "expected a sequence of 4 numbers"},
      {"FisheyeNan", kBase.inserted_after(8, "    fisheye: [0, .nan, 0, 0]"),
       "t.yaml:9:18: cameras[0].fisheye[1]", "not finite (nan)"},
      {"FisheyeInfinite", kBase.inserted_after(12, "    fisheye: [0, 0, 0, -.inf]"),
       "t.yaml:13:24: cameras[1].fisheye[3]", "not finite (-inf)"},
      {"FisheyeAbsurd", kBase.inserted_after(12, "    fisheye: [0, 0, 5000, 0]"),
       "t.yaml:13:21: cameras[1].fisheye[2]", "absurd distortion coefficient 5000"},
      {"FisheyeString", kBase.inserted_after(8, "    fisheye: [0, 0, zero, 0]"),
       "t.yaml:9:21: cameras[0].fisheye[2]", "expected a number, got 'zero'"},
      // --- source
      {"UnknownDriver", kBase.replaced(7, "    source: { driver: gige, device: \"\" }"),
       "t.yaml:7:23: cameras[0].source.driver",
       "unknown driver 'gige'; expected one of sim, aravis, v4l2"},
      {"DriverWrongCase", kBase.replaced(11, "    source: { driver: SIM, device: \"\" }"),
       "t.yaml:11:23: cameras[1].source.driver", "unknown driver 'SIM'"},
      // --- pose
      {"PoseRTwoRows",
       kBase.inserted_after(8, "    pose:\n      R: [[1, 0, 0], [0, 1, 0]]\n      t: [0, 0, -0.2]"),
       "t.yaml:10:10: cameras[0].pose.R", "not 3x3: 2 rows"},
      {"PoseRShortRow",
       kBase.inserted_after(
           8, "    pose:\n      R: [[1, 0, 0], [0, 1], [0, 0, 1]]\n      t: [0, 0, -0.2]"),
       "t.yaml:10:10: cameras[0].pose.R", "not 3x3: row 1 is 2 numbers"},
      {"PoseRScalar",
       kBase.inserted_after(8, "    pose:\n      R: identity\n      t: [0, 0, -0.2]"),
       "t.yaml:10:10: cameras[0].pose.R", "expected a 3x3 matrix"},
      {"PoseReflection",
       kBase.inserted_after(
           8, "    pose:\n      R: [[1, 0, 0], [0, 1, 0], [0, 0, -1]]\n      t: [0, 0, -0.2]"),
       "t.yaml:10:10: cameras[0].pose.R", "not a rotation (det = -1.00)"},
      {"PoseNotOrthogonal",
       kBase.inserted_after(
           12, "    pose:\n      R: [[2, 0, 0], [0, 1, 0], [0, 0, 1]]\n      t: [0, 0, -0.2]"),
       "t.yaml:14:10: cameras[1].pose.R", "not a rotation (det = 2.00"},
      {"PoseShear",
       kBase.inserted_after(
           8, "    pose:\n      R: [[1, 0.5, 0], [0, 1, 0], [0, 0, 1]]\n      t: [0, 0, -0.2]"),
       "t.yaml:10:10: cameras[0].pose.R", "not a rotation (det = 1.00, |R^T R - I| = 7.5e-01)"},
      {"PoseRElementWord",
       kBase.inserted_after(
           8, "    pose:\n      R: [[1, 0, 0], [0, x, 0], [0, 0, 1]]\n      t: [0, 0, -0.2]"),
       "t.yaml:10:26: cameras[0].pose.R[1][1]", "expected a number, got 'x'"},
      {"PoseTTwo",
       kBase.inserted_after(
           8, "    pose:\n      R: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n      t: [0, 0]"),
       "t.yaml:11:10: cameras[0].pose.t", "expected 3 numbers [tx, ty, tz], got 2"},
      {"PoseTAbsurd",
       kBase.inserted_after(
           8, "    pose:\n      R: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n      t: [0, 0, 500]"),
       "t.yaml:11:10: cameras[0].pose.t", "absurd translation |t| = 500 m (at most 100 m)"},
      {"PoseTInf",
       kBase.inserted_after(
           8, "    pose:\n      R: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n      t: [0, -.inf, 0]"),
       "t.yaml:11:14: cameras[0].pose.t[1]", "not finite (-inf)"},
      {"PoseUnknownField", kBase.inserted_after(8, kPose + "\n      T: [0, 0, 0]"),
       "t.yaml:12:7: cameras[0].pose.T",
       "unknown field 'T'; expected one of R, t (did you mean 't'?)"},
      // --- ideal camera
      {"IdealFxZero",
       kBase.inserted_after(
           3, "  ideal: { width: 640, height: 480, fx: 0, fy: 500, cx: 319.5, cy: 239.5 }"),
       "t.yaml:4:41: rig.ideal.fx", "fx must be > 0"},
      {"IdealOmittedSizesDiffer",
       kBase.replaced(
           12,
           "    intrinsics: { width: 800, height: 480, fx: 500, fy: 500, cx: 319.5, cy: 239.5 }"),
       "t.yaml:12:17: cameras[1].intrinsics",
       "size 800x480 differs from cameras[0] (640x480); give rig.ideal"},
      // --- name
      {"NameEmpty", kBase.replaced(2, "  name: \"\""), "t.yaml:2:9: rig.name", "empty rig name"},
      {"NameMap", kBase.replaced(2, "  name: { a: 1 }"), "t.yaml:2:9: rig.name",
       "expected a string, got a map"},
      // --- JSON style
      {"JsonNegativeRadius", R"({"rig": {"name": "x", "radius_m": -1}, "cameras": []})",
       "t.yaml:1:35: rig.radius_m", "must be positive, got -1"},
      {"JsonUnknownKey",
       R"({"rig": {"name": "x", "radius_m": 1, "ideal": {"w": 1}}, "cameras": []})",
       "t.yaml:1:48: rig.ideal.w", "unknown field 'w'"},
  };
}

TEST(RigErrors, BaseIsValid) {
  const auto rig = parse_rig(kBase.text(), "t.yaml");
  ASSERT_TRUE(rig) << rig.error().message();
  EXPECT_EQ(rig->cameras.size(), 2u);
  // Sanity check of the editing helpers the cases use.
  EXPECT_EQ(kBase.replaced(3, "X"),
            test::join_lines({kBase[0], kBase[1], "X", kBase[3], kBase[4], kBase[5], kBase[6],
                              kBase[7], kBase[8], kBase[9], kBase[10], kBase[11]}));
  EXPECT_EQ(kBase.inserted_after(12, "Y"), kBase.text() + "Y\n");
}

class BrokenRigTest : public ::testing::TestWithParam<test::BrokenFile> {};

TEST_P(BrokenRigTest, IsRefusedWithLocationAndReason) {
  test::expect_refused(parse_rig(GetParam().yaml, "t.yaml"), GetParam());
}

INSTANTIATE_TEST_SUITE_P(Rig, BrokenRigTest, ::testing::ValuesIn(broken_rigs()), test::case_name);

TEST(RigErrors, CaseNamesAreUnique) {
  const auto cases = broken_rigs();
  test::expect_unique_names(cases);
  EXPECT_GE(cases.size(), 15u);
}

TEST(RigErrors, MessageJoinsWhereAndReason) {
  const auto rig = parse_rig(kBase.replaced(3, "  radius_m: 0"), "rigs/a.yaml");
  ASSERT_FALSE(rig);
  EXPECT_EQ(rig.error().message(), "rigs/a.yaml:3:13: rig.radius_m: must be positive, got 0");
}

}  // namespace
}  // namespace omnicap::config
