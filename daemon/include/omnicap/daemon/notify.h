#pragma once
// The systemd notify protocol, written here rather than linking libsystemd: it is one datagram
// of "KEY=VALUE\n" lines to the AF_UNIX socket named by $NOTIFY_SOCKET (a path, or an abstract
// name written with a leading '@'), as sd_notify(3) and systemd.service(5) (Type=notify,
// WatchdogSec=) describe; a test plays systemd by binding such a socket. Without NOTIFY_SOCKET
// (run by hand) every send is a no-op.
//
// Threading: from_environment() once at start-up (main thread, before other threads: it reads
// the environment); send() from any thread (one sendto per call).

#include <chrono>
#include <optional>
#include <string>
#include <string_view>

#include "omnicap/core/error.h"

namespace omnicap::daemon {

class Notifier {
 public:
  /// From $NOTIFY_SOCKET, $WATCHDOG_USEC and $WATCHDOG_PID (the watchdog only when WATCHDOG_PID
  /// is unset or ours). An unusable NOTIFY_SOCKET is an error naming it.
  [[nodiscard]] static Result<Notifier> from_environment();
  Notifier() = default;
  Notifier(Notifier&& other) noexcept;
  Notifier& operator=(Notifier&& other) noexcept;
  Notifier(const Notifier&) = delete;
  Notifier& operator=(const Notifier&) = delete;
  ~Notifier();

  /// Whether there is a socket to notify.
  [[nodiscard]] bool enabled() const noexcept { return fd_ >= 0; }
  /// The watchdog interval systemd asked for (WatchdogSec=), if any: send WATCHDOG=1 at least
  /// twice as often.
  [[nodiscard]] std::optional<std::chrono::microseconds> watchdog() const noexcept {
    return watchdog_;
  }
  /// Sends `state` ("READY=1", "STATUS=...\nREADY=1") without waiting (a full receiver queue is
  /// an error, the message dropped); a no-op when not enabled.
  [[nodiscard]] Result<void> send(std::string_view state) const;

 private:
  int fd_ = -1;
  std::string path_;  // the socket address, '@' already turned into a leading NUL
  std::optional<std::chrono::microseconds> watchdog_;
};

}  // namespace omnicap::daemon
