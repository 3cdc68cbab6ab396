#pragma once
// The two input files of `omnicap ibr` (shared/spec/interfaces.md, "Virtual-camera rendering from
// a ray database", Ichimura's method, core/virtual_camera.h): the camera path of a ray database
// (PATH.csv: one row per frame, `file,tx,tz,phi_deg,f_px`) and the virtual view (VIEW.yaml:
// `{ tx, tz, phi_deg, f_px, width, height, focal_surface, proxy }`, each surface `{ depth_m: D }`
// or `{ polyline: [[x, z], ...] }`). docs/ibr-format.md documents both.
//
// Threading: every function is pure or reads only the file it is given; any thread.

#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "omnicap/core/error.h"
#include "omnicap/core/virtual_camera.h"

namespace omnicap::config {

/// One frame of the ray database: its image file (relative to the database directory) and its
/// camera (pose on the plane Y = 0 and focal length in pixels).
struct PathFrame {
  std::string file;
  PlanarPinhole camera;
  int line = 0;  ///< its line in PATH.csv, for messages
};

/// The rows of a PATH.csv text named `source`. The header names the columns file, tx, tz,
/// phi_deg and f_px, in any order (no others); blank lines and a trailing CR are ignored. Errors
/// say "<source>:<line>: <column>: <reason>" (a number that is not one, f_px <= 0, a missing
/// column, a row with too few or too many fields, no rows).
[[nodiscard]] Result<std::vector<PathFrame>> parse_camera_path(std::string_view text,
                                                               std::string_view source);
[[nodiscard]] Result<std::vector<PathFrame>> load_camera_path(const std::filesystem::path& path);

/// A surface of the view: a plane facing it at `depth_m`, or a polyline in the plane Y = 0.
struct SurfaceSpec {
  std::optional<double> depth_m;
  std::vector<PlanePoint> polyline;  ///< as given, or the facing plane made into one
};

struct VirtualViewSpec {
  PlanarPinhole camera;  ///< pose and focal length; the principal point is the image centre
  int width = 0;
  int height = 0;
  SurfaceSpec focal_surface;
  SurfaceSpec proxy;  ///< the focal surface's when the file gives none
};

/// A VIEW.yaml text named `source`. tx, tz, phi_deg, f_px, width, height and focal_surface are
/// required; proxy defaults to the focal surface. A depth plane is made a polyline wide enough
/// for every column of the view (core's facing_plane). Errors are located like the rig file's:
/// "<source>:<line>:<col>: <field>: <reason>".
[[nodiscard]] Result<VirtualViewSpec> parse_virtual_view(std::string_view yaml_text,
                                                         std::string_view source);
[[nodiscard]] Result<VirtualViewSpec> load_virtual_view(const std::filesystem::path& path);

}  // namespace omnicap::config
