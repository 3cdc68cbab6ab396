// The emulator's side of GVCP (tests/support/gv_emulator/gvcp.h), written apart from the driver's
// sender: the driver's ACTION_CMD datagrams read back field by field, acknowledges and
// DISCOVERY_ACK at their offsets, PACKETRESEND in both id widths, and what is not a command.

#include <cstdint>
#include <vector>

#include <gtest/gtest.h>

#include "gv_emulator/gvcp.h"
#include "gv_emulator/registers.h"
#include "omnicap/drivers/aravis/gvcp_action.h"

namespace omnicap::test::gv {
namespace {

TEST(GvcpDevice, TheDriversActionCommandsReadBackFieldByField) {
  drivers::aravis::ActionCommand sent;
  sent.device_key = 0x12345678;
  sent.group_key = 0x0badcafe;
  sent.group_mask = 0x00000003;
  sent.request_id = 77;
  sent.ack_required = true;
  for (bool scheduled : {false, true}) {
    if (scheduled) sent.action_time = 0x0123456789abcdefULL;
    const std::vector<std::uint8_t> datagram = drivers::aravis::build_action_command(sent);
    const auto command = parse_command(datagram);
    ASSERT_TRUE(command);
    EXPECT_EQ(command->command, static_cast<std::uint16_t>(Command::action));
    EXPECT_EQ(command->request_id, 77);
    EXPECT_EQ(command->flags & kFlagAckRequired, kFlagAckRequired);
    const auto action = parse_action(*command);
    ASSERT_TRUE(action);
    EXPECT_EQ(action->device_key, sent.device_key);
    EXPECT_EQ(action->group_key, sent.group_key);
    EXPECT_EQ(action->group_mask, sent.group_mask);
    EXPECT_EQ(action->action_time, sent.action_time);
  }
}

TEST(GvcpDevice, AnAcknowledgeAnswersItsCommandWithItsId) {
  const std::vector<std::uint8_t> readreg = {0x42, 0x01, 0x00, 0x80, 0x00, 0x04,
                                             0x12, 0x34, 0x00, 0x00, 0x0a, 0x00};
  const auto command = parse_command(readreg);
  ASSERT_TRUE(command);
  EXPECT_EQ(command->payload.size(), 4U);
  const std::vector<std::uint8_t> value = {0x00, 0x00, 0x00, 0x02};
  EXPECT_EQ(build_ack(*command, Status::success, value),
            (std::vector<std::uint8_t>{0x00, 0x00, 0x00, 0x81, 0x00, 0x04, 0x12, 0x34, 0x00, 0x00,
                                       0x00, 0x02}));
  EXPECT_EQ(build_ack(*command, Status::invalid_address),
            (std::vector<std::uint8_t>{0x80, 0x03, 0x00, 0x81, 0x00, 0x00, 0x12, 0x34}));
}

TEST(GvcpDevice, WhatIsNotACommandIsNone) {
  EXPECT_FALSE(parse_command(std::vector<std::uint8_t>{0x42, 0x01, 0x00}));
  EXPECT_FALSE(parse_command(std::vector<std::uint8_t>{0x41, 0, 0, 0x80, 0, 0, 0, 1}));
  // A length beyond the datagram.
  EXPECT_FALSE(parse_command(std::vector<std::uint8_t>{0x42, 0, 0, 0x80, 0, 8, 0, 1, 0, 0}));
  // An action command too short for its scheduled time.
  const std::vector<std::uint8_t> short_action = {0x42, 0x80, 0x01, 0x00, 0x00, 0x0c, 0, 1, 0, 0,
                                                  0,    1,    0,    0,    0,    1,    0, 0, 0, 1};
  const auto command = parse_command(short_action);
  ASSERT_TRUE(command);
  EXPECT_FALSE(parse_action(*command));
}

TEST(GvcpDevice, DiscoveryAckHoldsTheIdentityAtItsOffsets) {
  DeviceIdentity id;
  id.mac = {0x02, 0x00, 0x00, 0x00, 0x00, 0x07};
  id.ip = 0x7f000007;
  id.manufacturer = "omnicap";
  id.model = "GVEmulator";
  id.serial = "EMU07";
  const std::vector<std::uint8_t> p = discovery_ack_payload(id);
  ASSERT_EQ(p.size(), kDiscoveryAckSize);
  EXPECT_EQ(get16(&p[0]), 2);  // GigE Vision 2.0
  EXPECT_EQ(p[10], 0x02);
  EXPECT_EQ(p[15], 0x07);
  EXPECT_EQ(get32(&p[36]), 0x7f000007U);
  EXPECT_EQ(std::string(reinterpret_cast<const char*>(&p[72])), "omnicap");
  EXPECT_EQ(std::string(reinterpret_cast<const char*>(&p[104])), "GVEmulator");
  EXPECT_EQ(std::string(reinterpret_cast<const char*>(&p[216])), "EMU07");
}

TEST(GvcpDevice, PacketResendReadsBothIdWidths) {
  const std::vector<std::uint8_t> classic = {0x42, 0x00, 0x00, 0x40, 0x00, 0x0c, 0x00,
                                             0x05, 0x00, 0x00, 0x01, 0x02, 0x00, 0x00,
                                             0x00, 0x03, 0x00, 0x00, 0x00, 0x09};
  auto r = parse_resend(*parse_command(classic));
  ASSERT_TRUE(r);
  EXPECT_EQ(r->block_id, 0x0102U);
  EXPECT_EQ(r->first_packet, 3U);
  EXPECT_EQ(r->last_packet, 9U);
  const std::vector<std::uint8_t> extended = {
      0x42, 0x10, 0x00, 0x40, 0x00, 0x14, 0x00, 0x06, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
      0x00, 0x04, 0x00, 0x00, 0x00, 0x05, 0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00, 0x02};
  r = parse_resend(*parse_command(extended));
  ASSERT_TRUE(r);
  EXPECT_EQ(r->block_id, 0x0000000100000002ULL);
  EXPECT_EQ(r->first_packet, 4U);
  EXPECT_EQ(r->last_packet, 5U);
}

TEST(GvRegisters, ReadsWritesAndTheMemoryAnswerAsGvcpSays) {
  std::vector<std::pair<std::uint32_t, std::uint32_t>> written;
  RegisterSpace regs([&](std::uint32_t address, std::uint32_t value) {
    written.emplace_back(address, value);
    return value > 100 ? Status::invalid_parameter : Status::success;
  });
  regs.set(0x10000, 640);
  regs.set(reg::kVersion, 0x00020000);
  regs.protect(reg::kVersion);
  regs.map_memory(0x100000, {'<', 'x', 'm', 'l', '/', '>'});
  std::uint32_t v = 0;
  EXPECT_EQ(regs.read(0x10000, v), Status::success);
  EXPECT_EQ(v, 640U);
  EXPECT_EQ(regs.read(0x10002, v), Status::bad_alignment);
  EXPECT_EQ(regs.read(0x20000, v), Status::invalid_address);
  EXPECT_EQ(regs.write(reg::kVersion, 1), Status::write_protect);
  EXPECT_EQ(regs.write(0x10000, 101), Status::invalid_parameter);
  EXPECT_EQ(regs.get(0x10000), 640U) << "a refused write leaves the value";
  EXPECT_EQ(regs.write(0x10000, 64), Status::success);
  EXPECT_EQ(regs.get(0x10000), 64U);
  EXPECT_EQ(written.size(), 2U);
  std::vector<std::uint8_t> bytes;
  EXPECT_EQ(regs.read_memory(0x100000, 8, bytes), Status::success);
  EXPECT_EQ(std::string(bytes.begin(), bytes.begin() + 6), "<xml/>");
  EXPECT_EQ(bytes[6], 0) << "padded to whole registers";
  EXPECT_EQ(regs.read_memory(0x100000, 12, bytes), Status::invalid_address) << "beyond it";
  EXPECT_EQ(regs.read_memory(0x100000, 540, bytes), Status::invalid_parameter);
  regs.set_string(reg::kSerialNumber, "EMU07", 16);
  EXPECT_EQ(regs.read_memory(reg::kSerialNumber, 16, bytes), Status::success);
  EXPECT_EQ(std::string(reinterpret_cast<const char*>(bytes.data())), "EMU07");
}

}  // namespace
}  // namespace omnicap::test::gv
