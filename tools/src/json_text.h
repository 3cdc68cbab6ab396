#pragma once
// JSON output that cannot fail: every string and key made valid UTF-8 first (printable_utf8), so
// that bytes from a damaged file are shown as \xNN instead of stopping the command.

#include <string>

#include <nlohmann/json.hpp>

namespace omnicap::cli {

/// `j` as text, `indent` as nlohmann::json::dump takes it (-1: one line).
[[nodiscard]] std::string json_text(const nlohmann::ordered_json& j, int indent = -1);

}  // namespace omnicap::cli
