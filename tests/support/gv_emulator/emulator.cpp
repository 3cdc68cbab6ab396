// The layouts are GigE Vision 2.x's as docs/aravis.md ("The GigE Vision emulator") lists them,
// each checked against Aravis 0.8.26 (arvgvcpprivate.h, arvgvspprivate.h, arvgvstream.c,
// arvbuffer.c) and Wireshark's packet-gvcp.c.

#include "gv_emulator/emulator.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <bit>
#include <cerrno>
#include <chrono>
#include <condition_variable>
#include <cstring>
#include <deque>
#include <mutex>
#include <optional>
#include <thread>
#include <vector>

#include <fmt/format.h>

#include "gv_emulator/genicam_xml.h"
#include "gv_emulator/gvcp.h"
#include "gv_emulator/registers.h"

namespace omnicap::test::gv {
namespace {

__extension__ using Wide = unsigned __int128;

/// The master's time: the host's CLOCK_REALTIME, as PTP's time line (every emulator on a host
/// shares it, as cameras on one grandmaster do).
std::int64_t master_now() {
  timespec ts{};
  ::clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

class Socket {
 public:
  Socket() = default;
  explicit Socket(int fd) : fd_(fd) {}
  Socket(const Socket&) = delete;
  Socket& operator=(const Socket&) = delete;
  Socket(Socket&& o) noexcept : fd_(std::exchange(o.fd_, -1)) {}
  Socket& operator=(Socket&& o) noexcept {
    std::swap(fd_, o.fd_);
    return *this;
  }
  ~Socket() {
    if (fd_ >= 0) ::close(fd_);
  }
  [[nodiscard]] int get() const { return fd_; }

 private:
  int fd_ = -1;
};

Result<Socket> udp_socket(std::uint32_t address, std::uint16_t port, bool reuse,
                          const std::string& what) {
  Socket s(::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0));
  if (s.get() < 0) return fail(what, fmt::format("socket: {}", std::strerror(errno)));
  const int on = 1;
  if (reuse) ::setsockopt(s.get(), SOL_SOCKET, SO_REUSEADDR, &on, sizeof on);
  ::setsockopt(s.get(), SOL_SOCKET, SO_BROADCAST, &on, sizeof on);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(address);
  a.sin_port = htons(port);
  if (::bind(s.get(), reinterpret_cast<const sockaddr*>(&a), sizeof a) != 0)
    return fail(what, fmt::format("bind: {}", std::strerror(errno)));
  return s;
}

void put64(std::vector<std::uint8_t>& out, std::uint64_t v) {
  for (int i = 7; i >= 0; --i) out.push_back(static_cast<std::uint8_t>(v >> (8 * i)));
}
void put32(std::vector<std::uint8_t>& out, std::uint32_t v) {
  for (int i = 3; i >= 0; --i) out.push_back(static_cast<std::uint8_t>(v >> (8 * i)));
}

/// A frame to expose: when (master time) and, for a scheduled action, the device time it carries.
struct Trigger {
  std::int64_t at_master_ns = 0;
  std::optional<std::uint64_t> ticks;
};

constexpr std::int64_t kHeartbeatTimeoutNs = 3'000'000'000;  // as Aravis' fake camera

}  // namespace

struct Emulator::Impl {
  EmulatorOptions options;
  std::uint32_t address = 0;  // host order
  RegisterSpace regs;
  std::mutex mutex;  // the clock, the triggers and the acquisition state
  std::condition_variable changed;
  DeviceClock clock;
  std::deque<Trigger> triggers;
  bool acquiring = false;
  bool stop = false;
  std::int64_t next_free_run_ns = 0;
  std::int64_t last_control_ns = 0;
  std::uint16_t block_id = 0;
  std::uint64_t frame_id = 0;
  EmulatorCounters counters;
  Socket gvcp, discovery, stream;
  std::thread gvcp_thread, stream_thread;

  explicit Impl(const EmulatorOptions& o)
      : options(o),
        clock(master_now(), static_cast<std::int64_t>(o.clock_offset_ms * 1e6), o.drift_ppm,
              o.ptp) {}

  // --- time ---------------------------------------------------------------------------------

  [[nodiscard]] std::uint64_t ticks_of(std::int64_t device_ns) const {
    return static_cast<std::uint64_t>(static_cast<Wide>(device_ns) * options.tick_frequency_hz /
                                      1'000'000'000U);
  }
  [[nodiscard]] std::int64_t device_ns_of(std::uint64_t ticks) const {
    return static_cast<std::int64_t>(static_cast<Wide>(ticks) * 1'000'000'000U /
                                     options.tick_frequency_hz);
  }

  void set64(std::uint32_t address_hi, std::uint64_t v) {
    regs.set(address_hi, static_cast<std::uint32_t>(v >> 32));
    regs.set(address_hi + 4, static_cast<std::uint32_t>(v));
  }
  void set_double(std::uint32_t address_hi, double v) {
    set64(address_hi, std::bit_cast<std::uint64_t>(v));
  }
  [[nodiscard]] double get_double(std::uint32_t address_hi) const {
    return std::bit_cast<double>((static_cast<std::uint64_t>(regs.get(address_hi)) << 32) |
                                 regs.get(address_hi + 4));
  }

  // --- registers ----------------------------------------------------------------------------

  void set_up_registers() {
    using namespace feature;
    regs.set(reg::kVersion, 0x00020000);
    regs.set(reg::kDeviceMode, 0x80000001);
    regs.set(reg::kMacHigh, 0x0200);
    regs.set(reg::kMacLow, address);
    regs.set(reg::kInterfaceCapability, 0x7);
    regs.set(reg::kInterfaceConfig, 0x5);
    regs.set(reg::kCurrentIp, address);
    regs.set(reg::kCurrentSubnet, 0xff000000);
    regs.set(reg::kCurrentGateway, 0);
    regs.set_string(reg::kManufacturerName, "omnicap", 32);
    regs.set_string(reg::kModelName, "GVEmulator", 32);
    regs.set_string(reg::kDeviceVersion, "1.0", 32);
    regs.set_string(reg::kManufacturerInfo, "tests/support/gv_emulator", 48);
    regs.set_string(reg::kSerialNumber, options.serial, 16);
    regs.set_string(reg::kUserName, "", 16);
    const std::string xml = genicam_xml("GVEmulator", options.width, options.height);
    regs.set_string(reg::kFirstUrl,
                    fmt::format("Local:omnicap-gv-emulator.xml;{:x};{:x}", kXmlAddress, xml.size()),
                    512);
    regs.set_string(reg::kSecondUrl, "", 512);
    regs.map_memory(kXmlAddress, std::vector<std::uint8_t>(xml.begin(), xml.end()));
    regs.set(reg::kInterfaces, 1);
    regs.set(reg::kMessageChannels, 0);
    regs.set(reg::kStreamChannels, 1);
    // Capabilities (0x0934, LSB first): WRITEMEM (1), action (6), scheduled action (17),
    // IEEE 1588 (19). No PACKETRESEND: the emulator keeps no packets.
    regs.set(reg::kGvcpCapability, (1U << 1) | (1U << 6) | (1U << 17) | (1U << 19));
    regs.set(reg::kHeartbeatTimeout, static_cast<std::uint32_t>(kHeartbeatTimeoutNs / 1'000'000));
    set64(reg::kTickFrequencyHigh, options.tick_frequency_hz);
    regs.set(reg::kTimestampControl, 0);
    set64(reg::kTimestampValueHigh, 0);
    regs.set(reg::kControlChannelPrivilege, 0);
    regs.set(reg::kStreamChannelPort, 0);
    regs.set(reg::kStreamChannelPacketSize, 1500);
    regs.set(reg::kStreamChannelPacketDelay, 0);
    regs.set(reg::kStreamChannelDestination, 0);
    regs.set(0x0D1C, 0);  // SCSP0, the source port (read and logged by Aravis)
    for (std::uint32_t a : {reg::kVersion, reg::kDeviceMode, reg::kCurrentIp, reg::kStreamChannels,
                            reg::kGvcpCapability, reg::kTickFrequencyHigh, reg::kTickFrequencyLow,
                            reg::kTimestampValueHigh, reg::kTimestampValueLow})
      regs.protect(a);

    regs.set(kSensorWidth, static_cast<std::uint32_t>(options.width));
    regs.set(kSensorHeight, static_cast<std::uint32_t>(options.height));
    regs.protect(kSensorWidth);
    regs.protect(kSensorHeight);
    regs.set(kWidth, static_cast<std::uint32_t>(options.width));
    regs.set(kHeight, static_cast<std::uint32_t>(options.height));
    regs.set(kOffsetX, 0);
    regs.set(kOffsetY, 0);
    regs.set(kPixelFormat, kMono8);
    regs.set(kPayloadSize, 0);
    regs.protect(kPayloadSize);
    regs.set(kAcquisitionMode, 0);
    regs.set(kAcquisitionStart, 0);
    regs.set(kAcquisitionStop, 0);
    regs.set(kTriggerSelector, 0);
    regs.set(kTriggerMode, 0);
    regs.set(kTriggerSource, 0);
    regs.set(kTriggerSoftware, 0);
    regs.set(kTlParamsLocked, 0);
    set_double(kExposureTime, 10'000);
    set_double(kGain, 0);
    set_double(kAcquisitionFrameRate, options.fps);
    regs.set(kChunkModeActive, options.chunks ? 1 : 0);
    regs.set(kChunkSelector, 0);
    for (std::uint32_t i = 0; i < 3; ++i) regs.set(kChunkEnable + 4 * i, options.chunks ? 1 : 0);
    regs.set(kPtpEnable, 0);
    regs.set(kPtpDataSetLatch, 0);
    regs.set(kPtpStatus, kPortDisabled);
    regs.protect(kPtpStatus);
    set64(kPtpOffsetFromMaster, 0);
    regs.protect(kPtpOffsetFromMaster);
    regs.protect(kPtpOffsetFromMaster + 4);
    regs.set(kActionDeviceKey, 0);
    for (std::uint32_t signal = 0; signal < 2; ++signal) {
      regs.set(kActionGroupKey + 16 * signal, 0);
      regs.set(kActionGroupMask + 16 * signal, 0);
    }
    update_payload_size();
  }

  [[nodiscard]] bool chunk_enabled(std::uint32_t selector) const {
    return regs.get(feature::kChunkModeActive) != 0 &&
           regs.get(feature::kChunkEnable + 4 * selector) != 0;
  }

  void update_payload_size() {
    std::uint32_t size = regs.get(feature::kWidth) * regs.get(feature::kHeight);
    if (regs.get(feature::kChunkModeActive) != 0) {
      size += 8;  // the image's own tag
      for (std::uint32_t i = 0; i < 3; ++i)
        if (chunk_enabled(i)) size += 16;
    }
    regs.set(feature::kPayloadSize, size);
  }

  /// What a written register makes the device do (after it is stored).
  void after_write(std::uint32_t address_written, std::uint32_t value) {
    using namespace feature;
    const std::int64_t now = master_now();
    switch (address_written) {
      case kWidth:
      case kHeight:
      case kChunkModeActive:
      case kChunkEnable:
      case kChunkEnable + 4:
      case kChunkEnable + 8:
        update_payload_size();
        break;
      case kAcquisitionStart: {
        const std::lock_guard lock(mutex);
        acquiring = true;
        next_free_run_ns = now;
        changed.notify_all();
        break;
      }
      case kAcquisitionStop: {
        const std::lock_guard lock(mutex);
        acquiring = false;
        triggers.clear();
        changed.notify_all();
        break;
      }
      case kTriggerSoftware:
        if (regs.get(kTriggerMode) == 1 && regs.get(kTriggerSource) == 0) push_trigger({now, {}});
        break;
      case kPtpEnable: {
        const std::lock_guard lock(mutex);
        clock.set_ptp_enabled(value != 0, now);
        break;
      }
      case kPtpDataSetLatch: {
        const std::lock_guard lock(mutex);
        const PtpState state = clock.state(now);
        const std::uint32_t port = state == PtpState::slave          ? kPortSlave
                                   : state == PtpState::uncalibrated ? kPortUncalibrated
                                   : state == PtpState::listening    ? kPortListening
                                                                     : kPortDisabled;
        regs.set(kPtpStatus, port);
        set64(kPtpOffsetFromMaster, static_cast<std::uint64_t>(clock.offset_from_master_ns(now)));
        break;
      }
      case reg::kTimestampControl:
        if ((value & 2) != 0) {
          const std::lock_guard lock(mutex);
          const std::uint64_t ticks = ticks_of(clock.device_ns(now));
          regs.set(reg::kTimestampValueHigh, static_cast<std::uint32_t>(ticks >> 32));
          regs.set(reg::kTimestampValueLow, static_cast<std::uint32_t>(ticks));
        }
        break;
      case reg::kControlChannelPrivilege:
        last_control_ns = now;  // the controller's heartbeat starts now
        break;
      case reg::kStreamChannelPacketSize:
        // Bit 31 fires a test packet and clears itself; the size is the low 16 bits.
        regs.set(address_written, value & 0x7fffffff);
        break;
      case reg::kStreamChannelPort:
        if ((value & 0xffff) == 0) {
          const std::lock_guard lock(mutex);
          acquiring = false;
        }
        break;
      default:
        break;
    }
  }

  void push_trigger(Trigger t) {
    const std::lock_guard lock(mutex);
    if (!acquiring) return;
    triggers.push_back(t);
    std::sort(triggers.begin(), triggers.end(),
              [](const Trigger& a, const Trigger& b) { return a.at_master_ns < b.at_master_ns; });
    changed.notify_all();
  }

  // --- GVCP ---------------------------------------------------------------------------------

  void send_to(int fd, const sockaddr_in& to, const std::vector<std::uint8_t>& bytes) const {
    ::sendto(fd, bytes.data(), bytes.size(), 0, reinterpret_cast<const sockaddr*>(&to), sizeof to);
  }

  void answer(const CommandPacket& c, const sockaddr_in& from) {
    const auto ack = [&](Status s, std::span<const std::uint8_t> payload = {}) {
      if ((c.flags & kFlagAckRequired) != 0) send_to(gvcp.get(), from, build_ack(c, s, payload));
    };
    if (from.sin_addr.s_addr != 0 && regs.get(reg::kControlChannelPrivilege) != 0)
      last_control_ns = master_now();
    switch (static_cast<Command>(c.command)) {
      case Command::discovery: {
        DeviceIdentity id;
        id.mac = {0x02,
                  0x00,
                  static_cast<std::uint8_t>(address >> 24),
                  static_cast<std::uint8_t>(address >> 16),
                  static_cast<std::uint8_t>(address >> 8),
                  static_cast<std::uint8_t>(address)};
        id.ip = address;
        id.manufacturer = "omnicap";
        id.model = "GVEmulator";
        id.version = "1.0";
        id.manufacturer_info = "tests/support/gv_emulator";
        id.serial = options.serial;
        const std::vector<std::uint8_t> payload = discovery_ack_payload(id);
        send_to(gvcp.get(), from, build_ack(c, Status::success, payload));
        return;
      }
      case Command::readreg: {
        std::vector<std::uint8_t> values(c.payload.size() / 4 * 4);
        for (std::size_t i = 0; i + 4 <= c.payload.size(); i += 4) {
          std::uint32_t v = 0;
          const Status s = regs.read(get32(&c.payload[i]), v);
          if (s != Status::success) return ack(s);
          gv::put32(&values[i], v);
        }
        return ack(Status::success, values);
      }
      case Command::writereg: {
        std::uint16_t written = 0;
        for (std::size_t i = 0; i + 8 <= c.payload.size(); i += 8) {
          const std::uint32_t a = get32(&c.payload[i]);
          const std::uint32_t v = get32(&c.payload[i + 4]);
          const Status s = regs.write(a, v);
          if (s != Status::success) {
            std::vector<std::uint8_t> index(4, 0);
            put16(&index[2], written);
            return ack(s, index);
          }
          after_write(a, v);
          ++written;
        }
        std::vector<std::uint8_t> index(4, 0);
        put16(&index[2], written);
        return ack(Status::success, index);
      }
      case Command::readmem: {
        if (c.payload.size() < 8) return ack(Status::invalid_parameter);
        const std::uint32_t a = get32(&c.payload[0]);
        const std::uint16_t count = get16(&c.payload[6]);
        std::vector<std::uint8_t> data;
        const Status s = regs.read_memory(a, (count + 3U) / 4 * 4, data);
        if (s != Status::success) return ack(s);
        std::vector<std::uint8_t> payload(4);
        gv::put32(payload.data(), a);
        payload.insert(payload.end(), data.begin(), data.end());
        return ack(Status::success, payload);
      }
      case Command::writemem: {
        if (c.payload.size() < 4) return ack(Status::invalid_parameter);
        const std::uint32_t a = get32(&c.payload[0]);
        const auto bytes = c.payload.subspan(4);
        const Status s = regs.write_memory(a, bytes);
        if (s == Status::success) {
          for (std::size_t i = 0; i + 4 <= bytes.size(); i += 4)
            after_write(a + static_cast<std::uint32_t>(i), get32(&bytes[i]));
        }
        std::vector<std::uint8_t> index(4, 0);
        put16(&index[2], static_cast<std::uint16_t>(bytes.size()));
        return ack(s, index);
      }
      case Command::action:
        return act(c, from);
      default:
        return ack(Status::not_implemented);
    }
  }

  /// ACTION_CMD: acted on when the keys match (section 16.9's rule, one action signal).
  void act(const CommandPacket& c, const sockaddr_in& from) {
    const auto action = parse_action(c);
    if (!action) return;
    // Action signal i fires when the device key, signal i's group key and a bit of its mask
    // match; TriggerSource Action1 (1) listens to signal 1, Action0 (2) to signal 0.
    const auto fires = [&](std::uint32_t signal) {
      return action->device_key == regs.get(feature::kActionDeviceKey) &&
             action->group_key == regs.get(feature::kActionGroupKey + 16 * signal) &&
             (action->group_mask & regs.get(feature::kActionGroupMask + 16 * signal)) != 0;
    };
    const std::uint32_t source = regs.get(feature::kTriggerSource);
    const bool matches = fires(0) || fires(1);
    const bool starts_frame = (source == 1 && fires(1)) || (source == 2 && fires(0));
    if (!matches) {
      const std::lock_guard lock(mutex);
      ++counters.actions_ignored;
      return;  // no acknowledge: a broadcast draws no answers from the cameras it is not for
    }
    const std::int64_t now = master_now();
    Status status = Status::success;
    Trigger t{now, {}};
    if (action->action_time) {
      const std::lock_guard lock(mutex);
      const std::int64_t due = clock.master_ns_at(device_ns_of(*action->action_time), now);
      if (due <= now) {
        status = static_cast<Status>(0x8016);  // ACTION_LATE: done now
        ++counters.actions_late;
      } else {
        t = {due, *action->action_time};
      }
    }
    {
      const std::lock_guard lock(mutex);
      ++counters.actions_matched;
    }
    if (regs.get(feature::kTriggerMode) == 1 && starts_frame) push_trigger(t);
    if ((c.flags & kFlagAckRequired) != 0) send_to(gvcp.get(), from, build_ack(c, status));
  }

  void serve_gvcp() {
    std::array<pollfd, 2> fds = {pollfd{gvcp.get(), POLLIN, 0}, pollfd{discovery.get(), POLLIN, 0}};
    std::vector<std::uint8_t> buffer(2048);
    while (true) {
      {
        const std::lock_guard lock(mutex);
        if (stop) return;
      }
      if (::poll(fds.data(), fds.size(), 100) <= 0) {
        lose_control_when_silent();
        continue;
      }
      for (const pollfd& p : fds) {
        if ((p.revents & POLLIN) == 0) continue;
        sockaddr_in from{};
        socklen_t size = sizeof from;
        const ssize_t n = ::recvfrom(p.fd, buffer.data(), buffer.size(), 0,
                                     reinterpret_cast<sockaddr*>(&from), &size);
        if (n <= 0) continue;
        const auto command = parse_command(
            std::span<const std::uint8_t>(buffer.data(), static_cast<std::size_t>(n)));
        if (!command) continue;
        // On loopback, answer only loopback senders: a discovery that came in through another
        // interface would make Aravis stream from that one (docs/aravis.md).
        const std::uint32_t sender = ntohl(from.sin_addr.s_addr);
        if ((address >> 24) == 127 && (sender >> 24) != 127) continue;
        answer(*command, from);
      }
      lose_control_when_silent();
    }
  }

  /// The controller's heartbeat stopped: control is free again and the stream stops.
  void lose_control_when_silent() {
    if (regs.get(reg::kControlChannelPrivilege) == 0) return;
    if (master_now() - last_control_ns < kHeartbeatTimeoutNs) return;
    regs.set(reg::kControlChannelPrivilege, 0);
    const std::lock_guard lock(mutex);
    acquiring = false;
  }

  // --- GVSP ---------------------------------------------------------------------------------

  /// One frame on the stream channel: leader, payload packets, trailer.
  void send_frame(std::uint64_t ticks, std::uint64_t frame) {
    using namespace feature;
    const std::uint32_t port = regs.get(reg::kStreamChannelPort) & 0xffff;
    const std::uint32_t destination = regs.get(reg::kStreamChannelDestination);
    if (port == 0 || destination == 0) return;
    sockaddr_in to{};
    to.sin_family = AF_INET;
    to.sin_addr.s_addr = htonl(destination);
    to.sin_port = htons(static_cast<std::uint16_t>(port));
    const std::uint32_t w = regs.get(kWidth), h = regs.get(kHeight);
    const bool chunks = regs.get(kChunkModeActive) != 0;
    // The image: a ramp that moves one grey level a frame.
    std::vector<std::uint8_t> data(static_cast<std::size_t>(w) * h);
    for (std::uint32_t y = 0; y < h; ++y)
      for (std::uint32_t x = 0; x < w; ++x)
        data[static_cast<std::size_t>(y) * w + x] = static_cast<std::uint8_t>(x + y + frame);
    if (chunks) {
      // GenICam's chunk layout: each chunk's data, then its id and length, read from the end.
      put32(data, kChunkIdImage);
      put32(data, w * h);
      const auto tag = [&](std::uint32_t id) {
        put32(data, id);
        put32(data, 8);
      };
      if (chunk_enabled(0)) {
        put64(data, ticks);
        tag(kChunkIdTimestamp);
      }
      if (chunk_enabled(1)) {
        put64(data, frame);
        tag(kChunkIdFrameId);
      }
      if (chunk_enabled(2)) {
        put64(data, std::bit_cast<std::uint64_t>(get_double(kExposureTime)));
        tag(kChunkIdExposureTime);
      }
    }
    block_id = static_cast<std::uint16_t>(block_id == 0xffff ? 1 : block_id + 1);  // never 0
    const std::uint16_t payload_type = chunks ? 0x4001 : 0x0001;
    const auto header = [&](std::uint8_t format, std::uint32_t packet_id) {
      std::vector<std::uint8_t> p(8, 0);
      put16(&p[2], block_id);
      p[4] = format;
      p[5] = static_cast<std::uint8_t>(packet_id >> 16);
      p[6] = static_cast<std::uint8_t>(packet_id >> 8);
      p[7] = static_cast<std::uint8_t>(packet_id);
      return p;
    };
    std::vector<std::uint8_t> leader = header(1, 0);
    leader.insert(leader.end(), {0, 0, static_cast<std::uint8_t>(payload_type >> 8),
                                 static_cast<std::uint8_t>(payload_type)});
    put32(leader, static_cast<std::uint32_t>(ticks >> 32));
    put32(leader, static_cast<std::uint32_t>(ticks));
    put32(leader, regs.get(kPixelFormat));
    put32(leader, w);
    put32(leader, h);
    put32(leader, regs.get(kOffsetX));
    put32(leader, regs.get(kOffsetY));
    leader.insert(leader.end(), {0, 0, 0, 0});
    send_to(stream.get(), to, leader);
    // Every payload packet but the last carries SCPS - 36 bytes (IP, UDP and GVSP headers).
    const std::uint32_t packet_size = regs.get(reg::kStreamChannelPacketSize) & 0xffff;
    const std::size_t chunk_size = packet_size > 36 + 8 ? packet_size - 36 : 1464;
    std::uint32_t packet_id = 1;
    for (std::size_t at = 0; at < data.size(); at += chunk_size, ++packet_id) {
      std::vector<std::uint8_t> p = header(3, packet_id);
      const std::size_t n = std::min(chunk_size, data.size() - at);
      p.insert(p.end(), data.begin() + static_cast<std::ptrdiff_t>(at),
               data.begin() + static_cast<std::ptrdiff_t>(at + n));
      send_to(stream.get(), to, p);
    }
    std::vector<std::uint8_t> trailer = header(2, packet_id);
    trailer.insert(trailer.end(), {0, 0, static_cast<std::uint8_t>(payload_type >> 8),
                                   static_cast<std::uint8_t>(payload_type)});
    put32(trailer, h);
    send_to(stream.get(), to, trailer);
  }

  void serve_stream() {
    std::unique_lock lock(mutex);
    while (!stop) {
      const bool triggered = regs.get(feature::kTriggerMode) == 1;
      std::optional<std::int64_t> due;
      if (acquiring && !triggered) due = next_free_run_ns;
      if (acquiring && triggered && !triggers.empty()) due = triggers.front().at_master_ns;
      const std::int64_t now = master_now();
      if (!due || *due > now) {
        const auto wait = std::chrono::nanoseconds(
            due ? std::min<std::int64_t>(*due - now, 100'000'000) : 100'000'000);
        changed.wait_for(lock, wait);
        continue;
      }
      std::uint64_t ticks = ticks_of(clock.device_ns(*due));
      if (triggered) {
        if (triggers.front().ticks) ticks = *triggers.front().ticks;  // the scheduled time
        triggers.pop_front();
      } else {
        const double fps = std::max(0.1, get_double(feature::kAcquisitionFrameRate));
        next_free_run_ns = std::max(*due + static_cast<std::int64_t>(1e9 / fps), now);
      }
      const std::uint64_t frame = options.first_frame_id + frame_id++;
      if (options.drop_every > 0 && frame_id % options.drop_every == 0) {
        ++counters.frames_dropped;
        continue;
      }
      lock.unlock();
      send_frame(ticks, frame);
      lock.lock();
      ++counters.frames_sent;
    }
  }
};

Result<std::unique_ptr<Emulator>> Emulator::start(const EmulatorOptions& options) {
  auto impl = std::make_unique<Impl>(options);
  in_addr a{};
  if (::inet_pton(AF_INET, options.address.c_str(), &a) != 1)
    return fail(options.address, "not an IPv4 address");
  impl->address = ntohl(a.s_addr);
  if (options.width < 8 || options.height < 8 || options.width % 4 != 0)
    return fail("--width/--height", "at least 8 x 8, the width a multiple of 4");
  if (!(options.fps > 0)) return fail("--fps", "must be positive");
  if (options.tick_frequency_hz == 0) return fail("--tick-hz", "must be positive");
  const std::string where = fmt::format("{}:{}", options.address, kGvcpPort);
  auto gvcp = udp_socket(impl->address, kGvcpPort, false, where);
  if (!gvcp) return tl::unexpected(gvcp.error());
  // Discovery is broadcast: every emulator on the host listens on it (SO_REUSEADDR).
  auto discovery = udp_socket(INADDR_BROADCAST, kGvcpPort, true, "255.255.255.255:3956");
  if (!discovery) return tl::unexpected(discovery.error());
  // GVSP from the device's own address: Aravis filters on it (arvgvstream.c).
  auto stream = udp_socket(impl->address, 0, false, options.address + " (GVSP)");
  if (!stream) return tl::unexpected(stream.error());
  impl->gvcp = std::move(*gvcp);
  impl->discovery = std::move(*discovery);
  impl->stream = std::move(*stream);
  impl->set_up_registers();
  Impl* p = impl.get();
  impl->gvcp_thread = std::thread([p] { p->serve_gvcp(); });
  impl->stream_thread = std::thread([p] { p->serve_stream(); });
  return std::unique_ptr<Emulator>(new Emulator(std::move(impl)));
}

Emulator::Emulator(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

Emulator::~Emulator() {
  {
    const std::lock_guard lock(impl_->mutex);
    impl_->stop = true;
    impl_->changed.notify_all();
  }
  impl_->gvcp_thread.join();
  impl_->stream_thread.join();
}

EmulatorCounters Emulator::counters() const {
  const std::lock_guard lock(impl_->mutex);
  return impl_->counters;
}

}  // namespace omnicap::test::gv
