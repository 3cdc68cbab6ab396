// The notify protocol of sd_notify(3), over our own unixgram socket (notify.h).

#include "omnicap/daemon/notify.h"

#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <string>

namespace omnicap::daemon {

Result<Notifier> Notifier::from_environment() {
  Notifier n;
  if (const char* usec = std::getenv("WATCHDOG_USEC")) {
    const char* pid = std::getenv("WATCHDOG_PID");
    const long long v = std::atoll(usec);
    if (v > 0 && (pid == nullptr || std::atoll(pid) == ::getpid())) {
      n.watchdog_ = std::chrono::microseconds(v);
    }
  }
  const char* socket_path = std::getenv("NOTIFY_SOCKET");
  if (socket_path == nullptr || *socket_path == '\0') return n;
  std::string path = socket_path;
  if (path[0] != '/' && path[0] != '@') {
    return fail("NOTIFY_SOCKET", "'" + path + "': not a socket path or an abstract name (@...)");
  }
  if (path.size() >= sizeof(sockaddr_un::sun_path)) {
    return fail("NOTIFY_SOCKET", "'" + path + "': too long for a unix socket address");
  }
  if (path[0] == '@') path[0] = '\0';  // the abstract namespace (unix(7))
  n.fd_ = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  if (n.fd_ < 0) return fail("NOTIFY_SOCKET", std::string("socket: ") + std::strerror(errno));
  n.path_ = std::move(path);
  return n;
}

Notifier::Notifier(Notifier&& other) noexcept
    : fd_(other.fd_), path_(std::move(other.path_)), watchdog_(other.watchdog_) {
  other.fd_ = -1;
}

Notifier& Notifier::operator=(Notifier&& other) noexcept {
  if (this != &other) {
    if (fd_ >= 0) ::close(fd_);
    fd_ = other.fd_;
    path_ = std::move(other.path_);
    watchdog_ = other.watchdog_;
    other.fd_ = -1;
  }
  return *this;
}

Notifier::~Notifier() {
  if (fd_ >= 0) ::close(fd_);
}

Result<void> Notifier::send(std::string_view state) const {
  if (fd_ < 0) return {};
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  std::memcpy(addr.sun_path, path_.data(), path_.size());
  const auto len = static_cast<socklen_t>(offsetof(sockaddr_un, sun_path) + path_.size() +
                                          (path_[0] == '\0' ? 0 : 1));
  // Never wait: a notification that cannot go now (the receiver's queue full) must not stall
  // the main loop, which is what the watchdog watches.
  if (::sendto(fd_, state.data(), state.size(), MSG_NOSIGNAL | MSG_DONTWAIT,
               reinterpret_cast<const sockaddr*>(&addr), len) < 0) {
    if (errno == EAGAIN) return fail("NOTIFY_SOCKET", "the receiver's queue is full: dropped");
    return fail("NOTIFY_SOCKET", std::string("sendto: ") + std::strerror(errno));
  }
  return {};
}

}  // namespace omnicap::daemon
