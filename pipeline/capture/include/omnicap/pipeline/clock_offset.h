#pragma once
// Mapping a free-running camera's clock onto the host's. Each frame gives one sample of
// host_timestamp - device_timestamp = offset + transfer latency, where the latency is never
// negative and jitters; the smallest samples are the truest. The estimate follows the lower
// envelope of the samples: it drops at once to a smaller sample and rises only slowly (a fraction
// `rise_gain` of the excess per frame), so it tracks a drifting clock in both directions (a fast
// device clock lowers the samples, a slow one raises them) while latency spikes barely move it.
// The rise is also at most `max_rise_rate` of the device time since the last frame (1000 ppm by
// default, ten times a crystal's tolerance): only a slow clock needs it to rise, and by no more
// than its drift, whereas a stretch of late frames (a host busy for a tenth of a second) would
// raise it by a 64th of their lateness per frame, ms within a few frames, and the frames after
// the stretch would be refused as off their slot until a prompt one came.
// What stays is the camera's smallest transfer latency, the same bias for every frame of it.
//
// Threading: one thread (the synchronizer's).

#include <algorithm>
#include <cmath>
#include <cstdint>

namespace omnicap::pipeline {

class ClockOffsetEstimator {
 public:
  explicit constexpr ClockOffsetEstimator(double rise_gain = 1.0 / 64, double max_rise_rate = 1e-3)
      : rise_gain_(rise_gain), max_rise_rate_(max_rise_rate) {}

  /// One frame's timestamps; returns the device timestamp on the host clock with the updated
  /// estimate.
  std::int64_t update(std::int64_t device_ns, std::int64_t host_ns) {
    const std::int64_t sample = host_ns - device_ns;
    if (!valid_ || sample <= offset_) {
      valid_ = true;
      offset_ = sample;
      fraction_ = 0;
    } else {
      const double elapsed = static_cast<double>(std::max<std::int64_t>(0, device_ns - last_ns_));
      const double rise =
          std::min(static_cast<double>(sample - offset_) * rise_gain_, elapsed * max_rise_rate_) +
          fraction_;
      const double whole = std::floor(rise);
      offset_ += static_cast<std::int64_t>(whole);
      fraction_ = rise - whole;
    }
    last_ns_ = device_ns;
    return device_ns + offset_;
  }

  /// A device timestamp on the host clock (requires valid()).
  [[nodiscard]] constexpr std::int64_t to_host(std::int64_t device_ns) const {
    return device_ns + offset_;
  }
  [[nodiscard]] constexpr std::int64_t offset_ns() const { return offset_; }
  [[nodiscard]] constexpr bool valid() const { return valid_; }
  /// Forgets the estimate (a camera that came back may have reset its clock).
  constexpr void reset() { valid_ = false; }

 private:
  double rise_gain_;
  double max_rise_rate_;
  bool valid_ = false;
  std::int64_t offset_ = 0;
  std::int64_t last_ns_ = 0;  // the last update's device time
  double fraction_ = 0;
};

}  // namespace omnicap::pipeline
