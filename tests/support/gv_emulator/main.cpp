// omnicap-gv-emulator: one emulated GigE Vision camera (emulator.h), for tests, benchmarks and
// scripts that stand up a rig of them (docs/aravis.md, "The GigE Vision emulator"). Built with
// the tests, installed nowhere. Serves until SIGINT or SIGTERM; prints one line when it serves.

#include <csignal>
#include <cstdio>
#include <iostream>

#include <fmt/format.h>
#include <CLI/CLI.hpp>

#include "gv_emulator/emulator.h"

namespace {
volatile std::sig_atomic_t g_stop = 0;
extern "C" void on_signal(int) {
  g_stop = 1;
}
}  // namespace

int main(int argc, char** argv) {
  using omnicap::test::gv::EmulatorOptions;
  EmulatorOptions o;
  std::string ptp = "lock";
  CLI::App app("An emulated GigE Vision camera (tests only): GVCP, GVSP, chunks, PTP, actions");
  app.add_option("--interface", o.address, "The IPv4 address to serve on")->required();
  app.add_option("--serial", o.serial, "Its serial number (at most 15 characters)")->required();
  app.add_option("--width", o.width, "Sensor width (a multiple of 4)")->capture_default_str();
  app.add_option("--height", o.height, "Sensor height")->capture_default_str();
  app.add_option("--fps", o.fps, "Free-running frame rate")->capture_default_str();
  app.add_option("--clock-offset-ms", o.clock_offset_ms, "Its clock's offset from the master")
      ->capture_default_str();
  app.add_option("--drift-ppm", o.drift_ppm, "Its clock's drift from the master, in ppm")
      ->capture_default_str();
  app.add_option("--ptp", ptp, "Once PtpEnable is set: lock, never, or lose-after:SECONDS")
      ->capture_default_str();
  app.add_flag("--chunks", o.chunks, "Chunk mode (Timestamp, FrameID, ExposureTime) on at start");
  app.add_option("--tick-hz", o.tick_frequency_hz, "Timestamp tick frequency")
      ->capture_default_str();
  app.add_option("--drop-every", o.drop_every,
                 "Take every N-th frame but never send it (its frame counter moves on)");
  app.add_option("--first-frame-id", o.first_frame_id, "The frame counter's first value")
      ->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  const auto behaviour = omnicap::test::gv::parse_ptp_behaviour(ptp);
  if (!behaviour) {
    fmt::print(stderr, "omnicap-gv-emulator: --ptp {}: lock, never or lose-after:SECONDS\n", ptp);
    return 2;
  }
  o.ptp = *behaviour;
  if (o.serial.size() > 15) {
    fmt::print(stderr, "omnicap-gv-emulator: --serial {}: at most 15 characters\n", o.serial);
    return 2;
  }
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  auto emulator = omnicap::test::gv::Emulator::start(o);
  if (!emulator) {
    fmt::print(stderr, "omnicap-gv-emulator: {}\n", emulator.error().message());
    return 1;
  }
  fmt::print("omnicap-gv-emulator: serving {} on {}:3956\n", o.serial, o.address);
  std::fflush(stdout);
  while (g_stop == 0) ::pause();
  return 0;
}
