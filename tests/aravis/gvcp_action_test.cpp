// The GVCP ACTION_CMD packet, byte for byte against the GigE Vision layout (gvcp_action.h cites
// where it was checked), and the sender's datagram as a UDP listener on loopback receives it,
// with the acknowledges it collects.

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <cstdint>
#include <thread>
#include <vector>

#include "omnicap/drivers/aravis/gvcp_action.h"

namespace omnicap::drivers::aravis {
namespace {

TEST(GvcpAction, UnscheduledPacketMatchesTheSpecLayoutByteForByte) {
  ActionCommand c;
  c.device_key = 0x11223344;
  c.group_key = 0x55667788;
  c.group_mask = 0x0000000f;
  c.request_id = 0xabcd;
  const std::vector<std::uint8_t> expected = {
      0x42, 0x00,              // key code, flags: not scheduled, no acknowledge
      0x01, 0x00,              // ACTION_CMD
      0x00, 0x0c,              // 12 payload bytes
      0xab, 0xcd,              // req_id
      0x11, 0x22, 0x33, 0x44,  // device_key
      0x55, 0x66, 0x77, 0x88,  // group_key
      0x00, 0x00, 0x00, 0x0f,  // group_mask
  };
  EXPECT_EQ(build_action_command(c), expected);
}

TEST(GvcpAction, ScheduledPacketCarriesTheActionTimeAndItsFlag) {
  ActionCommand c;
  c.device_key = 1;
  c.group_key = 2;
  c.group_mask = 0x80000001;
  c.action_time = 0x0102030405060708ull;
  c.ack_required = true;
  c.request_id = 7;
  const std::vector<std::uint8_t> expected = {
      0x42, 0x81,              // scheduled (0x80) | acknowledge required (0x01)
      0x01, 0x00, 0x00, 0x14,  // ACTION_CMD, 20 payload bytes
      0x00, 0x07, 0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00, 0x02, 0x80,
      0x00, 0x00, 0x01, 0x01, 0x02, 0x03, 0x04, 0x05, 0x06, 0x07, 0x08,  // action_time, big-endian
  };
  EXPECT_EQ(build_action_command(c), expected);
}

TEST(GvcpAction, RequestIdZeroIsNotSent) {
  ActionCommand c;
  c.request_id = 0;
  const auto packet = build_action_command(c);
  EXPECT_EQ(packet[6], 0x00);
  EXPECT_EQ(packet[7], 0x01);
}

/// A UDP socket bound on 127.0.0.1, on a port the kernel picks.
struct Listener {
  int fd = -1;
  std::uint16_t port = 0;
  Listener() {
    fd = ::socket(AF_INET, SOCK_DGRAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    EXPECT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
    socklen_t len = sizeof a;
    ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
    port = ntohs(a.sin_port);
    timeval tv{2, 0};
    ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  }
  ~Listener() { ::close(fd); }
};

TEST(GvcpAction, AListenerOnLoopbackReceivesThePacket) {
  Listener listener;
  ActionCommand c;
  c.device_key = 0xdeadbeef;
  c.group_key = 0x12;
  c.group_mask = 0x3;
  c.action_time = 123456789;
  auto sent = send_action_command(c, "127.0.0.1", listener.port);
  ASSERT_TRUE(sent) << sent.error().message();
  std::uint8_t got[64];
  const ssize_t n = ::recv(listener.fd, got, sizeof got, 0);
  ASSERT_EQ(n, 28);
  EXPECT_EQ(std::vector<std::uint8_t>(got, got + n), build_action_command(c));
}

TEST(GvcpAction, CollectsTheAcknowledgesOfTheCameras) {
  Listener listener;
  // Plays a camera: answers the command with an ACTION_ACK (status 0, ack_id = req_id).
  std::thread camera([&] {
    std::uint8_t got[64];
    sockaddr_in from{};
    socklen_t len = sizeof from;
    const ssize_t n =
        ::recvfrom(listener.fd, got, sizeof got, 0, reinterpret_cast<sockaddr*>(&from), &len);
    if (n < 8) return;
    const std::uint8_t ack[8] = {0x00, 0x00, 0x01, 0x01, 0x00, 0x00, got[6], got[7]};
    ::sendto(listener.fd, ack, sizeof ack, 0, reinterpret_cast<sockaddr*>(&from), len);
  });
  ActionCommand c;
  c.ack_required = true;
  c.request_id = 0x0203;
  auto acks = send_action_command(c, "127.0.0.1", listener.port, "127.0.0.1", 500);
  camera.join();
  ASSERT_TRUE(acks) << acks.error().message();
  ASSERT_EQ(acks->size(), 1u);
  EXPECT_EQ((*acks)[0].from, "127.0.0.1");
  EXPECT_EQ((*acks)[0].status, 0);
  EXPECT_EQ((*acks)[0].request_id, 0x0203);
}

TEST(GvcpAction, ABadAddressIsAnErrorThatNamesIt) {
  auto sent = send_action_command({}, "not-an-address");
  ASSERT_FALSE(sent);
  EXPECT_NE(sent.error().message().find("not-an-address"), std::string::npos);
}

}  // namespace
}  // namespace omnicap::drivers::aravis
