// make_rectify_map and rectify (rectify.h).

#include "omnicap/pipeline/rectify.h"

#include <cmath>
#include <string>

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>

#include "omnicap/core/ring_camera.h"

namespace omnicap::pipeline {

Result<RectifyMap> make_rectify_map(const config::Rig& rig, std::size_t camera, double scale) {
  if (camera >= rig.cameras.size()) {
    return fail("rectify", fmt::format("no camera {} in rig '{}' ({} cameras)", camera, rig.name,
                                       rig.cameras.size()));
  }
  if (!(scale > 0 && scale <= 1)) {
    return fail("scale", fmt::format("must be in (0, 1], got {}", scale));
  }
  const config::CameraSpec& spec = rig.cameras[camera];
  RectifyMap out;
  out.ideal = scaled_intrinsics(rig.ideal, scale);
  out.input = spec.intrinsics;
  out.scale = scale;
  // The input as it is remapped: shrunk by `scale` first (its pixel centres scale like the
  // intrinsics do).
  const Intrinsics source = scaled_intrinsics(spec.intrinsics, scale);
  const double sx = static_cast<double>(source.width) / spec.intrinsics.width;
  const double sy = static_cast<double>(source.height) / spec.intrinsics.height;

  // camera i's rotation times the ideal pose's inverse rotation: ideal-camera directions into
  // camera i's frame (translation does not move directions: the plane at infinity).
  const Eigen::Matrix3d cam_from_ideal =
      rig.cam_from_world(camera).rotation *
      ideal_cam_from_world(deg_to_rad(spec.alpha_deg), rig.radius_m).rotation.transpose();
  const Intrinsics& k = out.ideal;
  const Intrinsics& ki = spec.intrinsics;
  cv::Mat map(k.height, k.width, CV_32FC2);
  std::size_t seen = 0;
  for (int v = 0; v < k.height; ++v) {
    auto* row = map.ptr<cv::Vec2f>(v);
    for (int u = 0; u < k.width; ++u) {
      const Eigen::Vector3d d =
          cam_from_ideal * Eigen::Vector3d((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1);
      row[u] = cv::Vec2f(-1e6f, -1e6f);  // outside: remap's border value
      if (!(d.z() > 0)) continue;
      const Eigen::Vector2d xy = d.head<2>() / d.z();
      if (!distortion_is_monotonic_at(spec.distortion, xy)) continue;
      const Eigen::Vector2d distorted = distort_normalized(spec.distortion, xy);
      const double px = ki.fx * distorted.x() + ki.cx;
      const double py = ki.fy * distorted.y() + ki.cy;
      if (!(px >= -0.5 && px <= ki.width - 0.5 && py >= -0.5 && py <= ki.height - 0.5)) continue;
      // Full-size pixel -> pixel of the shrunk input (pixel centres: (p + 0.5) s - 0.5).
      row[u] = cv::Vec2f(static_cast<float>((px + 0.5) * sx - 0.5),
                         static_cast<float>((py + 0.5) * sy - 0.5));
      ++seen;
    }
  }
  cv::convertMaps(map, cv::noArray(), out.map_xy, out.map_frac, CV_16SC2);
  out.coverage = static_cast<double>(seen) / (static_cast<double>(k.width) * k.height);
  return out;
}

Result<void> rectify(const RectifyMap& map, const cv::Mat& input, cv::Mat& out, cv::Mat& scratch) {
  if (input.cols != map.input.width || input.rows != map.input.height) {
    return fail("rectify", fmt::format("a {}x{} frame for a {}x{} camera", input.cols, input.rows,
                                       map.input.width, map.input.height));
  }
  const cv::Mat* source = &input;
  if (map.scale < 1) {
    const Intrinsics shrunk = scaled_intrinsics(map.input, map.scale);
    cv::resize(input, scratch, cv::Size(shrunk.width, shrunk.height), 0, 0, cv::INTER_AREA);
    source = &scratch;
  }
  cv::remap(*source, out, map.map_xy, map.map_frac, cv::INTER_LINEAR, cv::BORDER_CONSTANT,
            cv::Scalar());
  return {};
}

}  // namespace omnicap::pipeline
