// calib::calibrate_extrinsics with a board (--board, issue 26 point 4) against the sim's truth
// (board_ring.h): a textureless room (plain grey) with chessboards (or ChArUco boards) between
// ring neighbours, one set per board position, an 8-camera ring filmed with a perturbed rig, one
// camera upside down so that it numbers the chessboard's corners from the other end; and what the
// error says when a pair still lacks matches.

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "board_ring.h"
#include "omnicap/calib/board.h"
#include "omnicap/calib/extrinsics.h"

namespace omnicap::test {
namespace {

using ::testing::HasSubstr;
using ::testing::IsEmpty;

double median(std::vector<double> v) {
  std::nth_element(v.begin(), v.begin() + static_cast<long>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

/// The truth rig's mean radius (its centres' mean distance from their centroid).
double mean_radius(const config::Rig& rig) {
  std::vector<CamFromWorld> poses;
  for (std::size_t c = 0; c < rig.cameras.size(); ++c) poses.push_back(rig.cam_from_world(c));
  return 1.0 / calib::ring_frame(poses, 0, 1.0).scale;
}

TEST(ExtrinsicsBoard, EachBoardIsSeenWholeByItsRingPairAndByNoOtherCamera) {
  const BoardRing ring = board_ring();
  const std::size_t n = ring.truth.cameras.size();
  for (int s = 0; s < kBoardRingSets; ++s) {
    const config::Scene scene = board_ring_scene(ring, s);
    ASSERT_EQ(scene.objects.size(), n / 2);
    for (std::size_t k = 0; k < scene.objects.size(); ++k) {
      const std::size_t a = 2 * k + static_cast<std::size_t>(s % 2), b = (a + 1) % n;
      for (std::size_t c = 0; c < n; ++c) {
        const double inside = board_inside_px(ring.truth, c, scene.objects[k]);
        if (c == a || c == b) {
          EXPECT_GT(inside, 20) << "set " << s << " " << scene.objects[k].name << " cam " << c;
        } else {
          EXPECT_LT(inside, 0) << "set " << s << " " << scene.objects[k].name << " cam " << c;
        }
      }
    }
  }
}

TEST(ExtrinsicsBoard, TheUpsideDownCameraNumbersTheChessboardFromTheOtherEnd) {
  // What makes relabelling necessary: OpenCV numbers a chessboard's corners from the image's
  // top-left, and this board (9 x 7 squares) looks the same turned half a turn. cam01 and the
  // upside-down cam02 see board12 of set 1.
  const BoardRing ring = board_ring();
  const config::Scene scene = board_ring_scene(ring, 1);
  const config::SceneObject& board = scene.objects[0];
  ASSERT_EQ(board.name, "board12");
  const int last = ring.board.inner_cols() * ring.board.inner_rows() - 1;
  const drivers::sim::SceneSnapshot snapshot(scene, 0);
  for (const std::size_t c : {std::size_t{1}, BoardRing::kUpsideDown}) {
    const cv::Mat image =
        drivers::sim::to_bgr8(*drivers::sim::render_rig_camera(snapshot, ring.truth, c, {}));
    cv::Mat grey;
    cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
    const auto found = calib::detect_board(ring.board, grey);
    ASSERT_TRUE(found) << c << ": " << found.error().reason;
    ASSERT_EQ(found->ids.front(), 0);
    // Where the truth puts the board's corner 0 and its last corner.
    const auto truth = [&](int id) {
      const int i = id % ring.board.inner_cols() + 1, j = id / ring.board.inner_cols() + 1;
      const Eigen::Vector3d p =
          board.rotation * Eigen::Vector3d(i * ring.board.square_m, j * ring.board.square_m, 0) +
          board.position;
      const auto& cam = ring.truth.cameras[c];
      return *project_world_point(cam.intrinsics, cam.distortion, ring.truth.cam_from_world(c), p);
    };
    const Eigen::Vector2d first(found->image.front().x, found->image.front().y);
    const int expected = c == BoardRing::kUpsideDown ? last : 0;
    EXPECT_LT((first - truth(expected)).norm(), 1.0) << "camera " << c;
    EXPECT_GT((first - truth(last - expected)).norm(), 100.0) << "camera " << c;
  }
}

TEST(ExtrinsicsBoard, ATexturelessRingCalibratesFromBoardsAtTwoDistancesPerPair) {
  // Release only (scripts/test): 32 views filmed 4 x 4 supersampled. Under the sanitizers the
  // two-set case below runs the same code.
  const BoardRing ring = board_ring();
  const std::vector<calib::FrameSet> sets = read_board_ring_sets(ring, kBoardRingSets, 4);
  calib::ExtrinsicsOptions options;
  options.board = ring.board;
  auto r = calib::calibrate_extrinsics(ring.nominal, sets, options);
  ASSERT_TRUE(r) << r.error().message();
  const auto before = calib::rotation_differences_deg(ring.nominal, ring.truth);
  const auto errors = calib::rotation_differences_deg(r->rig, ring.truth);
  const double worst = *std::max_element(errors.begin(), errors.end());
  std::printf(
      "8 cameras, 4 sets of boards, no texture: rotation error nominal median %.4f max %.4f "
      "deg; calibrated median %.4f max %.4f deg; rms %.3f px; the ring's radius by the board "
      "%.5f m (truth %.5f m); %.1f s\n",
      median(before), *std::max_element(before.begin(), before.end()), median(errors), worst,
      r->rms_px, r->board.ring_radius_m, mean_radius(ring.truth), r->seconds);
  RecordProperty("median_deg", std::to_string(median(errors)));
  RecordProperty("max_deg", std::to_string(worst));
  EXPECT_LE(median(errors), 0.03);
  EXPECT_LE(worst, 0.1);
  EXPECT_THAT(r->warnings, IsEmpty());
  // Every view used: 16 placements of two views each; the upside-down camera's 4 views turned.
  EXPECT_EQ(r->board.views, 32u);
  EXPECT_EQ(r->board.placements, 16u);
  EXPECT_EQ(r->board.used_views, 32u);
  EXPECT_GE(r->board.relabelled, 4u);
  EXPECT_THAT(r->board.notes, IsEmpty());
  EXPECT_EQ(r->board.corners, 32u * 48u) << "none cut as an outlier";
  // The scale check: the board's metres measure the ring as the truth has it.
  EXPECT_NEAR(r->board.ring_radius_m, mean_radius(ring.truth), 0.0005);
  const std::size_t n = ring.nominal.cameras.size();
  ASSERT_EQ(r->pairs.size(), n) << "no next-but-one pairs on a ring of 8 x 80 degrees";
  for (const auto& p : r->pairs) {
    const std::string pair = r->rig.cameras[p.a].id + "-" + r->rig.cameras[p.b].id;
    EXPECT_EQ(p.board_matches, 96u) << pair << ": 48 corners at two distances";
    EXPECT_EQ(p.matches, p.board_matches) << pair << ": nothing to match in plain grey";
    EXPECT_LT(p.vertical_residual_px, 0.5) << pair;
    EXPECT_LT(p.vertical_residual_px, p.vertical_residual_before_px) << pair;
  }
}

TEST(ExtrinsicsBoard, AChArUcoBoardSeenInPartCalibratesTheRingToo) {
  // Release only (scripts/test). The same ring and sets with a ChArUco board of 7 x 5 squares
  // of 60 mm, 0.9 and 1.3 m from the ring's centre: partly out of some views (its corners at
  // the image's edge dropped), so the pairs share 32 to 40 of its 24 x 2 corners; its ids are
  // its markers', so the upside-down camera needs no relabelling. Filmed 2 x 2 supersampled.
  BoardRing ring = board_ring();
  ring.board = ring_charuco();
  ring.distances_m = {0.9, 1.3};
  const std::vector<calib::FrameSet> sets = read_board_ring_sets(ring, kBoardRingSets, 2);
  calib::ExtrinsicsOptions options;
  options.board = ring.board;
  options.min_pair_matches = 30;
  auto r = calib::calibrate_extrinsics(ring.nominal, sets, options);
  ASSERT_TRUE(r) << r.error().message();
  const auto errors = calib::rotation_differences_deg(r->rig, ring.truth);
  const double worst = *std::max_element(errors.begin(), errors.end());
  std::printf("8 cameras, 4 sets of ChArUco boards: error median %.4f max %.4f deg, %zu corners\n",
              median(errors), worst, r->board.corners);
  EXPECT_LE(median(errors), 0.05);
  EXPECT_LE(worst, 0.1);
  EXPECT_EQ(r->board.used_views, 32u);
  EXPECT_EQ(r->board.relabelled, 0u);
  EXPECT_THAT(r->board.notes, IsEmpty());
  for (const auto& p : r->pairs) EXPECT_GE(p.board_matches, 30u) << p.a << "-" << p.b;
  EXPECT_NEAR(r->board.ring_radius_m, mean_radius(ring.truth), 0.0005);
}

TEST(ExtrinsicsBoard, TwoSetsOfBoardsAtOneDistanceCalibrateEndToEnd) {
  // Small enough for the sanitizers: sets 0 and 1 (each ring pair sees one board, 1.25 m away)
  // filmed 2 x 2 supersampled. A board at one distance leaves each camera's turn partly traded
  // for a sideways shift of its centre: better than the drawing, not to hundredths of a degree.
  const BoardRing ring = board_ring();
  const std::vector<calib::FrameSet> sets = read_board_ring_sets(ring, 2, 2);
  calib::ExtrinsicsOptions options;
  options.board = ring.board;
  auto r = calib::calibrate_extrinsics(ring.nominal, sets, options);
  ASSERT_TRUE(r) << r.error().message();
  const auto before = calib::rotation_differences_deg(ring.nominal, ring.truth);
  const auto errors = calib::rotation_differences_deg(r->rig, ring.truth);
  std::printf("8 cameras, 2 sets of boards: error median %.4f max %.4f deg (nominal %.4f)\n",
              median(errors), *std::max_element(errors.begin(), errors.end()), median(before));
  EXPECT_LT(median(errors), median(before) / 3);
  EXPECT_EQ(r->board.placements, 8u);
  EXPECT_GE(r->board.relabelled, 2u);
  for (const auto& p : r->pairs) EXPECT_EQ(p.board_matches, 48u);
  EXPECT_LT(r->rms_px, 0.5);
}

TEST(ExtrinsicsBoard, APairShortOfMatchesIsToldWhereTheBoardWasFound) {
  const BoardRing ring = board_ring();
  calib::ExtrinsicsOptions options;
  options.board = ring.board;
  // Set 0 alone: cam01 sees board01, cam02 board23, never one board together.
  std::vector<calib::FrameSet> sets = read_board_ring_sets(ring, 1, 2);
  auto r = calib::calibrate_extrinsics(ring.nominal, sets, options);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().where, "cam01-cam02");
  EXPECT_THAT(r.error().reason, HasSubstr("0 of them the board's"));
  EXPECT_THAT(r.error().reason, HasSubstr("the board (--board) was found by cam01 (set 0) and by "
                                          "cam02 (set 0), but never seen by both at once"));
  EXPECT_THAT(r.error().reason, HasSubstr("place it where both see it"));
  // cam01's image blank: the board was found by cam00 only.
  sets[0][1] = cv::Mat(sets[0][1].size(), sets[0][1].type(), cv::Scalar(128, 128, 128));
  r = calib::calibrate_extrinsics(ring.nominal, sets, options);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().where, "cam00-cam01");
  EXPECT_THAT(r.error().reason,
              HasSubstr("the board (--board) was found by cam00 (set 0) but in no image of cam01"));
}

TEST(ExtrinsicsBoard, ABoardFoundNowhereIsSaid) {
  // The textureless scene of extrinsics_test.cpp, with --board: still refused, and the error
  // says the board was in neither camera's images.
  const config::Rig rig = small_rig(8, 320, 80);
  const calib::FrameSet set(rig.cameras.size(), cv::Mat(320, 320, CV_8UC3, cv::Scalar(120)));
  calib::ExtrinsicsOptions options;
  options.board = ring_chessboard();
  auto r = calib::calibrate_extrinsics(rig, std::vector<calib::FrameSet>{set}, options);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().where, "cam00-cam01");
  EXPECT_THAT(r.error().reason, HasSubstr("the board (--board) was found in no image of cam00 or "
                                          "cam01"));
}

TEST(ExtrinsicsBoard, WithoutTheBoardTheSameSetsAreRefusedNamingTheCameras) {
  // The boards' squares as scene texture: every match is between two neighbours (8 x 80 degrees
  // leave next-but-one neighbours no common view), so no camera's turn about the vertical is
  // pinned, and the repeated squares match ambiguously. Calibrated anyway, the ring came out
  // about 1 degree off; it must be refused with the cameras and the fix named. Release only
  // (scripts/test), as the first case's sets: with the two sets of the sanitizers' case a pair
  // falls short of matches first.
  const BoardRing ring = board_ring();
  const std::vector<calib::FrameSet> sets = read_board_ring_sets(ring, kBoardRingSets, 4);
  const auto r = calib::calibrate_extrinsics(ring.nominal, sets, {});
  ASSERT_FALSE(r) << "calibrated without a board";
  EXPECT_THAT(r.error().where, HasSubstr("cam00, cam01"));
  EXPECT_THAT(r.error().reason, HasSubstr("points seen by three cameras"));
  EXPECT_THAT(r.error().reason, HasSubstr("--board"));
}

}  // namespace
}  // namespace omnicap::test
