// make_sim_frame: a rendered image turned into what a camera sensor would deliver.

#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>

#include "omnicap/drivers/sim/sim_driver.h"

namespace omnicap::drivers::sim {
namespace {

/// Pixel values from well fractions: the well clips, then gain, then the ADC's range.
class Sensor {
 public:
  Sensor(const CameraConfig& config, const config::SimNoise& noise, std::uint64_t seed)
      : exposure_(config.exposure_us / kSimReferenceExposureUs),
        gain_(std::pow(10.0, config.gain_db / 20.0)),
        noise_(noise),
        rng_(seed) {}

  /// The value of a photosite seeing `radiance`, in [0, 1] of the ADC's range.
  double read(double radiance) {
    double well = std::max(0.0, radiance) * exposure_;
    if (noise_.enabled) {
      const double electrons = well * noise_.full_well_e;
      const double noisy =
          electrons + normal_(rng_) * std::sqrt(electrons) + normal_(rng_) * noise_.read_noise_e;
      well = noisy / noise_.full_well_e;
    }
    return std::clamp(std::clamp(well, 0.0, 1.0) * gain_, 0.0, 1.0);
  }

 private:
  double exposure_;
  double gain_;
  config::SimNoise noise_;
  std::mt19937_64 rng_;
  std::normal_distribution<double> normal_;
};

std::uint8_t to_u8(double v) {
  return static_cast<std::uint8_t>(std::lround(v * 255.0));
}

// Rec. 601 luma, as a monochrome sensor without a colour filter sees the scene here.
double luma(const cv::Vec3f& bgr) {
  return 0.114 * bgr[0] + 0.587 * bgr[1] + 0.299 * bgr[2];
}

}  // namespace

std::vector<std::byte> make_sim_frame(const cv::Mat& radiance, const CameraConfig& config,
                                      const config::SimNoise& noise, std::uint64_t rng_seed) {
  std::vector<std::byte> out(frame_bytes(config));
  if (radiance.type() != CV_32FC3 || config.width > radiance.cols ||
      config.height > radiance.rows || out.empty()) {
    return {};
  }
  // A smaller configured size is the centred region of the sensor (a camera's ROI).
  const int x0 = (radiance.cols - config.width) / 2;
  const int y0 = (radiance.rows - config.height) / 2;
  Sensor sensor(config, noise, rng_seed);
  std::byte* dst = out.data();
  for (int y = 0; y < config.height; ++y) {
    const auto* row = radiance.ptr<cv::Vec3f>(y0 + y) + x0;
    for (int x = 0; x < config.width; ++x) {
      const cv::Vec3f& bgr = row[x];
      switch (config.pixel_format) {
        case PixelFormat::mono8:
          *dst++ = static_cast<std::byte>(to_u8(sensor.read(luma(bgr))));
          break;
        case PixelFormat::mono16: {
          // Little-endian, as GenICam's Mono16 and the host store it.
          const auto v = static_cast<std::uint16_t>(std::lround(sensor.read(luma(bgr)) * 65535.0));
          *dst++ = static_cast<std::byte>(v & 0xff);
          *dst++ = static_cast<std::byte>(v >> 8);
          break;
        }
        case PixelFormat::rgb8:
          for (const int c : {2, 1, 0}) *dst++ = static_cast<std::byte>(to_u8(sensor.read(bgr[c])));
          break;
        case PixelFormat::bayer_rg8: {
          // RGGB: R at (even, even), B at (odd, odd), G elsewhere. BGR channel index.
          const int channel = (y % 2 == 0) ? (x % 2 == 0 ? 2 : 1) : (x % 2 == 0 ? 1 : 0);
          *dst++ = static_cast<std::byte>(to_u8(sensor.read(bgr[channel])));
          break;
        }
      }
    }
  }
  return out;
}

}  // namespace omnicap::drivers::sim
