#pragma once
// The omnistereo renderer (Schroers et al. Sec. 4.2, issue 6): one synchronized set of camera
// images in, the stereo pair and K head-motion slices of shared/spec/geometry.md out.
//
//   rectify (rectify.h) -> correspondences between neighbours, both directions (flow.h, or a
//   baseline's) -> interpolation along each point's trajectory (Eq. 6-9, 11-12), sliced.
//
// Slice mapping (the default method). A slice at column angle omega_u needs, for each ring angle
// alpha between cameras i and j = i + 1, one column of the intermediate view L(alpha, .). Rather
// than synthesizing that view, every source pixel p of I_i with correspondence q in I_j is mapped
// straight into the slice, at the time t* (ring angle alpha_i + t* (alpha_j - alpha_i), hence its
// slice column) at which it crosses omega_u, and the row of its cylindrical height then.
// Trajectories::at_depth (balanced and best): Eq. 6 with phi_d at the point's own depth, where
// linear interpolation is exact: the point where the rays of p and q cross is placed where the
// slice's ring camera sees it (ring_trajectory.h). The rays start where the rig's poses put the
// cameras: the rectification turns each camera to its ideal orientation but cannot move it, so
// a measured rig's cameras a few millimetres off the ring are crossed from where they are
// (bench_omnistereo --perturb 0.5,2,1 --calibrated, on near objects).
// Trajectories::at_infinity (preview): Eq. 8-9, d -> infinity, the paper's approximation: in phi
// space it moves linearly, omega(t) = (1 - t) omega(p) + t omega(q), s(t) likewise (Eq. 11 with t
// of Eq. 7), so it crosses omega_u at t* = (omega(p) - omega_u) / (omega(p) - omega(q)) at row cy +
// s(t*); its error grows as points come nearer (Sec. 5.4: 1.1 px at 1 m on a 512-pixel camera,
// `omnicap analyze interp-error`; on near objects, bench_omnistereo --trajectories at-infinity).
// The pixel grid of the strip of I_i that crosses omega_u is rasterized as triangles into the
// slice (each pixel's footprint is covered: no holes), weighted by 1 - t* (Eq. 12), and the same
// from I_j backwards with weight t*; the sum is normalized by the weights. A triangle that spans a
// depth edge (its corners move by different amounts) is torn rather than stretched, a z-test keeps
// the nearer surface where the warp folds over, and correspondences that fail the
// forward-backward check are not used. Slice pixels that nothing reaches have no support and are
// reported (SliceCoverage). Most of them are disoccluded background beside a near object, which one
// camera sees and the other hides (so the forward-backward check failed): a second pass over each
// slice row fills them from the supported pixels beside them, sampling the cameras where they see
// the pixel's ray at the parallax of the nearer one (point_on_slice_ray) where both cameras agree
// there (a gap in the nearer surface) or where one camera's sample has the nearer one's colour (the
// nearer surface's edge, which the torn triangles leave short), else at the farther one's (the
// background), taking the camera whose sample matches it, or both samples' blend there where
// neither does; where nothing supported is within RenderTuning::fill_reach_deg, or no camera sees
// the hypothesis, they keep the homography-only value, not the blend at infinity, which ghosts the
// near object into its own halo (bench_omnistereo --scene indoor --save DIR shows the halo in the
// support masks). Correspondences are computed only in the strips the slices need.
//
// The other methods, for comparison (the speed-against-error benchmark):
//  - reference: the straightforward method: the full intermediate view at every slice column's
//    ring angle (every pixel of the strips forward-warped, with the same triangles, z-test and
//    weights), then its column u cut out. The view is held in phi space (omega, s), where that
//    column is one column of pixels: warping it back to image coordinates first would add a
//    resampling that blurs the reference.
//  - homography_only: the correspondence of the plane at infinity (u = 0 in Eq. 10; Fig. 10).
//  - nearest_camera: the column of the nearest camera, no interpolation.
//  - depth_sgbm: correspondences from OpenCV SGBM depth between neighbours (Sec. 6).
//
// Quality presets (RenderSettings::quality): preview is DIS flow (ultrafast). balanced and best
// start from the correspondence of SGBM depth between the neighbours (depth_correspondence.h)
// rather than from DIS: coarse-to-fine flow loses small near objects that move far
// (bench_omnistereo --scene indoor, PSNR on near objects), and Eq. 10 is not convex, so it needs
// a good start. balanced matches at half size and takes the repaired matches as they are; best
// matches at up to 512 px wide and refines them with the variational refinement of Eq. 10. Both
// first give the nearer surface back the matches at depth edges where block matching carried the
// farther one's flow across the edge, where the nearer flow clearly matches better
// (repair_flow_edges in flow.h; the fattened nearer edges it leaves are what the z-test keeps a
// silhouette's rim with): what makes them more accurate than the depth baseline they start from.
// The stereo is asked only for the strip around the slice columns and for the rows that need flow
// (skip_agreeing_flow).
//
// Threading: create() is pure. An OmnistereoRenderer keeps its tables, solvers and buffers; one
// thread calls render() at a time, which uses `threads` workers of its own. Its own buffers are
// made once; the cv::Mat images OpenCV makes inside a render come from the Mat pool where the
// program installed it (mat_pool.h: omnicap and omnicapd do), so a warm set takes no image
// memory from the heap. What still allocates per set is OpenCV's bookkeeping outside cv::Mat
// (a filter engine and its vectors per Sobel or resize call, DIS's internal containers), fewer
// with the pool than without (tests/pipeline/allocation_test.cpp prints both counts).
//
// The stages are in pipeline/stereo/src: renderer_plan.h (the tables create() makes),
// slice_correspondence.h (the correspondences and their forward-backward check),
// slice_rasterizer.h (slice mapping and the reference mode), disocclusion_fill.h (the second pass,
// and the nearest-camera baseline), camera_samples.h (a slice column's point sampled in a pair's
// cameras) and slice_coverage.h (SliceCoverage).

#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <opencv2/core.hpp>

#include "omnicap/config/rig.h"
#include "omnicap/core/camera_types.h"
#include "omnicap/core/error.h"
#include "omnicap/core/ring_camera.h"
#include "omnicap/pipeline/flow.h"

namespace omnicap::pipeline {

enum class RenderMethod : std::uint8_t {
  slice_mapping,
  reference,
  homography_only,
  nearest_camera,
  depth_sgbm,
};

/// "slice-mapping", "reference", "homography-only", "nearest-camera", "depth-sgbm".
[[nodiscard]] std::string_view to_string(RenderMethod method);
[[nodiscard]] Result<RenderMethod> parse_render_method(std::string_view name);

/// How a correspondence's point moves between the two cameras of a pair (Schroers Sec. 4.2).
enum class Trajectories {
  /// at_infinity for preview, at_depth for balanced and best: with preview's flow the exact
  /// trajectory gains little and costs a quarter more slice time in the live preview's 33 ms
  /// (bench_omnistereo --presets preview --scales 0.25 --trajectories at-depth).
  by_preset,
  /// Eq. 6 with phi_d at the point's own depth, triangulated from the match: exact for every
  /// depth, and far better than at_infinity on near objects (bench_omnistereo --scales 0.5
  /// --trajectories at-infinity against at-depth).
  at_depth,
  /// Eq. 8-9, d -> infinity: linear in the cylindrical phi space, whatever the depth. The
  /// paper's approximation, whose error grows as points come nearer (Sec. 5.4, Fig. 7;
  /// `omnicap analyze interp-error`).
  at_infinity,
};
/// "by-preset", "at-depth", "at-infinity".
[[nodiscard]] std::string_view to_string(Trajectories trajectories);
[[nodiscard]] Result<Trajectories> parse_trajectories(std::string_view name);
/// What by_preset means for `quality`; the others are themselves.
[[nodiscard]] Trajectories resolve(Trajectories trajectories, FlowPreset quality);

struct RenderSettings {
  FlowPreset quality = FlowPreset::balanced;
  Trajectories trajectories = Trajectories::by_preset;
  RenderMethod method = RenderMethod::slice_mapping;
  double ipd_m = 0.064;
  /// Working scale S, 0 < S <= 1 (shared/spec/interfaces.md `--scale`).
  double scale = 1;
  /// K head-motion slices at omega evenly spaced over [-max_omega, +max_omega]; 0 = none,
  /// otherwise at least 2.
  int head_motion_slices = 0;
  double max_omega_rad = 0;
  /// Skip the flow where the pre-aligned neighbours already agree (distant or textureless
  /// content): the homography is the correspondence there (issue 6, item 5).
  bool skip_agreeing_flow = true;
  /// Worker threads of render(); 0 = one per core.
  unsigned threads = 0;
  /// The niceness of render()'s own workers (WorkerPool); the caller's thread keeps its own.
  int worker_nice = 0;
  /// Temporal reuse (issue 31), for a sequence of sets of the rig (the live preview, a take):
  /// the bands of each strip whose content neither camera of the direction saw change since
  /// their correspondence was computed (beyond the camera's sensor noise, which the renderer
  /// measures from set to set) keep it; the rest is computed as without. A camera whose image
  /// changed as a whole (a cut, a large exposure change, a moved camera) has its pairs computed
  /// afresh; forget_history() makes the next set start from scratch. The first set is computed
  /// whole, and so is the second where its cameras' noise cannot be told yet. Off: every set
  /// is computed on its own. For slice mapping and the reference mode.
  bool reuse = false;
  /// With reuse, for slice mapping: a pair whose correspondences were all kept keeps its pixels
  /// of the slices too (as drawn before the fill of unsupported pixels, which runs every set),
  /// drawn from content within the cameras' noise of what they see now; only what changed is
  /// drawn again. For the live preview, where that is the time it needs. Off (a take's render),
  /// every set's pixels are its own frames' samples, so that the output's grain moves as the
  /// footage's does instead of standing still.
  bool reuse_pixels = false;
  /// With reuse, for the preview preset (DIS): a strip computed again because its content
  /// changed starts from its flow of the set before instead of from none. Off by default: on
  /// the moving scene it scored 1.6 dB below a set from scratch on the walker in one set of three
  /// (TemporalReuse's preview case, which holds within 0.3 dB without it); bench_reuse --warm.
  bool warm_start = false;
};

/// One output slice.
struct SliceInfo {
  std::string name;  ///< "left", "right", "slice_00", ...
  double omega_rad = 0;
  double column_u = 0;  ///< u = cx + fx tan(omega) of the working-scale ideal camera
};

/// Wall-clock time of each stage of one render() call.
struct StageTimings {
  double rectify_ms = 0;
  double flow_ms = 0;   ///< correspondences (flow, SGBM or homography), both directions
  double slice_ms = 0;  ///< interpolation and slicing
  double total_ms = 0;
};

/// Where a slice had no support: no correspondence from either neighbour reached the pixel
/// although both cameras see its direction (objects closer than the minimum visible depth,
/// content one camera sees alone, failed forward-backward checks). Those pixels are filled from
/// the supported ones beside them where one camera's sample fits (see the header's comment), or
/// hold the homography-only value. Apart from them: pixels out of view, whose direction (at
/// infinity) one of the two cameras does not see at all (the corners above and below the cameras'
/// vertical field of view at large omega); they hold what the other camera sees there, or black.
struct SliceCoverage {
  double unsupported_fraction = 0;  ///< of the slice's pixels
  double out_of_view_fraction = 0;  ///< of the slice's pixels
  /// Bounding boxes (slice pixels) of the connected unsupported areas of at least
  /// kMinReportedRegionPx pixels, largest first, at most kMaxReportedRegions.
  std::vector<cv::Rect> unsupported_regions;
};
inline constexpr int kMinReportedRegionPx = 16;
inline constexpr std::uint8_t kSupported = 255;
inline constexpr std::uint8_t kOutOfView = 128;
inline constexpr std::uint8_t kUnsupported = 0;
inline constexpr std::size_t kMaxReportedRegions = 32;

/// How much of the images the correspondence stage worked on (issue 6, item 5; issue 31).
struct FlowUsage {
  double strip_fraction = 0;    ///< of all camera pixels (both directions): inside the strips
  double flowed_fraction = 0;   ///< of all camera pixels: where flow was computed
  double skipped_fraction = 0;  ///< of the strips: skipped because the neighbours agreed
  double reused_fraction = 0;   ///< of the strips: kept from an earlier set (RenderSettings::reuse)
  /// With reuse: the cameras (rig indices) whose image changed as a whole since the last set,
  /// whose pairs were computed afresh (not counted on a set with nothing before it).
  std::vector<int> changed_cameras;
};

struct RenderResult {
  /// One per slices(), slice_size() each, of the input frames' type (8- or 16-bit, 1 or 3
  /// channels).
  std::vector<cv::Mat> slices;
  /// One per slice, CV_8UC1: kSupported where the interpolation had support, kUnsupported where
  /// not, kOutOfView where one of the two cameras does not see that direction (SliceCoverage).
  std::vector<cv::Mat> support;
  std::vector<SliceCoverage> coverage;
  FlowUsage flow_usage;
  /// With RenderSettings::reuse_pixels: the share of the slices' columns kept from the set
  /// before (their pairs' correspondences all kept).
  double kept_columns_fraction = 0;
  StageTimings timings;
};

/// Called from render()'s thread between steps: the stage ("rectify", "flow", "slice") and the
/// fraction of the whole render done, in [0, 1].
using RenderProgress = std::function<void(std::string_view stage, double fraction)>;

class OmnistereoRenderer {
 public:
  /// Checks the settings against the rig (eye angle possible, |omega| below the ideal camera's
  /// half field of view, K and the scale) and precomputes the rectification tables and the
  /// strips. Fails naming the setting and the reason.
  [[nodiscard]] static Result<std::unique_ptr<OmnistereoRenderer>> create(
      const config::Rig& rig, const RenderSettings& settings);

  ~OmnistereoRenderer();
  OmnistereoRenderer(const OmnistereoRenderer&) = delete;
  OmnistereoRenderer& operator=(const OmnistereoRenderer&) = delete;

  /// frames[i] is camera i of the rig at its own full size; all of one type. Fails naming the
  /// camera whose frame does not fit. `out` is reused: pass the same one every set.
  [[nodiscard]] Result<void> render(std::span<const cv::Mat> frames, RenderResult& out,
                                    const RenderProgress& progress = {});

  /// With RenderSettings::reuse: the next render() keeps nothing from the sets before it, the
  /// cameras' noise learnt included, so that it and the sets after it are rendered as if they
  /// were the first (a seek, another take, a take render's key set).
  void forget_history();

  /// left, right, then the head-motion slices.
  [[nodiscard]] const std::vector<SliceInfo>& slices() const;
  [[nodiscard]] const Intrinsics& ideal() const;  ///< at the working scale
  /// Camera `camera`'s frame of the last render() at the working scale, before its
  /// rectification (area-averaged, what the renderer worked from): for thumbnails that need not
  /// read the full frame again. Empty at scale 1 (the frame itself) and before the first
  /// render(). Valid until the next render(); camera < the rig's cameras.
  [[nodiscard]] const cv::Mat& scaled_frame(std::size_t camera) const;
  [[nodiscard]] SliceSize slice_size() const;
  [[nodiscard]] double eye_angle_rad() const;
  [[nodiscard]] const RenderSettings& settings() const;

 private:
  struct Impl;
  explicit OmnistereoRenderer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace omnicap::pipeline
