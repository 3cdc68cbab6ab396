// omnicap calibrate extrinsics --board run as a user runs it (issue 26 point 4, shared/spec/
// interfaces.md "Calibration"): the textureless ring of board_ring.h, its sets as folders of
// PNGs; the report's board fields (JSON and the table), the rig it writes against the truth, a
// pair the board never joined named with where the board was found, and a bad board file
// refused before any frame is read, with nothing written.

#include <algorithm>
#include <filesystem>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "board_ring.h"
#include "omnicap/calib/extrinsics.h"
#include "omnicap/config/board.h"
#include "omnicap/config/rig.h"
#include "support/cli.h"

namespace omnicap::test {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using json = nlohmann::json;

/// The ring's nominal rig and board as files, and the command's arguments for `sets`.
struct Files {
  TempDir dir{"omnicap-calibrate-board"};
  fs::path rig = dir.path() / "nominal.yaml";
  fs::path board = dir.path() / "board.yaml";
  fs::path out = dir.path() / "calibrated.yaml";
  explicit Files(const BoardRing& ring) {
    EXPECT_TRUE(config::save_rig_file(ring.nominal, rig));
    dir.write("board.yaml", config::board_to_yaml(ring.board) + "\n");
  }
  std::vector<std::string> args(const std::vector<fs::path>& sets) const {
    std::vector<std::string> a = {"calibrate", "extrinsics",   "--rig", rig.string(),
                                  "--board",   board.string(), "--out", out.string()};
    for (const fs::path& s : sets) {
      a.push_back("--frames");
      a.push_back(s.string());
    }
    return a;
  }
};

TEST(CalibrateExtrinsicsBoardCli, ReportsEachPairsBoardMatchesAndWritesARigNearTheTruth) {
  // Release only (scripts/test), like ExtrinsicsBoard.ATexturelessRing..., whose sets it reads.
  const BoardRing ring = board_ring();
  const Files files(ring);
  auto args = files.args(cached_board_ring_sets(ring, kBoardRingSets, 4));
  args.push_back("--json");
  const auto r = omnicap(args);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json report = json::parse(r.out);
  EXPECT_EQ(report["sets"], kBoardRingSets);
  ASSERT_EQ(report["pairs"].size(), ring.nominal.cameras.size());
  for (const auto& p : report["pairs"]) {
    EXPECT_EQ(p["board_matches"], 96) << p["a"] << "-" << p["b"];
    EXPECT_EQ(p["matches"], p["board_matches"]) << p["a"] << "-" << p["b"];
  }
  const json& board = report["board"];
  EXPECT_EQ(board["file"], files.board.string());
  EXPECT_EQ(board["views"], 32);
  EXPECT_EQ(board["placements"], 16);
  EXPECT_EQ(board["used_views"], 32);
  EXPECT_GE(board["relabelled"].get<int>(), 4);
  EXPECT_NEAR(board["ring_radius_m"].get<double>(), 0.2, 0.002);
  EXPECT_TRUE(board["notes"].empty());
  const auto calibrated = config::load_rig_file(files.out);
  ASSERT_TRUE(calibrated) << calibrated.error().message();
  const auto errors = calib::rotation_differences_deg(*calibrated, ring.truth);
  EXPECT_LT(*std::max_element(errors.begin(), errors.end()), 0.1);
  EXPECT_EQ(omnicap({"rig", "check", files.out.string()}).exit_code, 0);
}

TEST(CalibrateExtrinsicsBoardCli, TheTableHasEachPairsBoardMatchesAndTheScaleCheck) {
  // Sets 0 and 1 at 2 x 2 supersampling (ExtrinsicsBoard.TwoSets...): small enough for the
  // sanitizers.
  const BoardRing ring = board_ring();
  const Files files(ring);
  const auto r = omnicap(files.args(cached_board_ring_sets(ring, 2, 2)));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("board"));
  EXPECT_THAT(r.out, ::testing::ContainsRegex("cam00-cam01 +48 +48 "));
  EXPECT_THAT(r.out, HasSubstr("8 placements seen by two or more cameras"));
  EXPECT_THAT(r.out, HasSubstr("the ring's radius by the board 0.199"));
  EXPECT_TRUE(fs::exists(files.out));
}

TEST(CalibrateExtrinsicsBoardCli, APairTheBoardNeverJoinedIsNamedAndNothingIsWritten) {
  const BoardRing ring = board_ring();
  const Files files(ring);
  const auto r = omnicap(files.args(cached_board_ring_sets(ring, 1, 2)));
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_THAT(r.err, HasSubstr("cam01-cam02"));
  EXPECT_THAT(r.err, HasSubstr("found by cam01 (set 0) and by cam02 (set 0), but never seen by "
                               "both at once"));
  EXPECT_FALSE(fs::exists(files.out));
}

TEST(CalibrateExtrinsicsBoardCli, ABadBoardFileIsRefusedNamingTheFieldBeforeAnyFrameIsRead) {
  const BoardRing ring = board_ring();
  const Files files(ring);
  files.dir.write("board.yaml", "{ type: chessboard, cols: 2, rows: 6, square_m: 0.04 }\n");
  // No such set folder: the board is read first.
  auto r = omnicap(files.args({files.dir.path() / "no-set"}));
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_THAT(r.err, HasSubstr("board.yaml:1:27: cols"));
  EXPECT_FALSE(fs::exists(files.out));
  fs::remove(files.board);
  r = omnicap(files.args({files.dir.path() / "no-set"}));
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_THAT(r.err, HasSubstr(files.board.string()));
  EXPECT_FALSE(fs::exists(files.out));
}

}  // namespace
}  // namespace omnicap::test
