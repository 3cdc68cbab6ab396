// The omnistereo renderer against the sim's ground truth: a 16-camera ring like sim16 at 192 x
// 192 films the indoor scene; the stereo pair it renders is scored against ray-traced truth
// slices on the pixels both interpolating cameras see (truth_slice_geometry), overall and on
// near objects. Also: slice mapping against the reference mode, the baselines, the 0/360 seam,
// a camera whose pose is off by 2 degrees, an object inside the minimum visible depth,
// textureless walls, skipping the flow where the scene is far, other pixel formats, determinism
// and bad input.

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Geometry>
#include <opencv2/imgproc.hpp>

#include "omnicap/config/scene.h"
#include "omnicap/config/sim_setup.h"
#include "omnicap/core/ring_camera.h"
#include "omnicap/drivers/sim/perturb.h"
#include "omnicap/drivers/sim/render.h"
#include "omnicap/pipeline/omnistereo_renderer.h"
#include "support/image_quality.h"
#include "support/small_rig.h"

namespace omnicap::pipeline {
namespace {

using test::psnr;
using test::vertical_disparity;

constexpr double kNearM = 1.5;

config::Scene scene_named(const std::string& name) {
  if (name == "indoor") return *config::default_scene();
  auto s =
      config::load_scene_file(std::string(OMNICAP_SOURCE_DIR) + "/config/scenes/" + name + ".yaml");
  EXPECT_TRUE(s) << name;
  return *s;
}

std::vector<cv::Mat> film(const config::Rig& rig, const drivers::sim::SceneSnapshot& scene) {
  drivers::sim::RenderOptions o;
  o.supersample = 2;
  std::vector<cv::Mat> frames;
  for (std::size_t i = 0; i < rig.cameras.size(); ++i) {
    frames.push_back(drivers::sim::to_bgr8(*drivers::sim::render_rig_camera(scene, rig, i, o)));
  }
  return frames;
}

// One filmed set and the truth of its two eyes.
struct Set {
  config::Rig rig;
  drivers::sim::SceneSnapshot scene;
  std::vector<cv::Mat> frames;
  double eye = 0;
  cv::Mat truth[2];  // left, right (8-bit BGR)
  cv::Mat seen[2];
  cv::Mat near[2];

  Set(config::Rig r, const std::string& scene_name)
      : rig(std::move(r)), scene(scene_named(scene_name), 0), frames(film(rig, scene)) {
    eye = *eye_angle(0.064, rig.radius_m);
    drivers::sim::RenderOptions o;
    o.supersample = 2;
    for (int e = 0; e < 2; ++e) {
      const double omega = e == 0 ? eye : -eye;
      truth[e] = drivers::sim::to_bgr8(*drivers::sim::render_truth_slice(scene, rig, omega, o));
      auto g = *drivers::sim::truth_slice_geometry(scene, rig, rig.ideal, omega);
      seen[e] = g.seen;
      near[e] = (g.distance_m < kNearM) & g.seen;
    }
  }
};

const Set& indoor() {
  static const Set set(test::small_rig(16, 192, 80, 0.2), "indoor");
  return set;
}

struct Score {
  double psnr = 0;
  double psnr_near = 0;
  double unsupported = 0;
};

Score score(const Set& set, const RenderResult& out) {
  Score s;
  for (int e = 0; e < 2; ++e) {
    s.psnr += 0.5 * *psnr(out.slices[e], set.truth[e], set.seen[e]);
    s.psnr_near += 0.5 * *psnr(out.slices[e], set.truth[e], set.near[e]);
    s.unsupported += 0.5 * out.coverage[e].unsupported_fraction;
  }
  return s;
}

RenderResult render(const config::Rig& rig, std::span<const cv::Mat> frames,
                    RenderSettings settings) {
  auto renderer = OmnistereoRenderer::create(rig, settings);
  EXPECT_TRUE(renderer) << renderer.error().message();
  RenderResult out;
  auto ok = (*renderer)->render(frames, out);
  EXPECT_TRUE(ok) << ok.error().message();
  return out;
}

Score render_and_score(const Set& set, RenderMethod method,
                       FlowPreset quality = FlowPreset::balanced) {
  RenderSettings s;
  s.method = method;
  s.quality = quality;
  const Score sc = score(set, render(set.rig, set.frames, s));
  std::printf("[ figures  ] %-15s %-8s PSNR %.2f dB, near objects %.2f dB, unsupported %.2f %%\n",
              std::string(to_string(method)).c_str(), std::string(to_string(quality)).c_str(),
              sc.psnr, sc.psnr_near, 100 * sc.unsupported);
  return sc;
}

TEST(OmnistereoRenderer,
     SliceMappingBeatsTheFlowFreeBaselinesAndBestTheDepthBaselineOnNearObjects) {
  const Set& set = indoor();
  const Score ours = render_and_score(set, RenderMethod::slice_mapping);
  const Score homography = render_and_score(set, RenderMethod::homography_only);
  const Score nearest = render_and_score(set, RenderMethod::nearest_camera);
  const Score depth = render_and_score(set, RenderMethod::depth_sgbm);
  EXPECT_GT(ours.psnr, 30.0);
  EXPECT_GT(ours.psnr_near, homography.psnr_near + 1.5);
  EXPECT_GT(ours.psnr_near, nearest.psnr_near + 1.5);
  // The depth-based variant is the strongest baseline here: the sim's calibration is perfect,
  // which is where stereo matching shines (Schroers Sec. 6 argues from real calibration
  // error). It must still work: clearly better than the flow-free baselines.
  EXPECT_GT(depth.psnr_near, homography.psnr_near + 1.0);
  // `best` starts from that depth, repairs its matches at depth edges (repair_flow_edges) and
  // refines them variationally: better than it on near objects (bench/README.md has how much
  // at each scale). Measured +0.60 dB here; the margin is under half of it, and a refinement
  // that did nothing would be at 0.
  constexpr double kBestOverDepthOnNearDb = 0.25;
  const Score best = render_and_score(set, RenderMethod::slice_mapping, FlowPreset::best);
  EXPECT_GT(best.psnr_near, depth.psnr_near + kBestOverDepthOnNearDb);
  // `balanced` (the default: `ours`) matches that stereo at half size and repairs it, without
  // the refinement: about the depth baseline's accuracy on near objects (measured: +0.08 dB;
  // DIS, which balanced was before, lost the near ball there: 24 dB on sim16), and below best.
  EXPECT_GT(ours.psnr_near, depth.psnr_near - 1.0);
  EXPECT_GT(best.psnr_near, ours.psnr_near);
  EXPECT_GT(ours.psnr, homography.psnr);
  EXPECT_GT(ours.psnr, nearest.psnr);
}

// The halo beside a near object: background that one camera sees and the other hides, where
// no correspondence passes the forward-backward check. Filled from the camera that sees the
// background beside it, it must be clearly nearer the truth than the blend at infinity (the
// homography-only value, which ghosts the near object into it). So must the near object's own
// edge, filled from the camera that still sees it there.
TEST(OmnistereoRenderer, FillsDisoccludedBackgroundAndNearEdgesFromTheCameraThatSeesThem) {
  const Set& set = indoor();
  RenderSettings s;
  s.quality = FlowPreset::best;
  const RenderResult ours = render(set.rig, set.frames, s);
  s.method = RenderMethod::homography_only;
  const RenderResult infinity = render(set.rig, set.frames, s);
  // How much nearer the truth than the blend at infinity the fill is on `pixels(e)` of both
  // eyes, those of them homography-only supports (where it holds that blend), and how many they
  // are. Both eyes pooled: a few hundred pixels, where one eye's handful of wrong picks would
  // swing its own figure by dBs.
  struct Gain {
    int count = 0;
    double db = 0;
  };
  auto gain = [&](auto pixels, const char* what) {
    double filled = 0, at_infinity = 0;  // sums of squared differences
    Gain g;
    for (int e = 0; e < 2; ++e) {
      const cv::Mat scored = pixels(e) & (infinity.support[e] == kSupported);
      filled += cv::norm(ours.slices[e], set.truth[e], cv::NORM_L2SQR, scored);
      at_infinity += cv::norm(infinity.slices[e], set.truth[e], cv::NORM_L2SQR, scored);
      g.count += cv::countNonZero(scored);
    }
    const double values = 3.0 * std::max(g.count, 1);
    const auto db = [&](double sse) {
      return 10 * std::log10(255.0 * 255.0 * values / std::max(sse, 1e-9));
    };
    g.db = db(filled) - db(at_infinity);
    std::printf("[ figures  ] %d unsupported %s: %.2f dB filled, %.2f dB at infinity\n", g.count,
                what, db(filled), db(at_infinity));
    return g;
  };
  const Gain background = gain(
      [&](int e) -> cv::Mat {
        return (ours.support[e] == kUnsupported) & set.seen[e] & ~set.near[e];
      },
      "background pixels");
  // Measured +4.8 dB; a fill that took the wrong camera's surface gains nothing or loses.
  constexpr double kMinBackgroundGainDb = 2.0;
  EXPECT_GT(background.count, 100);
  EXPECT_GT(background.db, kMinBackgroundGainDb);
  // The near objects' own unsupported pixels, at their edges: taken from the camera that still
  // sees the nearer surface there.
  const Gain edge =
      gain([&](int e) -> cv::Mat { return (ours.support[e] == kUnsupported) & set.near[e]; },
           "pixels on near objects");
  EXPECT_GT(edge.count, 100);
  // Measured +5.9 dB; +5.3 when only two cameras that agree may say the nearer surface goes on
  // there: the margin sits between the two, so it tells fill_unsupported's one-camera rule
  // from the older one.
  constexpr double kMinEdgeGainDb = 5.6;
  EXPECT_GT(edge.db, kMinEdgeGainDb);
}

// How much faster slice mapping is than the reference mode is the benchmark's to say
// (build/bench/bench_omnistereo prints the slice stage's speed-up per preset and scale), not a
// timed assertion here.
TEST(OmnistereoRenderer, SliceMappingAgreesWithTheReferenceMode) {
  const Set& set = indoor();
  RenderSettings s;
  s.method = RenderMethod::slice_mapping;
  const RenderResult fast = render(set.rig, set.frames, s);
  s.method = RenderMethod::reference;
  const RenderResult slow = render(set.rig, set.frames, s);
  const Score a = score(set, fast);
  const Score b = score(set, slow);
  std::printf("[ figures  ] slice mapping %.2f dB in %.1f ms, reference %.2f dB in %.1f ms\n",
              a.psnr, fast.timings.total_ms, b.psnr, slow.timings.total_ms);
  EXPECT_NEAR(a.psnr, b.psnr, 0.2);  // issue 6's target
  // Pixel for pixel, too, on what both saw: the two are one interpolation computed two ways,
  // apart only by rounding (measured 80 and 76 dB).
  constexpr double kMinAgreementDb = 50;
  for (int e = 0; e < 2; ++e) {
    const double agreement = *psnr(fast.slices[e], slow.slices[e], set.seen[e]);
    std::printf("[ figures  ] eye %d: slice mapping against the reference: %.2f dB\n", e,
                agreement);
    EXPECT_GT(agreement, kMinAgreementDb) << "eye " << e;
  }
}

// Each match's point moves along its true trajectory (Schroers Eq. 6 at its own depth:
// Trajectories::at_depth, ring_trajectory.h) rather than linearly in phi space as if it were at
// infinity (Eq. 8-9): near objects land where the truth has them, in both eyes, and the eyes'
// vertical disparity, which the approximation gives near content (Sec. 5.4), goes.
TEST(OmnistereoRenderer, InterpolatesAlongEachPointsTrueTrajectoryNotAsIfItWereAtInfinity) {
  const Set& set = indoor();
  std::array<Score, 2> sc;
  std::array<double, 2> vdisp{};
  for (const Trajectories t : {Trajectories::at_depth, Trajectories::at_infinity}) {
    RenderSettings s;
    s.method = RenderMethod::depth_sgbm;
    s.trajectories = t;
    const RenderResult out = render(set.rig, set.frames, s);
    const int k = t == Trajectories::at_depth ? 0 : 1;
    sc[k] = score(set, out);
    const auto v = vertical_disparity(out.slices[0], out.slices[1]);
    ASSERT_TRUE(v);
    vdisp[k] = v->p90_px;
    std::printf(
        "[ figures  ] depth-sgbm, trajectories %-11s PSNR %.2f dB, near objects %.2f dB, "
        "vertical disparity p90 %.3f px\n",
        std::string(to_string(t)).c_str(), sc[k].psnr, sc[k].psnr_near, vdisp[k]);
  }
  // Measured on this 192-pixel rig: near objects 35.70 -> 38.06 dB, overall 39.44 -> 40.21, p90
  // vertical disparity 0.145 -> 0.079 px.
  EXPECT_GT(sc[0].psnr_near, sc[1].psnr_near + 1.0);
  EXPECT_GT(sc[0].psnr, sc[1].psnr);
  EXPECT_LT(vdisp[0], 0.8 * vdisp[1]);
  // by_preset: preview keeps the approximation (its flow gains little from the exact one).
  EXPECT_EQ(resolve(Trajectories::by_preset, FlowPreset::preview), Trajectories::at_infinity);
  EXPECT_EQ(resolve(Trajectories::by_preset, FlowPreset::balanced), Trajectories::at_depth);
  EXPECT_EQ(resolve(Trajectories::by_preset, FlowPreset::best), Trajectories::at_depth);
  EXPECT_EQ(resolve(Trajectories::at_depth, FlowPreset::preview), Trajectories::at_depth);
}

TEST(OmnistereoRenderer, PointsAtInfinityKeepTheirAzimuthAndTheEyesHaveNoVerticalDisparity) {
  // The distant scene: almost everything is far, so both eyes show it at its azimuth, and the
  // symmetric pair has its epipolar lines on rows (Huang Cor. 2.3).
  const Set set(test::small_rig(16, 192, 80, 0.2), "distant");
  RenderSettings s;
  const RenderResult out = render(set.rig, set.frames, s);
  const Score sc = score(set, out);
  const auto v = vertical_disparity(out.slices[0], out.slices[1]);
  const auto v_truth = vertical_disparity(set.truth[0], set.truth[1]);
  ASSERT_TRUE(v && v_truth);
  std::printf(
      "[ figures  ] distant: PSNR %.2f dB; vertical disparity median %.3f px (truth "
      "%.3f), p90 %.3f px; flow skipped on %.1f %% of the strips\n",
      sc.psnr, v->median_px, v_truth->median_px, v->p90_px, 100 * out.flow_usage.skipped_fraction);
  EXPECT_GT(sc.psnr, 30.0);
  EXPECT_LT(v->median_px, 0.1);
  EXPECT_LT(v->p90_px, 0.5);
}

TEST(OmnistereoRenderer, HasNoSeamAtZeroAndThreeHundredSixtyDegrees) {
  // The columns either side of azimuth 0 come from the last and the first pair, or (rig turned
  // by 5 degrees) from one pair that spans the seam: their error must be like that of any
  // other columns. The distant scene, so that the seam holds nothing harder than the rest.
  for (const double offset_deg : {0.0, 5.0}) {
    config::Rig rig = test::small_rig(16, 192, 80, 0.2);
    for (auto& c : rig.cameras) c.alpha_deg += offset_deg;
    const Set set(rig, "distant");
    const RenderResult out = render(set.rig, set.frames, {});
    for (int e = 0; e < 2; ++e) {
      const cv::Mat& img = out.slices[e];
      const int n = img.cols;
      const int band = 12;
      auto across_seam = [&](const cv::Mat& m) {
        cv::Mat joined;
        cv::hconcat(m.colRange(n - band, n), m.colRange(0, band), joined);
        return joined;
      };
      const double at_seam =
          *psnr(across_seam(img), across_seam(set.truth[e]), across_seam(set.seen[e]));
      const double overall = *psnr(img, set.truth[e], set.seen[e]);
      std::printf(
          "[ figures  ] rig at +%.0f deg, eye %d: PSNR %.2f dB across the seam, %.2f dB "
          "overall\n",
          offset_deg, e, at_seam, overall);
      EXPECT_GT(at_seam, overall - 2.0) << "offset " << offset_deg << ", eye " << e;
      // And the panorama closes: the last column continues into the first as any two
      // neighbouring columns do.
      auto step = [&](int a, int b) {
        cv::Mat x;
        cv::Mat y;
        img.col(a).convertTo(x, CV_32F);
        img.col(b).convertTo(y, CV_32F);
        return cv::norm(x, y, cv::NORM_L1);
      };
      double typical = 0;
      for (int c = 0; c + 1 < n; c += n / 16) typical += step(c, c + 1) / 16;
      EXPECT_LT(step(n - 1, 0), 3 * typical + 1) << "offset " << offset_deg << ", eye " << e;
    }
  }
}

TEST(OmnistereoRenderer, UsesTheRigsRealPosesACameraTurnedByTwoDegreesIsCorrected) {
  // Camera 5 is turned 2 degrees about the vertical and 1 about its optical axis. Filmed so and
  // rendered with the rig that knows it, the columns that camera supplies are clearly better
  // than rendered with a rig that does not (the flow absorbs some of the error, not all).
  config::Rig real = test::small_rig(16, 192, 80, 0.2);
  CamFromWorld pose = real.cam_from_world(5);
  const Eigen::Matrix3d turn = (Eigen::AngleAxisd(deg_to_rad(2), Eigen::Vector3d::UnitY()) *
                                Eigen::AngleAxisd(deg_to_rad(1), Eigen::Vector3d::UnitZ()))
                                   .toRotationMatrix();
  pose.rotation = turn * pose.rotation;
  pose.translation = turn * pose.translation;  // the same centre, turned about it
  real.cameras[5].pose = pose;
  const Set set(real, "indoor");
  config::Rig unaware = real;
  unaware.cameras[5].pose.reset();
  const RenderResult right = render(real, set.frames, {});
  const RenderResult wrong = render(unaware, set.frames, {});
  const RenderResult ideal = render(indoor().rig, indoor().frames, {});
  // The columns whose ring angle lies between cameras 4 and 6.
  const int n = right.slices[0].cols;
  const double per = n / 16.0;
  for (int e = 0; e < 2; ++e) {
    const double omega = e == 0 ? set.eye : -set.eye;
    const double first = (4 * kTwoPi / 16 + omega) / kTwoPi * n;
    const cv::Range cols(static_cast<int>(std::ceil(first)),
                         static_cast<int>(std::floor(first + 2 * per)));
    const double good = *psnr(right.slices[e].colRange(cols), set.truth[e].colRange(cols),
                              set.seen[e].colRange(cols));
    const double bad = *psnr(wrong.slices[e].colRange(cols), set.truth[e].colRange(cols),
                             set.seen[e].colRange(cols));
    const double unturned = *psnr(ideal.slices[e].colRange(cols), set.truth[e].colRange(cols),
                                  set.seen[e].colRange(cols));
    std::printf(
        "[ figures  ] eye %d, cameras 4-6: %.2f dB with the real pose, %.2f dB with the "
        "ideal one; %.2f dB from a rig with camera 5 not turned\n",
        e, good, bad, unturned);
    EXPECT_GT(good, bad + 2.0) << "eye " << e;
    // Not quite the unturned rig's: turned 2 degrees, camera 5 no longer sees the last 2
    // degrees on one side, which the strips reach into (measured: 36.1 and 33.1 dB against 36.6
    // and 30.4 from the unturned rig, 29.1 and 26.8 with the ideal pose).
    EXPECT_GT(good, unturned - 6.0) << "eye " << e;
  }
}

TEST(OmnistereoRenderer, UsesTheRigsRealPosesCamerasMovedOffTheRingAreCrossedFromWhereTheyAre) {
  // Every camera moved by up to 8 mm, not turned. The rectification cannot undo a move (it
  // turns images, the plane at infinity's homography); the trajectories at depth cross each
  // match's rays from where the cameras are, which near objects need.
  const config::Rig moved =
      drivers::sim::perturbed_rig(test::small_rig(16, 192, 80, 0.2), 0, 0.008, 7);
  const Set set(moved, "indoor");
  config::Rig unaware = moved;
  for (auto& c : unaware.cameras) c.pose.reset();
  RenderSettings s;
  s.quality = FlowPreset::best;  // at depth, and right on near objects (balanced is not)
  const Score right = score(set, render(moved, set.frames, s));
  const Score wrong = score(set, render(unaware, set.frames, s));
  std::printf(
      "[ figures  ] cameras moved by up to 8 mm: near objects %.2f dB from where they are, %.2f "
      "dB as if on the ring (overall %.2f and %.2f)\n",
      right.psnr_near, wrong.psnr_near, right.psnr, wrong.psnr);
  // Measured: 32.55 against 29.69 dB on near objects, 39.12 against 37.58 overall (a renderer
  // that ignores where the cameras are gives the second pair for both).
  EXPECT_GT(right.psnr_near, wrong.psnr_near + 1.5);
  EXPECT_GT(right.psnr, wrong.psnr + 0.5);
}

// Where a pixel's direction at infinity is out of view of both cameras of its pair, near the top
// and bottom of the slices (more so where pose errors turn a camera away), a near surface there is
// often seen by a camera all the same: the pixel is taken from it at its neighbours' parallax,
// not left black, and still reported out of view (issue 31, point 5). Every camera turned by up
// to 1 degree and moved by up to 3 mm, its pose known; the scored pixels are those both cameras
// see at the truth's depth.
TEST(OmnistereoRenderer, NoPixelTheCamerasSeeIsLeftBlackWherePoseErrorsTurnThemAway) {
  const config::Rig off =
      drivers::sim::perturbed_rig(test::small_rig(16, 192, 80, 0.2), deg_to_rad(1.0), 0.003, 11);
  const Set set(off, "indoor");
  RenderSettings s;
  const RenderResult out = render(off, set.frames, s);
  std::size_t black = 0;
  std::size_t seen = 0;
  for (int e = 0; e < 2; ++e) {
    cv::Mat grey;
    cv::cvtColor(out.slices[static_cast<std::size_t>(e)], grey, cv::COLOR_BGR2GRAY);
    black += static_cast<std::size_t>(cv::countNonZero((grey == 0) & set.seen[e]));
    seen += static_cast<std::size_t>(cv::countNonZero(set.seen[e]));
    // The truth is nowhere black there (the scene's darkest texture is above it).
    cv::Mat truth_grey;
    cv::cvtColor(set.truth[e], truth_grey, cv::COLOR_BGR2GRAY);
    ASSERT_EQ(cv::countNonZero((truth_grey == 0) & set.seen[e]), 0);
  }
  const Score sc = score(set, out);
  std::printf(
      "[ figures  ] poses off by up to 1 degree and 3 mm: %zu of the %zu pixels both cameras see "
      "are black; PSNR %.2f dB, near objects %.2f dB\n",
      black, seen, sc.psnr, sc.psnr_near);
  EXPECT_EQ(black, 0u);
}

TEST(OmnistereoRenderer, ReportsAnObjectInsideTheMinimumVisibleDepthAsUnsupported) {
  // too_close: a ball 0.28 .. 0.38 m from the centre at azimuth 11.25 degrees, inside the
  // ring's minimum visible depth (0.43 m): the coverage must report a region there.
  const Set set(test::small_rig(16, 192, 80, 0.2), "too_close");
  const RenderResult out = render(set.rig, set.frames, {});
  for (int e = 0; e < 2; ++e) {
    const int n = out.slices[e].cols;
    bool found = false;
    for (const cv::Rect& r : out.coverage[e].unsupported_regions) {
      const double from = 360.0 * r.x / n;
      const double to = 360.0 * (r.x + r.width) / n;
      if (from <= 16 && to >= 6) found = true;
    }
    std::printf("[ figures  ] too_close eye %d: %.2f %% unsupported, %zu regions\n", e,
                100 * out.coverage[e].unsupported_fraction,
                out.coverage[e].unsupported_regions.size());
    EXPECT_TRUE(found) << "eye " << e << ": no unsupported region near azimuth 11.25 degrees";
  }
}

TEST(OmnistereoRenderer, SkipsTheFlowWhereTheNeighboursAlreadyAgree) {
  // In the distant scene the sky and the far horizon agree after the homography: the flow is
  // skipped there, at little cost in accuracy.
  const Set set(test::small_rig(16, 192, 80, 0.2), "distant");
  RenderSettings s;
  s.skip_agreeing_flow = true;
  const RenderResult skipping = render(set.rig, set.frames, s);
  s.skip_agreeing_flow = false;
  const RenderResult full = render(set.rig, set.frames, s);
  const Score a = score(set, skipping);
  const Score b = score(set, full);
  std::printf(
      "[ figures  ] distant: skipping %.1f %% of the strips: %.2f dB in %.1f ms of flow; "
      "all flowed: %.2f dB in %.1f ms\n",
      100 * skipping.flow_usage.skipped_fraction, a.psnr, skipping.timings.flow_ms, b.psnr,
      full.timings.flow_ms);
  EXPECT_GT(skipping.flow_usage.skipped_fraction, 0.1);
  EXPECT_LT(skipping.flow_usage.flowed_fraction, full.flow_usage.flowed_fraction);
  EXPECT_EQ(full.flow_usage.skipped_fraction, 0);
  EXPECT_GT(a.psnr, b.psnr - 0.5);
}

TEST(OmnistereoRenderer, RendersTexturelessSurfacesWithoutInventingStructure) {
  // A room of untextured walls (only their smooth shading) around one textured ball: the flow
  // finds nothing to hold on to on the walls, which must still come out right (any match of a
  // flat surface has its colour) and must not get structure the scene does not have.
  const std::string yaml = R"(
scene:
  name: textureless
  background: [0.1, 0.1, 0.1]
  light: { ambient: 0.5, diffuse: 0.5, direction: [0.3, -1.0, 0.2] }
objects:
  - name: walls
    type: cylinder
    radius_m: 3.0
    height_m: 3.0
    caps: true
  - name: ball
    type: sphere
    position: [1.2, 0.2, -0.6]
    radius_m: 0.3
    texture: { type: checker, colors: [[0.9, 0.2, 0.1], [0.95, 0.9, 0.8]], cell_m: 0.08 }
)";
  auto scene_file = config::parse_scene(yaml, "textureless.yaml");
  ASSERT_TRUE(scene_file) << scene_file.error().message();
  const config::Rig rig = test::small_rig(16, 192, 80, 0.2);
  const drivers::sim::SceneSnapshot scene(*scene_file, 0);
  const std::vector<cv::Mat> frames = film(rig, scene);
  const RenderResult out = render(rig, frames, {});
  const double eye = *eye_angle(0.064, rig.radius_m);
  // Measured 41.2 and 41.0 dB on the walls: the margin is for a change of flow preset, not for
  // invented structure (which the excess gradient below catches).
  constexpr double kMinWallPsnrDb = 38;
  for (int e = 0; e < 2; ++e) {
    const double omega = e == 0 ? eye : -eye;
    drivers::sim::RenderOptions o;
    o.supersample = 2;
    const cv::Mat truth =
        drivers::sim::to_bgr8(*drivers::sim::render_truth_slice(scene, rig, omega, o));
    const auto g = *drivers::sim::truth_slice_geometry(scene, rig, rig.ideal, omega);
    // The walls: every seen pixel farther than 2 m.
    const cv::Mat walls = (g.distance_m > 2.0) & g.seen;
    const double p = *psnr(out.slices[e], truth, walls);
    // Structure the walls do not have: the rendered gradient where the truth is smooth.
    cv::Mat gray;
    cv::cvtColor(out.slices[e], gray, cv::COLOR_BGR2GRAY);
    cv::Mat truth_gray;
    cv::cvtColor(truth, truth_gray, cv::COLOR_BGR2GRAY);
    cv::Mat gx;
    cv::Mat tx;
    cv::Sobel(gray, gx, CV_32F, 1, 0);
    cv::Sobel(truth_gray, tx, CV_32F, 1, 0);
    const cv::Mat excess = cv::abs(gx) - cv::abs(tx);
    const double extra = cv::mean(excess, walls)[0];
    std::printf(
        "[ figures  ] textureless walls, eye %d: PSNR %.2f dB, mean excess gradient %.3f "
        "grey levels per pixel, unsupported %.2f %%\n",
        e, p, extra, 100 * out.coverage[e].unsupported_fraction);
    EXPECT_GT(p, kMinWallPsnrDb) << "eye " << e;
    EXPECT_LT(extra, 1.0) << "eye " << e;
  }
}

TEST(OmnistereoRenderer, RendersGreyAndSixteenBitFramesInTheirOwnType) {
  const Set& set = indoor();
  std::vector<cv::Mat> grey8, grey16;
  for (const cv::Mat& f : set.frames) {
    cv::cvtColor(f, grey8.emplace_back(), cv::COLOR_BGR2GRAY);
    grey8.back().convertTo(grey16.emplace_back(), CV_16U, 257);
  }
  RenderSettings s;
  s.quality = FlowPreset::best;  // the fill of disoccluded pixels matters most here
  const RenderResult out = render(set.rig, grey16, s);
  ASSERT_EQ(out.slices.size(), 2U);
  EXPECT_EQ(out.slices[0].type(), CV_16UC1);
  cv::Mat truth;
  cv::cvtColor(set.truth[0], truth, cv::COLOR_BGR2GRAY);
  truth.convertTo(truth, CV_16U, 257);
  EXPECT_GT(*psnr(out.slices[0], truth, set.seen[0]), 30.0);
  // The same frames in 8 bits give the same picture: every threshold counts in levels of the
  // frames' own depth (the flow sees 8-bit grey either way).
  const RenderResult out8 = render(set.rig, grey8, s);
  cv::Mat as8;
  out.slices[0].convertTo(as8, CV_8U, 1.0 / 257);
  const double same = *psnr(as8, out8.slices[0], set.seen[0]);
  std::printf("[ figures  ] 16-bit against 8-bit frames: %.2f dB\n", same);
  // Measured 72.0 dB; 44.9 when the thresholds counted 8-bit levels on 16-bit frames, the bug
  // this guards against.
  constexpr double kMinSameDb = 60;
  EXPECT_GT(same, kMinSameDb);
}

TEST(OmnistereoRenderer, IsDeterministicForAnyNumberOfThreads) {
  const Set& set = indoor();
  RenderSettings s;
  s.threads = 1;
  const RenderResult one = render(set.rig, set.frames, s);
  s.threads = 3;
  auto renderer = *OmnistereoRenderer::create(set.rig, s);
  RenderResult three;
  ASSERT_TRUE(renderer->render(set.frames, three));
  ASSERT_TRUE(renderer->render(set.frames, three));  // a second set on the same buffers
  for (int e = 0; e < 2; ++e) {
    EXPECT_EQ(cv::norm(one.slices[e], three.slices[e], cv::NORM_INF), 0) << "eye " << e;
    EXPECT_EQ(cv::norm(one.support[e], three.support[e], cv::NORM_INF), 0) << "eye " << e;
  }
}

TEST(OmnistereoRenderer, HeadMotionSlicesAreEvenlySpacedAndNamed) {
  RenderSettings s;
  s.head_motion_slices = 3;
  s.max_omega_rad = deg_to_rad(20);
  auto r = OmnistereoRenderer::create(test::small_rig(16, 192, 80, 0.2), s);
  ASSERT_TRUE(r) << r.error().message();
  const auto& slices = (*r)->slices();
  ASSERT_EQ(slices.size(), 5U);
  EXPECT_EQ(slices[0].name, "left");
  EXPECT_EQ(slices[1].name, "right");
  EXPECT_NEAR(slices[0].omega_rad, -slices[1].omega_rad, 1e-12);
  EXPECT_EQ(slices[2].name, "slice_00");
  EXPECT_NEAR(slices[2].omega_rad, deg_to_rad(-20), 1e-12);
  EXPECT_NEAR(slices[3].omega_rad, 0, 1e-12);
  EXPECT_NEAR(slices[4].omega_rad, deg_to_rad(20), 1e-12);
  for (const SliceInfo& info : slices) {
    EXPECT_NEAR(column_angle((*r)->ideal(), info.column_u), info.omega_rad, 1e-12);
  }
  // 2 r sin(w) = ipd (geometry.md "Eyes").
  EXPECT_NEAR(2 * 0.2 * std::sin((*r)->eye_angle_rad()), 0.064, 1e-12);
}

TEST(OmnistereoRenderer, RefusesBadSettingsAndFramesNamingTheReason) {
  const config::Rig rig = test::small_rig(8, 64, 90, 0.2);
  auto refused = [&](RenderSettings s, const std::string& where) {
    auto r = OmnistereoRenderer::create(rig, s);
    ASSERT_FALSE(r) << where;
    EXPECT_EQ(r.error().where, where) << r.error().message();
  };
  RenderSettings s;
  s.scale = 0;
  refused(s, "scale");
  s = {};
  s.ipd_m = 0.5;  // wider than the ring
  refused(s, "ipd_mm");
  s = {};
  s.head_motion_slices = 1;
  refused(s, "slices");
  s = {};
  s.head_motion_slices = 3;
  s.max_omega_rad = deg_to_rad(50);  // beyond the 45-degree half field of view
  refused(s, "max_omega_deg");

  auto renderer = *OmnistereoRenderer::create(rig, {});
  RenderResult out;
  std::vector<cv::Mat> frames(8, cv::Mat(64, 64, CV_8UC3, cv::Scalar(90, 90, 90)));
  auto bad = renderer->render(std::span(frames).first(7), out);
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message().find("7 frames"), std::string::npos) << bad.error().message();
  frames[3] = cv::Mat(64, 60, CV_8UC3);
  bad = renderer->render(frames, out);
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().where, "cam03");
  frames[3] = cv::Mat(64, 64, CV_8UC1);
  bad = renderer->render(frames, out);
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().where, "cam03");
  std::vector<cv::Mat> floats(8, cv::Mat(64, 64, CV_32FC3));
  bad = renderer->render(floats, out);
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message().find("not supported"), std::string::npos);
  // A good set after the bad ones still renders.
  frames[3] = frames[0];
  EXPECT_TRUE(renderer->render(frames, out));
}

}  // namespace
}  // namespace omnicap::pipeline
