#pragma once
// The client of omnicapd's control API (api_server.h), for the programs that talk to a running
// daemon: `omnicap status`, `record start|stop`, `set`, `snapshot`, `calibrate extrinsics --api`
// and `preview --api` (its /status poller). One request per call, each on a connection of its
// own, with the token (when one is given) as "Authorization: Bearer <token>". A failure names
// the daemon's address as it was given (`--api`) and says whether the daemon could not be
// reached, refused the request (4xx, with its reason) or failed (5xx).
//
// Threading: an ApiClient holds no connection: its const functions may be called from any
// thread at once.

#include <chrono>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include <tl/expected.hpp>

#include "omnicap/config/daemon_config.h"
#include "omnicap/core/error.h"

namespace omnicap::daemon {

/// A 2xx answer.
struct ApiResponse {
  int status = 200;
  std::string body;  ///< JSON, or the bytes of an image or a set archive
};

/// A request that got no 2xx answer.
struct ApiFailure {
  enum class Kind : std::uint8_t {
    unreachable,  ///< no answer: nothing listens there, or it timed out
    refused,      ///< 4xx: the daemon refused the request
    failed,       ///< any other status (5xx): the daemon failed
  };
  Kind kind = Kind::unreachable;
  int status = 0;    ///< the HTTP status; 0 when unreachable
  std::string body;  ///< the answer's body
  /// The daemon's reason, the "error" of its JSON answer; absent when the body has none.
  std::optional<std::string> error;
  /// For the user, naming the address: "cannot reach omnicapd at URL: cannot connect (is it
  /// running?)", "omnicapd at URL refused (409): ...", "omnicapd at URL failed (503): ..."
  /// (the reason is the daemon's error, else its whole body).
  std::string message;
};

template <typename T>
using ApiResult = tl::expected<T, ApiFailure>;

struct ApiClientOptions {
  std::string token;  ///< sent as a Bearer token when not empty
  std::chrono::seconds connect_timeout{3};
  std::chrono::seconds read_timeout{60};  ///< how long an answer may take
};

class ApiClient {
 public:
  /// `url`: "http://HOST:PORT" or "HOST:PORT" (config::parse_api_address); a bad one is an
  /// error naming `where` (the option that gave it).
  [[nodiscard]] static Result<ApiClient> create(std::string url, ApiClientOptions options = {},
                                                std::string_view where = "--api");

  /// GET /status.
  [[nodiscard]] ApiResult<ApiResponse> status() const;
  /// POST /record/start {"name": NAME}.
  [[nodiscard]] ApiResult<ApiResponse> start_recording(const std::string& name) const;
  /// POST /record/stop.
  [[nodiscard]] ApiResult<ApiResponse> stop_recording() const;
  /// POST /cameras/{camera}/features {"name": FEATURE, "value": VALUE}.
  [[nodiscard]] ApiResult<ApiResponse> set_feature(const std::string& camera,
                                                   const std::string& feature,
                                                   const std::string& value) const;
  /// GET /snapshot.png or /snapshot.jpg (`format`: "png" or "jpg").
  [[nodiscard]] ApiResult<ApiResponse> snapshot(std::string_view format) const;
  /// GET /sets/latest.tar, newer than set `after` if given (the daemon waits up to 5 s for one).
  [[nodiscard]] ApiResult<ApiResponse> latest_set(std::optional<std::uint64_t> after) const;

  /// The address as it was given, for messages.
  [[nodiscard]] const std::string& url() const noexcept { return url_; }

 private:
  ApiClient(std::string url, config::ApiAddress address, ApiClientOptions options);
  enum class Method : std::uint8_t { get, post };
  [[nodiscard]] ApiResult<ApiResponse> request(Method method, const std::string& path,
                                               const std::string& json_body = {}) const;

  std::string url_;
  config::ApiAddress address_;
  ApiClientOptions options_;
};

}  // namespace omnicap::daemon
