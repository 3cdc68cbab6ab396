// The live panorama behind the preview window (live_preview.h).

#include "omnicap/pipeline/live_preview.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numeric>
#include <thread>
#include <utility>

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>

#include "omnicap/config/rig.h"
#include "omnicap/core/coverage.h"
#include "omnicap/core/ring_camera.h"
#include "omnicap/pipeline/frame_image.h"
#include "omnicap/pipeline/rectify.h"
#include "omnicap/pipeline/worker_pool.h"

namespace omnicap::pipeline {
namespace {

std::int64_t steady_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

constexpr std::size_t kMeanOver = 32;

void push_window(std::vector<double>& v, double x) {
  if (v.size() == kMeanOver) v.erase(v.begin());
  v.push_back(x);
}

double mean(const std::vector<double>& v) {
  return v.empty() ? 0 : std::accumulate(v.begin(), v.end(), 0.0) / static_cast<double>(v.size());
}

// 8-bit BGR for the window (the renderer keeps the input's depth and channels).
void to_display(const cv::Mat& in, cv::Mat& out) {
  cv::Mat eight;
  if (in.depth() == CV_16U) {
    in.convertTo(eight, CV_8U, 1.0 / 257);
  } else {
    eight = in;
  }
  if (eight.channels() == 1) {
    cv::cvtColor(eight, out, cv::COLOR_GRAY2BGR);
  } else {
    eight.copyTo(out);
  }
}

}  // namespace

PreviewPace automatic_preview_pace(const config::Rig& rig, double rig_fps, unsigned cores) {
  constexpr double kEyePxOnTwoCores = 960;
  const double full = slice_size(rig.ideal).width;  // an eye's width at scale 1
  const double wanted =
      std::clamp(kEyePxOnTwoCores * std::sqrt(std::max(1U, cores) / 2.0), 480.0, 1920.0);
  PreviewPace p;
  p.scale = full > 0 ? std::clamp(std::round(64 * wanted / full) / 64, 1.0 / 64, 1.0) : 1.0;
  p.rate_hz = std::clamp(rig_fps > 0 ? rig_fps : 30.0, 1.0, 30.0);
  return p;
}

Result<std::unique_ptr<LivePreview>> LivePreview::create(const config::Rig& rig,
                                                         LatestConsumer& consumer,
                                                         const LivePreviewOptions& options,
                                                         PreviewFrameSink sink) {
  if (!(options.rate_hz >= 0 && std::isfinite(options.rate_hz))) {
    return fail("preview rate", fmt::format("must be >= 0 per second, got {}", options.rate_hz));
  }
  LivePreviewOptions resolved = options;
  if (resolved.scale == 0) {
    resolved.scale =
        automatic_preview_pace(rig, 0, std::max(1U, std::thread::hardware_concurrency())).scale;
  }
  // balanced's and best's stereo matching needs neighbours less than 90 degrees apart (a
  // rectified pair): on a rig of four cameras or fewer the preview shows preview's flow rather
  // than nothing, and says so.
  std::string quality_note;
  const double widest_gap = config::widest_ring_gap_rad(rig);
  if (resolved.quality != FlowPreset::preview && !(widest_gap < kPi / 2)) {
    quality_note = fmt::format(
        "quality {} needs neighbouring cameras less than 90 degrees apart, and this rig's widest "
        "gap is {:.0f}: the preview renders at quality preview",
        to_string(resolved.quality), widest_gap * 180 / kPi);
    resolved.quality = FlowPreset::preview;
  }
  std::unique_ptr<LivePreview> p(new LivePreview(rig, consumer, resolved, std::move(sink)));
  p->quality_note_ = std::move(quality_note);
  RenderSettings s;
  s.quality = resolved.quality;
  s.scale = resolved.scale;
  s.ipd_m = resolved.ipd_m;
  s.threads = resolved.threads;
  s.reuse = resolved.reuse;
  s.reuse_pixels = resolved.reuse;
  s.worker_nice = resolved.nice;
  auto renderer = OmnistereoRenderer::create(rig, s);
  if (!renderer) return tl::unexpected(renderer.error());
  p->renderer_ = std::move(*renderer);
  const auto coverage = minimum_visible_depth_for_spacing(config::widest_ring_gap_rad(rig),
                                                          rig.radius_m, horizontal_fov(rig.ideal));
  if (coverage && coverage->min_depth_from_center_m) {
    p->min_depth_m_ = *coverage->min_depth_from_center_m;
  }
  return p;
}

LivePreview::LivePreview(const config::Rig& rig, LatestConsumer& consumer,
                         const LivePreviewOptions& options, PreviewFrameSink sink)
    : rig_(rig), consumer_(consumer), options_(options), sink_(std::move(sink)) {
  frames_.resize(rig.cameras.size());
  scratch_.resize(rig.cameras.size());
}

LivePreview::~LivePreview() {
  stop();
}

void LivePreview::start() {
  if (thread_.joinable()) return;
  {
    std::lock_guard lock(stop_mutex_);
    stop_ = false;
  }
  thread_ = std::thread([this] { run(); });
}

void LivePreview::stop() {
  {
    std::lock_guard lock(stop_mutex_);
    stop_ = true;
  }
  stop_cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void LivePreview::run() {
  // A failure leaves the thread at its creator's priority (raising niceness needs no privilege).
  if (options_.nice != 0) (void)set_this_thread_nice(options_.nice);
  using Clock = std::chrono::steady_clock;
  const auto period = options_.rate_hz > 0
                          ? std::chrono::duration_cast<Clock::duration>(
                                std::chrono::duration<double>(1.0 / options_.rate_hz))
                          : Clock::duration::zero();
  auto next = Clock::now();
  std::unique_lock lock(stop_mutex_);
  while (!stop_) {
    // The rate limit: wait for the next slot (woken at once by stop()), then take the newest set.
    if (period > Clock::duration::zero() && stop_cv_.wait_until(lock, next, [&] { return stop_; }))
      break;
    lock.unlock();
    auto set = consumer_.take();
    if (set) {
      const auto began = Clock::now();
      render_one(*set);
      set.reset();  // the frames go back to the cameras' pools before the wait
      next = began + period;
    } else {
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    lock.lock();
  }
}

void LivePreview::render_one(const SetRef& set) {
  const std::size_t n = rig_.cameras.size();
  if (set->camera_count() != n || !set->complete()) return;  // the consumer offers complete ones
  for (std::size_t i = 0; i < n; ++i)
    frames_[i] = frame_image(set->members()[i].frame, scratch_[i]);
  auto ok = renderer_->render(frames_, result_);
  const std::int64_t ready = steady_ns();
  if (!ok) {
    std::lock_guard lock(mutex_);
    ++stats_.render_errors;
    stats_.last_error = ok.error().message();
    return;
  }
  PreviewFrame& f = building_;
  f.sequence = set->sequence();
  f.mono = !frames_.empty() && frames_[0].channels() == 1;
  f.present = set->present_count();
  f.skew_ns = set->skew_ns();
  f.skew_exceeded = set->skew_exceeded();
  f.capture_ns = set->time_ns();
  f.ready_ns = ready;
  to_display(result_.slices[0], f.left);
  to_display(result_.slices[1], f.right);
  result_.support[0].copyTo(f.left_support);
  result_.support[1].copyTo(f.right_support);
  f.coverage = result_.coverage;
  f.timings = result_.timings;
  f.thumbnails.resize(n);
  f.inputs.resize(options_.keep_inputs ? n : 0);
  for (std::size_t i = 0; i < n; ++i) {
    const cv::Mat& in = frames_[i];
    const int w = std::max(1, options_.thumbnail_width);
    const int h = std::max(
        1, static_cast<int>(std::lround(static_cast<double>(in.rows) * w / std::max(1, in.cols))));
    // From the frame the renderer shrank to its working scale where that is still as large as
    // the thumbnail: a sixteenth of the pixels to read at 0.25.
    const cv::Mat& scaled = renderer_->scaled_frame(i);
    const bool from_scaled = !scaled.empty() && scaled.cols >= w && scaled.rows >= h;
    shrink_area(from_scaled ? scaled : in, cv::Size(w, h), thumbnail_, thumbnail_scratch_);
    to_display(thumbnail_, f.thumbnails[i]);
    if (options_.keep_inputs) in.copyTo(f.inputs[i]);
  }
  // Taken before the swap below, which leaves `f` (building_) holding the previous frame.
  const std::int64_t latency_ns = ready - f.capture_ns;
  const double latency_ms = 1e-6 * static_cast<double>(latency_ns);
  {
    std::lock_guard lock(mutex_);
    f.version = published_.version + 1;
  }
  if (sink_) sink_(f);  // outside the lock: the window's latest() does not wait for it
  std::lock_guard lock(mutex_);
  std::swap(published_, building_);
  ++stats_.rendered;
  stats_.sequence = published_.sequence;
  stats_.eye = published_.left.size();
  push_window(render_ms_, result_.timings.total_ms);
  push_window(latency_ms_, latency_ms);
  push_window(reused_, result_.flow_usage.reused_fraction);
  latency_.record(latency_ns);
  stats_.render_ms_mean = mean(render_ms_);
  stats_.latency_ms_mean = mean(latency_ms_);
  stats_.reused_mean = mean(reused_);
}

bool LivePreview::latest(PreviewFrame& out) const {
  std::lock_guard lock(mutex_);
  if (published_.version == 0 || published_.version == out.version) return false;
  const PreviewFrame& p = published_;
  out.version = p.version;
  out.sequence = p.sequence;
  out.mono = p.mono;
  out.present = p.present;
  out.skew_ns = p.skew_ns;
  out.skew_exceeded = p.skew_exceeded;
  out.capture_ns = p.capture_ns;
  out.ready_ns = p.ready_ns;
  p.left.copyTo(out.left);
  p.right.copyTo(out.right);
  p.left_support.copyTo(out.left_support);
  p.right_support.copyTo(out.right_support);
  out.coverage = p.coverage;
  out.timings = p.timings;
  out.thumbnails.resize(p.thumbnails.size());
  for (std::size_t i = 0; i < p.thumbnails.size(); ++i) p.thumbnails[i].copyTo(out.thumbnails[i]);
  out.inputs.resize(p.inputs.size());
  for (std::size_t i = 0; i < p.inputs.size(); ++i) p.inputs[i].copyTo(out.inputs[i]);
  return true;
}

LivePreviewStats LivePreview::stats() const {
  std::lock_guard lock(mutex_);
  LivePreviewStats s = stats_;
  s.latency = latency_.snapshot();
  return s;
}

}  // namespace omnicap::pipeline
