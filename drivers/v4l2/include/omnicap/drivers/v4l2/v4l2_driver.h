#pragma once
// The V4L2 driver: UVC webcams and other Video4Linux capture devices behind the Camera interface
// (camera.h). Discovery probes every /dev/video* node that captures video with streaming I/O:
// its driver, card and bus (QUERYCAP), the formats it offers (ENUM_FMT, ENUM_FRAMESIZES,
// ENUM_FRAMEINTERVALS) and its controls (exposure, gain, white balance). A camera is opened by its
// node's path
// (`source: {driver: v4l2, device: /dev/video0}`), configured by choosing the device format that
// gives the asked pixel format at the asked size (GREY, Y16 and SRGGB8 as they are; YUYV's luma
// or its RGB; MJPEG decoded with libjpeg-turbo), and streams through a fixed number of mmap
// buffers on its own driver thread: each dequeued frame is converted straight into a pool buffer
// and the kernel buffer queued again at once. Gaps in the buffers' `sequence` are reported as lost
// frames, a buffer with the error flag as an incomplete transfer, and ENODEV (the device was
// unplugged) as a lost connection; the driver thread then reopens the node every 200 ms and
// resumes when it answers again.
//
// Controls: exposure through V4L2_CID_EXPOSURE_ABSOLUTE (100 us units) with auto exposure off.
// Gain: V4L2_CID_GAIN has no defined unit (UVC leaves it to the vendor), so gain_db is 0 only
// and the gain is set in the device's own units, CameraConfig::gain_device_units, within the
// range the device reports (CameraCapabilities::gain_device_units; V4L2_CID_AUTOGAIN is turned
// off first). White balance: automatic (V4L2_CID_AUTO_WHITE_BALANCE) or a temperature in kelvin
// (V4L2_CID_WHITE_BALANCE_TEMPERATURE, with auto off). Unset controls are left as the device has
// them. A value outside the device's range, or a control it lacks, is refused by configure()
// with an error naming the device, the field and the range.
//
// Timestamps: V4L2 stamps buffers with CLOCK_MONOTONIC (V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC), the
// host's steady clock, so every camera of the driver shares one clock. A stamp taken at the end of
// the frame (V4L2_BUF_FLAG_TSTAMP_SRC_EOF) is moved back by the frame period to its start; a
// device whose stamps are of unknown source gets the host time at dequeue. V4L2 has no trigger
// input: cameras run free.
//
// Every system call goes through V4l2System (v4l2_system.h), so the tests run the driver against
// a scripted fake device. Threading as camera.h says; on_error and on_back come from the driver
// thread.

#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "omnicap/drivers/camera.h"
#include "omnicap/drivers/v4l2/v4l2_system.h"

namespace omnicap::drivers::v4l2 {

/// Kernel buffers each streaming camera cycles through.
inline constexpr unsigned kKernelBuffers = 4;

class V4l2Driver final : public CameraDriver {
 public:
  explicit V4l2Driver(std::shared_ptr<V4l2System> system = real_v4l2_system());

  [[nodiscard]] std::string_view name() const override { return "v4l2"; }
  /// Every capture device with streaming I/O; nodes that are not (metadata nodes, output
  /// devices) are left out, and a node that cannot be opened is skipped with nothing said.
  [[nodiscard]] Result<std::vector<CameraInfo>> discover() override;
  [[nodiscard]] Result<std::unique_ptr<Camera>> create(const CameraInfo& info) override;
  /// One node: what it is and offers, or an error naming it and why it is no camera.
  [[nodiscard]] Result<CameraInfo> probe(const std::string& path);

 private:
  std::shared_ptr<V4l2System> system_;
};

/// The device formats the driver understands, as V4L2 fourccs, and how each maps to ours: what
/// configure() tries for `format`, best first. Any thread.
[[nodiscard]] std::vector<unsigned> device_formats_for(PixelFormat format);

/// "YUYV", "MJPG", ... (the fourcc's four characters). Any thread.
[[nodiscard]] std::string fourcc_name(unsigned fourcc);

}  // namespace omnicap::drivers::v4l2
