#pragma once
// The system calls of the V4L2 driver, behind one interface: the driver runs on the kernel
// through real_v4l2_system(), and its tests run it against a scripted fake device
// (tests/support/fake_v4l2.h), since no /dev/video* exists on the build machines. The calls
// mirror POSIX: a failure returns -1 (mmap: nullptr) and leaves the reason in errno; read_text
// reads sysfs (the USB serial number).
//
// Threading: the real system is stateless (any thread). A camera makes its calls from its control
// thread and, while streaming, from its driver thread, never both at once on one fd.

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace omnicap::drivers::v4l2 {

class V4l2System {
 public:
  virtual ~V4l2System() = default;
  /// The video device nodes present now (/dev/video0, /dev/video1, ...), in number order.
  [[nodiscard]] virtual std::vector<std::string> list_devices() = 0;
  /// open(2) of a device node, read-write and non-blocking: a file descriptor, or -1.
  [[nodiscard]] virtual int open_device(const std::string& path) = 0;
  virtual int close_device(int fd) = 0;
  /// ioctl(2), retried on EINTR.
  [[nodiscard]] virtual int xioctl(int fd, unsigned long request, void* arg) = 0;
  /// mmap(2) of a driver buffer (PROT_READ | PROT_WRITE, MAP_SHARED): its address, or nullptr.
  [[nodiscard]] virtual void* map(int fd, std::size_t length, std::int64_t offset) = 0;
  virtual int unmap(void* address, std::size_t length) = 0;
  /// poll(2) for input on fd: > 0 ready, 0 timed out, -1 error (errno; ENODEV when unplugged).
  [[nodiscard]] virtual int wait_readable(int fd, int timeout_ms) = 0;
  /// The text of a small file (a sysfs attribute such as a USB device's serial), at most
  /// `max_bytes`; empty when it cannot be read.
  [[nodiscard]] virtual std::string read_text(const std::string& path,
                                              std::size_t max_bytes = 4096) = 0;
};

/// The kernel's V4L2.
[[nodiscard]] std::shared_ptr<V4l2System> real_v4l2_system();

}  // namespace omnicap::drivers::v4l2
