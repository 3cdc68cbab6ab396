#include "omnicap/drivers/sim/perturb.h"

#include <algorithm>
#include <cmath>
#include <random>

#include <Eigen/Geometry>

#include "omnicap/core/ring_camera.h"

namespace omnicap::drivers::sim {
namespace {

/// A uniform double in [0, 1) from the engine's raw output (portable, unlike std distributions).
double uniform01(std::mt19937_64& engine) {
  return static_cast<double>(engine() >> 11) * 0x1.0p-53;
}

Eigen::Vector3d unit_vector(std::mt19937_64& engine) {
  const double z = 2 * uniform01(engine) - 1;
  const double azimuth = kTwoPi * uniform01(engine);
  const double ring = std::sqrt(std::max(0.0, 1 - z * z));
  return {ring * std::cos(azimuth), ring * std::sin(azimuth), z};
}

}  // namespace

config::Rig perturbed_rig(const config::Rig& rig, double max_rotation_rad, double max_translation_m,
                          std::uint64_t seed) {
  std::mt19937_64 engine(seed);
  config::Rig out = rig;
  for (std::size_t i = 0; i < out.cameras.size(); ++i) {
    config::CameraSpec& camera = out.cameras[i];
    const CamFromWorld ideal = ideal_cam_from_world(deg_to_rad(camera.alpha_deg), rig.radius_m);
    const Eigen::Vector3d axis = unit_vector(engine);
    const double angle = max_rotation_rad * uniform01(engine);
    const Eigen::Vector3d offset_direction = unit_vector(engine);
    const double offset = max_translation_m * uniform01(engine);

    CamFromWorld pose;
    pose.rotation = Eigen::AngleAxisd(angle, axis).toRotationMatrix() * ideal.rotation;
    const Eigen::Vector3d centre = ideal.centre() + offset * offset_direction;
    pose.translation = -pose.rotation * centre;
    camera.pose = pose;
  }
  return out;
}

CamFromWorld turned_on_mount(const CamFromWorld& pose, double pitch_rad, double yaw_rad,
                             double roll_rad) {
  const Eigen::Matrix3d turn = (Eigen::AngleAxisd(pitch_rad, Eigen::Vector3d::UnitX()) *
                                Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitY()) *
                                Eigen::AngleAxisd(roll_rad, Eigen::Vector3d::UnitZ()))
                                   .toRotationMatrix();
  const Eigen::Vector3d centre = pose.centre();
  CamFromWorld out;
  out.rotation = turn * pose.rotation;
  out.translation = -out.rotation * centre;
  return out;
}

}  // namespace omnicap::drivers::sim
