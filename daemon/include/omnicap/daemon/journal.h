#pragma once
// Log lines for journald: under systemd, stderr is a stream to the journal and a line may begin
// with a syslog priority in angle brackets (`<3>` error, `<4>` warning, `<6>` info, `<7>` debug;
// sd-daemon(3)), which the journal takes as the line's priority and strips. Elsewhere the lines
// stay plain (`[warning] ...`).

#include <memory>

#include <spdlog/logger.h>

namespace omnicap::daemon {

/// Whether stderr is the journal's stream: $JOURNAL_STREAM ("DEVICE:INODE", set by systemd)
/// names the file stderr is. A child whose stderr was redirected elsewhere inherits the variable
/// but not the stream, hence the comparison. Any thread.
[[nodiscard]] bool stderr_is_journal();

/// The logger omnicapd logs through, on stderr: `<N>message` when stderr_is_journal() (no level
/// word, no colour: the journal shows the priority), else `[level] message`. Main thread, once.
[[nodiscard]] std::shared_ptr<spdlog::logger> make_stderr_logger(const char* name);

}  // namespace omnicap::daemon
