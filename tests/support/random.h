#pragma once
// Seeded random configurations for brute-force tests: failures reproduce exactly.

#include <cstdint>
#include <random>

#include <Eigen/Geometry>

namespace omnicap::test {

class Random {
 public:
  explicit Random(std::uint64_t seed = 20261214) : engine_(seed) {}

  double uniform(double lo, double hi) {
    return std::uniform_real_distribution<double>(lo, hi)(engine_);
  }
  int integer(int lo, int hi) { return std::uniform_int_distribution<int>(lo, hi)(engine_); }

  Eigen::Vector3d vector(double lo, double hi) {
    return {uniform(lo, hi), uniform(lo, hi), uniform(lo, hi)};
  }

  /// A rotation drawn uniformly (a normalised Gaussian quaternion).
  Eigen::Matrix3d rotation() {
    std::normal_distribution<double> n;
    Eigen::Quaterniond q(n(engine_), n(engine_), n(engine_), n(engine_));
    return q.normalized().toRotationMatrix();
  }

 private:
  std::mt19937_64 engine_;
};

}  // namespace omnicap::test
