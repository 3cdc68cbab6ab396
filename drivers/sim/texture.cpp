#include "omnicap/drivers/sim/texture.h"

#include <algorithm>
#include <cmath>
#include <random>

#include "omnicap/core/ring_camera.h"

namespace omnicap::drivers::sim {
namespace {

constexpr int kWavesPerOctave = 8;
constexpr double kNoiseDeviation = 0.18;

/// Coefficients of the normalised, sigma-damped square-wave series, one per odd harmonic.
std::vector<double> square_coefficients(int harmonics) {
  std::vector<double> c;
  const int h = std::max(harmonics, 1);
  const double m = 2.0 * h;  // one past the highest harmonic 2h - 1
  double at_zero = 0;
  for (int k = 0; k < h; ++k) {
    const double n = 2.0 * k + 1;
    const double x = kPi * n / m;
    const double sigma = h == 1 ? 1.0 : std::sin(x) / x;
    const double coefficient = sigma * ((k % 2 == 0) ? 1.0 : -1.0) / n;
    c.push_back(coefficient);
    at_zero += coefficient;
  }
  for (double& v : c) v /= at_zero;
  return c;
}

/// sum_k c[k] cos((2k + 1) phase), by the Chebyshev recurrence (one cos call).
double square_series(const std::vector<double>& c, double phase) {
  const double c1 = std::cos(phase);
  const double c2 = 2 * c1 * c1 - 1;  // cos(2 phase)
  double previous = c1;               // cos(-phase)
  double current = c1;                // cos(phase)
  double sum = c[0] * current;
  for (std::size_t k = 1; k < c.size(); ++k) {
    const double next = 2 * c2 * current - previous;  // cos((n + 2) phase)
    previous = current;
    current = next;
    sum += c[k] * current;
  }
  return sum;
}

/// sin(x) to within 1e-7 for |x| < 1e6, several times faster than libm's (the texture sums
/// evaluate dozens of waves per sample), branch-free so that the wave loop vectorises: range
/// reduction to [-pi, pi] (rounding by the 1.5 * 2^52 trick), folding to [-pi/2, pi/2], then the
/// Taylor polynomial to x^13 (error below 6e-8 there).
inline double fast_sin(double x) {
  constexpr double kInvTwoPi = 1 / kTwoPi;
  constexpr double kRound = 6755399441055744.0;  // 1.5 * 2^52
  const double turns = (x * kInvTwoPi + kRound) - kRound;
  double r = x - kTwoPi * turns;  // [-pi, pi]
  const double folded = std::copysign(kPi, r) - r;
  r = std::abs(r) > kPi / 2 ? folded : r;
  const double r2 = r * r;
  // sin r = r (1 - r^2 (1/3! - r^2/5! + ... - r^10/13!)), Horner form.
  double p = -1.0 / 6227020800.0;
  p = p * r2 + 1.0 / 39916800.0;
  p = p * r2 - 1.0 / 362880.0;
  p = p * r2 + 1.0 / 5040.0;
  p = p * r2 - 1.0 / 120.0;
  p = p * r2 + 1.0 / 6.0;
  return r * (1 - r2 * p);
}

/// A uniform double in [0, 1) from the engine's raw output (portable, unlike std distributions).
double uniform01(std::mt19937_64& engine) {
  return static_cast<double>(engine() >> 11) * 0x1.0p-53;
}

}  // namespace

double band_limited_square(double phase_rad, int harmonics) {
  return square_series(square_coefficients(harmonics), phase_rad);
}

std::vector<config::Wave> noise_waves(const config::Texture& texture) {
  std::mt19937_64 engine(texture.seed);
  std::vector<config::Wave> waves;
  double variance = 0;
  for (int octave = 0; octave < texture.octaves; ++octave) {
    const double hi = texture.max_frequency_per_m / std::ldexp(1.0, octave);
    const double lo = hi / 2;
    for (int i = 0; i < kWavesPerOctave; ++i) {
      config::Wave w;
      const double z = 2 * uniform01(engine) - 1;
      const double azimuth = kTwoPi * uniform01(engine);
      const double ring = std::sqrt(std::max(0.0, 1 - z * z));
      w.direction = Eigen::Vector3d(ring * std::cos(azimuth), ring * std::sin(azimuth), z);
      w.frequency_per_m = lo + (hi - lo) * uniform01(engine);
      w.phase_rad = kTwoPi * uniform01(engine);
      w.amplitude = 1 / w.frequency_per_m;
      variance += w.amplitude * w.amplitude / 2;
      waves.push_back(w);
    }
  }
  const double scale = variance > 0 ? kNoiseDeviation * texture.contrast / std::sqrt(variance) : 0;
  for (config::Wave& w : waves) w.amplitude *= scale;
  return waves;
}

TextureField::TextureField(const config::Texture& texture) : texture_(texture) {
  switch (texture.kind) {
    case config::TextureKind::sinusoids:
      waves_ = texture.waves;
      break;
    case config::TextureKind::noise:
      waves_ = noise_waves(texture);
      break;
    case config::TextureKind::stripes:
      square_coefficients_ = square_coefficients(texture.harmonics);
      stripe_vector_ = kTwoPi / texture.period_m * texture.direction.normalized();
      break;
    case config::TextureKind::checker:
      square_coefficients_ = square_coefficients(texture.harmonics);
      break;
    case config::TextureKind::solid:
      break;
  }
  // Structure of arrays: kx..., ky..., kz..., phase..., amplitude... (k = 2 pi f direction).
  const std::size_t n = waves_.size();
  wave_soa_.assign(5 * n, 0.0);
  for (std::size_t i = 0; i < n; ++i) {
    const config::Wave& w = waves_[i];
    const Eigen::Vector3d k = kTwoPi * w.frequency_per_m * w.direction.normalized();
    wave_soa_[i] = k.x();
    wave_soa_[n + i] = k.y();
    wave_soa_[2 * n + i] = k.z();
    wave_soa_[3 * n + i] = w.phase_rad;
    wave_soa_[4 * n + i] = w.amplitude;
  }
}

double TextureField::value(const Eigen::Vector3d& p) const {
  switch (texture_.kind) {
    case config::TextureKind::solid:
      return 0;
    case config::TextureKind::stripes:
      return 0.5 + 0.5 * square_series(square_coefficients_, stripe_vector_.dot(p));
    case config::TextureKind::checker: {
      const double k = kPi / texture_.period_m;  // a period is two cells
      return 0.5 + 0.5 * square_series(square_coefficients_, k * p.x()) *
                       square_series(square_coefficients_, k * p.y()) *
                       square_series(square_coefficients_, k * p.z());
    }
    case config::TextureKind::sinusoids:
    case config::TextureKind::noise: {
      double v = 0.5;
      const std::size_t n = waves_.size();
      const double* kx = wave_soa_.data();
      const double* ky = kx + n;
      const double* kz = ky + n;
      const double* phase = kz + n;
      const double* amplitude = phase + n;
      for (std::size_t i = 0; i < n; ++i) {
        v += amplitude[i] * fast_sin(kx[i] * p.x() + ky[i] * p.y() + kz[i] * p.z() + phase[i]);
      }
      return v;
    }
  }
  return 0;
}

config::Color TextureField::color(const Eigen::Vector3d& p) const {
  if (texture_.kind == config::TextureKind::solid) return texture_.colors[0];
  return texture_.colors[0] + value(p) * (texture_.colors[1] - texture_.colors[0]);
}

double TextureField::highest_frequency_per_m() const {
  const double harmonic = 2.0 * texture_.harmonics - 1;
  switch (texture_.kind) {
    case config::TextureKind::solid:
      return 0;
    case config::TextureKind::stripes:
      return harmonic / texture_.period_m;
    case config::TextureKind::checker:
      // Each axis up to harmonic / (2 cell); the product's wave vectors add up.
      return std::sqrt(3.0) * harmonic / (2 * texture_.period_m);
    case config::TextureKind::sinusoids:
    case config::TextureKind::noise: {
      double f = 0;
      for (const config::Wave& w : waves_) f = std::max(f, w.frequency_per_m);
      return f;
    }
  }
  return 0;
}

}  // namespace omnicap::drivers::sim
