// SimGvCamera (sim_gv_camera.h): an Aravis in-process GigE Vision fake filled with sim images.

#include "support/sim_gv_camera.h"

#include <arv.h>

#include <atomic>
#include <cstring>
#include <mutex>
#include <vector>

#include "aravis_support.h"  // drivers/aravis/: the driver's own ArvPixelFormat mapping
#include "omnicap/drivers/sim/sim_driver.h"

namespace omnicap::test {

using drivers::bytes_per_pixel;
using drivers::CameraConfig;

struct SimGvCamera::Impl {
  // Stops the fake's threads (a fill in progress included) before the members they use go;
  // also when create() gives up on a fake that did not start.
  ~Impl() {
    if (fake != nullptr) g_object_unref(fake);
  }

  cv::Mat radiance;
  ArvGvFakeCamera* fake = nullptr;
  // The fake's registers. Set after the fake's threads began, and published to its streaming
  // thread by the fill callback's registration under GLib's mutex, which ThreadSanitizer cannot
  // see: an atomic says the same in C++.
  std::atomic<ArvFakeCamera*> camera{nullptr};
  std::mutex mutex;  // the cached frame, against a destroy during a fill
  CameraConfig built_for;
  bool built = false;
  std::vector<std::byte> frame;
  std::atomic<std::uint64_t> filled{0};

  /// Aravis' streaming thread: fill the buffer's pixels. The buffer's region is not set yet when
  /// Aravis calls this (measured): the size comes from the fake's Width and Height registers.
  static void fill(ArvBuffer* buffer, void* data, guint32 exposure_us, guint32 gain,
                   ArvPixelFormat pixel_format) {
    auto* self = static_cast<Impl*>(data);
    // get_data's size is the bytes received so far (0 here); Aravis has checked, before calling
    // this, that the buffer holds the payload of the configured region and format.
    size_t received = 0;
    auto* out = static_cast<std::byte*>(const_cast<void*>(arv_buffer_get_data(buffer, &received)));
    const auto format = drivers::aravis::pixel_format_of(pixel_format);
    guint32 width = 0;
    guint32 height = 0;
    ArvFakeCamera* registers = self->camera.load(std::memory_order_acquire);
    arv_fake_camera_read_register(registers, ARV_FAKE_CAMERA_REGISTER_WIDTH, &width);
    arv_fake_camera_read_register(registers, ARV_FAKE_CAMERA_REGISTER_HEIGHT, &height);
    if (out == nullptr || !format || width == 0 || height == 0) return;
    CameraConfig c;
    c.width = std::min(static_cast<int>(width), self->radiance.cols);
    c.height = std::min(static_cast<int>(height), self->radiance.rows);
    c.pixel_format = *format;
    c.exposure_us = exposure_us;
    c.gain_db = gain;
    c.frame_rate_hz = 1;
    std::lock_guard lock(self->mutex);
    if (!self->built || !(self->built_for == c)) {
      self->frame = drivers::sim::make_sim_frame(self->radiance, c, config::SimNoise{}, 0);
      self->built_for = c;
      self->built = true;
    }
    // Row by row: the buffer's width may exceed the image's (a request wider than the sim).
    const std::size_t row = static_cast<std::size_t>(c.width) * bytes_per_pixel(c.pixel_format);
    const std::size_t out_row = static_cast<std::size_t>(width) * bytes_per_pixel(*format);
    for (int y = 0; y < c.height; ++y) {
      std::memcpy(out + static_cast<std::size_t>(y) * out_row,
                  self->frame.data() + static_cast<std::size_t>(y) * row, row);
    }
    self->filled.fetch_add(1, std::memory_order_relaxed);
  }
};

SimGvCamera::SimGvCamera(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

SimGvCamera::~SimGvCamera() = default;

Result<std::unique_ptr<SimGvCamera>> SimGvCamera::create(const std::string& address,
                                                         const std::string& serial,
                                                         cv::Mat radiance) {
  if (radiance.empty() || radiance.type() != CV_32FC3) {
    return fail("sim GigE camera " + serial, "needs a CV_32FC3 radiance image");
  }
  auto impl = std::make_unique<Impl>();
  impl->radiance = std::move(radiance);
  impl->fake = arv_gv_fake_camera_new(address.c_str(), serial.c_str());
  if (impl->fake == nullptr || arv_gv_fake_camera_is_running(impl->fake) == 0) {
    return fail("sim GigE camera " + serial,
                "cannot serve on '" + address + "' (not an address of this host?)");
  }
  ArvFakeCamera* registers = arv_gv_fake_camera_get_fake_camera(impl->fake);
  impl->camera.store(registers, std::memory_order_release);
  arv_fake_camera_set_fill_pattern(registers, &Impl::fill, impl.get());
  return std::unique_ptr<SimGvCamera>(new SimGvCamera(std::move(impl)));
}

std::uint64_t SimGvCamera::frames_filled() const {
  return impl_->filled.load(std::memory_order_relaxed);
}

}  // namespace omnicap::test
