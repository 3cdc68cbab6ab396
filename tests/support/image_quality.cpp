// psnr, mean_abs_difference, ssim and vertical_disparity (image_quality.h).

#include "support/image_quality.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

namespace omnicap::test {
namespace {

cv::Mat gray_float(const cv::Mat& image) {
  cv::Mat g;
  if (image.channels() == 3) {
    cv::cvtColor(image, g, cv::COLOR_BGR2GRAY);
  } else {
    g = image;
  }
  cv::Mat f;
  g.convertTo(f, CV_32F);
  return f;
}

double peak_of(const cv::Mat& image) {
  return image.depth() == CV_16U ? 65535.0 : 255.0;
}

}  // namespace

std::optional<double> psnr(const cv::Mat& image, const cv::Mat& truth, const cv::Mat& mask) {
  CV_Assert(image.size() == truth.size() && image.type() == truth.type());
  cv::Mat a;
  cv::Mat b;
  image.convertTo(a, CV_64F);
  truth.convertTo(b, CV_64F);
  cv::Mat d = a - b;
  d = d.mul(d);
  const cv::Mat m = mask.empty() ? cv::Mat(image.size(), CV_8U, cv::Scalar(1)) : mask;
  const int selected = cv::countNonZero(m);
  if (selected == 0) return std::nullopt;
  const cv::Scalar sum = cv::sum(d.setTo(0, m == 0));
  double total = 0;
  for (int c = 0; c < image.channels(); ++c) total += sum[c];
  const double mse = total / (static_cast<double>(selected) * image.channels());
  if (mse == 0) return std::numeric_limits<double>::infinity();
  const double peak = peak_of(image);
  return 10 * std::log10(peak * peak / mse);
}

std::optional<double> mean_abs_difference(const cv::Mat& a, const cv::Mat& b, const cv::Mat& mask) {
  CV_Assert(a.size() == b.size() && a.type() == b.type());
  if (!mask.empty() && cv::countNonZero(mask) == 0) return std::nullopt;
  cv::Mat diff;
  cv::absdiff(a, b, diff);
  const cv::Scalar m = cv::mean(diff, mask);
  double sum = 0;
  for (int c = 0; c < diff.channels(); ++c) sum += m[c];
  return sum / diff.channels();
}

std::optional<double> ssim(const cv::Mat& image, const cv::Mat& truth, const cv::Mat& mask) {
  CV_Assert(image.size() == truth.size() && image.type() == truth.type());
  const double peak = peak_of(image);
  const double c1 = (0.01 * peak) * (0.01 * peak);
  const double c2 = (0.03 * peak) * (0.03 * peak);
  const cv::Mat x = gray_float(image);
  const cv::Mat y = gray_float(truth);
  auto blur = [](const cv::Mat& in) {
    cv::Mat out;
    cv::GaussianBlur(in, out, cv::Size(11, 11), 1.5, 1.5, cv::BORDER_REFLECT);
    return out;
  };
  const cv::Mat mx = blur(x);
  const cv::Mat my = blur(y);
  const cv::Mat sxx = blur(x.mul(x)) - mx.mul(mx);
  const cv::Mat syy = blur(y.mul(y)) - my.mul(my);
  const cv::Mat sxy = blur(x.mul(y)) - mx.mul(my);
  cv::Mat num = (2 * mx.mul(my) + c1).mul(2 * sxy + c2);
  cv::Mat den = (mx.mul(mx) + my.mul(my) + c1).mul(sxx + syy + c2);
  cv::Mat map;
  cv::divide(num, den, map);
  const cv::Mat m = mask.empty() ? cv::Mat(image.size(), CV_8U, cv::Scalar(1)) : mask;
  if (cv::countNonZero(m) == 0) return std::nullopt;
  return cv::mean(map, m)[0];
}

std::optional<VerticalDisparity> vertical_disparity(const cv::Mat& left, const cv::Mat& right) {
  CV_Assert(left.size() == right.size() && left.type() == right.type());
  auto gray8 = [](const cv::Mat& in) {
    cv::Mat g = in;
    if (in.channels() == 3) cv::cvtColor(in, g, cv::COLOR_BGR2GRAY);
    cv::Mat out;
    g.convertTo(out, CV_8U, g.depth() == CV_16U ? 1.0 / 257 : 1.0);
    return out;
  };
  const cv::Mat l = gray8(left);
  const cv::Mat r = gray8(right);
  auto dis = cv::DISOpticalFlow::create(cv::DISOpticalFlow::PRESET_MEDIUM);
  cv::Mat forward;
  cv::Mat backward;
  dis->calc(l, r, forward);
  dis->calc(r, l, backward);
  cv::Mat gx;
  cv::Mat gy;
  cv::Sobel(l, gx, CV_32F, 1, 0);
  cv::Sobel(l, gy, CV_32F, 0, 1);
  std::vector<double> dy;
  for (int y = 8; y < l.rows - 8; ++y) {
    const auto* f = forward.ptr<cv::Vec2f>(y);
    for (int x = 0; x < l.cols; ++x) {
      const float g = std::hypot(gx.at<float>(y, x), gy.at<float>(y, x));
      if (g < 40) continue;  // textureless: the flow there says nothing
      const int bx = static_cast<int>(std::lround(x + f[x][0]));
      const int by = static_cast<int>(std::lround(y + f[x][1]));
      if (bx < 0 || by < 0 || bx >= l.cols || by >= l.rows) continue;
      const cv::Vec2f b = backward.at<cv::Vec2f>(by, bx);
      if (std::hypot(f[x][0] + b[0], f[x][1] + b[1]) > 1.0) continue;
      dy.push_back(std::abs(f[x][1]));
    }
  }
  if (dy.empty()) return std::nullopt;
  VerticalDisparity out;
  auto at = [&](double q) {
    auto it = dy.begin() + static_cast<std::ptrdiff_t>(q * static_cast<double>(dy.size() - 1));
    std::nth_element(dy.begin(), it, dy.end());
    return *it;
  };
  out.median_px = at(0.5);
  out.p90_px = at(0.9);
  out.pixels_fraction = static_cast<double>(dy.size()) / (static_cast<double>(l.total()));
  return out;
}

}  // namespace omnicap::test
