#pragma once
// What the preview window shows for one panorama pixel with the coverage overlay on
// (preview/src/preview_window.cpp): blended half way to magenta where the interpolation had no
// support, halved where one camera does not see the direction, as it is elsewhere. The preview
// tests compare screenshots with this, pixel for pixel.

#include <cstdint>

#include <opencv2/core.hpp>

#include "omnicap/pipeline/omnistereo_renderer.h"

namespace omnicap::test {

inline cv::Vec3b with_overlay(const cv::Vec3b& v, std::uint8_t support) {
  if (support == pipeline::kUnsupported) {
    return {static_cast<std::uint8_t>((v[0] + 255) / 2), static_cast<std::uint8_t>(v[1] / 2),
            static_cast<std::uint8_t>((v[2] + 255) / 2)};
  }
  if (support == pipeline::kOutOfView) return v / 2;
  return v;
}

}  // namespace omnicap::test
