// The control API over cpp-httplib (api_server.h).

#include "omnicap/daemon/api_server.h"

#include <httplib.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <limits>
#include <optional>
#include <string>
#include <utility>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

namespace omnicap::daemon {
namespace {

using json = nlohmann::json;

/// Worker threads serving requests: enough for a few clients polling /status at once and a
/// snapshot; more connections queue.
constexpr std::size_t kWorkers = 8;
/// /sets/latest.tar requests that may wait at once (each holds a worker while it waits): the
/// rest of the workers stay free for /status and the others.
constexpr int kSetWaiters = 4;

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
      server_(std::make_unique<httplib::Server>()),
      token_(api_.token) {}

ApiServer::~ApiServer() {
  stop();
}

Result<std::unique_ptr<ApiServer>> ApiServer::create(Daemon& daemon, const config::DaemonApi& api) {
  std::unique_ptr<ApiServer> s(new ApiServer(daemon, api));
  httplib::Server& srv = *s->server_;
  srv.new_task_queue = [] { return new httplib::ThreadPool(kWorkers); };
  srv.set_payload_max_length(api.max_body_bytes);
  // Short timeouts: a client that connects and says nothing holds a worker only briefly.
  srv.set_read_timeout(5, 0);
  srv.set_write_timeout(5, 0);
  srv.set_keep_alive_timeout(2);
  srv.set_keep_alive_max_count(20);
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
  return s;
}

void ApiServer::start() {
  thread_ = std::thread([this] {
    if (!server_->listen_after_bind()) spdlog::error("api: the server stopped with an error");
  });
}

void ApiServer::stop() {
  if (server_) server_->stop();
  if (thread_.joinable()) thread_.join();
}

void ApiServer::set_token(std::string token) {
  std::lock_guard<std::mutex> lock(token_mutex_);
  token_ = std::move(token);
}

bool ApiServer::authorized(const std::string& remote, const std::string& authorization) const {
  if (loopback(remote)) return true;
  std::lock_guard<std::mutex> lock(token_mutex_);
  const std::string prefix = "Bearer ";
  return !token_.empty() && authorization.rfind(prefix, 0) == 0 &&
         same_secret(authorization.substr(prefix.size()), token_);
}

void ApiServer::routes() {
  httplib::Server& srv = *server_;
  srv.set_pre_routing_handler([this](const httplib::Request& req, httplib::Response& res) {
    if (loopback(req.remote_addr)) return httplib::Server::HandlerResponse::Unhandled;
    if (!api_.allow_remote) {
      send_error(res, 403, "remote clients are refused (api.allow_remote is off)");
      return httplib::Server::HandlerResponse::Handled;
    }
    if (!authorized(req.remote_addr, req.get_header_value("Authorization"))) {
      res.set_header("WWW-Authenticate", "Bearer");
      send_error(res, 401, "remote clients need Authorization: Bearer <api.token>");
      return httplib::Server::HandlerResponse::Handled;
    }
    return httplib::Server::HandlerResponse::Unhandled;
  });
  // httplib's own errors (413 for a body over the limit, 404 for an unknown path, 400 for a bad
  // request line) come without a body: give them ours.
  srv.set_error_handler([](const httplib::Request& req, httplib::Response& res) {
    if (!res.body.empty()) return;
    std::string message = "error";
    if (res.status == 404) message = fmt::format("no such endpoint: {} {}", req.method, req.path);
    if (res.status == 413) message = "the body is too large";
    if (res.status == 400) message = "bad request (a POST needs a body, or Content-Length: 0)";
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
