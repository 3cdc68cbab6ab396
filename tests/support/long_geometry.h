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

}  // namespace omnicap::test
