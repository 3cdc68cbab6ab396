#pragma once
// The rig's geometry in a take, as Foxglove's 3D and Image panels read it: per camera one
// foxglove.CameraCalibration (intrinsics, distortion) and one foxglove.FrameTransform (its pose),
// JSON messages with jsonschema schemas of those names (Foxglove's message schemas: "JSON |
// foxglove.CameraCalibration", "You must use the schema names specified above"; docs.foxglove.dev,
// message-schemas/camera-calibration and frame-transform; the MCAP registry's `jsonschema` schema
// encoding and `json` message encoding, website/docs/spec/registry.md). The recorder writes them
// at the start of every segment (recorder.h; channels in take_format.h).
//
// CameraCalibration: frame_id the camera's id (the same as its RawImage's, so the Image panel
// pairs them), width and height, distortion_model "plumb_bob" with D = OpenCV's k1 k2 p1 p2 k3
// (ours, geometry.md), or for a fisheye lens "kannala_brandt" with D = OpenCV's fisheye k1 k2 k3
// k4 (Foxglove: "matches the OpenCV fisheye model"), K = [fx 0 cx; 0 fy cy; 0 0 1] row-major, R
// identity (no stereo rectification), P = [K | 0] row-major, timestamp {sec, nsec}.
//
// FrameTransform: "the position and orientation of a child frame within a parent frame": a point
// p in the child's coordinates is `rotation * p + translation` in the parent's. The parent is the
// rig ("rig": geometry.md's world, the ring's centre), the child the camera (its optical frame:
// +x right, +y down, +z forward, as ours). The rig file's pose is cam_from_world (x_cam = R X + t),
// so the message carries its inverse: rotation = R^T (as a unit quaternion x y z w) and
// translation = -R^T t, the camera's centre in the rig.
//
// Threading: pure functions.

#include <cstdint>
#include <string>
#include <vector>

#include "omnicap/config/rig.h"
#include "omnicap/core/camera_types.h"
#include "omnicap/record/mcap.h"

namespace omnicap::record {

/// One camera's calibration and pose, as the take records it.
struct CameraGeometry {
  std::string id;  ///< its frame_id
  Intrinsics intrinsics;
  Distortion distortion;
  CamFromWorld cam_from_world;
};

/// Every camera of the rig in ring order (poses: Rig::cam_from_world, the ideal one where the
/// file gives none).
[[nodiscard]] std::vector<CameraGeometry> rig_geometry(const config::Rig& rig);

[[nodiscard]] mcap::Schema camera_calibration_schema();
[[nodiscard]] mcap::Schema frame_transform_schema();

/// The foxglove.CameraCalibration JSON message of a camera, stamped `timestamp_ns` (Unix).
[[nodiscard]] std::string camera_calibration_json(const CameraGeometry& camera,
                                                  std::uint64_t timestamp_ns);
/// The foxglove.FrameTransform JSON message from the rig's frame to the camera's.
[[nodiscard]] std::string frame_transform_json(const CameraGeometry& camera,
                                               std::uint64_t timestamp_ns);

}  // namespace omnicap::record
