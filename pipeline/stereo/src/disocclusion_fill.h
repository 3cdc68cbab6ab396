#pragma once
// The omnistereo renderer's disocclusion fill (omnistereo_renderer.h): once a slice is whole, a
// second pass over each of its rows gives the unsupported pixels beside supported ones the colour
// the camera that sees them has at the parallax of those neighbours. And the nearest-camera
// baseline, which like the fill takes its colours from camera_samples.h.
//
// Threading: both read the plan and the images and write only their row or their pair's columns
// of the target: several workers may run them for different rows, pairs or slices.

#include <cstddef>
#include <span>

#include "renderer_plan.h"

namespace omnicap::pipeline::detail {

// The second pass over row `row` of slice `slice`, once every pair has filled its columns:
// each unsupported pixel from the supported pixels beside it in the row. Labels stay as they are.
template <typename T, int CN>
void fill_row(const RenderPlan& plan, std::span<const CameraImages> images, std::size_t slice,
              int row, const SliceTarget& target);

// The nearest-camera baseline: each slice column `pair` supplies, from the nearer camera, aligned
// for infinity.
template <typename T, int CN>
void nearest_pair(const RenderPlan& plan, std::span<const CameraImages> images, std::size_t slice,
                  const NeighbourPair& pair, const SliceTarget& target);

}  // namespace omnicap::pipeline::detail
