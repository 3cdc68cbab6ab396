#pragma once
// The rig file: a camera ring described in YAML (shared/spec/interfaces.md, "Rig file (YAML)").
// Loading, validation, writing, and the built-in default rig (config/rigs/sim16.yaml).
//
// Threading: every function here is pure or touches only the file it is given; all may be called
// from any thread, concurrently. A Rig is a plain value: share it read-only or copy it.

#include <array>
#include <cstddef>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "omnicap/core/camera_types.h"
#include "omnicap/core/error.h"

namespace omnicap::config {

/// Which driver delivers a camera's frames.
enum class Driver { sim, aravis, v4l2 };

/// Every driver, in the order the rig file lists them in error messages.
inline constexpr std::array<Driver, 3> kAllDrivers = {Driver::sim, Driver::aravis, Driver::v4l2};

/// The driver's name in rig files: "sim", "aravis" or "v4l2" ("?" for a value outside the enum).
/// Pure; any thread.
[[nodiscard]] std::string_view to_string(Driver driver);

/// The driver named `name` (exact, case-sensitive). Fails with reason
/// "unknown driver 'x'; expected one of sim, aravis, v4l2" and an empty `where`.
/// Pure; any thread.
[[nodiscard]] Result<Driver> parse_driver(std::string_view name);

/// Where a camera's frames come from.
struct Source {
  Driver driver = Driver::sim;
  /// Aravis device id or serial, /dev/videoN for V4L2; may be empty (sim, or "the first found").
  std::string device;
  /// Aravis cameras: GenICam features set on this camera at configure, in the file's order,
  /// after the standard ones and those of the command line or daemon config (`source: {driver:
  /// aravis, device: X, features: {ExposureAuto: "Off", GevSCPD: 2000}}`). Names are GenICam
  /// names ([A-Za-z][A-Za-z0-9_]*); values are the text the feature takes.
  std::vector<std::pair<std::string, std::string>> features = {};

  bool operator==(const Source&) const = default;
};

/// One camera of the ring, as the rig file describes it.
struct CameraSpec {
  /// [A-Za-z0-9_-]+, at most 64 characters, unique in the rig; names the camera's files.
  std::string id;
  /// Nominal ring angle in degrees, in [0, 360); strictly increasing along `Rig::cameras`.
  double alpha_deg = 0;
  Source source;
  Intrinsics intrinsics;
  /// The lens: the file's `distortion` (OpenCV's k1 k2 p1 p2 k3, model pinhole) or its
  /// `fisheye` (OpenCV's fisheye k1 k2 k3 k4, model fisheye), never both; a pinhole lens
  /// without distortion when the file gives neither.
  Distortion distortion;
  /// Whether the file gave a `distortion` or `fisheye` entry (rig_to_yaml writes a pinhole lens
  /// back only then, or when it is not the identity; a fisheye lens always).
  bool distortion_given = false;
  /// Measured world -> camera pose; nullopt = the ideal pose at alpha_deg (see
  /// Rig::cam_from_world).
  std::optional<CamFromWorld> pose;

  bool operator==(const CameraSpec&) const = default;
};

/// A camera ring.
struct Rig {
  std::string name;
  /// Nominal ring radius r in metres, in (0, 100].
  double radius_m = 0;
  /// The ideal camera every input is aligned to. When the file omits it (ideal_given = false) it
  /// is the mean of the cameras' intrinsics, which then must all have the same width and height.
  Intrinsics ideal;
  bool ideal_given = false;
  /// In ring order.
  std::vector<CameraSpec> cameras;

  /// The pose of camera i: its measured `pose` when given, else the ideal pose at its alpha_deg
  /// on a ring of radius_m (ideal_cam_from_world, geometry.md Eq. 2). Throws std::out_of_range
  /// when i >= cameras.size() (a bug in the caller). Pure; any thread.
  [[nodiscard]] CamFromWorld cam_from_world(std::size_t i) const;

  /// The index of the camera with this id, or nullopt. Pure; any thread.
  [[nodiscard]] std::optional<std::size_t> camera_index(std::string_view id) const;

  bool operator==(const Rig&) const = default;
};

/// Parses and validates a rig file's text. `source_name` (usually the file's path) starts every
/// error location: `where` = "<source_name>:<line>:<col>: <field path>" (1-based line and column
/// of the offending value, or of the map that lacks a field), e.g.
/// "rig.yaml:12:5: cameras[3].pose.R" with reason "not a rotation (det = -1.00)". YAML syntax
/// errors give "<source_name>:<line>:<col>" alone. Block and flow (JSON) style both load.
/// On any error only the error comes back: nothing is half-loaded. Pure; any thread.
[[nodiscard]] Result<Rig> parse_rig(std::string_view yaml_text, std::string_view source_name);

/// Reads the file at `path` and parses it with parse_rig, using the path as the source name.
/// A missing, unreadable or oversized (> 16 MiB) file fails with `where` = the path and the
/// reason (e.g. "cannot open: No such file or directory"). Reads only; any thread.
[[nodiscard]] Result<Rig> load_rig_file(const std::filesystem::path& path);

/// The built-in default rig (config/rigs/sim16.yaml, compiled in): 16 simulated cameras on a
/// 0.20 m ring. Never fails unless that file is broken (a bug caught by the tests).
/// Parsed once, on first use (thread-safe); any thread.
[[nodiscard]] Result<Rig> default_rig();

/// The rig as rig-file YAML: block style, intrinsics, distortion, matrices and sources in flow
/// style as in the spec, every number in the shortest form that reads back as the same double,
/// so parse_rig(rig_to_yaml(rig)) == rig for every valid rig. `ideal` is written when it was
/// given (or differs from the mean of the cameras), `distortion` when it was given or is
/// non-zero, `fisheye` for a fisheye lens. Does not validate (an invalid rig is written as it is).
/// Pure; any thread.
[[nodiscard]] std::string rig_to_yaml(const Rig& rig);

/// Validates the rig, then writes rig_to_yaml(rig) to `path` atomically: the text goes to a
/// temporary file in the same directory, which is flushed to disk (fsync) and renamed over
/// `path`. On failure the temporary file is removed and an existing file at `path` is left as it
/// was; the error's `where` is the path. A rig that fails validate_rig is not written.
/// Any thread; concurrent saves to one path leave one complete file (the last rename wins).
[[nodiscard]] Result<void> save_rig_file(const Rig& rig, const std::filesystem::path& path);

/// The checks parse_rig makes on values, for rigs built or edited in code: names, ids, ring
/// order, ranges, finiteness, rotations, and equal camera sizes when the ideal is not given.
/// `where` is "<source_name>: <field path>" (no line numbers), or just the field path when
/// source_name is empty. Pure; any thread.
[[nodiscard]] Result<void> validate_rig(const Rig& rig, std::string_view source_name);

/// The widest angle between two cameras adjacent on the ring, wrapping past 360 degrees (2 pi
/// with fewer than two cameras): the gap that decides the stereo coverage (Schroers Eq. 17).
[[nodiscard]] double widest_ring_gap_rad(const Rig& rig);

/// The mean of the cameras' intrinsics (width and height of the first camera; zero for none):
/// the ideal camera of a rig whose file gives none. Pure; any thread.
[[nodiscard]] Intrinsics mean_intrinsics(const std::vector<CameraSpec>& cameras);

/// The smallest horizontal field of view among the rig's cameras, each through its own lens
/// (core's horizontal_fov(k, d)).
[[nodiscard]] double narrowest_hfov_rad(const Rig& rig);

}  // namespace omnicap::config
