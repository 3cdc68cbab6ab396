// The drift check and its monitor (drift.h).

#include "omnicap/calib/drift.h"

#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>

#include "median.h"
#include "omnicap/core/ring_camera.h"  // scaled_intrinsics
#include "omnicap/pipeline/frame_image.h"
#include "pair_matching.h"

namespace omnicap::calib {

namespace {

using Clock = std::chrono::steady_clock;

std::int64_t steady_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch())
      .count();
}

/// The RMS of the smallest nine tenths of |d|: a systematic row shift or tilt counts in full, a
/// few false matches that the epipolar band let through do not.
double trimmed_rms(std::vector<double> d) {
  if (d.empty()) return -1;
  for (double& v : d) v = std::abs(v);
  std::sort(d.begin(), d.end());
  const std::size_t keep = std::max<std::size_t>(1, d.size() - d.size() / 10);
  double sum = 0;
  for (std::size_t i = 0; i < keep; ++i) sum += d[i] * d[i];
  return std::sqrt(sum / static_cast<double>(keep));
}

std::string pair_name(const config::Rig& rig, const PairDrift& p) {
  return fmt::format("{}-{}", rig.cameras[p.a].id, rig.cameras[p.b].id);
}

}  // namespace

Result<DriftReport> check_drift(const config::Rig& rig, const FrameSet& set,
                                const DriftOptions& options, const std::atomic<bool>* cancel) {
  const auto cancelled = [&] { return cancel != nullptr && cancel->load(); };
  const auto started = Clock::now();
  const std::size_t n = rig.cameras.size();
  if (n < 2) return fail("rig " + rig.name, "a drift check needs at least 2 cameras");
  if (set.size() != n)
    return fail("set", fmt::format("{} images for a rig of {} cameras", set.size(), n));
  for (std::size_t c = 0; c < n; ++c) {
    const Intrinsics& k = rig.cameras[c].intrinsics;
    if (set[c].empty()) return fail(rig.cameras[c].id, "no image in the set");
    if (set[c].cols != k.width || set[c].rows != k.height) {
      return fail(rig.cameras[c].id, fmt::format("the image is {}x{}, the rig's camera {}x{}",
                                                 set[c].cols, set[c].rows, k.width, k.height));
    }
  }
  // The working scale: the widest camera at working_width, every camera at the same scale.
  int widest = 0;
  for (const auto& camera : rig.cameras) widest = std::max(widest, camera.intrinsics.width);
  const double scale = options.working_width > 0 && widest > options.working_width
                           ? static_cast<double>(options.working_width) / widest
                           : 1.0;
  config::Rig working = rig;
  std::vector<detail::Features> features(n);
  cv::Mat small;
  for (std::size_t c = 0; c < n; ++c) {
    if (cancelled()) return fail("drift check", "cancelled");
    Intrinsics& k = working.cameras[c].intrinsics;
    if (scale < 1) {
      k = scaled_intrinsics(k, scale);
      cv::resize(set[c], small, cv::Size(k.width, k.height), 0, 0, cv::INTER_AREA);
      features[c] = detail::detect_features(small, options.max_features);
    } else {
      features[c] = detail::detect_features(set[c], options.max_features);
    }
  }
  std::vector<CamFromWorld> pose(n);
  for (std::size_t c = 0; c < n; ++c) pose[c] = rig.cam_from_world(c);

  DriftReport report;
  const std::size_t ring_pairs = n == 2 ? 1 : n;
  for (std::size_t a = 0; a < ring_pairs; ++a) {
    if (cancelled()) return fail("drift check", "cancelled");
    PairDrift p;
    p.a = a;
    p.b = (a + 1) % n;
    const config::CameraSpec& ca = working.cameras[p.a];
    const config::CameraSpec& cb = working.cameras[p.b];
    const detail::PairMatches m =
        detail::match_pair(ca, pose[p.a], features[p.a], features[p.a].corners, cb, pose[p.b],
                           features[p.b], options.epipolar_px * scale);
    p.matches = m.xa.size();
    p.checked = p.matches >= options.min_matches;
    if (p.checked) {
      p.vertical_residual_px =
          trimmed_rms(detail::rectified_row_differences(ca, pose[p.a], cb, pose[p.b], m.xa, m.xb)) /
          scale;
      p.exceeded = p.vertical_residual_px > options.threshold_px;
    } else {
      ++report.unchecked;
    }
    report.pairs.push_back(p);
  }

  // Which camera moved. A knocked camera raises both its ring pairs above the rig's floor,
  // though not always both above the threshold (a roll shifts rows more on one side of the
  // image than the other, as the overlaps sit there); its neighbours' other pairs stay at the
  // floor. So for each pair over the threshold the camera named is the one whose other pair is
  // clearly raised too (above a quarter of the threshold and thrice the rig's median); with
  // neither, the pair is named.
  std::vector<double> checked_residuals;
  for (const PairDrift& p : report.pairs)
    if (p.checked) checked_residuals.push_back(p.vertical_residual_px);
  const double floor_px = detail::median_or(checked_residuals, 0);
  const double raised_px = std::max(options.threshold_px / 4, 3 * floor_px);
  const auto other_pair = [&](std::size_t camera, std::size_t pair) -> const PairDrift* {
    if (n < 3) return nullptr;
    const std::size_t other = pair == camera ? (camera + n - 1) % n : camera;  // (c-1,c) or (c,c+1)
    const PairDrift& o = report.pairs[other];
    return o.checked ? &o : nullptr;
  };
  std::vector<bool> suspect(n, false);
  std::vector<bool> pair_named(ring_pairs, false);
  for (std::size_t p = 0; p < ring_pairs; ++p) {
    const PairDrift& d = report.pairs[p];
    if (!d.exceeded) continue;
    const PairDrift* oa = other_pair(d.a, p);
    const PairDrift* ob = other_pair(d.b, p);
    const double ra = oa ? oa->vertical_residual_px : 0, rb = ob ? ob->vertical_residual_px : 0;
    if (std::max(ra, rb) <= raised_px) continue;  // named as a pair below
    suspect[ra >= rb ? d.a : d.b] = true;
    pair_named[p] = true;
  }
  for (std::size_t c = 0; c < n; ++c) {
    if (!suspect[c]) continue;
    report.suspects.push_back(c);
    const PairDrift& before = report.pairs[(c + n - 1) % n];
    const PairDrift& after = report.pairs[c];
    report.warnings.push_back(fmt::format(
        "{} looks moved: vertical residual {:.1f} px with {}, {:.1f} px with {} (threshold "
        "{:.1f} px, the other pairs' median {:.2f} px); recalibrate (omnicap calibrate "
        "extrinsics) or check its mount",
        rig.cameras[c].id, before.vertical_residual_px, rig.cameras[before.a].id,
        after.vertical_residual_px, rig.cameras[after.b].id, options.threshold_px, floor_px));
  }
  for (std::size_t p = 0; p < ring_pairs; ++p) {
    const PairDrift& d = report.pairs[p];
    if (!d.exceeded || pair_named[p] || suspect[d.a] || suspect[d.b]) continue;
    report.warnings.push_back(
        fmt::format("pair {} drifted: vertical residual {:.1f} px (threshold {:.1f} px); one of "
                    "the two moved (their other pairs cannot tell which)",
                    pair_name(rig, d), d.vertical_residual_px, options.threshold_px));
  }
  report.seconds = std::chrono::duration<double>(Clock::now() - started).count();
  return report;
}

std::string drift_summary(const DriftStatus& status, double threshold_px, std::int64_t now_ns) {
  if (status.checks == 0) return "drift check: waiting for the first set";
  const double age_s = static_cast<double>(now_ns - status.checked_ns) / 1e9;
  if (!status.error.empty())
    return fmt::format("drift check {:.0f} s ago failed: {}", age_s, status.error);
  std::size_t checked = 0, over = 0;
  double worst = 0;
  for (const PairDrift& p : status.last.pairs) {
    if (!p.checked) continue;
    ++checked;
    if (p.exceeded) ++over;
    worst = std::max(worst, p.vertical_residual_px);
  }
  const std::string unchecked =
      status.last.unchecked > 0
          ? fmt::format(", {} with too few matches to check", status.last.unchecked)
          : "";
  if (checked == 0) {
    return fmt::format("drift check {:.0f} s ago: no pair had matches enough (a plain scene?)",
                       age_s);
  }
  if (over == 0) {
    return fmt::format("drift check {:.0f} s ago: {} pairs within {:.1f} px (worst {:.2f} px){}",
                       age_s, checked, threshold_px, worst, unchecked);
  }
  return fmt::format("drift check {:.0f} s ago: {} of {} pairs over {:.1f} px (worst {:.2f} px){}",
                     age_s, over, checked, threshold_px, worst, unchecked);
}

Result<std::unique_ptr<DriftMonitor>> DriftMonitor::create(const config::Rig& rig,
                                                           pipeline::LatestConsumer& consumer,
                                                           const DriftMonitorOptions& options) {
  if (!(options.interval_s > 0))
    return fail("interval_s", fmt::format("must be positive, not {}", options.interval_s));
  if (!(options.check.threshold_px > 0)) {
    return fail("threshold_px",
                fmt::format("must be positive, not {}", options.check.threshold_px));
  }
  if (rig.cameras.size() < 2)
    return fail("rig " + rig.name, "a drift check needs at least 2 cameras");
  return std::unique_ptr<DriftMonitor>(new DriftMonitor(rig, consumer, options));
}

DriftMonitor::DriftMonitor(const config::Rig& rig, pipeline::LatestConsumer& consumer,
                           const DriftMonitorOptions& options)
    : rig_(rig), consumer_(consumer), options_(options) {}

DriftMonitor::~DriftMonitor() {
  stop();
}

void DriftMonitor::start() {
  if (thread_.joinable()) return;
  {
    std::lock_guard lock(stop_mutex_);
    stop_ = false;
  }
  cancel_.store(false);
  thread_ = std::thread([this] { run(); });
}

void DriftMonitor::stop() {
  {
    std::lock_guard lock(stop_mutex_);
    stop_ = true;
  }
  cancel_.store(true);
  stop_cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

DriftStatus DriftMonitor::status() const {
  std::lock_guard lock(mutex_);
  return status_;
}

void DriftMonitor::run() {
  // Linux gives each thread its own nice value (setpriority(2) on the thread id): the check
  // yields the cores to capture, recording and the preview. Failure only costs that.
  if (options_.nice != 0) {
    const auto tid = static_cast<id_t>(::syscall(SYS_gettid));
    const int now = ::getpriority(PRIO_PROCESS, tid);
    (void)::setpriority(PRIO_PROCESS, tid, std::min(19, now + options_.nice));
  }
  const auto interval = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(options_.interval_s));
  const std::size_t n = rig_.cameras.size();
  FrameSet frames(n);
  std::vector<cv::Mat> scratch(n);
  std::unique_lock lock(stop_mutex_);
  while (!stop_) {
    lock.unlock();
    auto set = consumer_.take();
    if (!set) {
      lock.lock();
      stop_cv_.wait_for(lock, std::chrono::milliseconds(20), [&] { return stop_; });
      continue;
    }
    const auto began = Clock::now();
    const std::uint64_t sequence = (*set)->sequence();
    bool usable = (*set)->camera_count() == n;
    for (std::size_t c = 0; usable && c < n; ++c) {
      // Copied out, so that the frames go back to the cameras' pools before the check runs.
      pipeline::frame_image((*set)->members()[c].frame, scratch[c]).copyTo(frames[c]);
    }
    set.reset();
    auto report = usable ? check_drift(rig_, frames, options_.check, &cancel_)
                         : Result<DriftReport>(fail("set", "not a set of this rig's cameras"));
    if (cancel_.load()) break;  // stopping: a cut-off check is no finding
    {
      std::lock_guard slock(mutex_);
      ++status_.checks;
      status_.sequence = sequence;
      status_.checked_ns = steady_ns();
      if (report) {
        status_.last = std::move(*report);
        status_.error.clear();
      } else {
        status_.error = report.error().message();
      }
    }
    lock.lock();
    stop_cv_.wait_until(lock, began + interval, [&] { return stop_; });
  }
}

}  // namespace omnicap::calib
