#pragma once
// The sim setup file: how the simulated cameras of a rig behave when they stream (the sim camera
// driver, drivers/sim/sim_driver.h): which scene they film, their clocks, sensor noise, frame
// ids, and the faults to inject. docs/sim-format.md documents the file; every field is optional,
// and a rig runs on the sim without one (SimSetup{} and the built-in indoor scene).
//
// Threading: every function here is pure or reads only the file it is given; any thread. A
// SimSetup is a plain value.

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "omnicap/config/rig.h"
#include "omnicap/config/scene.h"
#include "omnicap/core/error.h"

namespace omnicap::config {

enum class SimFaultKind : std::uint8_t {
  drop,        ///< `frames` frames vanish upstream: their ids are skipped, nothing is reported
  corrupt,     ///< `frames` transfers fail: the driver reports them lost (incomplete transfer)
  stall,       ///< delivery stops for `duration_ms`; the camera holds what it exposes meanwhile
  disconnect,  ///< the camera is gone for `duration_ms` (connection lost), then comes back
  /// The camera is turned on its mount (pitch, yaw, roll about its own x, y, z axes; its centre
  /// kept) and films so from then on: a camera knocked on set. Knocks add up.
  knock,
};

inline constexpr SimFaultKind kAllSimFaultKinds[] = {SimFaultKind::drop, SimFaultKind::corrupt,
                                                     SimFaultKind::stall, SimFaultKind::disconnect,
                                                     SimFaultKind::knock};

/// "drop", "corrupt", "stall", "disconnect", "knock". Pure; any thread.
[[nodiscard]] std::string_view to_string(SimFaultKind kind);

/// One injected fault, at the camera's `at_frame`-th exposure since start (0-based; exposures
/// that are dropped, corrupted or held count too).
struct SimFault {
  SimFaultKind kind = SimFaultKind::drop;
  std::uint64_t at_frame = 0;
  std::uint32_t frames = 1;  ///< drop, corrupt: how many frames in a row
  double duration_ms = 0;    ///< stall, disconnect: how long
  /// knock: the turn, degrees; applied as R_x(pitch) R_y(yaw) R_z(roll) on the camera side of
  /// its pose (x_cam' = that * x_cam).
  double pitch_deg = 0, yaw_deg = 0, roll_deg = 0;

  bool operator==(const SimFault&) const = default;
};

/// One camera's deviations from a perfect camera.
struct SimCameraSetup {
  std::string id;  ///< a camera of the rig
  /// The camera's clock: device time = host time + clock_offset_ms + drift_ppm of the time since
  /// the sim's epoch. A free-running camera exposes by its own clock, so with drift its frames
  /// slide against the other cameras'.
  double clock_offset_ms = 0;
  double drift_ppm = 0;
  /// Free-running: where its exposures sit in the frame period, microseconds after the rig's.
  double phase_us = 0;
  /// Gaussian jitter (standard deviation) of each exposure's start, microseconds.
  double jitter_us = 0;
  std::vector<SimFault> faults;  ///< in at_frame order

  bool operator==(const SimCameraSetup&) const = default;
};

/// Sensor noise in electrons: at exposure 10 ms and gain 0 dB, radiance 1 fills the well
/// (full_well_e electrons = the largest pixel value). Shot noise is Poisson (Gaussian of the
/// same variance), read noise Gaussian.
struct SimNoise {
  bool enabled = false;
  double full_well_e = 10000;
  double read_noise_e = 5;
  /// Distinct noisy versions made of each image at configure time; frames pick among them, so
  /// noise costs nothing per frame (16 x 1024^2 x 30 fps on 2 cores). 1..64.
  int variants = 4;
  std::uint64_t seed = 1;

  bool operator==(const SimNoise&) const = default;
};

struct SimSetup {
  /// The scene the cameras film; empty = the built-in indoor scene (default_scene()). A relative
  /// path is relative to the sim setup file.
  std::filesystem::path scene;
  double time_s = 0;  ///< scene time of the first cached frame
  /// Dynamic scenes: distinct instants rendered, cached_interval_s apart, and looped: exposure
  /// n shows instant n mod cached_frames. 1 = a still. 1..1000.
  int cached_frames = 1;
  double cached_interval_s = 1.0 / 30;
  int supersample = 1;  ///< S x S rays per pixel when rendering the cached frames; 1..16
  /// Exposure end to frame on the host (readout and transfer), microseconds.
  double transfer_latency_us = 2000;
  /// Frames a stalled camera holds in its own memory and delivers late; more are lost.
  int onboard_frames = 4;
  /// Frame ids: the first after start or a reconnect, and the cycle (65535 = GigE Vision's 16-bit
  /// block id, 1..65535 skipping 0; 0 = a 64-bit counter).
  std::uint64_t first_frame_id = 1;
  std::uint64_t frame_id_cycle = 65535;
  int trigger_lines = 1;  ///< hardware trigger inputs of every sim camera
  SimNoise noise;
  std::vector<SimCameraSetup> cameras;  ///< cameras not listed are perfect

  /// The entry for camera `id`, or a perfect camera's. Pure; any thread.
  [[nodiscard]] SimCameraSetup camera(std::string_view id) const;

  bool operator==(const SimSetup&) const = default;
};

/// Parses and validates a sim setup file's text; errors as the rig file's
/// ("sim.yaml:7:20: cameras.cam03.faults[1].kind: unknown fault 'stal' ..."). Relative scene
/// paths are kept as written. Pure; any thread.
[[nodiscard]] Result<SimSetup> parse_sim_setup(std::string_view yaml_text,
                                               std::string_view source_name);

/// Reads and parses the file at `path` (at most 16 MiB); a relative `scene` is made relative to
/// the file's folder. Reads only; any thread.
[[nodiscard]] Result<SimSetup> load_sim_setup_file(const std::filesystem::path& path);

/// Whether `setup` fits `rig`: every camera it names is in the rig. `where` names the entry.
/// Pure; any thread.
[[nodiscard]] Result<void> check_sim_setup(const SimSetup& setup, const Rig& rig,
                                           std::string_view source_name);

/// The built-in scene (config/scenes/indoor.yaml, compiled in). Any thread.
[[nodiscard]] Result<Scene> default_scene();

}  // namespace omnicap::config
