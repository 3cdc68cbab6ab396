#pragma once
// The scene file: what the simulated cameras film (docs/scene-format.md). Analytic primitives
// (spheres, boxes, planes, discs, cylinders) with procedural band-limited textures and optional
// motion over time. Loading and validation; the sim backend (drivers/sim) renders it.
//
// Coordinates are world coordinates of shared/spec/geometry.md: metres, origin at the ring
// centre, Y down, the ring in Y = 0. Every object has a local frame (position and rotation);
// its shape and its texture are defined in that frame, so a texture moves with its object.
//
// Threading: every function here is pure or touches only the file it is given; all may be called
// from any thread, concurrently. A Scene is a plain value: share it read-only or copy it.

#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "omnicap/config/board.h"
#include "omnicap/core/error.h"

namespace omnicap::config {

/// A linear RGB colour, each component in [0, 1] (0 = black). An 8-bit image stores
/// round(255 * value).
using Color = Eigen::Vector3d;

/// What a texture's value in [0, 1] looks like: every patterned texture blends colors[0] (value 0)
/// into colors[1] (value 1).
enum class TextureKind {
  solid,      // one color
  stripes,    // a band-limited square wave along a direction
  checker,    // a band-limited 3D checkerboard (a plane through the local origin shows 2D checks)
  sinusoids,  // an explicit sum of plane waves
  noise,      // seeded random plane waves in octave bands up to max_frequency
};
inline constexpr std::array<TextureKind, 5> kAllTextureKinds = {
    TextureKind::solid, TextureKind::stripes, TextureKind::checker, TextureKind::sinusoids,
    TextureKind::noise};

/// "solid", "stripes", ... ("?" outside the enum). Pure; any thread.
[[nodiscard]] std::string_view to_string(TextureKind kind);

/// One plane wave of a `sinusoids` texture: amplitude * sin(2 pi frequency (direction . p) + phase)
/// at local point p.
struct Wave {
  Eigen::Vector3d direction = Eigen::Vector3d::UnitX();  // unit after parsing; non-zero
  double frequency_per_m = 1;                            // cycles per metre, >= 0
  double amplitude = 0.5;
  double phase_rad = 0;

  bool operator==(const Wave&) const = default;
};

/// Limits of texture parameters.
inline constexpr int kMaxHarmonics = 32;
inline constexpr int kMaxOctaves = 8;
inline constexpr std::size_t kMaxWaves = 256;

struct Texture {
  TextureKind kind = TextureKind::solid;
  /// solid: colors[0] only. Others: value 0 -> colors[0], value 1 -> colors[1].
  std::array<Color, 2> colors{Color(0.8, 0.8, 0.8), Color(0.2, 0.2, 0.2)};
  /// stripes: the period along `direction`; checker: the size of one cell (half a period).
  double period_m = 1;
  /// stripes: the direction across the stripes (local frame); unit after parsing.
  Eigen::Vector3d direction = Eigen::Vector3d::UnitX();
  /// stripes, checker: how many odd harmonics of the square wave are kept (1 = a pure sinusoid).
  /// The highest frequency along an axis is (2 harmonics - 1) / period.
  int harmonics = 3;
  /// sinusoids: value = 0.5 + sum of the waves.
  std::vector<Wave> waves;
  /// noise: the highest frequency (cycles per metre) of any wave; octaves bands below it, each
  /// half the frequency of the next; seed picks the waves; contrast scales the deviation from 0.5
  /// (1: a standard deviation of about 0.18).
  double max_frequency_per_m = 4;
  int octaves = 3;
  std::uint64_t seed = 1;
  double contrast = 1;

  bool operator==(const Texture&) const = default;
};

/// The primitive shapes, each in its local frame.
enum class ShapeKind {
  sphere,    // radius, centred on the local origin
  box,       // size: full extents along local x, y, z, centred on the local origin
  plane,     // the infinite plane local y = 0
  disc,      // local y = 0, x^2 + z^2 <= radius^2
  cylinder,  // x^2 + z^2 = radius^2, |y| <= height / 2; caps closes both ends with discs
  board,     // a calibration board in z = 0, its frame OpenCV's object frame (config/board.h)
};
inline constexpr std::array<ShapeKind, 6> kAllShapeKinds = {ShapeKind::sphere,   ShapeKind::box,
                                                            ShapeKind::plane,    ShapeKind::disc,
                                                            ShapeKind::cylinder, ShapeKind::board};

/// "sphere", "box", ... ("?" outside the enum). Pure; any thread.
[[nodiscard]] std::string_view to_string(ShapeKind kind);

/// Rigid motion over time: the local origin moves at `velocity`, and the local frame turns about
/// it at `angular_velocity` (a rotation vector per second, in world axes).
struct Motion {
  Eigen::Vector3d velocity_m_s = Eigen::Vector3d::Zero();
  Eigen::Vector3d angular_velocity_rad_s = Eigen::Vector3d::Zero();

  [[nodiscard]] bool is_static() const {
    return velocity_m_s.isZero(0) && angular_velocity_rad_s.isZero(0);
  }
  bool operator==(const Motion&) const = default;
};

/// Where an object's local frame is at some time: world = rotation * local + position.
struct WorldFromLocal {
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
};

/// Limits of the scene file's values.
inline constexpr double kMaxSceneExtentM = 1e5;
inline constexpr std::size_t kMaxSceneObjects = 10000;

struct SceneObject {
  /// Optional ([A-Za-z0-9_-]+, unique when given); names the object in messages.
  std::string name;
  ShapeKind shape = ShapeKind::sphere;
  /// The local frame at time 0.
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  /// sphere, disc, cylinder: > 0.
  double radius = 1;
  /// box: full extents, each > 0.
  Eigen::Vector3d size = Eigen::Vector3d::Ones();
  /// cylinder: > 0.
  double height = 1;
  /// cylinder: closed at both ends.
  bool caps = false;
  /// board: the board it shows. Its squares span 0 <= x <= board.width_m(), 0 <= y <=
  /// board.height_m() of the local plane z = 0 (OpenCV's object frame), the pattern on the side
  /// facing local -z (a camera there sees it as printed); the other side is plain light.
  Board board;
  /// board: the light border around the squares, in metres (>= 0); nullopt = one square.
  std::optional<double> margin_m;
  /// board: its dark and light colours (squares, markers, margin).
  std::array<Color, 2> board_colors{Color::Zero(), Color::Ones()};
  /// board: the margin in metres (margin_m, or one square when not given).
  [[nodiscard]] double board_margin_m() const { return margin_m.value_or(board.square_m); }
  /// Not used by a board, which has board_colors.
  Texture texture;
  Motion motion;

  /// The local frame at time t seconds: rotation(t) = exp(t [angular_velocity]x) * rotation,
  /// position(t) = position + t * velocity. Pure; any thread.
  [[nodiscard]] WorldFromLocal at_time(double time_s) const;

  bool operator==(const SceneObject&) const = default;
};

/// View-independent shading: radiance = texture color * (ambient + diffuse * max(0, n . l)),
/// n the surface normal turned towards the viewer, l the unit direction towards the light. No
/// shadows. The default shows textures as they are.
struct Light {
  double ambient = 1;
  double diffuse = 0;
  Eigen::Vector3d direction = -Eigen::Vector3d::UnitY();  // towards the light (up); unit

  bool operator==(const Light&) const = default;
};

struct Scene {
  std::string name;
  /// The radiance of rays that hit nothing.
  Color background = Color::Zero();
  Light light;
  std::vector<SceneObject> objects;

  /// The index of the object with this name, or -1. Pure; any thread.
  [[nodiscard]] int object_index(std::string_view name) const;

  bool operator==(const Scene&) const = default;
};

/// Parses and validates a scene file's text (docs/scene-format.md). Errors as the rig file's:
/// `where` = "<source_name>:<line>:<col>: <field path>" (e.g. "s.yaml:9:13: objects[2].radius"),
/// reason e.g. "must be positive, got -1". Nothing is half-loaded. Pure; any thread.
[[nodiscard]] Result<Scene> parse_scene(std::string_view yaml_text, std::string_view source_name);

/// Reads the file at `path` (at most 16 MiB) and parses it, using the path as the source name.
/// Reads only; any thread.
[[nodiscard]] Result<Scene> load_scene_file(const std::filesystem::path& path);

/// The value checks parse_scene makes, for scenes built in code: `where` is
/// "<source_name>: <field path>", or just the path when source_name is empty. Pure; any thread.
[[nodiscard]] Result<void> validate_scene(const Scene& scene, std::string_view source_name);

}  // namespace omnicap::config
