#pragma once
// The calibration board file (shared/spec/interfaces.md, "Calibration"): a chessboard or a
// ChArUco board, `{ type: chessboard|charuco, cols, rows, square_m, marker_m, dictionary }`.
// Loading and validation; calib/ detects it, drivers/sim renders it, `omnicap calibrate board`
// prints it.
//
// The board's frame is OpenCV's object frame (calib3d and the aruco module): the board is the
// rectangle z = 0, 0 <= x <= cols square_m, 0 <= y <= rows square_m, x along a row of squares, y
// down the columns; square (i, j) (column i, row j) is dark when i + j is even, so the top-left
// square is dark; inner corner (i, j) is at ((i + 1) square_m, (j + 1) square_m, 0). A ChArUco
// board has its markers in the light squares, in OpenCV's order (row by row from the top, left
// to right), marker k with the dictionary's code k.
//
// Threading: every function here is pure or touches only the file it is given; all may be called
// from any thread, concurrently. A Board is a plain value.

#include <array>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>

#include "omnicap/core/error.h"

namespace omnicap::config {

enum class BoardType { chessboard, charuco };

/// "chessboard" or "charuco" ("?" outside the enum). Pure; any thread.
[[nodiscard]] std::string_view to_string(BoardType type);

/// One of OpenCV's predefined ArUco dictionaries (cv::aruco::PREDEFINED_DICTIONARY_NAME).
struct ArucoDictionary {
  std::string_view name;  // "DICT_5X5_100"
  int opencv_id;          // the cv::aruco::PREDEFINED_DICTIONARY_NAME value
  int marker_bits;        // bits per side of a marker, without its border
  int size;               // how many markers the dictionary holds
};

/// OpenCV 4.6's predefined dictionaries, in the order of its enum (the tests check the bits and
/// sizes against OpenCV's own dictionaries).
inline constexpr std::array<ArucoDictionary, 21> kArucoDictionaries = {{
    {"DICT_4X4_50", 0, 4, 50},
    {"DICT_4X4_100", 1, 4, 100},
    {"DICT_4X4_250", 2, 4, 250},
    {"DICT_4X4_1000", 3, 4, 1000},
    {"DICT_5X5_50", 4, 5, 50},
    {"DICT_5X5_100", 5, 5, 100},
    {"DICT_5X5_250", 6, 5, 250},
    {"DICT_5X5_1000", 7, 5, 1000},
    {"DICT_6X6_50", 8, 6, 50},
    {"DICT_6X6_100", 9, 6, 100},
    {"DICT_6X6_250", 10, 6, 250},
    {"DICT_6X6_1000", 11, 6, 1000},
    {"DICT_7X7_50", 12, 7, 50},
    {"DICT_7X7_100", 13, 7, 100},
    {"DICT_7X7_250", 14, 7, 250},
    {"DICT_7X7_1000", 15, 7, 1000},
    {"DICT_ARUCO_ORIGINAL", 16, 5, 1024},
    {"DICT_APRILTAG_16h5", 17, 4, 30},
    {"DICT_APRILTAG_25h9", 18, 5, 35},
    {"DICT_APRILTAG_36h10", 19, 6, 2320},
    {"DICT_APRILTAG_36h11", 20, 6, 587},
}};

/// The dictionary of that exact name, or nullopt. Pure; any thread.
[[nodiscard]] std::optional<ArucoDictionary> find_aruco_dictionary(std::string_view name);

/// Limits of the board file's values.
inline constexpr int kMaxBoardSquares = 100;  // per side
inline constexpr double kMaxSquareM = 1.0;
inline constexpr double kMinSquareM = 1e-4;

struct Board {
  BoardType type = BoardType::chessboard;
  /// Squares along a row (x) and down a column (y). Chessboard: >= 3; ChArUco: >= 2; at most
  /// kMaxBoardSquares.
  int cols = 9;
  int rows = 6;
  /// The side of a square, in metres.
  double square_m = 0.04;
  /// ChArUco: the side of a marker (black border included, as OpenCV measures it), smaller than
  /// square_m. Unused by a chessboard (optional there, 0 when absent).
  double marker_m = 0;
  /// ChArUco: a name of kArucoDictionaries. Unused by a chessboard (optional there).
  std::string dictionary;

  /// Inner corners along a row and down a column: (cols - 1) x (rows - 1).
  [[nodiscard]] int inner_cols() const { return cols - 1; }
  [[nodiscard]] int inner_rows() const { return rows - 1; }
  /// The board's size without margin, in metres.
  [[nodiscard]] double width_m() const { return cols * square_m; }
  [[nodiscard]] double height_m() const { return rows * square_m; }
  /// A ChArUco board's markers: one per light square, floor(cols rows / 2).
  [[nodiscard]] int marker_count() const { return cols * rows / 2; }

  bool operator==(const Board&) const = default;
};

/// Parses and validates a board file's text: one map with the fields of interfaces.md. Errors
/// as the rig file's: `where` = "<source_name>:<line>:<col>: <field>", e.g.
/// "board.yaml:5:11: marker_m" with reason "0.05 must be smaller than square_m 0.04". Nothing is
/// half-loaded. Pure; any thread.
[[nodiscard]] Result<Board> parse_board(std::string_view yaml_text, std::string_view source_name);

/// Reads the file at `path` (at most 16 MiB) and parses it, using the path as the source name.
/// Reads only; any thread.
[[nodiscard]] Result<Board> load_board_file(const std::filesystem::path& path);

/// The value checks parse_board makes, for boards built in code: `where` is
/// "<source_name>: <field>", or just the field when source_name is empty. `prefix` goes before
/// each field name (a scene's "objects[2].board."). Pure; any thread.
[[nodiscard]] Result<void> validate_board(const Board& board, std::string_view source_name,
                                          std::string_view prefix = {});

/// The board as a board file's text (one flow map, every number exact), which parse_board reads
/// back as the same board. Pure; any thread.
[[nodiscard]] std::string board_to_yaml(const Board& board);

}  // namespace omnicap::config
