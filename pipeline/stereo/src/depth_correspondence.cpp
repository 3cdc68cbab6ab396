// SgbmCorrespondence (depth_correspondence.h). OpenCV references (4.6 docs): cv::stereoRectify,
// cv::initUndistortRectifyMap and cv::reprojectImageTo3D on the calib3d page "Camera Calibration
// and 3D Reconstruction"; the cv::StereoSGBM class page, and samples/cpp/stereo_match.cpp for the
// P1 / P2 penalties.

#include "omnicap/pipeline/depth_correspondence.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <fmt/format.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "omnicap/core/ring_camera.h"
#include "omnicap/pipeline/flow.h"

namespace omnicap::pipeline {
namespace {

constexpr const char* kWhere = "sgbm";
// Disparities below 0 (beyond infinity) are searched too, so that SGBM can interpolate the
// sub-pixel disparity of distant content instead of stopping at the edge of its range.
constexpr int kMinDisparity = -2;
// Rectified rows matched beyond those a part of the image needs, besides the block's size.
constexpr int kRowMargin = 16;

cv::Matx33d to_matx(const Eigen::Matrix3d& m) {
  cv::Matx33d out;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) out(r, c) = m(r, c);
  }
  return out;
}

int auto_block_size(int width) {
  // About one block per 110 px of width, odd, 3..11: small images need small blocks, and within
  // that range the size hardly matters (bench_omnistereo --baselines depth-sgbm --scales
  // 0.25,0.5).
  const int b = static_cast<int>(std::lround(width / 110.0));
  return std::clamp(b | 1, 3, 11);
}

/// Where pixel (x, y) of the ideal camera lies after turning it by `rotation`, in pixels of the
/// ideal focal lengths from the principal point. z <= 0 (behind) is reported as false.
bool turned(const Intrinsics& k, const cv::Matx33d& rotation, double x, double y, cv::Point2d& p) {
  const cv::Vec3d d = rotation * cv::Vec3d((x - k.cx) / k.fx, (y - k.cy) / k.fy, 1);
  if (d[2] <= 0) return false;
  p = {k.fx * d[0] / d[2], k.fy * d[1] / d[2]};
  return true;
}

/// The image's border pixels (their outer edges), turned: the outline of its view.
template <typename Visit>
void visit_outline(const Intrinsics& k, const cv::Matx33d& rotation, Visit visit) {
  const double x1 = k.width - 0.5;
  const double y1 = k.height - 0.5;
  cv::Point2d p;
  for (int x = 0; x <= k.width; ++x) {
    if (turned(k, rotation, x - 0.5, -0.5, p)) visit(p);
    if (turned(k, rotation, x - 0.5, y1, p)) visit(p);
  }
  for (int y = 0; y <= k.height; ++y) {
    if (turned(k, rotation, -0.5, y - 0.5, p)) visit(p);
    if (turned(k, rotation, x1, y - 0.5, p)) visit(p);
  }
}

struct Footprint {
  double left = 1e300, right = -1e300;
};

Footprint footprint(const Intrinsics& k, const cv::Matx33d& rotation) {
  Footprint f;
  visit_outline(k, rotation, [&](const cv::Point2d& p) {
    f.left = std::min(f.left, p.x);
    f.right = std::max(f.right, p.x);
  });
  return f;
}

/// The rows the turned view covers between columns left and right (its outline is convex, so
/// the outline's points there bound it, to within a pixel's step).
void vertical_extent(const Intrinsics& k, const cv::Matx33d& rotation, double left, double right,
                     double& top, double& bottom) {
  top = 1e300;
  bottom = -1e300;
  visit_outline(k, rotation, [&](const cv::Point2d& p) {
    if (p.x < left - 1 || p.x > right + 1) return;
    top = std::min(top, p.y);
    bottom = std::max(bottom, p.y);
  });
}

/// The disparity (pixels) at rectified (x, y): bilinear where the four neighbours are valid and
/// within a pixel of each other (one surface), else the nearest one; false where that is invalid.
bool sample_disparity(const cv::Mat& disparity, float x, float y, int min_valid, double& d) {
  if (!(x > -0.5F && y > -0.5F && x < disparity.cols - 0.5F && y < disparity.rows - 0.5F)) {
    return false;
  }
  const int xi = std::min(cvRound(x), disparity.cols - 1);
  const int yi = std::min(cvRound(y), disparity.rows - 1);
  const int nearest = disparity.at<short>(yi, xi);
  if (nearest < min_valid) return false;
  d = nearest / 16.0;
  const int x0 = static_cast<int>(std::floor(x));
  const int y0 = static_cast<int>(std::floor(y));
  if (x0 < 0 || y0 < 0 || x0 + 1 >= disparity.cols || y0 + 1 >= disparity.rows) return true;
  const short* top = disparity.ptr<short>(y0) + x0;
  const short* bottom = disparity.ptr<short>(y0 + 1) + x0;
  const int lo = std::min({top[0], top[1], bottom[0], bottom[1]});
  const int hi = std::max({top[0], top[1], bottom[0], bottom[1]});
  if (lo < min_valid || hi - lo > 16) return true;
  const double ax = x - x0;
  const double ay = y - y0;
  d = ((1 - ay) * ((1 - ax) * top[0] + ax * top[1]) +
       ay * ((1 - ax) * bottom[0] + ax * bottom[1])) /
      16.0;
  return true;
}

// compute()'s inputs (its header says what it takes), with `columns` and `rows` made explicit and
// `apart` the cameras' angle apart.
Result<void> check_inputs(const cv::Mat& from, const cv::Mat& to, const Intrinsics& ideal,
                          cv::Range columns, cv::Range rows, double radius_m, double alpha_from_rad,
                          double apart) {
  if (from.size() != to.size()) {
    return fail(kWhere, fmt::format("needs two images of one size, got {}x{} and {}x{}", from.cols,
                                    from.rows, to.cols, to.rows));
  }
  if (from.type() != to.type()) {
    return fail(kWhere, fmt::format("needs two images of one type, got {} and {}",
                                    cv::typeToString(from.type()), cv::typeToString(to.type())));
  }
  if (from.depth() != CV_8U || (from.channels() != 1 && from.channels() != 3)) {
    return fail(kWhere, fmt::format("needs 8-bit grey or BGR images, got {}",
                                    cv::typeToString(from.type())));
  }
  if (from.cols != ideal.width || from.rows != ideal.height) {
    return fail(kWhere, fmt::format("the images are {}x{} but the ideal camera is {}x{}", from.cols,
                                    from.rows, ideal.width, ideal.height));
  }
  if (columns.start < 0 || columns.end > from.cols || columns.start >= columns.end) {
    return fail(kWhere, fmt::format("columns [{}, {}) are not inside the image's {}", columns.start,
                                    columns.end, from.cols));
  }
  if (rows.start < 0 || rows.end > from.rows || rows.start >= rows.end) {
    return fail(kWhere, fmt::format("rows [{}, {}) are not inside the image's {}", rows.start,
                                    rows.end, from.rows));
  }
  if (!(radius_m > 0)) {
    return fail(kWhere, fmt::format("the ring radius must be positive, got {} m", radius_m));
  }
  if (std::abs(2 * radius_m * std::sin(apart / 2)) < 1e-9) {
    return fail(kWhere, fmt::format("no baseline: both cameras are at ring angle {} deg",
                                    rad_to_deg(wrap_two_pi(alpha_from_rad))));
  }
  if (std::abs(apart) >= kPi / 2) {
    return fail(kWhere, fmt::format("the cameras look {} deg apart; stereo needs less than 90",
                                    rad_to_deg(std::abs(apart))));
  }
  return {};
}

// The rectified rows (of `height`) that columns x rows of `from` lie in, by where
// `rectified_of` (Geometry::rectified_of) puts them, with a margin for the matching block (of
// `block` pixels) and SGBM's vertical paths.
cv::Range rectified_rows(const cv::Mat& rectified_of, cv::Range columns, cv::Range rows, int block,
                         int height) {
  float lo = std::numeric_limits<float>::max();
  float hi = std::numeric_limits<float>::lowest();
  const auto take = [&](int x, int y) {
    const float v = rectified_of.at<cv::Vec2f>(y, x)[1];
    lo = std::min(lo, v);
    hi = std::max(hi, v);
  };
  for (int x = columns.start; x < columns.end; ++x) {
    take(x, rows.start);
    take(x, rows.end - 1);
  }
  for (int y = rows.start; y < rows.end; ++y) {
    take(columns.start, y);
    take(columns.end - 1, y);
  }
  const int margin = block + kRowMargin;
  return cv::Range(std::clamp(static_cast<int>(std::floor(lo)) - margin, 0, height - 1),
                   std::clamp(static_cast<int>(std::ceil(hi)) + margin + 1, 1, height));
}

// SGBM's settings for blocks of `block` pixels of `channels` channels and the geometry's
// disparity search, on images of the ideal camera's size.
void configure_matcher(cv::StereoSGBM& matcher, int block, int channels, int min_disparity,
                       int num_disparities, const Intrinsics& ideal) {
  const int area = block * block * channels;
  matcher.setMinDisparity(min_disparity);
  matcher.setNumDisparities(num_disparities);
  matcher.setBlockSize(block);
  matcher.setP1(8 * area);  // stereo_match.cpp's smoothness penalties
  matcher.setP2(32 * area);
  matcher.setPreFilterCap(63);
  matcher.setUniquenessRatio(10);
  matcher.setDisp12MaxDiff(1);
  // Speckles: blobs under ~0.04 % of the image whose disparity differs by more than 2 px.
  matcher.setSpeckleWindowSize(std::max(25, ideal.width * ideal.height / 2500));
  matcher.setSpeckleRange(2);
  // The three-way variant, OpenCV's fastest, is also the more accurate on sim16's indoor scene
  // (its end-point errors against MODE_SGBM's are in bench/history.md).
  matcher.setMode(cv::StereoSGBM::MODE_SGBM_3WAY);
}

}  // namespace

SgbmCorrespondence::SgbmCorrespondence(SgbmOptions options) : options_(options) {
  options_.downscale = std::clamp(options_.downscale, 1, 8);
  if (options_.downscale > 1) {
    SgbmOptions at_its_size = options_;
    at_its_size.downscale = 1;
    coarse_ = std::make_unique<SgbmCorrespondence>(at_its_size);
  }
}

// The coarse correspondence as a flow (q - p, in coarse pixels), interpolated bilinearly where
// its four neighbours agree within half a coarse pixel and taken from the nearest one where they
// do not (a depth edge: a blend would be neither surface's), then scaled back up. Only the
// columns asked for: the renderer uses only the strips around its slice columns.
void SgbmCorrespondence::upsample(cv::Size size, cv::Range columns, cv::Range rows, cv::Mat& out) {
  const cv::Mat& coarse = small_out_;
  const cv::Mat& coarse_valid = coarse_->valid();
  const float sx = static_cast<float>(coarse.cols) / static_cast<float>(size.width);
  const float sy = static_cast<float>(coarse.rows) / static_cast<float>(size.height);
  out.create(size, CV_32FC2);
  valid_.create(size, CV_8U);
  // Where each full-size column and row falls between coarse ones: [lower, upper, fraction].
  const auto taps = [](int n, int coarse_n, float scale, std::vector<Tap>& table) {
    table.resize(static_cast<std::size_t>(n));
    for (int i = 0; i < n; ++i) {
      const float at =
          std::clamp((static_cast<float>(i) + 0.5F) * scale - 0.5F, 0.0F, coarse_n - 1.0F);
      Tap& t = table[static_cast<std::size_t>(i)];
      t.lower = std::min(static_cast<int>(at), std::max(coarse_n - 2, 0));
      t.upper = std::min(t.lower + 1, coarse_n - 1);
      t.fraction = at - static_cast<float>(t.lower);
      t.at = at;
    }
  };
  taps(size.width, coarse.cols, sx, column_taps_);
  taps(size.height, coarse.rows, sy, row_taps_);
  for (int y = rows.start; y < rows.end; ++y) {
    const Tap& ty = row_taps_[static_cast<std::size_t>(y)];
    const auto* top = coarse.ptr<cv::Vec2f>(ty.lower);
    const auto* bottom = coarse.ptr<cv::Vec2f>(ty.upper);
    const auto* valid_near =
        coarse_valid.ptr<std::uint8_t>(ty.fraction < 0.5F ? ty.lower : ty.upper);
    const float top_y = static_cast<float>(ty.lower);
    const float bottom_y = static_cast<float>(ty.upper);
    auto* o = out.ptr<cv::Vec2f>(y);
    auto* ok = valid_.ptr<std::uint8_t>(y);
    for (int x = columns.start; x < columns.end; ++x) {
      const Tap& tx = column_taps_[static_cast<std::size_t>(x)];
      const auto left_x = static_cast<float>(tx.lower);
      const auto right_x = static_cast<float>(tx.upper);
      // The four neighbours' flows.
      const float f00x = top[tx.lower][0] - left_x, f00y = top[tx.lower][1] - top_y;
      const float f10x = top[tx.upper][0] - right_x, f10y = top[tx.upper][1] - top_y;
      const float f01x = bottom[tx.lower][0] - left_x, f01y = bottom[tx.lower][1] - bottom_y;
      const float f11x = bottom[tx.upper][0] - right_x, f11y = bottom[tx.upper][1] - bottom_y;
      const bool right = tx.fraction >= 0.5F;
      const bool below = ty.fraction >= 0.5F;
      float fx = below ? (right ? f11x : f01x) : (right ? f10x : f00x);
      float fy = below ? (right ? f11y : f01y) : (right ? f10y : f00y);
      const float spread_x = std::max(std::max(f00x, f10x), std::max(f01x, f11x)) -
                             std::min(std::min(f00x, f10x), std::min(f01x, f11x));
      const float spread_y = std::max(std::max(f00y, f10y), std::max(f01y, f11y)) -
                             std::min(std::min(f00y, f10y), std::min(f01y, f11y));
      if (spread_x <= 0.5F && spread_y <= 0.5F) {
        const float ax = tx.fraction;
        const float ay = ty.fraction;
        fx = (f00x * (1 - ax) + f10x * ax) * (1 - ay) + (f01x * (1 - ax) + f11x * ax) * ay;
        fy = (f00y * (1 - ax) + f10y * ax) * (1 - ay) + (f01y * (1 - ax) + f11y * ax) * ay;
      }
      o[x] = cv::Vec2f((tx.at + fx + 0.5F) / sx - 0.5F, (ty.at + fy + 0.5F) / sy - 0.5F);
      ok[x] = valid_near[right ? tx.upper : tx.lower];
    }
  }
}

Result<void> SgbmCorrespondence::prepare(const Intrinsics& ideal, double radius_m, double apart) {
  // The relative pose of two ideal ring cameras depends on their angle apart only, so every
  // forward pair of a ring shares one geometry and every backward pair the other. Angles that
  // differ by rounding (1e-12 rad moves a match by 1e-9 px) count as the same.
  const auto same = [&](const Geometry& g) {
    return g.ready && g.ideal == ideal && g.radius_m == radius_m &&
           std::abs(g.apart - apart) <= 1e-12;
  };
  for (std::size_t i = 0; i < geometries_.size(); ++i) {
    if (same(geometries_[i])) {
      current_ = i;
      return {};
    }
  }
  const std::size_t slot = (current_ + 1) % geometries_.size();  // the least recently used
  Geometry& g = geometries_[slot];
  g.ready = false;
  const CamFromWorld pose_from = ideal_cam_from_world(0, radius_m);
  const CamFromWorld pose_to = ideal_cam_from_world(apart, radius_m);
  // x_to = R x_from + T: the relative pose stereoRectify takes (camera 1 = from).
  const Eigen::Matrix3d r = pose_to.rotation * pose_from.rotation.transpose();
  const Eigen::Vector3d t = pose_to.translation - r * pose_from.translation;
  const cv::Matx33d k(ideal.fx, 0, ideal.cx, 0, ideal.fy, ideal.cy, 0, 0, 1);
  const cv::Matx33d rel_r = to_matx(r);
  const cv::Vec3d rel_t(t.x(), t.y(), t.z());

  const cv::Size size(ideal.width, ideal.height);
  const cv::Mat no_distortion;
  cv::Mat r1, r2, p1, p2, q_unused;
  cv::stereoRectify(k, no_distortion, k, no_distortion, size, rel_r, rel_t, r1, r2, p1, p2,
                    q_unused, cv::CALIB_ZERO_DISPARITY);
  const cv::Matx33d r1m(r1);
  const cv::Matx33d r2m(r2);
  // stereoRectify's rotations turn both cameras parallel, the baseline along x: rectified `to`
  // is rectified `from` moved by R2 T = (Tx, 0, 0), Tx < 0 when `to` is on the right. Ring
  // neighbours are side by side (the baseline lies in the ring plane): a horizontal pair.
  const cv::Vec3d shift = r2m * rel_t;
  const double tx = shift[0];
  if (std::abs(shift[1]) > 1e-6 * std::abs(tx) || std::abs(shift[2]) > 1e-6 * std::abs(tx)) {
    return fail(kWhere, "the cameras are not side by side (no horizontal rectification)");
  }
  g.flip = tx > 0;

  // Disparity f |Tx| / Z at the nearest depth, 0 at infinity.
  const double nearest = ideal.fx * std::abs(tx) / options_.min_depth_m;
  g.min_disparity = kMinDisparity;
  g.num_disparities = 16 * static_cast<int>(std::ceil((nearest - kMinDisparity + 1) / 16.0));
  const int max_disparity = g.min_disparity + g.num_disparities;

  // The rectified camera: not stereoRectify's P1/P2, whose free scaling either crops the rows
  // near the top and bottom of `from` (alpha 0) or shrinks the focal length by a third on
  // sim16 (alpha 1, the whole of both views). Instead: the ideal focal lengths, and the part of
  // `from`'s view that can match, i.e. no farther out than `to`'s view plus the disparity
  // search. SGBM finds nothing in the first max_disparity columns of its left image, so the
  // rectified image starts that far before `to`'s edge.
  const Footprint of_from = footprint(ideal, r1m);
  const Footprint of_to = footprint(ideal, r2m);
  double left = of_from.left, right = of_from.right;
  if (g.flip) {
    right = std::min(right, of_to.right + max_disparity);
  } else {
    left = std::max(left, of_to.left - max_disparity);
  }
  if (right - left < 1) return fail(kWhere, "the cameras' views do not overlap");
  double top = 0, bottom = 0;
  vertical_extent(ideal, r1m, left, right, top, bottom);
  const double cx = std::ceil(-left);
  const double cy = std::ceil(-top);
  g.rect_size = cv::Size(static_cast<int>(std::floor(right) + cx) + 1,
                         static_cast<int>(std::floor(bottom) + cy) + 1);
  if (g.rect_size.width > 4 * size.width || g.rect_size.height > 4 * size.height) {
    return fail(kWhere, fmt::format("the rectified view would be {}x{}, too wide for stereo",
                                    g.rect_size.width, g.rect_size.height));
  }
  const cv::Matx33d k_rect(ideal.fx, 0, cx, 0, ideal.fy, cy, 0, 0, 1);
  cv::initUndistortRectifyMap(k, no_distortion, r1, k_rect, g.rect_size, CV_16SC2, g.map_from_xy,
                              g.map_from_frac);
  cv::initUndistortRectifyMap(k, no_distortion, r2, k_rect, g.rect_size, CV_16SC2, g.map_to_xy,
                              g.map_to_frac);
  // Disparity to a point and into `to` (what reprojectImageTo3D's Q and a projection do, folded
  // into per-pixel terms): pixel p of `from` has the ray r = K^-1 p, and R1 r = (a, b, c). At
  // disparity d the point lies at rectified depth Z = fx |Tx| / d, i.e. at (Z / c) r in `from`,
  // and so at (Z / c) R r + T in `to`. Its pixel is, up to scale,
  //   K R r + d c K T / (fx |Tx|) = H_inf p + d c kt,
  // H_inf = K R K^-1 being the plane at infinity's ring_homography(ideal, alpha_to, alpha_from).
  // (The ring angles themselves do not matter, only the angle apart: from's at 0.)
  const cv::Vec3d kt = k * rel_t * (1 / (ideal.fx * std::abs(tx)));
  g.kt = cv::Vec3f(static_cast<float>(kt[0]), static_cast<float>(kt[1]), static_cast<float>(kt[2]));
  const cv::Matx33d to_rect = k_rect * r1m * k.inv();
  const cv::Matx33d ray_rect = r1m * k.inv();
  const cv::Matx33d at_infinity = to_matx(ring_homography(ideal, apart, 0));
  g.rectified_of.create(size, CV_32FC2);
  g.in_to.create(size, CV_32FC4);
  for (int y = 0; y < size.height; ++y) {
    auto* rect = g.rectified_of.ptr<cv::Vec2f>(y);
    auto* in_to = g.in_to.ptr<cv::Vec4f>(y);
    for (int x = 0; x < size.width; ++x) {
      const cv::Vec3d p(x, y, 1);
      const cv::Vec3d q = to_rect * p;
      const double c = (ray_rect * p)[2];
      // Behind the rectified camera (never for ring neighbours): no rectified pixel.
      rect[x] = c > 0 ? cv::Vec2f(static_cast<float>(q[0] / q[2]), static_cast<float>(q[1] / q[2]))
                      : cv::Vec2f(-1e6F, -1e6F);
      const cv::Vec3d h = at_infinity * p;
      in_to[x] = cv::Vec4f(static_cast<float>(h[0]), static_cast<float>(h[1]),
                           static_cast<float>(h[2]), static_cast<float>(c));
    }
  }
  if (!g.matcher) g.matcher = cv::StereoSGBM::create();
  g.ideal = ideal;
  g.radius_m = radius_m;
  g.apart = apart;
  g.ready = true;
  current_ = slot;
  return {};
}

Result<void> SgbmCorrespondence::compute(const cv::Mat& from, const cv::Mat& to,
                                         const Intrinsics& ideal, double radius_m,
                                         double alpha_from_rad, double alpha_to_rad, cv::Mat& out,
                                         cv::Range columns, cv::Range rows) {
  const bool every_row = rows == cv::Range::all();
  if (columns == cv::Range::all()) columns = cv::Range(0, from.cols);
  if (every_row) rows = cv::Range(0, from.rows);
  const double apart = wrap_pi(alpha_to_rad - alpha_from_rad);
  if (auto ok = check_inputs(from, to, ideal, columns, rows, radius_m, alpha_from_rad, apart);
      !ok) {
    return ok;
  }
  if (coarse_) {
    const int factor = options_.downscale;
    const cv::Size small((from.cols + factor / 2) / factor, (from.rows + factor / 2) / factor);
    cv::resize(from, small_from_, small, 0, 0, cv::INTER_AREA);
    cv::resize(to, small_to_, small, 0, 0, cv::INTER_AREA);
    // The same cameras at the smaller size: pixel centres scale about the image's corner.
    const double sx = static_cast<double>(small.width) / from.cols;
    const double sy = static_cast<double>(small.height) / from.rows;
    Intrinsics k = ideal;
    k.width = small.width;
    k.height = small.height;
    k.fx *= sx;
    k.fy *= sy;
    k.cx = (ideal.cx + 0.5) * sx - 0.5;
    k.cy = (ideal.cy + 0.5) * sy - 0.5;
    // The coarse columns and rows the asked-for ones fall between.
    const auto around = [](cv::Range r, double scale, int n) {
      const auto at = [&](int i) { return static_cast<int>(std::floor((i + 0.5) * scale - 0.5)); };
      return cv::Range(std::clamp(at(r.start), 0, n - 1), std::clamp(at(r.end - 1) + 2, 1, n));
    };
    if (auto ok = coarse_->compute(small_from_, small_to_, k, radius_m, alpha_from_rad,
                                   alpha_to_rad, small_out_, around(columns, sx, small.width),
                                   every_row ? cv::Range::all() : around(rows, sy, small.height));
        !ok) {
      return ok;
    }
    upsample(from.size(), columns, rows, out);
    return {};
  }
  if (auto ready = prepare(ideal, radius_m, apart); !ready) return ready;
  Geometry& g = geometries_[current_];

  // The rectified rows the asked-for part of `from` lies in (a homography maps the part's
  // outline to the outline of its image), with a margin for the matching block and SGBM's
  // vertical paths. Matching those rows only is what skipping the flow where the neighbours
  // agree saves here.
  const int block = options_.block_size > 0 ? options_.block_size : auto_block_size(ideal.width);
  const cv::Range rect_rows =
      every_row ? cv::Range(0, g.rect_size.height)
                : rectified_rows(g.rectified_of, columns, rows, block, g.rect_size.height);
  // Every buffer at the whole rectified size, the rows matched a view of it: sizes that change
  // from call to call would take new memory each time.
  const auto rows_of = [&](cv::Mat& buffer, int type) {
    buffer.create(g.rect_size, type);
    return buffer.rowRange(0, rect_rows.size());
  };
  cv::Mat rect_from = rows_of(g.rect_from, from.type());
  cv::Mat rect_to = rows_of(g.rect_to, to.type());
  cv::remap(from, rect_from, g.map_from_xy.rowRange(rect_rows), g.map_from_frac.rowRange(rect_rows),
            cv::INTER_LINEAR, cv::BORDER_CONSTANT);
  cv::remap(to, rect_to, g.map_to_xy.rowRange(rect_rows), g.map_to_frac.rowRange(rect_rows),
            cv::INTER_LINEAR, cv::BORDER_CONSTANT);
  // SGBM finds x_left - x_right >= minDisparity for pixels of the left image. When `to` is on
  // the left, mirroring both images puts `from` on the left with the same disparities.
  cv::Mat left = rect_from;
  cv::Mat right = rect_to;
  if (g.flip) {
    left = rows_of(g.left, from.type());
    right = rows_of(g.right, to.type());
    cv::flip(rect_from, left, 1);
    cv::flip(rect_to, right, 1);
  }
  configure_matcher(*g.matcher, block, from.channels(), g.min_disparity, g.num_disparities, ideal);
  cv::Mat disparity = rows_of(g.disparity, CV_16S);
  if (g.flip) {
    cv::Mat mirrored = rows_of(g.mirrored, CV_16S);
    g.matcher->compute(left, right, mirrored);
    cv::flip(mirrored, disparity, 1);
  } else {
    g.matcher->compute(left, right, disparity);
  }

  // SGBM marks invalid pixels with (minDisparity - 1) * 16.
  const int min_valid = g.min_disparity * 16;
  const auto max_x = static_cast<float>(ideal.width - 0.5);
  const auto max_y = static_cast<float>(ideal.height - 0.5);
  const auto first_rect_row = static_cast<float>(rect_rows.start);
  out.create(from.size(), CV_32FC2);
  valid_.create(from.size(), CV_8U);
  for (int y = rows.start; y < rows.end; ++y) {
    const auto* rect = g.rectified_of.ptr<cv::Vec2f>(y);
    const auto* in_to = g.in_to.ptr<cv::Vec4f>(y);
    auto* o = out.ptr<cv::Vec2f>(y);
    auto* ok = valid_.ptr<std::uint8_t>(y);
    for (int x = columns.start; x < columns.end; ++x) {
      const cv::Vec4f& h = in_to[x];
      o[x] = cv::Vec2f(h[0] / h[2], h[1] / h[2]);
      ok[x] = 0;
      double d = 0;
      if (!sample_disparity(disparity, rect[x][0], rect[x][1] - first_rect_row, min_valid, d)) {
        continue;
      }
      // Beyond infinity is noise about a distant point: clamp it to infinity.
      const auto scale = static_cast<float>(std::max(d, 0.0)) * h[3];
      const cv::Vec3f q(h[0] + scale * g.kt[0], h[1] + scale * g.kt[1], h[2] + scale * g.kt[2]);
      if (q[2] <= 0) continue;  // behind `to`
      const float u = q[0] / q[2];
      const float v = q[1] / q[2];
      if (u < -0.5F || v < -0.5F || u > max_x || v > max_y) continue;
      o[x] = cv::Vec2f(u, v);
      ok[x] = 255;
    }
  }
  return {};
}

}  // namespace omnicap::pipeline
