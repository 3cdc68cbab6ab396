// VirtualViewRenderer and ring_database (virtual_view.h).

#include "omnicap/pipeline/virtual_view.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <utility>

#include <fmt/format.h>

#include "omnicap/core/ring_camera.h"

namespace omnicap::pipeline {

Result<RayDatabase> ring_database(const config::Rig& rig) {
  const Intrinsics& k = rig.ideal;
  if (std::abs(k.fx - k.fy) > 1e-9 * k.fx) {
    return fail("ideal", fmt::format("fx = {} and fy = {} of rig '{}': a ring database needs "
                                     "square pixels (a 1D camera has one focal length)",
                                     k.fx, k.fy, rig.name));
  }
  RayDatabase db;
  db.frame_size = cv::Size(k.width, k.height);
  db.principal = cv::Point2d(k.cx, k.cy);
  db.ring = true;
  for (const config::CameraSpec& camera : rig.cameras) {
    db.cameras.push_back({ring_pose(deg_to_rad(camera.alpha_deg), rig.radius_m), k.fx});
  }
  return db;
}

Result<VirtualViewRenderer> VirtualViewRenderer::create(RayDatabase database,
                                                        const config::VirtualViewSpec& view,
                                                        const VirtualViewSettings& settings) {
  if (database.cameras.size() < 2) {
    return fail("database",
                fmt::format("needs at least 2 cameras, got {}", database.cameras.size()));
  }
  if (database.frame_size.width < 2 || database.frame_size.height < 2) {
    return fail("database", fmt::format("frames of {}x{} pixels", database.frame_size.width,
                                        database.frame_size.height));
  }
  if (view.width < 1 || view.height < 1 || !(view.camera.f > 0)) {
    return fail("view", fmt::format("{}x{} pixels, f {}: needs a size and f > 0", view.width,
                                    view.height, view.camera.f));
  }
  VirtualViewRenderer r;
  r.database_ = std::move(database);
  r.view_ = view;
  const RayDatabase& db = r.database_;
  ColumnPlanOptions options;
  options.aperture = settings.aperture;
  options.aperture_variance = settings.aperture_variance;
  options.scaling = settings.scaling;
  options.closed_path = db.ring;
  options.polar_scaling = db.ring;
  // A camera sees a column only inside its frame (on both sides of its principal point).
  options.source_half_width =
      std::min(db.principal.x, db.frame_size.width - 1 - db.principal.x) + 0.5;
  const double view_cx = 0.5 * (view.width - 1);  // interfaces.md: the image centre
  r.first_tap_.reserve(static_cast<std::size_t>(view.width) + 1);
  for (int u = 0; u < view.width; ++u) {
    r.first_tap_.push_back(static_cast<int>(r.taps_.size()));
    auto plan = plan_virtual_column(view.camera, u - view_cx, db.cameras,
                                    view.focal_surface.polyline, view.proxy.polyline, options);
    if (!plan) {
      // Bad settings are the caller's mistake, not a column's.
      const std::string& where = plan.error().where;
      if (where == "aperture" || where == "aperture variance") {
        return tl::unexpected(plan.error());
      }
      // The reason without the column's own number, so that a run of columns shares it.
      std::string reason = plan.error().message();
      const std::string own = fmt::format("column {:g}", u - view_cx);
      if (const auto at = reason.find(own); at != std::string::npos) {
        reason.replace(at, own.size(), "these columns");
      }
      if (!r.missing_.empty() && r.missing_.back().last == u - 1 &&
          r.missing_.back().reason == reason) {
        r.missing_.back().last = u;
      } else {
        r.missing_.push_back({u, u, std::move(reason)});
      }
      continue;
    }
    for (const ColumnSource& s : plan->sources) {
      // A column outside the frame (the half pixel the plan allows past its edge) gives nothing.
      const double x = db.principal.x + s.column;
      if (!(x >= 0 && x <= db.frame_size.width - 1)) continue;
      r.taps_.push_back({s.camera, static_cast<float>(s.weight), static_cast<float>(x),
                         static_cast<float>(s.scale)});
    }
  }
  r.first_tap_.push_back(static_cast<int>(r.taps_.size()));
  return r;
}

int VirtualViewRenderer::planned_columns() const {
  int missing = 0;
  for (const MissingColumns& m : missing_) missing += m.last - m.first + 1;
  return view_.width - missing;
}

template <typename T, int CN>
VirtualViewStats VirtualViewRenderer::render_typed(std::span<const cv::Mat> frames,
                                                   cv::Mat& out) const {
  VirtualViewStats stats;
  const int width = database_.frame_size.width;
  const int height = database_.frame_size.height;
  const auto cy = static_cast<float>(database_.principal.y);
  const auto view_cy = static_cast<float>(0.5 * (view_.height - 1));
  for (int u = 0; u < view_.width; ++u) {
    const Tap* begin = taps_.data() + first_tap_[static_cast<std::size_t>(u)];
    const Tap* end = taps_.data() + first_tap_[static_cast<std::size_t>(u) + 1];
    for (int v = 0; v < view_.height; ++v) {
      std::array<float, CN> sum{};
      float total = 0;
      for (const Tap* tap = begin; tap != end; ++tap) {
        // The frame's row that holds view row v at this scale; bilinear between its neighbours.
        const float y = cy + (static_cast<float>(v) - view_cy) / tap->scale;
        if (!(y >= 0 && y <= static_cast<float>(height - 1))) continue;
        const int ix = std::min(static_cast<int>(tap->x), width - 2);
        const int iy = std::min(static_cast<int>(y), height - 2);
        const float fx = tap->x - static_cast<float>(ix);
        const float fy = y - static_cast<float>(iy);
        const cv::Mat& frame = frames[static_cast<std::size_t>(tap->camera)];
        const T* p0 = frame.ptr<T>(iy) + static_cast<std::ptrdiff_t>(ix) * CN;
        const T* p1 = frame.ptr<T>(iy + 1) + static_cast<std::ptrdiff_t>(ix) * CN;
        for (int c = 0; c < CN; ++c) {
          const float top =
              static_cast<float>(p0[c]) * (1 - fx) + static_cast<float>(p0[CN + c]) * fx;
          const float bottom =
              static_cast<float>(p1[c]) * (1 - fx) + static_cast<float>(p1[CN + c]) * fx;
          sum[c] += tap->weight * (top * (1 - fy) + bottom * fy);
        }
        total += tap->weight;
      }
      T* o = out.ptr<T>(v) + static_cast<std::ptrdiff_t>(u) * CN;
      if (total <= 0) {
        for (int c = 0; c < CN; ++c) o[c] = 0;
        ++stats.black_pixels;
        continue;
      }
      // Sources that do not reach this row leave the others to share its weight.
      for (int c = 0; c < CN; ++c) o[c] = cv::saturate_cast<T>(sum[c] / total);
    }
  }
  return stats;
}

Result<VirtualViewStats> VirtualViewRenderer::render(std::span<const cv::Mat> frames,
                                                     cv::Mat& out) const {
  if (frames.size() != database_.cameras.size()) {
    return fail("frames", fmt::format("got {} frames for a database of {} cameras", frames.size(),
                                      database_.cameras.size()));
  }
  const int type = frames[0].type();
  for (std::size_t i = 0; i < frames.size(); ++i) {
    if (frames[i].size() != database_.frame_size || frames[i].type() != type) {
      return fail(
          fmt::format("frame {}", i),
          fmt::format("{}x{} {}, expected {}x{} {} like frame 0", frames[i].cols, frames[i].rows,
                      cv::typeToString(frames[i].type()), database_.frame_size.width,
                      database_.frame_size.height, cv::typeToString(type)));
    }
  }
  const int depth = CV_MAT_DEPTH(type);
  const int channels = CV_MAT_CN(type);
  if ((depth != CV_8U && depth != CV_16U) || (channels != 1 && channels != 3)) {
    return fail("frames", fmt::format("type {}: 8- or 16-bit, grey or 3-channel colour",
                                      cv::typeToString(type)));
  }
  out.create(view_.height, view_.width, type);
  if (depth == CV_8U) {
    return channels == 1 ? render_typed<std::uint8_t, 1>(frames, out)
                         : render_typed<std::uint8_t, 3>(frames, out);
  }
  return channels == 1 ? render_typed<std::uint16_t, 1>(frames, out)
                       : render_typed<std::uint16_t, 3>(frames, out);
}

}  // namespace omnicap::pipeline
