// A ring frame as an OpenCV image (frame_image.h).

#include "omnicap/pipeline/frame_image.h"

#include <opencv2/imgproc.hpp>

namespace omnicap::pipeline {

cv::Mat frame_image(const FrameRef& frame, cv::Mat& scratch) {
  const drivers::FrameInfo& info = frame.info();
  int type = CV_8UC1;
  if (info.pixel_format == drivers::PixelFormat::mono16) type = CV_16UC1;
  if (info.pixel_format == drivers::PixelFormat::rgb8) type = CV_8UC3;
  // The ring's frames are immutable: the view is read-only in practice (const_cast for cv::Mat).
  cv::Mat view(info.height, info.width, type,
               const_cast<std::byte*>(frame.data().data()),  // NOLINT
               static_cast<std::size_t>(info.stride));
  switch (info.pixel_format) {
    case drivers::PixelFormat::rgb8:
      cv::cvtColor(view, scratch, cv::COLOR_RGB2BGR);
      return scratch;
    case drivers::PixelFormat::bayer_rg8:
      // OpenCV names Bayer patterns by the second row's first two sites: RGGB is its BG.
      cv::cvtColor(view, scratch, cv::COLOR_BayerBG2BGR);
      return scratch;
    case drivers::PixelFormat::mono8:
    case drivers::PixelFormat::mono16:
      break;
  }
  return view;
}

}  // namespace omnicap::pipeline
