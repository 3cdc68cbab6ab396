#pragma once
// The control API's connection loop (api_server.h, "Limits"; docs/daemon.md): httplib's Server
// with a loop of our own over each client's socket, which reads every request with a deadline
// and a byte budget, drops the Range headers httplib should not parse, answers a request cut
// off before httplib parsed it (408, 431), and lingers after a refusal so that it is not lost
// to a reset. The routes and their answers are api_server.cpp's. Private to daemon/api.
//
// Threading: HttpServer as httplib::Server (create and listen on one thread, stop from
// another); Connection::current() on a worker thread, for the request it serves.

#include <httplib.h>

#include <cstddef>
#include <string>

namespace omnicap::daemon {

/// Worker threads serving requests: more than the slow clients a local user is likely to open,
/// so that /status finds one while they hold theirs (each for the request deadline at most).
inline constexpr std::size_t kWorkers = 64;
/// httplib listens with a backlog of 5 (CPPHTTPLIB_LISTEN_BACKLOG, compiled into Debian's
/// library): a burst of connections beyond it waits for SYN retries (1 s, 3 s, 7 s...).
inline constexpr int kListenBacklog = 1024;

class ConnectionStream;

/// The connection of the request a worker thread serves, as its handlers see it.
class Connection {
 public:
  explicit Connection(ConnectionStream& stream) : stream_(&stream) {}
  /// This worker thread's, while HttpServer's loop serves a request on it; null otherwise.
  [[nodiscard]] static Connection* current();
  /// The head was read: the body may take this many bytes, no more.
  void limit_body(std::size_t bytes);
  /// The request missed its deadline / its head went over its budget.
  [[nodiscard]] bool timed_out() const;
  [[nodiscard]] bool over_budget() const;
  /// A refusal left the body unread: the connection closes after the response.
  void close_after_response() { close_ = true; }
  [[nodiscard]] bool closing() const { return close_; }

 private:
  ConnectionStream* stream_;
  bool close_ = false;
};

/// Why a request was cut off: its deadline (408), its head's size (431).
[[nodiscard]] std::string deadline_message();
[[nodiscard]] std::string head_message();

/// httplib's Server with our own connection loop: httplib 0.11 lets a subclass replace
/// process_and_close_socket (virtual) and call process_request (protected) with any Stream.
class HttpServer final : public httplib::Server {
 public:
  /// Listens again with a longer backlog, kListenBacklog (Linux updates the backlog of a
  /// listening socket).
  bool widen_backlog();

 private:
  bool process_and_close_socket(int sock) override;
};

}  // namespace omnicap::daemon
