#pragma once
// A scripted V4L2 device for the V4L2 driver's tests: no /dev/video* exists on these machines
// (no kernel modules, no USB), so this plays the kernel's side of the V4L2 API behind
// V4l2System. It answers QUERYCAP, ENUM_FMT / FRAMESIZES / FRAMEINTERVALS, S_FMT, G/S_PARM,
// QUERYCTRL, S_CTRL (exposure and the spec's controls, refusing values out of range), REQBUFS,
// QUERYBUF, mmap, QBUF, DQBUF, STREAMON/OFF and poll the way the kernel's documentation says, and
// the test scripts the rest: emit() is a frame the device captured (written into the first queued
// buffer, as the kernel does; with none queued it is dropped and its sequence number skipped), and
// unplug() / replug() take the device away (every call on its open files then fails with ENODEV)
// and bring it back. read_text() plays sysfs: the USB serial attribute of a device whose spec has
// one. Every call is recorded, so a test can check what the driver asked for.
//
// Threading: a mutex guards everything: the driver's thread and the test's thread call in
// concurrently, as with the kernel.

#include <linux/videodev2.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <cstring>
#include <deque>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include "omnicap/drivers/v4l2/v4l2_system.h"

namespace omnicap::test {

struct FakeFormat {
  unsigned fourcc = V4L2_PIX_FMT_YUYV;
  std::vector<std::pair<int, int>> sizes{{640, 480}};
  std::vector<double> rates_hz{30};
};

/// An integer (or boolean, 0..1) control beyond exposure: V4L2_CID_GAIN, ...
struct FakeControl {
  unsigned id = 0;
  int minimum = 0;
  int maximum = 0;
  int step = 1;
  int default_value = 0;
};

struct FakeDeviceSpec {
  std::string path = "/dev/video0";
  std::string driver = "uvcvideo";
  std::string card = "Fake Webcam";
  std::string bus = "usb-0000:00:14.0-1";
  /// The USB device's serial attribute in sysfs (with its newline), if it has one.
  std::optional<std::string> serial;
  unsigned caps = V4L2_CAP_VIDEO_CAPTURE | V4L2_CAP_STREAMING;
  std::vector<FakeFormat> formats{FakeFormat{}};
  bool timeperframe = true;
  std::optional<std::pair<int, int>> exposure_100us = std::pair{1, 5000};
  std::vector<FakeControl> controls;
};

/// One captured frame, as the test scripts it.
struct FakeFrame {
  std::uint32_t sequence = 0;
  std::int64_t timestamp_ns = 0;
  unsigned flags = V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC | V4L2_BUF_FLAG_TSTAMP_SRC_SOE;
  std::vector<std::uint8_t> data;
};

class FakeV4l2 final : public drivers::v4l2::V4l2System {
 public:
  void add(FakeDeviceSpec spec) {
    std::lock_guard lock(mutex_);
    Device d;
    d.spec = std::move(spec);
    devices_[d.spec.path] = std::move(d);
  }

  /// The device captures `frame`: into its first queued buffer, or dropped when none is queued
  /// (false). Only while streaming.
  bool emit(const std::string& path, const FakeFrame& frame) {
    std::lock_guard lock(mutex_);
    Device& d = devices_.at(path);
    if (!d.streaming || !d.present) return false;
    for (Buffer& b : d.buffers) {
      if (!b.queued) continue;
      b.queued = false;
      const std::size_t n = std::min(frame.data.size(), b.memory.size());
      std::memcpy(b.memory.data(), frame.data.data(), n);
      b.bytesused = static_cast<unsigned>(n);
      b.sequence = frame.sequence;
      b.timestamp_ns = frame.timestamp_ns;
      b.flags = frame.flags;
      d.filled.push_back(static_cast<unsigned>(&b - d.buffers.data()));
      ready_.notify_all();
      return true;
    }
    ++d.dropped;
    return false;
  }

  /// Waits until the driver has queued a buffer to fill (up to `timeout`).
  bool wait_for_queued(const std::string& path, std::chrono::milliseconds timeout) {
    std::unique_lock lock(mutex_);
    return queued_.wait_for(lock, timeout, [&] {
      const Device& d = devices_.at(path);
      return d.streaming && std::any_of(d.buffers.begin(), d.buffers.end(),
                                        [](const Buffer& b) { return b.queued; });
    });
  }

  void unplug(const std::string& path) {
    std::lock_guard lock(mutex_);
    Device& d = devices_.at(path);
    d.present = false;
    d.streaming = false;
    ready_.notify_all();
  }
  void replug(const std::string& path) {
    std::lock_guard lock(mutex_);
    devices_.at(path).present = true;
  }
  /// The next DQBUF on the device fails with EAGAIN once (a spurious wake-up).
  void spurious_wakeup(const std::string& path) {
    std::lock_guard lock(mutex_);
    devices_.at(path).eagain = true;
    ready_.notify_all();
  }

  /// What S_FMT last set: fourcc, width, height.
  [[nodiscard]] std::tuple<unsigned, int, int> format_of(const std::string& path) {
    std::lock_guard lock(mutex_);
    const Device& d = devices_.at(path);
    return {d.fourcc, d.width, d.height};
  }
  [[nodiscard]] std::map<unsigned, int> controls_of(const std::string& path) {
    std::lock_guard lock(mutex_);
    return devices_.at(path).controls;
  }
  [[nodiscard]] double rate_of(const std::string& path) {
    std::lock_guard lock(mutex_);
    return devices_.at(path).rate_hz;
  }
  /// Whether the device streams now, and how many times it started to (VIDIOC_STREAMON): a
  /// script numbers its frames from 0 at each start, as the kernel does.
  [[nodiscard]] bool streaming(const std::string& path) {
    std::lock_guard lock(mutex_);
    const Device& d = devices_.at(path);
    return d.streaming && d.present;
  }
  [[nodiscard]] int streamons(const std::string& path) {
    std::lock_guard lock(mutex_);
    return devices_.at(path).streamons;
  }
  /// Frames emit() dropped for want of a queued buffer.
  [[nodiscard]] int dropped(const std::string& path) {
    std::lock_guard lock(mutex_);
    return devices_.at(path).dropped;
  }
  [[nodiscard]] int open_files() {
    std::lock_guard lock(mutex_);
    return static_cast<int>(fds_.size());
  }

  // ---- V4l2System ----

  std::vector<std::string> list_devices() override {
    std::lock_guard lock(mutex_);
    std::vector<std::string> out;
    for (const auto& [path, d] : devices_) {
      if (d.present) out.push_back(path);
    }
    return out;
  }

  int open_device(const std::string& path) override {
    std::lock_guard lock(mutex_);
    auto it = devices_.find(path);
    if (it == devices_.end() || !it->second.present) {
      errno = ENOENT;
      return -1;
    }
    const int fd = next_fd_++;
    fds_[fd] = path;
    return fd;
  }

  int close_device(int fd) override {
    std::lock_guard lock(mutex_);
    auto it = fds_.find(fd);
    if (it == fds_.end()) {
      errno = EBADF;
      return -1;
    }
    Device& d = devices_.at(it->second);
    if (d.owner == fd) {
      d.streaming = false;
      d.buffers.clear();
      d.filled.clear();
      d.owner = -1;
    }
    fds_.erase(it);
    return 0;
  }

  int xioctl(int fd, unsigned long request, void* arg) override {
    std::lock_guard lock(mutex_);
    Device* d = device_of(fd);
    if (d == nullptr) return -1;
    switch (request) {
      case VIDIOC_QUERYCAP: {
        auto* c = static_cast<v4l2_capability*>(arg);
        *c = {};
        copy(c->driver, sizeof c->driver, d->spec.driver);
        copy(c->card, sizeof c->card, d->spec.card);
        copy(c->bus_info, sizeof c->bus_info, d->spec.bus);
        c->capabilities = d->spec.caps | V4L2_CAP_DEVICE_CAPS;
        c->device_caps = d->spec.caps;
        return 0;
      }
      case VIDIOC_ENUM_FMT: {
        auto* f = static_cast<v4l2_fmtdesc*>(arg);
        if (f->index >= d->spec.formats.size()) return fail_with(EINVAL);
        f->pixelformat = d->spec.formats[f->index].fourcc;
        return 0;
      }
      case VIDIOC_ENUM_FRAMESIZES: {
        auto* s = static_cast<v4l2_frmsizeenum*>(arg);
        const FakeFormat* f = format(*d, s->pixel_format);
        if (f == nullptr || s->index >= f->sizes.size()) return fail_with(EINVAL);
        s->type = V4L2_FRMSIZE_TYPE_DISCRETE;
        s->discrete.width = static_cast<unsigned>(f->sizes[s->index].first);
        s->discrete.height = static_cast<unsigned>(f->sizes[s->index].second);
        return 0;
      }
      case VIDIOC_ENUM_FRAMEINTERVALS: {
        auto* i = static_cast<v4l2_frmivalenum*>(arg);
        const FakeFormat* f = format(*d, i->pixel_format);
        if (f == nullptr || i->index >= f->rates_hz.size()) return fail_with(EINVAL);
        i->type = V4L2_FRMIVAL_TYPE_DISCRETE;
        i->discrete = {1000, static_cast<unsigned>(f->rates_hz[i->index] * 1000)};
        return 0;
      }
      case VIDIOC_S_FMT: {
        if (d->streaming) return fail_with(EBUSY);
        auto* f = static_cast<v4l2_format*>(arg);
        const FakeFormat* offered = format(*d, f->fmt.pix.pixelformat);
        if (offered == nullptr) offered = &d->spec.formats.front();  // the kernel adjusts
        std::pair<int, int> size = offered->sizes.front();
        for (const auto& s : offered->sizes) {
          if (s.first == static_cast<int>(f->fmt.pix.width) &&
              s.second == static_cast<int>(f->fmt.pix.height)) {
            size = s;
          }
        }
        d->fourcc = offered->fourcc;
        d->width = size.first;
        d->height = size.second;
        f->fmt.pix.pixelformat = d->fourcc;
        f->fmt.pix.width = static_cast<unsigned>(d->width);
        f->fmt.pix.height = static_cast<unsigned>(d->height);
        f->fmt.pix.bytesperline = static_cast<unsigned>(d->width * bytes_per_pixel(d->fourcc));
        f->fmt.pix.sizeimage = d->fourcc == V4L2_PIX_FMT_MJPEG
                                   ? static_cast<unsigned>(d->width * d->height * 2)
                                   : f->fmt.pix.bytesperline * f->fmt.pix.height;
        d->sizeimage = f->fmt.pix.sizeimage;
        return 0;
      }
      case VIDIOC_G_PARM:
      case VIDIOC_S_PARM: {
        auto* p = static_cast<v4l2_streamparm*>(arg);
        if (request == VIDIOC_S_PARM && d->spec.timeperframe) {
          d->rate_hz = static_cast<double>(p->parm.capture.timeperframe.denominator) /
                       p->parm.capture.timeperframe.numerator;
        }
        p->parm.capture.capability = d->spec.timeperframe ? V4L2_CAP_TIMEPERFRAME : 0;
        p->parm.capture.timeperframe = {1000, static_cast<unsigned>(d->rate_hz * 1000)};
        return 0;
      }
      case VIDIOC_QUERYCTRL: {
        auto* q = static_cast<v4l2_queryctrl*>(arg);
        const std::optional<FakeControl> c = control(*d, q->id);
        if (!c) return fail_with(EINVAL);
        q->type =
            c->minimum == 0 && c->maximum == 1 ? V4L2_CTRL_TYPE_BOOLEAN : V4L2_CTRL_TYPE_INTEGER;
        q->minimum = c->minimum;
        q->maximum = c->maximum;
        q->step = static_cast<__u32>(c->step);
        q->default_value = c->default_value;
        q->flags = 0;
        return 0;
      }
      case VIDIOC_S_CTRL: {
        // "EINVAL: the control id is invalid"; "ERANGE: the value is out of bounds" (the
        // kernel's VIDIOC_G_CTRL page; drivers may clamp instead, this one refuses).
        auto* v = static_cast<v4l2_control*>(arg);
        const std::optional<FakeControl> c = control(*d, v->id);
        if (!c) return fail_with(EINVAL);
        if (v->value < c->minimum || v->value > c->maximum ||
            (c->step > 1 && (v->value - c->minimum) % c->step != 0)) {
          return fail_with(ERANGE);
        }
        d->controls[v->id] = v->value;
        return 0;
      }
      case VIDIOC_REQBUFS: {
        auto* r = static_cast<v4l2_requestbuffers*>(arg);
        if (r->memory != V4L2_MEMORY_MMAP) return fail_with(EINVAL);
        if (d->streaming) return fail_with(EBUSY);
        d->buffers.assign(r->count, Buffer{});
        for (Buffer& b : d->buffers) b.memory.assign(d->sizeimage, 0);
        d->filled.clear();
        d->owner = r->count > 0 ? fd : -1;
        return 0;
      }
      case VIDIOC_QUERYBUF:
      case VIDIOC_QBUF:
      case VIDIOC_DQBUF:
        return buffer_call(*d, request, *static_cast<v4l2_buffer*>(arg));
      case VIDIOC_STREAMON:
        d->streaming = true;
        ++d->streamons;
        queued_.notify_all();
        return 0;
      case VIDIOC_STREAMOFF:
        d->streaming = false;
        for (Buffer& b : d->buffers) b.queued = false;
        d->filled.clear();
        return 0;
      default:
        return fail_with(ENOTTY);
    }
  }

  void* map(int fd, std::size_t length, std::int64_t offset) override {
    std::lock_guard lock(mutex_);
    Device* d = device_of(fd);
    if (d == nullptr) return nullptr;
    const auto index = static_cast<std::size_t>(offset / kOffsetStep);
    if (index >= d->buffers.size() || length > d->buffers[index].memory.size()) {
      errno = EINVAL;
      return nullptr;
    }
    return d->buffers[index].memory.data();
  }

  int unmap(void*, std::size_t) override { return 0; }

  /// sysfs: /sys/class/video4linux/videoN/device/../serial of a device with a serial.
  std::string read_text(const std::string& path, std::size_t max_bytes) override {
    std::lock_guard lock(mutex_);
    read_paths_.push_back(path);
    const std::string prefix = "/sys/class/video4linux/";
    const std::string suffix = "/device/../serial";
    if (path.rfind(prefix, 0) != 0 || path.size() < prefix.size() + suffix.size() ||
        path.compare(path.size() - suffix.size(), suffix.size(), suffix) != 0) {
      return {};
    }
    const std::string node =
        "/dev/" + path.substr(prefix.size(), path.size() - prefix.size() - suffix.size());
    auto it = devices_.find(node);
    if (it == devices_.end() || !it->second.present || !it->second.spec.serial) return {};
    return it->second.spec.serial->substr(0, max_bytes);
  }
  /// Every path read_text() was asked for.
  [[nodiscard]] std::vector<std::string> read_paths() {
    std::lock_guard lock(mutex_);
    return read_paths_;
  }

  int wait_readable(int fd, int timeout_ms) override {
    std::unique_lock lock(mutex_);
    const bool any = ready_.wait_for(lock, std::chrono::milliseconds(timeout_ms), [&] {
      const Device* d = device_of_quiet(fd);
      return d == nullptr || !d->present || !d->filled.empty() || d->eagain;
    });
    Device* d = device_of(fd);
    if (d == nullptr) return -1;
    return any ? 1 : 0;
  }

 private:
  static constexpr std::int64_t kOffsetStep = 1 << 20;

  struct Buffer {
    std::vector<std::uint8_t> memory;
    bool queued = false;
    unsigned bytesused = 0;
    std::uint32_t sequence = 0;
    std::int64_t timestamp_ns = 0;
    unsigned flags = 0;
  };
  struct Device {
    FakeDeviceSpec spec;
    bool present = true;
    bool streaming = false;
    bool eagain = false;
    int streamons = 0;
    unsigned fourcc = 0;
    int width = 0;
    int height = 0;
    unsigned sizeimage = 0;
    double rate_hz = 30;
    int owner = -1;
    std::vector<Buffer> buffers;
    std::deque<unsigned> filled;
    std::map<unsigned, int> controls;
    int dropped = 0;
  };

  static int fail_with(int e) {
    errno = e;
    return -1;
  }
  static void copy(__u8* out, std::size_t size, const std::string& text) {
    std::memset(out, 0, size);
    std::memcpy(out, text.data(), std::min(size - 1, text.size()));
  }
  static int bytes_per_pixel(unsigned fourcc) {
    switch (fourcc) {
      case V4L2_PIX_FMT_YUYV:
      case V4L2_PIX_FMT_Y16:
        return 2;
      case V4L2_PIX_FMT_RGB24:
        return 3;
      default:
        return 1;
    }
  }
  static const FakeFormat* format(const Device& d, unsigned fourcc) {
    for (const FakeFormat& f : d.spec.formats) {
      if (f.fourcc == fourcc) return &f;
    }
    return nullptr;
  }
  static std::optional<FakeControl> control(const Device& d, unsigned id) {
    if (d.spec.exposure_100us && id == V4L2_CID_EXPOSURE_ABSOLUTE) {
      return FakeControl{id, d.spec.exposure_100us->first, d.spec.exposure_100us->second, 1,
                         d.spec.exposure_100us->first};
    }
    if (d.spec.exposure_100us && id == V4L2_CID_EXPOSURE_AUTO) {
      return FakeControl{id, V4L2_EXPOSURE_AUTO, V4L2_EXPOSURE_APERTURE_PRIORITY, 1,
                         V4L2_EXPOSURE_APERTURE_PRIORITY};
    }
    for (const FakeControl& c : d.spec.controls) {
      if (c.id == id) return c;
    }
    return std::nullopt;
  }
  Device* device_of_quiet(int fd) {
    auto it = fds_.find(fd);
    return it == fds_.end() ? nullptr : &devices_.at(it->second);
  }
  Device* device_of(int fd) {
    Device* d = device_of_quiet(fd);
    if (d == nullptr) {
      errno = EBADF;
      return nullptr;
    }
    if (!d->present) {
      errno = ENODEV;  // the file stays open, the device is gone
      return nullptr;
    }
    return d;
  }

  int buffer_call(Device& d, unsigned long request, v4l2_buffer& b) {
    if (request == VIDIOC_DQBUF) {
      if (d.eagain) {
        d.eagain = false;
        return fail_with(EAGAIN);
      }
      if (d.filled.empty()) return fail_with(EAGAIN);
      const unsigned index = d.filled.front();
      d.filled.pop_front();
      const Buffer& f = d.buffers[index];
      b.index = index;
      b.bytesused = f.bytesused;
      b.sequence = f.sequence;
      b.flags = f.flags;
      b.timestamp.tv_sec = f.timestamp_ns / 1'000'000'000;
      b.timestamp.tv_usec = (f.timestamp_ns % 1'000'000'000) / 1000;
      return 0;
    }
    if (b.index >= d.buffers.size()) return fail_with(EINVAL);
    Buffer& buffer = d.buffers[b.index];
    if (request == VIDIOC_QUERYBUF) {
      b.length = static_cast<unsigned>(buffer.memory.size());
      b.m.offset = static_cast<unsigned>(b.index * kOffsetStep);
      return 0;
    }
    if (buffer.queued) return fail_with(EINVAL);
    buffer.queued = true;
    queued_.notify_all();
    return 0;
  }

  std::mutex mutex_;
  std::condition_variable ready_;
  std::condition_variable queued_;
  std::map<std::string, Device> devices_;
  std::map<int, std::string> fds_;
  std::vector<std::string> read_paths_;
  int next_fd_ = 100;
};

}  // namespace omnicap::test
