// The sim's board primitive: scene files with `type: board` (inline or a board file), their
// errors, and what the renderer films: OpenCV finds the board where the truth puts it, the
// ChArUco corners with OpenCV's own ids, and nothing on the back of the board.

#include <cmath>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "board_views.h"
#include "omnicap/calib/board.h"
#include "omnicap/config/scene.h"
#include "omnicap/drivers/sim/board_pattern.h"
#include "support/cli.h"

namespace omnicap::test {
namespace {

using ::testing::HasSubstr;

TEST(BoardScene, LoadsAnInlineBoardAndABoardFile) {
  TempDir dir("omnicap-board-scene");
  dir.write("board.yaml",
            "{ type: charuco, cols: 5, rows: 4, square_m: 0.05, marker_m: 0.04, dictionary: "
            "DICT_4X4_50 }\n");
  const auto path = dir.write("scene.yaml", R"(scene: { name: boards }
objects:
  - { name: a, type: board, position: [0, 0, 1], board: { type: chessboard, cols: 9, rows: 6, square_m: 0.04 } }
  - type: board
    board: board.yaml
    margin_m: 0.01
    colors: [0.1, 0.9]
    rotation: { axis: [0, 1, 0], angle_deg: 90 }
)");
  const auto scene = config::load_scene_file(path);
  ASSERT_TRUE(scene) << scene.error().message();
  ASSERT_EQ(scene->objects.size(), 2u);
  const config::SceneObject& a = scene->objects[0];
  EXPECT_EQ(a.shape, config::ShapeKind::board);
  EXPECT_EQ(a.board.cols, 9);
  EXPECT_DOUBLE_EQ(a.board_margin_m(), 0.04);  // one square when not given
  const config::SceneObject& b = scene->objects[1];
  EXPECT_EQ(b.board.type, config::BoardType::charuco);
  EXPECT_EQ(b.board.dictionary, "DICT_4X4_50");
  EXPECT_DOUBLE_EQ(b.board_margin_m(), 0.01);
  EXPECT_DOUBLE_EQ(b.board_colors[0].x(), 0.1);
}

TEST(BoardScene, RefusesBadBoardsWithTheSceneField) {
  const auto bad_inline = config::parse_scene(R"(scene: { name: s }
objects:
  - type: board
    board: { type: charuco, cols: 5, rows: 4, square_m: 0.05, marker_m: 0.06, dictionary: DICT_4X4_50 }
)",
                                              "s.yaml");
  ASSERT_FALSE(bad_inline);
  EXPECT_THAT(bad_inline.error().where, HasSubstr("objects[0].board.marker_m"));
  EXPECT_THAT(bad_inline.error().reason, HasSubstr("must be smaller than square_m 0.05"));

  const auto missing_file = config::parse_scene(
      "scene: { name: s }\nobjects:\n  - { type: board, board: /nonexistent/b.yaml }\n", "s.yaml");
  ASSERT_FALSE(missing_file);
  EXPECT_THAT(missing_file.error().message(), HasSubstr("objects[0].board"));
  EXPECT_THAT(missing_file.error().message(), HasSubstr("/nonexistent/b.yaml"));

  const auto texture = config::parse_scene(
      "scene: { name: s }\nobjects:\n  - { type: board, texture: { type: solid, color: 1 }, "
      "board: { type: chessboard, cols: 4, rows: 4, square_m: 0.1 } }\n",
      "s.yaml");
  ASSERT_FALSE(texture);
  EXPECT_THAT(texture.error().reason, HasSubstr("unknown field 'texture' for a board"));

  const auto margin = config::parse_scene(
      "scene: { name: s }\nobjects:\n  - { type: board, margin_m: -1, board: { type: chessboard, "
      "cols: 4, rows: 4, square_m: 0.1 } }\n",
      "s.yaml");
  ASSERT_FALSE(margin);
  EXPECT_THAT(margin.error().where, HasSubstr("objects[0].margin_m"));
}

TEST(BoardScene, PatternIsOpenCvsLayout) {
  // The top-left square is dark, its right neighbour light; a ChArUco marker's border is dark.
  const drivers::sim::BoardPattern chess(chessboard());
  EXPECT_EQ(chess.value(0.01, 0.01), 0);
  EXPECT_EQ(chess.value(0.04, 0.01), 1);
  EXPECT_EQ(chess.value(0.04, 0.04), 0);
  EXPECT_EQ(chess.value(-0.01, 0.01), 1);  // the margin
  const config::Board c = charuco_board();
  const drivers::sim::BoardPattern charuco(c);
  EXPECT_EQ(charuco.value(0.001, 0.001), 0);
  EXPECT_EQ(charuco.value(c.square_m + 0.001, 0.001), 1);  // between the square and its marker
  const double border = c.square_m + (c.square_m - c.marker_m) / 2 + 0.0005;
  EXPECT_EQ(charuco.value(border, c.square_m / 2), 0);
}

class FilmedBoard : public ::testing::TestWithParam<config::Board> {};

TEST_P(FilmedBoard, CornersLandWhereTheTruthSays) {
  const config::Board board = GetParam();
  const Intrinsics k = truth_intrinsics();
  const Distortion d = truth_distortion();
  const auto poses = spread_poses(board, k, d, 5);
  for (std::size_t v = 0; v < poses.size(); ++v) {
    const cv::Mat view = render_board_view(board, poses[v], k, d, 4, 0.0);
    const auto corners = calib::detect_board(board, view);
    ASSERT_TRUE(corners) << "view " << v << ": " << corners.error().reason;
    if (board.type == config::BoardType::chessboard) {
      EXPECT_EQ(static_cast<int>(corners->ids.size()), board.inner_cols() * board.inner_rows());
    } else {
      EXPECT_GE(corners->ids.size(), 8u);  // a ChArUco board may be partly outside the image
    }
    double worst = 0, sum = 0;
    for (std::size_t n = 0; n < corners->ids.size(); ++n) {
      const Eigen::Vector2d found(corners->image[n].x, corners->image[n].y);
      if (board.type == config::BoardType::charuco) {
        // ChArUco ids are OpenCV's, and name the corner the truth puts there.
        worst =
            std::max(worst, (found - truth_corner(board, poses[v], k, d, corners->ids[n])).norm());
      } else {
        // A chessboard's order may start at either end: the nearest truth corner.
        double nearest = 1e9;
        for (int id = 0; id < board.inner_cols() * board.inner_rows(); ++id) {
          nearest = std::min(nearest, (found - truth_corner(board, poses[v], k, d, id)).norm());
        }
        worst = std::max(worst, nearest);
        sum += nearest;
      }
      if (board.type == config::BoardType::charuco) {
        sum += (found - truth_corner(board, poses[v], k, d, corners->ids[n])).norm();
      }
    }
    // A layout off by anything (a square, a marker, half a pixel) would show here. What is left
    // is the renderer's 4 x 4 samples a pixel (edges quantised to 1/8 px) and the detectors'
    // own error where the board is turned and the lens bends its edges most.
    EXPECT_LT(worst, 1.0) << "view " << v;
    EXPECT_LT(sum / static_cast<double>(corners->ids.size()), 0.2) << "view " << v;
  }
}

INSTANTIATE_TEST_SUITE_P(Both, FilmedBoard, ::testing::Values(chessboard(), charuco_board()),
                         [](const auto& p) { return std::string(to_string(p.param.type)); });

TEST(BoardScene, TheBackOfABoardIsBlank) {
  const config::Board board = charuco_board();
  BoardPose pose = spread_poses(board, truth_intrinsics(), truth_distortion(), 1).front();
  // Turned half a turn about its vertical centre line: the camera sees the back.
  const Eigen::Vector3d centre(board.width_m() / 2, board.height_m() / 2, 0);
  const Eigen::Matrix3d flip = Eigen::AngleAxisd(kPi, Eigen::Vector3d::UnitY()).toRotationMatrix();
  pose.translation += pose.rotation * centre - pose.rotation * flip * centre;
  pose.rotation = pose.rotation * flip;
  const cv::Mat view = render_board_view(board, pose, truth_intrinsics(), truth_distortion());
  EXPECT_FALSE(calib::detect_board(board, view));
  double lo = 0, hi = 0;
  cv::minMaxLoc(view, &lo, &hi);
  EXPECT_GT(lo, 100);  // grey background and light paper only
}

}  // namespace
}  // namespace omnicap::test
