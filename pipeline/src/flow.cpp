// NeighbourFlow and ring_homography (flow.h).

#include "omnicap/pipeline/flow.h"

#include <string>

#include <fmt/format.h>
#include <Eigen/LU>
#include <opencv2/imgproc.hpp>

#include "omnicap/core/ring_camera.h"

namespace omnicap::pipeline {
namespace {

Eigen::Matrix3d k_matrix(const Intrinsics& k) {
  Eigen::Matrix3d m;
  m << k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1;
  return m;
}

void to_gray(const cv::Mat& in, cv::Mat& out) {
  if (in.channels() == 3) {
    cv::cvtColor(in, out, cv::COLOR_BGR2GRAY);
  } else {
    in.copyTo(out);
  }
}

}  // namespace

std::string_view to_string(FlowPreset preset) {
  switch (preset) {
    case FlowPreset::preview:
      return "preview";
    case FlowPreset::balanced:
      return "balanced";
    case FlowPreset::best:
      return "best";
  }
  return "?";
}

Result<FlowPreset> parse_flow_preset(std::string_view name) {
  for (FlowPreset p : {FlowPreset::preview, FlowPreset::balanced, FlowPreset::best}) {
    if (to_string(p) == name) return p;
  }
  return fail("quality",
              fmt::format("unknown quality '{}'; expected one of preview, balanced, best", name));
}

Eigen::Matrix3d ring_homography(const Intrinsics& ideal, double alpha_from_rad,
                                double alpha_to_rad) {
  const Eigen::Matrix3d k = k_matrix(ideal);
  const Eigen::Matrix3d r_from = ideal_cam_from_world(alpha_from_rad, 1).rotation;
  const Eigen::Matrix3d r_to = ideal_cam_from_world(alpha_to_rad, 1).rotation;
  return k * r_from * r_to.transpose() * k.inverse();
}

NeighbourFlow::NeighbourFlow(FlowPreset preset)
    : preset_(preset),
      dis_(cv::DISOpticalFlow::create(preset == FlowPreset::preview
                                          ? cv::DISOpticalFlow::PRESET_ULTRAFAST
                                          : cv::DISOpticalFlow::PRESET_MEDIUM)) {
  if (preset == FlowPreset::best) refine_ = cv::VariationalRefinement::create();
}

Result<void> NeighbourFlow::compute(const cv::Mat& from, const cv::Mat& to,
                                    const Eigen::Matrix3d& to_from, cv::Mat& out) {
  if (from.size() != to.size() || from.depth() != CV_8U || to.depth() != CV_8U) {
    return fail("flow", fmt::format("needs two 8-bit images of one size, got {}x{} and {}x{}",
                                    from.cols, from.rows, to.cols, to.rows));
  }
  to_gray(from, from_gray_);
  to_gray(to, to_gray_);
  // `to` seen from `from` as if everything were at infinity: dst(p) = to(H^-1 p).
  cv::Mat h(3, 3, CV_64F);
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) h.at<double>(r, c) = to_from(r, c);
  }
  cv::warpPerspective(to_gray_, warped_, h, to_gray_.size(), cv::INTER_LINEAR,
                      cv::BORDER_REPLICATE);
  dis_->calc(from_gray_, warped_, flow_);
  if (refine_) refine_->calc(from_gray_, warped_, flow_);
  // p + flow(p) is in `from`'s frame; H^-1 takes it to `to`'s pixels.
  const Eigen::Matrix3d inverse = to_from.inverse();
  out.create(from.size(), CV_32FC2);
  for (int y = 0; y < from.rows; ++y) {
    const auto* f = flow_.ptr<cv::Vec2f>(y);
    auto* o = out.ptr<cv::Vec2f>(y);
    for (int x = 0; x < from.cols; ++x) {
      const Eigen::Vector3d q = inverse * Eigen::Vector3d(x + f[x][0], y + f[x][1], 1);
      o[x] = cv::Vec2f(static_cast<float>(q.x() / q.z()), static_cast<float>(q.y() / q.z()));
    }
  }
  return {};
}

}  // namespace omnicap::pipeline
