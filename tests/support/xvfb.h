#pragma once
// A real X server for window tests: Xvfb (with Mesa's llvmpipe behind GLX), started on a free
// display it picks itself (-displayfd) and stopped with the test.

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <string>

namespace omnicap::test {

/// Under the ASan build, no leak check of the processes the test starts from now on (its
/// windows): Mesa's driver keeps allocations until exit and is unloaded before LeakSanitizer
/// looks, so its leaks come from "<unknown module>" and no suppression can name them (seen: 112
/// bytes in 2 blocks, now and then, in any window's process). Every other ASan and UBSan check
/// stays on, processes started before (a daemon) keep theirs, and the renderer's code is
/// leak-checked by its own tests.
inline void no_leak_check_of_windows() {
  const char* asan = std::getenv("ASAN_OPTIONS");
  const std::string options = std::string(asan != nullptr ? asan : "") + ":detect_leaks=0";
  ::setenv("ASAN_OPTIONS", options.c_str(), 1);
}

class XvfbServer {
 public:
  /// Starts Xvfb with one screen of width x height x 24; display() is empty if it did not start
  /// within 10 s (error() says why).
  explicit XvfbServer(int width = 1600, int height = 1000) {
    int fds[2];
    if (::pipe(fds) != 0) {
      error_ = "pipe failed";
      return;
    }
    pid_ = ::fork();
    if (pid_ == 0) {
      ::close(fds[0]);
      const std::string fd = std::to_string(fds[1]);
      const std::string screen = std::to_string(width) + "x" + std::to_string(height) + "x24";
      const int null = ::open("/dev/null", O_WRONLY);
      ::dup2(null, STDERR_FILENO);  // Xvfb's start-up chatter
      ::execlp("Xvfb", "Xvfb", "-displayfd", fd.c_str(), "-screen", "0", screen.c_str(),
               "-nolisten", "tcp", static_cast<char*>(nullptr));
      ::_exit(127);
    }
    ::close(fds[1]);
    std::string number;
    pollfd p{fds[0], POLLIN, 0};
    while (::poll(&p, 1, 10000) > 0) {
      char c = 0;
      if (::read(fds[0], &c, 1) != 1 || c == '\n') break;
      number += c;
    }
    ::close(fds[0]);
    if (number.empty()) {
      error_ = "Xvfb did not report a display within 10 s (is the package xvfb installed?)";
      return;
    }
    display_ = ":" + number;
  }
  ~XvfbServer() {
    if (pid_ > 0) {
      ::kill(pid_, SIGTERM);
      int status = 0;
      ::waitpid(pid_, &status, 0);
    }
  }
  XvfbServer(const XvfbServer&) = delete;
  XvfbServer& operator=(const XvfbServer&) = delete;

  /// The windows the test opens from now on go to this server (DISPLAY; no Wayland), without a
  /// leak check of their processes (no_leak_check_of_windows).
  void open_windows_here() const {
    ::setenv("DISPLAY", display_.c_str(), 1);
    ::unsetenv("WAYLAND_DISPLAY");
    no_leak_check_of_windows();
  }

  [[nodiscard]] const std::string& display() const { return display_; }
  [[nodiscard]] const std::string& error() const { return error_; }

 private:
  pid_t pid_ = -1;
  std::string display_;
  std::string error_;
};

}  // namespace omnicap::test
