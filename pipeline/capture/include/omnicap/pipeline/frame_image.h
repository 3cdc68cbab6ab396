#pragma once
// One frame of the ring as the image the stereo stages take.

#include <opencv2/core/mat.hpp>

#include "omnicap/pipeline/buffer_pool.h"

namespace omnicap::pipeline {

/// Mono8/16 as they are (a view of the frame's buffer, no copy), RGB8 as BGR, BayerRG8
/// demosaiced to BGR (into `scratch`, reused). Any thread.
[[nodiscard]] cv::Mat frame_image(const FrameRef& frame, cv::Mat& scratch);

}  // namespace omnicap::pipeline
