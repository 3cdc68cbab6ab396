#pragma once
// The omnistereo renderer's coverage report (omnistereo_renderer.h, SliceCoverage): how much of a
// slice is unsupported or out of view, and where its larger unsupported regions are.
//
// Threading: a CoverageBuffers is used by one worker at a time; report_coverage() may run on
// several workers for different slices.

#include <opencv2/core.hpp>

#include "omnicap/pipeline/omnistereo_renderer.h"

namespace omnicap::pipeline::detail {

// A slice's buffers for report_coverage. One set per slice, not per worker: the sizes follow the
// slice's content, and a worker takes the slices in any order.
struct CoverageBuffers {
  cv::Mat unsupported, labels, stats, centroids;
};

// `coverage` of the slice whose support labels (CV_8U: kSupported, kUnsupported, kOutOfView)
// are `support`.
void report_coverage(const cv::Mat& support, CoverageBuffers& buffers, SliceCoverage& coverage);

}  // namespace omnicap::pipeline::detail
