// Temporal reuse in the omnistereo renderer (RenderSettings::reuse, issue 31) against the sim's
// ground truth: a 16-camera ring of 192 px, like sim16, films config/scenes/moving.yaml (a
// walker crossing near the rig, a ball rolling far away, the rest still) through the sim's
// sensor noise. Still content is kept from set to set and noise is no change; what moves is
// computed afresh and leaves nothing stale behind it; a cut, an exposure change and a moved
// camera start afresh; forget_history() is a set from scratch, bit for bit.

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "omnicap/config/scene.h"
#include "omnicap/config/sim_setup.h"
#include "omnicap/core/ring_camera.h"
#include "omnicap/drivers/camera.h"
#include "omnicap/drivers/sim/raycast.h"
#include "omnicap/drivers/sim/render.h"
#include "omnicap/drivers/sim/sim_driver.h"
#include "omnicap/pipeline/omnistereo_renderer.h"
#include "support/image_quality.h"
#include "support/small_rig.h"

namespace omnicap::pipeline {
namespace {

constexpr double kSetPeriodS = 1.0 / 30;
// Most of the moving scene is still: the share of the strips a set of it keeps at least, when
// only noise differs (measured: see the figures each test prints).
constexpr double kMostlyKept = 0.8;

config::Scene moving_scene() {
  auto s = config::load_scene_file(std::string(OMNICAP_SOURCE_DIR) + "/config/scenes/moving.yaml");
  EXPECT_TRUE(s) << (s ? "" : s.error().message());
  return s ? *s : config::Scene{};
}

config::Scene scene_file(const std::string& name) {
  auto s =
      config::load_scene_file(std::string(OMNICAP_SOURCE_DIR) + "/config/scenes/" + name + ".yaml");
  EXPECT_TRUE(s) << name;
  return s ? *s : config::Scene{};
}

// What each camera of `rig` sees of the scene at time t (CV_32FC3 radiance).
std::vector<cv::Mat> radiance(const config::Rig& rig, const config::Scene& scene, double t) {
  const drivers::sim::SceneSnapshot snapshot(scene, t);
  drivers::sim::RenderOptions o;
  o.supersample = 2;
  std::vector<cv::Mat> out;
  for (std::size_t i = 0; i < rig.cameras.size(); ++i) {
    out.push_back(*drivers::sim::render_rig_camera(snapshot, rig, i, o));
  }
  return out;
}

// The cameras' frames of that radiance as the sim driver makes them (8-bit, BGR), with the
// sensor noise of the sim's defaults (10000 e- wells, 5 e- read noise) drawn from `seed`, at
// `exposure` times the exposure at which radiance 1 fills the well (1: the truth's levels).
std::vector<cv::Mat> frames(const std::vector<cv::Mat>& light, std::uint64_t seed,
                            double exposure = 1) {
  drivers::CameraConfig c;
  c.width = light[0].cols;
  c.height = light[0].rows;
  c.pixel_format = drivers::PixelFormat::rgb8;
  c.exposure_us = drivers::sim::kSimReferenceExposureUs * exposure;
  config::SimNoise noise;
  noise.enabled = true;
  std::vector<cv::Mat> out;
  for (std::size_t i = 0; i < light.size(); ++i) {
    std::vector<std::byte> bytes = drivers::sim::make_sim_frame(light[i], c, noise, seed * 100 + i);
    const cv::Mat rgb(c.height, c.width, CV_8UC3, bytes.data());
    cv::Mat bgr;
    cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
    out.push_back(bgr);
  }
  return out;
}

// The truth of both eyes at time t: the slices, where both interpolating cameras see, and
// where a moving object is.
struct Truth {
  std::array<cv::Mat, 2> image;
  std::array<cv::Mat, 2> seen;
  std::array<cv::Mat, 2> moving;
};

Truth truth_at(const config::Rig& rig, const config::Scene& scene, double t) {
  const drivers::sim::SceneSnapshot snapshot(scene, t);
  const double eye = *eye_angle(0.064, rig.radius_m);
  drivers::sim::RenderOptions o;
  o.supersample = 2;
  Truth truth;
  for (int e = 0; e < 2; ++e) {
    const double omega = e == 0 ? eye : -eye;
    truth.image[e] =
        drivers::sim::to_bgr8(*drivers::sim::render_truth_slice(snapshot, rig, omega, o));
    truth.seen[e] = drivers::sim::truth_slice_geometry(snapshot, rig, rig.ideal, omega)->seen;
    cv::Mat& moving = truth.moving[e];
    moving = cv::Mat::zeros(truth.image[e].size(), CV_8U);
    for (int y = 0; y < moving.rows; ++y) {
      for (int x = 0; x < moving.cols; ++x) {
        const auto hit = snapshot.intersect(
            drivers::sim::truth_slice_ray(rig.ideal, rig.radius_m, omega, x + 0.5, y + 0.5));
        if (hit && !scene.objects[static_cast<std::size_t>(hit->object)].motion.is_static()) {
          moving.at<std::uint8_t>(y, x) = 255;
        }
      }
    }
  }
  return truth;
}

// Both eyes' mean PSNR against the truth over mask(eye) & seen.
template <typename Mask>
double eyes_psnr(const RenderResult& r, const Truth& t, Mask mask) {
  double sum = 0;
  for (int e = 0; e < 2; ++e) {
    const cv::Mat m = mask(e) & t.seen[e];
    sum += test::psnr(r.slices[static_cast<std::size_t>(e)], t.image[e], m).value_or(NAN);
  }
  return sum / 2;
}

// The mean absolute difference of a[i] and b[i] over all their pixels, the mean over the first
// `count` (grey levels).
double mean_abs_difference(const std::vector<cv::Mat>& a, const std::vector<cv::Mat>& b,
                           std::size_t count) {
  double sum = 0;
  for (std::size_t i = 0; i < count; ++i) sum += *test::mean_abs_difference(a[i], b[i]);
  return sum / static_cast<double>(count);
}

std::unique_ptr<OmnistereoRenderer> renderer(const config::Rig& rig, FlowPreset quality, bool reuse,
                                             bool pixels = false) {
  RenderSettings s;
  s.quality = quality;
  s.reuse = reuse;
  s.reuse_pixels = pixels;
  s.threads = 2;
  auto r = OmnistereoRenderer::create(rig, s);
  EXPECT_TRUE(r) << (r ? "" : r.error().message());
  return r ? std::move(*r) : nullptr;
}

RenderResult render(OmnistereoRenderer& r, const std::vector<cv::Mat>& frames) {
  RenderResult out;
  auto ok = r.render(frames, out);
  EXPECT_TRUE(ok) << (ok ? "" : ok.error().message());
  return out;
}

bool same_slices(const RenderResult& a, const RenderResult& b) {
  for (std::size_t s = 0; s < a.slices.size(); ++s) {
    cv::Mat diff;
    cv::absdiff(a.slices[s], b.slices[s], diff);
    if (cv::countNonZero(diff.reshape(1)) != 0) return false;
  }
  return true;
}

struct ReuseCase {
  FlowPreset quality;
  bool pixels;  // RenderSettings::reuse_pixels too, as the live preview renders
};

std::string case_name(const ReuseCase& c) {
  return std::string(to_string(c.quality)) + (c.pixels ? "_and_its_pixels" : "");
}

class TemporalReuse : public ::testing::TestWithParam<ReuseCase> {};

// Three sets of one still instant, each through its own noise: the first is the set from
// scratch, bit for bit; the others keep most of the strips (noise is not a change), render as
// well as from scratch, and flicker less than from scratch and than their inputs do; with the
// pixels reused, most of the slices' columns are kept too.
TEST_P(TemporalReuse, StillContentUnderNoiseIsKeptAndRendersAsFromScratch) {
  const config::Rig rig = test::small_rig(16, 192, 80, 0.2);
  const config::Scene scene = moving_scene();
  const auto light = radiance(rig, scene, 0);
  const Truth truth = truth_at(rig, scene, 0);
  const ReuseCase c = GetParam();
  auto reusing = renderer(rig, c.quality, true, c.pixels);
  auto scratch = renderer(rig, c.quality, false);
  ASSERT_TRUE(reusing && scratch);
  std::vector<std::vector<cv::Mat>> sets;
  std::vector<RenderResult> kept, fresh;
  for (std::uint64_t k = 0; k < 3; ++k) {
    sets.push_back(frames(light, k + 1));
    kept.push_back(render(*reusing, sets.back()));
    fresh.push_back(render(*scratch, sets.back()));
  }
  EXPECT_EQ(kept[0].flow_usage.reused_fraction, 0);
  EXPECT_TRUE(same_slices(kept[0], fresh[0])) << "the first set is a set from scratch";
  const auto everywhere = [&](int e) { return truth.seen[e]; };
  for (std::size_t k = 1; k < 3; ++k) {
    EXPECT_GT(kept[k].flow_usage.reused_fraction, kMostlyKept) << "set " << k;
    EXPECT_TRUE(kept[k].flow_usage.changed_cameras.empty()) << "set " << k;
    if (c.pixels) {
      EXPECT_GT(kept[k].kept_columns_fraction, 0.5) << "set " << k;
    } else {
      EXPECT_EQ(kept[k].kept_columns_fraction, 0) << "set " << k;
    }
  }
  const double kept_db = eyes_psnr(kept[2], truth, everywhere);
  const double fresh_db = eyes_psnr(fresh[2], truth, everywhere);
  // Flicker: how much the output of two sets of still content differs, against how much
  // their inputs do (the sensor noise's own frame-to-frame difference).
  const double input_flicker = mean_abs_difference(sets[1], sets[2], sets[1].size());
  const double kept_flicker = mean_abs_difference(kept[1].slices, kept[2].slices, 2);
  const double fresh_flicker = mean_abs_difference(fresh[1].slices, fresh[2].slices, 2);
  std::printf(
      "[ figures  ] %s, still content under noise: kept %.1f %% and %.1f %% of the strips, "
      "%.1f %% and %.1f %% of the columns; %.2f dB kept, %.2f dB from scratch; flicker %.2f grey "
      "levels kept, %.2f from scratch, inputs %.2f\n",
      case_name(c).c_str(), 100 * kept[1].flow_usage.reused_fraction,
      100 * kept[2].flow_usage.reused_fraction, 100 * kept[1].kept_columns_fraction,
      100 * kept[2].kept_columns_fraction, kept_db, fresh_db, kept_flicker, fresh_flicker,
      input_flicker);
  EXPECT_GT(kept_db, fresh_db - 0.3);
  EXPECT_LE(kept_flicker, input_flicker);
  EXPECT_LE(kept_flicker, fresh_flicker);
}

// The walker near its nearest (1 m) and the far ball, three sets a 30th of a second apart, then
// half a second on: the sets keep what stood still, compute what moved, and score as sets from
// scratch do overall, on the moving objects and where they were a set before (what a kept
// correspondence would leave stale).
TEST_P(TemporalReuse, WhatMovesIsComputedAfreshAndLeavesNothingStale) {
  const config::Rig rig = test::small_rig(16, 192, 80, 0.2);
  const config::Scene scene = moving_scene();
  const ReuseCase c = GetParam();
  auto reusing = renderer(rig, c.quality, true, c.pixels);
  auto scratch = renderer(rig, c.quality, false);
  ASSERT_TRUE(reusing && scratch);
  const std::vector<double> times = {0.9, 0.9 + kSetPeriodS, 0.9 + 2 * kSetPeriodS, 1.4};
  Truth before;
  for (std::size_t k = 0; k < times.size(); ++k) {
    const auto set = frames(radiance(rig, scene, times[k]), k + 1);
    const Truth now = truth_at(rig, scene, times[k]);
    const RenderResult kept = render(*reusing, set);
    if (k == 0) {
      before = now;
      continue;
    }
    const RenderResult fresh = render(*scratch, set);
    const auto everywhere = [&](int e) { return now.seen[e]; };
    const auto moving = [&](int e) { return now.moving[e]; };
    const auto vacated = [&](int e) { return before.moving[e] & ~now.moving[e]; };
    const double reused = kept.flow_usage.reused_fraction;
    std::printf(
        "[ figures  ] %s, t = %.3f s: kept %.1f %% of the strips, %.1f %% of the columns; kept "
        "against from scratch: %.2f / %.2f dB overall, %.2f / %.2f on the moving objects, "
        "%.2f / %.2f where they were a set before\n",
        case_name(c).c_str(), times[k], 100 * reused, 100 * kept.kept_columns_fraction,
        eyes_psnr(kept, now, everywhere), eyes_psnr(fresh, now, everywhere),
        eyes_psnr(kept, now, moving), eyes_psnr(fresh, now, moving), eyes_psnr(kept, now, vacated),
        eyes_psnr(fresh, now, vacated));
    EXPECT_GT(reused, 0.2) << "t = " << times[k] << ": the still room is kept";
    EXPECT_LT(reused, 0.98) << "t = " << times[k] << ": what moved is computed";
    EXPECT_GT(eyes_psnr(kept, now, everywhere), eyes_psnr(fresh, now, everywhere) - 0.3);
    EXPECT_GT(eyes_psnr(kept, now, moving), eyes_psnr(fresh, now, moving) - 0.3);
    EXPECT_GT(eyes_psnr(kept, now, vacated), eyes_psnr(fresh, now, vacated) - 0.3);
    before = now;
  }
}

// The take render's two presets, and the live preview's balanced with its pixels reused.
INSTANTIATE_TEST_SUITE_P(Presets, TemporalReuse,
                         ::testing::Values(ReuseCase{FlowPreset::preview, false},
                                           ReuseCase{FlowPreset::balanced, false},
                                           ReuseCase{FlowPreset::balanced, true}),
                         [](const ::testing::TestParamInfo<ReuseCase>& param) {
                           return case_name(param.param);
                         });

// A set whose cameras all changed (an exposure raised by half, a cut to another scene) keeps
// nothing and names every camera; a camera moved on the ring is named alone, and its pairs are
// computed afresh; the sets after each keep again.
TEST(TemporalReuseResets, ACutAnExposureChangeOrAMovedCameraStartsAfresh) {
  const config::Rig rig = test::small_rig(16, 192, 80, 0.2);
  const config::Scene scene = moving_scene();
  const auto light = radiance(rig, scene, 0);
  auto reusing = renderer(rig, FlowPreset::preview, true);
  ASSERT_TRUE(reusing);
  std::vector<int> every_camera(16);
  for (int i = 0; i < 16; ++i) every_camera[static_cast<std::size_t>(i)] = i;
  (void)render(*reusing, frames(light, 1));
  EXPECT_GT(render(*reusing, frames(light, 2)).flow_usage.reused_fraction, kMostlyKept);

  const RenderResult brighter = render(*reusing, frames(light, 3, 1.5));
  EXPECT_EQ(brighter.flow_usage.changed_cameras, every_camera) << "exposure 1 -> 1.5";
  EXPECT_EQ(brighter.flow_usage.reused_fraction, 0);
  EXPECT_GT(render(*reusing, frames(light, 4, 1.5)).flow_usage.reused_fraction, kMostlyKept);

  config::Rig knocked = rig;
  knocked.cameras[5].alpha_deg += 2;
  const RenderResult moved = render(*reusing, frames(radiance(knocked, scene, 0), 5, 1.5));
  EXPECT_EQ(moved.flow_usage.changed_cameras, std::vector<int>{5});
  // Two of the 16 pairs computed afresh, the others kept.
  EXPECT_GT(moved.flow_usage.reused_fraction, 0.5);
  EXPECT_LT(moved.flow_usage.reused_fraction, 0.95);

  const RenderResult cut =
      render(*reusing, frames(radiance(knocked, scene_file("distant"), 0), 6, 1.5));
  EXPECT_EQ(cut.flow_usage.changed_cameras, every_camera) << "a cut to another scene";
  EXPECT_EQ(cut.flow_usage.reused_fraction, 0);
}

// forget_history() (a seek in a take): the next set keeps nothing and is the set from scratch,
// bit for bit, as the first set of a renderer is.
TEST(TemporalReuseResets, ForgetHistoryGivesTheSetFromScratchBitForBit) {
  const config::Rig rig = test::small_rig(16, 192, 80, 0.2);
  const config::Scene scene = moving_scene();
  auto reusing = renderer(rig, FlowPreset::preview, true);
  auto scratch = renderer(rig, FlowPreset::preview, false);
  ASSERT_TRUE(reusing && scratch);
  const auto light = radiance(rig, scene, 0.5);
  (void)render(*reusing, frames(light, 1));
  EXPECT_GT(render(*reusing, frames(light, 2)).flow_usage.reused_fraction, kMostlyKept);
  reusing->forget_history();
  const auto third = frames(light, 3);
  const RenderResult after = render(*reusing, third);
  EXPECT_EQ(after.flow_usage.reused_fraction, 0);
  EXPECT_TRUE(same_slices(after, render(*scratch, third)));
  EXPECT_GT(render(*reusing, frames(light, 4)).flow_usage.reused_fraction, kMostlyKept);
}

// A light that creeps (the exposure raised by 2 % a set, each step a change below the noise's
// threshold from the set before: 2.6 grey levels at mid grey against a noise of about 1.8) is
// followed, not frozen: a tile is judged against what it held when it last changed, so the live
// preview's kept pixels lag the light by a step at most. After 15 steps (30 % brighter) the
// slices' mean grey level is within 3 % (a step and a half) of a render from scratch of the
// same frames; a test against the set before alone would have kept the first set's pixels, 30 %
// darker.
TEST(TemporalReuseCreep, ALightThatCreepsIsFollowedNotFrozen) {
  const config::Rig rig = test::small_rig(16, 192, 80, 0.2);
  const auto light = radiance(rig, moving_scene(), 0);
  auto reusing = renderer(rig, FlowPreset::preview, true, true);
  auto scratch = renderer(rig, FlowPreset::preview, false);
  ASSERT_TRUE(reusing && scratch);
  RenderResult kept;
  std::vector<cv::Mat> set;
  double kept_columns = 0;
  for (int k = 0; k <= 15; ++k) {
    set = frames(light, static_cast<std::uint64_t>(k) + 1, 1 + 0.02 * k);
    kept = render(*reusing, set);
    kept_columns += kept.kept_columns_fraction / 15;
  }
  const RenderResult fresh = render(*scratch, set);
  for (std::size_t e = 0; e < 2; ++e) {
    const auto grey = [](const cv::Mat& m) {
      const cv::Scalar s = cv::mean(m);
      return (s[0] + s[1] + s[2]) / 3;
    };
    std::printf(
        "[ figures  ] eye %zu after 15 steps of 2 %%: mean grey %.2f kept, %.2f from "
        "scratch; %.1f %% of the columns kept on average\n",
        e, grey(kept.slices[e]), grey(fresh.slices[e]), 100 * kept_columns);
    EXPECT_NEAR(grey(kept.slices[e]), grey(fresh.slices[e]), 0.03 * grey(fresh.slices[e]))
        << "eye " << e;
  }
}

}  // namespace
}  // namespace omnicap::pipeline
