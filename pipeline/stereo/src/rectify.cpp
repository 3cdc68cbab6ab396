// make_rectify_map and rectify (rectify.h).

#include "omnicap/pipeline/rectify.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>

#include "omnicap/core/ring_camera.h"

namespace omnicap::pipeline {
namespace {

// The mean of each F x F block, rounded to nearest: what cv::resize's INTER_AREA gives for an
// integer factor (to within one grey level in 3 % of pixels), but 4 times faster: 0.24 ms
// against 1.0 ms for 1024x1024 BGR to 256x256 on one core here. Rows are summed into column
// sums S first (a loop the compiler vectorizes at -O3, see CMakeLists.txt), then each block's
// columns.
template <typename T, typename S, int CN, int F>
void shrink_by_blocks(const cv::Mat& in, cv::Mat& out, std::vector<S>& sums) {
  static_assert(static_cast<double>(F) * F * std::numeric_limits<T>::max() <=
                std::numeric_limits<S>::max());
  constexpr unsigned kArea = F * F;
  const int out_rows = in.rows / F;
  const int out_cols = in.cols / F;
  out.create(out_rows, out_cols, in.type());
  const int row_values = in.cols * CN;
  sums.resize(static_cast<std::size_t>(row_values));
  S* __restrict s = sums.data();
  for (int oy = 0; oy < out_rows; ++oy) {
    const T* __restrict first = in.ptr<T>(oy * F);
    for (int i = 0; i < row_values; ++i) s[i] = first[i];
    for (int k = 1; k < F; ++k) {
      const T* __restrict row = in.ptr<T>(oy * F + k);
      for (int i = 0; i < row_values; ++i) s[i] = static_cast<S>(s[i] + row[i]);
    }
    T* __restrict dst = out.ptr<T>(oy);
    for (int ox = 0; ox < out_cols; ++ox) {
      const S* block = s + static_cast<std::ptrdiff_t>(ox) * F * CN;
      for (int c = 0; c < CN; ++c) {
        unsigned sum = 0;
        for (int k = 0; k < F; ++k) sum += block[k * CN + c];
        dst[ox * CN + c] = static_cast<T>((sum + kArea / 2) / kArea);
      }
    }
  }
}

// One buffer per thread, kept: rectify() runs once per camera and frame (no allocation per
// frame in steady state).
template <typename S>
std::vector<S>& block_sums() {
  thread_local std::vector<S> sums;
  return sums;
}

template <typename T, typename S>
bool shrink_typed(const cv::Mat& in, int factor, cv::Mat& out) {
  const int cn = in.channels();
  auto& sums = block_sums<S>();
  const int key = cn * 10 + factor;  // channels and factor
  switch (key) {
    case 12:
      shrink_by_blocks<T, S, 1, 2>(in, out, sums);
      return true;
    case 14:
      shrink_by_blocks<T, S, 1, 4>(in, out, sums);
      return true;
    case 32:
      shrink_by_blocks<T, S, 3, 2>(in, out, sums);
      return true;
    case 34:
      shrink_by_blocks<T, S, 3, 4>(in, out, sums);
      return true;
    case 18:
      shrink_by_blocks<T, S, 1, 8>(in, out, sums);
      return true;
    case 38:
      shrink_by_blocks<T, S, 3, 8>(in, out, sums);
      return true;
    default:
      return false;
  }
}

// By blocks of `factor` when it has a fast path for the image's type.
bool shrink_by(const cv::Mat& input, int factor, cv::Mat& out) {
  if (input.depth() == CV_8U) return shrink_typed<std::uint8_t, std::uint16_t>(input, factor, out);
  if (input.depth() == CV_16U)
    return shrink_typed<std::uint16_t, std::uint32_t>(input, factor, out);
  return false;
}

// `input` shrunk to `size` by area averaging: by blocks for the common exact factors 2, 4 and 8
// (the working scales 0.5, 0.25 and 0.125), cv::resize otherwise.
void shrink(const cv::Mat& input, cv::Size size, cv::Mat& out) {
  const int factor = input.cols / std::max(1, size.width);
  if (size.width * factor == input.cols && size.height * factor == input.rows &&
      shrink_by(input, factor, out)) {
    return;
  }
  cv::resize(input, out, size, 0, 0, cv::INTER_AREA);
}

}  // namespace

void shrink_area(const cv::Mat& input, cv::Size size, cv::Mat& out, cv::Mat& scratch) {
  // The largest block factor that keeps at least `size`, then cv::resize for the rest: an area
  // resize of a 1024x1024 frame to 96 px is 16 times the work of one from 128 px.
  for (const int factor : {8, 4, 2}) {
    if (input.cols % factor != 0 || input.rows % factor != 0) continue;
    if (input.cols / factor < size.width || input.rows / factor < size.height) continue;
    if (!shrink_by(input, factor, scratch)) break;
    if (scratch.size() == size) {
      scratch.copyTo(out);
    } else {
      cv::resize(scratch, out, size, 0, 0, cv::INTER_AREA);
    }
    return;
  }
  cv::resize(input, out, size, 0, 0, cv::INTER_AREA);
}

Result<RectifyMap> make_rectify_map(const config::Rig& rig, std::size_t camera, double scale,
                                    int margin_rows) {
  if (camera >= rig.cameras.size()) {
    return fail("rectify", fmt::format("no camera {} in rig '{}' ({} cameras)", camera, rig.name,
                                       rig.cameras.size()));
  }
  if (!(scale > 0 && scale <= 1)) {
    return fail("scale", fmt::format("must be in (0, 1], got {}", scale));
  }
  if (margin_rows < 0) {
    return fail("rectify", fmt::format("margin rows must be >= 0, got {}", margin_rows));
  }
  const config::CameraSpec& spec = rig.cameras[camera];
  RectifyMap out;
  out.ideal = scaled_intrinsics(rig.ideal, scale);
  out.input = spec.intrinsics;
  out.scale = scale;
  out.margin_rows = margin_rows;
  // The input as it is remapped: shrunk by `scale` first (its pixel centres scale like the
  // intrinsics do).
  const Intrinsics source = scaled_intrinsics(spec.intrinsics, scale);
  const double sx = static_cast<double>(source.width) / spec.intrinsics.width;
  const double sy = static_cast<double>(source.height) / spec.intrinsics.height;

  // camera i's rotation times the ideal pose's inverse rotation: ideal-camera directions into
  // camera i's frame (translation does not move directions: the plane at infinity).
  const Eigen::Matrix3d cam_from_ideal =
      rig.cam_from_world(camera).rotation *
      ideal_cam_from_world(deg_to_rad(spec.alpha_deg), rig.radius_m).rotation.transpose();
  const Intrinsics& k = out.ideal;
  const Intrinsics& ki = spec.intrinsics;
  cv::Mat map(k.height + 2 * margin_rows, k.width, CV_32FC2);
  std::size_t seen = 0;
  for (int v = -margin_rows; v < k.height + margin_rows; ++v) {
    auto* row = map.ptr<cv::Vec2f>(v + margin_rows);
    const bool in_view = v >= 0 && v < k.height;
    for (int u = 0; u < k.width; ++u) {
      const Eigen::Vector3d d =
          cam_from_ideal * Eigen::Vector3d((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1);
      row[u] = cv::Vec2f(-1e6f, -1e6f);  // outside: remap's border value
      if (!(d.z() > 0)) continue;
      const Eigen::Vector2d xy = d.head<2>() / d.z();
      if (!distortion_is_monotonic_at(spec.distortion, xy)) continue;
      const Eigen::Vector2d distorted = distort_normalized(spec.distortion, xy);
      const double px = ki.fx * distorted.x() + ki.cx;
      const double py = ki.fy * distorted.y() + ki.cy;
      if (!(px >= -0.5 && px <= ki.width - 0.5 && py >= -0.5 && py <= ki.height - 0.5)) continue;
      // Full-size pixel -> pixel of the shrunk input (pixel centres: (p + 0.5) s - 0.5). A
      // source in the outer half of an edge pixel (a pixel covers half a pixel beyond its
      // centre) takes that pixel, not a blend with the black beyond the image, which darkened
      // the edge and left it out of the mask (issue 31, point 5: a rig with pose errors).
      row[u] = cv::Vec2f(std::clamp(static_cast<float>((px + 0.5) * sx - 0.5), 0.0F,
                                    static_cast<float>(source.width - 1)),
                         std::clamp(static_cast<float>((py + 0.5) * sy - 0.5), 0.0F,
                                    static_cast<float>(source.height - 1)));
      if (in_view) ++seen;
    }
  }
  cv::convertMaps(map, cv::noArray(), out.map_xy, out.map_frac, CV_16SC2);
  out.coverage = static_cast<double>(seen) / (static_cast<double>(k.width) * k.height);
  return out;
}

int used_margin_rows(const RectifyMap& map) {
  // A pixel with no source holds the -1e6 above, saturated by convertMaps to -32768; one that
  // has a source is at least 0 (sources are clamped into the image).
  auto sees = [&](int r) {
    const auto* row = map.map_xy.ptr<cv::Vec2s>(r);
    for (int u = 0; u < map.map_xy.cols; ++u) {
      if (row[u][0] > -2 && row[u][1] > -2) return true;
    }
    return false;
  };
  const int m = map.margin_rows;
  const int rows = map.map_xy.rows;
  int used = 0;
  for (int k = 1; k <= m; ++k) {
    if (sees(m - k) || sees(rows - m - 1 + k)) used = k;
  }
  return used;
}

RectifyMap with_margin_rows(const RectifyMap& map, int margin_rows) {
  RectifyMap out = map;
  const int drop = map.margin_rows - std::clamp(margin_rows, 0, map.margin_rows);
  const cv::Range keep(drop, map.map_xy.rows - drop);
  out.map_xy = map.map_xy.rowRange(keep).clone();
  out.map_frac = map.map_frac.rowRange(keep).clone();
  out.margin_rows = map.margin_rows - drop;
  return out;
}

Result<void> rectify(const RectifyMap& map, const cv::Mat& input, cv::Mat& out, cv::Mat& scratch) {
  if (input.cols != map.input.width || input.rows != map.input.height) {
    return fail("rectify", fmt::format("a {}x{} frame for a {}x{} camera", input.cols, input.rows,
                                       map.input.width, map.input.height));
  }
  const cv::Mat* source = &input;
  if (map.scale < 1) {
    const Intrinsics shrunk = scaled_intrinsics(map.input, map.scale);
    shrink(input, cv::Size(shrunk.width, shrunk.height), scratch);
    source = &scratch;
  }
  cv::remap(*source, out, map.map_xy, map.map_frac, cv::INTER_LINEAR, cv::BORDER_CONSTANT,
            cv::Scalar());
  return {};
}

}  // namespace omnicap::pipeline
