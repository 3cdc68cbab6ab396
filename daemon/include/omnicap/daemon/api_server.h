#pragma once
// The control API: HTTP/1.1 + JSON on cpp-httplib (0.11, Debian's), bound to 127.0.0.1 by
// default. docs/daemon.md lists the endpoints with examples:
//   GET  /status                    the daemon, every camera, the sets, the recorder, the preview
//   POST /record/start {"name": N}  POST /record/stop
//   POST /cameras/{id}/features {"name": F, "value": V}
//   GET  /snapshot.png | /snapshot.jpg   the latest preview panorama (left eye on top)
//   GET  /sets/latest.tar[?after=SEQ][&wait_ms=MS]   the newest complete set at full resolution
//                                   (record/set_archive.h), one newer than SEQ if asked
//   GET  /metrics                   Prometheus text format
// Errors are JSON {"error": "...", "status": N}: 400 a malformed or wrong body (or a take name
// that is not one: the daemon core's Refusal::bad_input), 401 a client
// without the token, 403 a remote client when remote access is off, 404 an unknown path or
// camera (not_found), 405 a known path with another method (Allow says which), 408 a request
// not read within its deadline, 409 a request the daemon's state refuses (while starting, too;
// conflict), 411 a body without Content-Length (chunked bodies are refused), 413 a body over
// max_body_bytes, 414 a path over 1024 bytes, 422 a camera that refuses a feature
// (camera_refused), 431 a request head over 64 KiB, 500 what the daemon could not do (failed),
// 503 no panorama yet, or no (newer) complete set (unavailable, with Retry-After: 1; a /sets
// request waits up to wait_ms on its worker thread; at most four wait at once, the rest get 503
// at once, so that /status always finds a worker).
// Clients from other hosts are refused unless api.allow_remote. Once api.token is set every
// client must send "Authorization: Bearer <api.token>", loopback included, unless
// api.loopback_without_token.
//
// Limits (docs/daemon.md, "Limits"): each request must arrive whole within 5 s of its first
// byte and each response be taken within 30 s, whatever the client's pace; a connection idle
// for 2 s is closed; 64 worker threads; a listen backlog of 1024; a Range of several ranges is
// dropped (the whole content is sent once, 200), a single range answered as 206.
//
// Threading: create(), start() and stop() from the main thread; requests are served by a fixed
// pool of worker threads (connections beyond it wait in the queue: a flood cannot make
// threads), each calling the Daemon (whose functions are thread-safe); set_auth() from any
// thread. stop() returns within about 100 ms of the requests in progress reaching a read or a
// write (every blocked read and write looks at it every 50 ms).

#include <atomic>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "omnicap/config/daemon_config.h"
#include "omnicap/core/error.h"
#include "omnicap/daemon/daemon.h"

namespace httplib {
class Server;
struct Request;
struct Response;
}  // namespace httplib

namespace omnicap::daemon {

class ApiServer {
 public:
  /// Binds api.address (port 0: any free port, see port()); an error names the address.
  [[nodiscard]] static Result<std::unique_ptr<ApiServer>> create(Daemon& daemon,
                                                                 const config::DaemonApi& api);
  ~ApiServer();
  ApiServer(const ApiServer&) = delete;
  ApiServer& operator=(const ApiServer&) = delete;

  /// Starts serving on a thread of its own.
  void start();
  /// Stops accepting, finishes the requests in progress, joins. Idempotent.
  void stop();
  /// The port bound.
  [[nodiscard]] int port() const noexcept { return port_; }
  /// The token clients must send, and whether loopback clients are let in without it (a
  /// reload may change them).
  void set_auth(std::string token, bool loopback_without_token);

 private:
  ApiServer(Daemon& daemon, config::DaemonApi api);
  void routes();
  /// Before routing: refuses (and answers) a client or a request head the API does not take;
  /// true when it did. Limits the body to what the head says it is.
  [[nodiscard]] bool screen(const httplib::Request& req, httplib::Response& res) const;
  void latest_set(const httplib::Request& req, httplib::Response& res);
  [[nodiscard]] bool authorized(const std::string& remote, const std::string& authorization) const;

  Daemon& daemon_;
  const config::DaemonApi api_;
  std::unique_ptr<httplib::Server> server_;
  std::thread thread_;
  std::atomic<bool> listen_ended_{false};  // listen_after_bind returned
  int port_ = 0;
  std::atomic<int> sets_waiting_{0};  // /sets/latest.tar requests being served
  mutable std::mutex token_mutex_;
  std::string token_;
  bool loopback_without_token_ = false;
};

}  // namespace omnicap::daemon
