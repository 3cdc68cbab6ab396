#pragma once
// Plain camera descriptions shared by every layer. Conventions: shared/spec/geometry.md.

#include <array>
#include <string_view>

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

/// The lens model of a camera: how normalised coordinates (x/z, y/z) are distorted before K.
enum class LensModel {
  /// OpenCV's k1 k2 p1 p2 k3 (radial-tangential) model: the rig file's `distortion`.
  pinhole,
  /// OpenCV's fisheye (equidistant, Kannala-Brandt) model k1 k2 k3 k4: the rig file's `fisheye`.
  fisheye,
};

/// "pinhole" or "fisheye" ("?" outside the enum).
[[nodiscard]] constexpr std::string_view to_string(LensModel model) {
  switch (model) {
    case LensModel::pinhole:
      return "pinhole";
    case LensModel::fisheye:
      return "fisheye";
  }
  return "?";
}

/// A camera's lens: its model and that model's coefficients, applied to normalised coordinates
/// before K. The pinhole model's k1 k2 p1 p2 k3 are all zero for a fisheye lens, and the fisheye
/// coefficients all zero for a pinhole one. Note that a fisheye lens with zero coefficients is the
/// equidistant projection, not the identity: ask is_identity(), not whether numbers are zero.
struct Distortion {
  double k1 = 0, k2 = 0, p1 = 0, p2 = 0, k3 = 0;  // pinhole model
  LensModel model = LensModel::pinhole;
  /// The fisheye model's k1 k2 k3 k4 (docs.opencv.org/4.6.0/db/d58/group__calib3d__fisheye.html):
  /// theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8).
  std::array<double, 4> fisheye{};

  /// A fisheye lens with coefficients k1 k2 k3 k4.
  [[nodiscard]] static Distortion fisheye_lens(const std::array<double, 4>& k) {
    Distortion d;
    d.model = LensModel::fisheye;
    d.fisheye = k;
    return d;
  }
  [[nodiscard]] bool is_fisheye() const { return model == LensModel::fisheye; }
  /// Whether the lens maps every normalised point to itself (a pinhole lens without distortion).
  [[nodiscard]] bool is_identity() const {
    return model == LensModel::pinhole && k1 == 0 && k2 == 0 && p1 == 0 && p2 == 0 && k3 == 0;
  }
  /// The pinhole model's coefficients in OpenCV's order k1 k2 p1 p2 k3.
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
