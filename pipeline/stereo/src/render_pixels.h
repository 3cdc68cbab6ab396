#pragma once
// Pixel helpers that the omnistereo renderer's stages share (renderer_plan.h names them): floor
// and ceil of a float without a libm call, a colour of floats stored into a pixel, and the pixel
// types render() takes, for the stages' explicit instantiations.

#include <array>
#include <cstdint>

#include <opencv2/core.hpp>

namespace omnicap::pipeline::detail {

// floor and ceil of a float v >= 0 that fits an int, without a libm call (the baseline x86-64
// build has no SSE4.1 rounding instruction, and these run once per pixel of every strip): the
// conversion's truncation is the floor there. Callers rule out negative values first.
inline int floor_nonnegative(float v) {
  return static_cast<int>(v);
}
inline int ceil_nonnegative(float v) {
  const auto i = static_cast<int>(v);
  return i + static_cast<int>(v > static_cast<float>(i));
}

// A colour of CN floats into the pixel at `out`, saturated to T.
template <typename T, int CN>
inline void store_pixel(const std::array<float, CN>& colour, T* out) {
  for (int k = 0; k < CN; ++k) out[k] = cv::saturate_cast<T>(colour[k]);
}

}  // namespace omnicap::pipeline::detail

// M(T, CN) for each pixel type render() takes: 8- or 16-bit, grey or 3-channel colour.
#define OMNICAP_FOR_EACH_RENDER_PIXEL(M) \
  M(std::uint8_t, 1) M(std::uint8_t, 3) M(std::uint16_t, 1) M(std::uint16_t, 3)
