// The depth-based baseline (Schroers Sec. 6) against the sim's ground truth
// (support/neighbour_truth.h): two neighbouring ideal cameras of sim16 at a quarter of its size,
// the true match of every pixel both see from ray casting. Where SGBM finds a depth the match is
// close to the truth, in both directions of the pair; distant content maps like the plane at
// infinity; where it finds none the homography's guess is what comes out.

#include <gtest/gtest.h>

#include <cstdio>
#include <string>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "omnicap/config/rig.h"
#include "omnicap/config/sim_setup.h"
#include "omnicap/core/ring_camera.h"
#include "omnicap/pipeline/depth_correspondence.h"
#include "omnicap/pipeline/flow.h"
#include "support/neighbour_truth.h"

namespace omnicap::pipeline {
namespace {

using test::quantile;

constexpr double kScale = 0.25;

struct Sim16Pair {
  config::Rig rig = *config::default_rig();
  Intrinsics ideal = scaled_intrinsics(rig.ideal, kScale);  // 256 x 256
  double a0 = deg_to_rad(rig.cameras[0].alpha_deg);
  double a1 = deg_to_rad(rig.cameras[1].alpha_deg);  // 22.5 degrees on
  drivers::sim::SceneSnapshot scene;
  test::NeighbourTruth forward, backward;  // 0 -> 1 and 1 -> 0

  explicit Sim16Pair(const config::Scene& s)
      : scene(s, 0),
        forward(scene, ideal, rig.radius_m, a0, a1),
        backward(scene, ideal, rig.radius_m, a1, a0) {}
};

const Sim16Pair& indoor() {
  static const Sim16Pair p(*config::default_scene());
  return p;
}

const Sim16Pair& distant() {
  static const Sim16Pair p(
      *config::load_scene_file(std::string(OMNICAP_SOURCE_DIR) + "/config/scenes/distant.yaml"));
  return p;
}

/// Of the truth pixels, those SGBM found a depth for.
std::vector<double> valid_errors(const test::NeighbourTruth& t, const cv::Mat& field,
                                 const cv::Mat& valid) {
  return t.errors(field, [&](std::size_t i) { return valid.at<std::uint8_t>(t.pixels[i]) != 0; });
}

TEST(SgbmCorrespondence, FindsTheTrueMatchesWhereItHasADepth) {
  const Sim16Pair& p = indoor();
  SgbmCorrespondence sgbm;
  for (const bool forward : {true, false}) {
    const test::NeighbourTruth& t = forward ? p.forward : p.backward;
    const double from = forward ? p.a0 : p.a1;
    const double to = forward ? p.a1 : p.a0;
    ASSERT_GT(t.pixels.size(), 3000u);
    cv::Mat field;
    ASSERT_TRUE(sgbm.compute(t.from, t.to, p.ideal, p.rig.radius_m, from, to, field));
    ASSERT_EQ(field.type(), CV_32FC2);
    ASSERT_EQ(field.size(), t.from.size());
    ASSERT_EQ(sgbm.valid().type(), CV_8U);
    const auto e = valid_errors(t, field, sgbm.valid());
    const double found = static_cast<double>(e.size()) / static_cast<double>(t.pixels.size());
    const cv::Mat at_infinity =
        test::homography_field(ring_homography(p.ideal, to, from), t.from.size());
    const double baseline = quantile(t.errors(at_infinity), 0.5);
    const double median = quantile(e, 0.5);
    const double all_median = quantile(t.errors(field), 0.5);
    std::printf(
        "indoor %s: depth for %.1f %% of the truth pixels (%.1f %% of the image), "
        "EPE median %.3f p90 %.3f px there; over all truth pixels median %.3f "
        "(homography alone %.3f); %d disparities\n",
        forward ? "0->1" : "1->0", 100 * found,
        100 * cv::countNonZero(sgbm.valid()) / static_cast<double>(field.total()), median,
        quantile(e, 0.9), all_median, baseline, sgbm.num_disparities());
    // Measured: 99.9 / 98.6 % found, medians 0.072 / 0.082 px, p90 0.27 / 0.31 px.
    EXPECT_GT(found, 0.9);
    EXPECT_LT(median, 0.25);
    EXPECT_LT(quantile(e, 0.9), 1.0);
    EXPECT_LT(all_median, baseline / 10);
    // Where it has no depth, the plane at infinity's match, exactly.
    for (int y = 0; y < field.rows; ++y) {
      for (int x = 0; x < field.cols; ++x) {
        if (sgbm.valid().at<std::uint8_t>(y, x) != 0) continue;
        const cv::Vec2f d = field.at<cv::Vec2f>(y, x) - at_infinity.at<cv::Vec2f>(y, x);
        ASSERT_LT(cv::norm(d), 1e-3) << x << ", " << y;
      }
    }
  }
}

TEST(SgbmCorrespondence, MapsDistantContentLikeThePlaneAtInfinity) {
  const Sim16Pair& p = distant();
  const test::NeighbourTruth& t = p.forward;
  SgbmCorrespondence sgbm;
  cv::Mat field;
  ASSERT_TRUE(sgbm.compute(t.from, t.to, p.ideal, p.rig.radius_m, p.a0, p.a1, field));
  const cv::Mat at_infinity =
      test::homography_field(ring_homography(p.ideal, p.a1, p.a0), t.from.size());
  // Beyond 30 m the true parallax is under 0.4 px at this size.
  const auto far = [&](std::size_t i) {
    return t.distances[i] > 30 && sgbm.valid().at<std::uint8_t>(t.pixels[i]) != 0;
  };
  const auto from_truth = t.errors(field, far);
  const auto truth_parallax = t.errors(at_infinity, far);
  std::vector<double> from_infinity;
  for (std::size_t i = 0; i < t.pixels.size(); ++i) {
    if (!far(i)) continue;
    const cv::Vec2f d = field.at<cv::Vec2f>(t.pixels[i]) - at_infinity.at<cv::Vec2f>(t.pixels[i]);
    from_infinity.push_back(cv::norm(d));
  }
  ASSERT_GT(from_infinity.size(), 1000u);
  std::printf(
      "distant, beyond 30 m: %zu pixels with a depth; off the homography median %.3f "
      "p90 %.3f px (the truth is %.3f / %.3f px off it); EPE median %.3f p90 %.3f px\n",
      from_infinity.size(), quantile(from_infinity, 0.5), quantile(from_infinity, 0.9),
      quantile(truth_parallax, 0.5), quantile(truth_parallax, 0.9), quantile(from_truth, 0.5),
      quantile(from_truth, 0.9));
  // Measured: 0.058 / 0.22 px off the homography, EPE 0.17 / 0.27 px (SGBM's sub-pixel
  // disparities of a fraction of a pixel lean towards 0).
  EXPECT_LT(quantile(from_infinity, 0.5), 0.25);
  EXPECT_LT(quantile(from_infinity, 0.9), 0.6);
  EXPECT_LT(quantile(from_truth, 0.5), 0.4);
}

// repair_flow_edges (flow.h) on SGBM's matches, as the `best` preset runs it before the
// variational refinement: at the depth edges of the indoor scene (truth pixels with a neighbour
// 2 or 4 px away on another surface or not seen by both) the matches come nearer the truth, and
// elsewhere they stay as good. Its minimum gain keeps it to the few edges with contrast enough
// to say which flow is right (a smaller one corrects more matches here but renders worse:
// omnistereo_renderer_test and bench_omnistereo measure what it is for).
TEST(SgbmCorrespondence, EdgeRepairBringsItsMatchesAtDepthEdgesNearerTheTruth) {
  const Sim16Pair& p = indoor();
  SgbmCorrespondence sgbm;
  FlowEdgeBuffers buffers;
  // Sums of squared end-point errors, each clamped at 10 px (a lost match counts, but not more
  // than its neighbourhood), [edge, elsewhere][before, after].
  double sum[2][2] = {};
  std::size_t count[2] = {};
  for (const bool forward : {true, false}) {
    const test::NeighbourTruth& t = forward ? p.forward : p.backward;
    const double from = forward ? p.a0 : p.a1;
    const double to = forward ? p.a1 : p.a0;
    cv::Mat field;
    ASSERT_TRUE(sgbm.compute(t.from, t.to, p.ideal, p.rig.radius_m, from, to, field));
    // Into the pre-aligned frame the flow works in: `to` seen from `from` at infinity.
    const Eigen::Matrix3d to_from = ring_homography(p.ideal, from, to);
    const auto alignment = make_strip_alignment(t.from.size(), to_from, 0, t.from.cols, 0, 0);
    ASSERT_TRUE(alignment);
    cv::Mat from_gray, to_gray, warped;
    cv::cvtColor(t.from, from_gray, cv::COLOR_BGR2GRAY);
    cv::cvtColor(t.to, to_gray, cv::COLOR_BGR2GRAY);
    cv::remap(to_gray, warped, alignment->map_xy, alignment->map_frac, cv::INTER_LINEAR,
              cv::BORDER_REPLICATE);
    cv::Mat flow(field.size(), CV_32FC2);
    for (int y = 0; y < flow.rows; ++y) {
      for (int x = 0; x < flow.cols; ++x) {
        const cv::Vec2f q = field.at<cv::Vec2f>(y, x);
        flow.at<cv::Vec2f>(y, x) = apply_homography(alignment->to_from, q[0], q[1]) -
                                   cv::Vec2f(static_cast<float>(x), static_cast<float>(y));
      }
    }
    ASSERT_GT(repair_flow_edges(from_gray, warped, flow, FlowEdgeRepair{}, buffers), 100u);
    cv::Mat repaired(field.size(), CV_32FC2);
    for (int y = 0; y < flow.rows; ++y) {
      for (int x = 0; x < flow.cols; ++x) {
        const cv::Vec2f f = flow.at<cv::Vec2f>(y, x);
        repaired.at<cv::Vec2f>(y, x) = apply_homography(
            alignment->to_from_inverse, static_cast<float>(x) + f[0], static_cast<float>(y) + f[1]);
      }
    }
    cv::Mat distance(field.size(), CV_32F, cv::Scalar(-1));
    for (std::size_t i = 0; i < t.pixels.size(); ++i) {
      distance.at<float>(t.pixels[i]) = static_cast<float>(t.distances[i]);
    }
    const auto before = t.errors(field);
    const auto after = t.errors(repaired);
    for (std::size_t i = 0; i < t.pixels.size(); ++i) {
      const cv::Point px = t.pixels[i];
      bool edge = false;
      for (const int k : {-4, -2, 2, 4}) {
        for (const cv::Point n : {px + cv::Point(k, 0), px + cv::Point(0, k)}) {
          const bool inside = n.x >= 0 && n.y >= 0 && n.x < distance.cols && n.y < distance.rows;
          const float d = inside ? distance.at<float>(n) : -1.0F;
          edge = edge || d < 0 || std::abs(d - t.distances[i]) > 0.15;
        }
      }
      const int c = edge ? 0 : 1;
      sum[c][0] += std::min(before[i] * before[i], 100.0);
      sum[c][1] += std::min(after[i] * after[i], 100.0);
      ++count[c];
    }
  }
  ASSERT_GT(count[0], 1000u);
  const auto rms = [&](int c, int k) { return std::sqrt(sum[c][k] / count[c]); };
  std::printf(
      "indoor, both directions: at depth edges (%zu px) RMS EPE %.3f px before the edge "
      "repair, %.3f after; elsewhere (%zu px) %.3f and %.3f\n",
      count[0], rms(0, 0), rms(0, 1), count[1], rms(1, 0), rms(1, 1));
  // Measured: 1.959 -> 1.889 px at the edges, 0.321 -> 0.321 elsewhere.
  EXPECT_LT(rms(0, 1), 0.98 * rms(0, 0));
  EXPECT_LT(rms(1, 1), 1.005 * rms(1, 0));
}

TEST(SgbmCorrespondence, GivesTheSameMatchesWhateverItComputedBefore) {
  const Sim16Pair& p = indoor();
  const test::NeighbourTruth& t = p.forward;
  SgbmCorrespondence reused;
  cv::Mat first, other, again;
  ASSERT_TRUE(reused.compute(t.from, t.to, p.ideal, p.rig.radius_m, p.a0, p.a1, first));
  const cv::Mat first_valid = reused.valid().clone();
  ASSERT_TRUE(reused.compute(t.to, t.from, p.ideal, p.rig.radius_m, p.a1, p.a0, other));
  ASSERT_TRUE(reused.compute(t.from, t.to, p.ideal, p.rig.radius_m, p.a0, p.a1, again));
  EXPECT_EQ(cv::norm(first, again, cv::NORM_INF), 0);
  EXPECT_EQ(cv::norm(first_valid, reused.valid(), cv::NORM_INF), 0);
  // Only the angle apart matters: the same images as cameras 1 and 2 (45 degrees) match alike,
  // from the kept rectification or a new one.
  const double a2 = deg_to_rad(p.rig.cameras[2].alpha_deg);
  SgbmCorrespondence fresh;
  cv::Mat kept, anew;
  ASSERT_TRUE(reused.compute(t.from, t.to, p.ideal, p.rig.radius_m, p.a1, a2, kept));
  ASSERT_TRUE(fresh.compute(t.from, t.to, p.ideal, p.rig.radius_m, p.a1, a2, anew));
  EXPECT_LT(cv::norm(kept, first, cv::NORM_INF), 1e-3);
  EXPECT_LT(cv::norm(anew, first, cv::NORM_INF), 1e-3);
  EXPECT_EQ(cv::norm(fresh.valid(), first_valid, cv::NORM_INF), 0);
  // Grey images work too, and find about as much.
  cv::Mat grey_from, grey_to, grey;
  cv::cvtColor(t.from, grey_from, cv::COLOR_BGR2GRAY);
  cv::cvtColor(t.to, grey_to, cv::COLOR_BGR2GRAY);
  ASSERT_TRUE(reused.compute(grey_from, grey_to, p.ideal, p.rig.radius_m, p.a0, p.a1, grey));
  EXPECT_LT(quantile(t.errors(grey), 0.5), 0.25);
}

// `balanced` matches at half size (SgbmOptions::downscale) and takes the matches back up: they
// must be in full-size pixels and about as close to the truth, in both directions.
TEST(SgbmCorrespondence, MatchedAtHalfSizeItsMatchesAreFullSizeAndCloseToTheTruth) {
  const Sim16Pair& p = indoor();
  SgbmOptions half;
  half.downscale = 2;
  SgbmCorrespondence coarse(half);
  SgbmCorrespondence full;
  for (const bool forward : {true, false}) {
    const test::NeighbourTruth& t = forward ? p.forward : p.backward;
    const double from = forward ? p.a0 : p.a1;
    const double to = forward ? p.a1 : p.a0;
    cv::Mat field, full_field;
    ASSERT_TRUE(coarse.compute(t.from, t.to, p.ideal, p.rig.radius_m, from, to, field));
    ASSERT_TRUE(full.compute(t.from, t.to, p.ideal, p.rig.radius_m, from, to, full_field));
    ASSERT_EQ(field.size(), t.from.size());
    ASSERT_EQ(coarse.valid().size(), t.from.size());
    const auto e = valid_errors(t, field, coarse.valid());
    const double found = static_cast<double>(e.size()) / static_cast<double>(t.pixels.size());
    const cv::Mat at_infinity =
        test::homography_field(ring_homography(p.ideal, to, from), t.from.size());
    const double baseline = quantile(t.errors(at_infinity), 0.5);
    std::printf(
        "indoor %s at half size: depth for %.1f %% of the truth pixels, EPE median %.3f p90 "
        "%.3f px there (full size: %.3f, %.3f); %d disparities at half size\n",
        forward ? "0->1" : "1->0", 100 * found, quantile(e, 0.5), quantile(e, 0.9),
        quantile(valid_errors(t, full_field, full.valid()), 0.5),
        quantile(valid_errors(t, full_field, full.valid()), 0.9), coarse.num_disparities());
    EXPECT_GT(found, 0.9);
    EXPECT_LT(quantile(e, 0.5), 0.4);
    EXPECT_LT(quantile(e, 0.9), 1.5);
    EXPECT_LT(quantile(t.errors(field), 0.5), baseline / 5);
    EXPECT_LT(coarse.num_disparities(), full.num_disparities());
  }
}

// The renderer asks for the strip's columns and the rows that need flow only. There the matches
// must be as good as the whole image's: the stereo then matches only the rectified rows the part
// lies in, with a margin, so its vertical paths differ and its matches are not the same to the
// last bit (measured: 84 % within 0.05 px at full size, 94 % at half size).
TEST(SgbmCorrespondence, APartOfTheImageIsMatchedAsWellAsTheWholeImageThere) {
  const Sim16Pair& p = indoor();
  const test::NeighbourTruth& t = p.forward;
  const cv::Range columns(60, 150);
  const cv::Range rows(96, 160);
  const auto in_part = [&](std::size_t i) {
    const cv::Point q = t.pixels[i];
    return q.x >= columns.start && q.x < columns.end && q.y >= rows.start && q.y < rows.end;
  };
  for (const int downscale : {1, 2}) {
    SgbmOptions o;
    o.downscale = downscale;
    SgbmCorrespondence sgbm(o);
    cv::Mat whole, part;
    ASSERT_TRUE(sgbm.compute(t.from, t.to, p.ideal, p.rig.radius_m, p.a0, p.a1, whole));
    ASSERT_TRUE(
        sgbm.compute(t.from, t.to, p.ideal, p.rig.radius_m, p.a0, p.a1, part, columns, rows));
    const auto whole_errors = t.errors(whole, in_part);
    const auto part_errors = t.errors(part, in_part);
    ASSERT_GT(part_errors.size(), 500u);
    std::printf(
        "downscale %d, %zu truth pixels in the part: EPE median %.3f p90 %.3f px matched "
        "alone, %.3f and %.3f in the whole image\n",
        downscale, part_errors.size(), quantile(part_errors, 0.5), quantile(part_errors, 0.9),
        quantile(whole_errors, 0.5), quantile(whole_errors, 0.9));
    EXPECT_LT(quantile(part_errors, 0.5), quantile(whole_errors, 0.5) * 1.2 + 0.02);
    EXPECT_LT(quantile(part_errors, 0.9), quantile(whole_errors, 0.9) * 1.2 + 0.05);
  }
}

TEST(SgbmCorrespondence, RefusesBadInputsNamingTheReason) {
  const Intrinsics k = scaled_intrinsics(config::default_rig()->ideal, 1.0 / 16);  // 64 x 64
  const cv::Mat bgr(64, 64, CV_8UC3, cv::Scalar::all(128));
  const double a = deg_to_rad(22.5);
  SgbmCorrespondence sgbm;
  cv::Mat out;
  const auto reason = [&](const cv::Mat& from, const cv::Mat& to, const Intrinsics& ideal,
                          double radius, double alpha_from, double alpha_to) {
    const auto r = sgbm.compute(from, to, ideal, radius, alpha_from, alpha_to, out);
    EXPECT_FALSE(r);
    return r ? std::string() : r.error().message();
  };
  EXPECT_EQ(reason(bgr, cv::Mat(64, 63, CV_8UC3), k, 0.2, 0, a),
            "sgbm: needs two images of one size, got 64x64 and 63x64");
  EXPECT_EQ(reason(bgr, cv::Mat(64, 64, CV_8UC1), k, 0.2, 0, a),
            "sgbm: needs two images of one type, got CV_8UC3 and CV_8UC1");
  EXPECT_EQ(reason(cv::Mat(64, 64, CV_16UC1), cv::Mat(64, 64, CV_16UC1), k, 0.2, 0, a),
            "sgbm: needs 8-bit grey or BGR images, got CV_16UC1");
  EXPECT_EQ(reason(bgr, bgr, scaled_intrinsics(k, 0.5), 0.2, 0, a),
            "sgbm: the images are 64x64 but the ideal camera is 32x32");
  EXPECT_EQ(reason(bgr, bgr, k, 0, 0, a), "sgbm: the ring radius must be positive, got 0 m");
  EXPECT_EQ(reason(bgr, bgr, k, 0.2, a, a),
            "sgbm: no baseline: both cameras are at ring angle 22.5 deg");
  EXPECT_EQ(reason(bgr, bgr, k, 0.2, a, a + kTwoPi),
            "sgbm: no baseline: both cameras are at ring angle 22.5 deg");
  EXPECT_EQ(reason(bgr, bgr, k, 0.2, 0, deg_to_rad(-95)),
            "sgbm: the cameras look 95 deg apart; stereo needs less than 90");
  // A part outside the image.
  const auto part = sgbm.compute(bgr, bgr, k, 0.2, 0, a, out, cv::Range(10, 65));
  ASSERT_FALSE(part);
  EXPECT_EQ(part.error().message(), "sgbm: columns [10, 65) are not inside the image's 64");
  const auto no_rows =
      sgbm.compute(bgr, bgr, k, 0.2, 0, a, out, cv::Range::all(), cv::Range(20, 20));
  ASSERT_FALSE(no_rows);
  EXPECT_EQ(no_rows.error().message(), "sgbm: rows [20, 20) are not inside the image's 64");
  // A plain image pair of the right kind is accepted.
  EXPECT_TRUE(sgbm.compute(bgr, bgr, k, 0.2, 0, a, out));
}

}  // namespace
}  // namespace omnicap::pipeline
