#pragma once
// Long-double vectors for brute-force references: computed with more precision than the code
// under test, so that its own rounding is what a test measures.

#include <cmath>

#include <Eigen/Core>

namespace omnicap::test {

using LD = long double;
using V3 = Eigen::Matrix<LD, 3, 1>;
using M3 = Eigen::Matrix<LD, 3, 3>;
inline constexpr LD kPiL = 3.141592653589793238462643383279502884L;

/// v turned by angle about +Y (right-handed: Z turns towards X).
inline V3 turn_about_y(LD angle, const V3& v) {
  const LD c = std::cos(angle), s = std::sin(angle);
  return {c * v.x() + s * v.z(), v.y(), -s * v.x() + c * v.z()};
}

/// The line origin + t direction (a half-line where t >= 0 matters).
struct LineRay {
  V3 origin;
  V3 direction;
};

/// Where two lines come closest.
struct RayApproach {
  bool parallel = false;  ///< their directions are within the given sine: no single point
  LD t1 = 0, t2 = 0;      ///< along each line, at its closest point
  LD gap = 0;             ///< the closest approach
  V3 point = V3::Zero();  ///< midway between the two closest points
  /// The half-lines (t > 0) meet ahead of both origins.
  [[nodiscard]] bool meets() const { return !parallel && t1 > 0 && t2 > 0; }
};

/// Closest approach of lines a and b; parallel when the sine of the angle between their
/// directions is below parallel_sine.
inline RayApproach closest_approach(const LineRay& a, const LineRay& b, LD parallel_sine) {
  RayApproach m;
  const LD sine = a.direction.cross(b.direction).norm();
  if (sine < parallel_sine) {
    m.parallel = true;
    return m;
  }
  const V3 w0 = a.origin - b.origin;
  const LD c = a.direction.dot(b.direction), d = a.direction.dot(w0), e = b.direction.dot(w0);
  m.t1 = (c * e - d) / (sine * sine);
  m.t2 = (e - c * d) / (sine * sine);
  const V3 p1 = a.origin + m.t1 * a.direction, p2 = b.origin + m.t2 * b.direction;
  m.gap = (p1 - p2).norm();
  m.point = (p1 + p2) / 2;
  return m;
}

}  // namespace omnicap::test
