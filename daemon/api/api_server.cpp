// The control API over cpp-httplib (api_server.h): who may ask, the routes, and the mapping of
// the daemon core's answers to the API's: its values to JSON (status_json.h) and the Prometheus
// text (metrics_text.h), its refusals to HTTP statuses (http_status). The connection loop under
// it is http_connection.h's.

#include "omnicap/daemon/api_server.h"

#include <algorithm>
#include <atomic>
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
#include <nlohmann/json.hpp>

#include "http_connection.h"
#include "omnicap/daemon/metrics_text.h"
#include "omnicap/daemon/status_json.h"

namespace omnicap::daemon {
namespace {

using json = nlohmann::json;

/// /sets/latest.tar requests that may wait at once (each holds a worker while it waits): the
/// rest of the workers stay free for /status and the others.
constexpr int kSetWaiters = 4;
/// Longer paths are refused (414) before any std::regex sees them (httplib matches the routes'
/// patterns with std::regex, whose recursion takes stack by the length of the text).
constexpr std::size_t kMaxPath = 1024;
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

/// The HTTP status of each refusal of the daemon core (api_server.h lists what each means). A
/// switch, so that a new Refusal without a status does not build (-Wswitch).
int http_status(Refusal why) {
  switch (why) {
    case Refusal::bad_input:
      return 400;
    case Refusal::not_found:
      return 404;
    case Refusal::conflict:
      return 409;
    case Refusal::camera_refused:
      return 422;
    case Refusal::unavailable:
      return 503;
    case Refusal::failed:
      return 500;
  }
  return 500;
}

void send_refusal(httplib::Response& res, const Refused& refused) {
  // Not yet (no panorama, no newer set): worth asking again in a second.
  if (refused.why == Refusal::unavailable) res.set_header("Retry-After", "1");
  send_error(res, http_status(refused.why), refused.message);
}

/// The reply as JSON (200), or its refusal.
template <typename T, typename ToJson>
void send_reply(httplib::Response& res, const Reply<T>& reply, ToJson to_json) {
  if (reply) {
    send_json(res, 200, to_json(*reply));
  } else {
    send_refusal(res, reply.error());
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

/// httplib's own errors (404 for an unknown path, 400 for a bad request line or a request cut
/// off by its deadline or budget) come without a body: this gives them ours.
void give_error_a_body(const httplib::Request& req, httplib::Response& res) {
  if (!res.body.empty()) return;
  const Connection* conn = Connection::current();
  if (conn != nullptr && conn->timed_out()) {
    res.status = 408;
  } else if (conn != nullptr && conn->over_budget()) {
    res.status = 431;
  }
  std::string message = "error";
  if (res.status == 404) message = fmt::format("no such endpoint: {} {}", req.method, req.path);
  if (res.status == 413) message = "the body is too large";
  if (res.status == 400) message = "bad request";
  if (res.status == 408) message = deadline_message();
  if (res.status == 431) message = head_message();
  send_error(res, res.status, message);
}

/// A handler that threw: 500, logged.
void answer_exception(httplib::Response& res, const std::exception_ptr& ep) {
  std::string what = "internal error";
  try {
    if (ep) std::rethrow_exception(ep);
  } catch (const std::exception& e) {
    what = std::string("internal error: ") + e.what();
  } catch (...) {
  }
  spdlog::error("api: {}", what);
  send_error(res, 500, what);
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

bool ApiServer::screen(const httplib::Request& req, httplib::Response& res) const {
  Connection* conn = Connection::current();
  // Whatever is answered here leaves the body unread: the connection closes after it.
  const auto refuse = [&](int status, const std::string& message) {
    if (conn != nullptr) conn->close_after_response();
    send_error(res, status, message);
    return true;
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
  if (conn != nullptr) conn->limit_body(length);
  return false;
}

void ApiServer::routes() {
  httplib::Server& srv = *server_;
  srv.set_pre_routing_handler([this](const httplib::Request& req, httplib::Response& res) {
    return screen(req, res) ? httplib::Server::HandlerResponse::Handled
                            : httplib::Server::HandlerResponse::Unhandled;
  });
  srv.set_error_handler(
      [](const httplib::Request& req, httplib::Response& res) { give_error_a_body(req, res); });
  srv.set_exception_handler([](const httplib::Request&, httplib::Response& res,
                               const std::exception_ptr& ep) { answer_exception(res, ep); });

  srv.Get("/status", [this](const httplib::Request&, httplib::Response& res) {
    send_json(res, 200, status_json(daemon_.status()));
  });
  srv.Get("/metrics", [this](const httplib::Request&, httplib::Response& res) {
    res.set_content(metrics_text(daemon_.metrics(), OMNICAP_VERSION),
                    "text/plain; version=0.0.4; charset=utf-8");
  });
  srv.Post("/record/start", [this](const httplib::Request& req, httplib::Response& res) {
    const auto body = object_body(req, res);
    if (!body) return;
    const auto name = text_field(*body, "name", false, res);
    if (!name) return;
    send_reply(res, daemon_.start_recording(*name), take_started_json);
  });
  srv.Post("/record/stop", [this](const httplib::Request&, httplib::Response& res) {
    send_reply(res, daemon_.stop_recording(), take_summary_json);
  });
  srv.Post(R"(/cameras/([^/]+)/features)",
           [this](const httplib::Request& req, httplib::Response& res) {
             const auto body = object_body(req, res);
             if (!body) return;
             const auto name = text_field(*body, "name", false, res);
             if (!name) return;
             const auto value = text_field(*body, "value", true, res);
             if (!value) return;
             send_reply(res, daemon_.set_feature(req.matches[1], *name, *value), feature_json);
           });
  srv.Get("/sets/latest.tar",
          [this](const httplib::Request& req, httplib::Response& res) { latest_set(req, res); });
  for (const std::string format : {"png", "jpg"}) {
    srv.Get("/snapshot." + format, [this, format](const httplib::Request&, httplib::Response& res) {
      auto bytes = daemon_.snapshot(format);
      if (!bytes) {
        send_refusal(res, bytes.error());
        return;
      }
      res.set_content(reinterpret_cast<const char*>(bytes->data()), bytes->size(),
                      format == "png" ? "image/png" : "image/jpeg");
    });
  }
}

// One complete synchronized set at full resolution: a ustar archive of set.json and a PNG per
// camera (record/set_archive.h). ?after=SEQ: a set newer than SEQ; ?wait_ms=MS: how long to
// wait for one (default 5000, at most 10000; 0 answers at once).
void ApiServer::latest_set(const httplib::Request& req, httplib::Response& res) {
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
    send_refusal(res, reply.error());
    return;
  }
  res.set_header("X-Omnicap-Set-Sequence", std::to_string(reply->sequence));
  res.set_header("Content-Disposition",
                 fmt::format("attachment; filename=\"set-{}.tar\"", reply->sequence));
  res.set_content(reply->tar->data(), reply->tar->size(), "application/x-tar");
}

}  // namespace omnicap::daemon
