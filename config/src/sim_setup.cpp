// The sim setup's values: names, the per-camera lookup, range checks, and the built-in scene.

#include "omnicap/config/sim_setup.h"

#include "sim_setup_internal.h"

#include <cmath>
#include <string>
#include <utility>

#include <fmt/format.h>

namespace omnicap::config {
namespace {

/// "<source>: <path>", or the path alone without a source.
std::string at(std::string_view source, const std::string& path) {
  return source.empty() ? path : fmt::format("{}: {}", source, path);
}

}  // namespace

std::string_view to_string(SimFaultKind kind) {
  switch (kind) {
    case SimFaultKind::drop:
      return "drop";
    case SimFaultKind::corrupt:
      return "corrupt";
    case SimFaultKind::stall:
      return "stall";
    case SimFaultKind::disconnect:
      return "disconnect";
    case SimFaultKind::knock:
      return "knock";
  }
  return "?";
}

SimCameraSetup SimSetup::camera(std::string_view id) const {
  for (const SimCameraSetup& c : cameras) {
    if (c.id == id) return c;
  }
  SimCameraSetup perfect;
  perfect.id = std::string(id);
  return perfect;
}

namespace detail {

// `where` is the field path alone: the parser turns it into a line and column.
Result<void> check_sim_values(const SimSetup& setup) {
  auto in = [](double v, double lo, double hi) { return std::isfinite(v) && v >= lo && v <= hi; };
  if (!in(setup.time_s, -1e6, 1e6)) {
    return fail("sim.time_s", fmt::format("must be in [-1e6, 1e6] seconds, got {}", setup.time_s));
  }
  if (setup.cached_frames < 1 || setup.cached_frames > 1000) {
    return fail("sim.cached_frames",
                fmt::format("must be in [1, 1000], got {}", setup.cached_frames));
  }
  if (!in(setup.cached_interval_s, 1e-6, 3600)) {
    return fail("sim.cached_interval_s",
                fmt::format("must be in [1e-6, 3600] seconds, got {}", setup.cached_interval_s));
  }
  if (setup.supersample < 1 || setup.supersample > 16) {
    return fail("sim.supersample", fmt::format("must be in [1, 16], got {}", setup.supersample));
  }
  if (!in(setup.transfer_latency_us, 0, 1e7)) {
    return fail("sim.transfer_latency_us",
                fmt::format("must be in [0, 1e7], got {}", setup.transfer_latency_us));
  }
  if (setup.onboard_frames < 0 || setup.onboard_frames > 1024) {
    return fail("sim.onboard_frames",
                fmt::format("must be in [0, 1024], got {}", setup.onboard_frames));
  }
  if (setup.trigger_lines < 0 || setup.trigger_lines > 16) {
    return fail("sim.trigger_lines",
                fmt::format("must be in [0, 16], got {}", setup.trigger_lines));
  }
  if (setup.frame_id_cycle == 1) {
    return fail("sim.frame_id.cycle", "must be 0 (no wrap), 65535 (GigE Vision) or at least 2");
  }
  const bool gige = setup.frame_id_cycle == 65535;
  if (gige ? (setup.first_frame_id < 1 || setup.first_frame_id > 65535)
           : (setup.frame_id_cycle != 0 && setup.first_frame_id >= setup.frame_id_cycle)) {
    return fail("sim.frame_id.first",
                gige ? fmt::format("must be in [1, 65535] (GigE Vision ids skip 0), got {}",
                                   setup.first_frame_id)
                     : fmt::format("must be below the cycle {}, got {}", setup.frame_id_cycle,
                                   setup.first_frame_id));
  }
  const SimNoise& noise = setup.noise;
  if (!in(noise.full_well_e, 1, 1e7)) {
    return fail("sim.noise.full_well_e",
                fmt::format("must be in [1, 1e7] electrons, got {}", noise.full_well_e));
  }
  if (!in(noise.read_noise_e, 0, 1e5)) {
    return fail("sim.noise.read_noise_e",
                fmt::format("must be in [0, 1e5] electrons, got {}", noise.read_noise_e));
  }
  if (noise.variants < 1 || noise.variants > 64) {
    return fail("sim.noise.variants", fmt::format("must be in [1, 64], got {}", noise.variants));
  }
  for (std::size_t i = 0; i < setup.cameras.size(); ++i) {
    const SimCameraSetup& c = setup.cameras[i];
    const std::string path = fmt::format("cameras.{}", c.id);
    for (std::size_t j = 0; j < i; ++j) {
      if (setup.cameras[j].id == c.id) {
        return fail(path, fmt::format("camera '{}' is listed twice", c.id));
      }
    }
    if (!in(c.clock_offset_ms, -1e12, 1e12)) {
      return fail(path + ".clock_offset_ms",
                  fmt::format("must be finite, got {}", c.clock_offset_ms));
    }
    if (!in(c.drift_ppm, -1e4, 1e4)) {
      return fail(path + ".drift_ppm", fmt::format("must be in [-1e4, 1e4], got {}", c.drift_ppm));
    }
    if (!in(c.phase_us, -1e6, 1e6)) {
      return fail(path + ".phase_us", fmt::format("must be in [-1e6, 1e6], got {}", c.phase_us));
    }
    if (!in(c.jitter_us, 0, 1e6)) {
      return fail(path + ".jitter_us", fmt::format("must be in [0, 1e6], got {}", c.jitter_us));
    }
    for (std::size_t k = 0; k < c.faults.size(); ++k) {
      const SimFault& f = c.faults[k];
      const std::string fault = fmt::format("{}.faults[{}]", path, k);
      if (k > 0 && f.at_frame < c.faults[k - 1].at_frame) {
        return fail(fault + ".at_frame",
                    fmt::format("faults must be in at_frame order: {} comes after {}", f.at_frame,
                                c.faults[k - 1].at_frame));
      }
      const bool timed = f.kind == SimFaultKind::stall || f.kind == SimFaultKind::disconnect;
      if (timed && !in(f.duration_ms, 0, 3.6e6)) {
        return fail(fault + ".duration_ms",
                    fmt::format("must be in [0, 3.6e6] ms, got {}", f.duration_ms));
      }
      if (f.kind == SimFaultKind::knock) {
        for (const auto& [name, deg] :
             {std::pair{"pitch_deg", f.pitch_deg}, std::pair{"yaw_deg", f.yaw_deg},
              std::pair{"roll_deg", f.roll_deg}}) {
          if (!in(deg, -45, 45)) {
            return fail(fault + "." + name,
                        fmt::format("must be in [-45, 45] degrees, got {}", deg));
          }
        }
        if (f.pitch_deg == 0 && f.yaw_deg == 0 && f.roll_deg == 0) {
          return fail(fault, "a knock turns the camera: give pitch_deg, yaw_deg or roll_deg");
        }
        continue;
      }
      if (!timed && (f.frames < 1 || f.frames > 1'000'000)) {
        return fail(fault + ".frames", fmt::format("must be in [1, 1000000], got {}", f.frames));
      }
    }
  }
  return {};
}

}  // namespace detail

Result<void> check_sim_setup(const SimSetup& setup, const Rig& rig, std::string_view source_name) {
  for (const SimCameraSetup& c : setup.cameras) {
    if (!rig.camera_index(c.id)) {
      return fail(at(source_name, "cameras." + c.id),
                  fmt::format("no camera '{}' in rig '{}'", c.id, rig.name));
    }
  }
  if (auto ok = detail::check_sim_values(setup); !ok) {
    return fail(at(source_name, ok.error().where), ok.error().reason);
  }
  return {};
}

Result<Scene> default_scene() {
  static constexpr const char* kText =
#include "default_scene_text.inc"
      ;
  static const Result<Scene> scene = parse_scene(kText, OMNICAP_DEFAULT_SCENE_PATH);
  return scene;
}

}  // namespace omnicap::config
