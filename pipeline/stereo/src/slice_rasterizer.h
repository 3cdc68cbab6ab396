#pragma once
// The omnistereo renderer's slice rasterizer (omnistereo_renderer.h, "slice mapping"): the pixel
// grid of each direction's strip, every vertex placed where its trajectory crosses the slice
// column's angle (Eq. 6-9, 11-12), rasterized into the slice as triangles with weights 1 - t and
// t, a z-test on the parallax and tears at depth edges; and the reference mode, which warps the
// whole intermediate view of each slice column and cuts that column out. Pixels that nothing
// reaches take the point at infinity and are labelled unsupported (or out of view) for the fill
// (disocclusion_fill.h).
//
// Threading: a RasterScratch is used by one worker at a time; slice_pair() may run on several
// workers for pairs that write disjoint columns, reference_column() for different columns.

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "renderer_plan.h"
#include "slice_correspondence.h"

namespace omnicap::pipeline::detail {

// A vertex of the warped pixel grid: where it lands, its time t, parallax d and weight.
struct Vertex {
  float x = 0;  // slice column (local to the strip being filled) or view column
  float y = 0;
  float t = 0;
  float d = 0;  // omega_a - omega_b, larger = nearer
  float w = 0;
  bool ok = false;
};

// A row of vertices, field by field, so that four neighbouring quads load as vectors. ok is a
// lane mask: -1 (all bits set) or 0.
struct VertexRow {
  std::vector<float> x, y, t, d, w;
  std::vector<std::int32_t> ok;
  void resize(std::size_t n) {
    for (std::vector<float>* v : {&x, &y, &t, &d, &w}) v->resize(n);
    ok.resize(n);
  }
  [[nodiscard]] Vertex at(int i) const {
    const auto k = static_cast<std::size_t>(i);
    return {x[k], y[k], t[k], d[k], w[k], ok[k] != 0};
  }
};

// A worker's buffers for rasterizing, sized once for the plan's method.
struct RasterScratch {
  explicit RasterScratch(const RenderPlan& plan);
  // The accumulators of the pixels being filled (a pair's slice columns, or the reference's
  // view), as floats: the typed loops take them as their channel count's accumulators.
  std::vector<float> accumulators;
  VertexRow rows[2];              // the two rows of vertices of the quads being rasterized
  std::vector<float> colours[2];  // the source colour of each vertex of rows[k], CN floats each
};

// What the rasterizer reads of one set: the plan, the rectified images (per camera) and the
// checked matches (per direction).
struct RasterInputs {
  const RenderPlan& plan;
  std::span<const CameraImages> images;
  std::span<const DirectionMatches> matches;
};

// Slice mapping: both directions of `pair` rasterized into the columns the pair supplies to
// `slice`.
template <typename T, int CN>
void slice_pair(const RasterInputs& in, std::size_t slice, const NeighbourPair& pair,
                RasterScratch& scratch, const SliceTarget& out);

// The reference mode: the intermediate view at slice column `column`'s ring angle (supplied by
// pair `pair`), forward-warped in full, then read at that column for every row.
template <typename T, int CN>
void reference_column(const RasterInputs& in, std::size_t slice, std::size_t pair, int column,
                      RasterScratch& scratch, const SliceTarget& out);

}  // namespace omnicap::pipeline::detail
