#pragma once
// Image quality against a ground truth, for the renderer's tests and benchmarks (a testing
// helper: no product code scores images): PSNR and SSIM
// (Wang, Bovik, Sheikh, Simoncelli 2004, "Image quality assessment: from error visibility to
// structural similarity", Eq. 13 with an 11x11 Gaussian window of sigma 1.5, K1 = 0.01,
// K2 = 0.03), both optionally over a mask, and the vertical disparity of a stereo pair.
//
// Threading: pure functions, any thread.

#include <optional>

#include <opencv2/core.hpp>

namespace omnicap::test {

/// Peak signal-to-noise ratio in dB of `image` against `truth` (same size and type, 8- or 16-bit,
/// any channels; the peak is 255 or 65535), over the pixels where `mask` (CV_8U, optional) is
/// non-zero. Infinity for identical images; nullopt when the mask selects nothing.
[[nodiscard]] std::optional<double> psnr(const cv::Mat& image, const cv::Mat& truth,
                                         const cv::Mat& mask = {});

/// The mean absolute difference of two images (same size and type, any channels) over the
/// pixels where `mask` (CV_8U, optional) is non-zero, in levels, over every channel: how much
/// consecutive frames of still content differ (flicker). nullopt when the mask selects nothing.
[[nodiscard]] std::optional<double> mean_abs_difference(const cv::Mat& a, const cv::Mat& b,
                                                        const cv::Mat& mask = {});

/// Mean SSIM of the grey versions of the two images over the mask's pixels (the SSIM map is
/// computed on the whole image). In [-1, 1], 1 for identical images; nullopt for an empty mask.
[[nodiscard]] std::optional<double> ssim(const cv::Mat& image, const cv::Mat& truth,
                                         const cv::Mat& mask = {});

/// The vertical disparity between the two eyes of a stereo pair (Huang Cor. 2.3: it must be
/// about zero): DIS flow from left to right, and the median and 90th percentile of |dy| over
/// pixels with texture (gradient magnitude above a threshold) where the flow is consistent
/// both ways. nullopt when no pixel qualifies.
struct VerticalDisparity {
  double median_px = 0;
  double p90_px = 0;
  double pixels_fraction = 0;  ///< of the image, the pixels measured
};
[[nodiscard]] std::optional<VerticalDisparity> vertical_disparity(const cv::Mat& left,
                                                                  const cv::Mat& right);

}  // namespace omnicap::test
