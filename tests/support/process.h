#pragma once
// Runs a real program (the omnicap CLI, later the daemon) and captures its stdout, stderr and
// exit code, so tools are tested as a user runs them.

#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <fstream>
#include <functional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace omnicap::test {

struct ProcessResult {
  int exit_code = -1;  // the exit status, or 128 + signal when killed by one
  std::string out;
  std::string err;
};

namespace detail {
inline std::string read_and_remove(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream text;
  text << in.rdbuf();
  ::unlink(path.c_str());
  return text.str();
}
inline std::string temp_file(int& fd) {
  std::string name = (std::getenv("TMPDIR") ? std::getenv("TMPDIR") : "/tmp") +
                     std::string("/omnicap-test-XXXXXX");
  fd = ::mkstemp(name.data());
  if (fd < 0) throw std::runtime_error("mkstemp failed");
  return name;
}
}  // namespace detail

/// Signal to send the program while it runs: `signal` after `after_ms` milliseconds.
struct SignalAfter {
  int signal = SIGINT;
  int after_ms = -1;  // < 0: none
  /// Only if it is still running then (a deadline): a program that ends sooner returns at once.
  bool only_if_running = false;
  /// Polled every 5 ms while the program runs: the signal goes as soon as it says true (with
  /// after_ms as the deadline, after which it goes anyway).
  std::function<bool()> when = {};
};

/// Runs program with args (no shell), stdin from /dev/null; waits for it to end (sending it
/// `send` on the way, if asked).
inline ProcessResult run_process(const std::string& program, const std::vector<std::string>& args,
                                 SignalAfter send = {}) {
  int out_fd = -1, err_fd = -1;
  const std::string out_path = detail::temp_file(out_fd);
  const std::string err_path = detail::temp_file(err_fd);
  std::vector<char*> argv;
  argv.push_back(const_cast<char*>(program.c_str()));
  for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);

  const pid_t pid = ::fork();
  if (pid < 0) throw std::runtime_error("fork failed");
  if (pid == 0) {
    const int null_fd = ::open("/dev/null", O_RDONLY);
    ::dup2(null_fd, 0);
    ::dup2(out_fd, 1);
    ::dup2(err_fd, 2);
    ::execv(program.c_str(), argv.data());
    ::_exit(127);
  }
  ::close(out_fd);
  ::close(err_fd);
  int status = 0;
  if (send.after_ms >= 0 && (send.only_if_running || send.when)) {
    // Polled, so that a program that ends first is not waited for until the deadline.
    bool ended = false;
    for (int waited_ms = 0; waited_ms < send.after_ms; waited_ms += 5) {
      if (::waitpid(pid, &status, WNOHANG) == pid) {
        ended = true;
        break;
      }
      if (send.when && send.when()) break;
      ::usleep(5000);
    }
    if (!ended) {
      ::kill(pid, send.signal);
      ::waitpid(pid, &status, 0);
    }
  } else {
    if (send.after_ms >= 0) {
      ::usleep(static_cast<useconds_t>(send.after_ms) * 1000);
      ::kill(pid, send.signal);
    }
    ::waitpid(pid, &status, 0);
  }
  ProcessResult r;
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  r.out = detail::read_and_remove(out_path);
  r.err = detail::read_and_remove(err_path);
  return r;
}

}  // namespace omnicap::test
