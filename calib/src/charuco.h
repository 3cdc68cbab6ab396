#pragma once
// OpenCV's ChArUco board for a board file; private to calib/src.

#include <opencv2/aruco/charuco.hpp>

#include "omnicap/config/board.h"

namespace omnicap::calib::detail {

/// cv::aruco::CharucoBoard of a validated ChArUco board (its dictionary known). Pure; any
/// thread.
[[nodiscard]] inline cv::Ptr<cv::aruco::CharucoBoard> opencv_charuco_board(
    const config::Board& board) {
  const int id = config::find_aruco_dictionary(board.dictionary).value().opencv_id;
  return cv::aruco::CharucoBoard::create(board.cols, board.rows, static_cast<float>(board.square_m),
                                         static_cast<float>(board.marker_m),
                                         cv::aruco::getPredefinedDictionary(id));
}

}  // namespace omnicap::calib::detail
