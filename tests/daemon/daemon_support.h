#pragma once
// Running the real omnicapd in tests: the process in the background (its log in a file), a
// unixgram socket playing systemd's NOTIFY_SOCKET, and raw HTTP/1.1 over a TCP socket (our own
// few lines, so the server is checked by something other than its own library).

#include <arpa/inet.h>
#include <fcntl.h>
#include <ifaddrs.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cctype>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "omnicap/config/rig.h"
#include "support/cli.h"
#include "support/small_rig.h"
#include "support/wait.h"

namespace omnicap::test {

using Clock = std::chrono::steady_clock;

/// Polls `done` every 20 ms until it holds or `timeout` passes; whether it held (wait_until's
/// poll for the daemon tests, whose conditions ask the daemon over HTTP).
inline bool eventually(const std::function<bool()>& done, std::chrono::milliseconds timeout) {
  return wait_until(done, timeout, std::chrono::milliseconds(20));
}

/// systemd's end of the notify protocol: a bound unixgram socket; every datagram kept in order.
class NotifySocket {
 public:
  explicit NotifySocket(const std::filesystem::path& path) : path_(path.string()) {
    fd_ = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    sockaddr_un addr{};
    addr.sun_family = AF_UNIX;
    std::strncpy(addr.sun_path, path_.c_str(), sizeof(addr.sun_path) - 1);
    if (::bind(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0) {
      throw std::runtime_error("bind " + path_ + ": " + std::strerror(errno));
    }
  }
  ~NotifySocket() {
    ::close(fd_);
    ::unlink(path_.c_str());
  }
  NotifySocket(const NotifySocket&) = delete;
  NotifySocket& operator=(const NotifySocket&) = delete;

  [[nodiscard]] const std::string& path() const { return path_; }

  /// Waits up to `timeout` for a datagram with the line `line` (taking all that come); whether
  /// one came (now or before).
  bool wait_for(const std::string& line, std::chrono::milliseconds timeout) {
    const auto until = Clock::now() + timeout;
    while (true) {
      if (index_of(line)) return true;
      const auto left =
          std::chrono::duration_cast<std::chrono::milliseconds>(until - Clock::now()).count();
      if (left <= 0) return false;
      pollfd p{fd_, POLLIN, 0};
      if (::poll(&p, 1, static_cast<int>(left)) > 0) {
        char buf[4096];
        const ssize_t n = ::recv(fd_, buf, sizeof(buf), 0);
        if (n > 0) messages.emplace_back(buf, static_cast<std::size_t>(n));
      }
    }
  }
  /// The index of the first datagram holding `line`, if any.
  [[nodiscard]] std::optional<std::size_t> index_of(const std::string& line,
                                                    std::size_t from = 0) const {
    for (std::size_t i = from; i < messages.size(); ++i) {
      std::istringstream lines(messages[i]);
      for (std::string l; std::getline(lines, l);) {
        if (l == line) return i;
      }
    }
    return std::nullopt;
  }

  std::vector<std::string> messages;

 private:
  std::string path_;
  int fd_ = -1;
};

/// The omnicapd the tests run: this build's, or the one OMNICAP_TEST_DAEMON names
/// (scripts/test-tsan runs these tests against a ThreadSanitizer build of the daemon, the tests
/// being its clients).
inline const char* daemon_path() {
  const char* other = std::getenv("OMNICAP_TEST_DAEMON");
  return other != nullptr && *other != '\0' ? other : OMNICAP_DAEMON_PATH;
}

/// omnicapd running in the background; killed (SIGKILL) if the test did not end it.
class DaemonProcess {
 public:
  DaemonProcess(const std::vector<std::string>& args, const std::vector<std::string>& env = {}) {
    int fd = -1;
    log_path_ = detail::temp_file(fd);
    std::vector<std::string> all_env;
    for (char** e = environ; *e != nullptr; ++e) {
      const std::string s = *e;
      if (s.rfind("NOTIFY_SOCKET=", 0) != 0 && s.rfind("WATCHDOG_", 0) != 0) all_env.push_back(s);
    }
    for (const auto& e : env) all_env.push_back(e);
    std::vector<char*> argv{const_cast<char*>(daemon_path())};
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    std::vector<char*> envp;
    for (auto& e : all_env) envp.push_back(e.data());
    envp.push_back(nullptr);
    pid_ = ::fork();
    if (pid_ == 0) {
      const int null_fd = ::open("/dev/null", O_RDONLY);
      ::dup2(null_fd, 0);
      ::dup2(fd, 1);
      ::dup2(fd, 2);
      ::execve(daemon_path(), argv.data(), envp.data());
      ::_exit(127);
    }
    ::close(fd);
  }
  ~DaemonProcess() {
    if (pid_ > 0 && !exit_code_) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, nullptr, 0);
    }
    ::unlink(log_path_.c_str());
  }
  DaemonProcess(const DaemonProcess&) = delete;
  DaemonProcess& operator=(const DaemonProcess&) = delete;

  [[nodiscard]] std::string log() const {
    std::ifstream in(log_path_);
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
  }
  /// The API's port, from the log line "api: listening on http://HOST:PORT" (0 if it did not
  /// come within the timeout).
  int port(std::chrono::milliseconds timeout = std::chrono::seconds(20)) {
    // Parsed by hand, not with std::regex: GCC 12 warns inside <regex> at -O1 (the ASan build).
    auto parse = [](const std::string& text) {
      const std::string mark = "api: listening on http://";
      const std::size_t at = text.find(mark);
      if (at == std::string::npos) return 0;
      const std::size_t colon = text.find(':', at + mark.size());
      if (colon == std::string::npos) return 0;
      int port = 0;
      for (std::size_t i = colon + 1;
           i < text.size() && std::isdigit(static_cast<unsigned char>(text[i])); ++i) {
        port = port * 10 + (text[i] - '0');
      }
      return port;
    };
    std::string text;
    eventually(
        [&] {
          text = log();
          return parse(text) != 0 || exited();
        },
        timeout);
    return parse(text);
  }
  [[nodiscard]] std::string api() { return "http://127.0.0.1:" + std::to_string(port()); }
  void signal(int s) const { ::kill(pid_, s); }
  /// Whether it has exited (reaps it).
  bool exited() {
    if (exit_code_) return true;
    int status = 0;
    if (::waitpid(pid_, &status, WNOHANG) == pid_) {
      exit_code_ = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    }
    return exit_code_.has_value();
  }
  /// The exit code, waiting up to `timeout` (-1: still running).
  int wait(std::chrono::milliseconds timeout) {
    eventually([&] { return exited(); }, timeout);
    return exit_code_.value_or(-1);
  }
  [[nodiscard]] pid_t pid() const { return pid_; }

 private:
  pid_t pid_ = -1;
  std::string log_path_;
  std::optional<int> exit_code_;
};

struct HttpReply {
  int status = 0;  // 0: no reply
  std::string headers;
  std::string body;
  [[nodiscard]] nlohmann::json json() const { return nlohmann::json::parse(body, nullptr, false); }
};

/// The value of header `name` in `r` ("" if absent).
inline std::string header(const HttpReply& r, const std::string& name) {
  const std::string key = "\r\n" + name + ": ";
  const std::size_t at = r.headers.find(key);
  if (at == std::string::npos) return "";
  const std::size_t from = at + key.size();
  return r.headers.substr(from, r.headers.find("\r\n", from) - from);
}

/// A connected TCP socket to host:port, or -1.
inline int connect_to(const std::string& host, int port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<std::uint16_t>(port));
  ::inet_pton(AF_INET, host.c_str(), &addr.sin_addr);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0) {
    ::close(fd);
    return -1;
  }
  timeval tv{10, 0};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
  return fd;
}

/// Reads the whole reply of a Connection: close request from fd and closes it.
inline HttpReply read_reply(int fd) {
  std::string raw;
  char buf[65536];
  for (ssize_t n; (n = ::recv(fd, buf, sizeof(buf), 0)) > 0;)
    raw.append(buf, static_cast<std::size_t>(n));
  ::close(fd);
  HttpReply r;
  const auto end = raw.find("\r\n\r\n");
  if (raw.rfind("HTTP/1.1 ", 0) != 0 || end == std::string::npos) return r;
  r.status = std::stoi(raw.substr(9, 3));
  r.headers = raw.substr(0, end);
  r.body = raw.substr(end + 4);
  return r;
}

/// One request (Connection: close) and its reply.
inline HttpReply http(int port, const std::string& method, const std::string& path,
                      const std::string& body = "", const std::string& extra_headers = "",
                      const std::string& host = "127.0.0.1") {
  const int fd = connect_to(host, port);
  if (fd < 0) return {};
  std::string req = method + " " + path + " HTTP/1.1\r\nHost: " + host +
                    "\r\nConnection: close\r\n" + extra_headers;
  if (method == "POST") {
    req +=
        "Content-Type: application/json\r\nContent-Length: " + std::to_string(body.size()) + "\r\n";
  }
  req += "\r\n" + body;
  std::size_t sent = 0;
  while (sent < req.size()) {
    const ssize_t n = ::send(fd, req.data() + sent, req.size() - sent, MSG_NOSIGNAL);
    if (n <= 0) break;  // the server may refuse a huge body before reading it all
    sent += static_cast<std::size_t>(n);
  }
  return read_reply(fd);
}

/// A small sim rig (n cameras of size px, 80 degrees each) written to dir/rig.yaml.
inline std::string small_rig_file(const TempDir& dir, int n = 8, int size = 64) {
  const auto path = dir.path() / "rig.yaml";
  if (!config::save_rig_file(small_rig(n, size), path)) throw std::runtime_error("rig file");
  return path.string();
}

/// A non-loopback IPv4 address of this host, or "" (for the tests of remote clients).
inline std::string outside_address() {
  ifaddrs* list = nullptr;
  if (::getifaddrs(&list) != 0) return "";
  std::string found;
  for (ifaddrs* a = list; a != nullptr && found.empty(); a = a->ifa_next) {
    if (a->ifa_addr == nullptr || a->ifa_addr->sa_family != AF_INET) continue;
    char text[INET_ADDRSTRLEN];
    ::inet_ntop(AF_INET, &reinterpret_cast<sockaddr_in*>(a->ifa_addr)->sin_addr, text,
                sizeof(text));
    if (std::string(text).rfind("127.", 0) != 0) found = text;
  }
  ::freeifaddrs(list);
  return found;
}

/// `omnicap status --json` against the daemon's API, parsed (null when it failed).
inline nlohmann::json status_of(const std::string& api) {
  const auto r = omnicap({"status", "--json", "--api", api});
  if (r.exit_code != 0) return nullptr;
  return nlohmann::json::parse(r.out, nullptr, false);
}

}  // namespace omnicap::test
