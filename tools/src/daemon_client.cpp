// The CLI's client of omnicapd's control API (daemon_client.h).

#include "daemon_client.h"

#include <httplib.h>

#include <cstdlib>
#include <iostream>

#include <fmt/core.h>

#include "cli.h"
#include "omnicap/config/daemon_config.h"

namespace omnicap::cli {

using json = nlohmann::json;

void add_token_option(CLI::App* cmd, std::string& token) {
  if (const char* t = std::getenv("OMNICAP_API_TOKEN")) token = t;
  cmd->add_option("--token", token,
                  "Bearer token, for a daemon on another host (default: $OMNICAP_API_TOKEN)");
}

void add_api_options(CLI::App* cmd, ApiArgs& a, bool with_json) {
  const char* env = std::getenv("OMNICAP_API");
  a.url = env != nullptr && *env != '\0'
              ? env
              : fmt::format("http://127.0.0.1:{}", config::kDefaultApiPort);
  cmd->add_option("--api", a.url, "The daemon's API (default: $OMNICAP_API, else this)")
      ->capture_default_str();
  add_token_option(cmd, a.token);
  if (with_json) cmd->add_flag("--json", a.json, "Print the daemon's answer as one JSON object");
}

std::string request(const ApiArgs& a, const std::string& method, const std::string& path,
                    const json& body, int read_timeout_s) {
  const config::ApiAddress address = value_or_bad_input(config::parse_api_address(a.url, "--api"));
  httplib::Client client(address.host, address.port);
  client.set_connection_timeout(3, 0);
  client.set_read_timeout(read_timeout_s, 0);
  httplib::Headers headers;
  if (!a.token.empty()) headers.emplace("Authorization", "Bearer " + a.token);
  httplib::Result r =
      method == "GET"
          ? client.Get(path, headers)
          : client.Post(path, headers, body.is_null() ? "{}" : body.dump(), "application/json");
  if (!r) {
    const std::string why =
        r.error() == httplib::Error::Connection ? "cannot connect" : httplib::to_string(r.error());
    std::cerr << fmt::format("omnicap: cannot reach omnicapd at {}: {} (is it running?)\n", a.url,
                             why);
    throw Failed();
  }
  if (r->status >= 200 && r->status < 300) return r->body;
  std::string message = r->body;
  const json e = json::parse(r->body, nullptr, false);
  if (e.is_object() && e.contains("error") && e["error"].is_string()) message = e["error"];
  if (r->status == 401) {
    message += a.token.empty() ? " (give --token or set $OMNICAP_API_TOKEN)"
                               : " (the token given is not the daemon's api.token)";
  }
  if (r->status >= 400 && r->status < 500) {
    throw BadInput(fmt::format("omnicapd at {} refused ({}): {}", a.url, r->status, message));
  }
  std::cerr << fmt::format("omnicap: omnicapd at {} failed ({}): {}\n", a.url, r->status, message);
  throw Failed();
}

}  // namespace omnicap::cli
