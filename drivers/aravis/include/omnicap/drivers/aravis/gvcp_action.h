#pragma once
// GigE Vision action commands (GVCP ACTION_CMD), sent by us: Aravis 0.8 has no API for them.
//
// An action command is one UDP datagram to port 3956, usually broadcast, that every camera whose
// action device key, group key and group mask match executes at once (or, scheduled, when its
// PTP-synchronised clock reaches action_time): the way to trigger a whole GigE rig in one packet.
//
// Packet layout (GigE Vision 2.x GVCP; checked against Wireshark's GVCP dissector,
// epan/dissectors/packet-gvcp.c: dissect_gvcp() for the header and its flag bits,
// dissect_action_cmd() for the payload; all fields big-endian):
//   byte 0      0x42          GVCP command key
//   byte 1      flags         0x80 scheduled action (action_time follows), 0x01 acknowledge
//   required bytes 2-3   0x0100        ACTION_CMD (its acknowledge is ACTION_ACK 0x0101) bytes 4-5
//   length        payload bytes after this 8-byte header: 12, or 20 when scheduled bytes 6-7 req_id
//   request id, non-zero bytes 8-11  device_key bytes 12-15 group_key bytes 16-19 group_mask bytes
//   20-27 action_time   scheduled only: the device clock time (ticks) to act at

#include <array>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "omnicap/core/error.h"
#include "omnicap/drivers/unique_fd.h"

namespace omnicap::drivers::aravis {

inline constexpr std::uint16_t kGvcpPort = 3956;
inline constexpr std::uint8_t kGvcpCommandKey = 0x42;
inline constexpr std::uint16_t kGvcpActionCmd = 0x0100;
inline constexpr std::uint16_t kGvcpActionAck = 0x0101;
inline constexpr std::uint8_t kGvcpFlagAckRequired = 0x01;
inline constexpr std::uint8_t kGvcpFlagScheduledAction = 0x80;

struct ActionCommand {
  std::uint32_t device_key = 0;
  std::uint32_t group_key = 0;
  std::uint32_t group_mask = 0xffffffff;
  /// Scheduled action: when the cameras act, on their (PTP) clock, in device ticks.
  std::optional<std::uint64_t> action_time;
  bool ack_required = false;
  std::uint16_t request_id = 1;
};

/// The ACTION_CMD datagram of `command` (20 or 28 bytes, layout above). Pure; any thread.
[[nodiscard]] std::vector<std::uint8_t> build_action_command(const ActionCommand& command);

/// One acknowledge received after sending.
struct ActionAck {
  std::string from;  ///< the sender's IPv4 address
  std::uint16_t status = 0;
  std::uint16_t request_id = 0;
};

/// A UDP socket that sends action commands and reads the acknowledges that come back to it: one
/// for a whole take (RigTrigger), instead of one per command. One thread at a time.
class ActionSocket {
 public:
  /// From `interface_address` (the NIC the cameras are on) when given; SO_BROADCAST set.
  [[nodiscard]] static Result<ActionSocket> open(const std::string& interface_address = {});
  /// Sends `command` to `destination` (an IPv4 address, a camera's or a broadcast) on `port`.
  [[nodiscard]] Result<void> send(const ActionCommand& command, const std::string& destination,
                                  std::uint16_t port = kGvcpPort);
  /// The acknowledges that come within `wait`, returning early once one for each of
  /// `request_ids` has come (none given: wait the whole time). Acknowledges of other requests
  /// (an earlier command's, come late) are returned too.
  [[nodiscard]] Result<std::vector<ActionAck>> receive_acks(
      std::chrono::milliseconds wait, std::span<const std::uint16_t> request_ids = {});

 private:
  ActionSocket() = default;
  UniqueFd fd_;
};

/// Sends `command` from its own UDP socket to `destination` (an IPv4 address, by default the
/// limited broadcast 255.255.255.255; SO_BROADCAST is set) on `port`, optionally from
/// `interface_address` (the NIC the cameras are on). When ack_required, collects ACTION_ACKs
/// for `ack_wait_ms` and returns them. An error names the socket call and errno's text. Any
/// thread (one socket per call).
[[nodiscard]] Result<std::vector<ActionAck>> send_action_command(
    const ActionCommand& command, const std::string& destination = "255.255.255.255",
    std::uint16_t port = kGvcpPort, const std::string& interface_address = {},
    int ack_wait_ms = 100);

}  // namespace omnicap::drivers::aravis
