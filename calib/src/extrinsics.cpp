// The ring's poses from scene features and one bundle adjustment (extrinsics.h).
//
// Followed: OpenCV 4.6's calib3d documentation (undistortPoints); the matching itself is
// pair_matching.cpp's. Ceres 2.1's bundle adjustment example (examples/bundle_adjuster.cc,
// simple_bundle_adjuster.cc) for the problem's shape (DENSE_SCHUR eliminates the points; a robust
// loss on each observation) and its Covariance documentation for the centres' uncertainty.

#include "omnicap/calib/extrinsics.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <memory>
#include <mutex>
#include <thread>
#include <tuple>

#include <ceres/ceres.h>
#include <ceres/rotation.h>
#include <fmt/format.h>
#include <fmt/ranges.h>
#include <glog/logging.h>
#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "board_tracks.h"
#include "median.h"
#include "omnicap/calib/intrinsics.h"  // for_each_index
#include "omnicap/core/lens.h"
#include "pair_matching.h"

namespace omnicap::calib {

namespace {

using detail::detect_features;
using detail::Features;
using detail::match_pair;
using detail::PairMatches;
using detail::vertical_residual;
using Clock = std::chrono::steady_clock;
constexpr double kRadToDeg = 180.0 / M_PI;

/// Ceres reports through glog on stderr what the result already says or what it recovers from
/// (a rank-deficient covariance, a Cholesky step that Levenberg-Marquardt then retries): only its
/// errors are shown. Process-wide for glog, once.
void quiet_ceres() {
  static std::once_flag once;
  std::call_once(once, [] { FLAGS_minloglevel = google::GLOG_ERROR; });
}

double rotation_angle_deg(const Eigen::Matrix3d& r) {
  return Eigen::AngleAxisd(r).angle() * kRadToDeg;
}

struct Observation {
  std::size_t camera = 0;
  cv::Point2f pixel;
  cv::Point2f normalised;
};

/// Reprojection error in pixels through the camera's lens model (geometry.md: x_cam = R (X - C),
/// then core's apply_lens, pinhole or fisheye, before K).
struct Reprojection {
  double u, v;
  Distortion d;
  template <typename T>
  bool operator()(const T* rotation, const T* centre, const T* point, const T* k,
                  T* residual) const {
    const T rel[3] = {point[0] - centre[0], point[1] - centre[1], point[2] - centre[2]};
    T x[3];
    ceres::AngleAxisRotatePoint(rotation, rel, x);
    // A point behind the camera gives a large residual rather than a mirrored image.
    const T z = x[2] > T(1e-6) ? x[2] : T(1e-6);
    const T xn = x[0] / z, yn = x[1] / z;
    T xd, yd;
    apply_lens(d, xn, yn, xd, yd);
    residual[0] = k[0] * xd + k[2] - T(u);
    residual[1] = k[1] * yd + k[3] - T(v);
    return true;
  }
};

/// A camera centre's prior: where the rig says, with a standard deviation of 1 / weight.
struct CentrePrior {
  std::array<double, 3> at;
  double weight;
  template <typename T>
  bool operator()(const T* centre, T* residual) const {
    for (int i = 0; i < 3; ++i)
      residual[i] = T(weight) * (centre[i] - T(at[static_cast<std::size_t>(i)]));
    return true;
  }
};

double azimuth(const Eigen::Vector3d& d) {
  double a = std::atan2(-d.z(), d.x());
  if (a < 0) a += 2 * M_PI;
  return a;
}

Eigen::Vector3d axis_of(const CamFromWorld& p) {
  return p.rotation.transpose() * Eigen::Vector3d::UnitZ();
}

}  // namespace

CamFromWorld RingFrame::apply(const CamFromWorld& pose) const {
  CamFromWorld p;
  p.rotation = pose.rotation * rotation.transpose();
  p.translation = -p.rotation * (scale * rotation * (pose.centre() - centroid));
  return p;
}

RingFrame ring_frame(std::span<const CamFromWorld> poses, double azimuth0_rad, double radius_m) {
  RingFrame f;
  const auto n = static_cast<double>(poses.size());
  if (poses.empty()) return f;
  for (const auto& p : poses) f.centroid += p.centre() / n;
  // "Ring plane Y = 0" read as: Y along the cameras' mean down axis. Their rotations are known to
  // hundredths of a degree, the plane of their centres only to tenths (a millimetre of height
  // over a 0.2 m ring is 0.3 degrees), and a tilted frame tilts the panorama's horizon. The
  // centres then lie within their own errors of Y = 0 (docs/calibration.md).
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();
  for (const auto& p : poses) normal += p.rotation.transpose() * Eigen::Vector3d::UnitY();
  normal.normalize();
  const Eigen::Matrix3d level =
      Eigen::Quaterniond::FromTwoVectors(normal, Eigen::Vector3d::UnitY()).toRotationMatrix();
  // Azimuth grows to the viewer's right, clockwise seen from above (-Y): a turn by +delta in
  // azimuth is a rotation by +delta about +Y.
  const double turn = azimuth0_rad - azimuth(level * axis_of(poses[0]));
  f.rotation = Eigen::AngleAxisd(turn, Eigen::Vector3d::UnitY()).toRotationMatrix() * level;
  double mean_radius = 0;
  for (const auto& p : poses) mean_radius += (p.centre() - f.centroid).norm() / n;
  f.scale = mean_radius > 0 ? radius_m / mean_radius : 1;
  return f;
}

RingFrame best_similarity(const config::Rig& a, const config::Rig& b) {
  const std::size_t n = std::min(a.cameras.size(), b.cameras.size());
  RingFrame f;
  if (n == 0) return f;
  // The rotation: b's camera rotations are a's turned by rotation^T on the world side, so
  // rotation^T is the chordal mean of R_a^T R_b (the SVD's nearest rotation to their sum).
  Eigen::Matrix3d sum = Eigen::Matrix3d::Zero();
  for (std::size_t c = 0; c < n; ++c)
    sum += a.cam_from_world(c).rotation.transpose() * b.cam_from_world(c).rotation;
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(sum, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d flip = Eigen::Matrix3d::Identity();
  if ((svd.matrixU() * svd.matrixV().transpose()).determinant() < 0) flip(2, 2) = -1;
  f.rotation = (svd.matrixU() * flip * svd.matrixV().transpose()).transpose();
  // Scale and translation: the least-squares fit of the centres under that rotation.
  Eigen::Vector3d mean_a = Eigen::Vector3d::Zero(), mean_b = Eigen::Vector3d::Zero();
  for (std::size_t c = 0; c < n; ++c) {
    mean_a += a.cam_from_world(c).centre() / static_cast<double>(n);
    mean_b += b.cam_from_world(c).centre() / static_cast<double>(n);
  }
  double dot = 0, norm = 0;
  for (std::size_t c = 0; c < n; ++c) {
    const Eigen::Vector3d da = f.rotation * (a.cam_from_world(c).centre() - mean_a);
    dot += da.dot(b.cam_from_world(c).centre() - mean_b);
    norm += da.squaredNorm();
  }
  f.scale = norm > 0 && dot > 0 ? dot / norm : 1;
  // X_b = scale R (X_a - centroid) with scale R centroid = scale R mean_a - mean_b.
  f.centroid = mean_a - f.rotation.transpose() * mean_b / f.scale;
  return f;
}

std::vector<double> rotation_differences_deg(const config::Rig& a, const config::Rig& b) {
  const std::size_t n = std::min(a.cameras.size(), b.cameras.size());
  const RingFrame f = best_similarity(a, b);
  std::vector<double> out;
  for (std::size_t c = 0; c < n; ++c) {
    out.push_back(rotation_angle_deg(f.apply(a.cam_from_world(c)).rotation.transpose() *
                                     b.cam_from_world(c).rotation));
  }
  return out;
}

Result<ExtrinsicsResult> calibrate_extrinsics(const config::Rig& rig,
                                              std::span<const FrameSet> sets,
                                              const ExtrinsicsOptions& options,
                                              const ExtrinsicsProgress& progress) {
  const auto started = Clock::now();
  quiet_ceres();
  const std::size_t n = rig.cameras.size();
  const auto say = [&](const std::string& s) {
    if (progress) progress(s);
  };
  if (n < 2) return fail("rig " + rig.name, "extrinsics need at least 2 cameras");
  // The matching and the adjustment go through the fisheye model, but on the sim's 12-camera
  // fisheye ring the adjustment settles up to a degree off the true rotations, even when started
  // at them (the pinhole ring: 0.09 degree): refused rather than a rig that looks calibrated.
  for (std::size_t c = 0; c < n; ++c) {
    if (rig.cameras[c].distortion.is_fisheye()) {
      return fail(rig.cameras[c].id,
                  "has a fisheye lens: calibrate extrinsics does not take fisheye rigs yet (on "
                  "simulated fisheye rings its poses come out up to 1 degree off); the drift "
                  "check, rectification and rendering do take them");
    }
  }
  if (sets.empty()) return fail("frames", "no set of frames given");
  for (std::size_t s = 0; s < sets.size(); ++s) {
    if (sets[s].size() != n) {
      return fail(fmt::format("set {}", s),
                  fmt::format("{} images for a rig of {} cameras", sets[s].size(), n));
    }
    for (std::size_t c = 0; c < n; ++c) {
      const cv::Mat& m = sets[s][c];
      const Intrinsics& k = rig.cameras[c].intrinsics;
      if (!m.empty() && (m.cols != k.width || m.rows != k.height)) {
        return fail(rig.cameras[c].id,
                    fmt::format("set {}: the image is {}x{}, the rig's camera {}x{}", s, m.cols,
                                m.rows, k.width, k.height));
      }
    }
  }
  for (std::size_t c = 0; c < n; ++c) {
    if (std::none_of(sets.begin(), sets.end(), [&](const FrameSet& s) { return !s[c].empty(); }))
      return fail(rig.cameras[c].id, "no image of this camera in any set");
  }
  const unsigned threads =
      options.threads != 0 ? options.threads : std::max(1u, std::thread::hardware_concurrency());

  // 1. Corners to track, and each image's pyramid.
  say(fmt::format("corners: {} sets of {} cameras", sets.size(), n));
  std::vector<std::vector<Features>> features(sets.size(), std::vector<Features>(n));
  for_each_index(sets.size() * n, threads, [&](std::size_t job) {
    const std::size_t s = job / n, c = job % n;
    if (sets[s][c].empty()) return;
    features[s][c] = detect_features(sets[s][c], options.max_features);
  });

  // 2. The pairs: ring neighbours, and next-but-one where their nominal views overlap.
  std::vector<CamFromWorld> input(n);
  for (std::size_t c = 0; c < n; ++c) input[c] = rig.cam_from_world(c);
  const auto axis = [&](std::size_t c) -> Eigen::Vector3d {
    return input[c].rotation.transpose() * Eigen::Vector3d::UnitZ();
  };
  const auto fov = [&](std::size_t c) {
    const Intrinsics& k = rig.cameras[c].intrinsics;
    return 2 * std::atan(0.5 * k.width / k.fx);
  };
  std::vector<std::pair<std::size_t, std::size_t>> pairs;
  for (std::size_t a = 0; a < n; ++a) {
    const std::size_t b = (a + 1) % n;
    if (n == 2 && a == 1) break;
    pairs.emplace_back(a, b);
  }
  const std::size_t ring_pairs = pairs.size();
  if (options.next_but_one && n > 4) {
    for (std::size_t a = 0; a < n; ++a) {
      const std::size_t b = (a + 2) % n;
      const double between = std::acos(std::clamp(axis(a).dot(axis(b)), -1.0, 1.0));
      // Views overlapping by at least a tenth of a field of view: their shared corners make
      // the three-view tracks (see 4.).
      if (between < std::min(fov(a), fov(b)) * 0.9) pairs.emplace_back(a, b);
    }
  }
  // 2b. The board (--board): its corners in every image, its views grouped into placements
  // (board_tracks.h); the scene's corners on it left to it.
  std::optional<detail::BoardTracks> boards;
  if (options.board) {
    say(fmt::format("the board: {} sets of {} cameras", sets.size(), n));
    std::vector<std::vector<cv::Mat>> grey(sets.size(), std::vector<cv::Mat>(n));
    for (std::size_t s = 0; s < sets.size(); ++s)
      for (std::size_t c = 0; c < n; ++c) grey[s][c] = features[s][c].grey;
    boards = detail::find_board_tracks(*options.board, rig, input, grey, threads);
    for (std::size_t s = 0; s < sets.size(); ++s)
      for (std::size_t c = 0; c < n; ++c)
        detail::drop_inside(features[s][c].corners, boards->outline[s][c]);
  }
  say(fmt::format("matching: {} pairs x {} sets", pairs.size(), sets.size()));
  std::vector<PairMatches> matches(pairs.size() * sets.size());
  for_each_index(matches.size(), threads, [&](std::size_t job) {
    const std::size_t s = job / pairs.size();
    const auto [a, b] = pairs[job % pairs.size()];
    matches[job] = match_pair(rig.cameras[a], input[a], features[s][a], features[s][a].corners,
                              rig.cameras[b], input[b], features[s][b], options.epipolar_px);
    matches[job].set = s;
    matches[job].a = a;
    matches[job].b = b;
  });

  // 3. A camera whose images fit neither neighbour: swapped, or its rig entry wrong.
  std::vector<std::size_t> pair_inliers(pairs.size(), 0);
  // The board's corners both cameras of a pair saw: exact matches, counted with the scene's.
  std::vector<std::vector<cv::Point2f>> board_xa(pairs.size()), board_xb(pairs.size());
  for (std::size_t p = 0; p < pairs.size(); ++p) {
    for (std::size_t s = 0; s < sets.size(); ++s)
      pair_inliers[p] += matches[s * pairs.size() + p].xa.size();
    if (boards) {
      detail::board_pair_matches(*boards, pairs[p].first, pairs[p].second, board_xa[p],
                                 board_xb[p]);
      pair_inliers[p] += board_xa[p].size();
    }
  }
  const auto misfit = [&](std::size_t p) { return pair_inliers[p] < options.min_pair_matches; };
  // Only where most of the ring matched: a scene without texture fails every pair alike.
  const auto matched = static_cast<std::size_t>(
      std::count_if(pair_inliers.begin(), pair_inliers.begin() + static_cast<long>(ring_pairs),
                    [&](std::size_t m) { return m >= options.min_pair_matches; }));
  if (n >= 3 && 2 * matched >= ring_pairs) {
    for (std::size_t c = 0; c < n; ++c) {
      const std::size_t before = (c + n - 1) % n;  // pair (c-1, c)
      if (!misfit(before) || !misfit(c)) continue;
      return fail(
          rig.cameras[c].id,
          fmt::format("its images fit neither neighbour ({}: {} matches, {}: {}; at least "
                      "{} needed): is it swapped with another camera, or its entry in "
                      "the rig file wrong?",
                      rig.cameras[pairs[before].first].id, pair_inliers[before],
                      rig.cameras[pairs[c].second].id, pair_inliers[c], options.min_pair_matches));
    }
  }
  for (std::size_t p = 0; p < ring_pairs; ++p) {
    if (pair_inliers[p] >= options.min_pair_matches) continue;
    const auto [a, b] = pairs[p];
    if (boards) {
      return fail(fmt::format("{}-{}", rig.cameras[a].id, rig.cameras[b].id),
                  fmt::format("{} matches over {} sets, {} of them the board's (at least {} "
                              "needed): the scene has too little texture where these two "
                              "overlap, and {}",
                              pair_inliers[p], sets.size(), board_xa[p].size(),
                              options.min_pair_matches, detail::board_advice(*boards, rig, a, b)));
    }
    return fail(
        fmt::format("{}-{}", rig.cameras[a].id, rig.cameras[b].id),
        fmt::format("{} matches over {} sets (at least {} needed): the scene has too little "
                    "texture where these two overlap; film a board both see (--board) or more "
                    "sets",
                    pair_inliers[p], sets.size(), options.min_pair_matches));
  }

  // 3b. Chains: where each corner of a camera was found in its neighbour, tracked on into the
  // neighbour's neighbour (the views of cameras two apart can differ too much to track between
  // directly).
  std::vector<PairMatches> chained(ring_pairs * sets.size());
  if (n >= 3) {
    for_each_index(chained.size(), threads, [&](std::size_t job) {
      const std::size_t s = job / ring_pairs, p = job % ring_pairs;
      const PairMatches& first = matches[s * pairs.size() + p];
      const std::size_t b = first.b, c = (b + 1) % n;
      if (c == first.a || first.xb.empty()) return;
      chained[job] = match_pair(rig.cameras[b], input[b], features[s][b], first.xb, rig.cameras[c],
                                input[c], features[s][c], options.epipolar_px);
      chained[job].set = s;
      chained[job].a = b;
      chained[job].b = c;
    });
  }

  // 4. Tracks: each corner of a camera with where the tracker found it in the cameras after
  // it (its neighbour, and the next-but-one, directly or through the neighbour): points seen by
  // three cameras pin their depth, and with it the turn about the vertical that two views alone
  // would trade for depth.
  std::map<std::tuple<std::size_t, std::size_t, std::size_t>, std::vector<Observation>> by_corner;
  for (const auto& m : matches) {
    if (m.xa.empty()) continue;
    std::vector<cv::Point2f> na, nb;
    detail::undistort_points(rig.cameras[m.a].intrinsics, rig.cameras[m.a].distortion, m.xa, na);
    detail::undistort_points(rig.cameras[m.b].intrinsics, rig.cameras[m.b].distortion, m.xb, nb);
    for (std::size_t i = 0; i < m.xa.size(); ++i) {
      auto& obs = by_corner[{m.set, m.a, m.corner[i]}];
      if (obs.empty()) obs.push_back({m.a, m.xa[i], na[i]});
      obs.push_back({m.b, m.xb[i], nb[i]});
    }
  }
  for (std::size_t job = 0; job < chained.size(); ++job) {
    const PairMatches& m = chained[job];
    if (m.xb.empty()) continue;
    const PairMatches& first = matches[m.set * pairs.size() + job % ring_pairs];
    std::vector<cv::Point2f> nc;
    detail::undistort_points(rig.cameras[m.b].intrinsics, rig.cameras[m.b].distortion, m.xb, nc);
    for (std::size_t i = 0; i < m.xb.size(); ++i) {
      // m.corner[i] indexes first's matches; its corner of camera first.a starts the track.
      auto& obs = by_corner[{m.set, first.a, first.corner[m.corner[i]]}];
      if (std::any_of(obs.begin(), obs.end(),
                      [&](const Observation& o) { return o.camera == m.b; }))
        continue;  // found directly too
      obs.push_back({m.b, m.xb[i], nc[i]});
    }
  }
  std::vector<std::vector<Observation>> track_list;
  for (auto& [key, obs] : by_corner) track_list.push_back(std::move(obs));

  // 5. The adjustment, from the input rig's poses.
  std::vector<std::array<double, 3>> rotation(n), centre(n);
  std::vector<std::array<double, 4>> k(n);
  for (std::size_t c = 0; c < n; ++c) {
    const Eigen::Matrix3d r = input[c].rotation;
    double rm[9];
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) rm[j * 3 + i] = r(i, j);  // column major
    ceres::RotationMatrixToAngleAxis(rm, rotation[c].data());
    const Eigen::Vector3d cc = input[c].centre();
    centre[c] = {cc.x(), cc.y(), cc.z()};
    const Intrinsics& ki = rig.cameras[c].intrinsics;
    k[c] = {ki.fx, ki.fy, ki.cx, ki.cy};
  }
  // Each track's point: where the first two rays pass closest, along the first. Rays of
  // neighbours a few centimetres apart under rotations a degree off may meet behind the camera,
  // a hand's width in front of it or kilometres away; such a start (a tenth of a percent of the
  // tracks) can pull the whole adjustment into a wrong minimum (seen on 12-camera rings of 90
  // degrees, bench/history.md), so those points start at the other tracks' median depth instead.
  constexpr double kNearestM = 0.3, kFarthestM = 50;
  std::vector<std::array<double, 3>> points(track_list.size());
  std::vector<double> depth(track_list.size(), -1);
  const auto ray = [&](const Observation& o) {
    const Eigen::Vector3d d =
        input[o.camera].rotation.transpose() * Eigen::Vector3d(o.normalised.x, o.normalised.y, 1);
    return std::pair{input[o.camera].centre(), d.normalized()};
  };
  std::vector<double> plausible;
  for (std::size_t t = 0; t < track_list.size(); ++t) {
    const auto [c1, d1] = ray(track_list[t][0]);
    const auto [c2, d2] = ray(track_list[t][1]);
    const Eigen::Vector3d w = c1 - c2;
    const double b = d1.dot(d2), d = d1.dot(w), e = d2.dot(w);
    const double denom = 1 - b * b;
    if (denom > 1e-9) depth[t] = (b * e - d) / denom;
    if (depth[t] > kNearestM && depth[t] < kFarthestM) plausible.push_back(depth[t]);
  }
  const double typical_m = detail::median_or(std::move(plausible), 5);
  for (std::size_t t = 0; t < track_list.size(); ++t) {
    const auto [c1, d1] = ray(track_list[t][0]);
    const double s1 = depth[t] > kNearestM && depth[t] < kFarthestM ? depth[t] : typical_m;
    const Eigen::Vector3d x = c1 + s1 * d1;
    points[t] = {x.x(), x.y(), x.z()};
  }
  // The board's placements: rigid, a pose each (world_from_board) from its first view; their
  // corners are the board file's.
  const std::size_t placements = boards ? boards->placements.size() : 0;
  std::vector<std::array<double, 3>> board_rotation(placements), board_translation(placements);
  std::vector<std::vector<bool>> board_kept(placements);
  for (std::size_t i = 0; i < placements; ++i) {
    const detail::BoardPlacement& b = boards->placements[i];
    double rm[9];
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) rm[c * 3 + r] = b.rotation(r, c);  // column major
    ceres::RotationMatrixToAngleAxis(rm, board_rotation[i].data());
    board_translation[i] = {b.translation.x(), b.translation.y(), b.translation.z()};
    board_kept[i].assign(b.seen.size(), true);
  }
  const auto board_cost = [&](const detail::BoardObservation& o) {
    const auto& d = rig.cameras[o.camera].distortion;
    const Eigen::Vector3d at = detail::board_corner(*options.board, o.corner);
    return detail::BoardCornerCost<Reprojection>{Reprojection{o.pixel.x, o.pixel.y, d},
                                                 {at.x(), at.y(), at.z()}};
  };
  ceres::Solver::Options solver;
  solver.linear_solver_type = ceres::DENSE_SCHUR;
  solver.max_num_iterations = 100;
  solver.num_threads = static_cast<int>(threads);
  solver.function_tolerance = 1e-7;
  const auto residual_px = [&](std::size_t t, const Observation& o) {
    const auto& d = rig.cameras[o.camera].distortion;
    const Reprojection r{o.pixel.x, o.pixel.y, d};
    std::array<double, 2> e{};
    r(rotation[o.camera].data(), centre[o.camera].data(), points[t].data(), k[o.camera].data(),
      e.data());
    return std::hypot(e[0], e[1]);
  };
  // First the rotations and points with every centre held where the rig says: from the small
  // baselines of a ring the centres are weakly observable, and a rotation error is what breaks
  // the stereo. The tracks that then still miss by more than kOutlierPx are dropped (matches the
  // epipolar band let through). Then the centres too, and once more after a tighter cut, each tied
  // to the rig's by a prior of kCentreSigmaM: a built ring is within millimetres of its drawing,
  // and the scene alone cannot say where along the ring a camera sits when it is far away.
  constexpr double kOutlierPx = 3;
  constexpr double kCentreSigmaM = 0.02;
  std::vector<bool> kept(track_list.size(), true);
  std::vector<std::vector<ceres::ResidualBlockId>> blocks_of_camera(n);
  std::vector<std::pair<std::size_t, ceres::ResidualBlockId>> centre_priors;  // camera, block
  std::unique_ptr<ceres::Problem> problem;
  // Passes: centres held; centres free; centres free again after the tighter outlier cut.
  constexpr std::array<double, 3> kCutPx = {kOutlierPx, kOutlierPx / 3, 0};
  for (std::size_t pass = 0; pass < kCutPx.size(); ++pass) {
    const bool free_centres = pass > 0;
    problem = std::make_unique<ceres::Problem>();
    for (auto& b : blocks_of_camera) b.clear();
    centre_priors.clear();
    for (std::size_t t = 0; t < track_list.size(); ++t) {
      if (!kept[t]) continue;
      for (const Observation& o : track_list[t]) {
        const auto& d = rig.cameras[o.camera].distortion;
        auto* cost = new ceres::AutoDiffCostFunction<Reprojection, 2, 3, 3, 3, 4>(
            new Reprojection{o.pixel.x, o.pixel.y, d});
        blocks_of_camera[o.camera].push_back(problem->AddResidualBlock(
            cost, new ceres::HuberLoss(1.0), rotation[o.camera].data(), centre[o.camera].data(),
            points[t].data(), k[o.camera].data()));
      }
    }
    for (std::size_t i = 0; i < placements; ++i) {
      const auto& seen = boards->placements[i].seen;
      for (std::size_t j = 0; j < seen.size(); ++j) {
        if (!board_kept[i][j]) continue;
        const detail::BoardObservation& o = seen[j];
        using Cost = detail::BoardCornerCost<Reprojection>;
        auto* cost =
            new ceres::AutoDiffCostFunction<Cost, 2, 3, 3, 3, 3, 4>(new Cost(board_cost(o)));
        blocks_of_camera[o.camera].push_back(problem->AddResidualBlock(
            cost, new ceres::HuberLoss(1.0), rotation[o.camera].data(), centre[o.camera].data(),
            board_rotation[i].data(), board_translation[i].data(), k[o.camera].data()));
      }
    }
    for (std::size_t c = 0; c < n; ++c) {
      if (!problem->HasParameterBlock(centre[c].data())) continue;
      if (!free_centres || c == 0) {
        problem->SetParameterBlockConstant(centre[c].data());
      } else {
        const Eigen::Vector3d at = input[c].centre();
        centre_priors.emplace_back(
            c, problem->AddResidualBlock(
                   new ceres::AutoDiffCostFunction<CentrePrior, 3, 3>(
                       new CentrePrior{{at.x(), at.y(), at.z()}, 1 / kCentreSigmaM}),
                   nullptr, centre[c].data()));
      }
    }
    // The gauge: cam00's pose stays (the world frame is fixed afterwards).
    if (problem->HasParameterBlock(rotation[0].data()))
      problem->SetParameterBlockConstant(rotation[0].data());
    for (std::size_t c = 0; c < n; ++c) {
      if (!options.refine_intrinsics && problem->HasParameterBlock(k[c].data()))
        problem->SetParameterBlockConstant(k[c].data());
    }
    for (std::size_t c = 0; c < n; ++c) {
      if (!blocks_of_camera[c].empty()) continue;
      return fail(rig.cameras[c].id,
                  "none of its matches fit the others (after the adjustment's outlier cut): its "
                  "images, its intrinsics or its place in the rig are wrong");
    }
    std::size_t board_observations = 0;
    for (const auto& b : board_kept) board_observations += std::count(b.begin(), b.end(), true);
    say(fmt::format("adjustment, pass {} of {}: {} tracks{}", pass + 1, kCutPx.size(),
                    std::count(kept.begin(), kept.end(), true),
                    boards ? fmt::format(", {} board corners", board_observations) : ""));
    // The first pass only has to come close enough to tell outliers from the rest.
    solver.max_num_iterations = pass == 0 ? 10 : 50;
    ceres::Solver::Summary summary;
    ceres::Solve(solver, problem.get(), &summary);
    if (!summary.IsSolutionUsable()) return fail("bundle adjustment", summary.message);
    if (kCutPx[pass] == 0) break;
    for (std::size_t t = 0; t < track_list.size(); ++t) {
      for (const Observation& o : track_list[t]) {
        if (residual_px(t, o) > kCutPx[pass]) kept[t] = false;
      }
    }
    for (std::size_t i = 0; i < placements; ++i) {
      const auto& seen = boards->placements[i].seen;
      for (std::size_t j = 0; j < seen.size(); ++j) {
        const detail::BoardObservation& o = seen[j];
        std::array<double, 2> e{};
        board_cost(o)(rotation[o.camera].data(), centre[o.camera].data(), board_rotation[i].data(),
                      board_translation[i].data(), k[o.camera].data(), e.data());
        if (std::hypot(e[0], e[1]) > kCutPx[pass]) board_kept[i][j] = false;
      }
    }
  }

  // 6. The world frame of geometry.md.
  ExtrinsicsResult result;
  std::vector<CamFromWorld> estimated(n);
  for (std::size_t c = 0; c < n; ++c) {
    double rm[9];
    ceres::AngleAxisToRotationMatrix(rotation[c].data(), rm);
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) estimated[c].rotation(i, j) = rm[j * 3 + i];
    const Eigen::Vector3d cc(centre[c][0], centre[c][1], centre[c][2]);
    estimated[c].translation = -estimated[c].rotation * cc;
  }
  const RingFrame frame = ring_frame(estimated, azimuth(axis_of(input[0])), rig.radius_m);
  const Eigen::Matrix3d& world = frame.rotation;
  const double s = frame.scale;
  result.rig = rig;
  for (std::size_t c = 0; c < n; ++c) {
    estimated[c] = frame.apply(estimated[c]);
    result.rig.cameras[c].pose = estimated[c];
    if (options.refine_intrinsics) {
      Intrinsics& ki = result.rig.cameras[c].intrinsics;
      ki.fx = k[c][0];
      ki.fy = k[c][1];
      ki.cx = k[c][2];
      ki.cy = k[c][3];
    }
  }

  // 7. The report.
  // A camera with few points that three cameras see has its turn about the vertical pinned by
  // little (two views trade it for depth): say so rather than hand over a rig that may be worse.
  constexpr std::size_t kFewThreeView = 150;
  std::vector<std::size_t> three_view(n, 0);
  for (std::size_t t = 0; t < track_list.size(); ++t) {
    if (!kept[t] || track_list[t].size() < 3) continue;
    for (const Observation& o : track_list[t]) ++three_view[o.camera];
  }
  // A board both it and a neighbour saw pins it as well: its known size gives its depth.
  constexpr std::size_t kFewBoardCorners = 20;
  std::vector<std::size_t> board_corners(n, 0);
  for (std::size_t i = 0; i < placements; ++i) {
    const auto& seen = boards->placements[i].seen;
    for (std::size_t j = 0; j < seen.size(); ++j) {
      if (board_kept[i][j]) ++board_corners[seen[j].camera];
    }
  }
  // With next to no such points its turn is not determined at all (a ring whose next-but-one
  // neighbours do not overlap, or a scene of repeated squares): refused, not handed over.
  constexpr std::size_t kTooFewThreeView = 20;
  std::vector<std::string> undetermined;
  for (std::size_t c = 0; c < n; ++c) {
    if (three_view[c] < kTooFewThreeView && board_corners[c] < kFewBoardCorners)
      undetermined.push_back(rig.cameras[c].id);
  }
  if (!undetermined.empty()) {
    return fail(
        fmt::format("{}", fmt::join(undetermined, ", ")),
        fmt::format("fewer than {} points seen by three cameras and no board that pins {}: "
                    "{} turn about the vertical cannot be told from the depth of what two "
                    "cameras see; film a board between each pair at two distances (--board), "
                    "or a scene that next-but-one neighbours both see",
                    kTooFewThreeView, undetermined.size() == 1 ? "it" : "them",
                    undetermined.size() == 1 ? "its" : "their"));
  }
  for (std::size_t c = 0; c < n; ++c) {
    if (three_view[c] >= kFewThreeView || board_corners[c] >= kFewBoardCorners) continue;
    result.warnings.push_back(fmt::format(
        "{}: only {} points seen by three cameras: its turn about the vertical is poorly "
        "determined; check the vertical residuals, film more sets or a more textured scene",
        rig.cameras[c].id, three_view[c]));
  }
  std::vector<double> sum(n, 0);
  std::vector<std::size_t> count(n, 0);
  double total = 0;
  std::size_t total_count = 0;
  for (std::size_t c = 0; c < n; ++c) {
    for (const auto id : blocks_of_camera[c]) {
      double cost = 0;
      std::array<double, 2> r{};
      problem->EvaluateResidualBlock(id, false, &cost, r.data(), nullptr);
      const double sq = r[0] * r[0] + r[1] * r[1];
      sum[c] += sq;
      ++count[c];
      total += sq;
      ++total_count;
    }
  }
  // The centres' uncertainty along the ring, from the adjustment's covariance. Ceres takes every
  // residual to have unit variance; a pixel's is the matches' own, sigma^2 = the squared misfits
  // over their degrees of freedom. The information is J_r'J_r / sigma^2 + J_p'J_p (p: the
  // centres' priors), so the covariance is sigma^2 (J_r'J_r + sigma^2 J_p'J_p)^-1: the priors
  // are weighted by sigma for the computation and the result scaled by sigma^2.
  std::vector<double> along_sigma(n, -1);
  say("the centres' uncertainty");
  const double pixel_sigma =
      std::sqrt(total / std::max(1.0, 2.0 * static_cast<double>(total_count) -
                                          static_cast<double>(problem->NumParameters())));
  for (const auto& [c, block] : centre_priors) {
    problem->RemoveResidualBlock(block);
    const Eigen::Vector3d at = input[c].centre();
    problem->AddResidualBlock(new ceres::AutoDiffCostFunction<CentrePrior, 3, 3>(new CentrePrior{
                                  {at.x(), at.y(), at.z()}, pixel_sigma / kCentreSigmaM}),
                              nullptr, centre[c].data());
  }
  {
    ceres::Covariance::Options co;
    co.num_threads = static_cast<int>(threads);
    co.algorithm_type = ceres::SPARSE_QR;
    ceres::Covariance covariance(co);
    std::vector<std::pair<const double*, const double*>> wanted;
    for (std::size_t c = 1; c < n; ++c) wanted.emplace_back(centre[c].data(), centre[c].data());
    if (covariance.Compute(wanted, problem.get())) {
      for (std::size_t c = 1; c < n; ++c) {
        Eigen::Matrix3d cov;
        covariance.GetCovarianceBlock(centre[c].data(), centre[c].data(), cov.data());
        // In the fixed world frame (scaled); the tangent of the ring at the camera.
        const Eigen::Matrix3d m =
            pixel_sigma * pixel_sigma * s * s * world * cov * world.transpose();
        const Eigen::Vector3d at = estimated[c].centre();
        const Eigen::Vector3d tangent =
            Eigen::Vector3d(-at.z(), 0, at.x()).normalized();  // perpendicular in Y = 0
        along_sigma[c] = std::sqrt(std::max(0.0, tangent.dot(m * tangent))) * 1e3;
      }
      along_sigma[0] = 0;  // held (the gauge)
    } else {
      result.warnings.push_back("the centres' covariance could not be computed");
    }
  }
  for (std::size_t c = 0; c < n; ++c) {
    ExtrinsicsCamera cam;
    cam.id = rig.cameras[c].id;
    cam.matches = count[c];
    cam.reprojection_rms_px = count[c] ? std::sqrt(sum[c] / static_cast<double>(count[c])) : 0;
    cam.rotation_change_deg =
        rotation_angle_deg(estimated[c].rotation * input[c].rotation.transpose());
    cam.translation_change_mm = (estimated[c].centre() - input[c].centre()).norm() * 1e3;
    cam.along_ring_sigma_mm = along_sigma[c];
    result.cameras.push_back(cam);
  }
  result.rms_px = total_count ? std::sqrt(total / static_cast<double>(total_count)) : 0;
  if (boards) {
    ExtrinsicsBoard& rb = result.board;
    rb.given = true;
    rb.views = boards->views;
    rb.placements = placements;
    rb.used_views = boards->used_views;
    rb.relabelled = boards->relabelled;
    rb.notes = boards->notes;
    for (const std::size_t m : board_corners) rb.corners += m;
    // The scale check: the adjustment's ring measured in the board's metres (square_m).
    if (rb.corners > 0) rb.ring_radius_m = rig.radius_m / s;
    // A built ring is within a few millimetres of its drawing (0.1 to 0.5 % of its radius on
    // the sim's perturbed rigs, which the board measures to 0.05 %); a board printed at the wrong
    // size, or square_m not measured, is out by more.
    constexpr double kScaleTolerance = 0.01;
    if (rb.ring_radius_m > 0 && std::abs(rb.ring_radius_m / rig.radius_m - 1) > kScaleTolerance) {
      result.warnings.push_back(fmt::format(
          "the board measures the ring's radius as {:.4f} m, the rig says {:.4f} m ({:+.1f} %): "
          "is the board file's square_m the printed board's, measured? (the output keeps the "
          "rig's radius)",
          rb.ring_radius_m, rig.radius_m, (rb.ring_radius_m / rig.radius_m - 1) * 100));
    }
  }
  for (std::size_t p = 0; p < pairs.size(); ++p) {
    const auto [a, b] = pairs[p];
    std::vector<cv::Point2f> xa, xb;
    for (std::size_t set = 0; set < sets.size(); ++set) {
      const PairMatches& m = matches[set * pairs.size() + p];
      xa.insert(xa.end(), m.xa.begin(), m.xa.end());
      xb.insert(xb.end(), m.xb.begin(), m.xb.end());
    }
    xa.insert(xa.end(), board_xa[p].begin(), board_xa[p].end());
    xb.insert(xb.end(), board_xb[p].begin(), board_xb[p].end());
    ExtrinsicsPair pr;
    pr.a = a;
    pr.b = b;
    pr.matches = pair_inliers[p];
    pr.board_matches = board_xa[p].size();
    pr.vertical_residual_px =
        vertical_residual(rig.cameras[a], estimated[a], rig.cameras[b], estimated[b], xa, xb);
    pr.vertical_residual_before_px =
        vertical_residual(rig.cameras[a], input[a], rig.cameras[b], input[b], xa, xb);
    result.pairs.push_back(pr);
    if (p >= ring_pairs && pr.matches < options.min_pair_matches) {
      result.warnings.push_back(fmt::format("{}-{}: only {} matches (next-but-one neighbours)",
                                            rig.cameras[a].id, rig.cameras[b].id, pr.matches));
    }
  }
  result.seconds = std::chrono::duration<double>(Clock::now() - started).count();
  return result;
}

}  // namespace omnicap::calib
