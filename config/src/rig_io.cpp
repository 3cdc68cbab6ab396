// Reading and atomically writing rig files (POSIX).

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <string>

#include <fmt/format.h>

#include "config_file.h"
#include "omnicap/config/rig.h"

namespace omnicap::config {
namespace {

using detail::Fd;

std::string errno_text(int error) {
  return std::strerror(error);
}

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
  auto text = detail::read_config_file(path, "rig file");
  if (!text) return tl::unexpected(text.error());
  return parse_rig(*text, path.string());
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
