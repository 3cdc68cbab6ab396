// The V4L2 driver against a scripted fake device (tests/support/fake_v4l2.h; no /dev/video*
// here): discovery, format negotiation and the errors that name the device and what it offers,
// streaming with conversion (YUYV's luma and RGB, MJPEG, GREY), sequence gaps counted as drops,
// error-flagged buffers, spurious wake-ups, the buffer timestamp flags, and a device unplugged
// mid-stream that comes back. With OMNICAP_V4L2_DEVICE naming a real device, a real-device test
// streams from it too.

#include "omnicap/drivers/v4l2/v4l2_driver.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <string>
#include <thread>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "omnicap/pipeline/buffer_pool.h"
#include "support/camera_events.h"
#include "support/fake_v4l2.h"

namespace omnicap::drivers::v4l2 {
namespace {

using namespace std::chrono_literals;
using test::FakeDeviceSpec;
using test::FakeFormat;
using test::FakeFrame;
using test::FakeV4l2;

using Recorder = test::CameraEvents;

std::unique_ptr<pipeline::BufferPool> pool_of(std::uint32_t count, std::size_t bytes) {
  return std::move(*pipeline::BufferPool::create("v4l2-test", count, bytes));
}

/// A UVC webcam offering YUYV up to 640x480 at 30 fps and MJPEG up to 1280x720, and a metadata
/// node beside it (which discovery leaves out).
std::shared_ptr<FakeV4l2> webcam() {
  auto fake = std::make_shared<FakeV4l2>();
  FakeDeviceSpec cam;
  cam.formats = {FakeFormat{V4L2_PIX_FMT_YUYV, {{320, 240}, {640, 480}}, {30, 15}},
                 FakeFormat{V4L2_PIX_FMT_MJPEG, {{640, 480}, {1280, 720}}, {60, 30}}};
  fake->add(cam);
  FakeDeviceSpec meta;
  meta.path = "/dev/video1";
  meta.caps = V4L2_CAP_META_CAPTURE | V4L2_CAP_STREAMING;
  fake->add(meta);
  return fake;
}

CameraConfig config_of(int width, int height, PixelFormat format) {
  CameraConfig c;
  c.width = width;
  c.height = height;
  c.pixel_format = format;
  c.frame_rate_hz = 30;
  c.exposure_us = 10000;
  return c;
}

/// A YUYV frame: luma y0 + x + y, chroma u and v everywhere.
std::vector<std::uint8_t> yuyv(int width, int height, int y0, int u, int v) {
  std::vector<std::uint8_t> out(static_cast<std::size_t>(width) * height * 2);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      std::uint8_t* p = out.data() + (static_cast<std::size_t>(y) * width + x) * 2;
      p[0] = static_cast<std::uint8_t>((y0 + x + y) & 0xff);
      p[1] = static_cast<std::uint8_t>(x % 2 == 0 ? u : v);
    }
  }
  return out;
}

/// An open, configured and streaming camera of `fake`'s /dev/video0, with its listener.
// The camera is declared last: destroyed first, it stops streaming before its buffers and
// listener go.
struct Streaming {
  std::unique_ptr<pipeline::BufferPool> buffers;
  Recorder recorder;
  std::unique_ptr<Camera> camera;
  Streaming(const std::shared_ptr<FakeV4l2>& fake, const CameraConfig& config)
      : buffers(pool_of(8, frame_bytes(config))) {
    V4l2Driver driver(fake);
    auto info = driver.probe("/dev/video0");
    EXPECT_TRUE(info) << info.error().message();
    camera = std::move(*driver.create(*info));
    EXPECT_TRUE(camera->open());
    auto configured = camera->configure(config);
    EXPECT_TRUE(configured) << configured.error().message();
    auto started = camera->start(*buffers, recorder);
    EXPECT_TRUE(started) << started.error().message();
    EXPECT_TRUE(fake->wait_for_queued("/dev/video0", 1s));
  }
};

TEST(V4l2Driver, DiscoversCaptureDevicesWithWhatTheyOffer) {
  auto fake = webcam();
  V4l2Driver driver(fake);
  auto found = driver.discover();
  ASSERT_TRUE(found) << found.error().message();
  ASSERT_EQ(found->size(), 1u) << "the metadata node is not a camera";
  const CameraInfo& info = (*found)[0];
  EXPECT_EQ(info.driver, "v4l2");
  EXPECT_EQ(info.device, "/dev/video0");
  EXPECT_EQ(info.vendor, "uvcvideo");
  EXPECT_EQ(info.model, "Fake Webcam");
  EXPECT_EQ(info.serial, "usb-0000:00:14.0-1");
  const CameraCapabilities& c = info.capabilities;
  EXPECT_EQ(c.max_width, 1280);
  EXPECT_EQ(c.max_height, 720);
  EXPECT_EQ(c.max_frame_rate_hz, 60);
  EXPECT_EQ(c.pixel_formats, (std::vector<PixelFormat>{PixelFormat::mono8, PixelFormat::rgb8}));
  EXPECT_EQ(c.min_exposure_us, 100);
  EXPECT_EQ(c.max_exposure_us, 500000);
  EXPECT_FALSE(c.software_trigger);
  EXPECT_TRUE(c.shared_clock);
  EXPECT_EQ(c.frame_id_cycle, std::uint64_t{1} << 32);

  const auto meta = driver.probe("/dev/video1");
  ASSERT_FALSE(meta);
  EXPECT_EQ(meta.error().message(),
            "/dev/video1: not a video capture device (a metadata or output node?)");
  const auto gone = driver.probe("/dev/video7");
  ASSERT_FALSE(gone);
  EXPECT_EQ(gone.error().message(), "/dev/video7: cannot open: No such file or directory");
  EXPECT_EQ(fake->open_files(), 0);
}

TEST(V4l2Driver, NamesAUsbCameraByItsSerialFromSysfsAndOthersByTheirBus) {
  auto fake = webcam();
  FakeDeviceSpec with_serial;
  with_serial.path = "/dev/video2";
  with_serial.bus = "usb-0000:00:14.0-3";
  with_serial.serial = "5C3A91F0\n";  // as sysfs gives it
  fake->add(with_serial);
  V4l2Driver driver(fake);
  auto found = driver.discover();
  ASSERT_TRUE(found) << found.error().message();
  ASSERT_EQ(found->size(), 2u);
  EXPECT_EQ((*found)[0].serial, "usb-0000:00:14.0-1");  // no serial: the bus address
  EXPECT_EQ((*found)[1].device, "/dev/video2");
  EXPECT_EQ((*found)[1].serial, "5C3A91F0");
  const auto asked = fake->read_paths();
  EXPECT_NE(std::find(asked.begin(), asked.end(), "/sys/class/video4linux/video2/device/../serial"),
            asked.end());
  // A serial that is no printable text is not used to name the camera.
  FakeDeviceSpec garbled = with_serial;
  garbled.serial = std::string("\x01\xff", 2);
  fake->add(garbled);
  EXPECT_EQ(driver.probe("/dev/video2")->serial, "usb-0000:00:14.0-3");
}

TEST(V4l2Driver, NegotiatesTheFormatAndRefusesWhatTheDeviceDoesNotOffer) {
  auto fake = webcam();
  V4l2Driver driver(fake);
  auto camera = std::move(*driver.create(*driver.probe("/dev/video0")));
  ASSERT_TRUE(camera->open());
  ASSERT_TRUE(camera->configure(config_of(640, 480, PixelFormat::mono8)));
  EXPECT_EQ(fake->format_of("/dev/video0"), std::make_tuple(V4L2_PIX_FMT_YUYV, 640, 480));
  EXPECT_EQ(fake->rate_of("/dev/video0"), 30);
  EXPECT_EQ(fake->controls_of("/dev/video0").at(V4L2_CID_EXPOSURE_ABSOLUTE), 100);  // 10 ms
  EXPECT_EQ(fake->controls_of("/dev/video0").at(V4L2_CID_EXPOSURE_AUTO), V4L2_EXPOSURE_MANUAL);
  // 1280x720 comes only as MJPEG.
  ASSERT_TRUE(camera->configure(config_of(1280, 720, PixelFormat::rgb8)));
  EXPECT_EQ(fake->format_of("/dev/video0"), std::make_tuple(V4L2_PIX_FMT_MJPEG, 1280, 720));

  auto refused = camera->configure(config_of(640, 480, PixelFormat::mono16));
  ASSERT_FALSE(refused);
  EXPECT_EQ(refused.error().message(),
            "v4l2:/dev/video0: pixel_format: Mono16 is not supported by the camera; the device "
            "offers YUYV up to 640x480, MJPG up to 1280x720");
  refused = camera->configure(config_of(800, 600, PixelFormat::mono8));
  ASSERT_FALSE(refused);
  EXPECT_EQ(refused.error().message(),
            "v4l2:/dev/video0: pixel_format: Mono8 at 800x600 is not offered; the device offers "
            "YUYV up to 640x480, MJPG up to 1280x720");
  CameraConfig triggered = config_of(640, 480, PixelFormat::mono8);
  triggered.trigger.mode = TriggerMode::software;
  refused = camera->configure(triggered);
  ASSERT_FALSE(refused);
  EXPECT_NE(refused.error().message().find("trigger.mode"), std::string::npos);

  // A device offering nothing the driver converts.
  FakeDeviceSpec h264;
  h264.path = "/dev/video2";
  h264.formats = {FakeFormat{V4L2_PIX_FMT_H264}};
  fake->add(h264);
  const auto none = driver.probe("/dev/video2");
  ASSERT_FALSE(none);
  EXPECT_EQ(none.error().message(),
            "/dev/video2: offers no format the driver converts (GREY, "
            "Y16, SRGGB8, RGB3, YUYV, MJPG)");
}

/// The webcam with a gain in its own units (0..255), auto gain, and white balance (auto, or
/// 2800..6500 K in steps of 10), as UVC devices report them.
std::shared_ptr<FakeV4l2> webcam_with_controls() {
  auto fake = webcam();
  FakeDeviceSpec cam;
  cam.formats = {FakeFormat{V4L2_PIX_FMT_YUYV, {{640, 480}}, {30}}};
  cam.controls = {{V4L2_CID_GAIN, 0, 255, 1, 64},
                  {V4L2_CID_AUTOGAIN, 0, 1, 1, 1},
                  {V4L2_CID_AUTO_WHITE_BALANCE, 0, 1, 1, 1},
                  {V4L2_CID_WHITE_BALANCE_TEMPERATURE, 2800, 6500, 10, 4600}};
  fake->add(cam);  // replaces /dev/video0
  return fake;
}

TEST(V4l2Driver, SetsGainInDeviceUnitsAndWhiteBalanceWithinTheDevicesRanges) {
  auto fake = webcam_with_controls();
  V4l2Driver driver(fake);
  const auto info = driver.probe("/dev/video0");
  ASSERT_TRUE(info) << info.error().message();
  const CameraCapabilities& c = info->capabilities;
  EXPECT_EQ(c.gain_device_units, (ControlRange{0, 255, 1}));
  EXPECT_EQ(c.min_gain_db, 0);  // no unit: not offered in dB
  EXPECT_EQ(c.max_gain_db, 0);
  EXPECT_TRUE(c.auto_white_balance);
  EXPECT_EQ(c.white_balance_k, (ControlRange{2800, 6500, 10}));

  auto camera = std::move(*driver.create(*info));
  ASSERT_TRUE(camera->open());
  // Unset: the device keeps its own settings; nothing is written.
  ASSERT_TRUE(camera->configure(config_of(640, 480, PixelFormat::mono8)));
  EXPECT_EQ(fake->controls_of("/dev/video0").count(V4L2_CID_GAIN), 0u);
  EXPECT_EQ(fake->controls_of("/dev/video0").count(V4L2_CID_AUTO_WHITE_BALANCE), 0u);

  CameraConfig set = config_of(640, 480, PixelFormat::mono8);
  set.gain_device_units = 100;
  set.white_balance = WhiteBalance{false, 4000};
  auto configured = camera->configure(set);
  ASSERT_TRUE(configured) << configured.error().message();
  auto controls = fake->controls_of("/dev/video0");
  EXPECT_EQ(controls.at(V4L2_CID_AUTOGAIN), 0);
  EXPECT_EQ(controls.at(V4L2_CID_GAIN), 100);
  EXPECT_EQ(controls.at(V4L2_CID_AUTO_WHITE_BALANCE), 0);
  EXPECT_EQ(controls.at(V4L2_CID_WHITE_BALANCE_TEMPERATURE), 4000);
  set.white_balance = WhiteBalance{};  // automatic
  ASSERT_TRUE(camera->configure(set));
  EXPECT_EQ(fake->controls_of("/dev/video0").at(V4L2_CID_AUTO_WHITE_BALANCE), 1);

  // Outside the device's ranges: refused before anything is written, naming the range.
  CameraConfig bad = set;
  bad.gain_device_units = 300;
  auto refused = camera->configure(bad);
  ASSERT_FALSE(refused);
  EXPECT_EQ(refused.error().message(),
            "v4l2:/dev/video0: gain_device_units: 300 is outside the control's range [0, 255] "
            "(device units)");
  bad = set;
  bad.white_balance = WhiteBalance{false, 9000};
  refused = camera->configure(bad);
  ASSERT_FALSE(refused);
  EXPECT_EQ(refused.error().message(),
            "v4l2:/dev/video0: white_balance: 9000 K is outside the control's range [2800, "
            "6500] in steps of 10 K");
  bad.white_balance = WhiteBalance{false, 4005};  // between two steps
  EXPECT_FALSE(camera->configure(bad));
  bad = set;
  bad.gain_db = 6;
  refused = camera->configure(bad);
  ASSERT_FALSE(refused);
  EXPECT_EQ(refused.error().message(), "v4l2:/dev/video0: gain_db: 6 is outside [0, 0]");
  EXPECT_EQ(fake->controls_of("/dev/video0").at(V4L2_CID_GAIN), 100);  // as last set

  // A device without these controls says so.
  auto plain = webcam();
  V4l2Driver plain_driver(plain);
  auto other = std::move(*plain_driver.create(*plain_driver.probe("/dev/video0")));
  ASSERT_TRUE(other->open());
  refused = other->configure(set);
  ASSERT_FALSE(refused);
  EXPECT_EQ(refused.error().message(),
            "v4l2:/dev/video0: gain_device_units: the camera has no gain control in device "
            "units (set gain_db instead)");
  CameraConfig wb_only = config_of(640, 480, PixelFormat::mono8);
  wb_only.white_balance = WhiteBalance{false, 5000};
  refused = other->configure(wb_only);
  ASSERT_FALSE(refused);
  EXPECT_EQ(refused.error().message(),
            "v4l2:/dev/video0: white_balance: the camera has no white balance temperature "
            "control");
}

TEST(V4l2Driver, StreamsYuyvAsLumaWithItsSequenceAndTimestamps) {
  auto fake = webcam();
  Streaming s(fake, config_of(320, 240, PixelFormat::mono8));
  const std::int64_t t0 = 5'000'000'000;
  ASSERT_TRUE(fake->emit("/dev/video0",
                         {0, t0, V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC | V4L2_BUF_FLAG_TSTAMP_SRC_SOE,
                          yuyv(320, 240, 10, 90, 200)}));
  // Stamped at the end of the frame: the driver moves it back by the frame period.
  ASSERT_TRUE(fake->emit(
      "/dev/video0",
      {1, t0 + 33'333'333, V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC | V4L2_BUF_FLAG_TSTAMP_SRC_EOF,
       yuyv(320, 240, 20, 90, 200)}));
  ASSERT_TRUE(s.recorder.wait([](const Recorder& r) { return r.frames.size() == 2; }));
  const Recorder::Frame& f = s.recorder.frames[0];
  EXPECT_EQ(f.info.frame_id, 0u);
  EXPECT_EQ(f.info.device_timestamp_ns, t0);
  EXPECT_EQ(f.info.width, 320);
  EXPECT_EQ(f.info.pixel_format, PixelFormat::mono8);
  ASSERT_EQ(f.bytes.size(), 320u * 240u);
  for (int y : {0, 100, 239}) {
    for (int x : {0, 1, 200, 319}) EXPECT_EQ(f.bytes[y * 320 + x], (10 + x + y) & 0xff);
  }
  EXPECT_NEAR(static_cast<double>(s.recorder.frames[1].info.device_timestamp_ns), t0, 1e3);
  EXPECT_EQ(s.recorder.frames[1].bytes[0], 20);
  ASSERT_TRUE(s.camera->stop());
  ASSERT_TRUE(s.camera->close());
  EXPECT_EQ(fake->open_files(), 0);
}

TEST(V4l2Driver, ConvertsYuyvAndMjpegToRgbAndGreyAsTheyAre) {
  {
    auto fake = webcam();
    Streaming s(fake, config_of(320, 240, PixelFormat::rgb8));
    // Y 235 with neutral chroma is white; Y 81, U 90, V 240 is BT.601's red.
    std::vector<std::uint8_t> frame = yuyv(320, 240, 0, 128, 128);
    for (std::size_t i = 0; i < frame.size(); i += 4) {
      const bool red = i >= frame.size() / 2;
      frame[i] = frame[i + 2] = red ? 81 : 235;
      frame[i + 1] = red ? 90 : 128;
      frame[i + 3] = red ? 240 : 128;
    }
    ASSERT_TRUE(fake->emit("/dev/video0", {0, 1, V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC, frame}));
    ASSERT_TRUE(s.recorder.wait([](const Recorder& r) { return !r.frames.empty(); }));
    const auto& rgb = s.recorder.frames[0].bytes;
    EXPECT_EQ(rgb[0], 255);
    EXPECT_EQ(rgb[1], 255);
    EXPECT_EQ(rgb[2], 255);
    const std::size_t last = rgb.size() - 3;
    EXPECT_NEAR(rgb[last], 255, 2);
    EXPECT_NEAR(rgb[last + 1], 0, 2);
    EXPECT_NEAR(rgb[last + 2], 0, 2);
  }
  {
    auto fake = webcam();
    Streaming s(fake, config_of(640, 480, PixelFormat::mono8));
    (void)s.camera->stop();
    // Reconfigured for MJPEG's 1280x720 in grey: a JPEG of a ramp comes back as the ramp.
    ASSERT_TRUE(s.camera->configure(config_of(1280, 720, PixelFormat::mono8)));
    auto big = pool_of(4, 1280 * 720);
    Recorder recorder;
    ASSERT_TRUE(s.camera->start(*big, recorder));
    ASSERT_TRUE(fake->wait_for_queued("/dev/video0", 1s));
    cv::Mat ramp(720, 1280, CV_8UC3);
    for (int y = 0; y < 720; ++y) {
      for (int x = 0; x < 1280; ++x) ramp.at<cv::Vec3b>(y, x) = cv::Vec3b::all((x / 5) & 0xff);
    }
    std::vector<std::uint8_t> jpeg;
    ASSERT_TRUE(cv::imencode(".jpg", ramp, jpeg, {cv::IMWRITE_JPEG_QUALITY, 95}));
    ASSERT_TRUE(fake->emit("/dev/video0", {0, 1, V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC, jpeg}));
    // A damaged one (cut after its headers: libjpeg would fill the rest with grey and only
    // warn): counted as an incomplete frame and said, streaming goes on.
    std::vector<std::uint8_t> damaged(jpeg.begin(), jpeg.begin() + jpeg.size() / 2);
    ASSERT_TRUE(fake->wait_for_queued("/dev/video0", 1s));
    ASSERT_TRUE(fake->emit("/dev/video0", {1, 2, V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC, damaged}));
    // The loss and then the error that says why: wait for both.
    ASSERT_TRUE(recorder.wait([](const Recorder& r) {
      return r.frames.size() == 1 && r.losses.size() == 1 && !r.errors.empty();
    }));
    const auto& grey = recorder.frames[0].bytes;
    for (int x : {0, 300, 1279}) EXPECT_NEAR(grey[360 * 1280 + x], (x / 5) & 0xff, 3) << x;
    EXPECT_EQ(recorder.losses[0].reason, LossReason::incomplete);
    EXPECT_EQ(recorder.losses[0].frame_id, 1u);
    ASSERT_FALSE(recorder.errors.empty());
    EXPECT_NE(recorder.errors[0].message.find("damaged JPEG"), std::string::npos)
        << recorder.errors[0].message;
    EXPECT_FALSE(recorder.errors[0].connection_lost);
    ASSERT_TRUE(s.camera->stop());  // before `big` and `recorder` go
  }
}

TEST(V4l2Driver, SequenceGapsErrorFlagsAndSpuriousWakeupsAreCountedNotFatal) {
  auto fake = webcam();
  Streaming s(fake, config_of(320, 240, PixelFormat::mono8));
  const auto frame = yuyv(320, 240, 0, 128, 128);
  ASSERT_TRUE(fake->emit("/dev/video0", {7, 1, V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC, frame}));
  fake->spurious_wakeup("/dev/video0");
  // Sequence 8 and 9 never came (the queue was empty): a gap of 2 before 10.
  ASSERT_TRUE(fake->emit("/dev/video0", {10, 2, V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC, frame}));
  ASSERT_TRUE(fake->emit("/dev/video0",
                         {11, 3, V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC | V4L2_BUF_FLAG_ERROR, frame}));
  ASSERT_TRUE(fake->emit("/dev/video0", {12, 4, V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC, frame}));
  ASSERT_TRUE(s.recorder.wait([](const Recorder& r) { return r.frames.size() == 3; }));
  std::vector<std::uint64_t> ids;
  for (const auto& f : s.recorder.frames) ids.push_back(f.info.frame_id);
  EXPECT_EQ(ids, (std::vector<std::uint64_t>{7, 10, 12}));
  ASSERT_EQ(s.recorder.losses.size(), 2u);
  EXPECT_EQ(s.recorder.losses[0].count, 2u);
  EXPECT_EQ(s.recorder.losses[0].frame_id, 8u);
  EXPECT_EQ(s.recorder.losses[1].reason, LossReason::incomplete);
  EXPECT_EQ(s.recorder.losses[1].frame_id, 11u);
  EXPECT_TRUE(s.recorder.errors.empty());
  EXPECT_EQ(s.camera->state(), CameraState::streaming);
}

TEST(V4l2Driver, ADeviceUnpluggedMidStreamIsLostThenComesBack) {
  auto fake = webcam();
  Streaming s(fake, config_of(320, 240, PixelFormat::mono8));
  const auto frame = yuyv(320, 240, 0, 128, 128);
  ASSERT_TRUE(fake->emit("/dev/video0", {0, 1, V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC, frame}));
  ASSERT_TRUE(s.recorder.wait([](const Recorder& r) { return r.frames.size() == 1; }));
  fake->unplug("/dev/video0");
  ASSERT_TRUE(s.recorder.wait([](const Recorder& r) { return !r.errors.empty(); }));
  EXPECT_TRUE(s.recorder.errors[0].connection_lost);
  EXPECT_NE(s.recorder.errors[0].message.find("v4l2:/dev/video0: device gone"), std::string::npos)
      << s.recorder.errors[0].message;
  EXPECT_EQ(s.camera->state(), CameraState::disconnected);
  std::this_thread::sleep_for(300ms);  // it keeps trying while the device is away
  EXPECT_EQ(s.recorder.backs, 0);
  fake->replug("/dev/video0");
  ASSERT_TRUE(s.recorder.wait([](const Recorder& r) { return r.backs == 1; }));
  EXPECT_EQ(s.camera->state(), CameraState::streaming);
  ASSERT_TRUE(fake->wait_for_queued("/dev/video0", 1s));
  // Its sequence starts over after the reopen: no gap is reported for it.
  ASSERT_TRUE(fake->emit("/dev/video0", {0, 2, V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC, frame}));
  ASSERT_TRUE(s.recorder.wait([](const Recorder& r) { return r.frames.size() == 2; }));
  EXPECT_TRUE(s.recorder.losses.empty());
  ASSERT_TRUE(s.camera->stop());
  ASSERT_TRUE(s.camera->close());
  EXPECT_EQ(fake->open_files(), 0);
}

// On a machine with a camera: OMNICAP_V4L2_DEVICE=/dev/video0 streams a few real frames.
TEST(V4l2Driver, StreamsFromARealDeviceWhenOneIsNamed) {
  const char* device = std::getenv("OMNICAP_V4L2_DEVICE");
  if (device == nullptr) GTEST_SKIP() << "set OMNICAP_V4L2_DEVICE=/dev/videoN to run on a device";
  V4l2Driver driver;
  auto info = driver.probe(device);
  ASSERT_TRUE(info) << info.error().message();
  auto camera = std::move(*driver.create(*info));
  ASSERT_TRUE(camera->open());
  const CameraCapabilities& c = info->capabilities;
  CameraConfig config = config_of(c.max_width, c.max_height, c.pixel_formats.front());
  config.frame_rate_hz = std::min(30.0, c.max_frame_rate_hz);
  config.exposure_us = std::min(c.max_exposure_us, 1e6 / config.frame_rate_hz / 2);
  auto configured = camera->configure(config);
  ASSERT_TRUE(configured) << configured.error().message();
  auto buffers = pool_of(8, frame_bytes(config));
  Recorder recorder;
  ASSERT_TRUE(camera->start(*buffers, recorder));
  EXPECT_TRUE(recorder.wait([](const Recorder& r) { return r.frames.size() >= 10; }));
  ASSERT_TRUE(camera->stop());
}

}  // namespace
}  // namespace omnicap::drivers::v4l2
