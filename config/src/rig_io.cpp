// Reading and atomically writing rig files (POSIX).

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <string>

#include <fmt/format.h>

#include "omnicap/config/rig.h"

namespace omnicap::config {
namespace {

constexpr std::size_t kMaxRigFileBytes = 16u << 20;

std::string errno_text(int error) {
  return std::strerror(error);
}

/// Closes a file descriptor on scope exit unless released.
class Fd {
 public:
  explicit Fd(int fd) : fd_(fd) {}
  Fd(const Fd&) = delete;
  Fd& operator=(const Fd&) = delete;
  ~Fd() {
    if (fd_ >= 0) ::close(fd_);
  }
  [[nodiscard]] int get() const { return fd_; }
  /// Closes now; returns 0 or the errno of close().
  int close() {
    const int fd = fd_;
    fd_ = -1;
    return ::close(fd) == 0 ? 0 : errno;
  }

 private:
  int fd_;
};

int write_all(int fd, std::string_view data) {
  while (!data.empty()) {
    const ssize_t n = ::write(fd, data.data(), data.size());
    if (n < 0) {
      if (errno == EINTR) continue;
      return errno;
    }
    data.remove_prefix(static_cast<std::size_t>(n));
  }
  return 0;
}

}  // namespace

Result<Rig> load_rig_file(const std::filesystem::path& path) {
  const std::string name = path.string();
  Fd fd(::open(path.c_str(), O_RDONLY | O_CLOEXEC));
  if (fd.get() < 0) return fail(name, "cannot open: " + errno_text(errno));
  struct stat st {};
  if (::fstat(fd.get(), &st) != 0) return fail(name, "cannot read: " + errno_text(errno));
  if (S_ISDIR(st.st_mode)) return fail(name, "cannot read: is a directory, not a rig file");
  std::string text;
  char buffer[1 << 16];
  for (;;) {
    const ssize_t n = ::read(fd.get(), buffer, sizeof buffer);
    if (n < 0) {
      if (errno == EINTR) continue;
      return fail(name, "cannot read: " + errno_text(errno));
    }
    if (n == 0) break;
    text.append(buffer, static_cast<std::size_t>(n));
    if (text.size() > kMaxRigFileBytes) {
      return fail(name,
                  fmt::format("too large for a rig file (over {} MiB)", kMaxRigFileBytes >> 20));
    }
  }
  return parse_rig(text, name);
}

Result<void> save_rig_file(const Rig& rig, const std::filesystem::path& path) {
  const std::string name = path.string();
  if (auto valid = validate_rig(rig, name); !valid) return valid;
  if (!path.has_filename()) return fail(name, "not a file name");
  const std::string text = rig_to_yaml(rig);

  const std::filesystem::path dir = path.has_parent_path() ? path.parent_path() : ".";
  static std::atomic<unsigned> counter{0};
  std::filesystem::path temp;
  int fd_value = -1;
  for (int attempt = 0; attempt < 100 && fd_value < 0; ++attempt) {
    temp = dir / fmt::format(".{}.tmp-{}-{}", path.filename().string(), ::getpid(),
                             counter.fetch_add(1, std::memory_order_relaxed));
    fd_value = ::open(temp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
    if (fd_value < 0 && errno != EEXIST) break;
  }
  if (fd_value < 0) {
    return fail(name, fmt::format("cannot create a temporary file in '{}': {}", dir.string(),
                                  errno_text(errno)));
  }
  Fd fd(fd_value);
  const auto abandon = [&](std::string reason) {
    ::unlink(temp.c_str());
    return fail(name, std::move(reason));
  };
  if (const int e = write_all(fd.get(), text); e != 0) {
    return abandon(fmt::format("cannot write '{}': {}", temp.string(), errno_text(e)));
  }
  if (::fsync(fd.get()) != 0) {
    return abandon(fmt::format("cannot flush '{}' to disk: {}", temp.string(), errno_text(errno)));
  }
  if (const int e = fd.close(); e != 0) {
    return abandon(fmt::format("cannot close '{}': {}", temp.string(), errno_text(e)));
  }
  if (::rename(temp.c_str(), path.c_str()) != 0) {
    return abandon(fmt::format("cannot rename '{}' to it: {}", temp.string(), errno_text(errno)));
  }
  // Make the rename itself durable; the new file is complete either way, so failures are ignored.
  if (const int dir_fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC); dir_fd >= 0) {
    (void)::fsync(dir_fd);
    ::close(dir_fd);
  }
  return {};
}

}  // namespace omnicap::config
