#pragma once
// Owning a file descriptor: closed exactly once, when its owner goes or is reset, on every path
// out of a function. UniqueFd closes with close(2) (sockets, sysfs files); BasicUniqueFd takes
// another closer where the descriptor came from elsewhere (the V4L2 driver's V4l2System, which
// the tests replace with a scripted fake).
//
// Threading: one owner at a time, like std::unique_ptr; the closer is called on the thread that
// resets or destroys it.

#include <unistd.h>

#include <utility>

namespace omnicap::drivers {

/// close(2); its result is not looked at (the descriptor is gone either way).
struct PosixClose {
  void operator()(int fd) const noexcept { (void)::close(fd); }
};

/// A move-only owner of `fd` (>= 0; -1 owns nothing) that calls `Close{}(fd)` once.
template <typename Close>
class BasicUniqueFd {
 public:
  BasicUniqueFd() = default;
  explicit BasicUniqueFd(int fd, Close close = Close{}) noexcept
      : fd_(fd), close_(std::move(close)) {}
  ~BasicUniqueFd() { reset(); }

  BasicUniqueFd(BasicUniqueFd&& other) noexcept
      : fd_(other.release()), close_(std::move(other.close_)) {}
  BasicUniqueFd& operator=(BasicUniqueFd&& other) noexcept {
    if (this != &other) {
      reset();
      fd_ = other.release();
      close_ = std::move(other.close_);
    }
    return *this;
  }
  BasicUniqueFd(const BasicUniqueFd&) = delete;
  BasicUniqueFd& operator=(const BasicUniqueFd&) = delete;

  /// The descriptor (-1 when none), still owned.
  [[nodiscard]] int get() const noexcept { return fd_; }
  [[nodiscard]] explicit operator bool() const noexcept { return fd_ >= 0; }

  /// Closes the descriptor held, if any; owns nothing afterwards.
  void reset() noexcept {
    if (fd_ >= 0) close_(fd_);
    fd_ = -1;
  }

  /// Gives the descriptor up without closing it.
  [[nodiscard]] int release() noexcept { return std::exchange(fd_, -1); }

 private:
  int fd_ = -1;
  [[no_unique_address]] Close close_{};
};

using UniqueFd = BasicUniqueFd<PosixClose>;

}  // namespace omnicap::drivers
