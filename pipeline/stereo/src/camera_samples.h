#pragma once
// The samples of a slice column's point in a neighbour pair's cameras (renderer_plan.h's
// ColumnInCameras says where it falls): bilinear in each camera that sees it, and the blend of the
// two (or the nearer camera's) that a slice pixel nothing reached takes at infinity. The
// rasterizer (slice_rasterizer.h), the fill and the nearest-camera baseline (disocclusion_fill.h)
// take them per pixel, so they are here, in the header, where each of those files can inline them
// (bench_omnistereo --presets preview --scales 0.25, the slice stage).
//
// Threading: pure functions of the plan and the images.

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>

#include <opencv2/core.hpp>

#include "renderer_plan.h"

namespace omnicap::pipeline::detail {

template <typename T, int CN>
inline std::array<float, CN> pixel_colour(const cv::Mat& image, int x, int y) {
  std::array<float, CN> c;
  const T* p = image.ptr<T>(y) + static_cast<std::ptrdiff_t>(x) * CN;
  for (int k = 0; k < CN; ++k) c[k] = static_cast<float>(p[k]);
  return c;
}

// The point of `column` at `row`, sampled bilinearly in cameras i (side 0) and j (side 1) where
// they see it, in the ideal view or the rows beyond it (RenderPlan::margin_rows: a camera turned
// away from its ideal pose sees some of what falls there). Returns how many of the two do (0, 1
// or 2).
template <typename T, int CN>
int sample_sides(const RenderPlan& plan, std::span<const CameraImages> images,
                 const NeighbourPair& pair, const ColumnInCameras& column, double row,
                 std::array<std::array<float, CN>, 2>& sample, std::array<bool, 2>& seen) {
  const Intrinsics& ideal = plan.ideal;
  const auto margin = static_cast<double>(plan.margin_rows);
  const double rows = ideal.height + 2 * margin;
  seen = {false, false};
  for (int side = 0; side < 2; ++side) {
    if (!column.in_view[side]) continue;
    const int camera = side == 0 ? pair.i : pair.j;
    const cv::Mat& mask = plan.cameras[static_cast<std::size_t>(camera)].mask_with_margins;
    const cv::Mat& rectified = images[static_cast<std::size_t>(camera)].rectified_with_margins;
    // The row in the image with its margins.
    double y = ideal.cy + (row - ideal.cy) * column.inv_cos[side] + margin;
    if (y < -0.5 || y > rows - 0.5) continue;
    y = std::clamp(y, 0.0, rows - 1.0 - 1e-9);
    const double x = column.x[side];
    const int ix = static_cast<int>(x);  // both are >= 0
    const int iy = static_cast<int>(y);
    const auto fx = static_cast<float>(x - ix);
    const auto fy = static_cast<float>(y - iy);
    // Seen where the pixel the point falls in is (a pixel covers half a pixel beyond its
    // centre); bilinear over the four around it that the camera sees, the weights of those it
    // does not see given to the others, so that the black beyond its view is never blended in
    // (where a pose error tilts the view's edge across the rows, issue 31, point 5).
    const std::uint8_t* m0 = mask.ptr<std::uint8_t>(iy) + ix;
    const std::uint8_t* m1 = mask.ptr<std::uint8_t>(iy + 1) + ix;
    const std::uint8_t nearest =
        fy < 0.5F ? (fx < 0.5F ? m0[0] : m0[1]) : (fx < 0.5F ? m1[0] : m1[1]);
    if (nearest == 0) continue;
    const auto p00 = pixel_colour<T, CN>(rectified, ix, iy);
    const auto p10 = pixel_colour<T, CN>(rectified, ix + 1, iy);
    const auto p01 = pixel_colour<T, CN>(rectified, ix, iy + 1);
    const auto p11 = pixel_colour<T, CN>(rectified, ix + 1, iy + 1);
    if (m0[0] != 0 && m0[1] != 0 && m1[0] != 0 && m1[1] != 0) {
      for (int k = 0; k < CN; ++k) {
        sample[side][k] =
            (p00[k] * (1 - fx) + p10[k] * fx) * (1 - fy) + (p01[k] * (1 - fx) + p11[k] * fx) * fy;
      }
    } else {
      std::array<float, 4> w{m0[0] != 0 ? (1 - fx) * (1 - fy) : 0, m0[1] != 0 ? fx * (1 - fy) : 0,
                             m1[0] != 0 ? (1 - fx) * fy : 0, m1[1] != 0 ? fx * fy : 0};
      const float total = w[0] + w[1] + w[2] + w[3];
      for (int k = 0; k < CN; ++k) {
        sample[side][k] = (p00[k] * w[0] + p10[k] * w[1] + p01[k] * w[2] + p11[k] * w[3]) / total;
      }
    }
    seen[side] = true;
  }
  return static_cast<int>(seen[0]) + static_cast<int>(seen[1]);
}

// The point of `column` at `row` in the pair's cameras i and j (`images`: the set's, per camera):
// blended by (1 - t, t), or with `nearest` from the nearer camera alone (the other one when the
// nearer does not see it). Returns how many of the two see it (0, 1 or 2).
template <typename T, int CN>
int sample_infinity(const RenderPlan& plan, std::span<const CameraImages> images,
                    const NeighbourPair& pair, const ColumnInCameras& column, double row,
                    bool nearest, std::array<float, CN>& colour) {
  std::array<std::array<float, CN>, 2> sample{};
  std::array<bool, 2> seen{};
  const int count = sample_sides<T, CN>(plan, images, pair, column, row, sample, seen);
  colour.fill(0);
  if (count == 0) return 0;
  const double t = column.t;
  std::array<double, 2> weight{1 - t, t};
  if (nearest) weight = t < 0.5 ? std::array<double, 2>{1, 0} : std::array<double, 2>{0, 1};
  if (count == 1) weight = {seen[0] ? 1.0 : 0.0, seen[1] ? 1.0 : 0.0};
  const double total = weight[0] + weight[1];
  for (int k = 0; k < CN; ++k) {
    colour[k] = static_cast<float>((weight[0] * sample[0][k] + weight[1] * sample[1][k]) / total);
  }
  return count;
}

}  // namespace omnicap::pipeline::detail
