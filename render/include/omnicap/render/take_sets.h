#pragma once
// A take's synchronized sets, read for rendering: what the take is (its rig, its sets, their
// times) and each set's frames as images in the rig's camera order, straight from the MCAP
// segments (record/take.h), no export step.
//
// Set indices. Set index i is the set of sequence first_sequence + i, counted over every set the
// take's time line has, recorded or lost: index 0 is the take's first set, and a set the ring or
// the disk lost keeps its index (the video's time line does not shift). `--sets A:B` and the
// image sequence's names count in these indices.
//
// Threading: every function runs on its caller's thread and shares nothing.

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <opencv2/core.hpp>

#include "omnicap/config/rig.h"
#include "omnicap/core/error.h"
#include "omnicap/record/take.h"

namespace omnicap::render {

/// What rendering needs to know about a take before reading its sets.
struct TakeSource {
  explicit TakeSource(record::TakeLocation take) : location(std::move(take)) {}
  record::TakeLocation location;
  std::string take_id;
  config::Rig rig;                   ///< the take's own (omnicap.rig), or the override
  std::string rig_label;             ///< "the take's rig (FILE)" or the override's label
  std::vector<std::string> cameras;  ///< the take's cameras, in channel order
  std::uint64_t first_sequence = 0;  ///< set index 0
  std::uint64_t last_sequence = 0;
  /// Rig time of set index 0 (Unix clock, ns): the video's time zero.
  std::uint64_t first_time_ns = 0;
  /// The capture's nominal set period (omnicap.config's fps), for the times of lost sets.
  double period_s = 0;
  /// What the caller should tell the user: segments the index knows that are not in the folders
  /// given (recorded on another disk, or gone), an older take.json.
  std::vector<std::string> warnings;
  [[nodiscard]] std::uint64_t sets() const { return last_sequence - first_sequence + 1; }
};

/// Opens a take for rendering. `rig` overrides the take's own rig (`--rig`, a calibrated one);
/// its cameras must all be in the take. Fails naming the take and the reason: no such folder, no
/// segments, a segment a crash left open (run `omnicap take recover`), no rig record and no
/// override, a rig camera the take does not have.
[[nodiscard]] Result<TakeSource> open_take_source(const record::TakeLocation& take,
                                                  const std::optional<config::Rig>& rig,
                                                  const std::string& rig_label);

/// One recorded set.
struct TakeSet {
  std::uint64_t index = 0;
  std::uint64_t sequence = 0;
  std::uint64_t time_ns = 0;  ///< the set's rig time, Unix clock
  /// Per rig camera, in the rig's order: 8- or 16-bit grey or BGR (RGB8 reordered, Bayer
  /// demosaiced); empty where the set has no frame of that camera.
  std::vector<cv::Mat> frames;
  /// The take's chunk buffers that frames view (frames are not copied out of them).
  std::vector<std::shared_ptr<const void>> chunks;
  [[nodiscard]] bool complete() const;
  /// The rig cameras it has no frame of, by id.
  [[nodiscard]] std::vector<std::string> missing(const config::Rig& rig) const;
};

/// Calls visit(set) for every set recorded with index in [first, end), in order (sets the take
/// lost are not visited: the caller sees the gap). visit returns false to stop. Each set is
/// handed over (moved) once all its frames were read. Fails when a segment cannot be opened or
/// a frame has an encoding that cannot be rendered.
[[nodiscard]] Result<void> read_sets(const TakeSource& take, std::uint64_t first, std::uint64_t end,
                                     const std::function<bool(TakeSet&&)>& visit);

}  // namespace omnicap::render
