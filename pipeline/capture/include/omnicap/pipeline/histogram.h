#pragma once
// A histogram of durations (nanoseconds) with fixed memory and bounded relative error: exact
// below 8 ns, then 8 buckets per power of two (at most 12.5 % wide), up to 2^63 ns. For per-set
// skew and hand-off latency percentiles without storing samples or allocating.
//
// Threading: record() from one thread at a time (it is a relaxed read-modify-write per bucket,
// so several writers would only lose exactness of the max); the readers from any thread.

#include <array>
#include <atomic>
#include <bit>
#include <cstddef>
#include <cstdint>
#include <utility>
#include <vector>

namespace omnicap::pipeline {

class DurationHistogram {
 public:
  static constexpr std::size_t kSub = 8;
  static constexpr std::size_t kBuckets = kSub + (63 - 3) * kSub + kSub;

  /// Writer thread: one sample; negative ones count as 0.
  void record(std::int64_t ns) noexcept {
    const std::uint64_t v = ns < 0 ? 0 : static_cast<std::uint64_t>(ns);
    counts_[bucket_of(v)].fetch_add(1, std::memory_order_relaxed);
    count_.fetch_add(1, std::memory_order_relaxed);
    if (static_cast<std::int64_t>(v) > max_.load(std::memory_order_relaxed)) {
      max_.store(static_cast<std::int64_t>(v), std::memory_order_relaxed);
    }
  }

  [[nodiscard]] std::uint64_t count() const noexcept {
    return count_.load(std::memory_order_relaxed);
  }
  [[nodiscard]] std::int64_t max() const noexcept { return max_.load(std::memory_order_relaxed); }

  /// Any thread: a value v such that at least a fraction q (0..1) of the samples are <= v: the
  /// top of the bucket holding the q-quantile, capped at the maximum; 0 when empty.
  [[nodiscard]] std::int64_t quantile(double q) const noexcept {
    const std::uint64_t n = count();
    if (n == 0) return 0;
    std::uint64_t rank = static_cast<std::uint64_t>(q * static_cast<double>(n) + 0.999999);
    if (rank < 1) rank = 1;
    if (rank > n) rank = n;
    std::uint64_t seen = 0;
    for (std::size_t b = 0; b < kBuckets; ++b) {
      seen += counts_[b].load(std::memory_order_relaxed);
      if (seen >= rank) {
        const std::int64_t top = static_cast<std::int64_t>(bucket_top(b));
        return top < max() ? top : max();
      }
    }
    return max();
  }

  /// The bucket of v, and the largest value of bucket b (for tests).
  [[nodiscard]] static constexpr std::size_t bucket_of(std::uint64_t v) {
    if (v < kSub) return static_cast<std::size_t>(v);
    const int msb = std::bit_width(v) - 1;  // >= 3
    const int shift = msb - 3;
    return static_cast<std::size_t>(msb - 2) * kSub + static_cast<std::size_t>((v >> shift) - kSub);
  }
  [[nodiscard]] static constexpr std::uint64_t bucket_top(std::size_t b) {
    if (b < kSub) return b;
    const std::size_t octave = b / kSub;  // msb - 2
    const std::size_t sub = b % kSub;
    const int shift = static_cast<int>(octave) - 1;
    return ((static_cast<std::uint64_t>(kSub + sub + 1)) << shift) - 1;
  }

 private:
  std::array<std::atomic<std::uint64_t>, kBuckets> counts_{};
  std::atomic<std::uint64_t> count_{0};
  std::atomic<std::int64_t> max_{0};
};

/// Samples counted at or below each of a few fixed bounds, and their sum: the shape of a
/// Prometheus histogram (cumulative `le` buckets, `_sum`, `_count`), exact at its bounds, which
/// DurationHistogram's buckets are not. Threading as DurationHistogram: one writer at a time,
/// readers from any thread (a reader may see a sample in its bucket before it is in the sum).
class BoundedHistogram {
 public:
  /// `bounds_ns` increasing; a last, unbounded bucket (+Inf) is added.
  explicit BoundedHistogram(std::vector<std::int64_t> bounds_ns)
      : bounds_(std::move(bounds_ns)), counts_(bounds_.size() + 1) {}

  void record(std::int64_t ns) noexcept {
    std::size_t b = 0;
    while (b < bounds_.size() && ns > bounds_[b]) ++b;
    counts_[b].fetch_add(1, std::memory_order_relaxed);
    sum_.fetch_add(ns, std::memory_order_relaxed);
  }

  struct Snapshot {
    std::vector<std::int64_t> bounds_ns;
    std::vector<std::uint64_t> cumulative;  ///< per bound, then the +Inf bucket (= count)
    std::int64_t sum_ns = 0;
    [[nodiscard]] std::uint64_t count() const { return cumulative.empty() ? 0 : cumulative.back(); }
  };
  /// Any thread.
  [[nodiscard]] Snapshot snapshot() const {
    Snapshot s{bounds_, std::vector<std::uint64_t>(counts_.size()), 0};
    std::uint64_t total = 0;
    for (std::size_t b = 0; b < counts_.size(); ++b) {
      total += counts_[b].load(std::memory_order_relaxed);
      s.cumulative[b] = total;
    }
    s.sum_ns = sum_.load(std::memory_order_relaxed);
    return s;
  }

 private:
  const std::vector<std::int64_t> bounds_;
  std::vector<std::atomic<std::uint64_t>> counts_;
  std::atomic<std::int64_t> sum_{0};
};

}  // namespace omnicap::pipeline
