#pragma once
// Flow between neighbouring rectified images (Schroers Sec. 4.2, Eq. 10): the dense
// correspondence from image i to image j, found by optical flow after pre-aligning j onto i with
// the homography of the plane at infinity, so that the flow only has to find the parallax of near
// content. OpenCV's DIS flow, with its variational refinement (the Brox-style energy of Eq. 10)
// for the `best` preset.
//
// Threading: ring_homography is pure. A NeighbourFlow keeps its OpenCV solvers and buffers: one
// thread uses it at a time; run one per worker for pairs in parallel.

#include <algorithm>
#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string_view>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <opencv2/video/tracking.hpp>

#include "omnicap/core/camera_types.h"
#include "omnicap/core/error.h"

namespace omnicap::pipeline {

/// Speed against accuracy (shared/spec/interfaces.md, `omnicap render --quality`).
enum class FlowPreset : std::uint8_t {
  preview,   ///< DIS ultrafast, its patches kPreviewPatchStride apart
  balanced,  ///< DIS medium; in the renderer SGBM depth at half size instead, repaired at
             ///< its depth edges (repair_flow_edges; slice_correspondence.cpp,
             ///< stereo_downscale)
  best,      ///< DIS medium, then variational refinement; in the renderer the refinement
             ///< starts from SGBM depth instead (up to 512 px wide), repaired first
};

/// The preview preset's DIS patch stride (OpenCV's ultrafast has 4; its patches are 8 px).
inline constexpr int kPreviewPatchStride = 6;

[[nodiscard]] std::string_view to_string(FlowPreset preset);
/// "preview", "balanced" or "best"; otherwise an error naming the choices.
[[nodiscard]] Result<FlowPreset> parse_flow_preset(std::string_view name);

/// The homography taking a pixel of the ideal camera at ring angle `alpha_to` to the pixel of the
/// ideal camera at `alpha_from` that looks the same way: K R(alpha_from) R(alpha_to)^T K^-1
/// (Eq. 10 for two ideal cameras, shared/spec/geometry.md poses). Exact for points at infinity.
[[nodiscard]] Eigen::Matrix3d ring_homography(const Intrinsics& ideal, double alpha_from_rad,
                                              double alpha_to_rad);

/// When to skip the flow (issue 6, item 5): the strip is cut into `bands` bands of rows, and a
/// band whose every tile (about tile_px square) of the pre-aligned neighbours differs by less
/// than `max_mean_abs_diff` grey levels on average needs no flow: its content is far away or has
/// no texture, and the homography is its correspondence. Runs of bands that need flow are
/// computed together, with context rows around them.
struct FlowSkip {
  bool enabled = false;
  int bands = 8;
  int tile_px = 16;
  double max_mean_abs_diff = 2.0;
};

/// What a strip computation did, in pixels of `from`.
struct FlowStripStats {
  std::size_t strip_px = 0;    ///< the strip's area
  std::size_t flowed_px = 0;   ///< where flow was computed (inner rows, without context)
  std::size_t skipped_px = 0;  ///< where the homography was taken because the images agreed
  std::size_t reused_px = 0;   ///< where an earlier set's result was kept (FlowReuse)
};

/// What compute_strip keeps of one direction between sets for temporal reuse (FlowReuse): per
/// band of the strip (FlowSkip::bands), whether `out`'s rows of it hold a result, and the boxes
/// of `from` and of `to` (pixels) that result was computed from: the band's rows with their
/// context over the flow's window, and where the pre-alignment took them from in `to`. Empty at
/// first; compute_strip fills it and starts it afresh when the images' size or the window
/// changes. One per direction, used by one thread at a time.
struct StripHistory {
  struct Band {
    bool valid = false;  ///< `out`'s rows of the band hold a result computed from the boxes
    int c0 = 0, c1 = 0;  ///< the rows of `from` compared: the band and its context rows
    cv::Rect from_box, to_box;
  };
  std::vector<Band> bands;
  cv::Size image;
  int window_x0 = 0, window_x1 = 0;
  /// The window's flow as DIS last computed it (FlowReuse::warm_start), or empty.
  cv::Mat flow;
};

/// A camera's sensor noise as temporal reuse sees it: the mean squared difference of grey
/// levels between two frames of still content, for each of kBins bands of brightness (shot
/// noise grows with the signal), as the renderer measures it from set to set.
struct FrameNoise {
  static constexpr int kBins = 8;
  /// A tile changed where its mean squared difference exceeds kFactor times its brightness's
  /// noise plus kFloor: over a tile of 64 pixels still content's stays well below three times
  /// its noise (a chi-squared of 64 degrees is 1 +- 0.18 of its mean; fewer where resampling
  /// correlates the pixels), and kFloor keeps noiseless images (the sim's default) from calling
  /// a grey level's rounding a change.
  static constexpr float kFactor = 3;
  static constexpr float kFloor = 1;
  std::array<float, kBins> mean_square_diff{};

  [[nodiscard]] static int bin(float brightness) {
    return std::clamp(static_cast<int>(brightness) * kBins / 256, 0, kBins - 1);
  }
  /// Whether a tile of mean grey level `brightness` and mean squared difference `msd` from its
  /// earlier self changed beyond this noise.
  [[nodiscard]] bool changed(float brightness, float msd) const {
    return msd > kFactor * mean_square_diff[static_cast<std::size_t>(bin(brightness))] + kFloor;
  }
};

/// Temporal reuse (issue 31): a band of the strip whose inputs did not change keeps the result
/// it has (its rows of compute_strip's `out`, which the caller passes back unchanged from the
/// last call). The caller judges the images' change, once per camera and set, as a map of
/// tiles of change_tile_px square (CV_8U, non-zero where the tile changed beyond the camera's
/// noise: FrameNoise::changed); a band changed where a changed tile of `from` meets its rows
/// (with their context) over the flow's window, or one of `to` meets where the pre-alignment
/// takes those from. A tile must be marked in the first set that differs from what it held when
/// it was last marked (the renderer's change maps do: pipeline/stereo/src/temporal_reuse.h), so
/// that a kept band's inputs never drift from what it was computed from.
struct FlowReuse {
  StripHistory* history = nullptr;        ///< nullptr: everything is computed
  const cv::Mat* from_changed = nullptr;  ///< nullptr: every tile of `from` changed
  const cv::Mat* to_changed = nullptr;    ///< nullptr: every tile of `to` changed
  int change_tile_px = 8;
  bool reset = false;  ///< compute every band (a cut, a moved camera): the history is renewed
  /// DIS (no initial correspondence): a strip computed again starts from its last flow
  /// (history->flow) instead of from none, unless `reset`.
  bool warm_start = false;
};

/// The pre-alignment of a strip of `from` (the columns [x0, x1) a slice needs): `to` seen from
/// `from` as if everything were at infinity, over the flow's window, which is the strip widened
/// by context_left and context_right columns where the image has them (a match can only be
/// found inside the window, so it must reach as far as near content moves). Made once per
/// direction and image size: remap tables are 5 times faster per frame than warpPerspective.
struct StripAlignment {
  cv::Size image;
  int x0 = 0, x1 = 0;                    ///< the strip
  int window_x0 = 0, window_x1 = 0;      ///< the flow's window
  std::array<float, 9> to_from;          ///< H, row-major: `to`'s pixels to `from`'s
  std::array<float, 9> to_from_inverse;  ///< H^-1
  cv::Mat map_xy, map_frac;              ///< cv::remap tables (CV_16SC2, CV_16UC1)
};

/// A homography (row-major, as in StripAlignment) applied to pixel (x, y). Float is enough:
/// coordinates of a few thousand pixels keep 1e-4 px.
inline cv::Vec2f apply_homography(const std::array<float, 9>& h, float x, float y) {
  const float w = 1 / (h[6] * x + h[7] * y + h[8]);
  return {(h[0] * x + h[1] * y + h[2]) * w, (h[3] * x + h[4] * y + h[5]) * w};
}

/// The alignment of strip [x0, x1) for images of size `image`; `to_from` is
/// ring_homography(ideal, alpha_from, alpha_to). Fails for a strip outside the image.
[[nodiscard]] Result<StripAlignment> make_strip_alignment(cv::Size image,
                                                          const Eigen::Matrix3d& to_from, int x0,
                                                          int x1, int context_left,
                                                          int context_right);

/// Settings of repair_flow_edges. Pixels, of the images the flow is between.
struct FlowEdgeRepair {
  int reach_px = 3;          ///< neighbours looked at, along the row and the column, each side
  float edge_px = 0.5F;      ///< a neighbour whose flow differs by more (either component)
  float better = 0.8F;       ///< a neighbour's flow is taken where its cost is below this share
  float min_gain = 12.0F;    ///< of p's own, and lower by this many grey levels: a smaller gain
                             ///< is noise, and smooth content matches every flow about as well
                             ///< (bench_omnistereo --presets best --scales 0.25, near objects)
  int window_radius_px = 1;  ///< the matching window: (2r + 1) squared pixels, shiftable by r
  /// Only a neighbour's flow longer than p's own is tried. Between pre-aligned images the flow
  /// is the parallax, so that gives the nearer surface back the pixels the farther one took and
  /// leaves a fattened nearer edge as it is: for rendering, a pixel at a silhouette (its colour
  /// mixes both surfaces) is better carried by the nearer surface, which the z-test then keeps
  /// in front, than by the background, which thins the rim (bench_omnistereo --presets best
  /// --scales 0.25,0.5, near objects).
  bool longer_only = true;
};

/// Buffers of repair_flow_edges, kept between calls (no allocation once sized).
struct FlowEdgeBuffers {
  cv::Mat from, to, flow;  // CV_32F copies of the images, the flow as it was
};

/// Foreground fattening and its opposite at the flow's edges: a correspondence from block
/// matching or from a smoothness-regularized flow carries the flow of the nearer surface a few
/// pixels onto the farther one (or the reverse), because a window over the edge is matched as
/// one (FlowEdgeRepair::longer_only repairs the reverse alone). At each pixel `flow` (CV_32FC2: the
/// match of `from`'s pixel p is p + flow(p) in `to`, both CV_8UC1 of flow's size) where a neighbour
/// within reach has a different flow, each such neighbour's flow is tried at p with the lowest mean
/// absolute difference over the windows that hold p (shiftable windows: one that does not straddle
/// the edge can be chosen), and the best is taken where it clearly beats p's own. One pass, from
/// the flow as it was (the result does not depend on the order of the pixels). Returns how many
/// pixels changed.
std::size_t repair_flow_edges(const cv::Mat& from, const cv::Mat& to, cv::Mat& flow,
                              const FlowEdgeRepair& settings, FlowEdgeBuffers& buffers);

/// Where compute_strip gets its starting correspondence from (the renderer's `balanced` and
/// `best`: stereo depth). Asked once the bands that need no flow are known, for each run of
/// rows that needs it.
class InitialCorrespondence {
 public:
  /// A correspondence of compute_strip's `out` form for the whole of `from` (CV_32FC2, from's
  /// size), meaningful at least in `rows` and the alignment's window columns.
  [[nodiscard]] virtual Result<const cv::Mat*> for_rows(cv::Range rows) = 0;

 protected:
  InitialCorrespondence() = default;
  InitialCorrespondence(const InitialCorrespondence&) = default;
  InitialCorrespondence& operator=(const InitialCorrespondence&) = default;
  ~InitialCorrespondence() = default;
};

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

  /// The same for the strip `alignment` was made for (make_strip_alignment): `out` becomes
  /// from.rows x (x1 - x0), pixel (x, y) of it holding the match of from's pixel (x0 + x, y).
  /// `from_gray` and `to_gray` are 8-bit grey, of the size the alignment was made for. With
  /// skip.enabled, bands where the pre-aligned images agree take the homography without
  /// computing flow. With `initial`, DIS is not run: the initial matches, their depth edges
  /// repaired (repair_flow_edges), are the flow, and for the `best` preset the starting point of
  /// the variational refinement.
  /// With reuse.history, the bands whose inputs did not change since the last call keep their
  /// rows of `out` (FlowReuse): pass the same `out` and history every set of a sequence.
  [[nodiscard]] Result<FlowStripStats> compute_strip(const cv::Mat& from_gray,
                                                     const cv::Mat& to_gray,
                                                     const StripAlignment& alignment,
                                                     const FlowSkip& skip, cv::Mat& out,
                                                     InitialCorrespondence* initial = nullptr,
                                                     const FlowReuse& reuse = {});

  [[nodiscard]] FlowPreset preset() const noexcept { return preset_; }

 private:
  void from_initial(const cv::Mat& initial, const StripAlignment& alignment, int c0, int c1);
  // A DIS solver for initial flows of `size` only: OpenCV 4.6's DIS, once given an initial
  // flow (a flow of the image's size passed in), crashes on a later call of another size.
  [[nodiscard]] cv::DISOpticalFlow& warm_dis(cv::Size size);
  [[nodiscard]] Result<void> flow_by_bands(const cv::Mat& from_strip, int inner, int width,
                                           const FlowSkip& skip, const StripAlignment& alignment,
                                           InitialCorrespondence* initial, const FlowReuse& reuse,
                                           std::span<bool> computed, FlowStripStats& stats);

  FlowPreset preset_;
  cv::Ptr<cv::DISOpticalFlow> dis_;
  std::vector<std::pair<cv::Size, cv::Ptr<cv::DISOpticalFlow>>> warm_dis_;
  cv::Ptr<cv::VariationalRefinement> refine_;
  FlowEdgeBuffers edge_buffers_;
  cv::Mat from_gray_, to_gray_, warped_, flow_, band_from_, band_to_, band_flow_, diff_, tiles_;
};

}  // namespace omnicap::pipeline
