// OmnistereoRenderer (omnistereo_renderer.h): Schroers et al. Sec. 4.2, Eq. 6-12, sliced
// directly (slice mapping) or through full intermediate views (reference), and the baselines.

#include "omnicap/pipeline/omnistereo_renderer.h"

#include <algorithm>
#include <array>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <string>
#include <tuple>
#include <type_traits>
#include <utility>

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>

#include "omnicap/core/coverage.h"
#include "omnicap/pipeline/depth_correspondence.h"
#include "omnicap/pipeline/lanes.h"
#include "omnicap/pipeline/rectify.h"
#include "omnicap/pipeline/ring_trajectory.h"
#include "task_pool.h"

namespace omnicap::pipeline {
namespace {

// The per-vertex arithmetic's float / F4 helpers.
using namespace lanes;

using Clock = std::chrono::steady_clock;

double ms_since(Clock::time_point start) {
  return std::chrono::duration<double, std::milli>(Clock::now() - start).count();
}

// Tuning of the interpolation, in pixels of the working-scale ideal camera.
struct Tuning {
  double consistency_px = 3.0;      // forward-backward check: p -> q -> p' within this of p
  double tear_px = 2.0;             // a triangle whose corners' parallax differs more is torn
  double depth_tolerance_px = 1.5;  // z-test: parallax this much larger hides what is behind
  double max_triangle_px = 12.0;    // a triangle wider or taller than this in the slice is torn
  double min_weight = 1e-3;         // contributions lighter than this are left out
  // An unsupported pixel looks this far (viewing angle) for supported ones beside it: about the
  // widest disocclusion of sim16's near objects (measured at scales 0.25 and 0.5; wider takes
  // in content the flow lost rather than disoccluded background, narrower leaves halos).
  double fill_reach_deg = 2.25;
  double fill_agree_level = 12;  // two cameras' samples that differ less (mean 8-bit level) agree
};

constexpr double kHalfPiLimit = kPi / 2 - 1e-3;

// Columns on each side of a strip that the flow sees but does not report: without them the
// fast presets lose accuracy near the strip's edges (measured on sim16 at scale 0.25, preview:
// 34.9 dB without, 35.9 dB with 16, the same as flow on whole images).
constexpr int kFlowContextPx = 16;

// floor and ceil of a float v >= 0 that fits an int, without a libm call (the baseline x86-64
// build has no SSE4.1 rounding instruction, and these run once per pixel of every strip): the
// conversion's truncation is the floor there. Callers rule out negative values first.
inline int floor_nonnegative(float v) {
  return static_cast<int>(v);
}
inline int ceil_nonnegative(float v) {
  const auto i = static_cast<int>(v);
  return i + static_cast<int>(v > static_cast<float>(i));
}

bool uses_correspondences(RenderMethod m) {
  return m != RenderMethod::nearest_camera;
}

// One direction of a neighbour pair: correspondences from camera `from` to camera `to` over the
// strip [x0, x1) of `from`.
struct Direction {
  int pair = 0;
  bool forward = true;  // from = the pair's first camera i (t = 0), to = j
  int from = 0;
  int to = 0;
  int x0 = 0;
  int x1 = 0;
  Eigen::Matrix3d to_from;   // ring_homography(ideal, alpha_from, alpha_to)
  StripAlignment alignment;  // of the strip, for the flow
  cv::Mat corr;              // CV_32FC2, rows x (x1 - x0): match in `to`, absolute pixels
  cv::Mat phi_to;            // CV_32FC4: (omega, s, sin omega, cos omega) of the match
  cv::Mat valid;             // CV_8U: 1 where the match may be used
  FlowStripStats stats;
};

struct Pair {
  int i = 0;
  int j = 0;
  double alpha_i = 0;
  double dalpha = 0;  // alpha_j - alpha_i, wrapped into (0, 2 pi)
  int forward = 0;    // index into directions
  int backward = 0;
};

struct CameraState {
  double alpha = 0;
  RectifyMap map;
  cv::Mat rectified;    // the input's type
  cv::Mat gray;         // CV_8U, for the flow
  cv::Mat mask;         // CV_8U: 255 where the camera sees
  RingOffset off_ring;  // where its centre is off the ideal ring (a measured pose)
};

// Camera i's centre (its measured pose) against its ideal place r e(alpha) (geometry.md), in
// units of r. Below a nanometre it is taken as on the ring, which keeps a nominal rig whose file
// spells out its poses on the ideal rig's code path.
RingOffset ring_offset(const config::Rig& rig, std::size_t i) {
  const double alpha = deg_to_rad(rig.cameras[i].alpha_deg);
  const Eigen::Vector3d off =
      (rig.cam_from_world(i).centre() - ideal_cam_from_world(alpha, rig.radius_m).centre()) /
      rig.radius_m;
  const Eigen::Vector3d along(std::cos(alpha), 0, -std::sin(alpha));
  const Eigen::Vector3d across(std::cos(alpha + kPi / 2), 0, -std::sin(alpha + kPi / 2));
  if (off.norm() * rig.radius_m < 1e-9) return {};
  return {off.dot(along), off.dot(across), off.y()};
}

// Per slice and pair: the integer slice columns [begin, end) (unwrapped: wrap mod N to write)
// whose ring angle falls in [alpha_i, alpha_j), and the fractional column of t = 0.
struct PairColumns {
  int begin = 0;
  int end = 0;
  double c_at_t0 = 0;
  double columns_per_t = 0;
};

// A vertex of the warped pixel grid: where it lands, its time t, parallax d and weight.
struct Vertex {
  float x = 0;  // slice column (local to the strip being filled) or view column
  float y = 0;
  float t = 0;
  float d = 0;  // omega_a - omega_b, larger = nearer
  float w = 0;
  bool ok = false;
};

// A row of vertices, field by field, so that four neighbouring quads load as vectors
// (raster_row). ok is a lane mask: -1 (all bits set) or 0.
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

// Accumulator of one output pixel: weighted colour, weight, and the parallax of what it holds.
template <int CN>
struct Cell {
  std::array<float, CN> sum{};
  float weight = 0;
  float depth = -1;
};

// The supported pixels nearest to pixel x on its left and on its right in a slice row of
// `width` pixels (which wraps around at 360 degrees), looking at most `reach` pixels away: the
// nearer (larger parallax) and the farther one, with their colours; both the same where only
// one side has one (count 1).
template <int CN>
struct Neighbour {
  float depth = 0;
  std::array<float, CN> colour{};
};
template <int CN>
struct Beside {
  int count = 0;
  Neighbour<CN> nearer, farther;
};
template <typename T, int CN>
Beside<CN> supported_beside(const std::uint8_t* support, const float* depth, const T* image,
                            int width, int x, int reach) {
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
  auto neighbour = [&](int c) {
    Neighbour<CN> n;
    n.depth = depth[c];
    for (int k = 0; k < CN; ++k) n.colour[k] = static_cast<float>(image[c * CN + k]);
    return n;
  };
  Beside<CN> b;
  if (found[0] < 0 || found[1] < 0) {
    if (found[0] < 0 && found[1] < 0) return b;
    b.count = 1;
    b.nearer = b.farther = neighbour(found[0] < 0 ? found[1] : found[0]);
    return b;
  }
  b.count = 2;
  b.nearer = neighbour(found[0]);
  b.farther = neighbour(found[1]);
  if (b.nearer.depth < b.farther.depth) std::swap(b.nearer, b.farther);
  return b;
}

struct RasterLimits {
  int width = 0;  // cells per row
  int height = 0;
  float tear = 0;        // parallax spread that tears a triangle
  float max_extent = 0;  // largest width or height of a triangle kept
  float depth_tolerance = 0;
  float min_weight = 0;
};

// Where a point of parallax d (pair.dalpha: at infinity), seen at a slice column's angle omega_u
// and time t, falls in the pair's cameras i (side 0) and j (side 1): the same camera column for
// every row of the slice column, and rows scaled by 1 / cos(omega) about cy, so it is found once
// per column.
struct InfinityColumn {
  std::array<bool, 2> in_view{};  // the column lies inside that camera's image
  std::array<double, 2> x{};
  std::array<double, 2> inv_cos{};
  double t = 0;
};

// The phi-space position (omega_a at t = 0, omega_b at t = 1) of a direction's strip vertex.
template <typename V>
struct PhiEndsOf {
  V omega_a, s_a, omega_b, s_b;
};

// Where place() puts a vertex: its slice or view position, time t and weight.
template <typename V>
struct PlacedOf {
  V x, y, t, w;
};

// How many times smaller `balanced` and `best` match their stereo (SgbmOptions::downscale),
// measured on sim16 (bench/README.md, "Ninth session"):
//  - best: at most about 512 px. At 1024 px (scale 1) SGBM lost near objects it found at 512
//    (best 40.1 dB on near objects against 44.7); at 512 px and below the full size was better.
//  - balanced: half size, or best's where that is smaller, never below 128 px. About as fast
//    as DIS medium was at scales 0.25-1 and 11-17 dB better on near objects. A quarter of the size
//    at scale 1 was no faster (the flow stage is then mostly the full-size work after the stereo)
//    and 3.6 dB worse; at scale 0.125, 64 px instead of 128 saved 9 ms of 50 and lost 2.5 dB.
int stereo_downscale(FlowPreset quality, int width) {
  int factor = std::max(1, (width + 256) / 512);
  if (quality == FlowPreset::balanced) factor = std::max(factor, 2);
  while (factor > 1 && width / factor < 128) --factor;
  return std::min(factor, 8);
}

// A slice's coverage regions (report_coverage). One set per slice, not per worker: the sizes
// follow the slice's content, and a worker takes the slices in any order.
struct CoverageBuffers {
  cv::Mat unsupported, labels, stats, centroids;
};

struct Worker {
  Worker(FlowPreset preset, SgbmOptions stereo) : flow(preset), sgbm(stereo) {}
  NeighbourFlow flow;
  SgbmCorrespondence sgbm;
  cv::Mat scratch;
  cv::Mat full_corr;
  std::vector<float> cells;  // Cell<CN> storage, reinterpreted by the typed loops
  VertexRow rows[2];
  std::vector<float> colours[2];  // the source colour of each vertex of rows[k], CN floats each
};

}  // namespace

std::string_view to_string(RenderMethod method) {
  switch (method) {
    case RenderMethod::slice_mapping:
      return "slice-mapping";
    case RenderMethod::reference:
      return "reference";
    case RenderMethod::homography_only:
      return "homography-only";
    case RenderMethod::nearest_camera:
      return "nearest-camera";
    case RenderMethod::depth_sgbm:
      return "depth-sgbm";
  }
  return "?";
}

Result<RenderMethod> parse_render_method(std::string_view name) {
  for (RenderMethod m :
       {RenderMethod::slice_mapping, RenderMethod::reference, RenderMethod::homography_only,
        RenderMethod::nearest_camera, RenderMethod::depth_sgbm}) {
    if (to_string(m) == name) return m;
  }
  return fail("method", fmt::format("unknown method '{}'; expected one of slice-mapping, "
                                    "reference, homography-only, nearest-camera, depth-sgbm",
                                    name));
}

std::string_view to_string(Trajectories trajectories) {
  switch (trajectories) {
    case Trajectories::by_preset:
      return "by-preset";
    case Trajectories::at_depth:
      return "at-depth";
    case Trajectories::at_infinity:
      return "at-infinity";
  }
  return "?";
}

Result<Trajectories> parse_trajectories(std::string_view name) {
  for (Trajectories t :
       {Trajectories::by_preset, Trajectories::at_depth, Trajectories::at_infinity}) {
    if (to_string(t) == name) return t;
  }
  return fail(
      "trajectories",
      fmt::format("unknown trajectories '{}'; expected by-preset, at-depth or at-infinity", name));
}

Trajectories resolve(Trajectories trajectories, FlowPreset quality) {
  if (trajectories != Trajectories::by_preset) return trajectories;
  return quality == FlowPreset::preview ? Trajectories::at_infinity : Trajectories::at_depth;
}

struct OmnistereoRenderer::Impl {
  config::Rig rig;
  RenderSettings settings;
  Tuning tuning;
  Intrinsics ideal;
  SliceSize size;
  double eye = 0;
  std::vector<SliceInfo> slices;
  std::vector<CameraState> cameras;
  std::vector<Pair> pairs;
  std::vector<Direction> directions;
  std::vector<std::vector<PairColumns>> columns;  // [slice][pair]
  // [slice][column]: the pair that supplies the column, and where infinity falls in its cameras
  struct SliceColumn {
    int pair = 0;
    InfinityColumn at_infinity;
    SliceRayGeometry ray;  // for the fill, with the trajectories at depth
  };
  std::vector<std::vector<SliceColumn>> slice_columns;
  std::vector<cv::Mat> slice_depth;  // [slice], CV_32F: the parallax of each supported pixel
  // [slice][direction]: the part of the direction's strip that crosses that slice
  std::vector<std::vector<std::pair<int, int>>> slice_strips;
  std::vector<float> omega_of_column;  // omega(x) of the ideal camera's columns
  // tan(tan_omega0 + k tan_step), over the ideal camera's view: parallax_column runs for every
  // unsupported pixel (fill_row), where libm's tan showed (interpolated: under 1e-3 px).
  std::vector<double> tan_table;
  double tan_omega0 = 0;
  double tan_step = 1;
  std::vector<float> cos_of_column;
  std::vector<float> sin_of_column;
  std::vector<float> column_angles;  // (omega, cos, sin, 0) of each column, for finish_direction
  std::vector<Worker> workers;
  std::vector<CoverageBuffers> coverage_buffers;  // one per slice
  detail::TaskPool pool;
  int max_pair_columns = 0;

  Impl(const config::Rig& r, const RenderSettings& s, unsigned threads)
      : rig(r), settings(s), pool(threads) {}

  // ---- set-up ---------------------------------------------------------------------------

  Result<void> set_up();
  Result<void> set_up_strips();
  [[nodiscard]] std::pair<int, int> strip_columns(const Direction& d, double lo, double hi) const;

  // ---- per set ---------------------------------------------------------------------------

  Result<void> render(std::span<const cv::Mat> frames, RenderResult& out,
                      const RenderProgress& progress);
  Result<void> correspond(Direction& d, Worker& w);
  void finish_direction(Direction& d, const Direction* reverse);
  template <typename T, int CN>
  void render_typed(RenderResult& out, const RenderProgress& progress);
  template <typename T, int CN>
  void slice_pair(std::size_t slice, const Pair& pair, Worker& w, cv::Mat& image, cv::Mat& support);
  template <typename T, int CN>
  void reference_column(std::size_t slice, std::size_t pair, int column, Worker& w, cv::Mat& image,
                        cv::Mat& support);
  [[nodiscard]] RasterLimits raster_limits(int width, int height) const;
  template <typename T, int CN, typename Place>
  void rasterize(const Direction& d, int x0, int x1, float dmin, const RasterLimits& lim,
                 Cell<CN>* cells, Worker& w, Place&& place);
  template <typename T, int CN>
  void nearest_pair(std::size_t slice, const Pair& pair, cv::Mat& image, cv::Mat& support);
  [[nodiscard]] bool trajectories_at_depth() const {
    return resolve(settings.trajectories, settings.quality) == Trajectories::at_depth;
  }
  [[nodiscard]] InfinityColumn infinity_column(const Pair& pair, double omega_u, double t) const {
    return parallax_column(pair, omega_u, t, pair.dalpha, nullptr);
  }
  // `ray`: the slice column's geometry where the trajectories are at depth, else null.
  [[nodiscard]] InfinityColumn parallax_column(const Pair& pair, double omega_u, double t,
                                               double parallax, const SliceRayGeometry* ray) const;
  template <typename T, int CN>
  int sample_sides(const Pair& pair, const InfinityColumn& column, double row,
                   std::array<std::array<float, CN>, 2>& sample, std::array<bool, 2>& seen) const;
  template <typename T, int CN>
  int sample_infinity(const Pair& pair, const InfinityColumn& column, double row, bool nearest,
                      std::array<float, CN>& colour) const;
  template <typename T, int CN>
  bool fill_unsupported(const Pair& pair, double omega_u, double t, const SliceRayGeometry* ray,
                        int row, const Beside<CN>& beside, std::array<float, CN>& colour) const;
  template <typename T, int CN>
  void fill_row(std::size_t slice, int row, cv::Mat& image, const cv::Mat& support) const;
  void report_coverage(const cv::Mat& support, CoverageBuffers& buffers, SliceCoverage& coverage);

  [[nodiscard]] double pixel_angle() const { return 1.0 / ideal.fx; }
  [[nodiscard]] float depth_tolerance_rad() const {
    return static_cast<float>(tuning.depth_tolerance_px * pixel_angle());
  }
  // Tuning::fill_reach_deg in slice columns (size.width of them span 2 pi).
  [[nodiscard]] int fill_reach_columns() const {
    return std::max(
        1, static_cast<int>(std::lround(deg_to_rad(tuning.fill_reach_deg) * size.width / kTwoPi)));
  }
};

// ---- set-up -------------------------------------------------------------------------------

Result<void> OmnistereoRenderer::Impl::set_up() {
  if (!(settings.scale > 0 && settings.scale <= 1)) {
    return fail("scale", fmt::format("must be in (0, 1], got {}", settings.scale));
  }
  if (rig.cameras.size() < 2) {
    return fail("rig", fmt::format("rig '{}' has {} camera(s); the renderer needs at least 2",
                                   rig.name, rig.cameras.size()));
  }
  ideal = scaled_intrinsics(rig.ideal, settings.scale);
  size = omnicap::slice_size(ideal);
  const double half_fov = 0.5 * horizontal_fov(ideal);
  auto eye_result = eye_angle(settings.ipd_m, rig.radius_m);
  if (!eye_result) return fail("ipd_mm", eye_result.error().message());
  eye = *eye_result;
  if (eye >= half_fov) {
    return fail("ipd_mm", fmt::format("an ipd of {} mm needs eye angle {:.2f} deg, outside the "
                                      "ideal camera's half field of view {:.2f} deg",
                                      settings.ipd_m * 1e3, rad_to_deg(eye), rad_to_deg(half_fov)));
  }
  slices.push_back({"left", eye, column_of_angle(ideal, eye)});
  slices.push_back({"right", -eye, column_of_angle(ideal, -eye)});
  const int k = settings.head_motion_slices;
  if (k == 1 || k < 0) {
    return fail("slices", fmt::format("needs 0 or at least 2 head-motion slices, got {}", k));
  }
  if (k >= 2) {
    const double w = settings.max_omega_rad;
    if (!(w > 0 && w < half_fov)) {
      return fail("max_omega_deg",
                  fmt::format("must be in (0, {:.2f}) deg (the ideal camera's half field of "
                              "view), got {:.2f}",
                              rad_to_deg(half_fov), rad_to_deg(w)));
    }
    for (int i = 0; i < k; ++i) {
      const double omega = -w + 2 * w * i / (k - 1);
      slices.push_back({fmt::format("slice_{:02d}", i), omega, column_of_angle(ideal, omega)});
    }
  }

  const auto n = static_cast<int>(rig.cameras.size());
  cameras.resize(n);
  for (int i = 0; i < n; ++i) {
    auto map = make_rectify_map(rig, static_cast<std::size_t>(i), settings.scale);
    if (!map) return tl::unexpected(map.error());
    CameraState& c = cameras[i];
    c.alpha = deg_to_rad(rig.cameras[i].alpha_deg);
    c.off_ring = ring_offset(rig, static_cast<std::size_t>(i));
    c.map = std::move(*map);
    // Where the camera sees: its rectified image of an all-white frame.
    const cv::Mat white(c.map.input.height, c.map.input.width, CV_8U, cv::Scalar(255));
    cv::Mat scratch;
    auto ok = rectify(c.map, white, c.mask, scratch);
    if (!ok) return tl::unexpected(ok.error());
    cv::threshold(c.mask, c.mask, 254, 255, cv::THRESH_BINARY);
  }
  for (int i = 0; i < n; ++i) {
    Pair p;
    p.i = i;
    p.j = (i + 1) % n;
    p.alpha_i = cameras[i].alpha;
    p.dalpha = wrap_two_pi(cameras[p.j].alpha - cameras[i].alpha);
    if (n == 2 && i == 1) p.dalpha = kTwoPi - pairs[0].dalpha;
    p.forward = static_cast<int>(directions.size());
    directions.push_back({});
    p.backward = static_cast<int>(directions.size());
    directions.push_back({});
    Direction& f = directions[p.forward];
    f.pair = i;
    f.forward = true;
    f.from = p.i;
    f.to = p.j;
    Direction& b = directions[p.backward];
    b.pair = i;
    b.forward = false;
    b.from = p.j;
    b.to = p.i;
    for (Direction* d : {&f, &b}) {
      d->to_from = ring_homography(ideal, cameras[d->from].alpha, cameras[d->to].alpha);
    }
    pairs.push_back(p);
  }

  // tan over the camera's view and a little beyond, a quarter pixel apart (parallax_column).
  const double view_lo = std::atan((-1.0 - ideal.cx) / ideal.fx);
  const double view_hi = std::atan((ideal.width - ideal.cx) / ideal.fx);
  tan_step = 1 / (4 * ideal.fx);
  tan_omega0 = view_lo;
  tan_table.resize(static_cast<std::size_t>(std::ceil((view_hi - view_lo) / tan_step)) + 2);
  for (std::size_t entry = 0; entry < tan_table.size(); ++entry) {
    tan_table[entry] = std::tan(view_lo + static_cast<double>(entry) * tan_step);
  }
  omega_of_column.resize(ideal.width);
  cos_of_column.resize(ideal.width);
  sin_of_column.resize(ideal.width);
  for (int x = 0; x < ideal.width; ++x) {
    const double omega = column_angle(ideal, x);
    omega_of_column[x] = static_cast<float>(omega);
    cos_of_column[x] = static_cast<float>(std::cos(omega));
    sin_of_column[x] = static_cast<float>(std::sin(omega));
  }
  column_angles.assign(4 * static_cast<std::size_t>(ideal.width), 0.0F);
  for (int x = 0; x < ideal.width; ++x) {
    column_angles[4 * x] = omega_of_column[x];
    column_angles[4 * x + 1] = cos_of_column[x];
    column_angles[4 * x + 2] = sin_of_column[x];
  }

  const double per_radian = size.width / kTwoPi;
  columns.assign(slices.size(), std::vector<PairColumns>(pairs.size()));
  for (std::size_t s = 0; s < slices.size(); ++s) {
    for (std::size_t p = 0; p < pairs.size(); ++p) {
      PairColumns& c = columns[s][p];
      // Unwrapped so that every pair's range follows the previous one's around the circle.
      double start = pairs[p].alpha_i + slices[s].omega_rad;
      start -= kTwoPi * std::floor(start / kTwoPi);
      c.c_at_t0 = start * per_radian - 0.5;
      c.columns_per_t = pairs[p].dalpha * per_radian;
      c.begin = static_cast<int>(std::ceil(c.c_at_t0));
    }
    // Each pair ends where the next begins (modulo N), so every column has exactly one pair.
    for (std::size_t p = 0; p < pairs.size(); ++p) {
      PairColumns& c = columns[s][p];
      const int next = columns[s][(p + 1) % pairs.size()].begin;
      const double laps = std::round((c.c_at_t0 + c.columns_per_t - next) / size.width);
      c.end = next + static_cast<int>(laps) * size.width;
      max_pair_columns = std::max(max_pair_columns, c.end - c.begin);
    }
  }
  slice_columns.assign(slices.size(), std::vector<SliceColumn>(size.width));
  coverage_buffers.resize(slices.size());
  slice_depth.resize(slices.size());
  for (std::size_t s = 0; s < slices.size(); ++s) {
    slice_depth[s].create(size.height, size.width, CV_32F);
    for (std::size_t p = 0; p < pairs.size(); ++p) {
      const PairColumns& c = columns[s][p];
      for (int u = c.begin; u < c.end; ++u) {
        const int column = ((u % size.width) + size.width) % size.width;
        const double t = (u - c.c_at_t0) / c.columns_per_t;
        slice_columns[s][column] = {static_cast<int>(p),
                                    infinity_column(pairs[p], slices[s].omega_rad, t),
                                    slice_ray_geometry(pairs[p].dalpha, slices[s].omega_rad, t)};
      }
    }
  }
  if (auto ok = set_up_strips(); !ok) return ok;

  const unsigned worker_count = pool.size();
  workers.reserve(worker_count);
  SgbmOptions stereo;
  // The depth baseline matches at full size, as depth pipelines do; the presets as measured best.
  if (settings.method != RenderMethod::depth_sgbm) {
    stereo.downscale = stereo_downscale(settings.quality, ideal.width);
  }
  for (unsigned i = 0; i < worker_count; ++i) workers.emplace_back(settings.quality, stereo);
  constexpr int kMaxChannels = 3;
  const std::size_t cell_floats = kMaxChannels + 2;
  const std::size_t cells = settings.method == RenderMethod::reference
                                ? static_cast<std::size_t>(ideal.width) * ideal.height
                                : static_cast<std::size_t>(max_pair_columns) * size.height;
  for (Worker& w : workers) {
    w.cells.resize(cells * cell_floats);
    for (auto& r : w.rows) r.resize(ideal.width);
    for (auto& c : w.colours) c.resize(static_cast<std::size_t>(ideal.width) * kMaxChannels);
  }
  return {};
}

// The columns [x0, x1) of direction d's source camera whose pixels can cross a slice at an
// omega in [lo, hi]. A pixel crosses omega_u if omega_u lies between where it is in camera i and
// where it is in camera j, which differ by dalpha plus the parallax of its depth. The parallax
// allowed for is that of a point at twice the pair's minimum visible depth: nearer content
// inside the strip is still found; beyond it, it is reported as unsupported.
std::pair<int, int> OmnistereoRenderer::Impl::strip_columns(const Direction& d, double lo,
                                                            double hi) const {
  const Pair& p = pairs[d.pair];
  const double margin = 2 * pixel_angle();
  const double half_fov = 0.5 * horizontal_fov(ideal);
  const double baseline = 2 * rig.radius_m * std::sin(0.5 * p.dalpha);
  auto coverage = minimum_visible_depth_for_spacing(p.dalpha, rig.radius_m, 2 * half_fov);
  double near = 4 * rig.radius_m;
  if (coverage && coverage->min_depth_from_center_m) {
    near = 2 * *coverage->min_depth_from_center_m;
  }
  const double parallax = std::atan2(baseline, std::max(near - rig.radius_m, 0.05));
  const double a = d.forward ? lo - margin : lo - p.dalpha - parallax - margin;
  const double b = d.forward ? hi + p.dalpha + parallax + margin : hi + margin;
  const double xa = column_of_angle(ideal, std::clamp(a, -kHalfPiLimit, kHalfPiLimit));
  const double xb = column_of_angle(ideal, std::clamp(b, -kHalfPiLimit, kHalfPiLimit));
  const int x0 = std::clamp(static_cast<int>(std::floor(xa)), 0, ideal.width - 1);
  const int x1 = std::clamp(static_cast<int>(std::ceil(xb)) + 1, x0 + 1, ideal.width);
  return {x0, x1};
}

Result<void> OmnistereoRenderer::Impl::set_up_strips() {
  double lo = 0;
  double hi = 0;
  for (const SliceInfo& s : slices) {
    lo = std::min(lo, s.omega_rad);
    hi = std::max(hi, s.omega_rad);
  }
  slice_strips.assign(slices.size(), std::vector<std::pair<int, int>>(directions.size()));
  for (std::size_t di = 0; di < directions.size(); ++di) {
    Direction& d = directions[di];
    // The reference mode too: it is to differ from slice mapping in how it interpolates, not in
    // its correspondences (pixels outside the strips cannot reach the slices' columns anyway).
    std::tie(d.x0, d.x1) = strip_columns(d, lo, hi);
  }
  // One width for every strip: a flow solver reallocates its pyramids whenever the size of
  // its images changes, and the workers take the directions in any order.
  int width = 0;
  for (const Direction& d : directions) width = std::max(width, d.x1 - d.x0);
  for (Direction& d : directions) {
    d.x0 = std::clamp(d.x0 - (width - (d.x1 - d.x0)) / 2, 0, ideal.width - width);
    d.x1 = d.x0 + width;
  }

  for (Direction& d : directions) {
    // The flow's window is the strip and kFlowContextPx on each side. Widening it on the side
    // near content moves to (by the parallax at the minimum visible depth) was measured:
    // +0.6 dB on near objects at scale 0.25, but -3 dB at scale 1 (DIS's pyramid follows the
    // image size), so it is not done.
    auto alignment = make_strip_alignment(cv::Size(ideal.width, ideal.height), d.to_from, d.x0,
                                          d.x1, kFlowContextPx, kFlowContextPx);
    if (!alignment) return tl::unexpected(alignment.error());
    d.alignment = std::move(*alignment);
  }

  for (std::size_t di = 0; di < directions.size(); ++di) {
    const Direction& d = directions[di];
    for (std::size_t s = 0; s < slices.size(); ++s) {
      auto [x0, x1] = strip_columns(d, slices[s].omega_rad, slices[s].omega_rad);
      slice_strips[s][di] = {std::max(x0, d.x0), std::min(x1, d.x1)};
    }
  }
  return {};
}

// ---- correspondences ----------------------------------------------------------------------

Result<void> OmnistereoRenderer::Impl::correspond(Direction& d, Worker& w) {
  const CameraState& from = cameras[d.from];
  const CameraState& to = cameras[d.to];
  const int rows = ideal.height;
  const int width = d.x1 - d.x0;
  d.stats = {};
  d.stats.strip_px = static_cast<std::size_t>(width) * rows;
  switch (settings.method) {
    case RenderMethod::slice_mapping:
    case RenderMethod::reference: {
      FlowSkip skip;
      skip.enabled = settings.skip_agreeing_flow;
      skip.tile_px = std::max(4, static_cast<int>(std::lround(32 * settings.scale)));
      // `balanced` and `best`: the depth from stereo matching, its edges repaired, and for
      // `best` the starting point of the variational refinement (Eq. 10 is not convex: it needs
      // a good initialization, Sec. 4.2), which keeps the flow free to leave the epipolar
      // lines. DIS alone (preview) loses small near objects: 24 dB on sim16's against 36-44.
      // The stereo is asked only for the strip's window and the rows that need flow.
      struct StereoMatches final : InitialCorrespondence {
        StereoMatches(Worker& worker, const CameraState& a, const CameraState& b,
                      const Intrinsics& k, double radius, cv::Range window)
            : w(worker), from(a), to(b), ideal(k), radius_m(radius), columns(window) {}
        Result<const cv::Mat*> for_rows(cv::Range rows) override {
          auto ok = w.sgbm.compute(from.gray, to.gray, ideal, radius_m, from.alpha, to.alpha,
                                   w.full_corr, columns, rows);
          if (!ok) return tl::unexpected(ok.error());
          return &w.full_corr;
        }
        Worker& w;
        const CameraState& from;
        const CameraState& to;
        const Intrinsics& ideal;
        double radius_m;
        cv::Range columns;
      };
      StereoMatches stereo(w, from, to, ideal, rig.radius_m,
                           cv::Range(d.alignment.window_x0, d.alignment.window_x1));
      InitialCorrespondence* initial = settings.quality == FlowPreset::preview ? nullptr : &stereo;
      auto strip = w.flow.compute_strip(from.gray, to.gray, d.alignment, skip, d.corr, initial);
      if (!strip) return tl::unexpected(strip.error());
      d.stats = *strip;
      break;
    }
    case RenderMethod::homography_only: {
      const std::array<float, 9>& h = d.alignment.to_from_inverse;
      d.corr.create(rows, width, CV_32FC2);
      for (int y = 0; y < rows; ++y) {
        auto* o = d.corr.ptr<cv::Vec2f>(y);
        for (int x = 0; x < width; ++x) {
          o[x] = apply_homography(h, static_cast<float>(d.x0 + x), static_cast<float>(y));
        }
      }
      break;
    }
    case RenderMethod::depth_sgbm: {
      // SGBM needs the whole rectified pair; the strip is cut from its result. Where it found
      // no depth the correspondence is the homography's, as depth-based pipelines fall back.
      auto ok = w.sgbm.compute(from.gray, to.gray, ideal, rig.radius_m, from.alpha, to.alpha,
                               w.full_corr, cv::Range(d.x0, d.x1));
      if (!ok) return tl::unexpected(ok.error());
      w.full_corr.colRange(d.x0, d.x1).copyTo(d.corr);
      d.stats.flowed_px = d.stats.strip_px;
      break;
    }
    case RenderMethod::nearest_camera:
      break;
  }
  return {};
}

// The match's phi-space coordinates, and validity: both cameras see it and, with `reverse`
// (the pair's other direction, whose correspondences are done too), the forward-backward check
// p -> q (this direction) -> p' (the other) comes back to p. Matches whose q falls outside the
// other direction's strip are left unchecked. One pass over the strip, the check and phi only
// where the match is still valid: the check and this were two passes, 0.3-0.8 ms more for
// preview at scale 0.25 on 2 cores. (Four pixels at a time, with their gathers from the masks,
// the other direction and the column table, took 1.3-1.8 ms more than this, on AMD EPYC.)
void OmnistereoRenderer::Impl::finish_direction(Direction& d, const Direction* reverse) {
  const int rows = ideal.height;
  const int width = d.x1 - d.x0;
  const cv::Mat& from_mask = cameras[d.from].mask;
  const cv::Mat& to_mask = cameras[d.to].mask;
  d.phi_to.create(rows, width, CV_32FC4);
  d.valid.create(rows, width, CV_8U);
  // In locals: the stores through `ok` could alias the members for the compiler.
  const auto cy = static_cast<float>(ideal.cy);
  const int last = ideal.width - 1;
  const auto last_f = static_cast<float>(last);
  const auto columns_f = static_cast<float>(last + 1);
  const auto rows_f = static_cast<float>(rows);
  const std::uint8_t* to_seen = to_mask.data;
  const auto to_step = static_cast<int>(to_mask.step[0]);
  const float* angles = column_angles.data();  // (omega, cos, sin, 0) per column
  const float limit2 = static_cast<float>(tuning.consistency_px * tuning.consistency_px);
  const bool check = reverse != nullptr;
  const float* r_corr = check ? reverse->corr.ptr<float>() : nullptr;
  const int r_step = check ? static_cast<int>(reverse->corr.step1()) : 0;
  const float r_x0 = check ? static_cast<float>(reverse->x0) : 0;
  const int r_width = check ? reverse->x1 - reverse->x0 : 0;

  for (int y = 0; y < rows; ++y) {
    const auto* q = d.corr.ptr<float>(y);  // x, y interleaved
    auto* phi = d.phi_to.ptr<float>(y);
    auto* ok = d.valid.ptr<std::uint8_t>(y);
    const auto* seen = from_mask.ptr<std::uint8_t>(y) + d.x0;
    const auto fy_row = static_cast<float>(y);

    for (int x = 0; x < width; ++x) {
      ok[x] = 0;
      const float mx = q[2 * x];
      const float my = q[2 * x + 1];
      // Rounded to the nearest pixel: mx + 0.5 >= 0 is mx >= -0.5 (off the image below it), and
      // truncation is the floor above it. A failed flow's NaN fails every comparison.
      const float rx_half = mx + 0.5F;
      const float ry_half = my + 0.5F;
      if (seen[x] == 0 ||
          !(rx_half >= 0 && ry_half >= 0 && rx_half < columns_f && ry_half < rows_f)) {
        continue;
      }
      const int qx = floor_nonnegative(rx_half);
      const int qy = floor_nonnegative(ry_half);
      if (to_seen[qy * to_step + qx] == 0) continue;
      if (check) {
        const float rx = mx - r_x0;
        if (rx >= 0 && my >= 0) {
          const int ix = floor_nonnegative(rx);
          const int iy = floor_nonnegative(my);
          if (ix + 1 < r_width && iy + 1 < rows) {
            const float fx = rx - static_cast<float>(ix);
            const float fy = my - static_cast<float>(iy);
            const float* r0 = r_corr + iy * r_step + 2 * ix;
            const float* r1 = r0 + r_step;
            const float top_x = r0[0] + fx * (r0[2] - r0[0]);
            const float top_y = r0[1] + fx * (r0[3] - r0[1]);
            const float bx = top_x + fy * (r1[0] + fx * (r1[2] - r1[0]) - top_x);
            const float by = top_y + fy * (r1[1] + fx * (r1[3] - r1[1]) - top_y);
            const float ex = bx - static_cast<float>(d.x0 + x);
            const float ey = by - fy_row;
            if (ex * ex + ey * ey > limit2) continue;
          }
        }
      }
      ok[x] = 1;
      // omega, cos(omega) and sin(omega) of the match's column, interpolated between the
      // columns' exact values (atan is smooth: the error is below 1e-5 px), all three at once.
      const float fq = std::clamp(mx, 0.0F, last_f);
      const int i = std::min(static_cast<int>(fq), last - 1);
      const F4 f = splat4(fq - static_cast<float>(i));
      const F4 a = load4(angles + 4 * i);
      const F4 v = a + f * (load4(angles + 4 * i + 4) - a);  // omega, cos, sin, 0
      const F4 out = {v[0], (my - cy) * v[1], v[2], v[1]};
      std::memcpy(phi + 4 * x, &out, sizeof out);
    }
  }
}

// ---- rasterization ------------------------------------------------------------------------

namespace {

// Adds one weighted colour to a cell with the z-test: clearly nearer content (larger parallax)
// replaces what the cell holds, clearly farther content is hidden, the rest is blended.
template <int CN>
inline void deposit(Cell<CN>& cell, const std::array<float, CN>& colour, float weight, float depth,
                    float tolerance) {
  if (depth > cell.depth + tolerance) {
    cell.sum.fill(0);
    cell.weight = 0;
    cell.depth = depth;
  } else if (depth < cell.depth - tolerance) {
    return;
  } else {
    cell.depth = std::max(cell.depth, depth);
  }
  for (int c = 0; c < CN; ++c) cell.sum[c] += weight * colour[c];
  cell.weight += weight;
}

template <typename T, int CN>
inline std::array<float, CN> pixel_colour(const cv::Mat& image, int x, int y) {
  std::array<float, CN> c;
  const T* p = image.ptr<T>(y) + static_cast<std::ptrdiff_t>(x) * CN;
  for (int k = 0; k < CN; ++k) c[k] = static_cast<float>(p[k]);
  return c;
}

template <typename T, int CN>
inline void store(const std::array<float, CN>& colour, T* out) {
  for (int k = 0; k < CN; ++k) out[k] = cv::saturate_cast<T>(colour[k]);
}

// Rasterizes the quad of source pixels (sx, sy) .. (sx + 1, sy + 1), whose corners have landed
// at v00 .. v11 with colours c00 .. c11 (CN floats each), into `cells` as two triangles,
// (v00, v10, v11) and (v00, v11, v01): every cell centre inside gets the barycentric blend of
// the corners' colours, weights and parallaxes. Most quads cover zero or one cell (measured on
// sim16 at 0.25: 73 % enter the cell loop, 1.05 cells each), so the bounding box is tested
// first, and the two triangles share their corner v00 and the diagonal's edge function, which
// is computed once per cell. A triangle's barycentric coordinates are divided out only for a
// cell it holds.
template <int CN>
[[gnu::always_inline]] inline void raster_quad(const Vertex& v00, const Vertex& v10,
                                               const Vertex& v01, const Vertex& v11,
                                               const float* c00, const float* c10, const float* c01,
                                               const float* c11, const RasterLimits& lim,
                                               Cell<CN>* cells) {
  if (!v00.ok || !v11.ok || (!v10.ok && !v01.ok)) return;
  // A missing corner stands in as v00: the bounding box is then that of the other triangle.
  const Vertex& u10 = v10.ok ? v10 : v00;
  const Vertex& u01 = v01.ok ? v01 : v00;
  const float xmin = std::min(std::min(v00.x, v11.x), std::min(u10.x, u01.x));
  const float xmax = std::max(std::max(v00.x, v11.x), std::max(u10.x, u01.x));
  const float ymin = std::min(std::min(v00.y, v11.y), std::min(u10.y, u01.y));
  const float ymax = std::max(std::max(v00.y, v11.y), std::max(u10.y, u01.y));
  // Vertices far outside the cells cannot cover one (and would overflow the int conversion).
  if (!(xmax >= 0 && xmin < static_cast<float>(lim.width) && ymax >= 0 &&
        ymin < static_cast<float>(lim.height))) {
    return;
  }
  // Clamped to the cells, both ends are non-negative.
  const int x0 = ceil_nonnegative(std::max(xmin, 0.0F));
  const int x1 =
      std::min(lim.width - 1, floor_nonnegative(std::min(xmax, static_cast<float>(lim.width))));
  if (x0 > x1) return;
  const int y0 = ceil_nonnegative(std::max(ymin, 0.0F));
  const int y1 =
      std::min(lim.height - 1, floor_nonnegative(std::min(ymax, static_cast<float>(lim.height))));
  if (y0 > y1) return;
  // Torn: the corners are at different depths (an occlusion edge), or stretched far apart.
  const float dmin = std::min(std::min(v00.d, v11.d), std::min(u10.d, u01.d));
  const float dmax = std::max(std::max(v00.d, v11.d), std::max(u10.d, u01.d));
  if (dmax - dmin > lim.tear) return;
  if (xmax - xmin > lim.max_extent || ymax - ymin > lim.max_extent) return;

  // Edges from v00: to v10 (b), along the diagonal to v11 (d) and to v01 (e). With
  // cross(u, v) = u.x v.y - u.y v.x and p relative to v00, the upper triangle's barycentric
  // coordinates of v10 and v11 are cross(p, d) / cross(b, d) and cross(b, p) / cross(b, d); the
  // lower's of v11 and v01 are cross(p, e) / cross(d, e) and cross(d, p) / cross(d, e). The
  // grid may be mirrored where the flow folds: areas are made positive by their sign.
  const float bx = v10.x - v00.x, by = v10.y - v00.y;
  const float dx = v11.x - v00.x, dy = v11.y - v00.y;
  const float ex = v01.x - v00.x, ey = v01.y - v00.y;
  const float upper_raw = v10.ok ? bx * dy - by * dx : 0.0F;
  const float lower_raw = v01.ok ? dx * ey - dy * ex : 0.0F;
  const bool upper = std::abs(upper_raw) >= 1e-12F;
  const bool lower = std::abs(lower_raw) >= 1e-12F;
  const float upper_sign = upper_raw < 0 ? -1.0F : 1.0F;
  const float lower_sign = lower_raw < 0 ? -1.0F : 1.0F;
  const float upper_area = std::abs(upper_raw);
  const float lower_area = std::abs(lower_raw);
  constexpr float kEdge = -1e-5F;  // inclusive edges: shared edges count twice, then normalize
  const float upper_edge = kEdge * upper_area;
  const float lower_edge = kEdge * lower_area;

  // Deposits the blend of corners a (weight l0), b (l1) and c (l2).
  auto blend_into = [&](Cell<CN>& cell, const Vertex& a, const Vertex& b, const Vertex& c,
                        const float* ca, const float* cb, const float* cc, float l0, float l1,
                        float l2) {
    const float weight = l0 * a.w + l1 * b.w + l2 * c.w;
    if (weight < lim.min_weight) return;
    std::array<float, CN> blend;
    for (int k = 0; k < CN; ++k) blend[k] = l0 * ca[k] + l1 * cb[k] + l2 * cc[k];
    deposit<CN>(cell, blend, weight, l0 * a.d + l1 * b.d + l2 * c.d, lim.depth_tolerance);
  };
  for (int y = y0; y <= y1; ++y) {
    const float py = static_cast<float>(y) - v00.y;
    Cell<CN>* row = cells + static_cast<std::size_t>(y) * lim.width;
    for (int x = x0; x <= x1; ++x) {
      const float px = static_cast<float>(x) - v00.x;
      const float diagonal = px * dy - py * dx;  // cross(p, d)
      if (upper) {
        const float e1 = diagonal * upper_sign;
        const float e2 = (bx * py - by * px) * upper_sign;
        const float e0 = upper_area - e1 - e2;
        if (e0 >= upper_edge && e1 >= upper_edge && e2 >= upper_edge) {
          const float inv = 1 / upper_area;
          blend_into(row[x], v00, v10, v11, c00, c10, c11, e0 * inv, e1 * inv, e2 * inv);
          continue;  // the other triangle does not hold this point too
        }
      }
      if (lower) {
        const float e1 = (px * ey - py * ex) * lower_sign;
        const float e2 = -diagonal * lower_sign;
        const float e0 = lower_area - e1 - e2;
        if (e0 >= lower_edge && e1 >= lower_edge && e2 >= lower_edge) {
          const float inv = 1 / lower_area;
          blend_into(row[x], v00, v11, v01, c00, c11, c01, e0 * inv, e1 * inv, e2 * inv);
        }
      }
    }
  }
}

// A quad's deposit into one cell (cell >= 0: barycentric coordinates, weight and parallax in
// the triangle `upper` says), or a quad over more cells (cell < 0), waiting in raster_row.
struct PendingDeposit {
  int quad;
  int cell;
  int upper;
  float b0, b1, b2, weight, depth;
};

// The quads between two rows of vertices (quad x has corners top x, x + 1 and bottom x, x + 1),
// as raster_quad does them one by one, with the same arithmetic in the same order (so the same
// bits), four at a time: the tests that reject a quad, and for the quads whose bounding box
// holds one cell centre (nearly all that reach a cell: 1.05 cells each on sim16 at 0.25) the
// edge functions of that cell. A lane's deposit, and quads over more cells, stay scalar.
template <int CN>
void raster_row(const VertexRow& top, const VertexRow& bottom, const float* top_colour,
                const float* bottom_colour, int quads, const RasterLimits& lim, Cell<CN>* cells) {
  auto scalar = [&](int x) {
    const Vertex v00 = top.at(x), v10 = top.at(x + 1), v01 = bottom.at(x), v11 = bottom.at(x + 1);
    // Quads wholly before t = 0 or after t = 1 belong to other pairs.
    if (v00.ok && v10.ok && v01.ok && v11.ok &&
        ((v00.t < 0 && v10.t < 0 && v01.t < 0 && v11.t < 0) ||
         (v00.t > 1 && v10.t > 1 && v01.t > 1 && v11.t > 1))) {
      return;
    }
    raster_quad<CN>(v00, v10, v01, v11, top_colour + x * CN, top_colour + (x + 1) * CN,
                    bottom_colour + x * CN, bottom_colour + (x + 1) * CN, lim, cells);
  };
  // The lanes with work, queued and then done in order (a deposit's cell may be the next
  // one's): a loop over the lanes of each group of four mispredicted its end and which
  // triangle a lane hit, 0.5 million times per preview set at scale 0.25.
  constexpr int kQueue = 64;
  std::array<PendingDeposit, kQueue> queue;
  int queued = 0;
  auto flush = [&] {
    for (int i = 0; i < queued; ++i) {
      const PendingDeposit& p = queue[static_cast<std::size_t>(i)];
      if (p.cell < 0) {  // over more than one cell: raster_quad's loop
        scalar(p.quad);
        continue;
      }
      // Upper triangle (v00, v10, v11), lower (v00, v11, v01), picked without a branch.
      const float* ca = top_colour + p.quad * CN;
      const std::array<const float*, 2> second = {bottom_colour + (p.quad + 1) * CN,
                                                  top_colour + (p.quad + 1) * CN};
      const float* cb = second[static_cast<std::size_t>(p.upper)];
      const float* cc = bottom_colour + (p.quad + p.upper) * CN;
      std::array<float, CN> blend;
      for (int k = 0; k < CN; ++k) blend[k] = p.b0 * ca[k] + p.b1 * cb[k] + p.b2 * cc[k];
      deposit<CN>(cells[p.cell], blend, p.weight, p.depth, lim.depth_tolerance);
    }
    queued = 0;
  };
  const F4 zero = splat4(0), one = splat4(1);
  const F4 width = splat4(static_cast<float>(lim.width));
  const F4 height = splat4(static_cast<float>(lim.height));
  int x = 0;
  for (; x + 4 < quads + 1; x += 4) {  // lanes x .. x + 3 read vertices up to x + 4
    const I4 ok00 = load4(&top.ok[x]), ok10 = load4(&top.ok[x + 1]);
    const I4 ok01 = load4(&bottom.ok[x]), ok11 = load4(&bottom.ok[x + 1]);
    I4 live = ok00 & ok11 & (ok10 | ok01);
    if (!any4(live)) continue;
    const F4 t00 = load4(&top.t[x]), t10 = load4(&top.t[x + 1]);
    const F4 t01 = load4(&bottom.t[x]), t11 = load4(&bottom.t[x + 1]);
    const I4 outside_t = ((t00 < zero) & (t10 < zero) & (t01 < zero) & (t11 < zero)) |
                         ((t00 > one) & (t10 > one) & (t01 > one) & (t11 > one));
    live &= ~(ok00 & ok10 & ok01 & ok11 & outside_t);
    if (!any4(live)) continue;
    const F4 x00 = load4(&top.x[x]), x10 = load4(&top.x[x + 1]);
    const F4 x01 = load4(&bottom.x[x]), x11 = load4(&bottom.x[x + 1]);
    const F4 y00 = load4(&top.y[x]), y10 = load4(&top.y[x + 1]);
    const F4 y01 = load4(&bottom.y[x]), y11 = load4(&bottom.y[x + 1]);
    const F4 d00 = load4(&top.d[x]), d10 = load4(&top.d[x + 1]);
    const F4 d01 = load4(&bottom.d[x]), d11 = load4(&bottom.d[x + 1]);
    // A missing corner stands in as v00 (raster_quad's u10, u01).
    const F4 ux10 = select4(ok10, x10, x00), uy10 = select4(ok10, y10, y00);
    const F4 ux01 = select4(ok01, x01, x00), uy01 = select4(ok01, y01, y00);
    const F4 ud10 = select4(ok10, d10, d00), ud01 = select4(ok01, d01, d00);
    const F4 xmin = min4(min4(x00, x11), min4(ux10, ux01));
    const F4 xmax = max4(max4(x00, x11), max4(ux10, ux01));
    const F4 ymin = min4(min4(y00, y11), min4(uy10, uy01));
    const F4 ymax = max4(max4(y00, y11), max4(uy10, uy01));
    live &= (xmax >= zero) & (xmin < width) & (ymax >= zero) & (ymin < height);
    // Clamped into [0, size] before the conversion, as the scalar code is by its early exit.
    const F4 cx0 = min4(max4(xmin, zero), width), cy0 = min4(max4(ymin, zero), height);
    const I4 ix0 = __builtin_convertvector(cx0, I4), iy0 = __builtin_convertvector(cy0, I4);
    const I4 x0 = ix0 - (cx0 > __builtin_convertvector(ix0, F4));  // ceil: -1 is true
    const I4 y0 = iy0 - (cy0 > __builtin_convertvector(iy0, F4));
    const I4 x1 = __builtin_convertvector(min4(max4(xmax, zero), width), I4);
    const I4 y1 = __builtin_convertvector(min4(max4(ymax, zero), height), I4);
    const I4 last_x = I4{} + (lim.width - 1), last_y = I4{} + (lim.height - 1);
    const I4 x1m = (x1 > last_x) ? last_x : x1;
    const I4 y1m = (y1 > last_y) ? last_y : y1;
    live &= (x0 <= x1m) & (y0 <= y1m);
    const F4 dmin = min4(min4(d00, d11), min4(ud10, ud01));
    const F4 dmax = max4(max4(d00, d11), max4(ud10, ud01));
    live &= ~((dmax - dmin) > splat4(lim.tear));
    live &= ~(((xmax - xmin) > splat4(lim.max_extent)) | ((ymax - ymin) > splat4(lim.max_extent)));
    if (!any4(live)) continue;
    const I4 single = live & (x0 == x1m) & (y0 == y1m);
    // The one cell's edge functions, as raster_quad computes them.
    const F4 bx = x10 - x00, by = y10 - y00;
    const F4 dx = x11 - x00, dy = y11 - y00;
    const F4 ex = x01 - x00, ey = y01 - y00;
    const F4 upper_raw = select4(ok10, bx * dy - by * dx, zero);
    const F4 lower_raw = select4(ok01, dx * ey - dy * ex, zero);
    const F4 minus_one = splat4(-1);
    const F4 upper_sign = select4(upper_raw < zero, minus_one, one);
    const F4 lower_sign = select4(lower_raw < zero, minus_one, one);
    const F4 upper_area = upper_raw * upper_sign;  // |upper_raw|
    const F4 lower_area = lower_raw * lower_sign;
    const I4 upper = upper_area >= splat4(1e-12F);
    const I4 lower = lower_area >= splat4(1e-12F);
    const F4 edge = splat4(-1e-5F);
    const F4 upper_edge = edge * upper_area, lower_edge = edge * lower_area;
    const F4 px = __builtin_convertvector(x0, F4) - x00;
    const F4 py = __builtin_convertvector(y0, F4) - y00;
    const F4 diagonal = px * dy - py * dx;
    const F4 u1 = diagonal * upper_sign;
    const F4 u2 = (bx * py - by * px) * upper_sign;
    const F4 u0 = upper_area - u1 - u2;
    const I4 in_upper =
        single & upper & (u0 >= upper_edge) & (u1 >= upper_edge) & (u2 >= upper_edge);
    const F4 l1 = (px * ey - py * ex) * lower_sign;
    const F4 l2 = -diagonal * lower_sign;
    const F4 l0 = lower_area - l1 - l2;
    const I4 in_lower =
        single & ~in_upper & lower & (l0 >= lower_edge) & (l1 >= lower_edge) & (l2 >= lower_edge);
    const I4 multi = live & ~single;
    const I4 hit = in_upper | in_lower;
    if (!any4(hit | multi)) continue;
    // The hit triangle's barycentric coordinates, weight and parallax, lane by lane as
    // blend_into computes them. Corners: upper (v00, v10, v11), lower (v00, v11, v01).
    const F4 inv = one / select4(in_upper, upper_area, select4(in_lower, lower_area, one));
    const F4 b0 = select4(in_upper, u0, l0) * inv;
    const F4 b1 = select4(in_upper, u1, l1) * inv;
    const F4 b2 = select4(in_upper, u2, l2) * inv;
    const F4 w00 = load4(&top.w[x]), w10 = load4(&top.w[x + 1]);
    const F4 w01 = load4(&bottom.w[x]), w11 = load4(&bottom.w[x + 1]);
    const F4 weight =
        b0 * w00 + b1 * select4(in_upper, w10, w11) + b2 * select4(in_upper, w11, w01);
    const F4 depth = b0 * d00 + b1 * select4(in_upper, d10, d11) + b2 * select4(in_upper, d11, d01);
    const I4 deposits = hit & (weight >= splat4(lim.min_weight));
    // Queued in lane order, without a branch per lane: every lane is written, the count moves
    // on only for those with work.
    const int work_bits = lane_bits(deposits | multi);
    const int multi_bits = lane_bits(multi);
    const I4 cell_index = y0 * lim.width + x0;
    for (int lane = 0; lane < 4; ++lane) {
      PendingDeposit& p = queue[queued];
      p.quad = x + lane;
      p.cell = (multi_bits >> lane & 1) != 0 ? -1 : cell_index[lane];
      p.upper = in_upper[lane] != 0 ? 1 : 0;
      p.b0 = b0[lane];
      p.b1 = b1[lane];
      p.b2 = b2[lane];
      p.weight = weight[lane];
      p.depth = depth[lane];
      queued += work_bits >> lane & 1;
    }
    if (queued > kQueue - 4) flush();
  }
  flush();
  for (; x < quads; ++x) scalar(x);
}

}  // namespace

RasterLimits OmnistereoRenderer::Impl::raster_limits(int width, int height) const {
  return {width,
          height,
          static_cast<float>(tuning.tear_px * pixel_angle()),
          static_cast<float>(tuning.max_triangle_px),
          depth_tolerance_rad(),
          static_cast<float>(tuning.min_weight)};
}

// Warps the pixel grid of direction d's columns [x0, x1) and rasterizes it into `cells`. Each
// vertex gets its phi-space ends (Eq. 8-9: where it is at t = 0 and t = 1), its parallax and
// whether its match may be used; `place(ends, vertex)` then says where it lands and with what
// time and weight.
template <typename T, int CN, typename Place>
void OmnistereoRenderer::Impl::rasterize(const Direction& d, int x0, int x1, float dmin,
                                         const RasterLimits& lim, Cell<CN>* cells, Worker& w,
                                         Place&& place) {
  const cv::Mat& src = cameras[d.from].rectified;
  const int sw = x1 - x0;
  const int skip = x0 - d.x0;
  const auto cy = static_cast<float>(ideal.cy);
  const bool at_depth = trajectories_at_depth();
  const Pair& pair = pairs[static_cast<std::size_t>(d.pair)];
  const RingPair rp =
      ring_pair(pair.dalpha, d.forward, cameras[d.from].off_ring, cameras[d.to].off_ring, ideal.fy);
  auto make_row = [&](int y, VertexRow& out, std::vector<float>& colours) {
    const float* phi = d.phi_to.ptr<float>(y) + 4 * static_cast<std::ptrdiff_t>(skip);
    const auto* ok = d.valid.ptr<std::uint8_t>(y) + skip;
    const T* pixel = src.ptr<T>(y) + static_cast<std::ptrdiff_t>(x0) * CN;
    float* colour = colours.data();
    for (int k = 0; k < sw * CN; ++k) colour[k] = static_cast<float>(pixel[k]);
    const float dy = static_cast<float>(y) - cy;
    // The vertex of strip column x (V = float), or of x .. x + 3 (V = F4: the same arithmetic
    // lane by lane).
    auto vertices = [&]<typename V>(int x) {
      const int c = x0 + x;
      const V om = load_lanes<V>(&omega_of_column[c]);
      const V cos_o = load_lanes<V>(&cos_of_column[c]);
      const V sin_o = load_lanes<V>(&sin_of_column[c]);
      const V s = dy * cos_o;
      V m_omega, m_s, m_sin, m_cos;  // the match's (omega, s, sin omega, cos omega)
      using Mask = std::conditional_t<std::is_same_v<V, float>, bool, I4>;
      Mask seen;
      if constexpr (std::is_same_v<V, float>) {
        m_omega = phi[4 * x];
        m_s = phi[4 * x + 1];
        m_sin = phi[4 * x + 2];
        m_cos = phi[4 * x + 3];
        seen = ok[x] != 0;
      } else {
        deinterleave4(phi + 4 * static_cast<std::ptrdiff_t>(x), m_omega, m_s, m_sin, m_cos);
        seen = I4{ok[x], ok[x + 1], ok[x + 2], ok[x + 3]} != 0;
      }
      const PhiEndsOf<V> e =
          d.forward ? PhiEndsOf<V>{om, s, m_omega, m_s} : PhiEndsOf<V>{m_omega, m_s, om, s};
      const V parallax = e.omega_a - e.omega_b;
      auto usable = both(seen, parallax > dmin);
      RingPointOf<V> point{};
      if (at_depth) {
        usable = both(usable, ring_point(rp, cos_o, sin_o, om, s, m_cos, m_sin, m_s, point));
      }
      store_lanes(&out.d[static_cast<std::size_t>(x)], parallax);
      if constexpr (std::is_same_v<V, float>) {
        out.ok[static_cast<std::size_t>(x)] = usable ? -1 : 0;
      } else {
        std::memcpy(&out.ok[static_cast<std::size_t>(x)], &usable, sizeof usable);
      }
      if (!any_of(usable)) return;  // the other fields are not read
      PlacedOf<V> v;
      place(e, point, v);
      store_lanes(&out.x[static_cast<std::size_t>(x)], v.x);
      store_lanes(&out.y[static_cast<std::size_t>(x)], v.y);
      store_lanes(&out.t[static_cast<std::size_t>(x)], v.t);
      store_lanes(&out.w[static_cast<std::size_t>(x)], v.w);
    };
    int x = 0;
    for (; x + 4 <= sw; x += 4) vertices.template operator()<F4>(x);
    for (; x < sw; ++x) vertices.template operator()<float>(x);
  };
  make_row(0, w.rows[0], w.colours[0]);
  for (int y = 0; y + 1 < ideal.height; ++y) {
    make_row(y + 1, w.rows[(y + 1) % 2], w.colours[(y + 1) % 2]);
    raster_row<CN>(w.rows[y % 2], w.rows[(y + 1) % 2], w.colours[y % 2].data(),
                   w.colours[(y + 1) % 2].data(), sw - 1, lim, cells);
  }
}

// Slice mapping (see the header): rasterizes both directions of `pair` into the slice columns
// the pair supplies.
template <typename T, int CN>
void OmnistereoRenderer::Impl::slice_pair(std::size_t slice, const Pair& pair, Worker& w,
                                          cv::Mat& image, cv::Mat& support) {
  const PairColumns& pc = columns[slice][static_cast<std::size_t>(&pair - pairs.data())];
  const int width = pc.end - pc.begin;
  if (width <= 0) return;
  const int rows = size.height;
  auto* cells = reinterpret_cast<Cell<CN>*>(w.cells.data());
  std::fill(cells, cells + static_cast<std::size_t>(width) * rows, Cell<CN>{});
  const auto omega_u = static_cast<float>(slices[slice].omega_rad);
  const RasterLimits lim = raster_limits(width, rows);
  const auto cy = static_cast<float>(ideal.cy);
  const float c0 = static_cast<float>(pc.c_at_t0 - pc.begin);
  const auto cpt = static_cast<float>(pc.columns_per_t);
  const auto dmin = static_cast<float>(0.25 * pair.dalpha);
  const bool at_depth = trajectories_at_depth();
  const auto sin_u = static_cast<float>(std::sin(slices[slice].omega_rad));
  const auto cos_u = static_cast<float>(std::cos(slices[slice].omega_rad));
  const auto inv_dalpha = static_cast<float>(1 / pair.dalpha);

  for (const int di : {pair.forward, pair.backward}) {
    const Direction& d = directions[di];
    // Only the part of the strip that crosses this slice.
    const auto [sx0, sx1] = slice_strips[slice][static_cast<std::size_t>(di)];
    rasterize<T, CN>(d, sx0, sx1, dmin, lim, cells, w, [&](const auto& e, const auto& p, auto& v) {
      using V = std::remove_cvref_t<decltype(e.omega_a)>;
      const V zero{};
      if (at_depth) {
        const SliceTime<V> at = place_in_slice(p, omega_u, sin_u, cos_u, inv_dalpha);
        v.t = at.t;
        v.y = cy + at.s;
      } else {
        // Eq. 8-9 (d -> infinity): linear in phi space.
        v.t = (e.omega_a - omega_u) / (e.omega_a - e.omega_b);
        v.y = cy + (1 - v.t) * e.s_a + v.t * e.s_b;
      }
      v.x = c0 + v.t * cpt;
      v.w = lower(higher(d.forward ? 1 - v.t : v.t, zero), zero + 1);
    });
  }

  // Row by row (the cells' and the image's order). Pixels without support take the point at
  // infinity here; fill_row goes over them once the slice is whole.
  int first = pc.begin % size.width;
  if (first < 0) first += size.width;
  const SliceColumn* at = slice_columns[slice].data();
  for (int y = 0; y < rows; ++y) {
    const Cell<CN>* row_cells = cells + static_cast<std::size_t>(y) * width;
    T* out_row = image.ptr<T>(y);
    auto* support_row = support.ptr<std::uint8_t>(y);
    auto* depth_row = slice_depth[slice].ptr<float>(y);
    int column = first;
    for (int x = 0; x < width; ++x, column = column + 1 == size.width ? 0 : column + 1) {
      const Cell<CN>& cell = row_cells[x];
      std::array<float, CN> colour{};
      if (cell.weight > 0) {
        for (int k = 0; k < CN; ++k) colour[k] = cell.sum[k] / cell.weight;
        support_row[column] = kSupported;
        depth_row[column] = cell.depth;
      } else {
        const int seen = sample_infinity<T, CN>(pair, at[column].at_infinity, y, false, colour);
        support_row[column] = seen == 2 ? kUnsupported : kOutOfView;
      }
      store<T, CN>(colour, out_row + static_cast<std::ptrdiff_t>(column) * CN);
    }
  }
}

// The straightforward method: the intermediate view at the column's ring angle, forward-warped
// in full (Eq. 11-12), then read at (u, v) for every row of the column.
template <typename T, int CN>
void OmnistereoRenderer::Impl::reference_column(std::size_t slice, std::size_t pi, int column,
                                                Worker& w, cv::Mat& image, cv::Mat& support) {
  const Pair& pair = pairs[pi];
  const PairColumns& pc = columns[slice][pi];
  const auto t = static_cast<float>((column - pc.c_at_t0) / pc.columns_per_t);
  const int vw = ideal.width;
  const int vh = ideal.height;
  auto* cells = reinterpret_cast<Cell<CN>*>(w.cells.data());
  std::fill(cells, cells + static_cast<std::size_t>(vw) * vh, Cell<CN>{});
  const RasterLimits lim = raster_limits(vw, vh);
  const auto cy = static_cast<float>(ideal.cy);
  const auto fx = static_cast<float>(ideal.fx);
  const auto omega_u = static_cast<float>(slices[slice].omega_rad);
  const int view_u = std::clamp(static_cast<int>(std::lround(slices[slice].column_u)), 0, vw - 1);
  const auto dmin = static_cast<float>(0.25 * pair.dalpha);
  const bool at_depth = trajectories_at_depth();
  const auto dalpha = static_cast<float>(pair.dalpha);
  const auto cos_t = static_cast<float>(std::cos(t * pair.dalpha));
  const auto sin_t = static_cast<float>(std::sin(t * pair.dalpha));
  for (const int di : {pair.forward, pair.backward}) {
    const Direction& d = directions[di];
    const float weight = d.forward ? 1 - t : t;
    if (weight < lim.min_weight) continue;
    rasterize<T, CN>(d, d.x0, d.x1, dmin, lim, cells, w,
                     [&](const auto& e, const auto& p, auto& v) {
                       using V = std::remove_cvref_t<decltype(e.omega_a)>;
                       const V zero{};
                       // The view is kept in phi space, fx pixels per radian of omega and one per
                       // unit of s, placed so that omega_u falls on column view_u and s = k - cy on
                       // row k: cutting the slice's column out of it then needs no second
                       // resampling (phi^-1 to the image and back would blur the reference).
                       V omega_t, s_t;
                       if (at_depth) {
                         const ViewPoint<V> at = place_in_view(p, t, dalpha, cos_t, sin_t);
                         omega_t = at.omega;
                         s_t = at.s;
                       } else {
                         // Eq. 11: linear in phi space (Eq. 8-9, d -> infinity).
                         omega_t = (1 - t) * e.omega_a + t * e.omega_b;
                         s_t = (1 - t) * e.s_a + t * e.s_b;
                       }
                       v.x = static_cast<float>(view_u) + fx * (omega_t - omega_u);
                       v.y = cy + s_t;
                       v.t = zero + t;
                       v.w = zero + weight;
                     });
  }
  // The slice's column of the view: column view_u, row k.
  int wrapped = column % size.width;
  if (wrapped < 0) wrapped += size.width;
  const InfinityColumn& at = slice_columns[slice][static_cast<std::size_t>(wrapped)].at_infinity;
  for (int k = 0; k < size.height; ++k) {
    const Cell<CN>& cell = cells[static_cast<std::size_t>(k) * vw + view_u];
    std::array<float, CN> colour{};
    float total = 0;
    if (cell.weight > 0) {
      for (int c = 0; c < CN; ++c) colour[c] = cell.sum[c] / cell.weight;
      total = 1;
    }
    T* out = image.ptr<T>(k) + static_cast<std::ptrdiff_t>(wrapped) * CN;
    if (total > 1e-6F) {
      for (int c = 0; c < CN; ++c) colour[c] /= total;
      support.at<std::uint8_t>(k, wrapped) = kSupported;
      slice_depth[slice].at<float>(k, wrapped) = cell.depth;
    } else {
      const int seen = sample_infinity<T, CN>(pair, at, k, false, colour);
      support.at<std::uint8_t>(k, wrapped) = seen == 2 ? kUnsupported : kOutOfView;
    }
    store<T, CN>(colour, out);
  }
}

InfinityColumn OmnistereoRenderer::Impl::parallax_column(const Pair& pair, double omega_u, double t,
                                                         double parallax,
                                                         const SliceRayGeometry* ray) const {
  InfinityColumn c;
  c.t = t;
  // tan of the angles at which cameras i and j see the point: Eq. 11, omega(t) = omega_a - t d
  // with omega_b = omega_a - d, tan from the table; or, with the trajectories at depth, where
  // they see the point of this slice column's ray with that parallax (the same at infinity).
  std::array<double, 2> tans{};
  std::array<double, 2> scales{1, 1};
  std::array<bool, 2> in_table{true, true};
  if (ray != nullptr && parallax > pair.dalpha) {
    const SliceRayPoint p = point_on_slice_ray(*ray, parallax);
    if (!p.ok) return c;  // seen by neither
    tans = {p.tan_i, p.tan_j};
    scales = {p.scale_i, p.scale_j};
  } else {
    const std::array<double, 2> omegas{omega_u + t * parallax, omega_u - (1 - t) * parallax};
    for (std::size_t side = 0; side < 2; ++side) {
      const double at = (omegas[side] - tan_omega0) / tan_step;
      in_table[side] = at >= 0 && at < static_cast<double>(tan_table.size() - 1);
      if (!in_table[side]) continue;  // out of view
      const auto k = static_cast<std::size_t>(at);
      tans[side] = tan_table[k] + (at - static_cast<double>(k)) * (tan_table[k + 1] - tan_table[k]);
    }
  }
  for (std::size_t side = 0; side < 2; ++side) {
    if (!in_table[side]) continue;
    // column_of_angle's cx + fx tan(omega), and 1 / cos from the same tangent.
    const double x = ideal.cx + ideal.fx * tans[side];
    // A pixel covers half a pixel beyond its centre: the image's edge is at -0.5 and W - 0.5.
    if (x < -0.5 || x > ideal.width - 0.5) continue;
    c.in_view[side] = true;
    c.x[side] = std::clamp(x, 0.0, ideal.width - 1.0 - 1e-9);
    c.inv_cos[side] = scales[side] * std::sqrt(1 + tans[side] * tans[side]);
  }
  return c;
}

// The point of `column` at `row`, sampled bilinearly in cameras i (side 0) and j (side 1) where
// they see it. Returns how many of the two do (0, 1 or 2).
template <typename T, int CN>
int OmnistereoRenderer::Impl::sample_sides(const Pair& pair, const InfinityColumn& column,
                                           double row, std::array<std::array<float, CN>, 2>& sample,
                                           std::array<bool, 2>& seen) const {
  seen = {false, false};
  for (int side = 0; side < 2; ++side) {
    if (!column.in_view[side]) continue;
    const CameraState& cam = cameras[side == 0 ? pair.i : pair.j];
    double y = ideal.cy + (row - ideal.cy) * column.inv_cos[side];
    if (y < -0.5 || y > ideal.height - 0.5) continue;
    y = std::clamp(y, 0.0, ideal.height - 1.0 - 1e-9);
    const double x = column.x[side];
    const int ix = static_cast<int>(x);  // both are >= 0
    const int iy = static_cast<int>(y);
    if (cam.mask.at<std::uint8_t>(iy, ix) == 0) continue;
    const auto fx = static_cast<float>(x - ix);
    const auto fy = static_cast<float>(y - iy);
    const auto p00 = pixel_colour<T, CN>(cam.rectified, ix, iy);
    const auto p10 = pixel_colour<T, CN>(cam.rectified, ix + 1, iy);
    const auto p01 = pixel_colour<T, CN>(cam.rectified, ix, iy + 1);
    const auto p11 = pixel_colour<T, CN>(cam.rectified, ix + 1, iy + 1);
    for (int k = 0; k < CN; ++k) {
      sample[side][k] =
          (p00[k] * (1 - fx) + p10[k] * fx) * (1 - fy) + (p01[k] * (1 - fx) + p11[k] * fx) * fy;
    }
    seen[side] = true;
  }
  return static_cast<int>(seen[0]) + static_cast<int>(seen[1]);
}

// The point at infinity of `column` at `row` in cameras i and j: blended by (1 - t, t), or from
// the nearer camera alone (the other one when the nearer does not see it). Returns how many of
// the two see it (0, 1 or 2).
template <typename T, int CN>
int OmnistereoRenderer::Impl::sample_infinity(const Pair& pair, const InfinityColumn& column,
                                              double row, bool nearest,
                                              std::array<float, CN>& colour) const {
  std::array<std::array<float, CN>, 2> sample{};
  std::array<bool, 2> seen{};
  const int count = sample_sides<T, CN>(pair, column, row, sample, seen);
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
bool OmnistereoRenderer::Impl::fill_unsupported(const Pair& pair, double omega_u, double t,
                                                const SliceRayGeometry* ray, int row,
                                                const Beside<CN>& beside,
                                                std::array<float, CN>& colour) const {
  if (beside.count == 0) return false;
  // Tuning's levels are 8-bit ones: 257 times as many for 16-bit frames.
  constexpr float kLevel = static_cast<float>(std::numeric_limits<T>::max()) / 255.0F;
  const auto agree = static_cast<float>(tuning.fill_agree_level) * kLevel * CN;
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
      beside.count == 2 && beside.nearer.depth - beside.farther.depth > depth_tolerance_rad();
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
        pair, parallax_column(pair, omega_u, t, beside.nearer.depth, ray), row, sample, seen);
    if (count == 2 && apart() <= agree) return blend();
    // At the nearer surface's edge only one camera may still see it (the other sees what is
    // beside it): its sample, where it has the nearer surface's colour (on sim16's near objects
    // at 0.125-1: best +0.24 to +0.47 dB, depth-sgbm -0.19 to +0.47, DIS within 0.03).
    if (count >= 1 && nearest_to(beside.nearer.colour)) return true;
  }
  const Neighbour<CN>& background = beside.farther;
  const int count = sample_sides<T, CN>(
      pair, parallax_column(pair, omega_u, t, background.depth, ray), row, sample, seen);
  if (count == 0) return false;
  if (count == 1) {
    colour = sample[seen[0] ? 0 : 1];
    return true;
  }
  if (apart() <= agree) return blend();
  // Nearer the background's colour than two samples may differ and still agree (twice that
  // kept more of DIS's wrong parallaxes: 0.1-0.4 dB lower for preview and balanced).
  if (nearest_to(background.colour)) return true;
  // Neither: the blend at the background's parallax is still nearer the truth than the blend at
  // infinity (on sim16's near objects, best +0.3 to +0.8 dB at 0.125-1, balanced -0.05 at 0.5
  // and +0.06 to +0.2 elsewhere).
  return blend();
}

// The second pass over a slice row, once every pair has filled its columns (by slice mapping or
// the reference alike, so that both fill the same way): each pixel without support from the
// supported pixels beside it in the row (fill_unsupported). Its label stays. Pixels out of view
// keep what the other camera sees at infinity.
template <typename T, int CN>
void OmnistereoRenderer::Impl::fill_row(std::size_t slice, int row, cv::Mat& image,
                                        const cv::Mat& support) const {
  const int width = size.width;
  const int reach = fill_reach_columns();
  const bool at_depth = trajectories_at_depth();
  const auto* support_row = support.ptr<std::uint8_t>(row);
  const auto* depth_row = slice_depth[slice].ptr<float>(row);
  T* out = image.ptr<T>(row);
  for (int x = 0; x < width; ++x) {
    // Out of view the pass gains nothing measurable (16.48 -> 16.60 dB against the truth there,
    // depth-sgbm at 0.25) and they are more than half the pixels it would visit.
    if (support_row[x] != kUnsupported) continue;
    const Beside<CN> beside = supported_beside<T, CN>(support_row, depth_row, out, width, x, reach);
    const SliceColumn& column = slice_columns[slice][static_cast<std::size_t>(x)];
    std::array<float, CN> colour{};
    if (fill_unsupported<T, CN>(pairs[static_cast<std::size_t>(column.pair)],
                                slices[slice].omega_rad, column.at_infinity.t,
                                at_depth ? &column.ray : nullptr, row, beside, colour)) {
      store<T, CN>(colour, out + static_cast<std::ptrdiff_t>(x) * CN);
    }
  }
}

// The nearest-camera baseline: each slice column from the nearer camera, aligned for infinity.
template <typename T, int CN>
void OmnistereoRenderer::Impl::nearest_pair(std::size_t slice, const Pair& pair, cv::Mat& image,
                                            cv::Mat& support) {
  const PairColumns& pc = columns[slice][static_cast<std::size_t>(&pair - pairs.data())];
  for (int c = pc.begin; c < pc.end; ++c) {
    int column = c % size.width;
    if (column < 0) column += size.width;
    const InfinityColumn at =
        infinity_column(pair, slices[slice].omega_rad, (c - pc.c_at_t0) / pc.columns_per_t);
    for (int y = 0; y < size.height; ++y) {
      std::array<float, CN> colour{};
      const int seen = sample_infinity<T, CN>(pair, at, y, true, colour);
      support.at<std::uint8_t>(y, column) = seen == 2 ? kSupported : kOutOfView;
      store<T, CN>(colour, image.ptr<T>(y) + static_cast<std::ptrdiff_t>(column) * CN);
    }
  }
}

void OmnistereoRenderer::Impl::report_coverage(const cv::Mat& support, CoverageBuffers& buffers,
                                               SliceCoverage& coverage) {
  cv::Mat& unsupported = buffers.unsupported;
  const int total = support.rows * support.cols;
  cv::compare(support, kOutOfView, unsupported, cv::CMP_EQ);
  coverage.out_of_view_fraction = static_cast<double>(cv::countNonZero(unsupported)) / total;
  cv::compare(support, kUnsupported, unsupported, cv::CMP_EQ);
  coverage.unsupported_fraction = static_cast<double>(cv::countNonZero(unsupported)) / total;
  coverage.unsupported_regions.clear();
  if (coverage.unsupported_fraction == 0) return;
  const int count = cv::connectedComponentsWithStats(unsupported, buffers.labels, buffers.stats,
                                                     buffers.centroids, 8);
  const cv::Mat& stats = buffers.stats;
  for (int i = 1; i < count; ++i) {
    const int area = stats.at<int>(i, cv::CC_STAT_AREA);
    if (area < kMinReportedRegionPx) continue;
    const cv::Rect box(stats.at<int>(i, cv::CC_STAT_LEFT), stats.at<int>(i, cv::CC_STAT_TOP),
                       stats.at<int>(i, cv::CC_STAT_WIDTH), stats.at<int>(i, cv::CC_STAT_HEIGHT));
    auto& regions = coverage.unsupported_regions;
    if (regions.size() < kMaxReportedRegions) {
      regions.push_back(box);
    } else if (box.area() > regions.back().area()) {
      regions.back() = box;
    } else {
      continue;
    }
    std::sort(regions.begin(), regions.end(),
              [](const cv::Rect& a, const cv::Rect& b) { return a.area() > b.area(); });
  }
}

// ---- per set ------------------------------------------------------------------------------

template <typename T, int CN>
void OmnistereoRenderer::Impl::render_typed(RenderResult& out, const RenderProgress& progress) {
  const int type = CV_MAKETYPE(cv::DataType<T>::depth, CN);
  out.slices.resize(slices.size());
  out.support.resize(slices.size());
  out.coverage.resize(slices.size());
  for (std::size_t s = 0; s < slices.size(); ++s) {
    out.slices[s].create(size.height, size.width, type);
    out.support[s].create(size.height, size.width, CV_8U);
  }
  const double done_before = uses_correspondences(settings.method) ? 0.5 : 0.1;
  if (settings.method == RenderMethod::reference) {
    for (std::size_t s = 0; s < slices.size(); ++s) {
      cv::Mat& image = out.slices[s];
      cv::Mat& support = out.support[s];
      const double share = (1 - done_before) / static_cast<double>(slices.size());
      // Every column of every pair, in blocks so that progress can be reported.
      constexpr int kBlock = 64;
      int done = 0;
      for (std::size_t p = 0; p < pairs.size(); ++p) {
        const PairColumns& pc = columns[s][p];
        for (int b = pc.begin; b < pc.end; b += kBlock) {
          const int count = std::min(kBlock, pc.end - b);
          pool.run(count, [&](int i, unsigned worker) {
            reference_column<T, CN>(s, p, b + i, workers[worker], image, support);
          });
          done += count;
          if (progress) {
            progress("slice", done_before + share * (static_cast<double>(s) +
                                                     static_cast<double>(done) / size.width));
          }
        }
      }
    }
  } else {
    // Every pair of every slice in one run: pairs fill disjoint columns, slices other images.
    const auto pair_count = static_cast<int>(pairs.size());
    pool.run(static_cast<int>(slices.size()) * pair_count, [&](int task, unsigned worker) {
      const auto s = static_cast<std::size_t>(task / pair_count);
      const Pair& pair = pairs[static_cast<std::size_t>(task % pair_count)];
      if (settings.method == RenderMethod::nearest_camera) {
        nearest_pair<T, CN>(s, pair, out.slices[s], out.support[s]);
      } else {
        slice_pair<T, CN>(s, pair, workers[worker], out.slices[s], out.support[s]);
      }
    });
    if (progress) progress("slice", 0.95);
  }
  // A slice a task: its second pass, then its coverage (one round of the pool: a round costs
  // about 0.4 ms of wake-ups here, a tenth of preview's slice stage at 0.25).
  const bool fill = settings.method != RenderMethod::nearest_camera;
  pool.run(static_cast<int>(slices.size()), [&](int task, unsigned /*worker*/) {
    const auto s = static_cast<std::size_t>(task);
    if (fill) {
      for (int y = 0; y < size.height; ++y) fill_row<T, CN>(s, y, out.slices[s], out.support[s]);
    }
    report_coverage(out.support[s], coverage_buffers[s], out.coverage[s]);
  });
}

Result<void> OmnistereoRenderer::Impl::render(std::span<const cv::Mat> frames, RenderResult& out,
                                              const RenderProgress& progress) {
  const auto start = Clock::now();
  if (frames.size() != cameras.size()) {
    return fail("frames", fmt::format("got {} frames for the {} cameras of rig '{}'", frames.size(),
                                      cameras.size(), rig.name));
  }
  const int type = frames[0].type();
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const cv::Mat& f = frames[i];
    const Intrinsics& k = rig.cameras[i].intrinsics;
    if (f.cols != k.width || f.rows != k.height) {
      return fail(rig.cameras[i].id,
                  fmt::format("frame is {}x{}, the camera's intrinsics say {}x{}", f.cols, f.rows,
                              k.width, k.height));
    }
    if (f.type() != type) {
      return fail(
          rig.cameras[i].id,
          fmt::format("frame type {} differs from {}'s ({}): all frames must be of one type",
                      cv::typeToString(f.type()), rig.cameras[0].id, cv::typeToString(type)));
    }
  }
  const int depth = CV_MAT_DEPTH(type);
  const int channels = CV_MAT_CN(type);
  if ((depth != CV_8U && depth != CV_16U) || (channels != 1 && channels != 3)) {
    return fail(rig.cameras[0].id, fmt::format("frames of type {} are not supported: 8- or "
                                               "16-bit, grey or 3-channel colour",
                                               cv::typeToString(type)));
  }

  // Rectify, and the 8-bit grey images the flow works on.
  const bool need_gray = settings.method != RenderMethod::nearest_camera &&
                         settings.method != RenderMethod::homography_only;
  std::array<Error, 1> first_error;
  std::atomic<bool> failed{false};
  pool.run(static_cast<int>(cameras.size()), [&](int i, unsigned worker) {
    CameraState& c = cameras[i];
    auto ok = rectify(c.map, frames[i], c.rectified, workers[worker].scratch);
    if (!ok && !failed.exchange(true)) first_error[0] = ok.error();
    if (!ok || !need_gray) return;
    const cv::Mat* src = &c.rectified;
    cv::Mat& scratch = workers[worker].scratch;
    if (channels == 3) {
      cv::cvtColor(c.rectified, scratch, cv::COLOR_BGR2GRAY);
      src = &scratch;
    }
    if (depth == CV_16U) {
      src->convertTo(c.gray, CV_8U, 1.0 / 257);
    } else {
      src->copyTo(c.gray);
    }
  });
  if (failed) return tl::unexpected(first_error[0]);
  out.timings.rectify_ms = ms_since(start);
  if (progress) progress("rectify", 0.1);

  const auto flow_start = Clock::now();
  out.flow_usage = {};
  if (uses_correspondences(settings.method)) {
    // A pair's two directions one after the other, then their check and phi while both are in
    // cache.
    const bool check = settings.method != RenderMethod::homography_only;
    pool.run(static_cast<int>(pairs.size()), [&](int p, unsigned worker) {
      Direction& forward = directions[pairs[p].forward];
      Direction& backward = directions[pairs[p].backward];
      for (Direction* d : {&forward, &backward}) {
        auto ok = correspond(*d, workers[worker]);
        if (!ok) {
          if (!failed.exchange(true)) first_error[0] = ok.error();
          return;
        }
      }
      finish_direction(forward, check ? &backward : nullptr);
      finish_direction(backward, check ? &forward : nullptr);
    });
    if (failed) return tl::unexpected(first_error[0]);
    std::size_t strip = 0;
    std::size_t flowed = 0;
    std::size_t skipped = 0;
    for (const Direction& d : directions) {
      strip += d.stats.strip_px;
      flowed += d.stats.flowed_px;
      skipped += d.stats.skipped_px;
    }
    const double all = 2.0 * static_cast<double>(cameras.size()) * ideal.width * ideal.height;
    out.flow_usage.strip_fraction = static_cast<double>(strip) / all;
    out.flow_usage.flowed_fraction = static_cast<double>(flowed) / all;
    out.flow_usage.skipped_fraction =
        strip > 0 ? static_cast<double>(skipped) / static_cast<double>(strip) : 0;
  }
  out.timings.flow_ms = ms_since(flow_start);
  if (progress) progress("flow", uses_correspondences(settings.method) ? 0.5 : 0.1);

  const auto slice_start = Clock::now();
  if (depth == CV_8U) {
    if (channels == 1) render_typed<std::uint8_t, 1>(out, progress);
    if (channels == 3) render_typed<std::uint8_t, 3>(out, progress);
  } else {
    if (channels == 1) render_typed<std::uint16_t, 1>(out, progress);
    if (channels == 3) render_typed<std::uint16_t, 3>(out, progress);
  }
  out.timings.slice_ms = ms_since(slice_start);
  out.timings.total_ms = ms_since(start);
  return {};
}

// ---- the public class -------------------------------------------------------------------

Result<std::unique_ptr<OmnistereoRenderer>> OmnistereoRenderer::create(
    const config::Rig& rig, const RenderSettings& settings) {
  const unsigned threads =
      settings.threads > 0 ? settings.threads : std::max(1U, std::thread::hardware_concurrency());
  auto impl = std::make_unique<Impl>(rig, settings, threads);
  auto ok = impl->set_up();
  if (!ok) return tl::unexpected(ok.error());
  return std::unique_ptr<OmnistereoRenderer>(new OmnistereoRenderer(std::move(impl)));
}

OmnistereoRenderer::OmnistereoRenderer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
OmnistereoRenderer::~OmnistereoRenderer() = default;

Result<void> OmnistereoRenderer::render(std::span<const cv::Mat> frames, RenderResult& out,
                                        const RenderProgress& progress) {
  return impl_->render(frames, out, progress);
}

const std::vector<SliceInfo>& OmnistereoRenderer::slices() const {
  return impl_->slices;
}
const Intrinsics& OmnistereoRenderer::ideal() const {
  return impl_->ideal;
}
SliceSize OmnistereoRenderer::slice_size() const {
  return impl_->size;
}
double OmnistereoRenderer::eye_angle_rad() const {
  return impl_->eye;
}
const RenderSettings& OmnistereoRenderer::settings() const {
  return impl_->settings;
}

}  // namespace omnicap::pipeline
