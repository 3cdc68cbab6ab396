#include "omnicap/drivers/sim/board_pattern.h"

#include <algorithm>
#include <cmath>
#include <cstddef>

#include <opencv2/aruco/charuco.hpp>

namespace omnicap::drivers::sim {
namespace {

// Row-major index of cell (i, j) in a grid `cols` wide; i, j >= 0.
std::size_t square_index(int i, int j, int cols) {
  return static_cast<std::size_t>(j) * static_cast<std::size_t>(cols) + static_cast<std::size_t>(i);
}

}  // namespace

BoardPattern::BoardPattern(const config::Board& board) : board_(board) {
  if (board.type != config::BoardType::charuco) return;
  const auto dictionary = config::find_aruco_dictionary(board.dictionary);
  if (!dictionary) return;  // validate_board refuses it; a bug in the caller otherwise
  // The layout is OpenCV's own (aruco's CharucoBoard::create, docs.opencv.org/4.6.0
  // "Detection of ChArUco Corners"): the marker corners it computes and the codes of its
  // dictionary, so the rendered board is the one its detector looks for.
  const cv::Ptr<cv::aruco::CharucoBoard> charuco =
      cv::aruco::CharucoBoard::create(board.cols, board.rows, static_cast<float>(board.square_m),
                                      static_cast<float>(board.marker_m),
                                      cv::aruco::getPredefinedDictionary(dictionary->opencv_id));
  marker_bits_ = charuco->dictionary->markerSize;
  marker_of_square_.assign(
      static_cast<std::size_t>(board.cols) * static_cast<std::size_t>(board.rows), -1);
  for (std::size_t k = 0; k < charuco->objPoints.size(); ++k) {
    const std::vector<cv::Point3f>& c = charuco->objPoints[k];
    const Eigen::Vector2d c0(c[0].x, c[0].y), c1(c[1].x, c[1].y), c3(c[3].x, c[3].y);
    Marker m;
    m.origin = c0;
    m.across = (c1 - c0) / (c1 - c0).squaredNorm();
    m.down = (c3 - c0) / (c3 - c0).squaredNorm();
    const cv::Mat bits = cv::aruco::Dictionary::getBitsFromByteList(
        charuco->dictionary->bytesList.rowRange(charuco->ids[k], charuco->ids[k] + 1),
        marker_bits_);
    m.bits.assign(bits.datastart, bits.dataend);
    const Eigen::Vector2d centre = (c0 + Eigen::Vector2d(c[2].x, c[2].y)) / 2;
    const int i = static_cast<int>(std::floor(centre.x() / board.square_m));
    const int j = static_cast<int>(std::floor(centre.y() / board.square_m));
    marker_of_square_[square_index(i, j, board.cols)] = static_cast<int>(k);
    markers_.push_back(std::move(m));
  }
}

double BoardPattern::value(double x, double y) const {
  const double s = board_.square_m;
  if (!(x >= 0 && y >= 0 && x < board_.width_m() && y < board_.height_m())) return 1;
  const int i = std::min(static_cast<int>(x / s), board_.cols - 1);
  const int j = std::min(static_cast<int>(y / s), board_.rows - 1);
  if ((i + j) % 2 == 0) return 0;
  if (markers_.empty()) return 1;
  const int k = marker_of_square_[square_index(i, j, board_.cols)];
  if (k < 0) return 1;
  const Marker& m = markers_[static_cast<std::size_t>(k)];
  const Eigen::Vector2d d = Eigen::Vector2d(x, y) - m.origin;
  const double u = d.dot(m.across), v = d.dot(m.down);
  if (!(u >= 0 && u < 1 && v >= 0 && v < 1)) return 1;
  // The marker's grid: one cell of black border around marker_bits x marker_bits code cells
  // (OpenCV's default borderBits = 1).
  const int cells = marker_bits_ + 2;
  const int cu = static_cast<int>(u * cells), cv_ = static_cast<int>(v * cells);
  if (cu < 1 || cv_ < 1 || cu > marker_bits_ || cv_ > marker_bits_) return 0;
  return m.bits[square_index(cu - 1, cv_ - 1, marker_bits_)] ? 1 : 0;
}

std::vector<Eigen::Vector3d> BoardPattern::inner_corners() const {
  std::vector<Eigen::Vector3d> corners;
  for (int j = 1; j < board_.rows; ++j) {
    for (int i = 1; i < board_.cols; ++i) {
      corners.emplace_back(i * board_.square_m, j * board_.square_m, 0);
    }
  }
  return corners;
}

}  // namespace omnicap::drivers::sim
