// The renderer's slice rasterizer and its reference mode (slice_rasterizer.h).

#include "slice_rasterizer.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <type_traits>

#include "camera_samples.h"
#include "omnicap/pipeline/lanes.h"
#include "render_pixels.h"

namespace omnicap::pipeline::detail {
namespace {

// The per-vertex arithmetic's float / F4 helpers.
using namespace lanes;

// The label of a pixel nothing reached, by how many of its pair's cameras see its direction at
// infinity: both (unsupported: the fill's), one (out of view), none (the fill's too, for what a
// camera sees of it nearer than infinity).
std::uint8_t out_of_support_label(int seen) {
  return seen == 2 ? kUnsupported : (seen == 1 ? kOutOfView : kSeenByNeither);
}

// Accumulator of one output pixel: weighted colour, weight, and the parallax of what it holds.
template <int CN>
struct PixelAccumulator {
  std::array<float, CN> sum{};
  float weight = 0;
  float parallax = -1;
};

// RasterScratch::accumulators holds this many floats per pixel: enough for every channel count.
constexpr int kMaxChannels = 3;
constexpr std::size_t kAccumulatorFloats = kMaxChannels + 2;
static_assert(sizeof(PixelAccumulator<kMaxChannels>) == kAccumulatorFloats * sizeof(float));

struct RasterLimits {
  int width = 0;  // accumulators per row
  int height = 0;
  float tear = 0;        // parallax spread that tears a triangle
  float max_extent = 0;  // largest width or height of a triangle kept
  float parallax_tolerance = 0;
  float min_weight = 0;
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

// Adds one weighted colour to an accumulator with the z-test: clearly nearer content (larger
// parallax) replaces what it holds, clearly farther content is hidden, the rest is blended.
template <int CN>
inline void deposit(PixelAccumulator<CN>& cell, const std::array<float, CN>& colour, float weight,
                    float parallax, float tolerance) {
  if (parallax > cell.parallax + tolerance) {
    cell.sum.fill(0);
    cell.weight = 0;
    cell.parallax = parallax;
  } else if (parallax < cell.parallax - tolerance) {
    return;
  } else {
    cell.parallax = std::max(cell.parallax, parallax);
  }
  for (int c = 0; c < CN; ++c) cell.sum[c] += weight * colour[c];
  cell.weight += weight;
}

// Rasterizes the quad of source pixels (sx, sy) .. (sx + 1, sy + 1), whose corners have landed
// at v00 .. v11 with colours c00 .. c11 (CN floats each), into `cells` as two triangles,
// (v00, v10, v11) and (v00, v11, v01): every cell centre inside gets the barycentric blend of
// the corners' colours, weights and parallaxes. Most quads cover zero or one cell (counted on
// sim16 at scale 0.25: bench/history.md), so the bounding box is tested first, and the two
// triangles share their corner v00 and the diagonal's edge function, which is computed once per
// cell. A triangle's barycentric coordinates are divided out only for a cell it holds.
template <int CN>
[[gnu::always_inline]] inline void raster_quad(const Vertex& v00, const Vertex& v10,
                                               const Vertex& v01, const Vertex& v11,
                                               const float* c00, const float* c10, const float* c01,
                                               const float* c11, const RasterLimits& lim,
                                               PixelAccumulator<CN>* cells) {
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
  auto blend_into = [&](PixelAccumulator<CN>& cell, const Vertex& a, const Vertex& b,
                        const Vertex& c, const float* ca, const float* cb, const float* cc,
                        float l0, float l1, float l2) {
    const float weight = l0 * a.w + l1 * b.w + l2 * c.w;
    if (weight < lim.min_weight) return;
    std::array<float, CN> blend;
    for (int k = 0; k < CN; ++k) blend[k] = l0 * ca[k] + l1 * cb[k] + l2 * cc[k];
    deposit<CN>(cell, blend, weight, l0 * a.d + l1 * b.d + l2 * c.d, lim.parallax_tolerance);
  };
  for (int y = y0; y <= y1; ++y) {
    const float py = static_cast<float>(y) - v00.y;
    PixelAccumulator<CN>* row = cells + static_cast<std::size_t>(y) * lim.width;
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

// A quad's deposit into one cell (cell >= 0: barycentric coordinates, weight and parallax in
// the triangle `upper` says), or a quad over more cells (cell < 0), waiting in raster_row.
struct PendingDeposit {
  int quad;
  int cell;
  int upper;
  float b0, b1, b2, weight, parallax;
};

// Quads x .. x + 3 between two rows of vertices (raster_row), four at a time with raster_quad's
// arithmetic in its order (so the same bits): the tests that reject a quad, and for the quads
// whose bounding box holds one cell centre (nearly all that reach a cell) the edge functions of
// that cell. Writes a PendingDeposit for each of the four lanes at `queue` and returns how many of
// them have work: the lanes with work come first, in lane order.
[[gnu::always_inline]] inline int queue_four_quads(const VertexRow& top, const VertexRow& bottom,
                                                   int x, const RasterLimits& lim,
                                                   PendingDeposit* queue) {
  const F4 zero = splat4(0), one = splat4(1);
  const F4 width = splat4(static_cast<float>(lim.width));
  const F4 height = splat4(static_cast<float>(lim.height));
  const I4 ok00 = load4(&top.ok[x]), ok10 = load4(&top.ok[x + 1]);
  const I4 ok01 = load4(&bottom.ok[x]), ok11 = load4(&bottom.ok[x + 1]);
  I4 live = ok00 & ok11 & (ok10 | ok01);
  if (!any4(live)) return 0;
  const F4 t00 = load4(&top.t[x]), t10 = load4(&top.t[x + 1]);
  const F4 t01 = load4(&bottom.t[x]), t11 = load4(&bottom.t[x + 1]);
  const I4 outside_t = ((t00 < zero) & (t10 < zero) & (t01 < zero) & (t11 < zero)) |
                       ((t00 > one) & (t10 > one) & (t01 > one) & (t11 > one));
  live &= ~(ok00 & ok10 & ok01 & ok11 & outside_t);
  if (!any4(live)) return 0;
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
  if (!any4(live)) return 0;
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
  const I4 in_upper = single & upper & (u0 >= upper_edge) & (u1 >= upper_edge) & (u2 >= upper_edge);
  const F4 l1 = (px * ey - py * ex) * lower_sign;
  const F4 l2 = -diagonal * lower_sign;
  const F4 l0 = lower_area - l1 - l2;
  const I4 in_lower =
      single & ~in_upper & lower & (l0 >= lower_edge) & (l1 >= lower_edge) & (l2 >= lower_edge);
  const I4 multi = live & ~single;
  const I4 hit = in_upper | in_lower;
  if (!any4(hit | multi)) return 0;
  // The hit triangle's barycentric coordinates, weight and parallax, lane by lane as
  // blend_into computes them. Corners: upper (v00, v10, v11), lower (v00, v11, v01).
  const F4 inv = one / select4(in_upper, upper_area, select4(in_lower, lower_area, one));
  const F4 b0 = select4(in_upper, u0, l0) * inv;
  const F4 b1 = select4(in_upper, u1, l1) * inv;
  const F4 b2 = select4(in_upper, u2, l2) * inv;
  const F4 w00 = load4(&top.w[x]), w10 = load4(&top.w[x + 1]);
  const F4 w01 = load4(&bottom.w[x]), w11 = load4(&bottom.w[x + 1]);
  const F4 weight = b0 * w00 + b1 * select4(in_upper, w10, w11) + b2 * select4(in_upper, w11, w01);
  const F4 parallax =
      b0 * d00 + b1 * select4(in_upper, d10, d11) + b2 * select4(in_upper, d11, d01);
  const I4 deposits = hit & (weight >= splat4(lim.min_weight));
  // Queued in lane order, without a branch per lane: every lane is written, the count moves
  // on only for those with work.
  const int work_bits = lane_bits(deposits | multi);
  const int multi_bits = lane_bits(multi);
  const I4 cell_index = y0 * lim.width + x0;
  int queued = 0;
  for (int lane = 0; lane < 4; ++lane) {
    PendingDeposit& p = queue[queued];
    p.quad = x + lane;
    p.cell = (multi_bits >> lane & 1) != 0 ? -1 : cell_index[lane];
    p.upper = in_upper[lane] != 0 ? 1 : 0;
    p.b0 = b0[lane];
    p.b1 = b1[lane];
    p.b2 = b2[lane];
    p.weight = weight[lane];
    p.parallax = parallax[lane];
    queued += work_bits >> lane & 1;
  }
  return queued;
}

// The quads between two rows of vertices (quad x has corners top x, x + 1 and bottom x, x + 1),
// as raster_quad does them one by one, with the same arithmetic in the same order (so the same
// bits): four at a time by queue_four_quads; a lane's deposit, and quads over more cells, stay
// scalar.
template <int CN>
void raster_row(const VertexRow& top, const VertexRow& bottom, const float* top_colour,
                const float* bottom_colour, int quads, const RasterLimits& lim,
                PixelAccumulator<CN>* cells) {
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
  // triangle a lane hit (bench_omnistereo --presets preview --scales 0.25, the slice stage).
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
      deposit<CN>(cells[p.cell], blend, p.weight, p.parallax, lim.parallax_tolerance);
    }
    queued = 0;
  };
  int x = 0;
  for (; x + 4 < quads + 1; x += 4) {  // lanes x .. x + 3 read vertices up to x + 4
    queued += queue_four_quads(top, bottom, x, lim, queue.data() + queued);
    if (queued > kQueue - 4) flush();
  }
  flush();
  for (; x < quads; ++x) scalar(x);
}

RasterLimits raster_limits(const RenderPlan& plan, int width, int height) {
  return {width,
          height,
          static_cast<float>(plan.tuning.tear_px * plan.pixel_angle()),
          static_cast<float>(plan.tuning.max_triangle_px),
          plan.parallax_tolerance_rad(),
          static_cast<float>(plan.tuning.min_weight)};
}

// Warps the pixel grid of direction `di`'s columns [x0, x1) and rasterizes it into `cells`. Each
// vertex gets its phi-space ends (Eq. 8-9: where it is at t = 0 and t = 1), its parallax and
// whether its match may be used (and its parallax above `min_parallax`); `place(ends, point,
// vertex)` then says where it lands and with what time and weight.
template <typename T, int CN, typename Place>
void rasterize(const RasterInputs& in, int di, int x0, int x1, float min_parallax,
               const RasterLimits& lim, PixelAccumulator<CN>* cells, RasterScratch& scratch,
               Place&& place) {
  const RenderPlan& plan = in.plan;
  const Direction& d = plan.directions[static_cast<std::size_t>(di)];
  const DirectionMatches& m = in.matches[static_cast<std::size_t>(di)];
  const cv::Mat& src = in.images[static_cast<std::size_t>(d.from)].rectified;
  const int sw = x1 - x0;
  const int skip = x0 - d.x0;
  const auto cy = static_cast<float>(plan.ideal.cy);
  const bool at_depth = plan.trajectories_at_depth();
  const NeighbourPair& pair = plan.pairs[static_cast<std::size_t>(d.pair)];
  const RingPair rp = ring_pair(pair.dalpha, d.forward, plan.cameras[d.from].off_ring,
                                plan.cameras[d.to].off_ring, plan.ideal.fy);
  const float* omega_of_column = plan.omega_of_column.data();
  const float* cos_of_column = plan.cos_of_column.data();
  const float* sin_of_column = plan.sin_of_column.data();
  auto make_row = [&](int y, VertexRow& out, std::vector<float>& colours) {
    const float* phi = m.phi_to.ptr<float>(y) + 4 * static_cast<std::ptrdiff_t>(skip);
    const auto* ok = m.valid.ptr<std::uint8_t>(y) + skip;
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
      auto usable = both(seen, parallax > min_parallax);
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
  make_row(0, scratch.rows[0], scratch.colours[0]);
  for (int y = 0; y + 1 < plan.ideal.height; ++y) {
    make_row(y + 1, scratch.rows[(y + 1) % 2], scratch.colours[(y + 1) % 2]);
    raster_row<CN>(scratch.rows[y % 2], scratch.rows[(y + 1) % 2], scratch.colours[y % 2].data(),
                   scratch.colours[(y + 1) % 2].data(), sw - 1, lim, cells);
  }
}

}  // namespace

RasterScratch::RasterScratch(const RenderPlan& plan) {
  const Intrinsics& ideal = plan.ideal;
  const std::size_t pixels =
      plan.settings.method == RenderMethod::reference
          ? static_cast<std::size_t>(ideal.width) * ideal.height
          : static_cast<std::size_t>(plan.max_pair_columns) * plan.size.height;
  accumulators.resize(pixels * kAccumulatorFloats);
  for (auto& r : rows) r.resize(ideal.width);
  for (auto& c : colours) c.resize(static_cast<std::size_t>(ideal.width) * kMaxChannels);
}

template <typename T, int CN>
void slice_pair(const RasterInputs& in, std::size_t slice, const NeighbourPair& pair,
                RasterScratch& scratch, const SliceTarget& out) {
  const RenderPlan& plan = in.plan;
  const SliceSize& size = plan.size;
  const PairColumns& pc = plan.columns[slice][static_cast<std::size_t>(&pair - plan.pairs.data())];
  const int width = pc.end - pc.begin;
  if (width <= 0) return;
  const int rows = size.height;
  auto* cells = reinterpret_cast<PixelAccumulator<CN>*>(scratch.accumulators.data());
  std::fill(cells, cells + static_cast<std::size_t>(width) * rows, PixelAccumulator<CN>{});
  const auto omega_u = static_cast<float>(plan.slices[slice].omega_rad);
  const RasterLimits lim = raster_limits(plan, width, rows);
  const auto cy = static_cast<float>(plan.ideal.cy);
  const float c0 = static_cast<float>(pc.c_at_t0 - pc.begin);
  const auto cpt = static_cast<float>(pc.columns_per_t);
  const auto min_parallax = static_cast<float>(0.25 * pair.dalpha);
  const bool at_depth = plan.trajectories_at_depth();
  const auto sin_u = static_cast<float>(std::sin(plan.slices[slice].omega_rad));
  const auto cos_u = static_cast<float>(std::cos(plan.slices[slice].omega_rad));
  const auto inv_dalpha = static_cast<float>(1 / pair.dalpha);

  for (const int di : {pair.forward, pair.backward}) {
    const Direction& d = plan.directions[static_cast<std::size_t>(di)];
    // Only the part of the strip that crosses this slice.
    const auto [sx0, sx1] = plan.slice_strips[slice][static_cast<std::size_t>(di)];
    rasterize<T, CN>(in, di, sx0, sx1, min_parallax, lim, cells, scratch,
                     [&](const auto& e, const auto& p, auto& v) {
                       using V = std::remove_cvref_t<decltype(e.omega_a)>;
                       const V zero{};
                       if (at_depth) {
                         const SliceTime<V> at =
                             place_in_slice(p, omega_u, sin_u, cos_u, inv_dalpha);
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

  // Row by row (the accumulators' and the image's order). Pixels without support take the point
  // at infinity here; fill_row goes over them once the slice is whole.
  int first = pc.begin % size.width;
  if (first < 0) first += size.width;
  const SliceColumn* at = plan.slice_columns[slice].data();
  for (int y = 0; y < rows; ++y) {
    const PixelAccumulator<CN>* row_cells = cells + static_cast<std::size_t>(y) * width;
    T* out_row = out.image.ptr<T>(y);
    auto* support_row = out.support.ptr<std::uint8_t>(y);
    auto* parallax_row = out.parallax.ptr<float>(y);
    int column = first;
    for (int x = 0; x < width; ++x, column = column + 1 == size.width ? 0 : column + 1) {
      const PixelAccumulator<CN>& cell = row_cells[x];
      std::array<float, CN> colour{};
      if (cell.weight > 0) {
        for (int k = 0; k < CN; ++k) colour[k] = cell.sum[k] / cell.weight;
        support_row[column] = kSupported;
        parallax_row[column] = cell.parallax;
      } else {
        const int seen =
            sample_infinity<T, CN>(plan, in.images, pair, at[column].at_infinity, y, false, colour);
        support_row[column] = out_of_support_label(seen);
      }
      store_pixel<T, CN>(colour, out_row + static_cast<std::ptrdiff_t>(column) * CN);
    }
  }
}

// Eq. 11-12 for the view at the column's ring angle, every pixel of both strips warped.
template <typename T, int CN>
void reference_column(const RasterInputs& in, std::size_t slice, std::size_t pi, int column,
                      RasterScratch& scratch, const SliceTarget& out) {
  const RenderPlan& plan = in.plan;
  const Intrinsics& ideal = plan.ideal;
  const NeighbourPair& pair = plan.pairs[pi];
  const PairColumns& pc = plan.columns[slice][pi];
  const auto t = static_cast<float>((column - pc.c_at_t0) / pc.columns_per_t);
  const int vw = ideal.width;
  const int vh = ideal.height;
  auto* cells = reinterpret_cast<PixelAccumulator<CN>*>(scratch.accumulators.data());
  std::fill(cells, cells + static_cast<std::size_t>(vw) * vh, PixelAccumulator<CN>{});
  const RasterLimits lim = raster_limits(plan, vw, vh);
  const auto cy = static_cast<float>(ideal.cy);
  const auto fx = static_cast<float>(ideal.fx);
  const auto omega_u = static_cast<float>(plan.slices[slice].omega_rad);
  const int view_u =
      std::clamp(static_cast<int>(std::lround(plan.slices[slice].column_u)), 0, vw - 1);
  const auto min_parallax = static_cast<float>(0.25 * pair.dalpha);
  const bool at_depth = plan.trajectories_at_depth();
  const auto dalpha = static_cast<float>(pair.dalpha);
  const auto cos_t = static_cast<float>(std::cos(t * pair.dalpha));
  const auto sin_t = static_cast<float>(std::sin(t * pair.dalpha));
  for (const int di : {pair.forward, pair.backward}) {
    const Direction& d = plan.directions[static_cast<std::size_t>(di)];
    const float weight = d.forward ? 1 - t : t;
    if (weight < lim.min_weight) continue;
    rasterize<T, CN>(in, di, d.x0, d.x1, min_parallax, lim, cells, scratch,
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
  const SliceSize& size = plan.size;
  int wrapped = column % size.width;
  if (wrapped < 0) wrapped += size.width;
  const ColumnInCameras& at =
      plan.slice_columns[slice][static_cast<std::size_t>(wrapped)].at_infinity;
  for (int k = 0; k < size.height; ++k) {
    const PixelAccumulator<CN>& cell = cells[static_cast<std::size_t>(k) * vw + view_u];
    std::array<float, CN> colour{};
    float total = 0;
    if (cell.weight > 0) {
      for (int c = 0; c < CN; ++c) colour[c] = cell.sum[c] / cell.weight;
      total = 1;
    }
    T* pixel = out.image.ptr<T>(k) + static_cast<std::ptrdiff_t>(wrapped) * CN;
    if (total > 1e-6F) {
      for (int c = 0; c < CN; ++c) colour[c] /= total;
      out.support.at<std::uint8_t>(k, wrapped) = kSupported;
      out.parallax.at<float>(k, wrapped) = cell.parallax;
    } else {
      const int seen = sample_infinity<T, CN>(plan, in.images, pair, at, k, false, colour);
      out.support.at<std::uint8_t>(k, wrapped) = out_of_support_label(seen);
    }
    store_pixel<T, CN>(colour, pixel);
  }
}

#define OMNICAP_INSTANTIATE_RASTER(T, CN)                                                   \
  template void slice_pair<T, CN>(const RasterInputs&, std::size_t, const NeighbourPair&,   \
                                  RasterScratch&, const SliceTarget&);                      \
  template void reference_column<T, CN>(const RasterInputs&, std::size_t, std::size_t, int, \
                                        RasterScratch&, const SliceTarget&);
OMNICAP_FOR_EACH_RENDER_PIXEL(OMNICAP_INSTANTIATE_RASTER)
#undef OMNICAP_INSTANTIATE_RASTER

}  // namespace omnicap::pipeline::detail
