// real_v4l2_system (v4l2_system.h): the POSIX calls themselves.

#include "omnicap/drivers/v4l2/v4l2_system.h"

#include <fcntl.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <filesystem>
#include <string>
#include <system_error>

#include "omnicap/drivers/unique_fd.h"

namespace omnicap::drivers::v4l2 {
namespace {

class RealV4l2System final : public V4l2System {
 public:
  std::vector<std::string> list_devices() override {
    std::vector<std::pair<int, std::string>> found;
    std::error_code ec;
    for (const auto& entry : std::filesystem::directory_iterator("/dev", ec)) {
      const std::string name = entry.path().filename().string();
      if (name.rfind("video", 0) != 0 || name.size() == 5) continue;
      const std::string number = name.substr(5);
      if (!std::all_of(number.begin(), number.end(), [](char c) { return c >= '0' && c <= '9'; })) {
        continue;
      }
      found.emplace_back(std::stoi(number), entry.path().string());
    }
    std::sort(found.begin(), found.end());
    std::vector<std::string> out;
    out.reserve(found.size());
    for (auto& [n, path] : found) out.push_back(std::move(path));
    return out;
  }

  int open_device(const std::string& path) override {
    return ::open(path.c_str(), O_RDWR | O_NONBLOCK | O_CLOEXEC);
  }

  int close_device(int fd) override { return ::close(fd); }

  int xioctl(int fd, unsigned long request, void* arg) override {
    int r = 0;
    do {
      r = ::ioctl(fd, request, arg);
    } while (r == -1 && errno == EINTR);
    return r;
  }

  void* map(int fd, std::size_t length, std::int64_t offset) override {
    void* p =
        ::mmap(nullptr, length, PROT_READ | PROT_WRITE, MAP_SHARED, fd, static_cast<off_t>(offset));
    return p == MAP_FAILED ? nullptr : p;
  }

  int unmap(void* address, std::size_t length) override { return ::munmap(address, length); }

  int wait_readable(int fd, int timeout_ms) override {
    pollfd p{fd, POLLIN, 0};
    int r = 0;
    do {
      r = ::poll(&p, 1, timeout_ms);
    } while (r == -1 && errno == EINTR);
    if (r > 0 && (p.revents & (POLLERR | POLLHUP | POLLNVAL)) != 0 && (p.revents & POLLIN) == 0) {
      errno = ENODEV;  // a device that went away reports an error condition, not input
      return -1;
    }
    return r;
  }

  std::string read_text(const std::string& path, std::size_t max_bytes) override {
    UniqueFd fd(::open(path.c_str(), O_RDONLY | O_CLOEXEC));
    if (!fd) return {};
    std::string text(max_bytes, '\0');
    ssize_t n = 0;
    do {
      n = ::read(fd.get(), text.data(), text.size());
    } while (n == -1 && errno == EINTR);
    fd.reset();
    text.resize(n > 0 ? static_cast<std::size_t>(n) : 0);
    return text;
  }
};

}  // namespace

std::shared_ptr<V4l2System> real_v4l2_system() {
  return std::make_shared<RealV4l2System>();
}

}  // namespace omnicap::drivers::v4l2
