// Slices to equirectangular images (equirect.h).

#include "omnicap/pipeline/equirect.h"

#include <algorithm>
#include <cmath>
#include <string>

#include <fmt/core.h>
#include <opencv2/imgproc.hpp>

namespace omnicap::pipeline {

namespace {

/// rows / height as 0.32 fixed point (Spherical Video V2, "Equirectangular Projection Box").
std::uint32_t fixed_0_32(int rows, int height) {
  const double v = std::ldexp(static_cast<double>(rows) / height, 32);
  return static_cast<std::uint32_t>(std::min(std::round(v), 4294967295.0));
}

}  // namespace

std::uint32_t EquirectLayout::bound_top() const {
  return fixed_0_32(output.first, full_height);
}

std::uint32_t EquirectLayout::bound_bottom() const {
  return fixed_0_32(full_height - output.first - output.count, full_height);
}

Result<EquirectProjection> EquirectProjection::create(const Intrinsics& ideal, SliceSize slice,
                                                      int width, bool crop) {
  const int w = width == 0 ? equirect_default_width(slice.width) : width;
  if (w % 2 != 0 || w < 16) {
    return fail("--width", fmt::format("{}: the equirectangular width must be even and at least "
                                       "16 (its height is half of it)",
                                       w));
  }
  EquirectProjection p;
  p.slice_ = slice;
  EquirectLayout& l = p.layout_;
  l.width = w;
  l.full_height = w / 2;
  l.content = equirect_content_rows(ideal, slice.height, w);
  if (l.content.count == 0) {
    return fail("projection", fmt::format("no row of a {} x {} equirectangular image falls on the "
                                          "{}-row slice",
                                          w, w / 2, slice.height));
  }
  l.output = {0, l.full_height};
  if (crop) {
    l.output = l.content;
    if (l.output.count % 2 != 0) {
      // Grow by one row, downward unless the content already reaches the bottom.
      if (l.output.first + l.output.count < l.full_height) {
        ++l.output.count;
      } else {
        --l.output.first;
        ++l.output.count;
      }
    }
  }
  // Maps for the output rows with content, into the slice padded by one wrapped column on each
  // side (so that the bilinear interpolation across 360 degrees reads the other edge).
  const int first = std::max(l.content.first, l.output.first);
  const int last = std::min(l.content.first + l.content.count, l.output.first + l.output.count);
  p.first_mapped_row_ = first - l.output.first;
  p.map_x_.create(last - first, w, CV_32FC1);
  p.map_y_.create(last - first, w, CV_32FC1);
  for (int r = first; r < last; ++r) {
    const double k = slice_row_of_elevation(ideal, equirect_row_elevation(r, w));
    const auto y = static_cast<float>(std::clamp(k, 0.0, slice.height - 1.0));
    auto* mx = p.map_x_.ptr<float>(r - first);
    auto* my = p.map_y_.ptr<float>(r - first);
    for (int c = 0; c < w; ++c) {
      const double x = slice_column_of_azimuth(equirect_column_azimuth(c, w), slice.width);
      mx[c] = static_cast<float>(x + 1);
      my[c] = y;
    }
  }
  return p;
}

void EquirectProjection::project(const cv::Mat& slice, cv::Mat& out) const {
  CV_Assert(slice.cols == slice_.width && slice.rows == slice_.height);
  out.create(layout_.output.count, layout_.width, slice.type());
  out.setTo(cv::Scalar::all(0));
  if (map_x_.empty()) return;
  cv::Mat padded;
  cv::copyMakeBorder(slice, padded, 0, 0, 1, 1, cv::BORDER_WRAP);
  cv::Mat rows = out.rowRange(first_mapped_row_, first_mapped_row_ + map_x_.rows);
  cv::remap(padded, rows, map_x_, map_y_, cv::INTER_LINEAR, cv::BORDER_REPLICATE);
}

}  // namespace omnicap::pipeline
