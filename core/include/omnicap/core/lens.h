#pragma once
// The lens models of camera_types.h as one templated formula, so that the projection of
// ring_camera.h and automatic differentiation (Ceres' Jets, in calib/) share it. Pure; any
// thread.

#include <cmath>

#include "omnicap/core/camera_types.h"

namespace omnicap {

/// Distorts normalised coordinates (x, y) = (X/Z, Y/Z) by lens d into (xd, yd), before K.
/// - pinhole: OpenCV's k1 k2 p1 p2 k3 model.
/// - fisheye: OpenCV's equidistant model
///   (docs.opencv.org/4.6.0/db/d58/group__calib3d__fisheye.html): r = |(x, y)|,
///   theta = atan(r), theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8),
///   (xd, yd) = (theta_d / r) (x, y), with the limit 1 of theta_d / r at r = 0.
/// T is double or a type that behaves like it (a Ceres Jet).
template <typename T>
void apply_lens(const Distortion& d, const T& x, const T& y, T& xd, T& yd) {
  using std::atan;
  using std::sqrt;
  const T r2 = x * x + y * y;
  if (d.model == LensModel::fisheye) {
    const auto& k = d.fisheye;
    T scale;
    // Near the axis sqrt's derivative is infinite and atan(r) / r is 0 / 0: there
    // theta_d / r = 1 + (k1 - 1/3) r^2 + O(r^4), exact to double precision below 1e-14.
    if (r2 < T(1e-14)) {
      scale = T(1) + (T(k[0]) - T(1.0 / 3.0)) * r2;
    } else {
      const T r = sqrt(r2);
      const T theta = atan(r);
      const T t2 = theta * theta;
      const T poly = T(1) + t2 * (T(k[0]) + t2 * (T(k[1]) + t2 * (T(k[2]) + t2 * T(k[3]))));
      scale = theta * poly / r;
    }
    xd = x * scale;
    yd = y * scale;
    return;
  }
  const T radial = T(1) + r2 * (T(d.k1) + r2 * (T(d.k2) + r2 * T(d.k3)));
  xd = x * radial + T(2 * d.p1) * x * y + T(d.p2) * (r2 + T(2) * x * x);
  yd = y * radial + T(d.p1) * (r2 + T(2) * y * y) + T(2 * d.p2) * x * y;
}

/// The fisheye model's theta_d(theta) = theta (1 + k1 theta^2 + ... + k4 theta^8) and its
/// derivative 1 + 3 k1 theta^2 + 5 k2 theta^4 + 7 k3 theta^6 + 9 k4 theta^8.
struct FisheyeRadius {
  double value = 0;
  double slope = 0;
};
[[nodiscard]] inline FisheyeRadius fisheye_radius(const Distortion& d, double theta) {
  const auto& k = d.fisheye;
  const double t2 = theta * theta;
  return {theta * (1 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3])))),
          1 + t2 * (3 * k[0] + t2 * (5 * k[1] + t2 * (7 * k[2] + t2 * 9 * k[3])))};
}

}  // namespace omnicap
