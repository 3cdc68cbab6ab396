// The equirectangular mapping of geometry.md ("Equirectangular output"): column azimuths, row
// elevations (downward, row 0 straight up), the slice row of an elevation, and the rows with
// content, including the hard cases: an odd slice width, a camera that sees almost nothing
// vertically, and one that sees nearly to the poles.

#include <cmath>

#include <gtest/gtest.h>

#include "omnicap/core/ring_camera.h"

namespace omnicap {
namespace {

TEST(Equirect, DefaultWidthIsTheSliceWidthMadeEven) {
  EXPECT_EQ(equirect_default_width(958), 958);
  EXPECT_EQ(equirect_default_width(3833), 3834);
  EXPECT_EQ(equirect_default_width(1), 2);
}

TEST(Equirect, ColumnsAreTheSlicesOwnAtTheSliceWidth) {
  for (const int w : {958, 3834}) {
    for (const double c : {0.0, 1.0, 100.5, w - 1.0}) {
      EXPECT_DOUBLE_EQ(equirect_column_azimuth(c, w), slice_column_azimuth(c, w));
    }
    EXPECT_NEAR(equirect_column_azimuth(-0.5, w), 0, 1e-12);
    EXPECT_NEAR(equirect_column_azimuth(w - 0.5, w), kTwoPi, 1e-12) << "wraps at 360 degrees";
  }
}

TEST(Equirect, RowsRunFromStraightUpToStraightDownThroughTheHorizon) {
  const int w = 1000;  // 500 rows
  EXPECT_NEAR(equirect_row_elevation(-0.5, w), -kPi / 2, 1e-12) << "the top edge looks up";
  EXPECT_NEAR(equirect_row_elevation(499.5, w), kPi / 2, 1e-12) << "the bottom edge looks down";
  EXPECT_NEAR(equirect_row_elevation(249.5, w), 0, 1e-12) << "the horizon between rows 249 and 250";
  EXPECT_LT(equirect_row_elevation(0, w), equirect_row_elevation(1, w));
}

TEST(Equirect, TheSliceRowOfAnElevationIsOnTheCylinder) {
  const Intrinsics k{1024, 1024, 610.0, 610.0, 511.5, 511.5};
  EXPECT_DOUBLE_EQ(slice_row_of_elevation(k, 0), k.cy);
  // A point 1 m away horizontally and 0.5 m below the horizon (Y down): s = fy * 0.5.
  EXPECT_NEAR(slice_row_of_elevation(k, std::atan(0.5)), k.cy + 0.5 * k.fy, 1e-9);
  EXPECT_NEAR(slice_row_of_elevation(k, -std::atan(0.5)), k.cy - 0.5 * k.fy, 1e-9);
}

TEST(Equirect, RowsWithContentAreThoseWhoseSliceRowLiesOnTheSlice) {
  const Intrinsics k{1024, 1024, 610.0, 610.0, 511.5, 511.5};
  const int w = 3834;
  const RowSpan span = equirect_content_rows(k, 1024, w);
  ASSERT_GT(span.count, 0);
  for (int r = 0; r < w / 2; ++r) {
    const double row = slice_row_of_elevation(k, equirect_row_elevation(r, w));
    const bool on = row >= -0.5 && row <= 1023.5;
    EXPECT_EQ(on, r >= span.first && r < span.first + span.count) << r;
  }
  // The camera's vertical half field of view is atan(512 / 610) = 40 degrees: 80 of 180.
  EXPECT_NEAR(span.count, (w / 2) * 2 * std::atan(512.0 / 610) / kPi, 2);
  EXPECT_EQ(span.first + span.count / 2, w / 4) << "symmetric about the horizon";
}

TEST(Equirect, AFlatSliceHasFewRowsAndATallOneAlmostAll) {
  const Intrinsics flat{1000, 2, 500.0, 500.0, 499.5, 0.5};
  const RowSpan few = equirect_content_rows(flat, 2, 1000);
  EXPECT_GE(few.count, 0);
  EXPECT_LE(few.count, 2);
  const Intrinsics tall{100, 100000, 10.0, 10.0, 49.5, 49999.5};
  const RowSpan most = equirect_content_rows(tall, 100000, 1000);
  // Reaching 89.99 degrees: every row, since even the first and last row's centres are 0.18
  // degrees from the poles (where tan would not be finite).
  EXPECT_EQ(most.first, 0);
  EXPECT_EQ(most.count, 500);
}

}  // namespace
}  // namespace omnicap
