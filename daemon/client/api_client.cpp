// The client of omnicapd's control API (api_client.h).

#include "omnicap/daemon/api_client.h"

#include <string>
#include <utility>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

// Last: <httplib.h> brings <resolv.h>, whose `_res` macro breaks Eigen's headers (via rig.h).
#include <httplib.h>

namespace omnicap::daemon {
namespace {

using json = nlohmann::json;

/// The answer, or what went wrong with it, named by the daemon's address `url`.
ApiResult<ApiResponse> answer(const std::string& url, httplib::Result r) {
  ApiFailure f;
  if (!r) {
    const std::string why =
        r.error() == httplib::Error::Connection ? "cannot connect" : httplib::to_string(r.error());
    f.message = fmt::format("cannot reach omnicapd at {}: {} (is it running?)", url, why);
    return tl::unexpected(std::move(f));
  }
  if (r->status >= 200 && r->status < 300) return ApiResponse{r->status, std::move(r->body)};
  f.status = r->status;
  f.body = std::move(r->body);
  const json e = json::parse(f.body, nullptr, false);
  if (e.is_object() && e.contains("error") && e["error"].is_string()) f.error = e["error"];
  const std::string& reason = f.error ? *f.error : f.body;
  if (f.status >= 400 && f.status < 500) {
    f.kind = ApiFailure::Kind::refused;
    f.message = fmt::format("omnicapd at {} refused ({}): {}", url, f.status, reason);
  } else {
    f.kind = ApiFailure::Kind::failed;
    f.message = fmt::format("omnicapd at {} failed ({}): {}", url, f.status, reason);
  }
  return tl::unexpected(std::move(f));
}

}  // namespace

ApiClient::ApiClient(std::string url, config::ApiAddress address, ApiClientOptions options)
    : url_(std::move(url)), address_(std::move(address)), options_(std::move(options)) {}

Result<ApiClient> ApiClient::create(std::string url, ApiClientOptions options,
                                    std::string_view where) {
  auto address = config::parse_api_address(url, where);
  if (!address) return tl::unexpected(address.error());
  return ApiClient(std::move(url), std::move(*address), std::move(options));
}

ApiResult<ApiResponse> ApiClient::request(Method method, const std::string& path,
                                          const std::string& json_body) const {
  httplib::Client client(address_.host, address_.port);
  client.set_connection_timeout(options_.connect_timeout);
  client.set_read_timeout(options_.read_timeout);
  httplib::Headers headers;
  if (!options_.token.empty()) headers.emplace("Authorization", "Bearer " + options_.token);
  return answer(url_, method == Method::get
                          ? client.Get(path, headers)
                          : client.Post(path, headers, json_body, "application/json"));
}

ApiResult<ApiResponse> ApiClient::status() const {
  return request(Method::get, "/status");
}

ApiResult<ApiResponse> ApiClient::start_recording(const std::string& name) const {
  return request(Method::post, "/record/start", json{{"name", name}}.dump());
}

ApiResult<ApiResponse> ApiClient::stop_recording() const {
  return request(Method::post, "/record/stop", "{}");
}

ApiResult<ApiResponse> ApiClient::set_feature(const std::string& camera, const std::string& feature,
                                              const std::string& value) const {
  return request(Method::post, "/cameras/" + camera + "/features",
                 json{{"name", feature}, {"value", value}}.dump());
}

ApiResult<ApiResponse> ApiClient::snapshot(std::string_view format) const {
  return request(Method::get, fmt::format("/snapshot.{}", format));
}

ApiResult<ApiResponse> ApiClient::latest_set(std::optional<std::uint64_t> after) const {
  return request(Method::get,
                 after ? fmt::format("/sets/latest.tar?after={}", *after) : "/sets/latest.tar");
}

}  // namespace omnicap::daemon
