#include "omnicap/core/spatial_sampling.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include <fmt/core.h>

#include "omnicap/core/ring_camera.h"

namespace omnicap {
namespace {

constexpr double kEps = std::numeric_limits<double>::epsilon();
constexpr int kMaxSize = 1'000'000;

}  // namespace

std::string_view to_string(SamplingCase c) {
  return c == SamplingCase::outward ? "outward" : "inward";
}

Result<SymmetricPair> SymmetricPair::make(int width, int height, double off_axis, double omega_rad,
                                          std::optional<SensorScale> scale) {
  if (width < 1 || width > kMaxSize)
    return fail("width", fmt::format("must be in [1, {}], got {}", kMaxSize, width));
  if (height < 1 || height > kMaxSize)
    return fail("height", fmt::format("must be in [1, {}], got {}", kMaxSize, height));
  if (!std::isfinite(off_axis) || off_axis < 0)
    return fail("radius",
                fmt::format("off-axis distance R must be finite and >= 0, got {}", off_axis));
  if (!std::isfinite(omega_rad) || omega_rad < -8 * kEps || omega_rad > kPi * (1 + 8 * kEps))
    return fail(
        "omega",
        fmt::format("the right camera's principal angle must be in [0, 180] degrees, got {} "
                    "degrees (for a larger one swap the cameras: use 360 - omega)",
                    rad_to_deg(omega_rad)));
  if (scale) {
    if (!std::isfinite(scale->focal) || scale->focal <= 0)
      return fail("focal", fmt::format("must be finite and > 0, got {}", scale->focal));
    if (!std::isfinite(scale->pixel) || scale->pixel <= 0)
      return fail("pixel", fmt::format("must be finite and > 0, got {}", scale->pixel));
  }
  return SymmetricPair(width, height, off_axis, std::clamp(omega_rad, 0.0, kPi), scale);
}

SymmetricPair::SymmetricPair(int width, int height, double r, double omega,
                             std::optional<SensorScale> scale)
    : width_(width), height_(height), off_axis_(r), omega_(omega), scale_(std::move(scale)) {
  // q = 2 (omega mod pi) / gamma = (omega mod pi) W / pi, snapped to a multiple of 1/2 when within
  // rounding of one: an integer q puts layer q at infinity (parallel rays), and q - W / 2 an
  // integer puts that layer on the rays' common tangent point (collinear rays).
  double q = omega_ * width_ / kPi;
  const double nearest_half = std::round(2 * q) / 2;
  if (std::abs(q - nearest_half) <= 16 * kEps * std::max(1.0, q)) q = nearest_half;
  if (q >= width_) q = 0;  // omega = pi: omega mod pi = 0
  layer_quotient_ = q;
  quotient_is_integer_ = q == std::floor(q);
  const double tangent_layer = q - width_ / 2.0;
  collinear_layer_ = tangent_layer >= 1 && tangent_layer == std::floor(tangent_layer)
                         ? static_cast<int>(tangent_layer)
                         : 0;
}

double SymmetricPair::angular_unit() const {
  return kTwoPi / width_;
}

SamplingCase SymmetricPair::sampling_case() const {
  return omega_ <= kPi / 2 ? SamplingCase::outward : SamplingCase::inward;
}

int SymmetricPair::k_max() const {
  return static_cast<int>(std::floor(layer_quotient_));
}

std::int64_t SymmetricPair::resolution() const {
  return std::int64_t{width_} * height_ * k_max();
}

std::int64_t SymmetricPair::finite_resolution() const {
  if (off_axis_ == 0) return 0;
  const int layers =
      k_max() - (quotient_is_integer_ && k_max() > 0 ? 1 : 0) - (collinear_layer_ > 0 ? 1 : 0);
  return std::int64_t{width_} * height_ * layers;
}

std::optional<std::string> SymmetricPair::no_samples_reason() const {
  if (k_max() == 0) {
    if (omega_ == 0 || layer_quotient_ == 0)
      return std::string(
          "omega = 0 or 180 degrees: the two panoramas' rays never meet (Huang Prop. 3.1)");
    return fmt::format(
        "omega = {} degrees is below half an angular unit gamma = 360 / W degrees: no two rays "
        "meet",
        rad_to_deg(omega_));
  }
  if (off_axis_ == 0)
    return std::string(
        "R = 0: a single-centre pair, every ray passes through the centre, so no depth is sampled");
  if (finite_resolution() == 0)
    return std::string(
        "no depth layer has a single finite sample (its rays are parallel or collinear)");
  return std::nullopt;
}

std::optional<double> SymmetricPair::sample_free_radius() const {
  if (no_samples_reason()) return std::nullopt;
  if (sampling_case() == SamplingCase::outward) return off_axis_;
  return off_axis_ * std::sin(kPi - omega_);
}

double SymmetricPair::sin_parallax(int k) const {
  return std::sin((layer_quotient_ - k) * (kPi / width_));
}

DepthLayer SymmetricPair::layer(int k) const {
  DepthLayer layer;
  layer.k = k;
  const int kmax = k_max();
  if (k < 0) {
    layer.reason = "k must be >= 1";
    return layer;
  }
  if (k == 0) {
    layer.reason = "k = 0 is the base circle: projection centres, not samples";
    return layer;
  }
  if (k > kmax) {
    layer.reason = fmt::format("past k_max = {}", kmax);
    return layer;
  }
  if (off_axis_ == 0) {
    layer.reason = "R = 0: every ray passes through the single centre";
    return layer;
  }
  const double gamma = angular_unit();
  const double sin_w = std::sin(omega_);
  const double sin_k = sin_parallax(k);
  if (!(sin_k > 0)) {
    layer.reason = "the rays are parallel: the layer is at infinite depth";
    return layer;
  }
  if (k == collinear_layer_) {
    layer.reason =
        "the two rays lie on one line, tangent to the inner cylinder at the same point: they share "
        "a segment, so no single sample";
    return layer;
  }
  const double depth = off_axis_ * sin_w / sin_k;
  if (!std::isfinite(depth)) {
    layer.reason = "the depth overflows";
    return layer;
  }
  layer.valid = true;
  layer.depth = depth;
  layer.ray_distance = off_axis_ * std::sin(k * gamma / 2) / sin_k;
  layer.horizontal = 2 * off_axis_ * sin_w * std::sin(gamma / 2) / sin_k;
  if (scale_) layer.vertical = scale_->pixel * layer.ray_distance / scale_->focal;
  if (k + 2 <= kmax) {
    const double sin_k2 = sin_parallax(k + 2);
    if (sin_k2 > 0 && k + 2 != collinear_layer_) {
      // D_{k+2} - D_k = R sin w (sin e_k - sin e_{k+2}) / (sin e_k sin e_{k+2}) with
      // sin e_k - sin e_{k+2} = 2 cos(e_{k+1}) sin(gamma / 2): no cancellation.
      const double cos_k1 = std::cos((layer_quotient_ - (k + 1)) * (kPi / width_));
      const double step = 2 * off_axis_ * sin_w * cos_k1 * std::sin(gamma / 2) / (sin_k * sin_k2);
      if (std::isfinite(step)) layer.depth_step = std::abs(step);
    }
  }
  return layer;
}

SymmetricPair::DistancesAtDepth SymmetricPair::distances_at_depth(double depth) const {
  DistancesAtDepth d;
  const double r_sin_w = off_axis_ * std::sin(omega_);
  if (!std::isfinite(depth) || depth < r_sin_w) return d;
  const double gamma = angular_unit();
  const double root = std::sqrt(depth * depth - r_sin_w * r_sin_w);
  d.horizontal = 2 * depth * std::sin(gamma / 2);
  if (scale_) d.vertical = (scale_->pixel / scale_->focal) * (root - off_axis_ * std::cos(omega_));
  const double den = r_sin_w * std::cos(gamma) - std::sin(gamma) * root;
  if (den > 0) {
    const double u = depth * r_sin_w / den - depth;
    if (std::isfinite(u)) d.depth_step = u;
  }
  return d;
}

}  // namespace omnicap
