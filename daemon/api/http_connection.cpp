// The control API's connection loop (http_connection.h).

#include "http_connection.h"

#include <netdb.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <limits>
#include <optional>
#include <string>
#include <string_view>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

namespace omnicap::daemon {
namespace {

using Clock = std::chrono::steady_clock;

/// The whole request (line, headers, body) must arrive within this of its first byte: a
/// deadline, not a timeout that restarts with every byte that trickles in.
constexpr auto kRequestDeadline = std::chrono::seconds(5);
/// The whole response must be taken within this of its first byte.
constexpr auto kResponseDeadline = std::chrono::seconds(30);
/// How long a connection may sit without a request (before its first, between kept-alive ones).
constexpr auto kIdleWait = std::chrono::seconds(2);
constexpr std::size_t kKeepAliveRequests = 20;
/// How often a read or write blocked on a client looks whether the server stops.
constexpr auto kPollSlice = std::chrono::milliseconds(50);
/// The request line and headers, together: httplib bounds a header line only after reading it
/// whole, and the number of lines not at all.
constexpr std::size_t kHeadBytes = 64 * 1024;
/// After refusing a request whose body was not read, how long the body is read and dropped
/// before closing, so that the refusal is not lost to a reset.
constexpr auto kLinger = std::chrono::milliseconds(500);

/// Whether `line` (a header line with its CRLF) is a Range header httplib should not see: it
/// answers several ranges with the content once per range (2500 ranges of a 180 KB panorama:
/// 450 MB), and parses Range with a std::regex over the whole value, whose recursion takes stack
/// (and so memory, once per worker) by the length of the value. Only one short range is let
/// through; without the header the whole content is sent once (200), as RFC 9110 14.2 allows.
bool unwanted_range(std::string_view line) {
  constexpr std::string_view name = "range:";
  if (line.size() < name.size()) return false;
  for (std::size_t i = 0; i < name.size(); ++i) {
    if (std::tolower(static_cast<unsigned char>(line[i])) != name[i]) return false;
  }
  return line.find(',') != std::string_view::npos || line.size() > 64;
}

}  // namespace

/// One client connection's socket, read and written with deadlines and byte budgets. It
/// replaces httplib's SocketStream, whose read timeout restarts with each read. A request's
/// head is read whole first (up to kHeadBytes) and filtered (unwanted_range) before httplib
/// parses it.
class ConnectionStream final : public httplib::Stream {
 public:
  ConnectionStream(int fd, const std::atomic<int>& listening) : fd_(fd), listening_(listening) {}

  /// A request begins: its deadline; its head is read (and filtered) at the first read.
  void begin_request() {
    read_deadline_ = Clock::now() + kRequestDeadline;
    write_deadline_.reset();
    wrote_ = false;
    budget_ = std::numeric_limits<std::size_t>::max();
    head_ready_ = false;
    timed_out_ = over_budget_ = false;
    in_.erase(0, pos_);  // what came after the last request (pipelined) stays
    pos_ = 0;
  }
  /// The head was read (pre-routing): the body may take this many bytes, no more.
  void limit_body(std::size_t bytes) { budget_ = bytes; }
  /// Waits until a byte can be read, up to `deadline` (false: timed out, closed, or stopping).
  bool wait_readable(Clock::time_point deadline) {
    return pos_ < in_.size() || wait(POLLIN, deadline);
  }
  [[nodiscard]] bool timed_out() const { return timed_out_; }
  [[nodiscard]] bool wrote() const { return wrote_; }
  [[nodiscard]] bool over_budget() const { return over_budget_; }
  [[nodiscard]] bool stopping() const { return listening_.load() == INVALID_SOCKET; }

  bool is_readable() const override { return pos_ < in_.size() || poll_now(POLLIN); }
  bool is_writable() const override { return poll_now(POLLOUT); }

  ssize_t read(char* ptr, std::size_t size) override {
    if (!head_ready_ && !collect_head()) return -1;
    if (pos_ == in_.size()) {
      in_.clear();
      pos_ = 0;
      if (budget_ == 0) {
        over_budget_ = true;
        return -1;
      }
      const ssize_t n = fill();
      if (n <= 0) return n;
    }
    const std::size_t n = std::min({size, in_.size() - pos_, budget_});
    if (n == 0) {
      over_budget_ = true;
      return -1;
    }
    std::memcpy(ptr, in_.data() + pos_, n);
    pos_ += n;
    budget_ -= n;
    return static_cast<ssize_t>(n);
  }

  ssize_t write(const char* ptr, std::size_t size) override {
    if (!write_deadline_) write_deadline_ = Clock::now() + kResponseDeadline;
    wrote_ = true;
    for (;;) {
      if (!wait(POLLOUT, *write_deadline_)) return -1;
      const ssize_t n = ::send(fd_, ptr, size, MSG_NOSIGNAL | MSG_DONTWAIT);
      if (n >= 0 || (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)) return n;
    }
  }

  void get_remote_ip_and_port(std::string& ip, int& port) const override {
    address(::getpeername, ip, port);
  }
  void get_local_ip_and_port(std::string& ip, int& port) const override {
    address(::getsockname, ip, port);
  }
  int socket() const override { return fd_; }

 private:
  bool poll_now(short events) const {
    pollfd p{fd_, events, 0};
    return ::poll(&p, 1, 0) > 0;
  }
  /// Polls in slices of kPollSlice until `events`, the deadline, or the server stopping.
  bool wait(short events, Clock::time_point deadline) {
    for (;;) {
      if (stopping()) return false;
      const auto now = Clock::now();
      if (now >= deadline) {
        timed_out_ = true;
        return false;
      }
      const auto slice = std::min<Clock::duration>(kPollSlice, deadline - now);
      pollfd p{fd_, events, 0};
      const int r = ::poll(
          &p, 1, static_cast<int>(std::chrono::ceil<std::chrono::milliseconds>(slice).count()));
      if (r > 0) return true;  // ready, or an error/hang-up that the recv or send reports
      if (r < 0 && errno != EINTR) return false;
    }
  }
  template <typename F>
  void address(F get, std::string& ip, int& port) const {
    sockaddr_storage addr{};
    socklen_t len = sizeof(addr);
    ip.clear();
    port = -1;
    if (get(fd_, reinterpret_cast<sockaddr*>(&addr), &len) != 0) return;
    char host[NI_MAXHOST];
    char serv[NI_MAXSERV];
    if (::getnameinfo(reinterpret_cast<sockaddr*>(&addr), len, host, sizeof(host), serv,
                      sizeof(serv), NI_NUMERICHOST | NI_NUMERICSERV) == 0) {
      ip = host;
      port = std::atoi(serv);
    }
  }

  /// Appends what the socket has, waiting up to the request's deadline: the bytes read, 0 at
  /// the end of the stream, -1 for a timeout, a stop or an error.
  ssize_t fill() {
    if (!wait(POLLIN, read_deadline_)) return -1;
    char buf[4096];
    const ssize_t n = ::recv(fd_, buf, sizeof(buf), MSG_DONTWAIT);
    if (n > 0) in_.append(buf, static_cast<std::size_t>(n));
    return n;
  }
  /// Reads until the head's blank line (over kHeadBytes: over budget) and drops the Range
  /// headers httplib should not parse. A head cut short by the client is passed on as it is.
  bool collect_head() {
    head_ready_ = true;
    std::size_t end = 0;
    for (;;) {
      end = in_.find("\r\n\r\n", pos_);
      if (end != std::string::npos) break;
      if (in_.size() - pos_ > kHeadBytes) {
        over_budget_ = true;
        return false;
      }
      const ssize_t n = fill();
      if (n < 0) return false;
      if (n == 0) return true;
    }
    end += 4;
    if (end - pos_ > kHeadBytes) {
      over_budget_ = true;
      return false;
    }
    std::string head;
    for (std::size_t at = pos_; at < end;) {
      const std::size_t eol = in_.find("\r\n", at) + 2;
      const std::string_view line(in_.data() + at, eol - at);
      if (!unwanted_range(line)) head.append(line);
      at = eol;
    }
    in_.replace(pos_, end - pos_, head);
    return true;
  }

  int fd_;
  const std::atomic<int>& listening_;
  std::string in_;  // read from the socket, delivered from pos_ on
  std::size_t pos_ = 0;
  Clock::time_point read_deadline_;
  std::optional<Clock::time_point> write_deadline_;
  std::size_t budget_ = 0;  // what the request may still take (its body's length, once known)
  bool head_ready_ = false;
  bool wrote_ = false;  // something of this request's response was written
  bool timed_out_ = false;
  bool over_budget_ = false;
};

namespace {

thread_local Connection* t_connection = nullptr;

/// A JSON error (408 or 431) written straight to the connection, for requests httplib never
/// parsed.
void write_error(ConnectionStream& strm, int status, const std::string& message) {
  const std::string body = nlohmann::json{{"error", message}, {"status", status}}.dump() + "\n";
  const std::string reply = fmt::format(
      "HTTP/1.1 {} {}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: "
      "close\r\n\r\n{}",
      status, status == 408 ? "Request Timeout" : "Request Header Fields Too Large", body.size(),
      body);
  for (std::size_t sent = 0; sent < reply.size();) {
    const ssize_t n = strm.write(reply.data() + sent, reply.size() - sent);
    if (n <= 0) return;
    sent += static_cast<std::size_t>(n);
  }
}

}  // namespace

std::string deadline_message() {
  return fmt::format("the request did not arrive whole within {} s",
                     std::chrono::seconds(kRequestDeadline).count());
}

std::string head_message() {
  return fmt::format("the request line and headers exceed {} bytes", kHeadBytes);
}

Connection* Connection::current() {
  return t_connection;
}

void Connection::limit_body(std::size_t bytes) {
  stream_->limit_body(bytes);
}

bool Connection::timed_out() const {
  return stream_->timed_out();
}

bool Connection::over_budget() const {
  return stream_->over_budget();
}

bool HttpServer::widen_backlog() {
  return ::listen(svr_sock_.load(), kListenBacklog) == 0;
}

bool HttpServer::process_and_close_socket(int sock) {
  ConnectionStream strm(sock, svr_sock_);
  Connection conn(strm);
  t_connection = &conn;
  bool ok = true;
  for (std::size_t left = kKeepAliveRequests; left > 0 && !strm.stopping(); --left) {
    if (!strm.wait_readable(Clock::now() + kIdleWait)) break;
    strm.begin_request();
    bool closed = false;
    ok = process_request(strm, left == 1, closed, nullptr);
    if (!ok || closed || conn.closing() || strm.timed_out() || strm.over_budget()) break;
  }
  // A request cut off by its deadline or budget before httplib had its request line gets its
  // answer here (httplib answers nothing then); either way its rest is left unread.
  if (strm.timed_out() || strm.over_budget()) {
    conn.close_after_response();
    if (!strm.wrote() && !strm.stopping()) {
      write_error(strm, strm.timed_out() ? 408 : 431,
                  strm.timed_out() ? deadline_message() : head_message());
    }
  }
  if (conn.closing() && !strm.stopping()) {
    // Read and drop what the client still sends for a while, then close: closing with its
    // body unread would reset the connection and could lose the refusal on the way.
    ::shutdown(sock, SHUT_WR);
    const auto until = Clock::now() + kLinger;
    char sink[4096];
    strm.begin_request();
    while (strm.wait_readable(until) && strm.read(sink, sizeof(sink)) > 0) {
    }
  }
  t_connection = nullptr;
  ::shutdown(sock, SHUT_RDWR);
  ::close(sock);
  return ok;
}

}  // namespace omnicap::daemon
