#pragma once
// The options of the omnicap commands that talk to a running omnicapd through its API client
// (daemon/api_client.h): status, record start|stop, set, snapshot (daemon_commands.cpp) and
// calibrate extrinsics --api, and how their failures end the command. The token is the same for
// all of them: --token, by default $OMNICAP_API_TOKEN (needed only from another host).
//
// Threading: the caller's thread.

#include <string>

#include <CLI/CLI.hpp>

#include "omnicap/daemon/api_client.h"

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

/// The client of the daemon at --api with --token; BadInput for an address that is not one.
[[nodiscard]] daemon::ApiClient api_client(const ApiArgs& a);
/// The body of the daemon's answer. Every error names the daemon's address: a daemon that
/// cannot be reached or fails (5xx) is said on stderr, then Failed is thrown (exit 1); a refusal
/// (4xx) throws BadInput with the daemon's reason (exit 2), a 401 with the advice to give the
/// token.
[[nodiscard]] std::string body_or_throw(const ApiArgs& a,
                                        daemon::ApiResult<daemon::ApiResponse> answer);

}  // namespace omnicap::cli
