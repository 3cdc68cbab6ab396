#pragma once
// GVCP, the control protocol of GigE Vision (GigE Vision 2.x, chapter 15 "GVCP"; the layouts
// checked against Aravis 0.8's arvgvcpprivate.h and Wireshark's packet-gvcp.c), as a device
// reads commands and writes acknowledges: the emulator's side of it, written apart from the
// driver's sender (drivers/aravis/gvcp_action.h), so that a test of one checks the other.
//
// Every field is big-endian. A command: key 0x42, flags, command code, payload length, request
// id (8 bytes), then the payload; an acknowledge: status, answer code, payload length, ack id
// (the request's id; 8 bytes), then the payload.

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

namespace omnicap::test::gv {

inline constexpr std::uint16_t kGvcpPort = 3956;
inline constexpr std::uint8_t kGvcpKey = 0x42;
inline constexpr std::uint8_t kFlagAckRequired = 0x01;
inline constexpr std::uint8_t kFlagAllowBroadcastAck = 0x10;  // DISCOVERY_CMD
inline constexpr std::uint8_t kFlagScheduledAction = 0x80;    // ACTION_CMD
inline constexpr std::uint8_t kFlagExtendedIds = 0x10;        // PACKETRESEND_CMD

/// Command codes; each acknowledge is its command + 1 (PACKETRESEND has none).
enum class Command : std::uint16_t {
  discovery = 0x0002,
  forceip = 0x0004,
  packet_resend = 0x0040,
  readreg = 0x0080,
  writereg = 0x0082,
  readmem = 0x0084,
  writemem = 0x0086,
  pending = 0x0089,  // PENDING_ACK, an acknowledge only
  action = 0x0100,
};

/// GVCP status codes (GigE Vision 2.x, Table 19-1 "List of Standard Status Codes").
enum class Status : std::uint16_t {
  success = 0x0000,
  not_implemented = 0x8001,
  invalid_parameter = 0x8002,
  invalid_address = 0x8003,
  write_protect = 0x8004,
  bad_alignment = 0x8005,
  access_denied = 0x8006,
  busy = 0x8007,
  packet_unavailable = 0x800C,
  error = 0x8FFF,
};

/// A command as received. Its payload is a view of the datagram.
struct CommandPacket {
  std::uint8_t flags = 0;
  std::uint16_t command = 0;
  std::uint16_t request_id = 0;
  std::span<const std::uint8_t> payload;
};

/// The command in `datagram`, or none when it is not one (short, wrong key, a length that does
/// not match).
[[nodiscard]] std::optional<CommandPacket> parse_command(std::span<const std::uint8_t> datagram);

/// The acknowledge of `command` with `status` and `payload`.
[[nodiscard]] std::vector<std::uint8_t> build_ack(const CommandPacket& command, Status status,
                                                  std::span<const std::uint8_t> payload = {});

/// ACTION_CMD's payload (section 16.9 "ACTION_CMD"): device key, group key, group mask, and,
/// scheduled (flag 0x80), the 64-bit action time in device ticks.
struct ActionPayload {
  std::uint32_t device_key = 0;
  std::uint32_t group_key = 0;
  std::uint32_t group_mask = 0;
  std::optional<std::uint64_t> action_time;
};
[[nodiscard]] std::optional<ActionPayload> parse_action(const CommandPacket& command);

/// PACKETRESEND_CMD's payload: the stream channel, the block id and the first and last packet ids
/// (16-bit block ids and 24-bit packet ids, or 64-bit and 32-bit with the extended-ids flag).
struct ResendPayload {
  std::uint16_t channel = 0;
  std::uint64_t block_id = 0;
  std::uint32_t first_packet = 0;
  std::uint32_t last_packet = 0;
};
[[nodiscard]] std::optional<ResendPayload> parse_resend(const CommandPacket& command);

/// What DISCOVERY_ACK tells (its 248-byte payload, section 16.1.2).
struct DeviceIdentity {
  std::array<std::uint8_t, 6> mac{};
  std::uint32_t ip = 0;  ///< host order
  std::uint32_t subnet = 0xff000000;
  std::uint32_t gateway = 0;
  std::string manufacturer;  ///< at most 32 bytes each, NUL-padded
  std::string model;
  std::string version;
  std::string manufacturer_info;  ///< 48
  std::string serial;             ///< 16
  std::string user_name;          ///< 16
};
inline constexpr std::size_t kDiscoveryAckSize = 248;
[[nodiscard]] std::vector<std::uint8_t> discovery_ack_payload(const DeviceIdentity& identity);

// Big-endian fields.
[[nodiscard]] std::uint16_t get16(const std::uint8_t* p);
[[nodiscard]] std::uint32_t get32(const std::uint8_t* p);
void put16(std::uint8_t* p, std::uint16_t v);
void put32(std::uint8_t* p, std::uint32_t v);

}  // namespace omnicap::test::gv
