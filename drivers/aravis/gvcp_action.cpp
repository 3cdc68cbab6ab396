// GVCP ACTION_CMD: the packet (gvcp_action.h has the layout and where it was checked) and a
// sender on a UDP socket of its own.

#include "omnicap/drivers/aravis/gvcp_action.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstring>

#include <fmt/format.h>

#include "omnicap/drivers/unique_fd.h"

namespace omnicap::drivers::aravis {
namespace {

void put16(std::vector<std::uint8_t>& out, std::uint16_t v) {
  out.push_back(static_cast<std::uint8_t>(v >> 8));
  out.push_back(static_cast<std::uint8_t>(v));
}

void put32(std::vector<std::uint8_t>& out, std::uint32_t v) {
  put16(out, static_cast<std::uint16_t>(v >> 16));
  put16(out, static_cast<std::uint16_t>(v));
}

std::uint16_t get16(const std::uint8_t* p) {
  return static_cast<std::uint16_t>((p[0] << 8) | p[1]);
}

tl::unexpected<Error> socket_error(const char* call) {
  return fail("GVCP action command", fmt::format("{}: {}", call, std::strerror(errno)));
}

}  // namespace

std::vector<std::uint8_t> build_action_command(const ActionCommand& command) {
  std::vector<std::uint8_t> out;
  out.reserve(28);
  const bool scheduled = command.action_time.has_value();
  std::uint8_t flags = 0;
  if (scheduled) flags |= kGvcpFlagScheduledAction;
  if (command.ack_required) flags |= kGvcpFlagAckRequired;
  out.push_back(kGvcpCommandKey);
  out.push_back(flags);
  put16(out, kGvcpActionCmd);
  put16(out, scheduled ? 20 : 12);
  put16(out, command.request_id == 0 ? 1 : command.request_id);  // 0 is not a valid req_id
  put32(out, command.device_key);
  put32(out, command.group_key);
  put32(out, command.group_mask);
  if (scheduled) {
    put32(out, static_cast<std::uint32_t>(*command.action_time >> 32));
    put32(out, static_cast<std::uint32_t>(*command.action_time));
  }
  return out;
}

Result<ActionSocket> ActionSocket::open(const std::string& interface_address) {
  ActionSocket out;
  out.fd_ = UniqueFd(::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0));
  if (!out.fd_) return socket_error("socket");
  const int on = 1;
  if (::setsockopt(out.fd_.get(), SOL_SOCKET, SO_BROADCAST, &on, sizeof on) != 0) {
    return socket_error("setsockopt(SO_BROADCAST)");
  }
  if (!interface_address.empty()) {
    sockaddr_in from{};
    from.sin_family = AF_INET;
    if (::inet_pton(AF_INET, interface_address.c_str(), &from.sin_addr) != 1) {
      return fail("GVCP action command",
                  fmt::format("interface '{}' is not an IPv4 address", interface_address));
    }
    if (::bind(out.fd_.get(), reinterpret_cast<const sockaddr*>(&from), sizeof from) != 0) {
      return socket_error("bind");
    }
  }
  return out;
}

Result<void> ActionSocket::send(const ActionCommand& command, const std::string& destination,
                                std::uint16_t port) {
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_port = htons(port);
  if (::inet_pton(AF_INET, destination.c_str(), &to.sin_addr) != 1) {
    return fail("GVCP action command", fmt::format("'{}' is not an IPv4 address", destination));
  }
  const std::vector<std::uint8_t> packet = build_action_command(command);
  if (::sendto(fd_.get(), packet.data(), packet.size(), 0, reinterpret_cast<const sockaddr*>(&to),
               sizeof to) != static_cast<ssize_t>(packet.size())) {
    return socket_error("sendto");
  }
  return {};
}

Result<std::vector<ActionAck>> ActionSocket::receive_acks(
    std::chrono::milliseconds wait, std::span<const std::uint16_t> request_ids) {
  std::vector<ActionAck> acks;
  std::size_t awaited = 0;  // of request_ids
  using Clock = std::chrono::steady_clock;
  const auto until = Clock::now() + wait;
  while (request_ids.empty() || awaited < request_ids.size()) {
    const auto left =
        std::chrono::duration_cast<std::chrono::milliseconds>(until - Clock::now()).count();
    if (left <= 0) break;
    pollfd p{fd_.get(), POLLIN, 0};
    const int ready = ::poll(&p, 1, static_cast<int>(left));
    if (ready < 0 && errno != EINTR) return socket_error("poll");
    if (ready <= 0) continue;
    std::uint8_t reply[64];
    sockaddr_in sender{};
    socklen_t sender_size = sizeof sender;
    const ssize_t n = ::recvfrom(fd_.get(), reply, sizeof reply, 0,
                                 reinterpret_cast<sockaddr*>(&sender), &sender_size);
    // An acknowledge header: status, ACTION_ACK, length, ack_id (packet-gvcp.c, dissect_gvcp).
    if (n < 8 || get16(reply + 2) != kGvcpActionAck) continue;
    char text[INET_ADDRSTRLEN] = {};
    ::inet_ntop(AF_INET, &sender.sin_addr, text, sizeof text);
    acks.push_back({text, get16(reply), get16(reply + 6)});
    // An acknowledge of an earlier command, come late, is returned but not awaited.
    if (std::find(request_ids.begin(), request_ids.end(), acks.back().request_id) !=
        request_ids.end()) {
      ++awaited;
    }
  }
  return acks;
}

Result<std::vector<ActionAck>> send_action_command(const ActionCommand& command,
                                                   const std::string& destination,
                                                   std::uint16_t port,
                                                   const std::string& interface_address,
                                                   int ack_wait_ms) {
  auto socket = ActionSocket::open(interface_address);
  if (!socket) return tl::unexpected(socket.error());
  if (auto sent = socket->send(command, destination, port); !sent) {
    return tl::unexpected(sent.error());
  }
  if (!command.ack_required) return std::vector<ActionAck>{};
  return socket->receive_acks(std::chrono::milliseconds(ack_wait_ms));
}

}  // namespace omnicap::drivers::aravis
