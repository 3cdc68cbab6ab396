// The V4L2 driver (v4l2_driver.h). Calls follow the V4L2 API of the kernel's documentation
// (Documentation/userspace-api/media/v4l: "Streaming I/O (Memory Mapping)", VIDIOC_QUERYCAP,
// VIDIOC_ENUM_FMT, VIDIOC_ENUM_FRAMESIZES, VIDIOC_ENUM_FRAMEINTERVALS, VIDIOC_S_FMT,
// VIDIOC_S_PARM, VIDIOC_QUERYCTRL, VIDIOC_S_CTRL, VIDIOC_REQBUFS, VIDIOC_QUERYBUF,
// VIDIOC_QBUF/DQBUF, VIDIOC_STREAMON/OFF, "Buffers": the timestamp and sequence fields and flags;
// "User Controls": V4L2_CID_GAIN, V4L2_CID_AUTOGAIN, V4L2_CID_AUTO_WHITE_BALANCE,
// V4L2_CID_WHITE_BALANCE_TEMPERATURE; "Camera Control Reference": V4L2_CID_EXPOSURE_*).

#include "omnicap/drivers/v4l2/v4l2_driver.h"

#include <linux/videodev2.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <mutex>
#include <optional>
#include <thread>
#include <utility>

#include <fmt/format.h>

#include "omnicap/drivers/camera_state.h"
#include "omnicap/drivers/unique_fd.h"
#include "v4l2_convert.h"

namespace omnicap::drivers::v4l2 {
namespace {

using Clock = std::chrono::steady_clock;

std::int64_t now_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch())
      .count();
}

std::string errno_text(int e) {
  return std::strerror(e);
}

/// Closes a device node through the V4l2System that opened it.
struct CloseDevice {
  V4l2System* system = nullptr;
  void operator()(int fd) const noexcept { (void)system->close_device(fd); }
};
using DeviceFd = BasicUniqueFd<CloseDevice>;

/// Opens `path` through `system` (an invalid DeviceFd and errno when it cannot).
DeviceFd open_device(V4l2System& system, const std::string& path) {
  return DeviceFd(system.open_device(path), CloseDevice{&system});
}

std::string c_string(const __u8* text, std::size_t size) {
  const auto* begin = reinterpret_cast<const char*>(text);
  return std::string(begin, strnlen(begin, size));
}

// One format the device offers: its largest size and that size's highest frame rate.
struct OfferedFormat {
  unsigned fourcc = 0;
  std::vector<std::pair<int, int>> sizes;
  int max_width = 0;
  int max_height = 0;
  double max_rate_hz = 0;
};

struct Probe {
  CameraInfo info;
  std::vector<OfferedFormat> formats;
  bool timeperframe = false;
  bool exposure_control = false;
  bool autogain = false;  // V4L2_CID_AUTOGAIN: turned off to set the gain by hand
};

// An enabled integer or boolean control of the device, or none.
std::optional<v4l2_queryctrl> query_control(V4l2System& sys, int fd, __u32 id) {
  v4l2_queryctrl q{};
  q.id = id;
  if (sys.xioctl(fd, VIDIOC_QUERYCTRL, &q) != 0 || (q.flags & V4L2_CTRL_FLAG_DISABLED) != 0) {
    return std::nullopt;
  }
  return q;
}

ControlRange range_of(const v4l2_queryctrl& q) {
  return {q.minimum, q.maximum, q.step > 0 ? q.step : 1};
}

double rate_of(const v4l2_fract& interval) {
  return interval.numerator > 0 ? static_cast<double>(interval.denominator) / interval.numerator
                                : 0;
}

// Our pixel formats a device format gives (none: a format the driver does not convert).
void ours_of_device(unsigned fourcc, std::vector<PixelFormat>& out) {
  auto add = [&](PixelFormat f) {
    if (std::find(out.begin(), out.end(), f) == out.end()) out.push_back(f);
  };
  switch (fourcc) {
    case V4L2_PIX_FMT_GREY:
      add(PixelFormat::mono8);
      break;
    case V4L2_PIX_FMT_Y16:
      add(PixelFormat::mono16);
      break;
    case V4L2_PIX_FMT_SRGGB8:
      add(PixelFormat::bayer_rg8);
      break;
    case V4L2_PIX_FMT_RGB24:
      add(PixelFormat::rgb8);
      break;
    case V4L2_PIX_FMT_YUYV:
    case V4L2_PIX_FMT_MJPEG:
      add(PixelFormat::mono8);
      add(PixelFormat::rgb8);
      break;
    default:
      break;
  }
}

std::string offered_text(const std::vector<OfferedFormat>& formats) {
  std::string out;
  for (const OfferedFormat& f : formats) {
    if (!out.empty()) out += ", ";
    out += fmt::format("{} up to {}x{}", fourcc_name(f.fourcc), f.max_width, f.max_height);
  }
  return out.empty() ? "nothing" : out;
}

// The USB serial number of a UVC device, from sysfs: /sys/class/video4linux/videoN/device is
// the USB interface the node belongs to, and its parent the USB device, whose `serial` attribute
// holds the iSerialNumber string descriptor (Documentation/ABI/stable/sysfs-bus-usb). Empty when
// the node is not named videoN, is not on USB, or the device has no serial.
std::string usb_serial(V4l2System& sys, const std::string& path) {
  const std::string node = path.substr(path.find_last_of('/') + 1);
  if (node.size() <= 5 || node.compare(0, 5, "video") != 0 ||
      node.find_first_not_of("0123456789", 5) != std::string::npos) {
    return {};
  }
  std::string s = sys.read_text("/sys/class/video4linux/" + node + "/device/../serial", 256);
  while (!s.empty() && (s.back() == '\n' || s.back() == ' ' || s.back() == '\0')) s.pop_back();
  // A descriptor is printable text; anything else is not a serial to name a camera by.
  for (const char ch : s) {
    if (static_cast<unsigned char>(ch) < 0x20 || static_cast<unsigned char>(ch) > 0x7e) return {};
  }
  return s;
}

Result<Probe> probe_fd(V4l2System& sys, int fd, const std::string& path) {
  v4l2_capability cap{};
  if (sys.xioctl(fd, VIDIOC_QUERYCAP, &cap) != 0) {
    return fail(path, fmt::format("not a V4L2 device (VIDIOC_QUERYCAP: {})", errno_text(errno)));
  }
  const __u32 caps =
      (cap.capabilities & V4L2_CAP_DEVICE_CAPS) != 0 ? cap.device_caps : cap.capabilities;
  if ((caps & V4L2_CAP_VIDEO_CAPTURE) == 0) {
    return fail(path, "not a video capture device (a metadata or output node?)");
  }
  if ((caps & V4L2_CAP_STREAMING) == 0) {
    return fail(path,
                "captures without streaming I/O (read() only), which the driver does not use");
  }
  Probe p;
  p.info.driver = "v4l2";
  p.info.device = path;
  p.info.vendor = c_string(cap.driver, sizeof cap.driver);
  p.info.model = c_string(cap.card, sizeof cap.card);
  p.info.serial = usb_serial(sys, path);
  // No serial (not USB, or a device without one): the bus address, stable per port.
  if (p.info.serial.empty()) p.info.serial = c_string(cap.bus_info, sizeof cap.bus_info);
  CameraCapabilities& c = p.info.capabilities;
  for (__u32 i = 0;; ++i) {
    v4l2_fmtdesc desc{};
    desc.index = i;
    desc.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (sys.xioctl(fd, VIDIOC_ENUM_FMT, &desc) != 0) break;
    std::vector<PixelFormat> ours;
    ours_of_device(desc.pixelformat, ours);
    if (ours.empty()) continue;  // a format we do not convert
    OfferedFormat f;
    f.fourcc = desc.pixelformat;
    for (__u32 k = 0;; ++k) {
      v4l2_frmsizeenum size{};
      size.index = k;
      size.pixel_format = desc.pixelformat;
      if (sys.xioctl(fd, VIDIOC_ENUM_FRAMESIZES, &size) != 0) break;
      if (size.type == V4L2_FRMSIZE_TYPE_DISCRETE) {
        f.sizes.emplace_back(static_cast<int>(size.discrete.width),
                             static_cast<int>(size.discrete.height));
      } else {
        f.sizes.emplace_back(static_cast<int>(size.stepwise.max_width),
                             static_cast<int>(size.stepwise.max_height));
        break;
      }
    }
    for (const auto& [w, h] : f.sizes) {
      if (static_cast<long>(w) * h > static_cast<long>(f.max_width) * f.max_height) {
        f.max_width = w;
        f.max_height = h;
      }
    }
    if (f.sizes.empty()) continue;
    for (__u32 k = 0;; ++k) {
      v4l2_frmivalenum interval{};
      interval.index = k;
      interval.pixel_format = desc.pixelformat;
      interval.width = static_cast<__u32>(f.max_width);
      interval.height = static_cast<__u32>(f.max_height);
      if (sys.xioctl(fd, VIDIOC_ENUM_FRAMEINTERVALS, &interval) != 0) break;
      const double rate = interval.type == V4L2_FRMIVAL_TYPE_DISCRETE
                              ? rate_of(interval.discrete)
                              : rate_of(interval.stepwise.min);
      f.max_rate_hz = std::max(f.max_rate_hz, rate);
      if (interval.type != V4L2_FRMIVAL_TYPE_DISCRETE) break;
    }
    if (f.max_rate_hz == 0) f.max_rate_hz = 30;  // a device that does not say
    for (PixelFormat o : ours) {
      if (std::find(c.pixel_formats.begin(), c.pixel_formats.end(), o) == c.pixel_formats.end()) {
        c.pixel_formats.push_back(o);
      }
    }
    c.max_width = std::max(c.max_width, f.max_width);
    c.max_height = std::max(c.max_height, f.max_height);
    c.max_frame_rate_hz = std::max(c.max_frame_rate_hz, f.max_rate_hz);
    p.formats.push_back(std::move(f));
  }
  if (p.formats.empty()) {
    return fail(path, "offers no format the driver converts (GREY, Y16, SRGGB8, RGB3, YUYV, MJPG)");
  }
  v4l2_streamparm parm{};
  parm.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  p.timeperframe = sys.xioctl(fd, VIDIOC_G_PARM, &parm) == 0 &&
                   (parm.parm.capture.capability & V4L2_CAP_TIMEPERFRAME) != 0;
  if (auto exposure = query_control(sys, fd, V4L2_CID_EXPOSURE_ABSOLUTE)) {  // 100 us units
    p.exposure_control = true;
    c.min_exposure_us = 100.0 * exposure->minimum;
    c.max_exposure_us = 100.0 * exposure->maximum;
  } else {
    c.min_exposure_us = 0;  // the device exposes by itself
    c.max_exposure_us = 1e6;
  }
  // V4L2_CID_GAIN has no unit (UVC leaves it to the vendor: a device's 0..255 may be linear,
  // logarithmic or anything), so it cannot be offered in dB: gain_db is 0 (the device's own
  // setting) and the gain is set in the control's units, CameraConfig::gain_device_units.
  c.min_gain_db = c.max_gain_db = 0;
  if (auto gain = query_control(sys, fd, V4L2_CID_GAIN)) c.gain_device_units = range_of(*gain);
  p.autogain = query_control(sys, fd, V4L2_CID_AUTOGAIN).has_value();
  c.auto_white_balance = query_control(sys, fd, V4L2_CID_AUTO_WHITE_BALANCE).has_value();
  if (auto wb = query_control(sys, fd, V4L2_CID_WHITE_BALANCE_TEMPERATURE)) {
    c.white_balance_k = range_of(*wb);
  }
  c.software_trigger = false;
  c.trigger_lines = 0;
  c.frame_id_cycle = std::uint64_t{1} << 32;  // v4l2_buffer.sequence is 32 bits
  c.shared_clock = true;                      // CLOCK_MONOTONIC stamps
  return p;
}

// ---- the camera ---------------------------------------------------------------------------------

class V4l2Camera final : public Camera {
 public:
  V4l2Camera(std::shared_ptr<V4l2System> system, CameraInfo info)
      : sys_(std::move(system)), info_(std::move(info)), state_("v4l2:" + info_.device) {}
  ~V4l2Camera() override {
    if (state_.state() != CameraState::closed) (void)close();
  }

  [[nodiscard]] const CameraInfo& info() const override { return info_; }
  [[nodiscard]] CameraState state() const override { return state_.state(); }

  Result<void> open() override {
    if (auto ok = state_.check(CameraAction::open); !ok) return tl::unexpected(ok.error());
    auto probed = open_and_probe();
    if (!probed) return tl::unexpected(probed.error());
    return apply(CameraAction::open);
  }

  Result<void> configure(const CameraConfig& config) override {
    if (auto ok = state_.check(CameraAction::configure); !ok) return tl::unexpected(ok.error());
    if (auto ok = check_config(config, info_.capabilities); !ok) {
      const std::string& field = ok.error().where;
      const bool format = field == "width" || field == "height" || field == "pixel_format" ||
                          field == "frame_rate_hz";
      return fail(name() + ": " + field,
                  format ? ok.error().reason + "; the device offers " + offered_text(probe_.formats)
                         : ok.error().reason);
    }
    if (config.trigger.mode != TriggerMode::free_running) {
      return fail(name() + ": trigger.mode", "V4L2 cameras run free: no trigger input");
    }
    auto chosen = choose_format(config);
    if (!chosen) return tl::unexpected(chosen.error());
    config_ = config;
    fourcc_ = *chosen;
    if (auto ok = apply_format(); !ok) return ok;
    return apply(CameraAction::configure);
  }

  Result<void> start(BufferSource& buffers, CameraListener& listener) override {
    if (auto ok = state_.check(CameraAction::start); !ok) return tl::unexpected(ok.error());
    const std::size_t bytes = frame_bytes(config_);
    if (buffers.buffer_bytes() < bytes) {
      return fail(name(), fmt::format("cannot start: its buffers hold {} bytes, a {}x{} {} frame "
                                      "needs {}",
                                      buffers.buffer_bytes(), config_.width, config_.height,
                                      to_string(config_.pixel_format), bytes));
    }
    if (auto ok = start_streaming(); !ok) return ok;
    buffers_ = &buffers;
    listener_ = &listener;
    stop_.store(false);
    if (auto ok = apply(CameraAction::start); !ok) {
      stop_streaming();
      return ok;
    }
    thread_ = std::thread([this] { run(); });
    return {};
  }

  Result<void> trigger(std::uint64_t) override {
    if (auto ok = state_.check(CameraAction::trigger); !ok) return tl::unexpected(ok.error());
    return fail(name(), "cannot trigger: V4L2 cameras have no software trigger (they run free)");
  }

  Result<void> stop() override {
    if (auto ok = state_.check(CameraAction::stop); !ok) return tl::unexpected(ok.error());
    stop_.store(true);
    if (thread_.joinable()) thread_.join();
    stop_streaming();
    return apply(CameraAction::stop);
  }

  Result<void> close() override {
    const CameraState s = state_.state();
    if (s == CameraState::streaming || s == CameraState::disconnected) {
      if (auto ok = stop(); !ok) return ok;
    }
    if (auto ok = apply(CameraAction::close); !ok) return ok;
    fd_.reset();
    return {};
  }

 private:
  struct Mapped {
    void* address = nullptr;
    std::size_t length = 0;
  };

  [[nodiscard]] std::string name() const { return state_.camera(); }

  Result<void> apply(CameraAction action) {
    auto next = state_.apply(action);
    if (!next) return tl::unexpected(next.error());
    return {};
  }

  // Opens the node and reads what it offers. On reconnection (the driver thread) the device is
  // taken to be the same one: what open() found stays, info() being readable from any thread.
  Result<void> open_and_probe(bool reconnecting = false) {
    DeviceFd fd = open_device(*sys_, info_.device);
    if (!fd)
      return fail(name(), fmt::format("cannot open {}: {}", info_.device, errno_text(errno)));
    auto p = probe_fd(*sys_, fd.get(), info_.device);
    if (!p) {
      fd.reset();
      return fail(name(), p.error().reason);
    }
    fd_ = std::move(fd);
    if (!reconnecting) {
      probe_ = std::move(*p);
      info_.capabilities = probe_.info.capabilities;
    }
    return {};
  }

  // The device format that gives config_'s pixel format at its size, best first.
  Result<unsigned> choose_format(const CameraConfig& config) const {
    for (const unsigned fourcc : device_formats_for(config.pixel_format)) {
      for (const OfferedFormat& f : probe_.formats) {
        if (f.fourcc != fourcc) continue;
        for (const auto& [w, h] : f.sizes) {
          if (w == config.width && h == config.height) return fourcc;
        }
      }
    }
    return fail(name() + ": pixel_format",
                fmt::format("{} at {}x{} is not offered; the device offers {}",
                            to_string(config.pixel_format), config.width, config.height,
                            offered_text(probe_.formats)));
  }

  Result<void> apply_format() {
    v4l2_format format{};
    format.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    format.fmt.pix.width = static_cast<__u32>(config_.width);
    format.fmt.pix.height = static_cast<__u32>(config_.height);
    format.fmt.pix.pixelformat = fourcc_;
    format.fmt.pix.field = V4L2_FIELD_NONE;
    if (sys_->xioctl(fd_.get(), VIDIOC_S_FMT, &format) != 0) {
      return fail(name() + ": pixel_format",
                  fmt::format("VIDIOC_S_FMT {} {}x{}: {}", fourcc_name(fourcc_), config_.width,
                              config_.height, errno_text(errno)));
    }
    if (format.fmt.pix.pixelformat != fourcc_ ||
        static_cast<int>(format.fmt.pix.width) != config_.width ||
        static_cast<int>(format.fmt.pix.height) != config_.height) {
      return fail(
          name() + ": pixel_format",
          fmt::format("asked for {} {}x{}, the device gives {} {}x{}", fourcc_name(fourcc_),
                      config_.width, config_.height, fourcc_name(format.fmt.pix.pixelformat),
                      format.fmt.pix.width, format.fmt.pix.height));
    }
    bytes_per_line_ = static_cast<int>(format.fmt.pix.bytesperline);
    if (probe_.timeperframe) {
      v4l2_streamparm parm{};
      parm.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      // 1 / rate as a fraction with a microsecond numerator.
      parm.parm.capture.timeperframe = {
          1000, static_cast<__u32>(std::lround(config_.frame_rate_hz * 1000))};
      if (sys_->xioctl(fd_.get(), VIDIOC_S_PARM, &parm) != 0) {
        return fail(
            name() + ": frame_rate_hz",
            fmt::format("VIDIOC_S_PARM {} fps: {}", config_.frame_rate_hz, errno_text(errno)));
      }
      const double got = rate_of(parm.parm.capture.timeperframe);
      frame_period_ns_ = got > 0 ? static_cast<std::int64_t>(1e9 / got) : 0;
    } else {
      frame_period_ns_ = static_cast<std::int64_t>(1e9 / config_.frame_rate_hz);
    }
    if (probe_.exposure_control) {
      v4l2_control manual{V4L2_CID_EXPOSURE_AUTO, V4L2_EXPOSURE_MANUAL};
      v4l2_control value{V4L2_CID_EXPOSURE_ABSOLUTE,
                         static_cast<__s32>(std::lround(config_.exposure_us / 100))};
      if (sys_->xioctl(fd_.get(), VIDIOC_S_CTRL, &manual) != 0 ||
          sys_->xioctl(fd_.get(), VIDIOC_S_CTRL, &value) != 0) {
        return fail(name() + ": exposure_us", fmt::format("{} us: VIDIOC_S_CTRL: {}",
                                                          config_.exposure_us, errno_text(errno)));
      }
    }
    return apply_controls();
  }

  // Sets control `id` (named `control`) for config field `field`; an error names the device,
  // the control, the value and the range the device gave.
  Result<void> set_control(__u32 id, std::string_view control, __s32 value,
                           std::string_view field) {
    v4l2_control c{id, value};
    if (sys_->xioctl(fd_.get(), VIDIOC_S_CTRL, &c) == 0) return {};
    const int e = errno;
    std::string range;
    if (auto q = query_control(*sys_, fd_.get(), id)) {
      range = fmt::format(" (the control takes {}..{})", q->minimum, q->maximum);
    }
    return fail(name() + ": " + std::string(field),
                fmt::format("VIDIOC_S_CTRL {} {}: {}{}", control, value, errno_text(e), range));
  }

  // Gain in device units and white balance, as configured (unset: left as the device has them).
  Result<void> apply_controls() {
    if (config_.gain_device_units) {
      if (probe_.autogain) {
        if (auto ok = set_control(V4L2_CID_AUTOGAIN, "V4L2_CID_AUTOGAIN", 0, "gain_device_units");
            !ok) {
          return ok;
        }
      }
      if (auto ok = set_control(V4L2_CID_GAIN, "V4L2_CID_GAIN", *config_.gain_device_units,
                                "gain_device_units");
          !ok) {
        return ok;
      }
    }
    if (config_.white_balance) {
      const WhiteBalance& wb = *config_.white_balance;
      const bool has_auto = info_.capabilities.auto_white_balance;
      if (has_auto || wb.automatic) {
        if (auto ok = set_control(V4L2_CID_AUTO_WHITE_BALANCE, "V4L2_CID_AUTO_WHITE_BALANCE",
                                  wb.automatic ? 1 : 0, "white_balance");
            !ok) {
          return ok;
        }
      }
      // The temperature after auto is off: while it is on the control is inactive.
      if (!wb.automatic) {
        if (auto ok = set_control(V4L2_CID_WHITE_BALANCE_TEMPERATURE,
                                  "V4L2_CID_WHITE_BALANCE_TEMPERATURE", wb.temperature_k,
                                  "white_balance");
            !ok) {
          return ok;
        }
      }
    }
    return {};
  }

  Result<void> start_streaming() {
    v4l2_requestbuffers request{};
    request.count = kKernelBuffers;
    request.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    request.memory = V4L2_MEMORY_MMAP;
    if (sys_->xioctl(fd_.get(), VIDIOC_REQBUFS, &request) != 0 || request.count < 2) {
      return fail(name(), fmt::format("cannot get streaming buffers (VIDIOC_REQBUFS: {})",
                                      request.count < 2 ? "fewer than 2" : errno_text(errno)));
    }
    mapped_.assign(request.count, Mapped{});
    for (__u32 i = 0; i < request.count; ++i) {
      v4l2_buffer b{};
      b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      b.memory = V4L2_MEMORY_MMAP;
      b.index = i;
      if (sys_->xioctl(fd_.get(), VIDIOC_QUERYBUF, &b) != 0) {
        stop_streaming();
        return fail(name(), fmt::format("VIDIOC_QUERYBUF {}: {}", i, errno_text(errno)));
      }
      void* address = sys_->map(fd_.get(), b.length, b.m.offset);
      if (address == nullptr) {
        stop_streaming();
        return fail(name(), fmt::format("cannot map buffer {}: {}", i, errno_text(errno)));
      }
      mapped_[i] = {address, b.length};
      if (sys_->xioctl(fd_.get(), VIDIOC_QBUF, &b) != 0) {
        stop_streaming();
        return fail(name(), fmt::format("VIDIOC_QBUF {}: {}", i, errno_text(errno)));
      }
    }
    int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (sys_->xioctl(fd_.get(), VIDIOC_STREAMON, &type) != 0) {
      stop_streaming();
      return fail(name(), fmt::format("VIDIOC_STREAMON: {}", errno_text(errno)));
    }
    has_sequence_ = false;
    return {};
  }

  void stop_streaming() {
    if (fd_) {
      int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      (void)sys_->xioctl(fd_.get(), VIDIOC_STREAMOFF, &type);
    }
    for (const Mapped& m : mapped_) {
      if (m.address != nullptr) sys_->unmap(m.address, m.length);
    }
    mapped_.clear();
    if (fd_) {
      v4l2_requestbuffers none{};
      none.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      none.memory = V4L2_MEMORY_MMAP;
      (void)sys_->xioctl(fd_.get(), VIDIOC_REQBUFS, &none);
    }
  }

  // ---- the driver thread ----

  void run() noexcept {
    while (!stop_.load()) {
      const int ready = sys_->wait_readable(fd_.get(), 100);
      if (ready < 0) {
        if (errno == ENODEV || errno == ENXIO || errno == EIO) {
          lost(errno);
          if (!reconnect()) return;
          continue;
        }
        listener_->on_error({false, fmt::format("{}: poll: {}", name(), errno_text(errno))});
        continue;
      }
      if (ready == 0) continue;
      v4l2_buffer b{};
      b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      b.memory = V4L2_MEMORY_MMAP;
      if (sys_->xioctl(fd_.get(), VIDIOC_DQBUF, &b) != 0) {
        const int e = errno;
        if (e == EAGAIN) continue;
        if (e == ENODEV || e == ENXIO || e == EIO) {
          lost(e);
          if (!reconnect()) return;
          continue;
        }
        listener_->on_error({false, fmt::format("{}: VIDIOC_DQBUF: {}", name(), errno_text(e))});
        continue;
      }
      deliver(b);
      if (sys_->xioctl(fd_.get(), VIDIOC_QBUF, &b) != 0 && errno != ENODEV) {
        listener_->on_error(
            {false, fmt::format("{}: VIDIOC_QBUF {}: {}", name(), b.index, errno_text(errno))});
      }
    }
  }

  // One dequeued kernel buffer: its losses, then the frame converted into a pool buffer.
  void deliver(const v4l2_buffer& b) {
    const std::uint64_t sequence = b.sequence;
    if (has_sequence_ && sequence > last_sequence_ + 1) {
      // Frames the kernel or the device dropped (the queue was empty when they came).
      listener_->on_lost({static_cast<std::uint32_t>(sequence - last_sequence_ - 1),
                          LossReason::other, last_sequence_ + 1});
    }
    has_sequence_ = true;
    last_sequence_ = sequence;
    if ((b.flags & V4L2_BUF_FLAG_ERROR) != 0) {
      listener_->on_lost({1, LossReason::incomplete, sequence});
      return;
    }
    if (b.index >= mapped_.size()) return;
    FrameBuffer lease = buffers_->acquire(frame_bytes(config_));
    if (!lease) {
      listener_->on_lost({1, LossReason::no_buffer, sequence});
      return;
    }
    const Mapped& m = mapped_[b.index];
    const DeviceFrame frame{
        fourcc_, config_.width, config_.height, bytes_per_line_,
        std::span<const std::byte>(static_cast<const std::byte*>(m.address),
                                   std::min<std::size_t>(b.bytesused, m.length))};
    const std::string why = convert_frame(frame, config_.pixel_format, lease.data());
    if (!why.empty()) {
      listener_->on_lost({1, LossReason::incomplete, sequence});
      listener_->on_error({false, fmt::format("{}: frame {}: {}", name(), sequence, why)});
      return;
    }
    FrameInfo info;
    info.frame_id = sequence;
    const std::int64_t host = now_ns();
    const std::int64_t stamp = static_cast<std::int64_t>(b.timestamp.tv_sec) * 1'000'000'000 +
                               static_cast<std::int64_t>(b.timestamp.tv_usec) * 1000;
    if ((b.flags & V4L2_BUF_FLAG_TIMESTAMP_MASK) == V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC) {
      const bool at_end = (b.flags & V4L2_BUF_FLAG_TSTAMP_SRC_MASK) == V4L2_BUF_FLAG_TSTAMP_SRC_EOF;
      info.device_timestamp_ns = at_end ? stamp - frame_period_ns_ : stamp;
    } else {
      info.device_timestamp_ns = host;  // a stamp of unknown source: the host's, at dequeue
    }
    info.host_timestamp_ns = host;
    info.width = config_.width;
    info.height = config_.height;
    info.stride = config_.width * static_cast<int>(bytes_per_pixel(config_.pixel_format));
    info.pixel_format = config_.pixel_format;
    info.bytes_used = frame_bytes(config_);
    listener_->on_frame(std::move(lease), info);
  }

  void lost(int e) {
    stop_streaming();
    fd_.reset();
    (void)state_.apply(CameraAction::lose_connection);
    listener_->on_error({true, fmt::format("{}: device gone ({})", name(), errno_text(e))});
  }

  // Reopens the node every 200 ms until it answers and streams again (true), or stop() (false).
  bool reconnect() {
    while (!stop_.load()) {
      std::this_thread::sleep_for(std::chrono::milliseconds(200));
      if (stop_.load()) return false;
      if (!open_and_probe(true)) continue;
      if (!apply_format() || !start_streaming()) {
        stop_streaming();
        fd_.reset();
        continue;
      }
      (void)state_.apply(CameraAction::reconnect);
      listener_->on_back();
      return true;
    }
    return false;
  }

  std::shared_ptr<V4l2System> sys_;
  CameraInfo info_;
  CameraStateMachine state_;
  Probe probe_;
  DeviceFd fd_;  // after sys_, which closes it
  CameraConfig config_;
  unsigned fourcc_ = 0;
  int bytes_per_line_ = 0;
  std::int64_t frame_period_ns_ = 0;
  std::vector<Mapped> mapped_;
  BufferSource* buffers_ = nullptr;
  CameraListener* listener_ = nullptr;
  std::atomic<bool> stop_{false};
  std::thread thread_;
  bool has_sequence_ = false;
  std::uint64_t last_sequence_ = 0;
};

}  // namespace

// ---- the driver ---------------------------------------------------------------------------------

std::vector<unsigned> device_formats_for(PixelFormat format) {
  switch (format) {
    case PixelFormat::mono8:
      return {V4L2_PIX_FMT_GREY, V4L2_PIX_FMT_YUYV, V4L2_PIX_FMT_MJPEG};
    case PixelFormat::mono16:
      return {V4L2_PIX_FMT_Y16};
    case PixelFormat::rgb8:
      return {V4L2_PIX_FMT_RGB24, V4L2_PIX_FMT_YUYV, V4L2_PIX_FMT_MJPEG};
    case PixelFormat::bayer_rg8:
      return {V4L2_PIX_FMT_SRGGB8};
  }
  return {};
}

std::string fourcc_name(unsigned fourcc) {
  std::string s;
  for (int i = 0; i < 4; ++i) {
    const char c = static_cast<char>((fourcc >> (8 * i)) & 0xff);
    s += c == ' ' || (c >= '0' && c <= '9') || (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z')
             ? c
             : '?';
  }
  while (!s.empty() && s.back() == ' ') s.pop_back();
  return s;
}

V4l2Driver::V4l2Driver(std::shared_ptr<V4l2System> system) : system_(std::move(system)) {}

Result<CameraInfo> V4l2Driver::probe(const std::string& path) {
  DeviceFd fd = open_device(*system_, path);
  if (!fd) return fail(path, fmt::format("cannot open: {}", errno_text(errno)));
  auto p = probe_fd(*system_, fd.get(), path);
  fd.reset();
  if (!p) return tl::unexpected(p.error());
  return p->info;
}

Result<std::vector<CameraInfo>> V4l2Driver::discover() {
  std::vector<CameraInfo> out;
  for (const std::string& path : system_->list_devices()) {
    auto info = probe(path);
    if (info) out.push_back(std::move(*info));
  }
  return out;
}

Result<std::unique_ptr<Camera>> V4l2Driver::create(const CameraInfo& info) {
  if (info.driver != "v4l2") {
    return fail(info.device, fmt::format("a {} camera, not a V4L2 one", info.driver));
  }
  return std::unique_ptr<Camera>(std::make_unique<V4l2Camera>(system_, info));
}

}  // namespace omnicap::drivers::v4l2
