#pragma once
// Device frames into our pixel formats (v4l2_driver.h): private to drivers/v4l2.

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>

#include "omnicap/drivers/camera.h"

namespace omnicap::drivers::v4l2 {

/// One frame as the device gave it: `fourcc`, `bytes_per_line`, the bytes used.
struct DeviceFrame {
  unsigned fourcc = 0;
  int width = 0;
  int height = 0;
  int bytes_per_line = 0;
  std::span<const std::byte> data;
};

/// Converts `in` into `out` as `format`, tightly packed (width * bytes_per_pixel per row). An
/// empty string on success; otherwise why the frame could not be converted (a damaged JPEG, a
/// frame shorter than its format needs, a JPEG of another size).
[[nodiscard]] std::string convert_frame(const DeviceFrame& in, PixelFormat format,
                                        std::span<std::byte> out);

}  // namespace omnicap::drivers::v4l2
