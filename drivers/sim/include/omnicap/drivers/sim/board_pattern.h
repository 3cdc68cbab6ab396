#pragma once
// What a calibration board (config/board.h) looks like, point by point, for the sim renderer:
// exact square edges, and for a ChArUco board the markers where OpenCV's aruco module puts them
// (its CharucoBoard's marker corners) with the bits of its dictionary. So a board the sim films
// is the board OpenCV's detector assumes, and detected corners can be compared with the truth.
//
// Threading: a BoardPattern is immutable after construction; value() may be called from any
// number of threads at once.

#include <vector>

#include <Eigen/Core>

#include "omnicap/config/board.h"

namespace omnicap::drivers::sim {

class BoardPattern {
 public:
  /// `board` must have passed config::validate_board. Any thread.
  explicit BoardPattern(const config::Board& board);

  /// 0 (dark) or 1 (light) at point (x, y) of the board's plane, in its frame (metres): the
  /// squares and markers inside the board, light outside it (its margin). Pure; any thread.
  [[nodiscard]] double value(double x, double y) const;

  /// The inner corners in the board frame, in OpenCV's order (row by row from the top, left to
  /// right): a ChArUco corner's index is its OpenCV id. Pure; any thread.
  [[nodiscard]] std::vector<Eigen::Vector3d> inner_corners() const;

  [[nodiscard]] const config::Board& board() const { return board_; }

 private:
  struct Marker {
    Eigen::Vector2d origin;           // its top-left corner (OpenCV's corner 0)
    Eigen::Vector2d across;           // corner 0 -> corner 1, divided by its squared length
    Eigen::Vector2d down;             // corner 0 -> corner 3, divided by its squared length
    std::vector<unsigned char> bits;  // marker_bits x marker_bits, row-major; 1 = light
  };
  config::Board board_;
  int marker_bits_ = 0;
  std::vector<int> marker_of_square_;  // per square (row-major), the marker in it or -1
  std::vector<Marker> markers_;
};

}  // namespace omnicap::drivers::sim
