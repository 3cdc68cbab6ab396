// OmnistereoRenderer (omnistereo_renderer.h): Schroers et al. Sec. 4.2, Eq. 6-12, sliced
// directly (slice mapping) or through full intermediate views (reference), and the baselines.
// This file runs a set through the stages on the plan create() made (renderer_plan.h): rectify,
// the correspondences and their check (slice_correspondence.h), the slices (slice_rasterizer.h,
// or the nearest-camera baseline), their fill (disocclusion_fill.h) and coverage
// (slice_coverage.h).

#include "omnicap/pipeline/omnistereo_renderer.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <string>
#include <thread>
#include <utility>

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>

#include "disocclusion_fill.h"
#include "omnicap/pipeline/rectify.h"
#include "omnicap/pipeline/worker_pool.h"
#include "renderer_plan.h"
#include "slice_correspondence.h"
#include "slice_coverage.h"
#include "slice_rasterizer.h"
#include "temporal_reuse.h"

namespace omnicap::pipeline {
namespace {

using Clock = std::chrono::steady_clock;

double ms_since(Clock::time_point start) {
  return std::chrono::duration<double, std::milli>(Clock::now() - start).count();
}

bool uses_correspondences(RenderMethod m) {
  return m != RenderMethod::nearest_camera;
}

// What one worker of the pool keeps between tasks and sets: its correspondence solvers, its
// rasterizer's buffers, and a scratch image for the rectification and the grey conversion.
struct RenderScratch {
  explicit RenderScratch(const detail::RenderPlan& plan)
      : correspondence(plan.settings.quality,
                       detail::stereo_options(plan.settings, plan.ideal.width)),
        raster(plan) {}
  detail::CorrespondenceSolvers correspondence;
  detail::RasterScratch raster;
  cv::Mat rectify_scratch;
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
  Impl(const config::Rig& r, const RenderSettings& s, unsigned threads)
      : plan(r, s), pool(threads, s.worker_nice) {}

  Result<void> set_up();
  Result<void> render(std::span<const cv::Mat> frames, RenderResult& out,
                      const RenderProgress& progress);
  Result<void> rectify_set(std::span<const cv::Mat> frames, int pixel_depth, int channels);
  Result<void> correspond_set();
  template <typename T, int CN>
  void slice_set(RenderResult& out, const RenderProgress& progress, bool drawn_before);

  // Temporal reuse (RenderSettings::reuse) applies to the methods that compute flow by strip.
  [[nodiscard]] bool reusing() const {
    const RenderMethod m = plan.settings.method;
    return plan.settings.reuse &&
           (m == RenderMethod::slice_mapping || m == RenderMethod::reference);
  }
  [[nodiscard]] bool reusing_pixels() const {
    return reusing() && plan.settings.reuse_pixels &&
           plan.settings.method == RenderMethod::slice_mapping;
  }

  detail::RenderPlan plan;
  std::vector<detail::CameraImages> images;  // [camera], this set's
  // [direction], this set's; with reuse, what the bands kept still holds an earlier set's.
  std::vector<detail::DirectionMatches> matches;
  std::vector<detail::CameraChange> changes;  // [camera], with reuse
  std::vector<cv::Mat> seen_per_tile;         // [camera], with reuse (temporal_reuse.h)
  std::vector<StripHistory> histories;        // [direction], with reuse
  bool forget = false;                        // forget_history() since the last set
  // With reuse_pixels: the slices as the rasterizer drew them (before the fill), [slice]; a
  // pair's columns are kept where its correspondences all were (pair_kept, this set).
  std::vector<cv::Mat> drawn_slices, drawn_support;
  std::vector<char> pair_kept;  // [pair], with reuse: both correspondences kept whole
  std::vector<char>
      pair_finished;   // [pair], with reuse: finish_pair ran on its matches as they are
  bool drawn = false;  // drawn_* hold the pixels of the last set rendered whole
  std::vector<cv::Mat> slice_parallax;  // [slice], CV_32F: the parallax of each supported pixel
  std::vector<detail::CoverageBuffers> coverage_buffers;  // [slice]
  std::vector<RenderScratch> scratch;                     // [worker of the pool]
  WorkerPool pool;
};

Result<void> OmnistereoRenderer::Impl::set_up() {
  if (auto ok = plan.set_up(); !ok) return ok;
  images.resize(plan.cameras.size());
  matches.resize(plan.directions.size());
  slice_parallax.resize(plan.slices.size());
  for (cv::Mat& parallax : slice_parallax) {
    parallax.create(plan.size.height, plan.size.width, CV_32F);
  }
  coverage_buffers.resize(plan.slices.size());
  if (reusing()) {
    changes.resize(plan.cameras.size());
    seen_per_tile.reserve(plan.cameras.size());
    for (const detail::CameraPlan& c : plan.cameras) {
      seen_per_tile.push_back(detail::seen_pixels_per_tile(c.mask));
    }
    histories.resize(plan.directions.size());
    pair_kept.assign(plan.pairs.size(), 0);
    pair_finished.assign(plan.pairs.size(), 0);
  }
  const unsigned worker_count = pool.size();
  scratch.reserve(worker_count);
  for (unsigned i = 0; i < worker_count; ++i) scratch.emplace_back(plan);
  return {};
}

// ---- per set ------------------------------------------------------------------------------

// Rectify, and the 8-bit grey images the flow works on.
Result<void> OmnistereoRenderer::Impl::rectify_set(std::span<const cv::Mat> frames, int pixel_depth,
                                                   int channels) {
  const bool need_gray = plan.settings.method != RenderMethod::nearest_camera &&
                         plan.settings.method != RenderMethod::homography_only;
  std::array<Error, 1> first_error;
  std::atomic<bool> failed{false};
  pool.run(static_cast<int>(plan.cameras.size()), [&](int i, unsigned worker) {
    const detail::CameraPlan& c = plan.cameras[i];
    detail::CameraImages& im = images[i];
    cv::Mat& rectify_scratch = scratch[worker].rectify_scratch;
    auto ok = rectify(c.map, frames[i], im.rectified_with_margins, im.shrunk);
    if (!ok && !failed.exchange(true)) first_error[0] = ok.error();
    if (!ok) return;
    // Whole rows: a continuous image, as the stages after it take.
    im.rectified =
        im.rectified_with_margins.rowRange(plan.margin_rows, plan.margin_rows + plan.ideal.height);
    if (!need_gray) return;
    const cv::Mat* src = &im.rectified;
    if (channels == 3) {
      cv::cvtColor(im.rectified, rectify_scratch, cv::COLOR_BGR2GRAY);
      src = &rectify_scratch;
    }
    if (pixel_depth == CV_16U) {
      src->convertTo(im.gray, CV_8U, 1.0 / 257);
    } else {
      src->copyTo(im.gray);
    }
    if (reusing()) detail::measure_change(im.gray, seen_per_tile[i], changes[i]);
  });
  if (failed) return tl::unexpected(first_error[0]);
  return {};
}

// A pair's two directions one after the other, then their check and phi while both are in cache.
Result<void> OmnistereoRenderer::Impl::correspond_set() {
  const bool check = plan.settings.method != RenderMethod::homography_only;
  std::array<Error, 1> first_error;
  std::atomic<bool> failed{false};
  const bool reuse = reusing();
  pool.run(static_cast<int>(plan.pairs.size()), [&](int p, unsigned worker) {
    const detail::NeighbourPair& pair = plan.pairs[p];
    const auto pi = static_cast<std::size_t>(p);
    // Until this pair is finished again: a failure below leaves its matches half renewed.
    const bool was_finished = reuse && pair_finished[pi] != 0;
    if (reuse) pair_finished[pi] = 0;
    for (const int di : {pair.forward, pair.backward}) {
      const detail::Direction& d = plan.directions[di];
      FlowReuse r;
      if (reuse) {
        const detail::CameraChange& from = changes[static_cast<std::size_t>(d.from)];
        const detail::CameraChange& to = changes[static_cast<std::size_t>(d.to)];
        r.history = &histories[static_cast<std::size_t>(di)];
        r.from_changed = &from.changed;
        r.to_changed = &to.changed;
        r.change_tile_px = detail::kChangeTilePx;
        r.reset = forget || from.whole || to.whole;
        r.warm_start = plan.settings.warm_start;
      }
      auto ok = detail::correspond(plan, d, images, scratch[worker].correspondence, matches[di], r);
      if (!ok) {
        if (!failed.exchange(true)) first_error[0] = ok.error();
        return;
      }
    }
    if (reuse) {
      const auto all_kept = [&](int di) {
        const FlowStripStats& st = matches[static_cast<std::size_t>(di)].stats;
        return st.strip_px > 0 && st.reused_px == st.strip_px;
      };
      pair_kept[pi] = all_kept(pair.forward) && all_kept(pair.backward);
    }
    // The check and phi depend on the pair's two correspondences alone: where both were kept
    // whole, what the last set made of them stands.
    if (!(was_finished && pair_kept[pi] != 0)) detail::finish_pair(plan, pair, check, matches);
    if (reuse) pair_finished[pi] = 1;
  });
  if (failed) return tl::unexpected(first_error[0]);
  return {};
}

template <typename T, int CN>
void OmnistereoRenderer::Impl::slice_set(RenderResult& out, const RenderProgress& progress,
                                         bool drawn_before) {
  const std::vector<SliceInfo>& slices = plan.slices;
  const SliceSize& size = plan.size;
  const RenderMethod method = plan.settings.method;
  const int type = CV_MAKETYPE(cv::DataType<T>::depth, CN);
  out.slices.resize(slices.size());
  out.support.resize(slices.size());
  out.coverage.resize(slices.size());
  for (std::size_t s = 0; s < slices.size(); ++s) {
    out.slices[s].create(size.height, size.width, type);
    out.support[s].create(size.height, size.width, CV_8U);
  }
  // With reuse_pixels the rasterizer draws into drawn_*, where the pairs it leaves out keep
  // the last set's pixels, and each slice is copied out before its fill.
  const bool keep_pixels = reusing_pixels();
  bool keep_before = false;
  if (keep_pixels) {
    drawn_slices.resize(slices.size());
    drawn_support.resize(slices.size());
    keep_before = drawn_before && drawn_slices[0].type() == type;
    for (std::size_t s = 0; s < slices.size(); ++s) {
      drawn_slices[s].create(size.height, size.width, type);
      drawn_support[s].create(size.height, size.width, CV_8U);
    }
  }
  const detail::RasterInputs in{plan, images, matches};
  auto target = [&](std::size_t s) {
    return detail::SliceTarget{out.slices[s], out.support[s], slice_parallax[s]};
  };
  auto draw_target = [&](std::size_t s) {
    return keep_pixels ? detail::SliceTarget{drawn_slices[s], drawn_support[s], slice_parallax[s]}
                       : target(s);
  };
  auto kept = [&](std::size_t pair) { return keep_before && pair_kept[pair] != 0; };
  const double done_before = uses_correspondences(method) ? 0.5 : 0.1;
  if (method == RenderMethod::reference) {
    for (std::size_t s = 0; s < slices.size(); ++s) {
      const double share = (1 - done_before) / static_cast<double>(slices.size());
      // Every column of every pair, in blocks so that progress can be reported.
      constexpr int kBlock = 64;
      int done = 0;
      for (std::size_t p = 0; p < plan.pairs.size(); ++p) {
        const detail::PairColumns& pc = plan.columns[s][p];
        for (int b = pc.begin; b < pc.end; b += kBlock) {
          const int count = std::min(kBlock, pc.end - b);
          pool.run(count, [&](int i, unsigned worker) {
            detail::reference_column<T, CN>(in, s, p, b + i, scratch[worker].raster, target(s));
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
    const auto pair_count = static_cast<int>(plan.pairs.size());
    pool.run(static_cast<int>(slices.size()) * pair_count, [&](int task, unsigned worker) {
      const auto s = static_cast<std::size_t>(task / pair_count);
      const auto p = static_cast<std::size_t>(task % pair_count);
      const detail::NeighbourPair& pair = plan.pairs[p];
      if (method == RenderMethod::nearest_camera) {
        detail::nearest_pair<T, CN>(plan, images, s, pair, target(s));
      } else if (!kept(p)) {
        detail::slice_pair<T, CN>(in, s, pair, scratch[worker].raster, draw_target(s));
      }
    });
    if (progress) progress("slice", 0.95);
  }
  out.kept_columns_fraction = 0;
  if (keep_before) {
    std::size_t columns = 0;
    for (std::size_t s = 0; s < slices.size(); ++s) {
      for (std::size_t p = 0; p < plan.pairs.size(); ++p) {
        if (kept(p))
          columns += static_cast<std::size_t>(plan.columns[s][p].end - plan.columns[s][p].begin);
      }
    }
    out.kept_columns_fraction =
        static_cast<double>(columns) / static_cast<double>(slices.size() * size.width);
  }
  // A slice a task: its second pass, then its coverage (one round of the pool, whose wake-ups
  // show in the slice stage of bench_omnistereo --presets preview --scales 0.25).
  const bool fill = method != RenderMethod::nearest_camera;
  pool.run(static_cast<int>(slices.size()), [&](int task, unsigned /*worker*/) {
    const auto s = static_cast<std::size_t>(task);
    if (keep_pixels) {
      drawn_slices[s].copyTo(out.slices[s]);
      drawn_support[s].copyTo(out.support[s]);
    }
    if (fill) {
      for (int y = 0; y < size.height; ++y) detail::fill_row<T, CN>(plan, images, s, y, target(s));
    }
    detail::report_coverage(out.support[s], coverage_buffers[s], out.coverage[s]);
  });
  drawn = keep_pixels;
}

Result<void> OmnistereoRenderer::Impl::render(std::span<const cv::Mat> frames, RenderResult& out,
                                              const RenderProgress& progress) {
  const auto start = Clock::now();
  const config::Rig& rig = plan.rig;
  if (frames.size() != plan.cameras.size()) {
    return fail("frames", fmt::format("got {} frames for the {} cameras of rig '{}'", frames.size(),
                                      plan.cameras.size(), rig.name));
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
  const int pixel_depth = CV_MAT_DEPTH(type);  // of each channel: CV_8U or CV_16U
  const int channels = CV_MAT_CN(type);
  if ((pixel_depth != CV_8U && pixel_depth != CV_16U) || (channels != 1 && channels != 3)) {
    return fail(rig.cameras[0].id, fmt::format("frames of type {} are not supported: 8- or "
                                               "16-bit, grey or 3-channel colour",
                                               cv::typeToString(type)));
  }

  if (forget) {
    for (detail::CameraChange& c : changes) detail::forget(c);
  }
  // The slices drawn before stay valid only if this set is rendered whole (a failure below may
  // have renewed correspondences that their pixels were not drawn from).
  const bool drawn_before = drawn;
  drawn = false;
  if (auto ok = rectify_set(frames, pixel_depth, channels); !ok) return ok;
  out.timings.rectify_ms = ms_since(start);
  if (progress) progress("rectify", 0.1);

  const auto flow_start = Clock::now();
  out.flow_usage = {};
  const bool correspondences = uses_correspondences(plan.settings.method);
  if (correspondences) {
    auto ok = correspond_set();
    forget = false;  // a failed set leaves the histories as they were, or renewed
    if (!ok) return ok;
    out.flow_usage = detail::flow_usage(plan, matches);
    for (std::size_t i = 0; i < changes.size(); ++i) {
      if (changes[i].had_previous && changes[i].whole) {
        out.flow_usage.changed_cameras.push_back(static_cast<int>(i));
      }
    }
  }
  out.timings.flow_ms = ms_since(flow_start);
  if (progress) progress("flow", correspondences ? 0.5 : 0.1);

  const auto slice_start = Clock::now();
  if (pixel_depth == CV_8U) {
    if (channels == 1) slice_set<std::uint8_t, 1>(out, progress, drawn_before);
    if (channels == 3) slice_set<std::uint8_t, 3>(out, progress, drawn_before);
  } else {
    if (channels == 1) slice_set<std::uint16_t, 1>(out, progress, drawn_before);
    if (channels == 3) slice_set<std::uint16_t, 3>(out, progress, drawn_before);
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

void OmnistereoRenderer::forget_history() {
  impl_->forget = true;
}

const std::vector<SliceInfo>& OmnistereoRenderer::slices() const {
  return impl_->plan.slices;
}
const Intrinsics& OmnistereoRenderer::ideal() const {
  return impl_->plan.ideal;
}
const cv::Mat& OmnistereoRenderer::scaled_frame(std::size_t camera) const {
  return impl_->images.at(camera).shrunk;
}
SliceSize OmnistereoRenderer::slice_size() const {
  return impl_->plan.size;
}
double OmnistereoRenderer::eye_angle_rad() const {
  return impl_->plan.eye;
}
const RenderSettings& OmnistereoRenderer::settings() const {
  return impl_->plan.settings;
}

}  // namespace omnicap::pipeline
