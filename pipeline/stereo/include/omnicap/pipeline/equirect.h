#pragma once
// Slices to equirectangular images, for VR players and 360 video (geometry.md "Equirectangular
// output"): per eye W x W/2 over the full sphere, column c at azimuth 2 pi (c + 0.5) / W, row r
// at elevation pi (r + 0.5) / (W/2) - pi/2 (downward), its pixel the slice's at the same azimuth
// and at slice row k = cy + fy tan(e). Rows whose k falls off the slice carry no image: black,
// or cropped away (EquirectLayout says which rows the output holds, for the video's projection
// bounds).
//
// The maps are made once per layout, so one projection serves every set of a take.
//
// Threading: create() is pure; project() is const and reentrant.

#include <cstdint>

#include <opencv2/core.hpp>

#include "omnicap/core/error.h"
#include "omnicap/core/ring_camera.h"

namespace omnicap::pipeline {

struct EquirectLayout {
  int width = 0;        ///< W, even
  int full_height = 0;  ///< W / 2: the whole sphere
  RowSpan content;      ///< rows of the whole-sphere image that hold image
  /// The rows the output holds, of the whole-sphere image: all of them, or with crop the
  /// content rows grown to an even count (so that 4:2:0 chroma never mixes the two eyes of a
  /// top-bottom frame): then possibly one row without content, at the bottom or the top.
  RowSpan output;
  [[nodiscard]] bool cropped() const { return output.count != full_height; }
  /// Spherical Video V2's projection bounds (`equi` box): the fractions of the whole-sphere
  /// height cropped away at the top and at the bottom, 0.32 fixed point.
  [[nodiscard]] std::uint32_t bound_top() const;
  [[nodiscard]] std::uint32_t bound_bottom() const;
};

class EquirectProjection {
 public:
  /// For slices of `slice` size made with the working-scale ideal camera `ideal`. width 0: the
  /// default (the slice width rounded up to even). Fails for an odd width or one under 16
  /// (naming it), and when no row of the sphere has content.
  [[nodiscard]] static Result<EquirectProjection> create(const Intrinsics& ideal, SliceSize slice,
                                                         int width, bool crop);

  [[nodiscard]] const EquirectLayout& layout() const { return layout_; }

  /// `slice` (slice size; 8- or 16-bit, 1 or 3 channels) to `out`: width x output.count rows,
  /// of the slice's type. Bilinear; the azimuth wraps around at 360 degrees, and the rows within
  /// half a pixel of the slice's top or bottom edge repeat that edge's row.
  void project(const cv::Mat& slice, cv::Mat& out) const;

 private:
  EquirectLayout layout_;
  SliceSize slice_;
  // For the output rows with content: x and y in the slice padded by one column on each side.
  cv::Mat map_x_;
  cv::Mat map_y_;
  int first_mapped_row_ = 0;  // of the output
};

}  // namespace omnicap::pipeline
