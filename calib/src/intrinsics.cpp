// Intrinsics from board views: screening, OpenCV's calibration, outlier views, coverage.

#include "omnicap/calib/intrinsics.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <exception>
#include <mutex>
#include <thread>
#include <utility>

#include <fmt/format.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "median.h"
#include "omnicap/core/ring_camera.h"

namespace omnicap::calib {
namespace {

/// The angle in degrees between the board's normal and the line of sight to its corners'
/// centre, from a planar pose (IPPE, docs.opencv.org/4.6.0/d5/d1f/calib3d_solvePnP.html) under
/// the nominal intrinsics without distortion: good to a few degrees, which is what screening
/// needs. A fisheye's corners are first undistorted as an equidistant lens's (its coefficients
/// are unknown yet, and small beside the projection itself): a pinhole reading of an image 75
/// degrees wide would make every board near the rim look edge-on.
std::optional<double> tilt_deg(const BoardCorners& c, const Intrinsics& k, LensModel model) {
  const cv::Matx33d K(k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1);
  std::vector<cv::Point2f> image = c.image;
  if (model == LensModel::fisheye) {
    cv::fisheye::undistortPoints(c.image, image, K, cv::Vec4d(0, 0, 0, 0), cv::noArray(), K);
  }
  cv::Vec3d rvec, tvec;
  try {
    if (!cv::solvePnP(c.object, image, K, cv::noArray(), rvec, tvec, false, cv::SOLVEPNP_IPPE)) {
      return std::nullopt;
    }
  } catch (const cv::Exception&) {
    return std::nullopt;
  }
  cv::Matx33d R;
  cv::Rodrigues(rvec, R);
  cv::Vec3d mean(0, 0, 0);
  for (const cv::Point3f& p : c.object) mean += cv::Vec3d(p.x, p.y, p.z);
  mean *= 1.0 / static_cast<double>(c.object.size());
  const cv::Vec3d centre = R * mean + tvec;
  const cv::Vec3d normal(R(0, 2), R(1, 2), R(2, 2));
  const double cosine = std::abs(normal.dot(centre)) / cv::norm(centre);
  return rad_to_deg(std::acos(std::clamp(cosine, 0.0, 1.0)));
}

/// Whether the corners' board positions span an area (not all on one line): a homography, and
/// so Zhang's initialisation, needs that.
bool spans_area(const std::vector<cv::Point3f>& object, double square_m) {
  std::vector<cv::Point2f> flat;
  for (const cv::Point3f& p : object) flat.emplace_back(p.x, p.y);
  if (flat.size() < 3) return false;
  std::vector<cv::Point2f> hull;
  cv::convexHull(flat, hull);
  return cv::contourArea(hull) > 0.5 * square_m * square_m;
}

struct Estimate {
  cv::Matx33d K;
  std::vector<double> D;
  std::vector<double> view_rms;
  double rms = 0;
};

Result<Estimate> estimate(std::string_view camera, const std::vector<const BoardCorners*>& views,
                          cv::Size size, LensModel model) {
  std::vector<std::vector<cv::Point3f>> object;
  std::vector<std::vector<cv::Point2f>> image;
  for (const BoardCorners* v : views) {
    object.push_back(v->object);
    image.push_back(v->image);
  }
  Estimate e;
  std::vector<cv::Mat> rvecs, tvecs;
  const cv::TermCriteria criteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 100, 1e-12);
  try {
    cv::Mat K, D;
    if (model == LensModel::pinhole) {
      // docs.opencv.org/4.6.0/d9/d0c/group__calib3d.html#ga3207604e4b1a1758aa66acb6ed5aa65d:
      // Zhang's initialisation, then Levenberg-Marquardt over K and k1 k2 p1 p2 k3.
      cv::calibrateCamera(object, image, size, K, D, rvecs, tvecs, 0, criteria);
    } else {
      // docs.opencv.org/4.6.0/db/d58/group__calib3d__fisheye.html: the equidistant model
      // theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8).
      cv::fisheye::calibrate(object, image, size, K, D, rvecs, tvecs,
                             cv::fisheye::CALIB_RECOMPUTE_EXTRINSIC | cv::fisheye::CALIB_FIX_SKEW,
                             criteria);
    }
    K.convertTo(K, CV_64F);
    e.K = cv::Matx33d(K);
    D.convertTo(D, CV_64F);
    e.D.assign(D.begin<double>(), D.end<double>());
    double total = 0;
    std::size_t count = 0;
    for (std::size_t i = 0; i < views.size(); ++i) {
      std::vector<cv::Point2f> projected;
      if (model == LensModel::pinhole) {
        cv::projectPoints(object[i], rvecs[i], tvecs[i], K, D, projected);
      } else {
        cv::fisheye::projectPoints(object[i], projected, rvecs[i], tvecs[i], K, D);
      }
      double sum = 0;
      for (std::size_t j = 0; j < projected.size(); ++j) {
        const cv::Point2f d = projected[j] - image[i][j];
        sum += d.dot(d);
      }
      e.view_rms.push_back(std::sqrt(sum / static_cast<double>(projected.size())));
      total += sum;
      count += projected.size();
    }
    e.rms = std::sqrt(total / static_cast<double>(count));
  } catch (const cv::Exception& ex) {
    return fail(std::string(camera),
                fmt::format("OpenCV's {} calibration failed: {}", to_string(model), ex.what()));
  }
  if (!std::isfinite(e.rms) || !(e.K(0, 0) > 0) || !(e.K(1, 1) > 0)) {
    return fail(std::string(camera), "the calibration did not converge (no finite estimate)");
  }
  return e;
}

const char* const kCornerNames[4] = {"top-left", "top-right", "bottom-left", "bottom-right"};

}  // namespace

ViewDetection detect_view(const config::Board& board, std::string name, const cv::Mat& grey,
                          const Intrinsics& nominal, const IntrinsicsOptions& options) {
  ViewDetection v;
  v.name = std::move(name);
  auto corners = detect_board(board, grey);
  if (!corners) {
    v.rejected = corners.error().reason;
    return v;
  }
  v.edge_width_px = edge_width_px(grey, corners->image);
  const int least = std::max(options.min_corners, 4);
  if (corners->image.size() < static_cast<std::size_t>(least)) {
    v.rejected = fmt::format("too few corners: {} (at least {})", corners->image.size(), least);
    return v;
  }
  if (!spans_area(corners->object, board.square_m)) {
    v.rejected =
        fmt::format("too few corners: the {} found lie on one line", corners->image.size());
    return v;
  }
  if (v.edge_width_px > options.max_edge_width_px) {
    v.rejected = fmt::format("blurred: edges {:.1f} px wide (at most {:g})", v.edge_width_px,
                             options.max_edge_width_px);
    return v;
  }
  if (const auto tilt = tilt_deg(*corners, nominal, options.model)) {
    v.tilt_deg = *tilt;
    if (*tilt > options.max_tilt_deg) {
      v.rejected = fmt::format(
          "too oblique: board turned {:.1f} deg from facing the camera (at "
          "most {:g})",
          *tilt, options.max_tilt_deg);
      return v;
    }
  }
  v.corners = std::move(*corners);
  return v;
}

Coverage coverage_of(const std::vector<ViewDetection>& views, int width, int height) {
  Coverage c;
  for (const ViewDetection& v : views) {
    if (!v.rejected.empty() || !v.corners) continue;
    for (const cv::Point2f& p : v.corners->image) {
      const int i =
          std::clamp(static_cast<int>((p.x + 0.5) * kCoverageCols / width), 0, kCoverageCols - 1);
      const int j =
          std::clamp(static_cast<int>((p.y + 0.5) * kCoverageRows / height), 0, kCoverageRows - 1);
      ++c.corners[static_cast<std::size_t>(j * kCoverageCols + i)];
    }
  }
  for (int j = 0; j < kCoverageRows; ++j) {
    for (int i = 0; i < kCoverageCols; ++i) {
      if (c.corners[static_cast<std::size_t>(j * kCoverageCols + i)] == 0) continue;
      ++c.cells_filled;
      if (i == 0 || j == 0 || i == kCoverageCols - 1 || j == kCoverageRows - 1) {
        ++c.border_cells_filled;
      }
    }
  }
  const int corner_cells[4] = {0, kCoverageCols - 1, (kCoverageRows - 1) * kCoverageCols,
                               kCoverageRows * kCoverageCols - 1};
  for (int k = 0; k < 4; ++k) {
    if (c.corners[static_cast<std::size_t>(corner_cells[k])] == 0) {
      c.empty_corners.emplace_back(kCornerNames[k]);
    }
  }
  constexpr int kCells = kCoverageCols * kCoverageRows;
  constexpr int kBorderCells = 2 * (kCoverageCols + kCoverageRows) - 4;
  c.poor = !c.empty_corners.empty() || c.cells_filled * 4 < kCells * 3;
  c.summary = fmt::format("{} of {} cells hold corners, {} of {} border cells", c.cells_filled,
                          kCells, c.border_cells_filled, kBorderCells);
  if (!c.empty_corners.empty()) {
    c.summary += "; no corners in the image's ";
    for (std::size_t k = 0; k < c.empty_corners.size(); ++k) {
      c.summary += (k == 0                            ? ""
                    : k + 1 == c.empty_corners.size() ? " and "
                                                      : ", ") +
                   c.empty_corners[k];
    }
    c.summary += c.empty_corners.size() == 1 ? " corner" : " corners";
  }
  return c;
}

cv::Mat coverage_image(const std::vector<ViewDetection>& views, int width, int height,
                       const std::string& caption, int max_width) {
  const double scale = std::min(1.0, static_cast<double>(max_width) / width);
  const int w = std::max(1, static_cast<int>(std::lround(width * scale)));
  const int h = std::max(1, static_cast<int>(std::lround(height * scale)));
  constexpr int kCaption = 28;
  cv::Mat out(h + kCaption, w, CV_8UC3, cv::Scalar(0, 0, 0));
  cv::Mat area = out(cv::Rect(0, 0, w, h));
  area.setTo(cv::Scalar(48, 48, 48));
  const Coverage c = coverage_of(views, width, height);
  for (int j = 0; j < kCoverageRows; ++j) {
    for (int i = 0; i < kCoverageCols; ++i) {
      const cv::Rect cell(i * w / kCoverageCols, j * h / kCoverageRows,
                          (i + 1) * w / kCoverageCols - i * w / kCoverageCols,
                          (j + 1) * h / kCoverageRows - j * h / kCoverageRows);
      if (c.corners[static_cast<std::size_t>(j * kCoverageCols + i)] == 0) {
        area(cell).setTo(cv::Scalar(30, 30, 120));  // empty: red
      }
      cv::rectangle(area, cell, cv::Scalar(90, 90, 90), 1);
    }
  }
  int used = 0;
  for (const ViewDetection& v : views) {
    if (!v.rejected.empty() || !v.corners) continue;
    // One hue per view, spread by the golden angle so that neighbours differ.
    cv::Mat hsv(1, 1, CV_8UC3, cv::Scalar((used * 111) % 180, 200, 255)), bgr;
    cv::cvtColor(hsv, bgr, cv::COLOR_HSV2BGR);
    const cv::Vec3b colour = bgr.at<cv::Vec3b>(0, 0);
    for (const cv::Point2f& p : v.corners->image) {
      cv::circle(area,
                 cv::Point(cvRound((p.x + 0.5) * scale - 0.5), cvRound((p.y + 0.5) * scale - 0.5)),
                 2, cv::Scalar(colour[0], colour[1], colour[2]), cv::FILLED, cv::LINE_AA);
    }
    ++used;
  }
  cv::putText(out, caption, cv::Point(6, h + kCaption - 9), cv::FONT_HERSHEY_SIMPLEX, 0.45,
              cv::Scalar(235, 235, 235), 1, cv::LINE_AA);
  return out;
}

Result<CameraIntrinsics> calibrate_intrinsics(std::string_view camera, const config::Board& board,
                                              std::vector<ViewDetection>& views,
                                              const Intrinsics& nominal,
                                              const IntrinsicsOptions& options) {
  (void)board;  // the corners carry their board positions
  const auto usable = [&] {
    std::vector<std::size_t> out;
    for (std::size_t i = 0; i < views.size(); ++i) {
      if (views[i].rejected.empty() && views[i].corners) out.push_back(i);
    }
    return out;
  };
  const auto too_few = [&](std::size_t n, std::string_view after) -> tl::unexpected<Error> {
    return fail(std::string(camera), fmt::format("{} usable views of {}{}; at least {} are needed",
                                                 n, views.size(), after, options.min_views));
  };
  std::vector<std::size_t> used = usable();
  if (used.size() < static_cast<std::size_t>(std::max(options.min_views, 1))) {
    return too_few(used.size(), "");
  }
  const cv::Size size(nominal.width, nominal.height);
  const auto run = [&](const std::vector<std::size_t>& which) {
    std::vector<const BoardCorners*> corners;
    for (const std::size_t i : which) corners.push_back(&*views[i].corners);
    return estimate(camera, corners, size, options.model);
  };
  Estimate e;
  {
    auto first = run(used);
    if (!first) return tl::unexpected(first.error());
    e = std::move(*first);
  }
  // A view whose error stands out (a corner mislocated, motion blur along one direction, a
  // board that was bent) pulls the whole estimate: drop such views and estimate again, once.
  const double median = detail::median_or(e.view_rms, 0);
  const double limit = std::max(options.outlier_factor * median, 0.5);
  std::vector<std::pair<std::string, std::string>> dropped;
  std::vector<std::size_t> kept;
  for (std::size_t n = 0; n < used.size(); ++n) {
    if (e.view_rms[n] > limit) {
      ViewDetection& v = views[used[n]];
      v.rejected = fmt::format(
          "reprojection error {:.3f} px, over {:g} x the median view's "
          "{:.3f} px",
          e.view_rms[n], options.outlier_factor, median);
      dropped.emplace_back(v.name, v.rejected);
    } else {
      kept.push_back(used[n]);
    }
  }
  if (!dropped.empty()) {
    if (kept.size() < static_cast<std::size_t>(options.min_views)) {
      return too_few(kept.size(),
                     fmt::format(" after dropping {} with outlying errors", dropped.size()));
    }
    used = std::move(kept);
    auto second = run(used);
    if (!second) return tl::unexpected(second.error());
    e = std::move(*second);
  }

  CameraIntrinsics out;
  out.intrinsics =
      Intrinsics{nominal.width, nominal.height, e.K(0, 0), e.K(1, 1), e.K(0, 2), e.K(1, 2)};
  if (options.model == LensModel::pinhole) {
    const auto at = [&](std::size_t i) { return i < e.D.size() ? e.D[i] : 0.0; };
    out.distortion = Distortion{at(0), at(1), at(2), at(3), at(4)};
  } else {
    std::array<double, 4> k{};
    for (std::size_t i = 0; i < 4 && i < e.D.size(); ++i) k[i] = e.D[i];
    out.distortion = Distortion::fisheye_lens(k);
  }
  out.rms_px = e.rms;
  for (std::size_t n = 0; n < used.size(); ++n) {
    const ViewDetection& v = views[used[n]];
    out.views.push_back(
        ViewError{v.name, e.view_rms[n], static_cast<int>(v.corners->image.size())});
  }
  out.dropped = std::move(dropped);
  out.coverage = coverage_of(views, nominal.width, nominal.height);
  return out;
}

double max_model_difference_px(const Intrinsics& truth_k, const Distortion& truth_d,
                               const Intrinsics& estimate_k, const Distortion& estimate_d,
                               int step) {
  double worst = 0;
  const auto at = [&](double u, double v) {
    const Eigen::Vector2d distorted((u - truth_k.cx) / truth_k.fx, (v - truth_k.cy) / truth_k.fy);
    const auto xy = undistort_normalized(truth_d, distorted);
    if (!xy) return;
    const Eigen::Vector2d e = distort_normalized(estimate_d, *xy);
    const Eigen::Vector2d pixel(estimate_k.fx * e.x() + estimate_k.cx,
                                estimate_k.fy * e.y() + estimate_k.cy);
    worst = std::max(worst, (pixel - Eigen::Vector2d(u, v)).norm());
  };
  step = std::max(step, 1);
  for (int v = 0;; v = std::min(v + step, truth_k.height - 1)) {
    for (int u = 0;; u = std::min(u + step, truth_k.width - 1)) {
      at(u, v);
      if (u == truth_k.width - 1) break;
    }
    if (v == truth_k.height - 1) break;
  }
  return worst;
}

void for_each_index(std::size_t count, unsigned threads,
                    const std::function<void(std::size_t)>& work) {
  if (threads == 0) threads = std::max(1u, std::thread::hardware_concurrency());
  threads = static_cast<unsigned>(std::min<std::size_t>(threads, std::max<std::size_t>(count, 1)));
  std::atomic<std::size_t> next{0};
  std::exception_ptr first_error;
  std::mutex error_mutex;
  const auto worker = [&] {
    for (std::size_t i; (i = next.fetch_add(1)) < count;) {
      try {
        work(i);
      } catch (...) {
        const std::lock_guard lock(error_mutex);
        if (!first_error) first_error = std::current_exception();
      }
    }
  };
  std::vector<std::thread> pool;
  for (unsigned t = 1; t < threads; ++t) pool.emplace_back(worker);
  worker();
  for (std::thread& t : pool) t.join();
  if (first_error) std::rethrow_exception(first_error);
}

}  // namespace omnicap::calib
