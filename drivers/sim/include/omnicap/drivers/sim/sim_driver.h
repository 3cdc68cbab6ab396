#pragma once
// The sim camera driver: the simulated cameras of a rig behind the Camera interface (camera.h),
// a real driver that every pipeline test, benchmark and rehearsal runs on.
//
// Images. Each camera films the scene with its real pose and lens (render.h). The images are
// rendered once, when a camera is first opened (SimSetup::cached_frames instants, looped), and
// turned into the configured pixel format at configure(): Mono8 / Mono16 (Rec. 601 luma), RGB8,
// BayerRG8 (an RGGB mosaic of the render: even rows R G R G, odd rows G B G B). Exposure and gain
// scale the image (radiance 1 fills the well at 10 ms and 0 dB), with sensor noise when
// SimSetup::noise is enabled (noisy versions are made at configure time, so a frame costs one
// copy into the pool buffer). A configured size below the sensor's is a centred region of it.
//
// Timing. Free-running cameras expose on a grid laid from the driver's epoch (its creation):
// exposure k at epoch + phase + k * period, the period as the camera's own clock measures it, so
// a drifting clock slides against the others; a camera started late joins at the next slot. A
// frame reaches the listener exposure_us + transfer_latency_us after its exposure started.
// Device timestamps follow each camera's clock (offset and drift from SimSetup), host timestamps
// the steady clock. Software trigger: trigger(sequence) exposes one frame at once (a trigger
// within a frame time of the previous one is refused as an overrun, reported with on_error).
// Hardware trigger: every camera in hardware mode on line L exposes on the pulses of
// trigger_line(L), the rig's trigger generator, on the configured edge.
//
// Faults (SimSetup cameras[].faults) happen at a camera's n-th exposure since start: drop
// (ids skipped, nothing reported), corrupt (on_lost: incomplete transfer), stall (frames held,
// up to onboard_frames, and delivered late in a burst; the rest lost, ids skipped), disconnect
// (on_error with connection_lost, state disconnected; after the duration on_back, state
// streaming, frame ids start over at first_frame_id), knock (from then on the camera films as
// if turned on its mount: its images for each knock are rendered at open too).
//
// Threading as camera.h says: control calls from one thread per camera, one driver thread per
// streaming camera; on_frame, on_lost, on_error and on_back all come from the driver thread.
// The trigger generators run a thread each while started.

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string_view>
#include <vector>

#include <opencv2/core.hpp>

#include "omnicap/config/rig.h"
#include "omnicap/config/scene.h"
#include "omnicap/config/sim_setup.h"
#include "omnicap/core/error.h"
#include "omnicap/drivers/camera.h"

namespace omnicap::drivers::sim {

/// Largest frame rate, exposure and gain a sim camera accepts.
inline constexpr double kSimMaxFrameRateHz = 1000;
inline constexpr double kSimMinExposureUs = 10;
inline constexpr double kSimMaxExposureUs = 1e6;
inline constexpr double kSimMaxGainDb = 24;
/// The exposure at which radiance 1 fills the well (at 0 dB).
inline constexpr double kSimReferenceExposureUs = 10000;
/// A pulse of the trigger generator is high this long (the falling edge comes after it).
inline constexpr std::int64_t kSimTriggerPulseNs = 100'000;

/// One camera's frame, as configure() makes it: `config` applied to `radiance` (an image of
/// render_rig_camera, CV_32FC3 BGR) with noise drawn from `rng_seed` when noise.enabled. The
/// bytes are tightly packed rows (frame_bytes(config)). Exposed for tests. Pure; any thread.
[[nodiscard]] std::vector<std::byte> make_sim_frame(const cv::Mat& radiance,
                                                    const CameraConfig& config,
                                                    const config::SimNoise& noise,
                                                    std::uint64_t rng_seed);

class SimCamera;

/// A rig's trigger generator on one line: pulses at a rate, numbered from 0 since start, seen
/// by every camera in hardware mode on that line. Control thread (start, stop, pulse); pulses()
/// from any thread.
class SimTriggerLine {
 public:
  /// Starts pulsing at rate_hz (the first pulse at once). Refused when running or rate <= 0.
  [[nodiscard]] Result<void> start(double rate_hz);
  /// Stops pulsing and waits for the generator thread; idempotent.
  void stop();
  /// One pulse now (for tests and for a caller that paces the rig itself). Refused while running.
  [[nodiscard]] Result<void> pulse();
  /// Pulses sent since the driver was made.
  [[nodiscard]] std::uint64_t pulses() const noexcept;

  ~SimTriggerLine();

 private:
  friend class SimDriver;
  friend class SimCamera;
  struct State;
  explicit SimTriggerLine(int line);
  std::unique_ptr<State> state_;
};

class SimDriver final : public CameraDriver {
 public:
  /// A driver for the cameras of `rig` whose source is the sim (rig and setup validated, setup
  /// checked against the rig: an error names the field). The scene must have passed
  /// validate_scene.
  [[nodiscard]] static Result<std::unique_ptr<SimDriver>> create(config::Rig rig,
                                                                 config::Scene scene,
                                                                 config::SimSetup setup);
  ~SimDriver() override;

  [[nodiscard]] std::string_view name() const override { return "sim"; }
  /// One camera per sim camera of the rig, in ring order; device = the camera's id.
  [[nodiscard]] Result<std::vector<CameraInfo>> discover() override;
  /// A closed camera for one of discover()'s results; every camera must be destroyed before the
  /// driver.
  [[nodiscard]] Result<std::unique_ptr<Camera>> create(const CameraInfo& info) override;

  /// The trigger generator of input line `line` (0-based, below SimSetup::trigger_lines).
  [[nodiscard]] Result<SimTriggerLine*> trigger_line(int line);

  /// The rig, the setup, and the steady-clock time of the timing grid's origin.
  [[nodiscard]] const config::Rig& rig() const noexcept;
  [[nodiscard]] const config::SimSetup& setup() const noexcept;
  [[nodiscard]] std::int64_t epoch_ns() const noexcept;

  /// The cached images of rig camera `camera` (rendered on first use: SimSetup::cached_frames
  /// radiance images, then as many again for each knock fault of the camera). Any thread.
  [[nodiscard]] Result<const std::vector<cv::Mat>*> images(std::size_t camera);

 private:
  friend class SimCamera;
  struct Impl;
  explicit SimDriver(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace omnicap::drivers::sim
