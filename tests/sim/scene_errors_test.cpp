// Broken scene files: each is refused with the exact location (file:line:col: field path) and a
// reason, and nothing else comes back.

#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "omnicap/config/scene.h"
#include "support/broken_files.h"

namespace omnicap::config {
namespace {

// A valid scene; the cases below edit its lines (numbered from 1).
const test::BaseLines kBase = {
    /*  1 */ "scene:",
    /*  2 */ "  name: test",
    /*  3 */ "  background: [0, 0, 0]",
    /*  4 */ "objects:",
    /*  5 */ "  - name: ball",
    /*  6 */ "    type: sphere",
    /*  7 */ "    position: [1, 0, 0]",
    /*  8 */ "    radius_m: 0.5",
    /*  9 */ "    texture: { type: checker, colors: [0.2, 0.8], cell_m: 0.1 }",
    /* 10 */ "  - type: box",
    /* 11 */ "    size_m: [1, 2, 3]",
    /* 12 */ "    rotation: { axis: [0, 1, 0], angle_deg: 30 }",
    /* 13 */ "    motion: { velocity_m_s: [0.1, 0, 0] }",
};

std::vector<test::BrokenFile> broken_scenes() {
  return {
      // --- YAML syntax and document shape
      {"SyntaxUnclosedFlowMap", kBase.replaced(9, "    texture: { type: checker"), "s.yaml:10:9",
       "YAML syntax error"},
      {"EmptyFile", "", "s.yaml:1:1", "empty scene file"},
      {"TwoDocuments", kBase.inserted_after(13, "---\nscene: {}"), "s.yaml:15:1",
       "2 YAML documents; a scene file holds one"},
      {"TopLevelSequence", "- scene\n", "s.yaml:1:1",
       "expected a map with fields scene, objects, got a sequence"},
      // --- missing fields
      {"MissingScene", kBase.replaced(1, 3, ""), "s.yaml:1:1: scene",
       "missing required field 'scene'"},
      {"MissingName", kBase.replaced(2, ""), "s.yaml:2:3: scene.name",
       "missing required field 'name'"},
      {"MissingObjects", kBase.replaced(4, 13, ""), "s.yaml:1:1: objects",
       "missing required field 'objects'"},
      {"MissingType", kBase.replaced(6, ""), "s.yaml:5:5: objects[0].type",
       "missing required field 'type' (one of sphere, box, plane, disc, cylinder, board)"},
      {"MissingRadius", kBase.replaced(8, ""), "s.yaml:5:5: objects[0].radius_m",
       "missing required field 'radius_m'"},
      {"MissingCell", kBase.replaced(9, "    texture: { type: checker, colors: [0.2, 0.8] }"),
       "s.yaml:9:14: objects[0].texture.cell_m", "missing required field 'cell_m'"},
      {"MissingSolidColor", kBase.replaced(9, "    texture: { type: solid }"),
       "s.yaml:9:14: objects[0].texture.color", "missing required field 'color'"},
      // --- unknown names
      {"UnknownObjectType", kBase.replaced(6, "    type: sphre"), "s.yaml:6:11: objects[0].type",
       "unknown object type 'sphre'; expected one of sphere, box, plane, disc, cylinder, board "
       "(did you "
       "mean 'sphere'?)"},
      {"UnknownTextureType",
       kBase.replaced(9, "    texture: { type: chequer, colors: [0.2, 0.8], cell_m: 0.1 }"),
       "s.yaml:9:22: objects[0].texture.type",
       "unknown texture type 'chequer'; expected one of solid, stripes, checker, sinusoids, noise "
       "(did you mean 'checker'?)"},
      {"FieldOfAnotherShape", kBase.replaced(8, "    size_m: [1, 1, 1]"),
       "s.yaml:8:5: objects[0].size_m",
       "unknown field 'size_m' for a sphere; expected one of type, name, position, rotation, "
       "texture, motion, radius_m"},
      {"FieldTypo", kBase.replaced(8, "    radius: 0.5"), "s.yaml:8:5: objects[0].radius",
       "(did you mean 'radius_m'?)"},
      {"FieldOfAnotherTexture",
       kBase.replaced(9, "    texture: { type: checker, colors: [0.2, 0.8], period_m: 0.1 }"),
       "s.yaml:9:51: objects[0].texture.period_m",
       "unknown field 'period_m' for a checker texture"},
      {"UnknownTopLevel", kBase.inserted_after(13, "lights: []"), "s.yaml:14:1: lights",
       "unknown field 'lights'; expected one of scene, objects"},
      {"DuplicateField", kBase.inserted_after(8, "    radius_m: 0.6"),
       "s.yaml:9:5: objects[0].radius_m", "duplicate field 'radius_m' (first given at line 8)"},
      // --- wrong types and shapes
      {"RadiusWord", kBase.replaced(8, "    radius_m: big"), "s.yaml:8:15: objects[0].radius_m",
       "expected a number, got 'big'"},
      {"PositionTwoNumbers", kBase.replaced(7, "    position: [1, 0]"),
       "s.yaml:7:15: objects[0].position", "expected 3 numbers [x, y, z], got 2"},
      {"PositionElementWord", kBase.replaced(7, "    position: [1, x, 0]"),
       "s.yaml:7:19: objects[0].position[1]", "expected a number, got 'x'"},
      {"ObjectsMap", kBase.replaced(4, 13, "objects: { a: 1 }"), "s.yaml:4:10: objects",
       "expected a sequence of objects, got a map"},
      {"ObjectScalar", kBase.replaced(10, 13, "  - box"), "s.yaml:10:5: objects[1]",
       "expected a map describing an object (with a field 'type': sphere, box, plane, disc, "
       "cylinder, board), got 'box'"},
      {"ColorsThree",
       kBase.replaced(9, "    texture: { type: checker, colors: [0.2, 0.8, 0.5], cell_m: 0.1 }"),
       "s.yaml:9:39: objects[0].texture.colors", "expected a sequence of 2 colors [A, B], got 3"},
      {"CapsNotBool",
       kBase.replaced(10, 11,
                      "  - type: cylinder\n    radius_m: 1\n    height_m: 2\n    caps: yes"),
       "s.yaml:13:11: objects[1].caps", "expected true or false, got 'yes'"},
      {"HarmonicsFloat",
       kBase.replaced(
           9, "    texture: { type: checker, colors: [0.2, 0.8], cell_m: 0.1, harmonics: 2.5 }"),
       "s.yaml:9:75: objects[0].texture.harmonics", "expected an integer, got '2.5'"},
      {"NameNumber", kBase.replaced(5, "  - name: 42"), "s.yaml:5:11: objects[0].name",
       "expected a string, got '42'; quote it"},
      // --- values
      {"RadiusNegative", kBase.replaced(8, "    radius_m: -0.5"),
       "s.yaml:8:15: objects[0].radius_m", "must be positive, got -0.5"},
      {"RadiusInfinite", kBase.replaced(8, "    radius_m: .inf"),
       "s.yaml:8:15: objects[0].radius_m", "not finite (inf)"},
      {"BoxSizeZero", kBase.replaced(11, "    size_m: [1, 0, 3]"),
       "s.yaml:11:17: objects[1].size_m[1]", "must be positive, got 0"},
      {"BackgroundOutOfRange", kBase.replaced(3, "  background: [0, 1.5, 0]"),
       "s.yaml:3:19: scene.background[1]", "color component must be in [0, 1], got 1.5"},
      {"GreyOutOfRange",
       kBase.replaced(9, "    texture: { type: checker, colors: [0.2, -0.1], cell_m: 0.1 }"),
       "s.yaml:9:45: objects[0].texture.colors[1][0]",
       "color component must be in [0, 1], got -0.1"},
      {"CellZero",
       kBase.replaced(9, "    texture: { type: checker, colors: [0.2, 0.8], cell_m: 0 }"),
       "s.yaml:9:59: objects[0].texture.cell_m", "must be positive, got 0"},
      {"HarmonicsZero",
       kBase.replaced(
           9, "    texture: { type: checker, colors: [0.2, 0.8], cell_m: 0.1, harmonics: 0 }"),
       "s.yaml:9:75: objects[0].texture.harmonics", "must be an integer in [1, 32], got 0"},
      {"ZeroRotationAxis", kBase.replaced(12, "    rotation: { axis: [0, 0, 0], angle_deg: 30 }"),
       "s.yaml:12:23: objects[1].rotation.axis", "zero vector: a direction needs a length"},
      {"RotationAndNormal",
       kBase.replaced(
           10, 13,
           "  - type: plane\n    rotation: { axis: [1, 0, 0], angle_deg: 90 }\n    normal: "
           "[0, -1, 0]"),
       "s.yaml:12:13: objects[1].normal", "give either rotation or normal, not both"},
      {"DuplicateName", kBase.inserted_after(10, "    name: ball"), "s.yaml:11:11: objects[1].name",
       "duplicate name 'ball' (also objects[0].name)"},
      {"MalformedName", kBase.replaced(5, "  - name: my ball"), "s.yaml:5:11: objects[0].name",
       "malformed name 'my ball': use only [A-Za-z0-9_-]"},
      {"NoWaves", kBase.replaced(9, "    texture: { type: sinusoids, waves: [] }"),
       "s.yaml:9:40: objects[0].texture.waves", "no waves"},
      {"WaveNegativeFrequency",
       kBase.replaced(9,
                      "    texture: { type: sinusoids, waves: [{ direction: [1, 0, 0], "
                      "frequency_per_m: -2, amplitude: 0.2 }] }"),
       "s.yaml:9:82: objects[0].texture.waves[0].frequency_per_m", "must not be negative, got -2"},
      {"NoiseOctaves",
       kBase.replaced(9, "    texture: { type: noise, max_frequency_per_m: 4, octaves: 9 }"),
       "s.yaml:9:62: objects[0].texture.octaves", "must be an integer in [1, 8], got 9"},
      {"SeedNegative",
       kBase.replaced(9, "    texture: { type: noise, max_frequency_per_m: 4, seed: -1 }"),
       "s.yaml:9:59: objects[0].texture.seed", "must be an integer in [0, "},
      {"MotionUnknownField", kBase.replaced(13, "    motion: { velocity: [0.1, 0, 0] }"),
       "s.yaml:13:15: objects[1].motion.velocity",
       "unknown field 'velocity'; expected one of velocity_m_s, angular_velocity_deg_s (did you "
       "mean 'velocity_m_s'?)"},
      {"LightNegativeAmbient", kBase.inserted_after(3, "  light: { ambient: -1 }"),
       "s.yaml:4:21: scene.light.ambient", "must not be negative, got -1"},
      {"PositionAbsurd", kBase.replaced(7, "    position: [1e6, 0, 0]"),
       "s.yaml:7:15: objects[0].position", "absurd position"},
  };
}

class BrokenSceneTest : public ::testing::TestWithParam<test::BrokenFile> {};

TEST(SceneErrors, BaseIsValid) {
  const auto scene = parse_scene(kBase.text(), "s.yaml");
  ASSERT_TRUE(scene) << scene.error().message();
  EXPECT_EQ(scene->objects.size(), 2u);
}

TEST_P(BrokenSceneTest, IsRefusedWithLocationAndReason) {
  test::expect_refused(parse_scene(GetParam().yaml, "s.yaml"), GetParam());
}

INSTANTIATE_TEST_SUITE_P(Scene, BrokenSceneTest, ::testing::ValuesIn(broken_scenes()),
                         test::case_name);

TEST(SceneErrors, CaseNamesAreUnique) {
  test::expect_unique_names(broken_scenes());
}

TEST(SceneErrors, ValidateSceneNamesTheFieldWithoutLines) {
  Scene scene;
  scene.name = "code";
  SceneObject ball;
  ball.radius = -1;
  scene.objects.push_back(ball);
  const auto valid = validate_scene(scene, "built");
  ASSERT_FALSE(valid);
  EXPECT_EQ(valid.error().where, "built: objects[0].radius_m");
  SceneObject tilted;
  tilted.rotation(0, 0) = 2;
  scene.objects = {tilted};
  const auto bad_rotation = validate_scene(scene, "");
  ASSERT_FALSE(bad_rotation);
  EXPECT_EQ(bad_rotation.error().where, "objects[0].rotation");
  EXPECT_NE(bad_rotation.error().reason.find("not a rotation"), std::string::npos);
}

TEST(SceneErrors, MissingFileNamesThePath) {
  const auto scene = load_scene_file("/nonexistent/scene.yaml");
  ASSERT_FALSE(scene);
  EXPECT_EQ(scene.error().where, "/nonexistent/scene.yaml");
  EXPECT_NE(scene.error().reason.find("cannot open"), std::string::npos);
}

}  // namespace
}  // namespace omnicap::config
