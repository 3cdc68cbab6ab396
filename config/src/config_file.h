#pragma once
// Reading the text of a config file (rig, scene, sim setup), with errors that name the file;
// private to config/src.

#include <unistd.h>

#include <cerrno>
#include <cstddef>
#include <filesystem>
#include <string>
#include <string_view>

#include "omnicap/core/error.h"

namespace omnicap::config::detail {

/// The largest config file read (they are a few KiB; this refuses a wrong path to a video).
inline constexpr std::size_t kMaxConfigFileBytes = 16u << 20;

/// The whole text of the file at `path`. Errors have `where` = the path and say what failed:
/// "cannot open: No such file or directory", "cannot read: is a directory, not a <kind>",
/// "too large for a <kind> (over 16 MiB)". `kind` is "rig file", "scene file", ...
[[nodiscard]] Result<std::string> read_config_file(const std::filesystem::path& path,
                                                   std::string_view kind);

/// Closes a file descriptor on scope exit unless closed before.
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

}  // namespace omnicap::config::detail
