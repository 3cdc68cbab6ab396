// The rig's geometry as Foxglove messages (take_geometry.h).

#include "omnicap/record/take_geometry.h"

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include "omnicap/record/take_format.h"

namespace omnicap::record {

using json = nlohmann::json;

std::vector<CameraGeometry> rig_geometry(const config::Rig& rig) {
  std::vector<CameraGeometry> out;
  out.reserve(rig.cameras.size());
  for (std::size_t i = 0; i < rig.cameras.size(); ++i) {
    const config::CameraSpec& c = rig.cameras[i];
    out.push_back({c.id, c.intrinsics, c.distortion, rig.cam_from_world(i)});
  }
  return out;
}

namespace {

// JSON Schema of the fields the messages carry, written from the field tables of Foxglove's
// message schema pages (timestamp as {sec, nsec}, Vector3 {x, y, z}, Quaternion {x, y, z, w}).
constexpr const char* kTime =
    R"({"type":"object","properties":{"sec":{"type":"integer","minimum":0},)"
    R"("nsec":{"type":"integer","minimum":0,"maximum":999999999}}})";

std::string numbers(int n) {
  return R"({"type":"array","items":{"type":"number"})" +
         (n > 0 ? R"(,"minItems":)" + std::to_string(n) + R"(,"maxItems":)" + std::to_string(n)
                : std::string()) +
         "}";
}

json stamp(std::uint64_t ns) {
  return {{"sec", ns / 1'000'000'000}, {"nsec", ns % 1'000'000'000}};
}

}  // namespace

mcap::Schema camera_calibration_schema() {
  return {kCalibrationSchemaId, "foxglove.CameraCalibration", "jsonschema",
          std::string(R"({"title":"foxglove.CameraCalibration","type":"object","properties":{)") +
              R"("timestamp":)" + kTime + R"(,"frame_id":{"type":"string"},)" +
              R"("width":{"type":"integer","minimum":0},"height":{"type":"integer","minimum":0},)" +
              R"("distortion_model":{"type":"string"},"D":)" + numbers(0) + R"(,"K":)" +
              numbers(9) + R"(,"R":)" + numbers(9) + R"(,"P":)" + numbers(12) + "}}"};
}

mcap::Schema frame_transform_schema() {
  const std::string number = R"({"type":"number"})";
  const std::string vector3 = R"({"type":"object","properties":{"x":)" + number + R"(,"y":)" +
                              number + R"(,"z":)" + number + "}}";
  const std::string quaternion = R"({"type":"object","properties":{"x":)" + number + R"(,"y":)" +
                                 number + R"(,"z":)" + number + R"(,"w":)" + number + "}}";
  return {kFrameTransformSchemaId, "foxglove.FrameTransform", "jsonschema",
          std::string(R"({"title":"foxglove.FrameTransform","type":"object","properties":{)") +
              R"("timestamp":)" + kTime +
              R"(,"parent_frame_id":{"type":"string"},"child_frame_id":{"type":"string"},)" +
              R"("translation":)" + vector3 + R"(,"rotation":)" + quaternion + "}}"};
}

std::string camera_calibration_json(const CameraGeometry& camera, std::uint64_t timestamp_ns) {
  const Intrinsics& k = camera.intrinsics;
  const Distortion& d = camera.distortion;
  // Foxglove's plumb_bob is OpenCV's k1 k2 p1 p2 k3 (the rig file's `distortion`), and its
  // kannala_brandt (k1, k2, k3, k4) "matches the OpenCV fisheye model" (the rig file's `fisheye`):
  // docs.foxglove.dev/docs/sdk/schemas/camera-calibration, distortion_model.
  const json model = d.is_fisheye() ? json("kannala_brandt") : json("plumb_bob");
  const json coefficients =
      d.is_fisheye() ? json::array({d.fisheye[0], d.fisheye[1], d.fisheye[2], d.fisheye[3]})
                     : json::array({d.k1, d.k2, d.p1, d.p2, d.k3});
  const json j = {{"timestamp", stamp(timestamp_ns)},
                  {"frame_id", camera.id},
                  {"width", k.width},
                  {"height", k.height},
                  {"distortion_model", model},
                  {"D", coefficients},
                  {"K", {k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0}},
                  {"R", {1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0}},
                  {"P", {k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0}}};
  return j.dump();
}

std::string frame_transform_json(const CameraGeometry& camera, std::uint64_t timestamp_ns) {
  // x_cam = R X + t, so X = R^T x_cam - R^T t: the camera's pose in the rig (take_geometry.h).
  const Eigen::Matrix3d rig_from_cam = camera.cam_from_world.rotation.transpose();
  const Eigen::Vector3d centre = camera.cam_from_world.centre();
  Eigen::Quaterniond q(rig_from_cam);
  q.normalize();
  const json j = {{"timestamp", stamp(timestamp_ns)},
                  {"parent_frame_id", std::string(kRigFrame)},
                  {"child_frame_id", camera.id},
                  {"translation", {{"x", centre.x()}, {"y", centre.y()}, {"z", centre.z()}}},
                  {"rotation", {{"x", q.x()}, {"y", q.y()}, {"z", q.z()}, {"w", q.w()}}}};
  return j.dump();
}

}  // namespace omnicap::record
