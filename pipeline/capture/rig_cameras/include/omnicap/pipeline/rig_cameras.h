#pragma once
// Opening the cameras of a rig, each from the driver its `source` names (sim; Aravis for
// `source: {driver: aravis, device: ID}`; V4L2 for `{driver: v4l2, device: /dev/videoN}`; mixed
// as the rig says), in ring order, ready for a CaptureSession. `omnicap capture`, `omnicap
// record` and omnicapd share it (it moved here from tools/ so that the daemon need not use
// tools/).
//
// Threading: open_rig_cameras() from one control thread; the drivers it returns must outlive
// the cameras (destroy the session first), and their own rules apply afterwards.

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "omnicap/config/rig.h"
#include "omnicap/core/error.h"
#include "omnicap/drivers/aravis/aravis_driver.h"
#include "omnicap/drivers/camera.h"
#include "omnicap/drivers/sim/sim_driver.h"
#include "omnicap/drivers/v4l2/v4l2_driver.h"

namespace omnicap::pipeline {

struct RigCameraOptions {
  /// Run every camera on the sim, whatever its driver (a rehearsal of the real rig).
  bool simulate = false;
  /// The sim setup file (docs/sim-format.md) and the scene file; empty: none / the setup's
  /// scene, else the built-in indoor scene.
  std::string sim_path;
  std::string scene_path;
  /// Features and stream tuning for the Aravis cameras.
  drivers::aravis::AravisOptions aravis;
  /// Called while the sim cameras' images are rendered (camera i+1 of n), before any clock
  /// starts; may be empty.
  std::function<void(std::size_t done, std::size_t total)> rendering;
  /// Asked before each sim camera's images are rendered: true gives up (an error that says so),
  /// so that a daemon told to stop need not wait for the whole rig; may be empty.
  std::function<bool()> cancelled;
};

/// The rig's cameras, closed, in ring order, and the drivers they came from (null when the rig
/// has no camera of that driver).
struct RigCameras {
  std::unique_ptr<drivers::sim::SimDriver> sim;
  std::unique_ptr<drivers::aravis::AravisDriver> aravis;
  std::unique_ptr<drivers::v4l2::V4l2Driver> v4l2;
  std::vector<std::unique_ptr<drivers::Camera>> cameras;
};

/// CaptureSettings::make_rig_trigger for a rig whose cameras are all on `aravis` (action
/// commands are GigE Vision's): an error names a camera of another driver. `aravis` may be null
/// (no Aravis camera: every camera is named). The driver must outlive the trigger.
[[nodiscard]] std::function<Result<std::unique_ptr<drivers::RigTrigger>>(
    const std::vector<std::unique_ptr<drivers::Camera>>&, std::size_t)>
action_trigger_factory(const drivers::aravis::AravisDriver* aravis);

/// Opens the drivers and creates one camera per rig camera (`rig` is changed to the sim when
/// options.simulate). `label` names the rig file in errors: "<label>: cameras[3] (cam03): ...".
/// Renders the sim cameras' images first (seconds for a 16-camera rig).
[[nodiscard]] Result<RigCameras> open_rig_cameras(config::Rig& rig, const std::string& label,
                                                  const RigCameraOptions& options);

}  // namespace omnicap::pipeline
