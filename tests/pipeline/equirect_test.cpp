// Slices to equirectangular images (pipeline/equirect.h): at the slice width the columns are the
// slice's own; the azimuth wraps around at 360 degrees; rows off the slice are black; a crop is
// even, holds every row with content and says its bounds; bad widths are refused.

#include <cmath>
#include <cstdint>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>

#include "omnicap/pipeline/equirect.h"

namespace omnicap::pipeline {
namespace {

const Intrinsics kIdeal{64, 64, 40.0, 40.0, 31.5, 31.5};

/// A slice whose pixel holds its column (grey, 16-bit) so that the projection's reads show.
cv::Mat column_ramp(SliceSize s) {
  cv::Mat m(s.height, s.width, CV_16UC1);
  for (int y = 0; y < s.height; ++y)
    for (int x = 0; x < s.width; ++x)
      m.at<std::uint16_t>(y, x) = static_cast<std::uint16_t>(100 * (x + 1));
  return m;
}

TEST(EquirectProjection, AtTheSliceWidthEachColumnIsTheSlicesOwnAndRowsOffItAreBlack) {
  const SliceSize s = slice_size(kIdeal);
  ASSERT_EQ(s.width % 2, 1) << "an odd slice: the default width is one more";
  const auto p = EquirectProjection::create(kIdeal, s, s.width + 1, false);
  ASSERT_TRUE(p) << p.error().message();
  const EquirectLayout& l = p->layout();
  EXPECT_EQ(l.width, s.width + 1);
  EXPECT_EQ(l.full_height, l.width / 2);
  EXPECT_FALSE(l.cropped());
  cv::Mat out;
  p->project(column_ramp(s), out);
  ASSERT_EQ(out.size(), cv::Size(l.width, l.full_height));
  ASSERT_EQ(out.type(), CV_16UC1);
  const int mid = l.content.first + l.content.count / 2;
  for (int c = 0; c < l.width; ++c) {
    // The slice column at this azimuth, interpolated (and wrapping past the last column).
    const double x = slice_column_of_azimuth(equirect_column_azimuth(c, l.width), s.width);
    const double x0 = std::floor(x), t = x - x0;
    const auto value = [&](double col) {
      const int wrapped = static_cast<int>((static_cast<long>(col) + s.width) % s.width);
      return 100.0 * (wrapped + 1);
    };
    // cv::remap weighs in 1/32 pixel steps (INTER_BITS): up to 1/64 of the step between the two.
    const double tolerance = std::abs(value(x0 + 1) - value(x0)) / 64 + 1;
    EXPECT_NEAR(out.at<std::uint16_t>(mid, c), (1 - t) * value(x0) + t * value(x0 + 1), tolerance)
        << c;
  }
  for (int r = 0; r < l.full_height; ++r) {
    const bool content = r >= l.content.first && r < l.content.first + l.content.count;
    EXPECT_EQ(cv::countNonZero(out.row(r)), content ? l.width : 0) << r;
  }
}

TEST(EquirectProjection, TheWrapAroundAt360DegreesReadsBothEdges) {
  const SliceSize s = slice_size(kIdeal);
  // Half a column past the edge at W = 2N: the first output column reads between the last and
  // the first slice column.
  const auto p = EquirectProjection::create(kIdeal, s, 2 * s.width, false);
  ASSERT_TRUE(p);
  cv::Mat slice(s.height, s.width, CV_8UC1, cv::Scalar(0));
  slice.col(s.width - 1).setTo(200);
  cv::Mat out;
  p->project(slice, out);
  const int mid = p->layout().content.first + p->layout().content.count / 2;
  EXPECT_NEAR(out.at<std::uint8_t>(mid, 0), 50, 1) << "a quarter of the last column";
  EXPECT_NEAR(out.at<std::uint8_t>(mid, 2 * s.width - 1), 150, 1) << "three quarters of it";
}

TEST(EquirectProjection, ACropIsEvenHoldsEveryRowWithContentAndSaysItsBounds) {
  const SliceSize s = slice_size(kIdeal);
  for (const int w : {s.width + 1, 200, 202, 512}) {
    const auto full = EquirectProjection::create(kIdeal, s, w, false);
    const auto crop = EquirectProjection::create(kIdeal, s, w, true);
    ASSERT_TRUE(full && crop) << w;
    const EquirectLayout& l = crop->layout();
    EXPECT_TRUE(l.cropped());
    EXPECT_EQ(l.output.count % 2, 0) << w;
    EXPECT_LE(l.output.first, l.content.first);
    EXPECT_GE(l.output.first + l.output.count, l.content.first + l.content.count);
    EXPECT_LE(l.output.count, l.content.count + 1);
    EXPECT_NEAR(std::ldexp(l.bound_top(), -32), static_cast<double>(l.output.first) / l.full_height,
                1e-9);
    EXPECT_NEAR(
        std::ldexp(l.bound_bottom(), -32),
        static_cast<double>(l.full_height - l.output.first - l.output.count) / l.full_height, 1e-9);
    cv::Mat a, b;
    const cv::Mat slice = column_ramp(s);
    full->project(slice, a);
    crop->project(slice, b);
    EXPECT_EQ(
        cv::norm(b, a.rowRange(l.output.first, l.output.first + l.output.count), cv::NORM_INF), 0)
        << "the crop is the whole sphere's rows";
  }
}

TEST(EquirectProjection, RefusesOddAndTinyWidths) {
  const SliceSize s = slice_size(kIdeal);
  for (const int w : {201, 8, -4}) {
    const auto p = EquirectProjection::create(kIdeal, s, w, false);
    ASSERT_FALSE(p) << w;
    EXPECT_EQ(p.error().where, "--width");
  }
}

}  // namespace
}  // namespace omnicap::pipeline
