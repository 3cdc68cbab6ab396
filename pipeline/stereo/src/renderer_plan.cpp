// RenderPlan (renderer_plan.h): the slices, pairs, directions, strips, column and angle tables
// of the omnistereo renderer.

#include "renderer_plan.h"

#include <algorithm>
#include <cmath>
#include <tuple>

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>

#include "omnicap/core/coverage.h"

namespace omnicap::pipeline::detail {
namespace {

constexpr double kHalfPiLimit = kPi / 2 - 1e-3;

// Columns on each side of a strip that the flow sees but does not report: without them the
// fast presets lose accuracy near the strip's edges, where with 16 they are as accurate as flow
// on whole images (bench_omnistereo --scene indoor --presets preview --scales 0.25).
constexpr int kFlowContextPx = 16;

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

}  // namespace

Result<void> RenderPlan::set_up() {
  if (auto ok = set_up_slices(); !ok) return ok;
  if (auto ok = set_up_cameras(); !ok) return ok;
  set_up_pairs();
  set_up_column_tables();
  set_up_slice_columns();
  return set_up_strips();
}

// The working-scale ideal camera, the eye angle, and the slices: left, right, then the
// head-motion slices.
Result<void> RenderPlan::set_up_slices() {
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
  return {};
}

Result<void> RenderPlan::set_up_cameras() {
  const auto n = static_cast<int>(rig.cameras.size());
  cameras.resize(n);
  // The maps with the largest margin first; then every camera keeps what the one that sees
  // furthest beyond the ideal view uses.
  const int most = static_cast<int>(std::ceil(kMaxMarginFraction * ideal.height));
  margin_rows = 0;
  for (int i = 0; i < n; ++i) {
    auto map = make_rectify_map(rig, static_cast<std::size_t>(i), settings.scale, most);
    if (!map) return tl::unexpected(map.error());
    CameraPlan& c = cameras[i];
    c.alpha = deg_to_rad(rig.cameras[i].alpha_deg);
    c.off_ring = ring_offset(rig, static_cast<std::size_t>(i));
    c.map = std::move(*map);
    margin_rows = std::max(margin_rows, used_margin_rows(c.map));
  }
  for (CameraPlan& c : cameras) {
    c.map = with_margin_rows(c.map, margin_rows);
    // Where the camera sees: its rectified image of an all-white frame.
    const cv::Mat white(c.map.input.height, c.map.input.width, CV_8U, cv::Scalar(255));
    cv::Mat scratch;
    auto ok = rectify(c.map, white, c.mask_with_margins, scratch);
    if (!ok) return tl::unexpected(ok.error());
    cv::threshold(c.mask_with_margins, c.mask_with_margins, 254, 255, cv::THRESH_BINARY);
    c.mask = c.mask_with_margins.rowRange(margin_rows, margin_rows + ideal.height);
  }
  return {};
}

void RenderPlan::set_up_pairs() {
  const auto n = static_cast<int>(cameras.size());
  for (int i = 0; i < n; ++i) {
    NeighbourPair p;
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
}

void RenderPlan::set_up_column_tables() {
  // tan over the camera's view and a little beyond, a quarter pixel apart (column_in_cameras).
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
}

// Which pair supplies each slice column, and where infinity falls in its cameras there.
void RenderPlan::set_up_slice_columns() {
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
  for (std::size_t s = 0; s < slices.size(); ++s) {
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
}

// The columns [x0, x1) of direction d's source camera whose pixels can cross a slice at an
// omega in [lo, hi]. A pixel crosses omega_u if omega_u lies between where it is in camera i and
// where it is in camera j, which differ by dalpha plus the parallax of its depth. The parallax
// allowed for is that of a point at twice the pair's minimum visible depth: nearer content
// inside the strip is still found; beyond it, it is reported as unsupported.
std::pair<int, int> RenderPlan::strip_columns(const Direction& d, double lo, double hi) const {
  const NeighbourPair& p = pairs[d.pair];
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

Result<void> RenderPlan::set_up_strips() {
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
    // The flow's window is the strip and kFlowContextPx on each side.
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

int RenderPlan::fill_reach_columns() const {
  return std::max(
      1, static_cast<int>(std::lround(deg_to_rad(tuning.fill_reach_deg) * size.width / kTwoPi)));
}

ColumnInCameras RenderPlan::column_in_cameras(const NeighbourPair& pair, double omega_u, double t,
                                              double parallax, const SliceRayGeometry* ray) const {
  ColumnInCameras c;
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

}  // namespace omnicap::pipeline::detail
