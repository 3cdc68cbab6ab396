#include "gv_emulator/gvcp.h"

#include <algorithm>
#include <cstring>

namespace omnicap::test::gv {

std::uint16_t get16(const std::uint8_t* p) {
  return static_cast<std::uint16_t>((p[0] << 8) | p[1]);
}
std::uint32_t get32(const std::uint8_t* p) {
  return (static_cast<std::uint32_t>(get16(p)) << 16) | get16(p + 2);
}
void put16(std::uint8_t* p, std::uint16_t v) {
  p[0] = static_cast<std::uint8_t>(v >> 8);
  p[1] = static_cast<std::uint8_t>(v);
}
void put32(std::uint8_t* p, std::uint32_t v) {
  put16(p, static_cast<std::uint16_t>(v >> 16));
  put16(p + 2, static_cast<std::uint16_t>(v));
}

std::optional<CommandPacket> parse_command(std::span<const std::uint8_t> d) {
  if (d.size() < 8 || d[0] != kGvcpKey) return std::nullopt;
  const std::uint16_t length = get16(&d[4]);
  if (d.size() < 8U + length) return std::nullopt;
  CommandPacket c;
  c.flags = d[1];
  c.command = get16(&d[2]);
  c.request_id = get16(&d[6]);
  c.payload = d.subspan(8, length);
  return c;
}

std::vector<std::uint8_t> build_ack(const CommandPacket& command, Status status,
                                    std::span<const std::uint8_t> payload) {
  std::vector<std::uint8_t> out(8 + payload.size());
  put16(&out[0], static_cast<std::uint16_t>(status));
  put16(&out[2], static_cast<std::uint16_t>(command.command + 1));
  put16(&out[4], static_cast<std::uint16_t>(payload.size()));
  put16(&out[6], command.request_id);
  std::copy(payload.begin(), payload.end(), out.begin() + 8);
  return out;
}

std::optional<ActionPayload> parse_action(const CommandPacket& c) {
  if (c.command != static_cast<std::uint16_t>(Command::action)) return std::nullopt;
  const bool scheduled = (c.flags & kFlagScheduledAction) != 0;
  if (c.payload.size() < (scheduled ? 20U : 12U)) return std::nullopt;
  ActionPayload a;
  a.device_key = get32(&c.payload[0]);
  a.group_key = get32(&c.payload[4]);
  a.group_mask = get32(&c.payload[8]);
  if (scheduled) {
    a.action_time =
        (static_cast<std::uint64_t>(get32(&c.payload[12])) << 32) | get32(&c.payload[16]);
  }
  return a;
}

std::optional<ResendPayload> parse_resend(const CommandPacket& c) {
  if (c.command != static_cast<std::uint16_t>(Command::packet_resend)) return std::nullopt;
  const std::span<const std::uint8_t> p = c.payload;
  ResendPayload r;
  if ((c.flags & kFlagExtendedIds) != 0) {
    // channel (2), reserved (2), first packet (4), last packet (4), block id (8).
    if (p.size() < 20) return std::nullopt;
    r.channel = get16(&p[0]);
    r.first_packet = get32(&p[4]);
    r.last_packet = get32(&p[8]);
    r.block_id = (static_cast<std::uint64_t>(get32(&p[12])) << 32) | get32(&p[16]);
  } else {
    // channel (2), block id (2), first packet (4, 24 bits used), last packet (4).
    if (p.size() < 12) return std::nullopt;
    r.channel = get16(&p[0]);
    r.block_id = get16(&p[2]);
    r.first_packet = get32(&p[4]) & 0xffffff;
    r.last_packet = get32(&p[8]) & 0xffffff;
  }
  return r;
}

namespace {

void put_string(std::vector<std::uint8_t>& out, std::size_t at, const std::string& s,
                std::size_t size) {
  std::memcpy(&out[at], s.data(), std::min(s.size(), size - 1));  // NUL-terminated within
}

}  // namespace

std::vector<std::uint8_t> discovery_ack_payload(const DeviceIdentity& id) {
  std::vector<std::uint8_t> out(kDiscoveryAckSize, 0);
  put16(&out[0], 2);           // spec version major
  put16(&out[2], 0);           // minor
  put32(&out[4], 0x80000001);  // device mode: big-endian, transmitter, UTF-8 strings
  out[10] = id.mac[0];
  out[11] = id.mac[1];
  for (int i = 0; i < 4; ++i) out[12 + i] = id.mac[2 + i];
  put32(&out[16], 0x00000006);  // IP configuration options: DHCP, persistent IP
  put32(&out[20], 0x00000006);  // current IP configuration
  put32(&out[36], id.ip);
  put32(&out[52], id.subnet);
  put32(&out[68], id.gateway);
  put_string(out, 72, id.manufacturer, 32);
  put_string(out, 104, id.model, 32);
  put_string(out, 136, id.version, 32);
  put_string(out, 168, id.manufacturer_info, 48);
  put_string(out, 216, id.serial, 16);
  put_string(out, 232, id.user_name, 16);
  return out;
}

}  // namespace omnicap::test::gv
