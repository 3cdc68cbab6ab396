// The board file (config/board.h): what loads, and every impossible value refused with the
// file, line, field and reason; the dictionary table against OpenCV's own dictionaries.

#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <opencv2/aruco.hpp>

#include "omnicap/config/board.h"
#include "support/cli.h"

namespace omnicap::test {
namespace {

using ::testing::HasSubstr;

TEST(BoardFile, LoadsTheSpecExample) {
  const auto b = config::parse_board(
      "{ type: charuco, cols: 9, rows: 6, square_m: 0.04, marker_m: 0.03, dictionary: "
      "DICT_5X5_100 }",
      "board.yaml");
  ASSERT_TRUE(b) << b.error().message();
  EXPECT_EQ(b->type, config::BoardType::charuco);
  EXPECT_EQ(b->cols, 9);
  EXPECT_EQ(b->rows, 6);
  EXPECT_EQ(b->square_m, 0.04);
  EXPECT_EQ(b->marker_m, 0.03);
  EXPECT_EQ(b->dictionary, "DICT_5X5_100");
  EXPECT_EQ(b->inner_cols(), 8);
  EXPECT_EQ(b->inner_rows(), 5);
  EXPECT_EQ(b->marker_count(), 27);
  // The text form reads back as the same board.
  EXPECT_EQ(config::parse_board(config::board_to_yaml(*b), "again").value(), *b);
}

TEST(BoardFile, ChessboardNeedsNoMarkers) {
  const auto b =
      config::parse_board("type: chessboard\ncols: 9\nrows: 6\nsquare_m: 0.025\n", "chess.yaml");
  ASSERT_TRUE(b) << b.error().message();
  EXPECT_EQ(b->type, config::BoardType::chessboard);
  EXPECT_EQ(config::parse_board(config::board_to_yaml(*b), "again").value(), *b);
}

TEST(BoardFile, LoadsFromAFileAndNamesAMissingOne) {
  TempDir dir("omnicap-board");
  const auto path = dir.write("b.yaml", "{ type: chessboard, cols: 5, rows: 4, square_m: 0.05 }");
  ASSERT_TRUE(config::load_board_file(path));
  const auto missing = config::load_board_file(dir.path() / "nope.yaml");
  ASSERT_FALSE(missing);
  EXPECT_THAT(missing.error().message(), HasSubstr("nope.yaml"));
}

struct BadBoard {
  const char* text;
  const char* where;
  const char* reason;
};

class BoardErrors : public ::testing::TestWithParam<BadBoard> {};

TEST_P(BoardErrors, NamesTheFieldAndTheReason) {
  const BadBoard& bad = GetParam();
  const auto b = config::parse_board(bad.text, "board.yaml");
  ASSERT_FALSE(b) << bad.text;
  EXPECT_EQ(b.error().where, bad.where) << b.error().message();
  EXPECT_THAT(b.error().reason, HasSubstr(bad.reason)) << b.error().message();
}

INSTANTIATE_TEST_SUITE_P(
    Impossible, BoardErrors,
    ::testing::Values(
        BadBoard{"{ type: charuco, cols: 9, rows: 6, square_m: 0.04, marker_m: 0.05, dictionary: "
                 "DICT_5X5_100 }",
                 "board.yaml:1:62: marker_m", "0.05 must be smaller than square_m 0.04"},
        BadBoard{"{ type: chessboard, cols: 2, rows: 6, square_m: 0.04 }", "board.yaml:1:27: cols",
                 "2 squares; a chessboard needs 3 to 100"},
        BadBoard{"{ type: charuco, cols: 1, rows: 6, square_m: 0.04, marker_m: 0.03, dictionary: "
                 "DICT_5X5_100 }",
                 "board.yaml:1:24: cols", "1 squares; a charuco needs 2 to 100"},
        BadBoard{"{ type: chessboard, cols: 9, rows: 1000, square_m: 0.04 }",
                 "board.yaml:1:36: rows", "1000 squares; a chessboard needs 3 to 100"},
        BadBoard{"{ type: chessboard, cols: 9, rows: 6, square_m: -0.04 }",
                 "board.yaml:1:49: square_m", "-0.04 m; a square is 0.0001 to 1 m"},
        BadBoard{"{ type: chessboard, cols: 9, rows: 6, square_m: .nan }",
                 "board.yaml:1:49: square_m", "not finite"},
        BadBoard{"{ type: charuco, cols: 9, rows: 6, square_m: 0.04, marker_m: 0.03, dictionary: "
                 "DICT_5X5_10 }",
                 "board.yaml:1:80: dictionary",
                 "unknown dictionary 'DICT_5X5_10'; expected one of DICT_4X4_50"},
        BadBoard{"{ type: charuco, cols: 12, rows: 10, square_m: 0.04, marker_m: 0.03, "
                 "dictionary: DICT_4X4_50 }",
                 "board.yaml:1:82: dictionary",
                 "DICT_4X4_50 holds 50 markers; a 12 x 10 ChArUco board needs 60"},
        BadBoard{"{ type: charuco, cols: 9, rows: 6, square_m: 0.04, dictionary: DICT_5X5_100 }",
                 "board.yaml:1:1: marker_m", "missing required field 'marker_m'"},
        BadBoard{"{ type: chessbord, cols: 9, rows: 6, square_m: 0.04 }", "board.yaml:1:9: type",
                 "unknown board type 'chessbord'; expected one of chessboard, charuco (did you "
                 "mean 'chessboard'?)"},
        BadBoard{"{ type: chessboard, cols: 9.5, rows: 6, square_m: 0.04 }",
                 "board.yaml:1:27: cols", "expected an integer, got '9.5'"},
        BadBoard{"{ type: chessboard, cols: 9, rows: 6, square: 0.04 }", "board.yaml:1:39: square",
                 "unknown field 'square' for a board"},
        BadBoard{"", "board.yaml:1:1", "empty board file"}));

TEST(BoardFile, DictionaryTableIsOpenCvs) {
  for (const config::ArucoDictionary& d : config::kArucoDictionaries) {
    const cv::Ptr<cv::aruco::Dictionary> cv_dict = cv::aruco::getPredefinedDictionary(d.opencv_id);
    EXPECT_EQ(cv_dict->markerSize, d.marker_bits) << d.name;
    EXPECT_EQ(cv_dict->bytesList.rows, d.size) << d.name;
  }
  EXPECT_EQ(config::find_aruco_dictionary("DICT_6X6_250")->opencv_id, cv::aruco::DICT_6X6_250);
  EXPECT_EQ(config::find_aruco_dictionary("DICT_APRILTAG_36h11")->opencv_id,
            cv::aruco::DICT_APRILTAG_36h11);
  EXPECT_FALSE(config::find_aruco_dictionary("dict_6x6_250"));
}

}  // namespace
}  // namespace omnicap::test
