// read_config_file (config_file.h).

#include "config_file.h"

#include <fcntl.h>
#include <sys/stat.h>

#include <cstring>

#include <fmt/format.h>

namespace omnicap::config::detail {

Result<std::string> read_config_file(const std::filesystem::path& path, std::string_view kind) {
  const std::string name = path.string();
  Fd fd(::open(path.c_str(), O_RDONLY | O_CLOEXEC));
  if (fd.get() < 0) return fail(name, fmt::format("cannot open: {}", std::strerror(errno)));
  struct stat st {};
  if (::fstat(fd.get(), &st) != 0) {
    return fail(name, fmt::format("cannot read: {}", std::strerror(errno)));
  }
  if (S_ISDIR(st.st_mode))
    return fail(name, fmt::format("cannot read: is a directory, not a {}", kind));
  std::string text;
  char buffer[1 << 16];
  for (;;) {
    const ssize_t n = ::read(fd.get(), buffer, sizeof buffer);
    if (n < 0) {
      if (errno == EINTR) continue;
      return fail(name, fmt::format("cannot read: {}", std::strerror(errno)));
    }
    if (n == 0) break;
    text.append(buffer, static_cast<std::size_t>(n));
    if (text.size() > kMaxConfigFileBytes) {
      return fail(name,
                  fmt::format("too large for a {} (over {} MiB)", kind, kMaxConfigFileBytes >> 20));
    }
  }
  return text;
}

}  // namespace omnicap::config::detail
