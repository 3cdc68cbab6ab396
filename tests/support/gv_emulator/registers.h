#pragma once
// The emulated camera's register space: the GigE Vision bootstrap registers (GigE Vision 2.x,
// chapter 28 "Bootstrap Registers"), the device's own feature registers that its GenICam XML
// declares (genicam_xml.h), and the XML itself in memory, as READREG/WRITEREG/READMEM/WRITEMEM
// see them. 32-bit registers, big-endian on the wire, 4-byte aligned.
//
// Writes go through `on_write` first (outside the lock, so that it may set other registers),
// which may refuse (a value out of range) or act (AcquisitionStart, PtpEnable, a latch): the
// device's behaviour lives in the emulator, the storage here.
//
// Threading: one mutex; the GVCP thread and the streaming thread both read and write.

#include <cstdint>
#include <functional>
#include <map>
#include <mutex>
#include <span>
#include <string>
#include <vector>

#include "gv_emulator/gvcp.h"

namespace omnicap::test::gv {

/// Bootstrap register addresses (section 28; those Aravis 0.8 reads and writes).
namespace reg {
inline constexpr std::uint32_t kVersion = 0x0000;
inline constexpr std::uint32_t kDeviceMode = 0x0004;
inline constexpr std::uint32_t kMacHigh = 0x0008;
inline constexpr std::uint32_t kMacLow = 0x000C;
inline constexpr std::uint32_t kInterfaceCapability = 0x0010;
inline constexpr std::uint32_t kInterfaceConfig = 0x0014;
inline constexpr std::uint32_t kCurrentIp = 0x0024;
inline constexpr std::uint32_t kCurrentSubnet = 0x0034;
inline constexpr std::uint32_t kCurrentGateway = 0x0044;
inline constexpr std::uint32_t kManufacturerName = 0x0048;  // 32 bytes
inline constexpr std::uint32_t kModelName = 0x0068;         // 32
inline constexpr std::uint32_t kDeviceVersion = 0x0088;     // 32
inline constexpr std::uint32_t kManufacturerInfo = 0x00A8;  // 48
inline constexpr std::uint32_t kSerialNumber = 0x00D8;      // 16
inline constexpr std::uint32_t kUserName = 0x00E8;          // 16
inline constexpr std::uint32_t kFirstUrl = 0x0200;          // 512
inline constexpr std::uint32_t kSecondUrl = 0x0400;         // 512
inline constexpr std::uint32_t kInterfaces = 0x0600;
inline constexpr std::uint32_t kMessageChannels = 0x0900;
inline constexpr std::uint32_t kStreamChannels = 0x0904;
inline constexpr std::uint32_t kGvcpCapability = 0x0934;
inline constexpr std::uint32_t kHeartbeatTimeout = 0x0938;
inline constexpr std::uint32_t kTickFrequencyHigh = 0x093C;
inline constexpr std::uint32_t kTickFrequencyLow = 0x0940;
inline constexpr std::uint32_t kTimestampControl = 0x0944;  // bit 0 reset, bit 1 latch
inline constexpr std::uint32_t kTimestampValueHigh = 0x0948;
inline constexpr std::uint32_t kTimestampValueLow = 0x094C;
inline constexpr std::uint32_t kControlChannelPrivilege = 0x0A00;
inline constexpr std::uint32_t kStreamChannelPort = 0x0D00;        // SCP0
inline constexpr std::uint32_t kStreamChannelPacketSize = 0x0D04;  // SCPS0
inline constexpr std::uint32_t kStreamChannelPacketDelay = 0x0D08;
inline constexpr std::uint32_t kStreamChannelDestination = 0x0D18;  // SCDA0
}  // namespace reg

class RegisterSpace {
 public:
  /// A write about to happen: return success to let it be stored, any other status to refuse.
  using OnWrite = std::function<Status(std::uint32_t address, std::uint32_t value)>;

  explicit RegisterSpace(OnWrite on_write = {}) : on_write_(std::move(on_write)) {}

  /// Sets a register without on_write (the device itself).
  void set(std::uint32_t address, std::uint32_t value);
  [[nodiscard]] std::uint32_t get(std::uint32_t address) const;
  /// A string into bytes at `address`, NUL-padded to `size`.
  void set_string(std::uint32_t address, const std::string& text, std::size_t size);
  /// Read-only memory at `address` (the XML).
  void map_memory(std::uint32_t address, std::vector<std::uint8_t> bytes);
  /// Registers that WRITEREG may not change.
  void protect(std::uint32_t address) { read_only_.emplace(address, true); }

  /// READREG: invalid_address for a register that does not exist, bad_alignment off 4 bytes.
  [[nodiscard]] Status read(std::uint32_t address, std::uint32_t& value) const;
  [[nodiscard]] Status write(std::uint32_t address, std::uint32_t value);
  /// READMEM of `size` bytes (a multiple of 4, at most 536) from registers or mapped memory.
  [[nodiscard]] Status read_memory(std::uint32_t address, std::uint32_t size,
                                   std::vector<std::uint8_t>& out) const;
  [[nodiscard]] Status write_memory(std::uint32_t address, std::span<const std::uint8_t> bytes);

 private:
  [[nodiscard]] bool exists(std::uint32_t address) const;
  mutable std::mutex mutex_;
  OnWrite on_write_;
  std::map<std::uint32_t, std::uint32_t> registers_;
  std::map<std::uint32_t, bool> read_only_;
  std::uint32_t memory_at_ = 0;
  std::vector<std::uint8_t> memory_;
};

}  // namespace omnicap::test::gv
