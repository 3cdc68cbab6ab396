// The omnicap commands' options for a running omnicapd, and their failures (api_args.h).

#include "api_args.h"

#include <cstdlib>
#include <iostream>

#include <fmt/core.h>

#include "cli.h"
#include "omnicap/config/daemon_config.h"

namespace omnicap::cli {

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

daemon::ApiClient api_client(const ApiArgs& a) {
  daemon::ApiClientOptions o;
  o.token = a.token;
  return value_or_bad_input(daemon::ApiClient::create(a.url, o));
}

std::string body_or_throw(const ApiArgs& a, daemon::ApiResult<daemon::ApiResponse> answer) {
  if (answer) return std::move(answer->body);
  const daemon::ApiFailure& f = answer.error();
  if (f.kind == daemon::ApiFailure::Kind::refused) {
    std::string message = f.message;
    if (f.status == 401) {
      message += a.token.empty() ? " (give --token or set $OMNICAP_API_TOKEN)"
                                 : " (the token given is not the daemon's api.token)";
    }
    throw BadInput(message);
  }
  std::cerr << "omnicap: " << f.message << "\n";
  throw Failed();
}

}  // namespace omnicap::cli
