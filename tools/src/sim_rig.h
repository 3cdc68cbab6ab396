#pragma once
// What `omnicap capture` and `omnicap record` share: the options that pick a rig and configure
// its cameras, opening the rig's cameras (sim; Aravis for `source: {driver: aravis, device: ID}`;
// V4L2 for `source: {driver: v4l2, device: /dev/videoN}`; mixed as the rig says) into a
// CaptureSession, and running for a while with a progress line until the time is up or Ctrl-C.

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "omnicap/drivers/aravis/aravis_driver.h"
#include "omnicap/drivers/sim/sim_driver.h"
#include "omnicap/drivers/v4l2/v4l2_driver.h"
#include "omnicap/pipeline/capture_session.h"
#include "rig_source.h"

namespace omnicap::cli {

struct SimRigArgs {
  std::string rig_path;
  std::string sim_path;
  std::string scene_path;
  bool simulate = false;
  double fps = 30;
  std::string pixel_format = "Mono8";
  double exposure_us = 0;  // 0: half a frame, at most 10 ms
  double gain_db = 0;
  std::string gain_units;     // empty: the device's own gain (V4L2: device units)
  std::string white_balance;  // empty: the device's own; "auto" or a temperature in kelvin
  std::string trigger = "free-running";
  int trigger_line = 0;
  std::string trigger_edge = "rising";
  int width = 0;
  int height = 0;
  std::uint32_t buffers = 32;
  double tolerance_ms = 0;
  double deadline_ms = 0;
  std::vector<std::string> features;  // Aravis: NAME=VALUE, set on every Aravis camera
  int packet_size = 0;
  std::int64_t packet_delay_ns = 0;
  bool ptp = false;
  double ptp_tolerance_us = 5;
  double ptp_lock_timeout_s = 20;
  bool shared_clock = false;
  bool chunks = false;
  int action_lead_ms = 30;
};

/// Adds --rig, --sim, --scene, --simulate, --fps, --pixel-format, --exposure-us, --gain-db,
/// --gain-units, --white-balance, --trigger*, --width, --height, --buffers, --tolerance-ms,
/// --deadline-ms, and the Aravis cameras' --feature, --packet-size, --packet-delay-ns, --ptp,
/// --ptp-tolerance-us, --ptp-lock-timeout-s, --shared-clock, --chunks and --action-lead-ms to
/// cmd.
void add_sim_rig_options(CLI::App* cmd, SimRigArgs& a);

/// The rig's cameras, configured, in a session with these consumers (not started):
/// sim cameras on the sim driver (`driver`, null when the rig has none), Aravis cameras on
/// `aravis` (null when none), V4L2 cameras on `v4l2` (null when none; they run free, so a
/// triggered mode is refused for them when the session configures them). Throws BadInput naming
/// the file, camera or option.
struct SimRig {
  LoadedRig rig;
  std::unique_ptr<drivers::sim::SimDriver> driver;
  std::unique_ptr<drivers::aravis::AravisDriver> aravis;  // outlives the session's cameras
  std::unique_ptr<drivers::v4l2::V4l2Driver> v4l2;
  std::unique_ptr<pipeline::CaptureSession> session;
  pipeline::CaptureSettings settings;
  /// Hardware trigger mode with sim cameras: the sim's trigger generator (Aravis cameras wait
  /// for a real one).
  drivers::sim::SimTriggerLine* line = nullptr;
};
/// `latest`: latest-only consumers (the preview), ring().latest(i) in this order.
SimRig open_sim_rig(const SimRigArgs& a, std::vector<pipeline::LosslessOptions> lossless,
                    std::vector<pipeline::LatestOptions> latest = {});

/// Once `rig`'s session started: a warning on stderr (`COMMAND: warning: ...`) for each Aravis
/// camera whose receive buffer the host cut (drivers::aravis::socket_buffer_shortfall).
void warn_of_receive_buffer_shortfalls(const SimRig& rig, const char* command);

struct RunTime {
  double seconds = 0;
  bool interrupted = false;
};
/// Waits `seconds` (or until SIGINT/SIGTERM, or until `done()` says so), printing
/// progress(elapsed) on stderr: a line rewritten in place on a terminal, one line a second
/// otherwise.
RunTime run_with_progress(double seconds, const std::function<std::string(double)>& progress,
                          const std::function<bool()>& done = {});

}  // namespace omnicap::cli
