// The renderer's disocclusion fill and its camera samples (disocclusion_fill.h).

#include "disocclusion_fill.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <utility>

#include "camera_samples.h"
#include "render_pixels.h"

namespace omnicap::pipeline::detail {
namespace {

// A supported pixel of a slice row: its parallax and colour.
template <int CN>
struct SupportedPixel {
  float parallax = 0;
  std::array<float, CN> colour{};
};

// The supported pixels nearest to a pixel on its left and on its right: the nearer (larger
// parallax) and the farther one; both the same where only one side has one (count 1).
template <int CN>
struct SupportedNeighbours {
  int count = 0;
  SupportedPixel<CN> nearer, farther;
};

// The neighbours of the two sides' found pixels (-1: none on that side), `pixel` reading one.
template <int CN, typename Pixel>
SupportedNeighbours<CN> neighbours_found(const std::array<int, 2>& found, const Pixel& pixel) {
  SupportedNeighbours<CN> b;
  if (found[0] < 0 && found[1] < 0) return b;
  if (found[0] < 0 || found[1] < 0) {
    b.count = 1;
    b.nearer = b.farther = pixel(found[0] < 0 ? found[1] : found[0]);
    return b;
  }
  b.count = 2;
  b.nearer = pixel(found[0]);
  b.farther = pixel(found[1]);
  if (b.nearer.parallax < b.farther.parallax) std::swap(b.nearer, b.farther);
  return b;
}

// The supported neighbours of pixel x in a slice row of `width` pixels (which wraps around at
// 360 degrees), looking at most `reach` pixels away.
template <typename T, int CN>
SupportedNeighbours<CN> supported_neighbours(const std::uint8_t* support, const float* parallax,
                                             const T* image, int width, int x, int reach) {
  std::array<int, 2> found{-1, -1};  // left, right
  for (int side = 0; side < 2; ++side) {
    for (int k = 1; k <= reach; ++k) {
      int c = side == 0 ? x - k : x + k;
      c = c < 0 ? c + width : (c >= width ? c - width : c);
      if (support[c] == kSupported) {
        found[side] = c;
        break;
      }
    }
  }
  auto pixel = [&](int c) {
    SupportedPixel<CN> n;
    n.parallax = parallax[c];
    for (int k = 0; k < CN; ++k) n.colour[k] = static_cast<float>(image[c * CN + k]);
    return n;
  };
  return neighbours_found<CN>(found, pixel);
}

// The supported pixels nearest to pixel (x, row) above and below it in its column, at most
// `reach` rows away: for a pixel whose row has none near it (the top and bottom rows, where the
// cameras' views end).
template <typename T, int CN>
SupportedNeighbours<CN> supported_in_column(const SliceTarget& target, int x, int row, int reach) {
  const int rows = target.support.rows;
  std::array<int, 2> found{-1, -1};  // above, below
  for (int side = 0; side < 2; ++side) {
    for (int k = 1; k <= reach; ++k) {
      const int r = side == 0 ? row - k : row + k;
      if (r < 0 || r >= rows) break;
      if (target.support.ptr<std::uint8_t>(r)[x] == kSupported) {
        found[side] = r;
        break;
      }
    }
  }
  auto pixel = [&](int r) {
    SupportedPixel<CN> n;
    n.parallax = target.parallax.ptr<float>(r)[x];
    const T* p = target.image.ptr<T>(r) + static_cast<std::ptrdiff_t>(x) * CN;
    for (int k = 0; k < CN; ++k) n.colour[k] = static_cast<float>(p[k]);
    return n;
  };
  return neighbours_found<CN>(found, pixel);
}

// An unsupported pixel (no correspondence reached it) beside supported ones is most often
// disoccluded: background that one camera sees and the other hides behind nearer content, so the
// forward-backward check failed there, and the blend at infinity it holds ghosts the nearer
// content into it. Two hypotheses are tried, each with the parallax of a supported pixel beside
// it: the nearer one's, taken where both cameras agree on the colour there (a gap in the nearer
// surface, at a torn edge) or where one camera's sample has the nearer pixel's colour (the
// nearer surface's edge); else the farther one's, where the camera that sees that background
// matches its colour: both samples are blended by (1 - t, t) where they agree, otherwise the one
// nearer the background's colour is taken, or where neither is near it their blend. Returns
// whether `colour` was set; otherwise (nothing beside it, or no camera sees the hypothesis) the
// pixel keeps the point at infinity.
template <typename T, int CN>
bool fill_unsupported(const RenderPlan& plan, std::span<const CameraImages> images,
                      const NeighbourPair& pair, double omega_u, double t,
                      const SliceRayGeometry* ray, int row,
                      const SupportedNeighbours<CN>& neighbours, std::array<float, CN>& colour) {
  if (neighbours.count == 0) return false;
  // Tuning's levels are 8-bit ones: 257 times as many for 16-bit frames.
  constexpr float kLevel = static_cast<float>(std::numeric_limits<T>::max()) / 255.0F;
  const auto agree = static_cast<float>(plan.tuning.fill_agree_level) * kLevel * CN;
  const auto tf = static_cast<float>(t);
  std::array<std::array<float, CN>, 2> sample{};
  std::array<bool, 2> seen{};
  auto apart = [&] {
    float sum = 0;
    for (int k = 0; k < CN; ++k) sum += std::abs(sample[0][k] - sample[1][k]);
    return sum;
  };
  auto blend = [&] {
    for (int k = 0; k < CN; ++k) colour[k] = (1 - tf) * sample[0][k] + tf * sample[1][k];
    return true;
  };
  // Two surfaces only where the parallaxes beside it differ: otherwise both hypotheses are one.
  const bool two_surfaces =
      neighbours.count == 2 &&
      neighbours.nearer.parallax - neighbours.farther.parallax > plan.parallax_tolerance_rad();
  // The seen sample nearest `target`'s colour, where it is within the agreement level of it.
  auto nearest_to = [&](const std::array<float, CN>& target) {
    int pick = -1;
    float best = agree;
    for (int side = 0; side < 2; ++side) {
      if (!seen[static_cast<std::size_t>(side)]) continue;
      float off = 0;
      for (int k = 0; k < CN; ++k) off += std::abs(sample[side][k] - target[k]);
      if (pick < 0 ? off <= best : off < best) {  // a tie goes to camera i
        best = off;
        pick = side;
      }
    }
    if (pick >= 0) colour = sample[static_cast<std::size_t>(pick)];
    return pick >= 0;
  };
  if (two_surfaces) {
    const int count = sample_sides<T, CN>(
        plan, images, pair,
        plan.column_in_cameras(pair, omega_u, t, neighbours.nearer.parallax, ray), row, sample,
        seen);
    if (count == 2 && apart() <= agree) return blend();
    // At the nearer surface's edge only one camera may still see it (the other sees what is
    // beside it): its sample, where it has the nearer surface's colour (best and depth-sgbm
    // gain on near objects: bench_omnistereo --scene indoor --scales 0.125,0.25,0.5).
    if (count >= 1 && nearest_to(neighbours.nearer.colour)) return true;
  }
  const SupportedPixel<CN>& background = neighbours.farther;
  const int count = sample_sides<T, CN>(
      plan, images, pair, plan.column_in_cameras(pair, omega_u, t, background.parallax, ray), row,
      sample, seen);
  if (count == 0) return false;
  if (count == 1) {
    colour = sample[seen[0] ? 0 : 1];
    return true;
  }
  if (apart() <= agree) return blend();
  // Nearer the background's colour than two samples may differ and still agree (a wider level
  // keeps more of DIS's wrong parallaxes: preview and balanced score lower).
  if (nearest_to(background.colour)) return true;
  // Neither: the blend at the background's parallax is still nearer the truth than the blend at
  // infinity (bench_omnistereo --scene indoor, PSNR on near objects).
  return blend();
}

}  // namespace

// By slice mapping or the reference alike, so that both fill the same way. Pixels out of view
// of one camera keep what the other sees at infinity; those out of view of both at infinity
// (kSeenByNeither: black so far) take what a camera sees of them at their neighbours' parallax,
// in their row or else in their column (near the top and bottom, where the cameras' views end,
// and more so where a pose error turns one away, a near surface is often seen by one camera
// where its direction at infinity is seen by neither), and are labelled out of view.
template <typename T, int CN>
void fill_row(const RenderPlan& plan, std::span<const CameraImages> images, std::size_t slice,
              int row, const SliceTarget& target) {
  const int width = plan.size.width;
  const int reach = plan.fill_reach_columns();
  const bool at_depth = plan.trajectories_at_depth();
  auto* support_row = target.support.ptr<std::uint8_t>(row);
  const auto* parallax_row = target.parallax.ptr<float>(row);
  T* out = target.image.ptr<T>(row);
  for (int x = 0; x < width; ++x) {
    // Out of view of one camera the pass gains nothing measurable (against the truth there,
    // depth-sgbm: bench/history.md) and they are more than half the pixels it would visit.
    const std::uint8_t label = support_row[x];
    if (label != kUnsupported && label != kSeenByNeither) continue;
    SupportedNeighbours<CN> neighbours =
        supported_neighbours<T, CN>(support_row, parallax_row, out, width, x, reach);
    if (label == kSeenByNeither) {
      support_row[x] = kOutOfView;
      if (neighbours.count == 0) neighbours = supported_in_column<T, CN>(target, x, row, reach);
    }
    const SliceColumn& column = plan.slice_columns[slice][static_cast<std::size_t>(x)];
    std::array<float, CN> colour{};
    if (fill_unsupported<T, CN>(plan, images, plan.pairs[static_cast<std::size_t>(column.pair)],
                                plan.slices[slice].omega_rad, column.at_infinity.t,
                                at_depth ? &column.ray : nullptr, row, neighbours, colour)) {
      store_pixel<T, CN>(colour, out + static_cast<std::ptrdiff_t>(x) * CN);
    }
  }
}

template <typename T, int CN>
void nearest_pair(const RenderPlan& plan, std::span<const CameraImages> images, std::size_t slice,
                  const NeighbourPair& pair, const SliceTarget& target) {
  const PairColumns& pc = plan.columns[slice][static_cast<std::size_t>(&pair - plan.pairs.data())];
  const SliceSize& size = plan.size;
  for (int c = pc.begin; c < pc.end; ++c) {
    int column = c % size.width;
    if (column < 0) column += size.width;
    const ColumnInCameras at = plan.infinity_column(pair, plan.slices[slice].omega_rad,
                                                    (c - pc.c_at_t0) / pc.columns_per_t);
    for (int y = 0; y < size.height; ++y) {
      std::array<float, CN> colour{};
      const int seen = sample_infinity<T, CN>(plan, images, pair, at, y, true, colour);
      target.support.at<std::uint8_t>(y, column) = seen == 2 ? kSupported : kOutOfView;
      store_pixel<T, CN>(colour, target.image.ptr<T>(y) + static_cast<std::ptrdiff_t>(column) * CN);
    }
  }
}

#define OMNICAP_INSTANTIATE_FILL(T, CN)                                                            \
  template void fill_row<T, CN>(const RenderPlan&, std::span<const CameraImages>, std::size_t,     \
                                int, const SliceTarget&);                                          \
  template void nearest_pair<T, CN>(const RenderPlan&, std::span<const CameraImages>, std::size_t, \
                                    const NeighbourPair&, const SliceTarget&);
OMNICAP_FOR_EACH_RENDER_PIXEL(OMNICAP_INSTANTIATE_FILL)
#undef OMNICAP_INSTANTIATE_FILL

}  // namespace omnicap::pipeline::detail
