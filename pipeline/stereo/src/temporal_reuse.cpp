// The per-camera side of the renderer's temporal reuse (temporal_reuse.h).

#include "temporal_reuse.h"

#include <algorithm>
#include <array>
#include <cstddef>

namespace omnicap::pipeline::detail {
namespace {

// A camera whose tiles changed beyond its noise in more than this share changed as a whole.
constexpr double kWholeChange = 0.5;
// A band of brightness with fewer tiles wholly in view is not measured on its own; it takes its
// nearest measured neighbour's noise.
constexpr std::size_t kMinTilesPerBin = 16;
// The most noise learnt (mean squared difference of two frames; 2 sigma^2): sigma 8 grey levels,
// a very noisy camera. A set whose lower quarter differs more is not noise but a change, and is
// not learnt from.
constexpr float kMaxNoise = 128;
// Each set's measurement moves the noise learnt by this share; a band's that more than doubles
// it (moving content of that brightness in most of its tiles) is not taken.
constexpr float kLearnRate = 0.2F;
// After this many sets in a row that changed as a whole (the noise itself changed: a gain
// raised), the noise is learnt afresh from the next set.
constexpr int kRelearnAfter = 10;

cv::Size tile_grid(cv::Size image) {
  return {(image.width + kChangeTilePx - 1) / kChangeTilePx,
          (image.height + kChangeTilePx - 1) / kChangeTilePx};
}

// The pixels of tile (tx, ty) inside an image of `image` (fewer at its right and bottom edges).
int tile_area(cv::Size image, int tx, int ty) {
  const int w = std::min(kChangeTilePx, image.width - tx * kChangeTilePx);
  const int h = std::min(kChangeTilePx, image.height - ty * kChangeTilePx);
  return w * h;
}

// Tile (tx, ty)'s place in the per-tile arrays of a grid `width` tiles wide.
std::size_t tile_index(int width, int tx, int ty) {
  return static_cast<std::size_t>(ty) * static_cast<std::size_t>(width) +
         static_cast<std::size_t>(tx);
}

// The lower quarter of v (reordered); v not empty.
float lower_quarter(std::vector<float>& v) {
  const auto q = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 4);
  std::nth_element(v.begin(), q, v.end());
  return *q;
}

// Each tile's mean grey level and mean squared difference from the reference, in integers
// (a tile's sums stay below 2^31: 64 pixels of at most 255^2).
void tile_statistics(const cv::Mat& gray, CameraChange& c, cv::Size grid) {
  const auto tiles = static_cast<std::size_t>(grid.area());
  c.sums.assign(tiles, 0);
  c.square_sums.assign(tiles, 0);
  for (int y = 0; y < gray.rows; ++y) {
    const auto* now = gray.ptr<std::uint8_t>(y);
    const auto* then = c.reference.ptr<std::uint8_t>(y);
    const auto row =
        static_cast<std::size_t>(y / kChangeTilePx) * static_cast<std::size_t>(grid.width);
    std::int32_t* sum = c.sums.data() + row;
    std::int32_t* square = c.square_sums.data() + row;
    for (int tx = 0; tx < grid.width; ++tx) {
      const int x0 = tx * kChangeTilePx;
      const int x1 = std::min(gray.cols, x0 + kChangeTilePx);
      std::int32_t s = 0;
      std::int32_t q = 0;
      for (int x = x0; x < x1; ++x) {
        const std::int32_t d = static_cast<std::int32_t>(now[x]) - then[x];
        s += now[x];
        q += d * d;
      }
      sum[tx] += s;
      square[tx] += q;
    }
  }
  c.means.resize(tiles);
  c.msds.resize(tiles);
  for (int ty = 0; ty < grid.height; ++ty) {
    for (int tx = 0; tx < grid.width; ++tx) {
      const auto i = tile_index(grid.width, tx, ty);
      const auto area = static_cast<float>(tile_area(gray.size(), tx, ty));
      c.means[i] = static_cast<float>(c.sums[i]) / area;
      c.msds[i] = static_cast<float>(c.square_sums[i]) / area;
    }
  }
}

// c.changed from the noise learnt; the share of the wholly seen tiles that changed.
double judge_tiles(const cv::Mat& seen, CameraChange& c, cv::Size image, std::size_t wholly_seen) {
  std::size_t changed = 0;
  for (int ty = 0; ty < seen.rows; ++ty) {
    const auto* count = seen.ptr<std::uint8_t>(ty);
    auto* out = c.changed.ptr<std::uint8_t>(ty);
    for (int tx = 0; tx < seen.cols; ++tx) {
      const auto i = tile_index(seen.cols, tx, ty);
      out[tx] = c.noise.changed(c.means[i], c.msds[i]) ? 1 : 0;
      if (out[tx] != 0 && count[tx] == tile_area(image, tx, ty)) ++changed;
    }
  }
  return static_cast<double>(changed) / static_cast<double>(wholly_seen);
}

// Judges this set's tiles against the reference (learning the noise first where none is known
// yet): c.changed and c.changed_fraction, the noise learnt. False where the camera changed as a
// whole or nothing can be judged.
bool judge(const cv::Mat& gray, const cv::Mat& seen, CameraChange& c) {
  const cv::Size grid = seen.size();
  tile_statistics(gray, c, grid);

  // Each wholly seen tile's mean squared difference, by band of brightness.
  c.by_bin.resize(FrameNoise::kBins);
  for (auto& b : c.by_bin) b.clear();
  std::size_t total = 0;
  for (int ty = 0; ty < grid.height; ++ty) {
    const auto* count = seen.ptr<std::uint8_t>(ty);
    for (int tx = 0; tx < grid.width; ++tx) {
      if (count[tx] != tile_area(gray.size(), tx, ty)) continue;
      ++total;
      const auto i = tile_index(grid.width, tx, ty);
      c.by_bin[static_cast<std::size_t>(FrameNoise::bin(c.means[i]))].push_back(c.msds[i]);
    }
  }
  if (total == 0) return false;

  // This set's noise per band of brightness; bands without enough tiles take the nearest
  // measured band's (the brighter one where two are as near: shot noise grows with the signal).
  std::array<float, FrameNoise::kBins> sample{};
  std::array<bool, FrameNoise::kBins> measured{};
  bool any = false;
  for (std::size_t b = 0; b < sample.size(); ++b) {
    if (c.by_bin[b].size() < kMinTilesPerBin) continue;
    sample[b] = lower_quarter(c.by_bin[b]);
    measured[b] = true;
    any = true;
  }
  if (!any) return false;
  for (std::size_t b = 0; b < sample.size(); ++b) {
    if (measured[b]) continue;
    for (std::size_t d = 1; d < sample.size(); ++d) {
      if (b + d < sample.size() && measured[b + d]) {
        sample[b] = sample[b + d];
        break;
      }
      if (d <= b && measured[b - d]) {
        sample[b] = sample[b - d];
        break;
      }
    }
  }

  if (!c.known) {
    // The first lesson, from this set: then this set is judged by it.
    if (*std::max_element(sample.begin(), sample.end()) > kMaxNoise) return false;
    c.noise.mean_square_diff = sample;
    c.known = true;
    c.wholly_changed_in_a_row = 0;
    c.changed_fraction = judge_tiles(seen, c, gray.size(), total);
    return c.changed_fraction <= kWholeChange;
  }
  c.changed_fraction = judge_tiles(seen, c, gray.size(), total);
  if (c.changed_fraction > kWholeChange) {
    if (++c.wholly_changed_in_a_row >= kRelearnAfter) c.known = false;
    return false;
  }
  c.wholly_changed_in_a_row = 0;
  for (std::size_t b = 0; b < sample.size(); ++b) {
    float& learnt = c.noise.mean_square_diff[b];
    if (sample[b] <= 2 * learnt + FrameNoise::kFloor) learnt += kLearnRate * (sample[b] - learnt);
  }
  return true;
}

}  // namespace

cv::Mat seen_pixels_per_tile(const cv::Mat& mask) {
  const cv::Size grid = tile_grid(mask.size());
  cv::Mat counts = cv::Mat::zeros(grid, CV_8U);
  for (int y = 0; y < mask.rows; ++y) {
    const auto* m = mask.ptr<std::uint8_t>(y);
    auto* count = counts.ptr<std::uint8_t>(y / kChangeTilePx);
    for (int x = 0; x < mask.cols; ++x) {
      if (m[x] != 0) ++count[x / kChangeTilePx];
    }
  }
  return counts;
}

void forget(CameraChange& c) {
  c.reference.release();
  c.known = false;
  c.wholly_changed_in_a_row = 0;
}

void measure_change(const cv::Mat& gray, const cv::Mat& seen_per_tile, CameraChange& c) {
  c.changed.create(seen_per_tile.size(), CV_8U);
  c.had_previous = c.reference.size() == gray.size() && c.reference.type() == gray.type();
  c.changed_fraction = 1;
  c.whole = !c.had_previous || !judge(gray, seen_per_tile, c);
  if (c.whole) {
    gray.copyTo(c.reference);
    c.changed.setTo(1);
    return;
  }
  // The reference follows the tiles that changed, and only them.
  for (int ty = 0; ty < c.changed.rows; ++ty) {
    const auto* changed = c.changed.ptr<std::uint8_t>(ty);
    for (int tx = 0; tx < c.changed.cols; ++tx) {
      if (changed[tx] == 0) continue;
      const cv::Rect tile(tx * kChangeTilePx, ty * kChangeTilePx,
                          std::min(kChangeTilePx, gray.cols - tx * kChangeTilePx),
                          std::min(kChangeTilePx, gray.rows - ty * kChangeTilePx));
      gray(tile).copyTo(c.reference(tile));
    }
  }
}

}  // namespace omnicap::pipeline::detail
