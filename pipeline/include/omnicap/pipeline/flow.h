#pragma once
// Flow between neighbouring rectified images (Schroers Sec. 4.2, Eq. 10): the dense
// correspondence from image i to image j, found by optical flow after pre-aligning j onto i with
// the homography of the plane at infinity, so that the flow only has to find the parallax of near
// content. OpenCV's DIS flow, with its variational refinement (the Brox-style energy of Eq. 10)
// for the `best` preset.
//
// Threading: ring_homography is pure. A NeighbourFlow keeps its OpenCV solvers and buffers: one
// thread uses it at a time; run one per worker for pairs in parallel.

#include <cstdint>
#include <string_view>

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <opencv2/video/tracking.hpp>

#include "omnicap/core/camera_types.h"
#include "omnicap/core/error.h"

namespace omnicap::pipeline {

/// Speed against accuracy (shared/spec/interfaces.md, `omnicap render --quality`).
enum class FlowPreset : std::uint8_t {
  preview,   ///< DIS ultrafast
  balanced,  ///< DIS medium
  best,      ///< DIS medium, then variational refinement
};

[[nodiscard]] std::string_view to_string(FlowPreset preset);
/// "preview", "balanced" or "best"; otherwise an error naming the choices.
[[nodiscard]] Result<FlowPreset> parse_flow_preset(std::string_view name);

/// The homography taking a pixel of the ideal camera at ring angle `alpha_to` to the pixel of the
/// ideal camera at `alpha_from` that looks the same way: K R(alpha_from) R(alpha_to)^T K^-1
/// (Eq. 10 for two ideal cameras, shared/spec/geometry.md poses). Exact for points at infinity.
[[nodiscard]] Eigen::Matrix3d ring_homography(const Intrinsics& ideal, double alpha_from_rad,
                                              double alpha_to_rad);

class NeighbourFlow {
 public:
  explicit NeighbourFlow(FlowPreset preset);

  /// For every pixel p of `from`, where the same scene point is in `to`, as absolute pixel
  /// coordinates of `to` (`out`: CV_32FC2, from's size). `from` and `to` are rectified images of
  /// one size (8-bit, grey or BGR); `to_from` is ring_homography(ideal, alpha_from, alpha_to).
  /// Where `to` has nothing to match (outside its view) the result is the homography's guess.
  /// Reuses its buffers between calls of one size.
  [[nodiscard]] Result<void> compute(const cv::Mat& from, const cv::Mat& to,
                                     const Eigen::Matrix3d& to_from, cv::Mat& out);

  [[nodiscard]] FlowPreset preset() const noexcept { return preset_; }

 private:
  FlowPreset preset_;
  cv::Ptr<cv::DISOpticalFlow> dis_;
  cv::Ptr<cv::VariationalRefinement> refine_;
  cv::Mat from_gray_, to_gray_, warped_, flow_;
};

}  // namespace omnicap::pipeline
