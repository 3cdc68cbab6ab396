// The renderer's coverage report (slice_coverage.h).

#include "slice_coverage.h"

#include <algorithm>

#include <opencv2/imgproc.hpp>

namespace omnicap::pipeline::detail {

void report_coverage(const cv::Mat& support, CoverageBuffers& buffers, SliceCoverage& coverage) {
  cv::Mat& unsupported = buffers.unsupported;
  const int total = support.rows * support.cols;
  cv::compare(support, kOutOfView, unsupported, cv::CMP_EQ);
  coverage.out_of_view_fraction = static_cast<double>(cv::countNonZero(unsupported)) / total;
  cv::compare(support, kUnsupported, unsupported, cv::CMP_EQ);
  coverage.unsupported_fraction = static_cast<double>(cv::countNonZero(unsupported)) / total;
  coverage.unsupported_regions.clear();
  if (coverage.unsupported_fraction == 0) return;
  const int count = cv::connectedComponentsWithStats(unsupported, buffers.labels, buffers.stats,
                                                     buffers.centroids, 8);
  const cv::Mat& stats = buffers.stats;
  for (int i = 1; i < count; ++i) {
    const int area = stats.at<int>(i, cv::CC_STAT_AREA);
    if (area < kMinReportedRegionPx) continue;
    const cv::Rect box(stats.at<int>(i, cv::CC_STAT_LEFT), stats.at<int>(i, cv::CC_STAT_TOP),
                       stats.at<int>(i, cv::CC_STAT_WIDTH), stats.at<int>(i, cv::CC_STAT_HEIGHT));
    auto& regions = coverage.unsupported_regions;
    if (regions.size() < kMaxReportedRegions) {
      regions.push_back(box);
    } else if (box.area() > regions.back().area()) {
      regions.back() = box;
    } else {
      continue;
    }
    std::sort(regions.begin(), regions.end(),
              [](const cv::Rect& a, const cv::Rect& b) { return a.area() > b.area(); });
  }
}

}  // namespace omnicap::pipeline::detail
