#pragma once
// Stereo coverage of a ring: the minimum visible depth of Schroers et al. Sec. 5.3, Eq. 17 and
// Appendix (Eq. 27-28), and the camera field of view it needs. Pure functions, any thread.

#include <optional>

#include "omnicap/core/camera_types.h"
#include "omnicap/core/error.h"

namespace omnicap {

/// The horizontal field of view of a pinhole camera in radians, from the left edge of column 0
/// (u = -0.5) to the right edge of the last column (u = width - 0.5); cx need not be centred.
[[nodiscard]] double horizontal_fov(const Intrinsics& k);

/// The horizontal field of view of a camera with lens d, along the row through the principal
/// point, edge to edge as above. A pinhole lens gives horizontal_fov(k) (its distortion is not
/// counted, as everywhere the field of view is asked for); a fisheye lens' field follows its own
/// model (a pinhole reading of one would miss tens of degrees). A side whose edge pixel holds no
/// ray (past the lens' fold, or at or beyond 90 degrees) counts up to the last pixel that does.
[[nodiscard]] double horizontal_fov(const Intrinsics& k, const Distortion& d);

/// Distances beyond which every direction on the ring plane is seen by two adjacent cameras of n
/// evenly spaced ones (theta = 2 pi / n) with horizontal field of view beta:
/// d = r sin(beta / 2) / sin(beta / 2 - theta) from the centre O, and d - r from the ring.
/// There is no stereo coverage (and no depth) when beta / 2 <= theta.
struct StereoCoverage {
  bool stereo_coverage = false;
  std::optional<double> min_depth_from_center_m;
  std::optional<double> min_depth_from_ring_m;
};

/// Fails for n < 2, a negative or non-finite radius, or beta outside (0, pi).
[[nodiscard]] Result<StereoCoverage> minimum_visible_depth(int cameras, double radius_m,
                                                           double hfov_rad);

/// The same for one pair of adjacent cameras spacing_rad apart (the paper's theta): for a ring that
/// is not evenly spaced, the widest gap decides. Fails for a spacing outside (0, pi].
[[nodiscard]] Result<StereoCoverage> minimum_visible_depth_for_spacing(double spacing_rad,
                                                                       double radius_m,
                                                                       double hfov_rad);

}  // namespace omnicap
