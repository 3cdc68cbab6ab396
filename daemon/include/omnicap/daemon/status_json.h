#pragma once
// The control API's JSON for the daemon core's answers (daemon_status.h, daemon.h): GET /status,
// the bodies of POST /record/start, /record/stop and /cameras/{id}/features. docs/daemon.md
// documents the fields; a figure the core leaves empty (std::nullopt) is null. The field names
// and types are an interface (shared/spec/interfaces.md): scripts and the omnicap CLI read them.
//
// Threading: pure functions; any thread.

#include <optional>

#include <nlohmann/json.hpp>

#include "omnicap/daemon/daemon.h"
#include "omnicap/daemon/daemon_status.h"

namespace omnicap::daemon {

/// GET /status.
[[nodiscard]] nlohmann::json status_json(const DaemonStatus& status);
/// A take closed (POST /record/stop, /status' recorder.last_take); {} for none.
[[nodiscard]] nlohmann::json take_summary_json(const std::optional<TakeSummary>& take);
/// POST /record/start.
[[nodiscard]] nlohmann::json take_started_json(const Daemon::TakeStarted& take);
/// POST /cameras/{id}/features.
[[nodiscard]] nlohmann::json feature_json(const Daemon::FeatureSet& feature);

}  // namespace omnicap::daemon
