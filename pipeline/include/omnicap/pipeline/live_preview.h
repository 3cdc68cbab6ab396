#pragma once
// The live panorama (issue 10): a thread that takes the newest complete set from a latest-only
// consumer of the frame ring, renders it with the omnistereo renderer's preview preset at a low
// working scale, and publishes the stereo pair, its coverage, camera thumbnails and timings.
// Sets that arrive while one renders are skipped by the ring (counted there), never queued: the
// preview shows the newest, not every set. No window here: `omnicap preview` (in-process) shows
// it in preview/'s PreviewWindow, omnicapd serves it as /snapshot.png and publishes every frame
// into a shared-memory channel (preview_channel.h) for `omnicap preview --api`.

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <opencv2/core.hpp>

#include "omnicap/config/rig.h"
#include "omnicap/core/error.h"
#include "omnicap/pipeline/frame_ring.h"
#include "omnicap/pipeline/omnistereo_renderer.h"

namespace omnicap::pipeline {

/// What the preview renders when its scale and rate are not set (issue 31): the working scale
/// that gives eyes of about 960 pixels on 2 cores (sim16: 0.25), wider with more cores by the
/// square root of their number (the work grows with the pixels), 480 to 1920 pixels and never
/// above the rig's own resolution, in steps of 1/64; and the rig's frame rate, at most 30
/// panoramas a second.
struct PreviewPace {
  double scale = 0.25;
  double rate_hz = 30;
};
[[nodiscard]] PreviewPace automatic_preview_pace(const config::Rig& rig, double rig_fps,
                                                 unsigned cores);

struct LivePreviewOptions {
  /// The renderer's working scale; 0: automatic_preview_pace's for this host's cores.
  double scale = 0;
  /// balanced: its stereo matching keeps near objects that the preview preset's flow loses
  /// (bench_omnistereo, near objects at 0.25), and with `reuse` it is computed only where the
  /// scene changed, which leaves it the time the live rate needs (bench_reuse, bench-preview).
  FlowPreset quality = FlowPreset::balanced;
  double ipd_m = 0.064;
  unsigned threads = 0;      ///< the renderer's workers; 0 = one per core
  int thumbnail_width = 96;  ///< pixels; the height keeps the camera's aspect
  /// Keep the input frames of the newest rendered set (as the renderer got them) in
  /// PreviewFrame::inputs: for --save-set and the tests that re-render them.
  bool keep_inputs = false;
  /// Panoramas rendered per second at most; 0 = as fast as the renderer goes. omnicapd limits
  /// it (preview.rate_hz) to leave the cores to capture and recording.
  double rate_hz = 0;
  /// Keep the correspondences of what did not change since the last panorama, and the pixels
  /// of the pairs whose correspondences were all kept (RenderSettings::reuse, reuse_pixels): on
  /// set most of the scene stands still.
  bool reuse = true;
  /// The niceness of the render thread and the renderer's workers: above the capture's and the
  /// recorder's (0), so that under load the preview gives way, never the take.
  int nice = 10;
};

struct PreviewFrame;
/// Called on the render thread with each frame just before it is published (omnicapd: into
/// the shared-memory channel). It must not call back into the LivePreview.
using PreviewFrameSink = std::function<void(const PreviewFrame&)>;

/// One rendered set, as the window shows it.
struct PreviewFrame {
  std::uint64_t version = 0;   ///< 1, 2, ... per published frame; 0 = none yet
  std::uint64_t sequence = 0;  ///< the set's number
  /// The cameras' images were grey (Mono8/16): left and right hold grey in all three channels.
  bool mono = false;
  std::size_t present = 0;  ///< cameras present in the set
  std::int64_t skew_ns = 0;
  bool skew_exceeded = false;
  /// Steady-clock time the set was exposed (its mean rig time) and the panorama was ready.
  std::int64_t capture_ns = 0;
  std::int64_t ready_ns = 0;
  cv::Mat left, right;                  ///< CV_8UC3 (BGR), slice_size() each
  cv::Mat left_support, right_support;  ///< CV_8UC1, kSupported / ...
  std::vector<SliceCoverage> coverage;
  StageTimings timings;
  std::vector<cv::Mat> thumbnails;  ///< per camera, CV_8UC3; empty Mat if it missed the set
  std::vector<cv::Mat> inputs;      ///< per camera, with keep_inputs: the renderer's input
};

/// The bounds of LivePreviewStats::latency: 10 ms to 10 s.
inline constexpr std::array<std::int64_t, 10> kLatencyBoundsNs = {
    10'000'000,  25'000'000,    50'000'000,    100'000'000,   250'000'000,
    500'000'000, 1'000'000'000, 2'500'000'000, 5'000'000'000, 10'000'000'000};

struct LivePreviewStats {
  std::uint64_t rendered = 0;  ///< sets rendered and published
  std::uint64_t render_errors = 0;
  std::string last_error;
  double render_ms_mean = 0;  ///< over the last 32 sets
  /// The share of the strips kept from the panorama before (LivePreviewOptions::reuse), mean
  /// of the last 32 sets.
  double reused_mean = 0;
  double latency_ms_mean = 0;  ///< capture to panorama ready, last 32 sets
  /// Every panorama's capture-to-ready latency at kLatencyBoundsNs, for /metrics.
  BoundedHistogram::Snapshot latency;
  std::uint64_t sequence = 0;  ///< the set of the newest published frame
  cv::Size eye;                ///< its size, each eye
};

class LivePreview {
 public:
  /// The renderer is set up here (tables, strips: seconds for a big rig); fails naming the
  /// setting. `consumer` must outlive the LivePreview. Control thread.
  [[nodiscard]] static Result<std::unique_ptr<LivePreview>> create(
      const config::Rig& rig, LatestConsumer& consumer, const LivePreviewOptions& options,
      PreviewFrameSink sink = {});
  ~LivePreview();  ///< stops
  LivePreview(const LivePreview&) = delete;
  LivePreview& operator=(const LivePreview&) = delete;

  /// Starts and stops the render thread. Control thread; stop() is idempotent.
  void start();
  void stop();

  /// Copies the newest published frame into `out` if it is newer than out.version. Returns
  /// whether it did. Any thread (the window's).
  bool latest(PreviewFrame& out) const;
  [[nodiscard]] LivePreviewStats stats() const;  ///< any thread

  [[nodiscard]] const OmnistereoRenderer& renderer() const noexcept { return *renderer_; }
  /// The options in use (the scale chosen where it was 0; the quality preview where the one
  /// asked for cannot run on the rig: quality_note()).
  [[nodiscard]] const LivePreviewOptions& options() const noexcept { return options_; }
  /// Why the quality in use is not the one asked for, or empty.
  [[nodiscard]] const std::string& quality_note() const noexcept { return quality_note_; }
  /// Eq. 17: objects nearer than this have no stereo (the coverage overlay shows where), metres.
  [[nodiscard]] double minimum_visible_depth_m() const noexcept { return min_depth_m_; }

 private:
  LivePreview(const config::Rig& rig, LatestConsumer& consumer, const LivePreviewOptions& options,
              PreviewFrameSink sink);
  void run();
  void render_one(const SetRef& set);

  config::Rig rig_;
  LatestConsumer& consumer_;
  LivePreviewOptions options_;
  std::unique_ptr<OmnistereoRenderer> renderer_;
  double min_depth_m_ = 0;
  PreviewFrameSink sink_;
  std::thread thread_;
  std::mutex stop_mutex_;  // with stop_cv_: wakes the rate limit's wait at once on stop()
  std::condition_variable stop_cv_;
  bool stop_ = false;

  // Render thread only.
  std::vector<cv::Mat> frames_;
  std::vector<cv::Mat> scratch_;
  cv::Mat thumbnail_, thumbnail_scratch_;
  RenderResult result_;
  PreviewFrame building_;

  std::string quality_note_;
  mutable std::mutex mutex_;  // guards published_ and stats_
  PreviewFrame published_;
  LivePreviewStats stats_;
  std::vector<double> render_ms_, latency_ms_, reused_;  // the last 32
  BoundedHistogram latency_{
      std::vector<std::int64_t>(kLatencyBoundsNs.begin(), kLatencyBoundsNs.end())};
};

}  // namespace omnicap::pipeline
