// open_rig_cameras (rig_cameras.h): the drivers a rig needs and its cameras in ring order.

#include "omnicap/pipeline/rig_cameras.h"

#include <fmt/core.h>

#include "omnicap/config/scene.h"
#include "omnicap/config/sim_setup.h"

namespace omnicap::pipeline {

std::function<Result<std::unique_ptr<drivers::RigTrigger>>(
    const std::vector<std::unique_ptr<drivers::Camera>>&, std::size_t)>
action_trigger_factory(const drivers::aravis::AravisDriver* aravis) {
  return [aravis](const std::vector<std::unique_ptr<drivers::Camera>>& cameras,
                  std::size_t time_source) -> Result<std::unique_ptr<drivers::RigTrigger>> {
    std::vector<drivers::aravis::AravisCamera*> typed;
    for (const auto& camera : cameras) {
      auto* a = dynamic_cast<drivers::aravis::AravisCamera*>(camera.get());
      if (a == nullptr || aravis == nullptr) {
        return fail(camera->info().driver + ":" + camera->info().device,
                    "trigger action: action commands are GigE Vision's, and this camera is not "
                    "an Aravis one");
      }
      typed.push_back(a);
    }
    return aravis->action_trigger(typed, typed.at(time_source));
  };
}

Result<RigCameras> open_rig_cameras(config::Rig& rig, const std::string& label,
                                    const RigCameraOptions& options) {
  RigCameras out;
  bool any_sim = false;
  bool any_aravis = false;
  for (config::CameraSpec& c : rig.cameras) {
    if (options.simulate) c.source = {config::Driver::sim, ""};
    if (c.source.driver == config::Driver::v4l2 && !out.v4l2) {
      out.v4l2 = std::make_unique<drivers::v4l2::V4l2Driver>();
    }
    any_sim = any_sim || c.source.driver == config::Driver::sim;
    any_aravis = any_aravis || c.source.driver == config::Driver::aravis;
  }
  if (!options.aravis.features.empty() && !any_aravis) {
    return fail("features", "the rig has no aravis camera to set them on");
  }
  if (any_sim) {
    config::SimSetup setup;
    if (!options.sim_path.empty()) {
      auto loaded = config::load_sim_setup_file(options.sim_path);
      if (!loaded) return tl::unexpected(loaded.error());
      setup = std::move(*loaded);
      if (auto ok = config::check_sim_setup(setup, rig, options.sim_path); !ok) {
        return tl::unexpected(ok.error());
      }
    }
    const std::string scene_path =
        !options.scene_path.empty() ? options.scene_path : setup.scene.string();
    auto scene = scene_path.empty() ? config::default_scene() : config::load_scene_file(scene_path);
    if (!scene) return tl::unexpected(scene.error());
    auto driver = drivers::sim::SimDriver::create(rig, std::move(*scene), setup);
    if (!driver) return tl::unexpected(driver.error());
    out.sim = std::move(*driver);
  }
  if (any_aravis) {
    auto driver = drivers::aravis::AravisDriver::create(options.aravis);
    if (!driver) return tl::unexpected(driver.error());
    out.aravis = std::move(*driver);
  }

  // Render what the sim cameras film before any clock starts.
  const std::size_t n = rig.cameras.size();
  if (out.sim) {
    for (std::size_t i = 0; i < n; ++i) {
      if (rig.cameras[i].source.driver != config::Driver::sim) continue;
      if (options.cancelled && options.cancelled()) {
        return fail(label, "opening the cameras was cancelled");
      }
      if (options.rendering) options.rendering(i + 1, n);
      if (auto images = out.sim->images(i); !images) return tl::unexpected(images.error());
    }
  }

  std::vector<drivers::CameraInfo> sim_infos;
  if (out.sim) {
    auto infos = out.sim->discover();
    if (!infos) return tl::unexpected(infos.error());
    sim_infos = std::move(*infos);
  }
  for (std::size_t i = 0; i < n; ++i) {
    const config::CameraSpec& c = rig.cameras[i];
    const std::string where = fmt::format("{}: cameras[{}] ({})", label, i, c.id);
    Result<std::unique_ptr<drivers::Camera>> camera =
        fail(where, "no camera of the sim driver has this id");
    if (c.source.driver == config::Driver::v4l2) {
      auto info = out.v4l2->probe(c.source.device);
      if (!info) return fail(where, info.error().message());
      camera = out.v4l2->create(*info);
    } else if (c.source.driver == config::Driver::aravis) {
      auto info = out.aravis->find(c.source.device);
      if (!info) return fail(where, info.error().message());
      // The rig file's own features of this camera (source.features) come after the
      // driver-wide ones (--feature, the daemon config).
      std::vector<drivers::aravis::Feature> features;
      for (const auto& [name, value] : c.source.features) features.push_back({name, value});
      auto typed = out.aravis->create_camera(*info, std::move(features));
      if (!typed) return fail(where, typed.error().message());
      camera = std::unique_ptr<drivers::Camera>(std::move(*typed));
    } else {
      for (const drivers::CameraInfo& info : sim_infos) {
        if (info.device == c.id) camera = out.sim->create(info);
      }
    }
    if (!camera) return fail(where, camera.error().message());
    out.cameras.push_back(std::move(*camera));
  }
  return out;
}

}  // namespace omnicap::pipeline
