#pragma once
// The emulated camera's GenICam XML (GenApi schema 1.1: Aravis 0.8.26 then reads and writes
// every feature with READMEM/WRITEMEM) and the addresses of the feature registers it declares.
// Standard feature names (SFNC 2.x): the image format, acquisition and triggers (TriggerSource
// Software or Action1), ExposureTime, Gain, AcquisitionFrameRate, chunks (ChunkModeActive,
// ChunkSelector, ChunkEnable, ChunkTimestamp, ChunkFrameID, ChunkExposureTime through chunk
// ports), PTP (PtpEnable, PtpStatus, PtpDataSetLatch, PtpOffsetFromMaster), the timestamp
// (GevTimestampTickFrequency, TimestampLatch, TimestampLatchValue) and actions
// (ActionDeviceKey, ActionSelector, ActionGroupKey, ActionGroupMask; bootstrap 0x090C and
// 0x9800 + 16 i, as Wireshark's GVCP dissector names them).

#include <cstdint>
#include <string>

namespace omnicap::test::gv {

namespace feature {
inline constexpr std::uint32_t kWidth = 0x20000;
inline constexpr std::uint32_t kHeight = 0x20004;
inline constexpr std::uint32_t kOffsetX = 0x20008;
inline constexpr std::uint32_t kOffsetY = 0x2000C;
inline constexpr std::uint32_t kSensorWidth = 0x20010;
inline constexpr std::uint32_t kSensorHeight = 0x20014;
inline constexpr std::uint32_t kPixelFormat = 0x20018;
inline constexpr std::uint32_t kPayloadSize = 0x2001C;
inline constexpr std::uint32_t kAcquisitionMode = 0x20020;
inline constexpr std::uint32_t kAcquisitionStart = 0x20024;
inline constexpr std::uint32_t kAcquisitionStop = 0x20028;
inline constexpr std::uint32_t kTriggerSelector = 0x2002C;
inline constexpr std::uint32_t kTriggerMode = 0x20030;
inline constexpr std::uint32_t kTriggerSource = 0x20034;  // 0 Software, 1 Action1, 2 Action0
inline constexpr std::uint32_t kTriggerSoftware = 0x20038;
inline constexpr std::uint32_t kTlParamsLocked = 0x2003C;
inline constexpr std::uint32_t kExposureTime = 0x20040;          // IEEE double, us
inline constexpr std::uint32_t kGain = 0x20048;                  // IEEE double, dB
inline constexpr std::uint32_t kAcquisitionFrameRate = 0x20050;  // IEEE double, Hz
inline constexpr std::uint32_t kChunkModeActive = 0x20060;
inline constexpr std::uint32_t kChunkSelector = 0x20064;  // 0 Timestamp, 1 FrameID, 2 ExposureTime
inline constexpr std::uint32_t kChunkEnable = 0x20068;    // + 4 * selector
inline constexpr std::uint32_t kPtpEnable = 0x20080;
inline constexpr std::uint32_t kPtpDataSetLatch = 0x20084;
inline constexpr std::uint32_t kPtpStatus = 0x20088;            // latched; IEEE 1588 port state
inline constexpr std::uint32_t kPtpOffsetFromMaster = 0x20090;  // latched; 8 bytes, signed ns
inline constexpr std::uint32_t kActionDeviceKey = 0x090C;
inline constexpr std::uint32_t kActionGroupKey = 0x9800;   // + 16 * selector
inline constexpr std::uint32_t kActionGroupMask = 0x9804;  // + 16 * selector
inline constexpr std::uint32_t kXmlAddress = 0x100000;
}  // namespace feature

/// IEEE 1588 port states as PtpStatus' values (IEEE 1588-2008, 8.2.5.3.1 portState).
inline constexpr std::uint32_t kPortListening = 4;
inline constexpr std::uint32_t kPortUncalibrated = 8;
inline constexpr std::uint32_t kPortSlave = 9;
inline constexpr std::uint32_t kPortDisabled = 3;

/// Chunk ids of the chunk ports, and of the image wrapped as the first chunk.
inline constexpr std::uint32_t kChunkIdImage = 0xA0000000;
inline constexpr std::uint32_t kChunkIdTimestamp = 0xA0000001;
inline constexpr std::uint32_t kChunkIdFrameId = 0xA0000002;
inline constexpr std::uint32_t kChunkIdExposureTime = 0xA0000003;

inline constexpr std::uint32_t kMono8 = 0x01080001;  // PFNC

/// The XML, with the model name and the sensor's size written in.
[[nodiscard]] std::string genicam_xml(const std::string& model, int sensor_width,
                                      int sensor_height);

}  // namespace omnicap::test::gv
