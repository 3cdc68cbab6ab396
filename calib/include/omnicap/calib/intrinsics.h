#pragma once
// A camera's lens from views of a board (issue 26, `omnicap calibrate intrinsics`): each view's
// corners found and screened (board not found, blurred, too oblique, too few corners), then
// OpenCV's calibration over the views that pass (cv::calibrateCamera, 5-parameter k1 k2 p1 p2 k3
// model, or cv::fisheye::calibrate), views whose error stands out from the rest dropped and the
// estimate redone once, and where the corners fell over the image (the coverage).
//
// Threading: detect_view, calibrate_intrinsics, coverage_of and coverage_image are pure (OpenCV
// may use its own worker threads inside a call) and may be called from any thread,
// concurrently; for_each_index runs its work on threads of its own.

#include <array>
#include <cstddef>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <opencv2/core.hpp>

#include "omnicap/calib/board.h"
#include "omnicap/config/board.h"
#include "omnicap/core/camera_types.h"
#include "omnicap/core/error.h"

namespace omnicap::calib {

struct IntrinsicsOptions {
  /// The lens model estimated (core's LensModel: the rig file's `distortion` or `fisheye`).
  LensModel model = LensModel::pinhole;
  /// A camera needs at least this many usable views.
  int min_views = 8;
  /// A view needs at least this many corners (ChArUco boards may be partly seen), and corners
  /// spanning at least min_corner_area of the board's area in the image's terms.
  int min_corners = 8;
  /// A view whose board edges rise over more pixels than this is rejected as blurred
  /// (edge_width_px).
  double max_edge_width_px = 5.0;
  /// A view whose board is turned further than this from facing the camera (angle between its
  /// normal and the line of sight to its centre, from the camera's nominal intrinsics) is
  /// rejected as too oblique: the corners' localisation degrades beyond it.
  double max_tilt_deg = 70.0;
  /// After a first estimate, views whose RMS error exceeds this many times the median view's
  /// (and 0.5 px) are dropped and the estimate is redone once.
  double outlier_factor = 3.0;
};

/// One view of a camera, screened.
struct ViewDetection {
  std::string name;  // the view's file name, for messages
  /// The corners, when the view is usable (`rejected` empty).
  std::optional<BoardCorners> corners;
  /// Why the view is not used ("board not found", "blurred: edges 6.1 px wide (at most 4)",
  /// "too oblique: board turned 78.0 deg (at most 70)", "too few corners: 5 (at least 8)"), or
  /// empty when it is.
  std::string rejected;
  double edge_width_px = 0;  // when the board was found
  double tilt_deg = 0;       // when the board was found
};

/// Finds and screens the board in one view (8-bit grey, the camera's size). `nominal` (the rig
/// file's intrinsics) gives the tilt. Pure; any thread.
[[nodiscard]] ViewDetection detect_view(const config::Board& board, std::string name,
                                        const cv::Mat& grey, const Intrinsics& nominal,
                                        const IntrinsicsOptions& options);

/// Where the corners of the used views fell, on a grid of kCoverageCols x kCoverageRows cells
/// over the image.
inline constexpr int kCoverageCols = 8;
inline constexpr int kCoverageRows = 6;
struct Coverage {
  std::array<int, kCoverageCols * kCoverageRows> corners{};  // per cell, row-major
  int cells_filled = 0;
  /// The cells along the image's border that hold corners, of the 2 (cols + rows) - 4 there.
  int border_cells_filled = 0;
  /// The image's corner cells without any corner: "top-left", "top-right", "bottom-left",
  /// "bottom-right".
  std::vector<std::string> empty_corners;
  /// Poor when a corner cell is empty or fewer than 75 % of the cells hold corners: the lens
  /// is then extrapolated where distortion is largest.
  bool poor = false;
  /// One line: "40 of 48 cells hold corners, 20 of 24 border cells; no corners in the top-left
  /// corner".
  std::string summary;
};

/// The coverage of the corners of the usable views over a width x height image. Pure; any
/// thread.
[[nodiscard]] Coverage coverage_of(const std::vector<ViewDetection>& views, int width, int height);

/// The coverage picture: the image's area (scaled to at most max_width pixels wide) with each
/// used view's corners as dots (one colour per view), the grid of coverage_of with its empty
/// cells tinted red, and a caption. 8-bit BGR. Pure; any thread.
[[nodiscard]] cv::Mat coverage_image(const std::vector<ViewDetection>& views, int width, int height,
                                     const std::string& caption, int max_width = 800);

struct ViewError {
  std::string name;
  double rms_px = 0;
  int corners = 0;
};

/// A camera's estimated lens.
struct CameraIntrinsics {
  Intrinsics intrinsics;         // width and height those of the views
  Distortion distortion;         // the model asked for (distortion.model) and its coefficients
  double rms_px = 0;             // over every corner of the used views
  std::vector<ViewError> views;  // the used views, in input order
  /// Views dropped after the first estimate, with the reason ("reprojection error 2.31 px, over
  /// 3 x the median 0.12 px").
  std::vector<std::pair<std::string, std::string>> dropped;
  Coverage coverage;
};

/// Estimates the lens of camera `camera` from its screened views (those with `rejected` empty
/// are used; views dropped as outliers get `rejected` set). `nominal` gives the image size
/// (and nothing else: the estimate starts from OpenCV's own initialisation). Fails with
/// `where` = camera and the reason when fewer than options.min_views views are usable ("3
/// usable views of 20; at least 8 are needed") or OpenCV fails. Pure; any thread.
[[nodiscard]] Result<CameraIntrinsics> calibrate_intrinsics(std::string_view camera,
                                                            const config::Board& board,
                                                            std::vector<ViewDetection>& views,
                                                            const Intrinsics& nominal,
                                                            const IntrinsicsOptions& options);

/// Where the truth and an estimate of a lens differ most over the image (either model, the two
/// need not share one: core's undistort and distort follow each lens' own): the largest
/// distance between the pixels the two models project the same rays to, over a grid of about
/// step-pixel spacing (the estimate's back-projection of each grid pixel, projected by the
/// truth). Pure; any thread.
[[nodiscard]] double max_model_difference_px(const Intrinsics& truth_k, const Distortion& truth_d,
                                             const Intrinsics& estimate_k,
                                             const Distortion& estimate_d, int step = 16);

/// Runs work(i) for every i in [0, count) on `threads` threads of its own (0 = one per core),
/// each taking the next index; returns when all are done. work must be safe to run
/// concurrently for different indices. Call from any thread.
void for_each_index(std::size_t count, unsigned threads,
                    const std::function<void(std::size_t)>& work);

}  // namespace omnicap::calib
