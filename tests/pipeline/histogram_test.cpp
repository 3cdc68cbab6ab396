// The fixed-memory histograms' quantiles and counts against sorted samples.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "omnicap/pipeline/histogram.h"

namespace omnicap::pipeline {
namespace {

TEST(DurationHistogram, QuantilesWithinABucketOfTheTruth) {
  DurationHistogram h;
  std::vector<std::int64_t> samples;
  std::mt19937 rng(11);
  std::lognormal_distribution<double> dist(10, 2);
  for (int i = 0; i < 20000; ++i) {
    const auto v = static_cast<std::int64_t>(dist(rng));
    samples.push_back(v);
    h.record(v);
  }
  std::sort(samples.begin(), samples.end());
  for (double q : {0.5, 0.9, 0.99}) {
    const std::int64_t truth = samples[static_cast<std::size_t>(std::ceil(q * 20000)) - 1];
    const std::int64_t got = h.quantile(q);
    EXPECT_GE(got, truth) << q;
    EXPECT_LE(static_cast<double>(got), static_cast<double>(truth) * 1.125 + 1) << q;
  }
  EXPECT_EQ(h.max(), samples.back());
  EXPECT_EQ(h.count(), 20000u);
  for (std::uint64_t v : {0ull, 7ull, 8ull, 15ull, 16ull, 17ull, 1000ull, 123456789ull}) {
    const std::size_t b = DurationHistogram::bucket_of(v);
    EXPECT_LE(v, DurationHistogram::bucket_top(b)) << v;
    if (b > 0) {
      EXPECT_GT(v, DurationHistogram::bucket_top(b - 1)) << v;
    }
  }
}

TEST(BoundedHistogram, CountsEachSampleAtOrBelowEachBound) {
  BoundedHistogram h({10, 100, 1000});
  for (std::int64_t v : {0, 10, 11, 100, 101, 999, 1000, 1001, 5000}) h.record(v);
  const BoundedHistogram::Snapshot s = h.snapshot();
  ASSERT_EQ(s.cumulative.size(), 4u);
  EXPECT_EQ(s.cumulative[0], 2u);  // 0, 10: a bound is inclusive (Prometheus' le)
  EXPECT_EQ(s.cumulative[1], 4u);
  EXPECT_EQ(s.cumulative[2], 7u);
  EXPECT_EQ(s.cumulative[3], 9u);  // +Inf
  EXPECT_EQ(s.count(), 9u);
  EXPECT_EQ(s.sum_ns, 0 + 10 + 11 + 100 + 101 + 999 + 1000 + 1001 + 5000);
  EXPECT_EQ(s.bounds_ns, (std::vector<std::int64_t>{10, 100, 1000}));
}

}  // namespace
}  // namespace omnicap::pipeline
