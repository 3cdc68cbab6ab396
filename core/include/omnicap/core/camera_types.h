#pragma once
// Plain camera descriptions shared by every layer. Conventions: shared/spec/geometry.md.

#include <array>

#include <Eigen/Core>

namespace omnicap {

/// Pinhole intrinsics in pixels; OpenCV's pixel-centre convention (the top-left pixel's centre is
/// (0, 0)).
struct Intrinsics {
  int width = 0;
  int height = 0;
  double fx = 0;
  double fy = 0;
  double cx = 0;
  double cy = 0;

  bool operator==(const Intrinsics&) const = default;
};

/// OpenCV's k1 k2 p1 p2 k3 distortion model, applied to normalised coordinates before K.
struct Distortion {
  double k1 = 0, k2 = 0, p1 = 0, p2 = 0, k3 = 0;

  [[nodiscard]] bool is_zero() const { return k1 == 0 && k2 == 0 && p1 == 0 && p2 == 0 && k3 == 0; }
  [[nodiscard]] std::array<double, 5> as_array() const { return {k1, k2, p1, p2, k3}; }
  bool operator==(const Distortion&) const = default;
};

/// A rigid transform named by its frames: x_cam = rotation * X_world + translation.
struct CamFromWorld {
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();

  [[nodiscard]] Eigen::Vector3d apply(const Eigen::Vector3d& world) const {
    return rotation * world + translation;
  }
  /// The camera centre in world coordinates: C = -R^T t.
  [[nodiscard]] Eigen::Vector3d centre() const { return -rotation.transpose() * translation; }
  bool operator==(const CamFromWorld& o) const {
    return rotation == o.rotation && translation == o.translation;
  }
};

}  // namespace omnicap
