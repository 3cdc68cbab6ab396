// Flow between neighbouring ideal cameras against the sim's ground truth
// (support/neighbour_truth.h): for every pixel of camera i whose surface camera j also sees, the
// true match comes from casting the ray, hitting the scene and projecting the point into j. Each
// preset finds it, and far better than the homography alone (the flow-free baseline of Schroers
// Fig. 10) on the near objects of the indoor scene.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include <Eigen/LU>

#include <opencv2/imgproc.hpp>

#include "omnicap/config/sim_setup.h"
#include "omnicap/core/ring_camera.h"
#include "omnicap/drivers/sim/render.h"
#include "omnicap/pipeline/flow.h"
#include "support/neighbour_truth.h"
#include "support/small_rig.h"

namespace omnicap::pipeline {
namespace {

using test::quantile;

struct Pair {
  config::Rig rig = test::small_rig(12, 192, 80);  // 30 degrees apart: 50 degrees of overlap
  drivers::sim::SceneSnapshot scene{*config::default_scene(), 0};
  test::NeighbourTruth truth{scene, rig.ideal, rig.radius_m,  // of cameras 0 and 1
                             deg_to_rad(rig.cameras[0].alpha_deg),
                             deg_to_rad(rig.cameras[1].alpha_deg)};
};

const Pair& pair() {
  static const Pair p;
  return p;
}

TEST(RingHomography, MapsDirectionsBetweenIdealCamerasExactly) {
  const Intrinsics k{256, 200, 300, 310, 127.5, 99.5};
  const double a = deg_to_rad(10);
  const double b = deg_to_rad(40);
  const Eigen::Matrix3d h = ring_homography(k, a, b);
  // A point very far away in a direction both see.
  const Eigen::Vector3d far =
      1e9 * Eigen::Vector3d(std::cos(deg_to_rad(25)), 0.1, -std::sin(deg_to_rad(25)));
  const auto in_a = project_world_point(k, {}, ideal_cam_from_world(a, 0.2), far);
  const auto in_b = project_world_point(k, {}, ideal_cam_from_world(b, 0.2), far);
  ASSERT_TRUE(in_a && in_b);
  const Eigen::Vector3d mapped = h * Eigen::Vector3d(in_b->x(), in_b->y(), 1);
  EXPECT_NEAR((mapped.head<2>() / mapped.z() - *in_a).norm(), 0, 1e-6);
}

TEST(NeighbourFlow, FindsTheTrueMatchesFarBetterThanTheHomographyAlone) {
  const Pair& p = pair();
  ASSERT_GT(p.truth.pixels.size(), 500u);
  const Eigen::Matrix3d h = ring_homography(p.rig.ideal, deg_to_rad(p.rig.cameras[0].alpha_deg),
                                            deg_to_rad(p.rig.cameras[1].alpha_deg));
  // The baseline: every point treated as if at infinity.
  const cv::Mat baseline = test::homography_field(h.inverse(), p.truth.from.size());
  const double baseline_median = quantile(p.truth.errors(baseline), 0.5);
  EXPECT_GT(baseline_median, 2.0) << "the scene is not near enough to need flow";
  for (FlowPreset preset : {FlowPreset::preview, FlowPreset::balanced, FlowPreset::best}) {
    NeighbourFlow flow(preset);
    cv::Mat field;
    ASSERT_TRUE(flow.compute(p.truth.from, p.truth.to, h, field));
    const auto e = p.truth.errors(field);
    const double median = quantile(e, 0.5);
    RecordProperty(std::string(to_string(preset)) + "_median_epe_px", std::to_string(median));
    RecordProperty(std::string(to_string(preset)) + "_p90_epe_px",
                   std::to_string(quantile(e, 0.9)));
    EXPECT_LT(median, preset == FlowPreset::preview ? 1.0 : 0.5) << to_string(preset);
    EXPECT_LT(median, baseline_median / 4) << to_string(preset);
  }
  RecordProperty("homography_only_median_epe_px", std::to_string(baseline_median));
}

TEST(NeighbourFlow, RefusesImagesOfDifferentSizesAndNamesThePresets) {
  NeighbourFlow flow(FlowPreset::preview);
  cv::Mat out;
  const auto refused =
      flow.compute(cv::Mat(8, 8, CV_8U), cv::Mat(8, 9, CV_8U), Eigen::Matrix3d::Identity(), out);
  ASSERT_FALSE(refused);
  EXPECT_NE(refused.error().reason.find("8x8 and 9x8"), std::string::npos);
  EXPECT_EQ(*parse_flow_preset("best"), FlowPreset::best);
  const auto bad = parse_flow_preset("fast");
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().message(),
            "quality: unknown quality 'fast'; expected one of preview, balanced, best");
}

// The strip's pre-alignment is made once per direction: it refuses a strip outside the image,
// maps the window through H^-1 (here a shift by 3 columns), and the flow refuses images of
// another size than the one it was made for.
TEST(NeighbourFlow, AStripAlignmentIsCheckedAndMapsTheWindowThroughTheInverseHomography) {
  Eigen::Matrix3d shift = Eigen::Matrix3d::Identity();
  shift(0, 2) = 3;  // to's pixel x lands on from's x + 3
  const auto outside = make_strip_alignment(cv::Size(40, 20), shift, 30, 41, 4, 4);
  ASSERT_FALSE(outside);
  EXPECT_EQ(outside.error().reason, "strip [30, 41) is not inside the image's 40 columns");

  const auto a = make_strip_alignment(cv::Size(40, 20), shift, 10, 20, 4, 30);
  ASSERT_TRUE(a) << a.error().message();
  EXPECT_EQ(a->window_x0, 6);
  EXPECT_EQ(a->window_x1, 40);  // the context stops at the image's edge
  const cv::Vec2f back = apply_homography(a->to_from_inverse, 15, 7);
  EXPECT_NEAR(back[0], 12, 1e-5);
  EXPECT_NEAR(back[1], 7, 1e-5);
  const cv::Vec2f there = apply_homography(a->to_from, back[0], back[1]);
  EXPECT_NEAR(there[0], 15, 1e-5);

  // A ramp shifted by the homography: pre-aligned, the window agrees with `from` exactly, so
  // the flow is zero and the match is H^-1 p.
  cv::Mat to(20, 40, CV_8U);
  cv::Mat from(20, 40, CV_8U);
  for (int y = 0; y < 20; ++y) {
    for (int x = 0; x < 40; ++x) {
      to.at<std::uint8_t>(y, x) = static_cast<std::uint8_t>(5 * x + 2 * y);
      from.at<std::uint8_t>(y, x) = static_cast<std::uint8_t>(5 * (x - 3) + 2 * y);
    }
  }
  NeighbourFlow flow(FlowPreset::preview);
  cv::Mat out;
  const auto stats = flow.compute_strip(from, to, *a, FlowSkip{}, out);
  ASSERT_TRUE(stats) << stats.error().message();
  ASSERT_EQ(out.size(), cv::Size(10, 20));
  EXPECT_NEAR(out.at<cv::Vec2f>(9, 5)[0], 12, 0.5);
  EXPECT_NEAR(out.at<cv::Vec2f>(9, 5)[1], 9, 0.5);

  const auto wrong = flow.compute_strip(from.colRange(0, 39).clone(), to, *a, FlowSkip{}, out);
  ASSERT_FALSE(wrong);
  EXPECT_NE(wrong.error().reason.find("of 40x20, got 39x20 and 40x20"), std::string::npos)
      << wrong.error().reason;
}

// Regression: a strip where only the top band disagrees is flowed as a run of 16 rows plus 8
// of context, 24 rows by 120 columns; OpenCV 4.6's DIS segfaults on that (found by the preview
// window's test on a 12-camera rig at 128 px). The run is now grown to 32 rows.
/// A 128 x 120 texture whose top band (rows 0-15) moved 2 px right in `to`, the rest still, and
/// the strip [16, 104) of it with 16 columns of context each side.
struct TopBandMoved {
  cv::Mat from = cv::Mat(128, 120, CV_8U);
  cv::Mat to;
  StripAlignment alignment;

  TopBandMoved() {
    cv::RNG rng(7);
    rng.fill(from, cv::RNG::UNIFORM, 0, 255);
    cv::GaussianBlur(from, from, cv::Size(0, 0), 2);
    to = from.clone();
    from.rowRange(0, 16).colRange(0, 118).copyTo(to.rowRange(0, 16).colRange(2, 120));
    alignment = *make_strip_alignment(from.size(), Eigen::Matrix3d::Identity(), 16, 104, 16, 16);
  }
};

TEST(NeighbourFlow, AShortRunOfBandsIsGrownToWhatDisCanTake) {
  const TopBandMoved scene;  // only band 0 disagrees
  const cv::Mat& from = scene.from;
  const cv::Mat& to = scene.to;
  const StripAlignment& a = scene.alignment;
  FlowSkip skip;
  skip.enabled = true;
  skip.tile_px = 8;
  NeighbourFlow flow(FlowPreset::preview);
  cv::Mat out;
  const auto stats = flow.compute_strip(from, to, a, skip, out);
  ASSERT_TRUE(stats) << stats.error().message();
  EXPECT_EQ(stats->flowed_px, 16u * 88);
  EXPECT_EQ(stats->skipped_px, 112u * 88);
  // Where it flowed, it found the motion: from's (x, y) is to's (x + 2, y).
  EXPECT_NEAR(out.at<cv::Vec2f>(8, 44)[0], 16 + 44 + 2, 1.0);
  EXPECT_NEAR(out.at<cv::Vec2f>(64, 44)[0], 16 + 44, 1e-4);  // skipped: the homography

  // Images too short for DIS at that width are refused, not handed to it.
  const auto short_a =
      make_strip_alignment(cv::Size(120, 24), Eigen::Matrix3d::Identity(), 16, 104, 16, 16);
  ASSERT_TRUE(short_a);
  const auto refused = flow.compute_strip(from.rowRange(0, 24).clone(), to.rowRange(0, 24).clone(),
                                          *short_a, FlowSkip{}, out);
  ASSERT_FALSE(refused);
  EXPECT_NE(refused.error().reason.find("too small for the flow"), std::string::npos)
      << refused.error().reason;
}

// With an initial correspondence (the renderer's stereo), the flow asks it for the rows of each
// run of bands that needs flow only, and takes its matches there as they are (`balanced`: no
// refinement; the edge repair finds nothing to mend in a uniform motion).
TEST(NeighbourFlow, AnInitialCorrespondenceIsAskedOnlyForTheRowsThatNeedFlow) {
  const TopBandMoved scene;
  const cv::Mat& from = scene.from;
  const cv::Mat& to = scene.to;
  const StripAlignment& a = scene.alignment;
  // The true matches: from's (x, y) is to's (x + 2, y) in the top band, (x, y) below.
  struct Recorder final : InitialCorrespondence {
    explicit Recorder(cv::Size size) : matches(size, CV_32FC2) {
      for (int y = 0; y < size.height; ++y) {
        for (int x = 0; x < size.width; ++x) {
          matches.at<cv::Vec2f>(y, x) =
              cv::Vec2f(static_cast<float>(x + (y < 16 ? 2 : 0)), static_cast<float>(y));
        }
      }
    }
    Result<const cv::Mat*> for_rows(cv::Range rows) override {
      asked.push_back(rows);
      return &matches;
    }
    cv::Mat matches;
    std::vector<cv::Range> asked;
  };
  FlowSkip skip;
  skip.enabled = true;
  skip.tile_px = 8;
  NeighbourFlow flow(FlowPreset::balanced);
  cv::Mat out;
  Recorder initial(from.size());
  const auto stats = flow.compute_strip(from, to, a, skip, out, &initial);
  ASSERT_TRUE(stats) << stats.error().message();
  ASSERT_EQ(initial.asked.size(), 1u);
  EXPECT_EQ(initial.asked[0], cv::Range(0, 24));  // band 0 and 8 rows of context
  EXPECT_EQ(stats->flowed_px, 16u * 88);
  EXPECT_EQ(stats->skipped_px, 112u * 88);
  for (const int x : {0, 44, 87}) {
    EXPECT_NEAR(out.at<cv::Vec2f>(8, x)[0], 16 + x + 2, 1e-4) << x;  // the initial match
    EXPECT_NEAR(out.at<cv::Vec2f>(64, x)[0], 16 + x, 1e-4) << x;     // skipped: the homography
  }

  // Without skipping, every row is asked for at once.
  Recorder every(from.size());
  ASSERT_TRUE(flow.compute_strip(from, to, a, FlowSkip{}, out, &every));
  ASSERT_EQ(every.asked.size(), 1u);
  EXPECT_EQ(every.asked[0], cv::Range(0, 128));
  EXPECT_NEAR(out.at<cv::Vec2f>(64, 44)[0], 16 + 44, 1e-4);

  // A correspondence of the wrong size is refused, naming what it must be.
  struct Wrong final : InitialCorrespondence {
    Result<const cv::Mat*> for_rows(cv::Range) override { return &matches; }
    cv::Mat matches = cv::Mat(10, 10, CV_32FC2);
  } wrong;
  const auto refused = flow.compute_strip(from, to, a, FlowSkip{}, out, &wrong);
  ASSERT_FALSE(refused);
  EXPECT_EQ(refused.error().reason,
            "the initial correspondence must be CV_32FC2 of the image's size");
}

// Block matching fattens a nearer surface: its flow spills a few pixels onto the background
// beside it, and a smooth flow can do the reverse. A textured square that moves 6 px over a
// still textured background, with the square's flow spilled 2 px beyond its left, top and bottom
// edges and the background's 2 px into its right edge: repair_flow_edges gives all four bands
// back their own flow when it may take any neighbour's, and only the shrunk right edge (the
// square's own, longer flow) by default; it leaves the rest as it was, and changes nothing on
// textureless content.
TEST(RepairFlowEdges, GivesEdgesBackTheFlowOfTheirOwnSurfaceTheNearerOneByDefault) {
  // Random 2 px blocks of any grey: content whose wrong matches cost far more than the repair's
  // minimum gain.
  cv::RNG rng(7);
  auto blocks = [&] {
    cv::Mat coarse(48, 48, CV_8U);
    rng.fill(coarse, cv::RNG::UNIFORM, 0, 256);
    cv::Mat fine;
    cv::resize(coarse, fine, cv::Size(96, 96), 0, 0, cv::INTER_NEAREST);
    return fine;
  };
  const cv::Mat background = blocks();
  const cv::Mat texture = blocks();
  const cv::Rect square(32, 30, 30, 34);
  constexpr int kMotion = 6;
  cv::Mat from = background.clone();
  cv::Mat to = background.clone();
  texture(square).copyTo(from(square));
  texture(square).copyTo(to(square + cv::Point(kMotion, 0)));

  cv::Mat truth(from.size(), CV_32FC2, cv::Scalar(0, 0));
  truth(square).setTo(cv::Scalar(kMotion, 0));
  cv::Mat before = truth.clone();
  const std::array<cv::Rect, 3> spilled{
      cv::Rect(square.x - 2, square.y, 2, square.height),
      cv::Rect(square.x, square.y - 2, square.width, 2),
      cv::Rect(square.x, square.y + square.height, square.width, 2)};
  const cv::Rect shrunk(square.x + square.width - 2, square.y, 2, square.height);
  for (const cv::Rect& r : spilled) before(r).setTo(cv::Scalar(kMotion, 0));
  before(shrunk).setTo(cv::Scalar(0, 0));

  auto wrong_in = [&](const cv::Mat& f, const cv::Rect& r) {
    int wrong = 0;
    for (int y = r.y; y < r.y + r.height; ++y) {
      for (int x = r.x; x < r.x + r.width; ++x) {
        wrong +=
            static_cast<int>(cv::norm(f.at<cv::Vec2f>(y, x) - truth.at<cv::Vec2f>(y, x)) > 0.5);
      }
    }
    return wrong;
  };
  const int spilled_px = 2 * (square.height + 2 * square.width);
  const int shrunk_px = 2 * square.height;
  int wrong_spilled = 0;
  for (const cv::Rect& r : spilled) wrong_spilled += wrong_in(before, r);
  ASSERT_EQ(wrong_spilled, spilled_px);
  ASSERT_EQ(wrong_in(before, shrunk), shrunk_px);

  FlowEdgeBuffers buffers;
  auto check_untouched_away_from_edges = [&](const cv::Mat& flow) {
    // The square's inside and the background beyond reach.
    const cv::Rect inside(square.x + 4, square.y + 4, square.width - 8, square.height - 8);
    EXPECT_EQ(wrong_in(flow, inside), 0);
    EXPECT_EQ(cv::norm(flow(cv::Rect(0, 0, 20, 96)), before(cv::Rect(0, 0, 20, 96)), cv::NORM_INF),
              0.0);
  };
  cv::Mat any_flow = before.clone();
  {
    FlowEdgeRepair any;
    any.longer_only = false;
    cv::Mat& flow = any_flow;
    const std::size_t changed = repair_flow_edges(from, to, flow, any, buffers);
    int still_wrong = wrong_in(flow, shrunk);
    for (const cv::Rect& r : spilled) still_wrong += wrong_in(flow, r);
    const int all = spilled_px + shrunk_px;
    // Measured: 14 of 256 (10 of them in the shrunk band), where a block beside the edge
    // happens to be as grey as the one the wrong flow points at.
    EXPECT_LE(still_wrong, all / 10) << "of " << all << " wrong pixels";
    EXPECT_GE(changed, static_cast<std::size_t>(all - still_wrong));
    check_untouched_away_from_edges(flow);
  }
  {
    cv::Mat flow = before.clone();
    const std::size_t changed = repair_flow_edges(from, to, flow, FlowEdgeRepair{}, buffers);
    const int still_wrong = wrong_in(flow, shrunk);
    // Measured: 10 of 68, the same pixels as with any flow allowed.
    EXPECT_LE(still_wrong, shrunk_px / 5) << "of " << shrunk_px << " shrunk pixels";
    EXPECT_EQ(cv::norm(flow(shrunk), any_flow(shrunk), cv::NORM_INF), 0.0);
    EXPECT_GE(changed, static_cast<std::size_t>(shrunk_px - still_wrong));
    // The fattened edges keep the square's flow: a shorter one is never taken.
    for (const cv::Rect& r : spilled) {
      EXPECT_EQ(cv::norm(flow(r), before(r), cv::NORM_INF), 0.0) << r;
    }
    check_untouched_away_from_edges(flow);
  }

  // Without texture every flow matches as well as any other: nothing is taken.
  const cv::Mat flat(from.size(), CV_8U, cv::Scalar(128));
  cv::Mat flat_flow = before.clone();
  EXPECT_EQ(repair_flow_edges(flat, flat, flat_flow, FlowEdgeRepair{}, buffers), 0u);
  EXPECT_EQ(cv::norm(flat_flow, before, cv::NORM_INF), 0.0);
}

}  // namespace
}  // namespace omnicap::pipeline
