#pragma once
// A GigE Vision camera of our own (issue 30), for tests and benchmarks: GVCP on ADDRESS:3956
// (discovery, READREG/WRITEREG, READMEM/WRITEMEM, ACTION_CMD; gvcp.h), the GenICam XML of
// genicam_xml.h in its memory, and GVSP frames (leader, payload, trailer; with chunks, payload
// type 0x4001 and ChunkTimestamp, ChunkFrameID and ChunkExposureTime) to the stream channel the
// host configures, timestamped by its own clock (device_clock.h) in ticks of its tick frequency.
// The layouts followed, with the sections and Aravis 0.8.26's lines they were checked against,
// are in docs/aravis.md ("The GigE Vision emulator").
//
// Frames: free-running at `fps` (TriggerMode Off), or one per TriggerSoftware or per matching
// ACTION_CMD (TriggerMode On, TriggerSource Software or Action1). A scheduled action (its time
// on the device's clock, in ticks) exposes when the device's clock reaches it, and the frame
// carries that time; one whose time has passed exposes at once (ACTION_LATE when acknowledged).
//
// Threading: start() spawns the GVCP thread and the streaming thread; the destructor stops and
// joins them. counters() may be read from any thread.

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>

#include "gv_emulator/device_clock.h"
#include "omnicap/core/error.h"

namespace omnicap::test::gv {

struct EmulatorOptions {
  std::string address;  ///< the IPv4 address to serve on (one of this host's)
  std::string serial;
  int width = 640;
  int height = 480;
  double fps = 10;
  double clock_offset_ms = 0;
  double drift_ppm = 0;
  PtpBehaviour ptp;
  bool chunks = false;  ///< chunk mode on from the start (the host may switch it too)
  std::uint64_t tick_frequency_hz = 125'000'000;
  /// Every N-th frame is taken but never sent (0: none), as a camera whose buffer overflowed:
  /// its frame counter (ChunkFrameID) moves on, its block ids do not show it.
  std::uint64_t drop_every = 0;
  /// The frame counter's first value (ChunkFrameID counts on from it; 64 bits).
  std::uint64_t first_frame_id = 1;
};

/// What the emulator did, for tests.
struct EmulatorCounters {
  std::uint64_t frames_sent = 0;
  std::uint64_t frames_dropped = 0;  ///< drop_every's
  std::uint64_t actions_matched = 0;
  std::uint64_t actions_ignored = 0;  ///< keys or mask did not match
  std::uint64_t actions_late = 0;
};

class Emulator {
 public:
  /// Binds ADDRESS:3956 and the discovery socket and starts serving. An error names the address
  /// and the socket call.
  [[nodiscard]] static Result<std::unique_ptr<Emulator>> start(const EmulatorOptions& options);
  ~Emulator();
  Emulator(const Emulator&) = delete;
  Emulator& operator=(const Emulator&) = delete;

  [[nodiscard]] EmulatorCounters counters() const;

 private:
  struct Impl;
  explicit Emulator(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace omnicap::test::gv
