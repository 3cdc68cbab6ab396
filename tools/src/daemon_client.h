#pragma once
// The omnicap CLI's client of omnicapd's control API (daemon/api_server.h), shared by the
// commands that talk to a running daemon: status, record start|stop, set, snapshot
// (daemon_commands.cpp) and calibrate extrinsics --api. The token is the same for all of them:
// --token, by default $OMNICAP_API_TOKEN (needed only from another host).
//
// Threading: the caller's thread (one request at a time).

#include <string>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

namespace omnicap::cli {

struct ApiArgs {
  std::string url;  ///< "http://HOST:PORT" or "HOST:PORT"
  std::string token;
  bool json = false;
};

/// --api URL (default $OMNICAP_API, else http://127.0.0.1:8741), --token and, if `with_json`,
/// --json.
void add_api_options(CLI::App* cmd, ApiArgs& a, bool with_json);
/// --token alone (default $OMNICAP_API_TOKEN), for a command whose --api has no default.
void add_token_option(CLI::App* cmd, std::string& token);

/// One request to the daemon; its body on 2xx. Every error names the daemon's address: a
/// daemon that cannot be reached or fails (5xx) is said on stderr, then Failed is thrown (exit
/// 1); a refusal (4xx) throws BadInput with the daemon's reason (exit 2), a 401 with the advice
/// to give the token. `read_timeout_s`: how long the answer may take.
[[nodiscard]] std::string request(const ApiArgs& a, const std::string& method,
                                  const std::string& path, const nlohmann::json& body = nullptr,
                                  int read_timeout_s = 60);

}  // namespace omnicap::cli
