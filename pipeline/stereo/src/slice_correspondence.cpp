// The renderer's correspondence stage and its forward-backward check (slice_correspondence.h).

#include "slice_correspondence.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>

#include "omnicap/pipeline/lanes.h"
#include "render_pixels.h"

namespace omnicap::pipeline::detail {
namespace {

// The per-pixel arithmetic's float / F4 helpers.
using namespace lanes;

// How many times smaller `balanced` and `best` match their stereo (SgbmOptions::downscale):
//  - best: at most about 512 px wide. Wider, SGBM loses near objects it finds at 512 px; at
//    512 px and below the full size is the better.
//  - balanced: half size, or best's where that is smaller, never below 128 px. So it is about as
//    fast as DIS medium and far better on near objects; smaller is no faster at scale 1 (the
//    flow stage is then mostly the full-size work after the stereo) and loses near objects.
// bench_omnistereo --scene indoor --presets balanced,best --scales 0.125,0.25,0.5,1 (time and
// PSNR on near objects; the figures are in bench/history.md).
int stereo_downscale(FlowPreset quality, int width) {
  int factor = std::max(1, (width + 256) / 512);
  if (quality == FlowPreset::balanced) factor = std::max(factor, 2);
  while (factor > 1 && width / factor < 128) --factor;
  return std::min(factor, 8);
}

// The matches balanced and best start from: the depth from stereo matching, asked only for the
// strip's window and the rows that need flow.
struct StereoMatches final : InitialCorrespondence {
  StereoMatches(CorrespondenceSolvers& s, const CameraPlan& a, const CameraPlan& b,
                const CameraImages& a_images, const CameraImages& b_images, const Intrinsics& k,
                double radius, cv::Range window)
      : solvers(s),
        from(a),
        to(b),
        from_images(a_images),
        to_images(b_images),
        ideal(k),
        radius_m(radius),
        columns(window) {}
  Result<const cv::Mat*> for_rows(cv::Range rows) override {
    auto ok = solvers.sgbm.compute(from_images.gray, to_images.gray, ideal, radius_m, from.alpha,
                                   to.alpha, solvers.full_corr, columns, rows);
    if (!ok) return tl::unexpected(ok.error());
    return &solvers.full_corr;
  }
  CorrespondenceSolvers& solvers;
  const CameraPlan& from;
  const CameraPlan& to;
  const CameraImages& from_images;
  const CameraImages& to_images;
  const Intrinsics& ideal;
  double radius_m;
  cv::Range columns;
};

// The match's phi-space coordinates, and validity: both cameras see it and, with `reverse`
// (the pair's other direction, whose correspondences are done too), the forward-backward check
// p -> q (this direction) -> p' (the other) comes back to p. Matches whose q falls outside the
// other direction's strip are left unchecked. One pass over the strip, the check and phi only
// where the match is still valid: faster than the check and this as two passes, and than four
// pixels at a time, whose gathers from the masks, the other direction and the column table cost
// more than they save (bench_omnistereo --presets preview --scales 0.25, the flow stage's time).
void finish_direction(const RenderPlan& plan, const Direction& d, DirectionMatches& m,
                      const Direction* reverse, const DirectionMatches* reverse_matches) {
  const int rows = plan.ideal.height;
  const int strip_x0 = d.x0;
  const int width = d.x1 - strip_x0;
  const cv::Mat& from_mask = plan.cameras[d.from].mask;
  const cv::Mat& to_mask = plan.cameras[d.to].mask;
  m.phi_to.create(rows, width, CV_32FC4);
  m.valid.create(rows, width, CV_8U);
  // In locals: the stores through `ok` could alias the members for the compiler.
  const auto cy = static_cast<float>(plan.ideal.cy);
  const int last = plan.ideal.width - 1;
  const auto last_f = static_cast<float>(last);
  const auto columns_f = static_cast<float>(last + 1);
  const auto rows_f = static_cast<float>(rows);
  const std::uint8_t* to_seen = to_mask.data;
  const auto to_step = static_cast<int>(to_mask.step[0]);
  const float* angles = plan.column_angles.data();  // (omega, cos, sin, 0) per column
  const float limit2 = static_cast<float>(plan.tuning.consistency_px * plan.tuning.consistency_px);
  const bool check = reverse != nullptr;
  const float* r_corr = check ? reverse_matches->corr.ptr<float>() : nullptr;
  const int r_step = check ? static_cast<int>(reverse_matches->corr.step1()) : 0;
  const float r_x0 = check ? static_cast<float>(reverse->x0) : 0;
  const int r_width = check ? reverse->x1 - reverse->x0 : 0;

  for (int y = 0; y < rows; ++y) {
    const auto* q = m.corr.ptr<float>(y);  // x, y interleaved
    auto* phi = m.phi_to.ptr<float>(y);
    auto* ok = m.valid.ptr<std::uint8_t>(y);
    const auto* seen = from_mask.ptr<std::uint8_t>(y) + strip_x0;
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
            const float ex = bx - static_cast<float>(strip_x0 + x);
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

}  // namespace

SgbmOptions stereo_options(const RenderSettings& settings, int ideal_width) {
  SgbmOptions stereo;
  // The depth baseline matches at full size, as depth pipelines do; the presets as measured best.
  if (settings.method != RenderMethod::depth_sgbm) {
    stereo.downscale = stereo_downscale(settings.quality, ideal_width);
  }
  return stereo;
}

Result<void> correspond(const RenderPlan& plan, const Direction& d,
                        std::span<const CameraImages> images, CorrespondenceSolvers& solvers,
                        DirectionMatches& out, const FlowReuse& reuse) {
  const CameraPlan& from = plan.cameras[d.from];
  const CameraPlan& to = plan.cameras[d.to];
  const CameraImages& from_images = images[static_cast<std::size_t>(d.from)];
  const CameraImages& to_images = images[static_cast<std::size_t>(d.to)];
  const RenderSettings& settings = plan.settings;
  const Intrinsics& ideal = plan.ideal;
  const int rows = ideal.height;
  const int width = d.x1 - d.x0;
  out.stats = {};
  out.stats.strip_px = static_cast<std::size_t>(width) * rows;
  switch (settings.method) {
    case RenderMethod::slice_mapping:
    case RenderMethod::reference: {
      FlowSkip skip;
      skip.enabled = settings.skip_agreeing_flow;
      skip.tile_px = std::max(4, static_cast<int>(std::lround(32 * settings.scale)));
      // `balanced` and `best`: the depth from stereo matching, its edges repaired, and for
      // `best` the starting point of the variational refinement (Eq. 10 is not convex: it needs
      // a good initialization, Sec. 4.2), which keeps the flow free to leave the epipolar
      // lines. DIS alone (preview) loses small near objects (bench_omnistereo --scene indoor,
      // PSNR on near objects).
      StereoMatches stereo(solvers, from, to, from_images, to_images, ideal, plan.rig.radius_m,
                           cv::Range(d.alignment.window_x0, d.alignment.window_x1));
      InitialCorrespondence* initial = settings.quality == FlowPreset::preview ? nullptr : &stereo;
      auto strip = solvers.flow.compute_strip(from_images.gray, to_images.gray, d.alignment, skip,
                                              out.corr, initial, reuse);
      if (!strip) return tl::unexpected(strip.error());
      out.stats = *strip;
      break;
    }
    case RenderMethod::homography_only: {
      const std::array<float, 9>& h = d.alignment.to_from_inverse;
      out.corr.create(rows, width, CV_32FC2);
      for (int y = 0; y < rows; ++y) {
        auto* o = out.corr.ptr<cv::Vec2f>(y);
        for (int x = 0; x < width; ++x) {
          o[x] = apply_homography(h, static_cast<float>(d.x0 + x), static_cast<float>(y));
        }
      }
      break;
    }
    case RenderMethod::depth_sgbm: {
      // SGBM needs the whole rectified pair; the strip is cut from its result. Where it found
      // no depth the correspondence is the homography's, as depth-based pipelines fall back.
      auto ok =
          solvers.sgbm.compute(from_images.gray, to_images.gray, ideal, plan.rig.radius_m,
                               from.alpha, to.alpha, solvers.full_corr, cv::Range(d.x0, d.x1));
      if (!ok) return tl::unexpected(ok.error());
      solvers.full_corr.colRange(d.x0, d.x1).copyTo(out.corr);
      out.stats.flowed_px = out.stats.strip_px;
      break;
    }
    case RenderMethod::nearest_camera:
      break;
  }
  return {};
}

void finish_pair(const RenderPlan& plan, const NeighbourPair& pair, bool check,
                 std::span<DirectionMatches> matches) {
  const Direction& forward = plan.directions[static_cast<std::size_t>(pair.forward)];
  const Direction& backward = plan.directions[static_cast<std::size_t>(pair.backward)];
  DirectionMatches& forward_matches = matches[static_cast<std::size_t>(pair.forward)];
  DirectionMatches& backward_matches = matches[static_cast<std::size_t>(pair.backward)];
  finish_direction(plan, forward, forward_matches, check ? &backward : nullptr,
                   check ? &backward_matches : nullptr);
  finish_direction(plan, backward, backward_matches, check ? &forward : nullptr,
                   check ? &forward_matches : nullptr);
}

FlowUsage flow_usage(const RenderPlan& plan, std::span<const DirectionMatches> matches) {
  std::size_t strip = 0;
  std::size_t flowed = 0;
  std::size_t skipped = 0;
  std::size_t reused = 0;
  for (const DirectionMatches& m : matches) {
    strip += m.stats.strip_px;
    flowed += m.stats.flowed_px;
    skipped += m.stats.skipped_px;
    reused += m.stats.reused_px;
  }
  const double all =
      2.0 * static_cast<double>(plan.cameras.size()) * plan.ideal.width * plan.ideal.height;
  FlowUsage usage;
  usage.strip_fraction = static_cast<double>(strip) / all;
  usage.flowed_fraction = static_cast<double>(flowed) / all;
  usage.skipped_fraction =
      strip > 0 ? static_cast<double>(skipped) / static_cast<double>(strip) : 0;
  usage.reused_fraction = strip > 0 ? static_cast<double>(reused) / static_cast<double>(strip) : 0;
  return usage;
}

}  // namespace omnicap::pipeline::detail
