#pragma once
// Procedural band-limited textures of the scene file (docs/scene-format.md): each maps a point of
// its object's local frame to a value in about [0, 1] whose spectrum has no frequency above
// highest_frequency_per_m(), then to a color blended between the texture's two colors.
//
// Threading: a TextureField is immutable after construction; value() and color() may be called
// from any number of threads at once.

#include <vector>

#include <Eigen/Core>

#include "omnicap/config/scene.h"

namespace omnicap::drivers::sim {

/// The band-limited square wave used by stripes and checker: the Fourier series of
/// sign(cos(phase)) cut after `harmonics` odd harmonics, each damped by Lanczos' sigma factor
/// (which removes most of the Gibbs ringing), scaled so that its value at phase 0 is 1.
/// Pure; any thread.
[[nodiscard]] double band_limited_square(double phase_rad, int harmonics);

class TextureField {
 public:
  /// `texture` must have passed config::validate_scene.
  explicit TextureField(const config::Texture& texture);

  /// The pattern's value at local point p: 0 gives colors[0], 1 colors[1]. Values may overshoot
  /// [0, 1] slightly (sums of waves); color() does not clamp, the image writer does.
  [[nodiscard]] double value(const Eigen::Vector3d& p) const;

  /// colors[0] + value(p) (colors[1] - colors[0]).
  [[nodiscard]] config::Color color(const Eigen::Vector3d& p) const;

  /// The highest spatial frequency (cycles per metre, 3D) in value(): 0 for a solid texture.
  [[nodiscard]] double highest_frequency_per_m() const;

  /// The plane waves of a sinusoids or noise texture (noise: generated from the seed).
  [[nodiscard]] const std::vector<config::Wave>& waves() const { return waves_; }

 private:
  config::Texture texture_;
  std::vector<config::Wave> waves_;          // sinusoids and noise
  std::vector<double> wave_soa_;             // kx, ky, kz, phase, amplitude of each wave
  std::vector<double> square_coefficients_;  // stripes and checker, per odd harmonic
  Eigen::Vector3d stripe_vector_ = Eigen::Vector3d::Zero();
};

/// The waves of a noise texture: `octaves` bands [f / 2^(o + 1), f / 2^o] below f =
/// max_frequency_per_m, 8 waves each with seeded random directions, frequencies and phases,
/// amplitudes falling as 1 / frequency and scaled so that the sum has a standard deviation of
/// 0.18 * contrast. The same seed gives the same waves on every platform (no std distributions).
/// Pure; any thread.
[[nodiscard]] std::vector<config::Wave> noise_waves(const config::Texture& texture);

}  // namespace omnicap::drivers::sim
