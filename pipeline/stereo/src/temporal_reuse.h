#pragma once
// The renderer's temporal reuse (RenderSettings::reuse, issue 31), per camera: which tiles of its
// rectified grey image changed beyond its sensor noise (FrameNoise, flow.h), judged once per set
// in integers, which the correspondence stage then looks up for each band of each strip
// (FlowReuse::from_changed, to_changed).
//
// A tile is judged against the camera's reference image, which holds each tile as it was when
// the tile last changed (or was first seen), not against the set before: content that creeps
// (a slow light change, a slow drift) is found changed once it has crept beyond the noise, and
// a band kept for many sets still holds content within twice the noise of what its result was
// computed from (every band over a tile is computed again in the set the tile changes in).
//
// The noise is measured, not configured: most tiles of a camera's image hold still content, so
// in each band of brightness the lower quarter of the tiles' mean squared differences from the
// reference is the noise's (moving content only adds to a tile's). A camera whose image changed
// as a whole (a cut, a large exposure change, a knocked or moved camera) has most of its tiles
// changed: its pairs are computed afresh, its reference is renewed whole, and its noise is not
// learnt from that set.
//
// Threading: one CameraChange per camera; measure_change on one thread at a time for each.

#include <cstdint>
#include <vector>

#include <opencv2/core.hpp>

#include "omnicap/pipeline/flow.h"

namespace omnicap::pipeline::detail {

// The tiles of the change test (FlowReuse::change_tile_px) and of the noise's measurement.
inline constexpr int kChangeTilePx = 8;

struct CameraChange {
  FrameNoise noise;    // as learnt up to this set
  bool known = false;  // whether `noise` has been learnt
  int wholly_changed_in_a_row = 0;
  bool had_previous = false;    // this set: there was a reference to compare with
  bool whole = true;            // this set: most of the image changed, or nothing to compare
  double changed_fraction = 1;  // this set: of the tiles wholly in view
  cv::Mat reference;            // CV_8U: each tile as it was when it last changed
  cv::Mat changed;              // this set: CV_8U, a byte per tile, 1 where it changed
  std::vector<std::int32_t> sums, square_sums;  // scratch: per tile, of grey and of differences
  std::vector<float> means, msds;               // scratch: per tile
  std::vector<std::vector<float>> by_bin;       // scratch: wholly seen tiles' msd per bin
};

// How many pixels of each tile of kChangeTilePx (the grid measure_change uses) `mask` (CV_8U, 255
// where the camera sees) holds: CV_8U, one per tile.
[[nodiscard]] cv::Mat seen_pixels_per_tile(const cv::Mat& mask);

// Back to a camera never seen: no reference, no noise learnt.
void forget(CameraChange& c);

// This set's grey image of the camera (CV_8U, of the mask's size) against its reference:
// `changed`, `whole` and `changed_fraction` for this set, the noise learnt, and the reference
// renewed where the image changed.
void measure_change(const cv::Mat& gray, const cv::Mat& seen_per_tile, CameraChange& c);

}  // namespace omnicap::pipeline::detail
