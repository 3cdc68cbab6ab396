// NeighbourFlow and ring_homography (flow.h).

#include "omnicap/pipeline/flow.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>

#include <fmt/format.h>
#include <Eigen/LU>
#include <opencv2/imgproc.hpp>

#include "omnicap/core/ring_camera.h"

namespace omnicap::pipeline {
namespace {

// The fewest rows OpenCV 4.6's DIS is given (flow_by_bands).
constexpr int kMinDisRows = 32;

// The most bands a strip is cut into (FlowSkip::bands).
constexpr int kMaxBands = 64;

// How many bands of rows compute_strip cuts a strip of `rows` into: FlowSkip::bands where it
// skips or reuses by band, else one.
int strip_band_count(const FlowSkip& skip, const FlowReuse& reuse, int rows) {
  const bool banded = skip.enabled || reuse.history != nullptr;
  return std::min(banded ? std::clamp(skip.bands, 1, rows) : 1, kMaxBands);
}

// The first row of band b of `count` over `rows` (band `count` is the end).
int band_row(int b, int count, int rows) {
  return b * rows / count;
}

Eigen::Matrix3d k_matrix(const Intrinsics& k) {
  Eigen::Matrix3d m;
  m << k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1;
  return m;
}

std::array<float, 9> to_floats(const Eigen::Matrix3d& m) {
  std::array<float, 9> out;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) out[r * 3 + c] = static_cast<float>(m(r, c));
  }
  return out;
}

void to_gray(const cv::Mat& in, cv::Mat& out) {
  if (in.channels() == 3) {
    cv::cvtColor(in, out, cv::COLOR_BGR2GRAY);
  } else {
    in.copyTo(out);
  }
}

// Bilinear sample of a CV_32F image, clamped to its pixel centres.
inline float sample_clamped(const cv::Mat& image, float x, float y) {
  x = std::clamp(x, 0.0F, static_cast<float>(image.cols - 1));
  y = std::clamp(y, 0.0F, static_cast<float>(image.rows - 1));
  const int ix = std::min(static_cast<int>(x), image.cols - 2);
  const int iy = std::min(static_cast<int>(y), image.rows - 2);
  const float fx = x - static_cast<float>(ix);
  const float fy = y - static_cast<float>(iy);
  const float* r0 = image.ptr<float>(iy) + ix;
  const float* r1 = image.ptr<float>(iy + 1) + ix;
  return (1 - fy) * (r0[0] + fx * (r0[1] - r0[0])) + fy * (r1[0] + fx * (r1[1] - r1[0]));
}

constexpr int kMaxEdgeWindowRadius = 3;

// The lowest mean absolute difference between `from` and `to` displaced by g over the windows
// of (2r + 1)^2 pixels that hold (x, y) (centred up to r pixels away): shiftable windows, so
// that beside an edge one lying on p's side of it can be chosen.
float shiftable_window_cost(const cv::Mat& from, const cv::Mat& to, int x, int y, cv::Vec2f g,
                            int r) {
  constexpr int kMaxSide = 4 * kMaxEdgeWindowRadius + 1;
  std::array<float, kMaxSide * kMaxSide> diff{};
  const int side = 4 * r + 1;
  for (int dy = 0; dy < side; ++dy) {
    const int py = std::clamp(y + dy - 2 * r, 0, from.rows - 1);
    const float* row = from.ptr<float>(py);
    for (int dx = 0; dx < side; ++dx) {
      const int px = std::clamp(x + dx - 2 * r, 0, from.cols - 1);
      diff[dy * side + dx] = std::abs(row[px] - sample_clamped(to, static_cast<float>(px) + g[0],
                                                               static_cast<float>(py) + g[1]));
    }
  }
  float best = std::numeric_limits<float>::max();
  for (int cy = r; cy <= 3 * r; ++cy) {
    for (int cx = r; cx <= 3 * r; ++cx) {
      float sum = 0;
      for (int wy = cy - r; wy <= cy + r; ++wy) {
        for (int wx = cx - r; wx <= cx + r; ++wx) sum += diff[wy * side + wx];
      }
      best = std::min(best, sum);
    }
  }
  return best / static_cast<float>((2 * r + 1) * (2 * r + 1));
}

}  // namespace

std::size_t repair_flow_edges(const cv::Mat& from, const cv::Mat& to, cv::Mat& flow,
                              const FlowEdgeRepair& settings, FlowEdgeBuffers& buffers) {
  CV_Assert(from.type() == CV_8UC1 && to.type() == CV_8UC1 && flow.type() == CV_32FC2);
  CV_Assert(from.size() == flow.size() && to.size() == flow.size());
  if (flow.rows < 2 || flow.cols < 2) return 0;
  const int reach = std::max(1, settings.reach_px);
  const int r = std::clamp(settings.window_radius_px, 0, kMaxEdgeWindowRadius);
  const float edge = settings.edge_px;
  from.convertTo(buffers.from, CV_32F);
  to.convertTo(buffers.to, CV_32F);
  flow.copyTo(buffers.flow);
  const cv::Mat& before = buffers.flow;
  const auto differs = [edge](cv::Vec2f a, cv::Vec2f b) {
    return std::abs(a[0] - b[0]) > edge || std::abs(a[1] - b[1]) > edge;
  };
  // The neighbours' flows that differ from p's and from each other: each is tried once.
  constexpr int kMaxCandidates = 64;
  std::array<cv::Vec2f, kMaxCandidates> tried;
  std::size_t changed = 0;
  for (int y = 0; y < flow.rows; ++y) {
    const auto* f_row = before.ptr<cv::Vec2f>(y);
    auto* out = flow.ptr<cv::Vec2f>(y);
    for (int x = 0; x < flow.cols; ++x) {
      const cv::Vec2f own = f_row[x];
      int count = 0;
      const float own_length2 = own.dot(own);
      auto consider = [&](const cv::Vec2f& g) {
        if (count == kMaxCandidates || !differs(g, own)) return;
        if (settings.longer_only && !(g.dot(g) > own_length2)) return;
        for (int i = 0; i < count; ++i) {
          if (!differs(g, tried[static_cast<std::size_t>(i)])) return;
        }
        tried[static_cast<std::size_t>(count++)] = g;
      };
      for (int k = 1; k <= reach; ++k) {
        if (x - k >= 0) consider(f_row[x - k]);
        if (x + k < flow.cols) consider(f_row[x + k]);
        if (y - k >= 0) consider(before.ptr<cv::Vec2f>(y - k)[x]);
        if (y + k < flow.rows) consider(before.ptr<cv::Vec2f>(y + k)[x]);
      }
      if (count == 0) continue;  // inside a surface: nothing to choose between
      const float own_cost = shiftable_window_cost(buffers.from, buffers.to, x, y, own, r);
      float best_cost = std::min(settings.better * own_cost, own_cost - settings.min_gain);
      for (int i = 0; i < count; ++i) {
        const cv::Vec2f g = tried[static_cast<std::size_t>(i)];
        const float c = shiftable_window_cost(buffers.from, buffers.to, x, y, g, r);
        if (c < best_cost) {
          best_cost = c;
          out[x] = g;
        }
      }
      if (differs(out[x], own)) ++changed;
    }
  }
  return changed;
}

std::string_view to_string(FlowPreset preset) {
  switch (preset) {
    case FlowPreset::preview:
      return "preview";
    case FlowPreset::balanced:
      return "balanced";
    case FlowPreset::best:
      return "best";
  }
  return "?";
}

Result<FlowPreset> parse_flow_preset(std::string_view name) {
  for (FlowPreset p : {FlowPreset::preview, FlowPreset::balanced, FlowPreset::best}) {
    if (to_string(p) == name) return p;
  }
  return fail("quality",
              fmt::format("unknown quality '{}'; expected one of preview, balanced, best", name));
}

Eigen::Matrix3d ring_homography(const Intrinsics& ideal, double alpha_from_rad,
                                double alpha_to_rad) {
  const Eigen::Matrix3d k = k_matrix(ideal);
  const Eigen::Matrix3d r_from = ideal_cam_from_world(alpha_from_rad, 1).rotation;
  const Eigen::Matrix3d r_to = ideal_cam_from_world(alpha_to_rad, 1).rotation;
  return k * r_from * r_to.transpose() * k.inverse();
}

namespace {

cv::Ptr<cv::DISOpticalFlow> make_dis(FlowPreset preset) {
  auto dis = cv::DISOpticalFlow::create(preset == FlowPreset::preview
                                            ? cv::DISOpticalFlow::PRESET_ULTRAFAST
                                            : cv::DISOpticalFlow::PRESET_MEDIUM);
  // Patches 6 px apart instead of ultrafast's 4 (they still overlap by 2 of their 8): DIS takes
  // a third less time on preview's strips, and preview's error stays within DIS's own noise at
  // scales 0.125 to 0.5, where it is the preset to use (bench_omnistereo --presets preview
  // --scales 0.125,0.25,0.5).
  if (preset == FlowPreset::preview) dis->setPatchStride(kPreviewPatchStride);
  return dis;
}

}  // namespace

NeighbourFlow::NeighbourFlow(FlowPreset preset) : preset_(preset), dis_(make_dis(preset)) {
  if (preset == FlowPreset::best) refine_ = cv::VariationalRefinement::create();
}

cv::DISOpticalFlow& NeighbourFlow::warm_dis(cv::Size size) {
  for (auto& [s, dis] : warm_dis_) {
    if (s == size) return *dis;
  }
  cv::Ptr<cv::DISOpticalFlow> dis = make_dis(preset_);
  warm_dis_.emplace_back(size, dis);
  return *dis;
}

Result<void> NeighbourFlow::compute(const cv::Mat& from, const cv::Mat& to,
                                    const Eigen::Matrix3d& to_from, cv::Mat& out) {
  if (from.size() != to.size() || from.depth() != CV_8U || to.depth() != CV_8U) {
    return fail("flow", fmt::format("needs two 8-bit images of one size, got {}x{} and {}x{}",
                                    from.cols, from.rows, to.cols, to.rows));
  }
  to_gray(from, from_gray_);
  to_gray(to, to_gray_);
  auto alignment = make_strip_alignment(from.size(), to_from, 0, from.cols, 0, 0);
  if (!alignment) return tl::unexpected(alignment.error());
  auto stats = compute_strip(from_gray_, to_gray_, *alignment, FlowSkip{}, out);
  if (!stats) return tl::unexpected(stats.error());
  return {};
}

// band_flow_ over rows [c0, c1) of the window: the initial matches as a flow in the pre-aligned
// window, H q - p.
void NeighbourFlow::from_initial(const cv::Mat& initial, const StripAlignment& alignment, int c0,
                                 int c1) {
  const int fx0 = alignment.window_x0;
  const int cols = alignment.window_x1 - fx0;
  const std::array<float, 9>& h = alignment.to_from;
  band_flow_.create(c1 - c0, cols, CV_32FC2);
  for (int y = c0; y < c1; ++y) {
    const auto* q = initial.ptr<cv::Vec2f>(y) + fx0;
    auto* f = band_flow_.ptr<cv::Vec2f>(y - c0);
    for (int x = 0; x < cols; ++x) {
      const cv::Vec2f m = apply_homography(h, q[x][0], q[x][1]);
      f[x] = cv::Vec2f(m[0] - static_cast<float>(fx0 + x), m[1] - static_cast<float>(y));
    }
  }
}

namespace {

// Whether a tile of `changed` (FlowReuse's maps) that is not zero meets `box` (pixels of the
// image the map is of); no map: every tile changed.
bool meets_changed_tile(const cv::Mat* changed, int tile_px, const cv::Rect& box) {
  if (changed == nullptr || changed->empty()) return true;
  const int tile = std::max(1, tile_px);
  const int tx0 = std::clamp(box.x / tile, 0, changed->cols);
  const int tx1 = std::clamp((box.x + box.width + tile - 1) / tile, 0, changed->cols);
  const int ty0 = std::clamp(box.y / tile, 0, changed->rows);
  const int ty1 = std::clamp((box.y + box.height + tile - 1) / tile, 0, changed->rows);
  for (int ty = ty0; ty < ty1; ++ty) {
    const auto* row = changed->ptr<std::uint8_t>(ty);
    if (std::any_of(row + tx0, row + tx1, [](std::uint8_t v) { return v != 0; })) return true;
  }
  return false;
}

// The box of `to` (pixels, inside the image, with a pixel more for the bilinear samples) that
// the pre-alignment reads for rows [c0, c1) of the window: the bounds of the four corners'
// images (a ring homography maps the window's rectangle to a quadrilateral).
cv::Rect aligned_source_box(const StripAlignment& a, int c0, int c1) {
  float x_min = std::numeric_limits<float>::max();
  float y_min = x_min;
  float x_max = std::numeric_limits<float>::lowest();
  float y_max = x_max;
  for (const int x : {a.window_x0, a.window_x1 - 1}) {
    for (const int y : {c0, c1 - 1}) {
      const cv::Vec2f q =
          apply_homography(a.to_from_inverse, static_cast<float>(x), static_cast<float>(y));
      x_min = std::min(x_min, q[0]);
      x_max = std::max(x_max, q[0]);
      y_min = std::min(y_min, q[1]);
      y_max = std::max(y_max, q[1]);
    }
  }
  const cv::Rect bounds(
      cv::Point(static_cast<int>(std::floor(x_min)) - 1, static_cast<int>(std::floor(y_min)) - 1),
      cv::Point(static_cast<int>(std::ceil(x_max)) + 2, static_cast<int>(std::ceil(y_max)) + 2));
  return bounds & cv::Rect(cv::Point(0, 0), a.image);
}

}  // namespace

// flow_ over the window from_strip against warped_, band by band: with reuse.history, a band
// whose inputs did not change since its result was computed is kept (computed[b] false: its
// rows of flow_ are not written, the caller keeps its rows of the result); with skip.enabled, a
// band whose every tile of the strip proper (`width` columns from `inner`) agrees takes the
// homography (zero flow); runs of bands that need flow are computed together, by DIS or, with
// `initial`, from its matches.
Result<void> NeighbourFlow::flow_by_bands(const cv::Mat& from_strip, int inner, int width,
                                          const FlowSkip& skip, const StripAlignment& alignment,
                                          InitialCorrespondence* initial, const FlowReuse& reuse,
                                          std::span<bool> computed, FlowStripStats& stats) {
  const int rows = from_strip.rows;
  // needs[b]: whether band b has a tile where the pre-aligned images disagree.
  std::array<bool, kMaxBands> needs{};
  const bool banded = skip.enabled || reuse.history != nullptr;
  const int band_count = strip_band_count(skip, reuse, rows);
  auto band_begin = [&](int b) { return band_row(b, band_count, rows); };
  const int context_rows = banded ? std::max(8, rows / band_count / 2) : 0;

  // Temporal reuse: which bands keep their earlier result.
  std::array<bool, kMaxBands> keep{};
  StripHistory* history = reuse.history;
  if (history != nullptr) {
    if (history->image != alignment.image || history->window_x0 != alignment.window_x0 ||
        history->window_x1 != alignment.window_x1 ||
        history->bands.size() != static_cast<std::size_t>(band_count)) {
      history->bands.assign(static_cast<std::size_t>(band_count), StripHistory::Band{});
      history->image = alignment.image;
      history->window_x0 = alignment.window_x0;
      history->window_x1 = alignment.window_x1;
      history->flow.release();
    }
    for (int b = 0; b < band_count && !reuse.reset; ++b) {
      const StripHistory::Band& band = history->bands[static_cast<std::size_t>(b)];
      keep[b] = band.valid &&
                !meets_changed_tile(reuse.from_changed, reuse.change_tile_px, band.from_box) &&
                !meets_changed_tile(reuse.to_changed, reuse.change_tile_px, band.to_box);
    }
  }
  // DIS computes a band worse alone than in the whole strip (its pyramid follows the image's
  // size): without an initial correspondence a strip is kept whole or computed whole.
  if (initial == nullptr &&
      std::find(keep.begin(), keep.begin() + band_count, false) != keep.begin() + band_count) {
    keep.fill(false);
  }
  for (int b = 0; b < band_count; ++b) computed[static_cast<std::size_t>(b)] = !keep[b];

  if (skip.enabled) {
    // Agreement over the strip itself: the context may reach where `to` sees nothing.
    cv::absdiff(from_strip.colRange(inner, inner + width), warped_.colRange(inner, inner + width),
                diff_);
    const int tile = std::max(1, skip.tile_px);
    const cv::Size grid((width + tile - 1) / tile, (rows + tile - 1) / tile);
    cv::resize(diff_, tiles_, grid, 0, 0, cv::INTER_AREA);  // each tile's mean difference
    for (int b = 0; b < band_count; ++b) {
      if (keep[b]) continue;
      const int t0 = band_begin(b) * grid.height / rows;
      const int t1 = std::max(t0 + 1, (band_begin(b + 1) * grid.height + rows - 1) / rows);
      for (int ty = t0; ty < std::min(t1, grid.height) && !needs[b]; ++ty) {
        const auto* t = tiles_.ptr<std::uint8_t>(ty);
        for (int tx = 0; tx < grid.width; ++tx) {
          if (t[tx] > skip.max_mean_abs_diff) {
            needs[b] = true;
            break;
          }
        }
      }
    }
  } else {
    for (int b = 0; b < band_count; ++b) needs[b] = !keep[b];
  }

  // The runs of bands that need flow: rows [r0, r1), computed over [c0, c1). Context rows above
  // and below a run keep the flow at its edge as good as inside it.
  struct Run {
    int r0, r1, c0, c1;
  };
  std::array<Run, kMaxBands> runs{};
  int run_count = 0;
  for (int b = 0; b < band_count;) {
    if (!needs[b]) {
      ++b;
      continue;
    }
    int e = b;
    while (e < band_count && needs[e]) ++e;
    Run& run = runs[static_cast<std::size_t>(run_count++)];
    run.r0 = band_begin(b);
    run.r1 = band_begin(e);
    run.c0 = std::max(0, run.r0 - context_rows);
    run.c1 = std::min(rows, run.r1 + context_rows);
    // OpenCV 4.6's DIS crashes (ultrafast, fast) or throws (medium) on images under 32 rows
    // that are more than about 2.7 times as wide (measured for widths 16-2100): grow the run.
    while (initial == nullptr && run.c1 - run.c0 < kMinDisRows && (run.c0 > 0 || run.c1 < rows)) {
      run.c0 = std::max(0, run.c0 - 1);
      run.c1 = std::min(rows, run.c1 + 1);
    }
    b = e;
  }

  flow_.create(rows, from_strip.cols, CV_32FC2);
  // The bands computed without flow take the homography.
  for (int b = 0; b < band_count; ++b) {
    if (!keep[b] && !needs[b])
      flow_.rowRange(band_begin(b), band_begin(b + 1)).setTo(cv::Scalar::all(0));
  }
  for (int i = 0; i < run_count; ++i) {
    const Run& run = runs[static_cast<std::size_t>(i)];
    // DIS wants continuous images; the strip of a wider image is not.
    from_strip.rowRange(run.c0, run.c1).copyTo(band_from_);
    warped_.rowRange(run.c0, run.c1).copyTo(band_to_);
    if (initial != nullptr) {
      // Asked run by run: the stereo then matches only the rows that need it.
      auto matches = initial->for_rows(cv::Range(run.c0, run.c1));
      if (!matches) return tl::unexpected(matches.error());
      if (*matches == nullptr || (*matches)->size() != alignment.image ||
          (*matches)->type() != CV_32FC2) {
        return fail("flow", "the initial correspondence must be CV_32FC2 of the image's size");
      }
      from_initial(**matches, alignment, run.c0, run.c1);
      // Before the refinement, whose smoothness would carry a fattened edge along.
      repair_flow_edges(band_from_, band_to_, band_flow_, FlowEdgeRepair{}, edge_buffers_);
    } else if (history != nullptr && reuse.warm_start && !reuse.reset && run.c0 == 0 &&
               run.c1 == rows && history->flow.size() == band_from_.size()) {
      // Temporal reuse's warm start: the whole strip again, from its last flow (DIS takes a
      // flow of the image's size as its initial guess).
      history->flow.copyTo(band_flow_);
      warm_dis(band_from_.size()).calc(band_from_, band_to_, band_flow_);
    } else {
      // DIS takes a flow of the right size as its initial guess: one left from an earlier pair
      // would make the result depend on what this solver computed before. A zeroed one would
      // do, but OpenCV 4.6's DIS then crashes on a later call of another size (reproduced
      // outside omnicap with the bands of a 192-pixel strip), so it gets none.
      band_flow_.release();
      dis_->calc(band_from_, band_to_, band_flow_);
    }
    if (refine_) refine_->calc(band_from_, band_to_, band_flow_);
    band_flow_.rowRange(run.r0 - run.c0, run.r1 - run.c0).copyTo(flow_.rowRange(run.r0, run.r1));
    stats.flowed_px += static_cast<std::size_t>(run.r1 - run.r0) * width;
  }

  if (history != nullptr && initial == nullptr && !keep[0]) {
    flow_.copyTo(history->flow);  // DIS's strips are computed whole: the warm start's next flow
  }
  if (history != nullptr) {
    // What the computed bands were computed from, for the next set.
    for (int b = 0; b < band_count; ++b) {
      if (keep[b]) {
        stats.reused_px += static_cast<std::size_t>(band_begin(b + 1) - band_begin(b)) * width;
        continue;
      }
      StripHistory::Band& band = history->bands[static_cast<std::size_t>(b)];
      band.c0 = std::max(0, band_begin(b) - context_rows);
      band.c1 = std::min(rows, band_begin(b + 1) + context_rows);
      band.from_box = cv::Rect(alignment.window_x0, band.c0,
                               alignment.window_x1 - alignment.window_x0, band.c1 - band.c0);
      band.to_box = aligned_source_box(alignment, band.c0, band.c1);
      band.valid = true;
    }
  }
  stats.skipped_px = stats.strip_px - stats.flowed_px - stats.reused_px;
  return {};
}

Result<StripAlignment> make_strip_alignment(cv::Size image, const Eigen::Matrix3d& to_from, int x0,
                                            int x1, int context_left, int context_right) {
  if (x0 < 0 || x1 > image.width || x0 >= x1) {
    return fail("flow", fmt::format("strip [{}, {}) is not inside the image's {} columns", x0, x1,
                                    image.width));
  }
  StripAlignment a;
  a.image = image;
  a.x0 = x0;
  a.x1 = x1;
  a.window_x0 = std::max(0, x0 - std::max(0, context_left));
  a.window_x1 = std::min(image.width, x1 + std::max(0, context_right));
  const Eigen::Matrix3d inverse = to_from.inverse();
  a.to_from = to_floats(to_from);
  a.to_from_inverse = to_floats(inverse);
  // dst(p) = to(H^-1 (p + window_x0)), in double: the tables are made once.
  const int width = a.window_x1 - a.window_x0;
  cv::Mat map(image.height, width, CV_32FC2);
  for (int y = 0; y < image.height; ++y) {
    auto* m = map.ptr<cv::Vec2f>(y);
    for (int x = 0; x < width; ++x) {
      const Eigen::Vector3d q = inverse * Eigen::Vector3d(a.window_x0 + x, y, 1);
      m[x] = cv::Vec2f(static_cast<float>(q.x() / q.z()), static_cast<float>(q.y() / q.z()));
    }
  }
  cv::convertMaps(map, cv::noArray(), a.map_xy, a.map_frac, CV_16SC2);
  return a;
}

Result<FlowStripStats> NeighbourFlow::compute_strip(
    const cv::Mat& from_gray, const cv::Mat& to_gray, const StripAlignment& alignment,
    const FlowSkip& skip, cv::Mat& out, InitialCorrespondence* initial, const FlowReuse& reuse) {
  if (from_gray.size() != alignment.image || to_gray.size() != alignment.image ||
      from_gray.type() != CV_8UC1 || to_gray.type() != CV_8UC1) {
    return fail("flow", fmt::format("needs two 8-bit grey images of {}x{}, got {}x{} and {}x{}",
                                    alignment.image.width, alignment.image.height, from_gray.cols,
                                    from_gray.rows, to_gray.cols, to_gray.rows));
  }
  if (from_gray.rows < kMinDisRows &&
      alignment.window_x1 - alignment.window_x0 > 2 * from_gray.rows && initial == nullptr) {
    return fail("flow", fmt::format("a strip of {} rows and {} columns is too small for the flow: "
                                    "OpenCV 4.6's DIS fails on fewer than {} rows when they are "
                                    "more than twice as wide (use a larger --scale)",
                                    from_gray.rows, alignment.window_x1 - alignment.window_x0,
                                    kMinDisRows));
  }
  const int x0 = alignment.x0;
  const int x1 = alignment.x1;
  const int fx0 = alignment.window_x0;
  const int inner = x0 - fx0;
  const int rows = from_gray.rows;
  const cv::Mat from_strip = from_gray.colRange(fx0, alignment.window_x1);
  // `to` seen from `from` as if everything were at infinity, in the window's own columns.
  cv::remap(to_gray, warped_, alignment.map_xy, alignment.map_frac, cv::INTER_LINEAR,
            cv::BORDER_REPLICATE);

  FlowStripStats stats;
  stats.strip_px = static_cast<std::size_t>(x1 - x0) * rows;
  // An `out` of another size or type holds nothing to keep.
  FlowReuse checked = reuse;
  if (reuse.history != nullptr &&
      (out.rows != rows || out.cols != x1 - x0 || out.type() != CV_32FC2)) {
    checked.reset = true;
  }
  std::array<bool, kMaxBands> computed{};
  if (auto ok = flow_by_bands(from_strip, inner, x1 - x0, skip, alignment, initial, checked,
                              computed, stats);
      !ok) {
    return tl::unexpected(ok.error());
  }

  // p + flow(p) is in `from`'s frame; H^-1 takes it to `to`'s pixels. Rows of kept bands stay.
  const std::array<float, 9>& h = alignment.to_from_inverse;
  out.create(rows, x1 - x0, CV_32FC2);
  const int band_count = strip_band_count(skip, reuse, rows);
  for (int b = 0; b < band_count; ++b) {
    if (!computed[static_cast<std::size_t>(b)]) continue;
    for (int y = band_row(b, band_count, rows); y < band_row(b + 1, band_count, rows); ++y) {
      const auto* f = flow_.ptr<cv::Vec2f>(y) + inner;
      auto* o = out.ptr<cv::Vec2f>(y);
      for (int x = 0; x < x1 - x0; ++x) {
        o[x] = apply_homography(h, static_cast<float>(x0 + x) + f[x][0],
                                static_cast<float>(y) + f[x][1]);
      }
    }
  }
  return stats;
}

}  // namespace omnicap::pipeline
