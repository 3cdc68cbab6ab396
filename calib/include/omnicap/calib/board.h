#pragma once
// Calibration boards (config/board.h) in images: finding a board's inner corners to sub-pixel
// accuracy with OpenCV (calib3d for a chessboard, the aruco module for ChArUco), how sharp the
// found board is, and the printable image of a board (`omnicap calibrate board`).
//
// Corners are in OpenCV's pixel-centre convention (shared/spec/geometry.md); object points are
// in the board's frame of config/board.h (OpenCV's object frame, metres).
//
// Threading: every function here is pure (OpenCV may use its own worker threads inside a call);
// all may be called from any thread, concurrently.

#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "omnicap/config/board.h"
#include "omnicap/core/error.h"

namespace omnicap::calib {

/// The inner corners of a board found in one image, in matching order.
struct BoardCorners {
  std::vector<cv::Point2f> image;   // sub-pixel positions in the image
  std::vector<cv::Point3f> object;  // the same corners in the board frame, metres
  /// Each corner's index on the board, row by row from the top-left (j (cols - 1) + i); a
  /// ChArUco corner's index is its OpenCV id. A chessboard's are as OpenCV's detector ordered
  /// them, which may be the board turned by 180 degrees: any rigid relabelling of a plane is
  /// as good for calibration.
  std::vector<int> ids;
};

/// Finds the board's inner corners in an 8-bit grey image. A chessboard is found whole or not
/// at all (cv::findChessboardCornersSB, sub-pixel by construction); a ChArUco board's visible
/// corners are found through its markers (cv::aruco::detectMarkers, then
/// interpolateCornersCharuco, which refines them with cornerSubPix), so part of a board will do.
/// Fails with an empty `where` and a reason that starts "board not found" when there is
/// nothing to use. Pure; any thread.
[[nodiscard]] Result<BoardCorners> detect_board(const config::Board& board, const cv::Mat& grey);

/// How blurred a found board is: the width in pixels over which its edges rise, estimated as
/// the contrast of the board (5th to 95th percentile of the grey levels inside the corners'
/// hull) over the steepest gradients there (99th percentile of the Sobel magnitude). A sharp
/// edge measures about 2 px (a central difference spans two pixels); a Gaussian blur of
/// sigma s widens it to about 2.5 s. Returns 0 when the corners span no area. Pure; any
/// thread.
[[nodiscard]] double edge_width_px(const cv::Mat& grey, const std::vector<cv::Point2f>& corners);

/// A board drawn for printing at `dpi` dots per inch.
struct PrintedBoard {
  cv::Mat image;  // 8-bit grey: the board and a light margin of one square around it
  int dpi = 300;
  double pixels_per_m = 0;  // round(dpi / 0.0254), as the PNG's pHYs chunk says
  int square_px = 0;        // round(square_m pixels_per_m)
  int margin_px = 0;        // one square
  /// The size of a square, and of the whole image, when printed at pixels_per_m: the board's
  /// nominal square_m up to the rounding to whole pixels.
  double square_mm = 0;
  double width_mm = 0;
  double height_mm = 0;
};

/// The largest side of a printed board image, in pixels.
inline constexpr int kMaxPrintedBoardPx = 32768;

/// Draws the board at `dpi` (1 to 2400): squares of square_px pixels, a ChArUco board through
/// cv::aruco::CharucoBoard::draw (so that it is the board OpenCV's detector expects), framed by
/// a light margin of one square. Fails with `where` "--dpi" when the dpi is out of range or the
/// image would be larger than kMaxPrintedBoardPx, or a square smaller than 4 px. Pure; any
/// thread.
[[nodiscard]] Result<PrintedBoard> draw_board(const config::Board& board, int dpi);

/// The text written into the PNG and the log: the board's parameters and its printed size,
/// e.g. "charuco board 9 x 6 squares of 40 mm, markers 30 mm DICT_5X5_100; printed at 300 dpi:
/// square 40.05 mm, image 400.50 x 320.40 mm (with a margin of one square)". Pure; any thread.
[[nodiscard]] std::string describe_printed_board(const config::Board& board,
                                                 const PrintedBoard& printed);

/// The PNG file of a printed board: OpenCV's encoding plus a pHYs chunk (pixels_per_m in both
/// directions, unit metre) and tEXt chunks "Title" (describe_printed_board), "Board"
/// (config::board_to_yaml) and "Software", inserted after IHDR (PNG 1.2 specification, sections
/// 4.2.4.3 and 4.2.3.1). Pure; any thread.
[[nodiscard]] Result<std::vector<unsigned char>> board_png(const config::Board& board,
                                                           const PrintedBoard& printed);

}  // namespace omnicap::calib
