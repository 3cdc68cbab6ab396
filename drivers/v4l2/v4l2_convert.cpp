// convert_frame (v4l2_convert.h): copies, YUYV's luma or its RGB (BT.601, limited range, as UVC
// sends it), and MJPEG through libjpeg-turbo straight into the output.

#include "v4l2_convert.h"

#include "omnicap/drivers/v4l2/v4l2_driver.h"

#include <linux/videodev2.h>

#include <algorithm>
#include <csetjmp>
#include <cstdio>
#include <cstring>

#include <fmt/format.h>
#include <jpeglib.h>

namespace omnicap::drivers::v4l2 {
namespace {

std::uint8_t clamp_byte(int v) {
  return static_cast<std::uint8_t>(std::clamp(v, 0, 255));
}

// libjpeg reports errors through a callback that must not return: it jumps back here.
struct JpegError {
  jpeg_error_mgr manager;
  std::jmp_buf jump;
  char message[JMSG_LENGTH_MAX];
};

void on_jpeg_error(j_common_ptr info) {
  auto* error = reinterpret_cast<JpegError*>(info->err);
  (*info->err->format_message)(info, error->message);
  std::longjmp(error->jump, 1);
}

// A warning (level -1: corrupt data, a premature end filled with grey) is kept, not printed: the
// frame is then refused as damaged rather than delivered half grey.
void on_jpeg_message(j_common_ptr info, int level) {
  if (level >= 0) return;  // trace messages
  auto* error = reinterpret_cast<JpegError*>(info->err);
  if (error->manager.num_warnings++ == 0) (*info->err->format_message)(info, error->message);
}

// No C++ object with a destructor lives in this frame: longjmp skips destructors.
bool decode_jpeg(const DeviceFrame& in, bool grey, std::byte* out, char* why,
                 std::size_t why_size) {
  jpeg_decompress_struct info{};
  JpegError error{};
  info.err = jpeg_std_error(&error.manager);
  error.manager.error_exit = on_jpeg_error;
  error.manager.emit_message = on_jpeg_message;
  if (setjmp(error.jump) != 0) {
    std::snprintf(why, why_size, "damaged JPEG: %s", error.message);
    jpeg_destroy_decompress(&info);
    return false;
  }
  jpeg_create_decompress(&info);
  // UVC MJPEG frames often lack Huffman tables: libjpeg-turbo supplies the standard ones.
  jpeg_mem_src(&info, reinterpret_cast<const unsigned char*>(in.data.data()),
               static_cast<unsigned long>(in.data.size()));
  jpeg_read_header(&info, TRUE);
  info.out_color_space = grey ? JCS_GRAYSCALE : JCS_RGB;
  jpeg_start_decompress(&info);
  if (static_cast<int>(info.output_width) != in.width ||
      static_cast<int>(info.output_height) != in.height) {
    std::snprintf(why, why_size, "a %ux%u JPEG in a %dx%d stream", info.output_width,
                  info.output_height, in.width, in.height);
    jpeg_destroy_decompress(&info);
    return false;
  }
  const std::size_t row = static_cast<std::size_t>(in.width) * (grey ? 1 : 3);
  while (info.output_scanline < info.output_height) {
    JSAMPROW line = reinterpret_cast<JSAMPROW>(out + row * info.output_scanline);
    jpeg_read_scanlines(&info, &line, 1);
  }
  jpeg_finish_decompress(&info);
  jpeg_destroy_decompress(&info);
  if (error.manager.num_warnings > 0) {
    std::snprintf(why, why_size, "damaged JPEG: %s", error.message);
    return false;
  }
  return true;
}

}  // namespace

std::string convert_frame(const DeviceFrame& in, PixelFormat format, std::span<std::byte> out) {
  const auto w = static_cast<std::size_t>(in.width);
  const auto h = static_cast<std::size_t>(in.height);
  const std::size_t out_row = w * bytes_per_pixel(format);
  if (out.size() < out_row * h) return "the output buffer is too small";
  if (in.fourcc == V4L2_PIX_FMT_MJPEG) {
    if (format != PixelFormat::mono8 && format != PixelFormat::rgb8) {
      return fmt::format("MJPG cannot give {}", to_string(format));
    }
    char why[JMSG_LENGTH_MAX + 64] = {};
    if (!decode_jpeg(in, format == PixelFormat::mono8, out.data(), why, sizeof why)) return why;
    return {};
  }
  const std::size_t in_row_used = in.fourcc == V4L2_PIX_FMT_YUYV || in.fourcc == V4L2_PIX_FMT_Y16
                                      ? 2 * w
                                  : in.fourcc == V4L2_PIX_FMT_RGB24 ? 3 * w
                                                                    : w;
  const auto stride = static_cast<std::size_t>(std::max(in.bytes_per_line, 0));
  if (stride < in_row_used || in.data.size() < stride * (h - 1) + in_row_used) {
    return fmt::format("{} bytes, a {}x{} {} frame needs {}", in.data.size(), w, h,
                       fourcc_name(in.fourcc), stride * (h - 1) + in_row_used);
  }
  for (std::size_t y = 0; y < h; ++y) {
    const auto* src = reinterpret_cast<const std::uint8_t*>(in.data.data() + y * stride);
    auto* dst = reinterpret_cast<std::uint8_t*>(out.data() + y * out_row);
    if (in.fourcc == V4L2_PIX_FMT_YUYV && format == PixelFormat::mono8) {
      for (std::size_t x = 0; x < w; ++x) dst[x] = src[2 * x];
    } else if (in.fourcc == V4L2_PIX_FMT_YUYV && format == PixelFormat::rgb8) {
      // Y0 U Y1 V: two pixels share U and V (ITU-R BT.601, Y in 16..235, C in 16..240).
      for (std::size_t x = 0; x < w; ++x) {
        const int y_value = 298 * (src[2 * x] - 16);
        const std::size_t pair = (x / 2) * 4;
        const int u = src[pair + 1] - 128;
        const int v = src[pair + 3] - 128;
        dst[3 * x] = clamp_byte((y_value + 409 * v + 128) >> 8);
        dst[3 * x + 1] = clamp_byte((y_value - 100 * u - 208 * v + 128) >> 8);
        dst[3 * x + 2] = clamp_byte((y_value + 516 * u + 128) >> 8);
      }
    } else if ((in.fourcc == V4L2_PIX_FMT_GREY && format == PixelFormat::mono8) ||
               (in.fourcc == V4L2_PIX_FMT_SRGGB8 && format == PixelFormat::bayer_rg8) ||
               (in.fourcc == V4L2_PIX_FMT_Y16 && format == PixelFormat::mono16) ||
               (in.fourcc == V4L2_PIX_FMT_RGB24 && format == PixelFormat::rgb8)) {
      std::memcpy(dst, src, out_row);
    } else {
      return fmt::format("{} cannot give {}", fourcc_name(in.fourcc), to_string(format));
    }
  }
  return {};
}

}  // namespace omnicap::drivers::v4l2
