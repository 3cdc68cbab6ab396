#pragma once
// A simulated camera on real GigE Vision, for the tests (omnicap::testing, built with them only,
// not part of the drivers): an in-process Aravis fake camera (arv_gv_fake_camera_new) whose pixels
// are a sim camera's image instead of Aravis' test ramp (arv_fake_camera_set_fill_pattern). A
// simulated ring served this way streams real GVCP/GVSP through the Aravis driver, the network
// stack and the whole capture chain.
//
// Each frame is the image converted as the sim driver converts it (make_sim_frame: the pixel
// format and size the client configured, a centred region when smaller, the client's exposure
// and gain as the sim applies them, no noise), so what arrives equals what the sim driver
// delivers for the same configuration. The GenICam side (features, timing, ids, triggers) is the
// Aravis fake's: a 2048x2048 sensor, block ids from 65400, host wall-clock timestamps.
//
// Threading: create and destroy from any one thread; the fake serves from Aravis' own threads
// (the fill runs on its streaming thread; it builds a frame the first time a size, format,
// exposure or gain is asked for, then copies).

#include <memory>
#include <string>

#include <opencv2/core.hpp>

#include "omnicap/core/error.h"

namespace omnicap::test {

class SimGvCamera {
 public:
  /// Starts a fake on `address` (an IPv4 address this host has) with `serial` (its Aravis id is
  /// "Aravis-Fake-" + serial), serving `radiance` (CV_32FC3 BGR, as sim::render_rig_camera makes
  /// it). An error names the address.
  [[nodiscard]] static Result<std::unique_ptr<SimGvCamera>> create(const std::string& address,
                                                                   const std::string& serial,
                                                                   cv::Mat radiance);
  ~SimGvCamera();
  SimGvCamera(const SimGvCamera&) = delete;
  SimGvCamera& operator=(const SimGvCamera&) = delete;

  /// Frames filled so far. Any thread.
  [[nodiscard]] std::uint64_t frames_filled() const;

 private:
  struct Impl;
  explicit SimGvCamera(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace omnicap::test
