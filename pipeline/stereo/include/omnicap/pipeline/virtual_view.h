#pragma once
// A new perspective view from a ray database (Ichimura, "Image-Based Rendering by Virtual 1D
// Cameras", shared/papers/000_d47d5a05e4a7c934.txt, Step 9): each column of the view is a virtual
// 1D camera whose ray is found in the database frames recorded near where it crosses the camera
// path (core/virtual_camera.h's plan_virtual_column: Steps 1-8), its rows scaled by the factor that
// keeps the aspect ratio right at the geometric proxy (Step 7, Eq. 13), and the few nearest
// cameras averaged with Gaussian weights (the aperture of Step 8). The database is a camera path
// (a dolly move, a sweep: `omnicap ibr --db`) or the rig's ring (`omnicap ibr --rig`, frames
// rectified onto the ideal ring cameras, rectify.h), where the path is closed and the polar form
// of the scaling factor (Appendix A) is used.
//
// The plan depends only on the geometry, so it is made once (create) and every set of frames is
// then one pass over the view's pixels (render): the call a live preview makes per set.
//
// Threading: create is pure (any thread). A renderer is immutable after create: render() may run
// on several threads at once, each with its own output.

#include <cstddef>
#include <span>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "omnicap/config/rig.h"
#include "omnicap/config/virtual_view.h"
#include "omnicap/core/error.h"
#include "omnicap/core/virtual_camera.h"

namespace omnicap::pipeline {

/// The cameras of the frames, in path order, and what their frames share.
struct RayDatabase {
  std::vector<PlanarPinhole> cameras;
  cv::Size frame_size;
  cv::Point2d principal;  ///< (cx, cy) of every frame; columns count from cx (Eq. 12)
  bool ring = false;      ///< a closed loop of cameras: see the header comment
};

/// The rig's ideal ring cameras (rig.ideal at each camera's ring angle), in the rig's order, as a
/// ring database: frames rectified at scale 1 (make_rectify_map) are its images. Fails unless the
/// ideal camera has square pixels (fx = fy: a 1D camera has one focal length).
[[nodiscard]] Result<RayDatabase> ring_database(const config::Rig& rig);

struct VirtualViewSettings {
  bool scaling = true;  ///< Step 7; false: every scale 1 (`--no-scaling`)
  int aperture = 3;     ///< Step 8: cameras averaged per column
  double aperture_variance = 4;
};

/// A run of view columns [first, last] that no database camera supplies, and why (the ray
/// misses the camera path, the focal surface, ...): left black.
struct MissingColumns {
  int first = 0;
  int last = 0;
  std::string reason;
};

/// What one render did.
struct VirtualViewStats {
  std::size_t black_pixels = 0;  ///< in missing columns, or above or below every source frame
};

class VirtualViewRenderer {
 public:
  /// Plans every column of `view` from `database`. A column that cannot be planned is not an
  /// error: it is listed in missing_columns(). Fails for an empty or inconsistent database
  /// (fewer than 2 cameras, a bad frame size) or bad settings, naming them.
  [[nodiscard]] static Result<VirtualViewRenderer> create(RayDatabase database,
                                                          const config::VirtualViewSpec& view,
                                                          const VirtualViewSettings& settings = {});

  /// The view from one set of frames, in database order, all of frame_size and one type (8- or
  /// 16-bit, 1 or 3 channels): `out` becomes view.width x view.height of that type. Reuses `out`.
  [[nodiscard]] Result<VirtualViewStats> render(std::span<const cv::Mat> frames,
                                                cv::Mat& out) const;

  [[nodiscard]] const std::vector<MissingColumns>& missing_columns() const { return missing_; }
  [[nodiscard]] int planned_columns() const;
  [[nodiscard]] const RayDatabase& database() const { return database_; }

 private:
  /// One database camera's share of a column: where that column is in its frame and how its rows
  /// scale.
  struct Tap {
    int camera = 0;
    float weight = 0;
    float x = 0;      ///< the frame's column (absolute pixels)
    float scale = 1;  ///< view row offset = scale * frame row offset (Eq. 13)
  };
  VirtualViewRenderer() = default;
  template <typename T, int CN>
  VirtualViewStats render_typed(std::span<const cv::Mat> frames, cv::Mat& out) const;

  RayDatabase database_;
  config::VirtualViewSpec view_;
  std::vector<int> first_tap_;  ///< per column, into taps_; first_tap_[width] = taps_.size()
  std::vector<Tap> taps_;
  std::vector<MissingColumns> missing_;
};

}  // namespace omnicap::pipeline
