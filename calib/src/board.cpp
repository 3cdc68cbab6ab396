// Boards in images (detection, sharpness) and on paper (the printable PNG).

#include "omnicap/calib/board.h"

#include <zlib.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <opencv2/aruco/charuco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "charuco.h"

namespace omnicap::calib {
namespace {

/// Refines each corner with cornerSubPix
/// (docs.opencv.org/4.6.0/dd/d1a/group__imgproc__feature.html) in a window sized to its squares in
/// the image: `fraction` of the distance to its nearest neighbouring corner, 2 to 6 px either side.
/// findChessboardCornersSB's corners lean inwards where the lens bends the edges most, and
/// OpenCV's ChArUco windows may take in a marker's edge; both bias the fitted lens at the image's
/// corners, which this refinement removes (bench_calib_intrinsics, tests/calib/intrinsics_test).
void refine(const cv::Mat& grey, const config::Board& board, BoardCorners& c, double fraction) {
  const int cols = board.inner_cols();
  std::vector<int> index(static_cast<std::size_t>(cols * board.inner_rows()), -1);
  for (std::size_t n = 0; n < c.ids.size(); ++n)
    index[static_cast<std::size_t>(c.ids[n])] = static_cast<int>(n);
  for (std::size_t n = 0; n < c.ids.size(); ++n) {
    const int id = c.ids[n], i = id % cols, j = id / cols;
    double nearest = 1e9;
    for (const auto& [di, dj] :
         {std::pair{1, 0}, std::pair{-1, 0}, std::pair{0, 1}, std::pair{0, -1}}) {
      if (i + di < 0 || i + di >= cols || j + dj < 0 || j + dj >= board.inner_rows()) continue;
      const int other = index[static_cast<std::size_t>(j + dj) * static_cast<std::size_t>(cols) +
                              static_cast<std::size_t>(i + di)];
      if (other >= 0)
        nearest =
            std::min(nearest, cv::norm(c.image[n] - c.image[static_cast<std::size_t>(other)]));
    }
    if (nearest > 1e8) continue;
    const int half = std::clamp(static_cast<int>(fraction * nearest), 2, 6);
    std::vector<cv::Point2f> one = {c.image[n]};
    cv::cornerSubPix(grey, one, cv::Size(half, half), cv::Size(-1, -1),
                     cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 50, 1e-4));
    // A corner that wanders off is kept where the detector put it.
    if (cv::norm(one[0] - c.image[n]) < half) c.image[n] = one[0];
  }
}

Result<BoardCorners> detect_chessboard(const config::Board& board, const cv::Mat& grey) {
  // findChessboardCornersSB (docs.opencv.org/4.6.0/d9/d0c/group__calib3d.html): the
  // sector-based detector, more accurate than findChessboardCorners + cornerSubPix and robust
  // to noise; its corners are already sub-pixel. EXHAUSTIVE is slower and only tried when the
  // quick search fails.
  const cv::Size pattern(board.inner_cols(), board.inner_rows());
  std::vector<cv::Point2f> corners;
  // Large images are searched at half size (the search is what costs: at full size it takes
  // about ten times as long for a 1024 x 1024 view; build/bench/bench_calib_intrinsics), and the
  // corners refined at full size below.
  const bool half = std::max(grey.cols, grey.rows) > 800;
  cv::Mat search = grey;
  if (half) cv::resize(grey, search, cv::Size(), 0.5, 0.5, cv::INTER_AREA);
  const bool found = cv::findChessboardCornersSB(
      search, pattern, corners, cv::CALIB_CB_NORMALIZE_IMAGE | cv::CALIB_CB_ACCURACY);
  if (!found || corners.size() != static_cast<std::size_t>(pattern.area())) {
    return fail("", "board not found");
  }
  // Pixel centres: x_full + 0.5 = 2 (x_half + 0.5).
  if (half) {
    for (cv::Point2f& p : corners) p = p * 2.0f + cv::Point2f(0.5f, 0.5f);
  }
  BoardCorners out;
  out.image = std::move(corners);
  for (int k = 0; k < pattern.area(); ++k) {
    const int i = k % pattern.width, j = k / pattern.width;
    out.ids.push_back(k);
    out.object.emplace_back(static_cast<float>((i + 1) * board.square_m),
                            static_cast<float>((j + 1) * board.square_m), 0.0f);
  }
  refine(grey, board, out, 0.3);
  return out;
}

Result<BoardCorners> detect_charuco(const config::Board& board, const cv::Mat& grey) {
  // docs.opencv.org/4.6.0/df/d4a/tutorial_charuco_detection.html: markers first, then the
  // chessboard corners between them by a local homography, refined with cornerSubPix.
  const cv::Ptr<cv::aruco::CharucoBoard> charuco = detail::opencv_charuco_board(board);
  const cv::Ptr<cv::aruco::DetectorParameters> parameters = cv::aruco::DetectorParameters::create();
  std::vector<std::vector<cv::Point2f>> markers, rejected;
  std::vector<int> marker_ids;
  cv::aruco::detectMarkers(grey, charuco->dictionary, markers, marker_ids, parameters, rejected);
  if (marker_ids.empty()) return fail("", "board not found (no markers)");
  cv::aruco::refineDetectedMarkers(grey, charuco, markers, marker_ids, rejected);
  std::vector<cv::Point2f> corners;
  std::vector<int> ids;
  cv::aruco::interpolateCornersCharuco(markers, marker_ids, grey, charuco, corners, ids);
  if (ids.empty()) {
    return fail("", fmt::format("board not found ({} markers but no corners between them)",
                                marker_ids.size()));
  }
  // OpenCV 4.5.4 to 4.x shift the corners that cornerSubPix refined by +0.5 px in x and y
  // (opencv_contrib PR 3024 assumed a pixel's top-left corner to be (0, 0)); ours, and
  // findChessboardCornersSB's, put the top-left pixel's centre at (0, 0) (geometry.md). The
  // shift was found to be a bias and removed in opencv/opencv PR 28380 (issue 25539); undo it
  // on the versions known to have it (tests/calib checks the corners against the sim's truth).
#if CV_VERSION_MAJOR == 4 && \
    (CV_VERSION_MINOR == 6 || (CV_VERSION_MINOR == 5 && CV_VERSION_REVISION >= 4))
  for (cv::Point2f& p : corners) p -= cv::Point2f(0.5f, 0.5f);
#endif
  // A corner whose refinement window reaches past the image's edge (a board partly outside
  // the image) is dropped: cornerSubPix cannot see its whole neighbourhood.
  BoardCorners out;
  for (std::size_t n = 0; n < ids.size(); ++n) {
    const cv::Point2f& p = corners[n];
    constexpr float kEdge = 6;
    if (p.x < kEdge || p.y < kEdge || p.x > grey.cols - 1 - kEdge || p.y > grey.rows - 1 - kEdge) {
      continue;
    }
    out.image.push_back(p);
    out.ids.push_back(ids[n]);
  }
  if (out.ids.empty()) return fail("", "board not found (its corners are all at the image's edge)");
  for (const int id : out.ids) {
    out.object.push_back(charuco->chessboardCorners[static_cast<std::size_t>(id)]);
  }
  // Refined again in a window that stops short of the markers: 80 % of the white margin
  // around them.
  refine(grey, board, out,
         std::min(0.3, 0.8 * (board.square_m - board.marker_m) / (2 * board.square_m)));
  return out;
}

/// The value below which `fraction` of the values lie.
float percentile(std::vector<float>& values, double fraction) {
  const auto k = static_cast<std::ptrdiff_t>(fraction * static_cast<double>(values.size() - 1));
  std::nth_element(values.begin(), values.begin() + k, values.end());
  return values[static_cast<std::size_t>(k)];
}

void append_be32(std::vector<unsigned char>& out, std::uint32_t v) {
  for (int shift = 24; shift >= 0; shift -= 8)
    out.push_back(static_cast<unsigned char>(v >> shift));
}

/// A PNG chunk: length, type, data, CRC-32 of type and data (PNG 1.2, section 3.2).
std::vector<unsigned char> png_chunk(const char (&type)[5],
                                     const std::vector<unsigned char>& data) {
  std::vector<unsigned char> chunk;
  append_be32(chunk, static_cast<std::uint32_t>(data.size()));
  chunk.insert(chunk.end(), type, type + 4);
  chunk.insert(chunk.end(), data.begin(), data.end());
  const uLong crc =
      crc32(crc32(0L, Z_NULL, 0), chunk.data() + 4, static_cast<uInt>(4 + data.size()));
  append_be32(chunk, static_cast<std::uint32_t>(crc));
  return chunk;
}

std::vector<unsigned char> text_chunk(std::string_view keyword, std::string_view text) {
  std::vector<unsigned char> data(keyword.begin(), keyword.end());
  data.push_back(0);
  data.insert(data.end(), text.begin(), text.end());
  return png_chunk("tEXt", data);
}

}  // namespace

Result<BoardCorners> detect_board(const config::Board& board, const cv::Mat& grey) {
  if (grey.empty() || grey.type() != CV_8UC1) return fail("", "expected an 8-bit grey image");
  return board.type == config::BoardType::charuco ? detect_charuco(board, grey)
                                                  : detect_chessboard(board, grey);
}

double edge_width_px(const cv::Mat& grey, const std::vector<cv::Point2f>& corners) {
  if (corners.size() < 3) return 0;
  std::vector<cv::Point2f> hull_f;
  cv::convexHull(corners, hull_f);
  if (cv::contourArea(hull_f) < 1) return 0;
  std::vector<cv::Point> hull;
  hull.reserve(hull_f.size());
  for (const cv::Point2f& p : hull_f) hull.emplace_back(cvRound(p.x), cvRound(p.y));
  const cv::Rect box = cv::boundingRect(hull) & cv::Rect(0, 0, grey.cols, grey.rows);
  if (box.area() == 0) return 0;
  cv::Mat mask = cv::Mat::zeros(box.size(), CV_8U);
  for (cv::Point& p : hull) p -= box.tl();
  cv::fillConvexPoly(mask, hull, 255);
  const cv::Mat roi = grey(box);
  cv::Mat gx, gy;
  cv::Sobel(roi, gx, CV_32F, 1, 0, 3);
  cv::Sobel(roi, gy, CV_32F, 0, 1, 3);
  std::vector<float> levels, gradients;
  for (int y = 0; y < roi.rows; ++y) {
    const auto* m = mask.ptr<unsigned char>(y);
    const auto* g = roi.ptr<unsigned char>(y);
    const auto* dx = gx.ptr<float>(y);
    const auto* dy = gy.ptr<float>(y);
    for (int x = 0; x < roi.cols; ++x) {
      if (!m[x]) continue;
      levels.push_back(g[x]);
      // The 3 x 3 Sobel kernel gives 8 times the slope of a ramp.
      gradients.push_back(std::hypot(dx[x], dy[x]) / 8.0f);
    }
  }
  if (levels.size() < 16) return 0;
  const double contrast = percentile(levels, 0.95) - percentile(levels, 0.05);
  const double steepest = percentile(gradients, 0.99);
  if (!(steepest > 0)) return 0;
  return contrast / steepest;
}

Result<PrintedBoard> draw_board(const config::Board& board, int dpi) {
  if (dpi < 1 || dpi > 2400) return fail("--dpi", fmt::format("{}: expected 1 to 2400", dpi));
  PrintedBoard p;
  p.dpi = dpi;
  p.pixels_per_m = std::round(dpi / 0.0254);
  p.square_px = static_cast<int>(std::lround(board.square_m * p.pixels_per_m));
  if (p.square_px < 4) {
    return fail("--dpi", fmt::format("{}: a square of {:g} mm would be {} px; at least 4 px are "
                                     "needed",
                                     dpi, board.square_m * 1000, p.square_px));
  }
  p.margin_px = p.square_px;
  const long width = static_cast<long>(board.cols + 2) * p.square_px;
  const long height = static_cast<long>(board.rows + 2) * p.square_px;
  if (width > kMaxPrintedBoardPx || height > kMaxPrintedBoardPx) {
    return fail("--dpi", fmt::format("{}: the board would be {} x {} px, more than {} px a side",
                                     dpi, width, height, kMaxPrintedBoardPx));
  }
  const cv::Size size(static_cast<int>(width), static_cast<int>(height));
  if (board.type == config::BoardType::charuco) {
    // OpenCV's own drawing (CharucoBoard::draw): the markers its detector decodes. The square
    // size it uses is (size - 2 margin) / squares, exactly square_px here.
    detail::opencv_charuco_board(board)->draw(size, p.image, p.margin_px, 1);
  } else {
    p.image = cv::Mat(size, CV_8U, cv::Scalar(255));
    for (int j = 0; j < board.rows; ++j) {
      for (int i = 0; i < board.cols; ++i) {
        if ((i + j) % 2 != 0) continue;  // config/board.h: square (i, j) is dark when i + j is even
        p.image(cv::Rect(p.margin_px + i * p.square_px, p.margin_px + j * p.square_px, p.square_px,
                         p.square_px))
            .setTo(0);
      }
    }
  }
  p.square_mm = p.square_px / p.pixels_per_m * 1000;
  p.width_mm = width / p.pixels_per_m * 1000;
  p.height_mm = height / p.pixels_per_m * 1000;
  return p;
}

std::string describe_printed_board(const config::Board& board, const PrintedBoard& p) {
  std::string text = fmt::format("{} board {} x {} squares of {:g} mm", to_string(board.type),
                                 board.cols, board.rows, board.square_m * 1000);
  if (board.type == config::BoardType::charuco) {
    text += fmt::format(", markers {:g} mm {}", board.marker_m * 1000, board.dictionary);
  }
  return text + fmt::format(
                    "; printed at {} dpi: square {:.3f} mm, image {:.2f} x {:.2f} mm "
                    "({} x {} px, a light margin of one square)",
                    p.dpi, p.square_mm, p.width_mm, p.height_mm, p.image.cols, p.image.rows);
}

Result<std::vector<unsigned char>> board_png(const config::Board& board, const PrintedBoard& p) {
  std::vector<unsigned char> png;
  if (!cv::imencode(".png", p.image, png)) return fail("", "OpenCV could not encode the PNG");
  // The signature (8 bytes) and IHDR (always first, 25 bytes) stay in front; pHYs must come
  // before the image data (PNG 1.2, section 4.3).
  constexpr std::size_t kAfterIhdr = 8 + 25;
  if (png.size() < kAfterIhdr || std::string(png.begin() + 12, png.begin() + 16) != "IHDR") {
    return fail("", "OpenCV's PNG does not start with IHDR");
  }
  std::vector<unsigned char> phys;
  const auto ppm = static_cast<std::uint32_t>(p.pixels_per_m);
  append_be32(phys, ppm);
  append_be32(phys, ppm);
  phys.push_back(1);  // unit: the metre
  std::vector<unsigned char> extra = png_chunk("pHYs", phys);
  for (const auto& chunk :
       {text_chunk("Title", describe_printed_board(board, p)),
        text_chunk("Board", config::board_to_yaml(board)), text_chunk("Software", "omnicap")}) {
    extra.insert(extra.end(), chunk.begin(), chunk.end());
  }
  png.insert(png.begin() + kAfterIhdr, extra.begin(), extra.end());
  return png;
}

}  // namespace omnicap::calib
