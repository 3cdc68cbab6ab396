// The control API over cpp-httplib (api_server.h).

#include "omnicap/daemon/api_server.h"

#include <httplib.h>
#include <netdb.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cerrno>
#include <chrono>
#include <cstdint>
#include <cstring>
#include <limits>
#include <optional>
#include <string>
#include <string_view>
#include <thread>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

namespace omnicap::daemon {
namespace {

using json = nlohmann::json;

using Clock = std::chrono::steady_clock;

/// Worker threads serving requests: more than the slow clients a local user is likely to open,
/// so that /status finds one while they hold theirs (each for kRequestDeadline at most).
constexpr std::size_t kWorkers = 64;
/// /sets/latest.tar requests that may wait at once (each holds a worker while it waits): the
/// rest of the workers stay free for /status and the others.
constexpr int kSetWaiters = 4;
/// httplib listens with a backlog of 5 (CPPHTTPLIB_LISTEN_BACKLOG, compiled into Debian's
/// library): a burst of connections beyond it waits for SYN retries (1 s, 3 s, 7 s...).
constexpr int kListenBacklog = 1024;
/// The whole request (line, headers, body) must arrive within this of its first byte: a
/// deadline, not a timeout that restarts with every byte that trickles in.
constexpr auto kRequestDeadline = std::chrono::seconds(5);
/// The whole response must be taken within this of its first byte.
constexpr auto kResponseDeadline = std::chrono::seconds(30);
/// How long a connection may sit without a request (before its first, between kept-alive ones).
constexpr auto kIdleWait = std::chrono::seconds(2);
constexpr std::size_t kKeepAliveRequests = 20;
/// Longer paths are refused (414) before any std::regex sees them (httplib matches the routes'
/// patterns with std::regex, whose recursion takes stack by the length of the text).
constexpr std::size_t kMaxPath = 1024;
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

/// What the handlers of a request on this worker thread tell its connection.
struct Connection {
  ConnectionStream* stream = nullptr;
  bool close = false;  // a refusal left the body unread: close after the response
};
thread_local Connection* t_connection = nullptr;

std::string deadline_message() {
  return fmt::format("the request did not arrive whole within {} s",
                     std::chrono::seconds(kRequestDeadline).count());
}
std::string head_message() {
  return fmt::format("the request line and headers exceed {} bytes", kHeadBytes);
}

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

/// httplib's Server with our own connection loop: httplib 0.11 lets a subclass replace
/// process_and_close_socket (virtual) and call process_request (protected) with any Stream.
class HttpServer final : public httplib::Server {
 public:
  /// Listens again with a longer backlog (Linux updates the backlog of a listening socket).
  bool widen_backlog() { return ::listen(svr_sock_.load(), kListenBacklog) == 0; }

 private:
  bool process_and_close_socket(int sock) override {
    ConnectionStream strm(sock, svr_sock_);
    Connection conn;
    conn.stream = &strm;
    t_connection = &conn;
    bool ok = true;
    for (std::size_t left = kKeepAliveRequests; left > 0 && !strm.stopping(); --left) {
      if (!strm.wait_readable(Clock::now() + kIdleWait)) break;
      strm.begin_request();
      bool closed = false;
      ok = process_request(strm, left == 1, closed, nullptr);
      if (!ok || closed || conn.close || strm.timed_out() || strm.over_budget()) break;
    }
    // A request cut off by its deadline or budget before httplib had its request line gets its
    // answer here (httplib answers nothing then); either way its rest is left unread.
    if (strm.timed_out() || strm.over_budget()) {
      conn.close = true;
      if (!strm.wrote() && !strm.stopping()) {
        write_error(strm, strm.timed_out() ? 408 : 431,
                    strm.timed_out() ? deadline_message() : head_message());
      }
    }
    if (conn.close && !strm.stopping()) {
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
};

/// The methods each path takes, for 405 and Allow (the handlers are registered in routes()).
/// A `*` segment stands for any one non-empty segment. Plain segment matching, not std::regex:
/// GCC 12 at -O1 with the sanitizers warns falsely inside <regex> (maybe-uninitialized).
struct Route {
  std::string_view path;
  std::string_view method;
};
constexpr Route kRoutes[] = {
    {"/status", "GET"},
    {"/metrics", "GET"},
    {"/record/start", "POST"},
    {"/record/stop", "POST"},
    {"/cameras/*/features", "POST"},
    {"/sets/latest.tar", "GET"},
    {"/snapshot.png", "GET"},
    {"/snapshot.jpg", "GET"},
};

bool path_matches(std::string_view pattern, std::string_view path) {
  while (!pattern.empty() && !path.empty()) {
    const std::size_t p_end = std::min(pattern.find('/', 1), pattern.size());
    const std::size_t s_end = std::min(path.find('/', 1), path.size());
    const std::string_view p_seg = pattern.substr(0, p_end), s_seg = path.substr(0, s_end);
    if (p_seg == "/*" ? s_seg.size() < 2 || s_seg[0] != '/' : p_seg != s_seg) return false;
    pattern.remove_prefix(p_end);
    path.remove_prefix(s_end);
  }
  return pattern.empty() && path.empty();
}

void send_json(httplib::Response& res, int status, const json& body) {
  res.status = status;
  res.set_content(body.dump() + "\n", "application/json");
}

void send_error(httplib::Response& res, int status, const std::string& message) {
  send_json(res, status, json{{"error", message}, {"status", status}});
}

template <typename T>
void send_result(httplib::Response& res, const ApiResult<T>& r) {
  if (r) {
    send_json(res, 200, *r);
  } else {
    send_error(res, r.error().status, r.error().message);
  }
}

/// The body as a JSON object, or a 400 already sent.
std::optional<json> object_body(const httplib::Request& req, httplib::Response& res) {
  json body = json::parse(req.body, nullptr, /*allow_exceptions=*/false);
  if (body.is_discarded()) {
    send_error(res, 400, "the body is not valid JSON");
    return std::nullopt;
  }
  if (!body.is_object()) {
    send_error(res, 400, "the body must be a JSON object");
    return std::nullopt;
  }
  return body;
}

/// A string field of the body (a number or bool is taken as its text for feature values).
std::optional<std::string> text_field(const json& body, const std::string& name, bool scalars,
                                      httplib::Response& res) {
  const auto it = body.find(name);
  if (it == body.end()) {
    send_error(res, 400, fmt::format("the body has no \"{}\"", name));
    return std::nullopt;
  }
  if (it->is_string()) return it->get<std::string>();
  if (scalars && (it->is_number() || it->is_boolean())) return it->dump();
  send_error(res, 400, fmt::format("\"{}\" must be a string", name));
  return std::nullopt;
}

/// A query parameter as an unsigned number in [0, max], or a 400 already sent (absent: none).
std::optional<std::optional<std::uint64_t>> number_param(const httplib::Request& req,
                                                         const std::string& name, std::uint64_t max,
                                                         const char* what, httplib::Response& res) {
  if (!req.has_param(name.c_str())) return std::optional<std::uint64_t>{};
  const std::string text = req.get_param_value(name.c_str());
  std::uint64_t value = 0;
  bool ok = !text.empty() && text.size() <= 20;
  for (const char c : text) {
    if (c < '0' || c > '9') ok = false;
  }
  if (ok) {
    try {
      value = std::stoull(text);
    } catch (const std::exception&) {
      ok = false;
    }
  }
  if (!ok || value > max) {
    send_error(res, 400,
               fmt::format("{}={}: must be {} (0 to {})", name, text.substr(0, 40), what, max));
    return std::nullopt;
  }
  return std::optional<std::uint64_t>{value};
}

bool loopback(const std::string& addr) {
  return addr.rfind("127.", 0) == 0 || addr == "::1" || addr.rfind("::ffff:127.", 0) == 0;
}

/// Compares in time independent of where the texts differ (a token must not leak by timing).
bool same_secret(const std::string& a, const std::string& b) {
  unsigned diff = a.size() == b.size() ? 0 : 1;
  for (std::size_t i = 0; i < a.size(); ++i) {
    diff |= static_cast<unsigned>(a[i] ^ (i < b.size() ? b[i] : 0));
  }
  return diff == 0;
}

}  // namespace

ApiServer::ApiServer(Daemon& daemon, config::DaemonApi api)
    : daemon_(daemon),
      api_(std::move(api)),
      server_(std::make_unique<HttpServer>()),
      token_(api_.token),
      loopback_without_token_(api_.loopback_without_token) {}

ApiServer::~ApiServer() {
  stop();
}

Result<std::unique_ptr<ApiServer>> ApiServer::create(Daemon& daemon, const config::DaemonApi& api) {
  std::unique_ptr<ApiServer> s(new ApiServer(daemon, api));
  auto& srv = static_cast<HttpServer&>(*s->server_);
  srv.new_task_queue = [] { return new httplib::ThreadPool(kWorkers); };
  srv.set_payload_max_length(api.max_body_bytes);
  s->routes();
  const std::string host = api.address.host == "localhost" ? "127.0.0.1" : api.address.host;
  if (api.address.port == 0) {
    s->port_ = srv.bind_to_any_port(host);
    if (s->port_ < 0) return fail("api.address " + api.address.text(), "cannot bind any port");
  } else {
    if (!srv.bind_to_port(host, api.address.port)) {
      return fail("api.address " + api.address.text(),
                  "cannot bind (in use by another program, or not an address of this host)");
    }
    s->port_ = api.address.port;
  }
  if (!srv.widen_backlog()) {
    spdlog::warn("api: cannot widen the listen backlog to {}: {}", kListenBacklog,
                 std::strerror(errno));
  }
  return s;
}

void ApiServer::start() {
  thread_ = std::thread([this] {
    if (!server_->listen_after_bind()) spdlog::error("api: the server stopped with an error");
    listen_ended_.store(true);
  });
}

void ApiServer::stop() {
  if (!thread_.joinable()) return;
  // httplib's stop() does nothing until listen_after_bind has begun (is_running), after which
  // the listener would accept forever: a SIGTERM right after start-up must wait for that.
  while (!server_->is_running() && !listen_ended_.load())
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  server_->stop();
  thread_.join();
}

void ApiServer::set_auth(std::string token, bool loopback_without_token) {
  std::lock_guard<std::mutex> lock(token_mutex_);
  token_ = std::move(token);
  loopback_without_token_ = loopback_without_token;
}

bool ApiServer::authorized(const std::string& remote, const std::string& authorization) const {
  std::lock_guard<std::mutex> lock(token_mutex_);
  if (token_.empty()) return loopback(remote);  // remote clients always need one (config check)
  if (loopback_without_token_ && loopback(remote)) return true;
  const std::string prefix = "Bearer ";
  return authorization.rfind(prefix, 0) == 0 &&
         same_secret(authorization.substr(prefix.size()), token_);
}

void ApiServer::routes() {
  httplib::Server& srv = *server_;
  srv.set_pre_routing_handler([this](const httplib::Request& req, httplib::Response& res) {
    Connection* conn = t_connection;
    // Whatever is answered here leaves the body unread: the connection closes after it.
    const auto refuse = [&](int status, const std::string& message) {
      if (conn != nullptr) conn->close = true;
      send_error(res, status, message);
      return httplib::Server::HandlerResponse::Handled;
    };
    if (!loopback(req.remote_addr) && !api_.allow_remote) {
      return refuse(403, "remote clients are refused (api.allow_remote is off)");
    }
    if (!authorized(req.remote_addr, req.get_header_value("Authorization"))) {
      res.set_header("WWW-Authenticate", "Bearer");
      return refuse(401, "this daemon needs Authorization: Bearer <api.token>");
    }
    if (req.path.size() > kMaxPath) {
      return refuse(414, fmt::format("the path is longer than {} bytes", kMaxPath));
    }
    std::string allow;
    for (const Route& r : kRoutes) {
      if (!path_matches(r.path, req.path)) continue;
      if (req.method == r.method || (req.method == "HEAD" && r.method == "GET")) {
        allow.clear();
        break;
      }
      allow = r.method == "GET" ? "GET, HEAD" : r.method;
    }
    if (!allow.empty()) {
      res.set_header("Allow", allow);
      return refuse(405, fmt::format("{} takes {}, not {}", req.path, allow, req.method));
    }
    // httplib 0.11 reads a chunked body whole, without its payload limit (detail::read_content
    // applies set_payload_max_length to Content-Length only), and a body without either until
    // the client closes: only bodies of a stated length are taken, checked before reading.
    if (req.has_header("Transfer-Encoding")) {
      return refuse(411, fmt::format("Transfer-Encoding is not accepted: send the body with "
                                     "Content-Length (at most {} bytes)",
                                     api_.max_body_bytes));
    }
    std::size_t length = 0;
    if (req.has_header("Content-Length")) {
      const std::string text = req.get_header_value("Content-Length");
      const bool digits =
          !text.empty() && text.size() <= 19 &&
          std::all_of(text.begin(), text.end(), [](char c) { return c >= '0' && c <= '9'; });
      if (!digits) return refuse(400, fmt::format("Content-Length: '{}'", text.substr(0, 40)));
      length = std::stoull(text);
      if (length > api_.max_body_bytes) {
        return refuse(413, fmt::format("the body is too large ({} bytes; at most {}, "
                                       "api.max_body_bytes)",
                                       length, api_.max_body_bytes));
      }
    } else if (req.method == "POST" || req.method == "PUT" || req.method == "PATCH" ||
               req.method == "DELETE") {
      return refuse(411, fmt::format("a {} needs Content-Length (a body such as {{}}, or "
                                     "Content-Length: 0)",
                                     req.method));
    }
    if (conn != nullptr) conn->stream->limit_body(length);
    return httplib::Server::HandlerResponse::Unhandled;
  });
  // httplib's own errors (404 for an unknown path, 400 for a bad request line or a request cut
  // off by its deadline or budget) come without a body: give them ours.
  srv.set_error_handler([](const httplib::Request& req, httplib::Response& res) {
    if (!res.body.empty()) return;
    const Connection* conn = t_connection;
    if (conn != nullptr && conn->stream->timed_out()) {
      res.status = 408;
    } else if (conn != nullptr && conn->stream->over_budget()) {
      res.status = 431;
    }
    std::string message = "error";
    if (res.status == 404) message = fmt::format("no such endpoint: {} {}", req.method, req.path);
    if (res.status == 413) message = "the body is too large";
    if (res.status == 400) message = "bad request";
    if (res.status == 408) message = deadline_message();
    if (res.status == 431) message = head_message();
    send_error(res, res.status, message);
  });
  srv.set_exception_handler(
      [](const httplib::Request&, httplib::Response& res, std::exception_ptr ep) {
        std::string what = "internal error";
        try {
          if (ep) std::rethrow_exception(ep);
        } catch (const std::exception& e) {
          what = std::string("internal error: ") + e.what();
        } catch (...) {
        }
        spdlog::error("api: {}", what);
        send_error(res, 500, what);
      });

  srv.Get("/status", [this](const httplib::Request&, httplib::Response& res) {
    send_json(res, 200, daemon_.status());
  });
  srv.Get("/metrics", [this](const httplib::Request&, httplib::Response& res) {
    res.set_content(daemon_.metrics(), "text/plain; version=0.0.4; charset=utf-8");
  });
  srv.Post("/record/start", [this](const httplib::Request& req, httplib::Response& res) {
    const auto body = object_body(req, res);
    if (!body) return;
    const auto name = text_field(*body, "name", false, res);
    if (!name) return;
    send_result(res, daemon_.start_recording(*name));
  });
  srv.Post("/record/stop", [this](const httplib::Request&, httplib::Response& res) {
    send_result(res, daemon_.stop_recording());
  });
  srv.Post(R"(/cameras/([^/]+)/features)",
           [this](const httplib::Request& req, httplib::Response& res) {
             const auto body = object_body(req, res);
             if (!body) return;
             const auto name = text_field(*body, "name", false, res);
             if (!name) return;
             const auto value = text_field(*body, "value", true, res);
             if (!value) return;
             send_result(res, daemon_.set_feature(req.matches[1], *name, *value));
           });
  // One complete synchronized set at full resolution: a ustar archive of set.json and a PNG per
  // camera (record/set_archive.h). ?after=SEQ: a set newer than SEQ; ?wait_ms=MS: how long to
  // wait for one (default 5000, at most 10000; 0 answers at once).
  srv.Get("/sets/latest.tar", [this](const httplib::Request& req, httplib::Response& res) {
    const auto after =
        number_param(req, "after", std::numeric_limits<std::uint64_t>::max(), "a set number", res);
    if (!after) return;
    const auto wait = number_param(req, "wait_ms", 10000, "milliseconds", res);
    if (!wait) return;
    struct Waiter {
      std::atomic<int>& n;
      ~Waiter() { n.fetch_sub(1); }
    } waiter{sets_waiting_};
    if (sets_waiting_.fetch_add(1) >= kSetWaiters) {
      res.set_header("Retry-After", "1");
      send_error(res, 503,
                 fmt::format("{} clients wait for sets already (at most {} at once): try again",
                             kSetWaiters, kSetWaiters));
      return;
    }
    auto reply = daemon_.latest_set(*after, std::chrono::milliseconds(wait->value_or(5000)));
    if (!reply) {
      if (reply.error().status == 503) res.set_header("Retry-After", "1");
      send_error(res, reply.error().status, reply.error().message);
      return;
    }
    res.set_header("X-Omnicap-Set-Sequence", std::to_string(reply->sequence));
    res.set_header("Content-Disposition",
                   fmt::format("attachment; filename=\"set-{}.tar\"", reply->sequence));
    res.set_content(reply->tar->data(), reply->tar->size(), "application/x-tar");
  });
  for (const std::string format : {"png", "jpg"}) {
    srv.Get("/snapshot." + format, [this, format](const httplib::Request&, httplib::Response& res) {
      auto bytes = daemon_.snapshot(format);
      if (!bytes) {
        if (bytes.error().status == 503) res.set_header("Retry-After", "1");
        send_error(res, bytes.error().status, bytes.error().message);
        return;
      }
      res.set_content(reinterpret_cast<const char*>(bytes->data()), bytes->size(),
                      format == "png" ? "image/png" : "image/jpeg");
    });
  }
}

}  // namespace omnicap::daemon
