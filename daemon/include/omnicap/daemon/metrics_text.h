#pragma once
// GET /metrics: the daemon core's figures (daemon_status.h's DaemonMetrics) and the standard
// process metrics in the Prometheus text exposition format, version 0.0.4
// (https://prometheus.io/docs/instrumenting/exposition_formats/#text-based-format). The family
// names, labels and types are an interface (docs/daemon.md lists them; dashboards use them).
//
// Threading: any thread (the process metrics read /proc/self).

#include <string>
#include <string_view>

#include "omnicap/daemon/daemon_status.h"

namespace omnicap::daemon {

/// Every family with its HELP and TYPE lines; `version` goes into omnicap_build_info.
[[nodiscard]] std::string metrics_text(const DaemonMetrics& metrics, std::string_view version);

}  // namespace omnicap::daemon
