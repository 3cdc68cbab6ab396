#pragma once
// Counting the frames a camera lost from the gaps in its frame ids, across the wrap of a
// device's counter. GigE Vision block ids are 16 bits, run 1..65535 and skip 0 on the wrap
// (Aravis' fake camera starts at 65400, so every test crosses it within seconds); V4L2 and the sim
// count with 64 bits.
//
// Threading: a FrameIdTracker belongs to one thread (the camera's driver thread, through its
// CameraPort).

#include <cstdint>

namespace omnicap::pipeline {

/// The values a device's frame id runs through.
struct FrameIdSpace {
  /// How many distinct ids come before the counter wraps; 0 = a 64-bit counter that does not.
  std::uint64_t cycle = 0;
  /// The ids run 1..cycle and the wrap skips 0 (GigE Vision).
  bool skips_zero = false;

  /// A 64-bit counter.
  [[nodiscard]] static constexpr FrameIdSpace unbounded() { return {0, false}; }
  /// GigE Vision 1.x block ids: 1..65535, then 1 again.
  [[nodiscard]] static constexpr FrameIdSpace gige_vision() { return {65535, true}; }
  /// From a driver's CameraCapabilities::frame_id_cycle (65535 means GigE Vision's).
  [[nodiscard]] static constexpr FrameIdSpace from_cycle(std::uint64_t cycle) {
    return cycle == 65535 ? gige_vision() : FrameIdSpace{cycle, false};
  }
};

class FrameIdTracker {
 public:
  /// What one id says about the ones before it.
  struct Step {
    std::uint64_t missing = 0;  ///< ids skipped since the previous frame: frames lost upstream
    bool repeated = false;      ///< the same id as the previous frame
    bool restarted = false;     ///< the counter jumped back (a camera that restarted): no gap
  };

  explicit constexpr FrameIdTracker(FrameIdSpace space = FrameIdSpace::unbounded())
      : space_(space) {}

  /// The next frame's id.
  constexpr Step observe(std::uint64_t id) {
    Step step;
    if (space_.skips_zero && id == 0) {
      // Not an id of this space: the device misbehaves; start over from the next one.
      has_last_ = false;
      step.restarted = true;
      ++restarts_;
      return step;
    }
    const std::uint64_t position = position_of(id);
    if (!has_last_) {
      has_last_ = true;
      last_ = position;
      return step;
    }
    if (space_.cycle == 0) {
      if (position == last_) {
        step.repeated = true;
      } else if (position < last_) {
        step.restarted = true;
      } else {
        step.missing = position - last_ - 1;
      }
    } else {
      const std::uint64_t ahead = (position + space_.cycle - last_) % space_.cycle;
      if (ahead == 0) {
        step.repeated = true;
      } else if (ahead > space_.cycle / 2) {
        step.restarted = true;  // more than half a cycle ahead = behind: it went back
      } else {
        step.missing = ahead - 1;
      }
    }
    if (step.restarted) ++restarts_;
    if (step.repeated) ++repeats_;
    missing_ += step.missing;
    if (!step.repeated) last_ = position;
    return step;
  }

  /// Forgets the previous id: the next one starts a new run (a camera that came back).
  constexpr void reset() { has_last_ = false; }

  [[nodiscard]] constexpr std::uint64_t missing() const { return missing_; }
  [[nodiscard]] constexpr std::uint64_t restarts() const { return restarts_; }
  [[nodiscard]] constexpr std::uint64_t repeats() const { return repeats_; }

 private:
  [[nodiscard]] constexpr std::uint64_t position_of(std::uint64_t id) const {
    if (space_.cycle == 0) return id;
    return space_.skips_zero ? (id - 1) % space_.cycle : id % space_.cycle;
  }

  FrameIdSpace space_;
  bool has_last_ = false;
  std::uint64_t last_ = 0;
  std::uint64_t missing_ = 0;
  std::uint64_t restarts_ = 0;
  std::uint64_t repeats_ = 0;
};

}  // namespace omnicap::pipeline
