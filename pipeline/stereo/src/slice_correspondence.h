#pragma once
// The omnistereo renderer's correspondence stage (omnistereo_renderer.h): for each direction of a
// neighbour pair (renderer_plan.h), the matches of its strip in the other camera (the flow; for
// balanced and best from the stereo they start from; or a baseline's), then for both directions
// of the pair at once the forward-backward check and the matches' phi-space coordinates, which
// the rasterizer (slice_rasterizer.h) reads.
//
// Threading: a CorrespondenceSolvers is used by one worker at a time; correspond() and
// finish_pair() may run on several workers for different directions and pairs.

#include <span>

#include <opencv2/core.hpp>

#include "omnicap/core/error.h"
#include "omnicap/pipeline/depth_correspondence.h"
#include "omnicap/pipeline/flow.h"
#include "omnicap/pipeline/omnistereo_renderer.h"
#include "renderer_plan.h"

namespace omnicap::pipeline::detail {

// A worker's solvers and the whole-image matches of its last stereo, reused from set to set.
struct CorrespondenceSolvers {
  CorrespondenceSolvers(FlowPreset preset, const SgbmOptions& stereo)
      : flow(preset), sgbm(stereo) {}
  NeighbourFlow flow;
  SgbmCorrespondence sgbm;
  cv::Mat full_corr;  // CV_32FC2, the image's size
};

// A direction's matches of one set, over its strip: rows x (x1 - x0).
struct DirectionMatches {
  cv::Mat corr;    // CV_32FC2: match in `to`, absolute pixels
  cv::Mat phi_to;  // CV_32FC4: (omega, s, sin omega, cos omega) of the match
  cv::Mat valid;   // CV_8U: 1 where the match may be used
  FlowStripStats stats;
};

// The stereo the solvers start balanced and best from (the depth baseline: at full size).
[[nodiscard]] SgbmOptions stereo_options(const RenderSettings& settings, int ideal_width);

// Direction d's matches of the set (`images`: one per camera), by the plan's method. With
// reuse.history (slice mapping and the reference mode), `out` holds the last set's matches and
// keeps them where the bands did not change (FlowReuse).
[[nodiscard]] Result<void> correspond(const RenderPlan& plan, const Direction& d,
                                      std::span<const CameraImages> images,
                                      CorrespondenceSolvers& solvers, DirectionMatches& out,
                                      const FlowReuse& reuse = {});

// Both directions of `pair` once both are matched: which matches may be used (both cameras see
// them and, with `check`, they pass the forward-backward check) and their phi-space coordinates.
void finish_pair(const RenderPlan& plan, const NeighbourPair& pair, bool check,
                 std::span<DirectionMatches> matches);

// What share of the images the stage worked on (RenderResult::flow_usage).
[[nodiscard]] FlowUsage flow_usage(const RenderPlan& plan,
                                   std::span<const DirectionMatches> matches);

}  // namespace omnicap::pipeline::detail
