// A board seen by neighbouring cameras as exact correspondences for the extrinsics
// (board_tracks.h).
//
// Followed: OpenCV 4.6's calib3d documentation of solvePnP (SOLVEPNP_IPPE for a plane),
// solvePnPRefineLM and findHomography.

#include "board_tracks.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <optional>
#include <set>
#include <utility>

#include <fmt/format.h>
#include <Eigen/Geometry>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "lens_cv.h"
#include "omnicap/calib/board.h"
#include "omnicap/calib/intrinsics.h"  // for_each_index

namespace omnicap::calib::detail {

namespace {

constexpr double kRadToDeg = 180.0 / M_PI;

/// A view's board in the world under the input rig: world_from_board, its centre, and how well
/// its corners fit the board through the lens.
struct ViewPose {
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();  ///< the board's centre, world
  double distance = 0;                               ///< from the camera
  double rms_px = 0;
};

ViewPose view_pose(const config::Board& board, const config::CameraSpec& camera,
                   const CamFromWorld& pose, const BoardView& view) {
  std::vector<cv::Point3d> object;
  for (const int id : view.ids) {
    const Eigen::Vector3d p = board_corner(board, id);
    object.emplace_back(p.x(), p.y(), p.z());
  }
  std::vector<cv::Point2d> image(view.image.begin(), view.image.end());
  const cv::Matx33d k = camera_matrix(camera.intrinsics);
  cv::Mat rvec, tvec;
  // IPPE: the planar case's own solution (it needs 4 points or more); then Levenberg-Marquardt
  // on the reprojection error. solvePnP knows only the pinhole lens: a fisheye view is posed from
  // its corners undistorted (to the pixels of a lens without distortion and the same K), and its
  // error measured through the fisheye projection.
  if (camera.distortion.is_fisheye()) {
    std::vector<cv::Point2f> undistorted;
    undistort_points(camera.intrinsics, camera.distortion, view.image, undistorted, cv::noArray(),
                     k);
    const std::vector<cv::Point2d> pinhole(undistorted.begin(), undistorted.end());
    cv::solvePnP(object, pinhole, k, cv::noArray(), rvec, tvec, false, cv::SOLVEPNP_IPPE);
    cv::solvePnPRefineLM(object, pinhole, k, cv::noArray(), rvec, tvec);
  } else {
    const cv::Mat d = distortion_of(camera.distortion);
    cv::solvePnP(object, image, k, d, rvec, tvec, false, cv::SOLVEPNP_IPPE);
    cv::solvePnPRefineLM(object, image, k, d, rvec, tvec);
  }
  std::vector<cv::Point2d> projected;
  project_points(object, rvec, tvec, camera.intrinsics, camera.distortion, projected);
  double sum = 0;
  for (std::size_t i = 0; i < image.size(); ++i) {
    const cv::Point2d e = projected[i] - image[i];
    sum += e.dot(e);
  }
  cv::Matx33d r;
  cv::Rodrigues(rvec, r);
  Eigen::Matrix3d cam_from_board;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) cam_from_board(i, j) = r(i, j);
  const Eigen::Vector3d t(tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2));
  ViewPose out;
  // x_cam = R_c X + t_c, so X = R_c^T (x_cam - t_c).
  out.rotation = pose.rotation.transpose() * cam_from_board;
  out.translation = pose.rotation.transpose() * (t - pose.translation);
  const Eigen::Vector3d middle(board.width_m() / 2, board.height_m() / 2, 0);
  out.centre = out.rotation * middle + out.translation;
  out.distance = (out.centre - pose.centre()).norm();
  out.rms_px = std::sqrt(sum / static_cast<double>(image.size()));
  return out;
}

/// The board's turns that map its grid of inner corners onto itself, as maps of corner ids: a
/// chessboard's order may be any of them (a ChArUco board's ids are its markers': none). The
/// first is the identity.
std::vector<std::vector<int>> relabellings(const config::Board& board) {
  const int w = board.inner_cols(), h = board.inner_rows();
  std::vector<std::vector<int>> maps;
  const auto make = [&](auto turn) {
    std::vector<int> m(static_cast<std::size_t>(w * h));
    for (int j = 0; j < h; ++j)
      for (int i = 0; i < w; ++i) {
        const auto [ti, tj] = turn(i, j);
        m[static_cast<std::size_t>(j * w + i)] = tj * w + ti;
      }
    maps.push_back(std::move(m));
  };
  make([](int i, int j) { return std::pair{i, j}; });
  if (board.type != config::BoardType::chessboard) return maps;
  make([&](int i, int j) { return std::pair{w - 1 - i, h - 1 - j}; });  // half a turn
  if (w == h) {
    make([&](int i, int j) { return std::pair{w - 1 - j, i}; });  // a quarter turn
    make([&](int i, int j) { return std::pair{j, w - 1 - i}; });  // and back
  }
  return maps;
}

std::string set_list(const std::vector<std::size_t>& sets) {
  std::string s = sets.size() == 1 ? "set " : "sets ";
  for (std::size_t i = 0; i < sets.size(); ++i) s += (i ? ", " : "") + std::to_string(sets[i]);
  return s;
}

double turn_deg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(a.transpose() * b).angle() * kRadToDeg;
}

/// The outline of a found board and a square and a half around it (where its outer squares'
/// corners and its margin are), through the homography of its corners.
std::vector<cv::Point2f> outline_of(const config::Board& board, const BoardCorners& found) {
  if (found.ids.size() < 4) return {};
  std::vector<cv::Point2f> plane;
  for (const cv::Point3f& p : found.object) plane.emplace_back(p.x, p.y);
  const cv::Mat h = cv::findHomography(plane, found.image, 0);
  if (h.empty()) return {};
  const auto m = static_cast<float>(1.5 * board.square_m);
  const auto w = static_cast<float>(board.width_m()), ht = static_cast<float>(board.height_m());
  const std::vector<cv::Point2f> box = {{-m, -m}, {w + m, -m}, {w + m, ht + m}, {-m, ht + m}};
  std::vector<cv::Point2f> out;
  cv::perspectiveTransform(box, out, h);
  return out;
}

}  // namespace

Eigen::Vector3d board_corner(const config::Board& board, int id) {
  const int i = id % board.inner_cols(), j = id / board.inner_cols();
  return {(i + 1) * board.square_m, (j + 1) * board.square_m, 0};
}

BoardTracks group_board_views(const config::Board& board, const config::Rig& rig,
                              std::span<const CamFromWorld> input,
                              const std::vector<std::vector<std::optional<BoardView>>>& views,
                              const BoardFit& fit) {
  BoardTracks out;
  const auto maps = relabellings(board);
  const std::size_t n = rig.cameras.size();
  out.found.assign(views.size(), std::vector<bool>(n, false));
  for (std::size_t s = 0; s < views.size(); ++s) {
    struct Candidate {
      std::size_t camera;
      const BoardView* view;
      ViewPose pose;
    };
    std::vector<Candidate> candidates;
    for (std::size_t c = 0; c < n && c < views[s].size(); ++c) {
      if (!views[s][c]) continue;
      const BoardView& v = *views[s][c];
      out.found[s][c] = true;
      ++out.views;
      const std::string who = fmt::format("set {}, {}", s, rig.cameras[c].id);
      if (static_cast<int>(v.ids.size()) < fit.min_corners) {
        out.notes.push_back(fmt::format("{}: only {} corners of the board (at least {})", who,
                                        v.ids.size(), fit.min_corners));
        continue;
      }
      std::set<int> columns, rows;
      for (const int id : v.ids) {
        columns.insert(id % board.inner_cols());
        rows.insert(id / board.inner_cols());
      }
      if (columns.size() < 2 || rows.size() < 2) {
        out.notes.push_back(fmt::format("{}: the board's corners lie on one line", who));
        continue;
      }
      const ViewPose pose = view_pose(board, rig.cameras[c], input[c], v);
      if (pose.rms_px > fit.max_rms_px) {
        out.notes.push_back(fmt::format(
            "{}: its corners do not fit a flat board of the file's size through the rig's lens "
            "(rms {:.2f} px, at most {:g}): a wrong detection, a bent board or a wrong lens",
            who, pose.rms_px, fit.max_rms_px));
        continue;
      }
      candidates.push_back({c, &v, pose});
    }
    // The views with the most corners first: they set each placement's pose and corner order.
    std::stable_sort(candidates.begin(), candidates.end(), [](const auto& x, const auto& y) {
      return x.view->ids.size() > y.view->ids.size();
    });
    struct Group {
      BoardPlacement placement;
      ViewPose pose;  // its first view's
      std::vector<std::size_t> relabelled;
    };
    std::vector<Group> groups;
    std::vector<std::pair<std::size_t, std::string>> alone;  // candidate, why
    for (const Candidate& cand : candidates) {
      // The placement and the corner order (one of the board's turns) that this view agrees
      // with best under the input rig: within a few degrees and centimetres. A board numbered
      // from the other end is half a turn off, a different board elsewhere.
      std::optional<std::size_t> best_group, best_map;
      double best_turn = fit.max_turn_deg;
      double nearest_offset = 1e9, nearest_turn = 0;
      std::size_t nearest = 0;
      std::vector<ViewPose> turned_poses = {cand.pose};
      for (std::size_t m = 1; m < maps.size() && !groups.empty(); ++m) {
        BoardView turned = *cand.view;
        for (int& id : turned.ids) id = maps[m][static_cast<std::size_t>(id)];
        turned_poses.push_back(
            view_pose(board, rig.cameras[cand.camera], input[cand.camera], turned));
      }
      for (std::size_t g = 0; g < groups.size(); ++g) {
        for (std::size_t m = 0; m < turned_poses.size(); ++m) {
          const ViewPose& pose = turned_poses[m];
          const double offset = (pose.centre - groups[g].pose.centre).norm();
          const double turn = turn_deg(groups[g].pose.rotation, pose.rotation);
          if (offset < nearest_offset) {
            nearest_offset = offset;
            nearest_turn = turn;
            nearest = g;
          }
          const double reach = fit.max_offset * 0.5 * (pose.distance + groups[g].pose.distance);
          if (offset <= reach && turn <= best_turn) {
            best_turn = turn;
            best_group = g;
            best_map = m;
          }
        }
      }
      if (!best_group) {
        // The first view of a new placement, in the order the detector gave. Why it joined no
        // other, where one is near (the same place, turned): for the notes, if it stays alone.
        Group g;
        g.placement.set = s;
        g.placement.rotation = cand.pose.rotation;
        g.placement.translation = cand.pose.translation;
        g.pose = cand.pose;
        g.placement.cameras.push_back(cand.camera);
        for (std::size_t i = 0; i < cand.view->ids.size(); ++i)
          g.placement.seen.push_back({cand.camera, cand.view->ids[i], cand.view->image[i]});
        std::string why = "no other camera saw the board there in this set";
        if (!groups.empty() && nearest_offset <= fit.max_offset * cand.pose.distance) {
          why = fmt::format(
              "its board is {:.0f} mm from {}'s view of one but turned {:.0f} degrees from it "
              "whichever way its corners are numbered: a wrong detection, or another board",
              nearest_offset * 1e3, rig.cameras[groups[nearest].placement.cameras[0]].id,
              nearest_turn);
        }
        alone.emplace_back(groups.size(), why);
        groups.push_back(std::move(g));
        continue;
      }
      Group& g = groups[*best_group];
      g.placement.cameras.push_back(cand.camera);
      if (*best_map != 0) g.relabelled.push_back(cand.camera);
      for (std::size_t i = 0; i < cand.view->ids.size(); ++i) {
        const int id = maps[*best_map][static_cast<std::size_t>(cand.view->ids[i])];
        g.placement.seen.push_back({cand.camera, id, cand.view->image[i]});
      }
    }
    for (std::size_t g = 0; g < groups.size(); ++g) {
      Group& group = groups[g];
      if (group.placement.cameras.size() < 2) {
        const auto it =
            std::find_if(alone.begin(), alone.end(), [&](const auto& a) { return a.first == g; });
        out.notes.push_back(
            fmt::format("set {}, {}: not used: {}", s, rig.cameras[group.placement.cameras[0]].id,
                        it != alone.end() ? it->second : std::string("no other camera saw it")));
        continue;
      }
      out.used_views += group.placement.cameras.size();
      out.relabelled += group.relabelled.size();
      out.placements.push_back(std::move(group.placement));
    }
  }
  return out;
}

BoardTracks find_board_tracks(const config::Board& board, const config::Rig& rig,
                              std::span<const CamFromWorld> input,
                              const std::vector<std::vector<cv::Mat>>& grey, unsigned threads,
                              const BoardFit& fit) {
  const std::size_t n = rig.cameras.size();
  std::vector<std::vector<std::optional<BoardView>>> views(
      grey.size(), std::vector<std::optional<BoardView>>(n));
  std::vector<std::vector<std::vector<cv::Point2f>>> outline(
      grey.size(), std::vector<std::vector<cv::Point2f>>(n));
  for_each_index(grey.size() * n, threads, [&](std::size_t job) {
    const std::size_t s = job / n, c = job % n;
    if (c >= grey[s].size() || grey[s][c].empty()) return;
    auto found = detect_board(board, grey[s][c]);
    if (!found) return;
    outline[s][c] = outline_of(board, *found);
    views[s][c] = BoardView{std::move(found->ids), std::move(found->image)};
  });
  BoardTracks out = group_board_views(board, rig, input, views, fit);
  out.outline = std::move(outline);
  return out;
}

void drop_inside(std::vector<cv::Point2f>& points, const std::vector<cv::Point2f>& outline) {
  if (outline.size() < 3) return;
  std::erase_if(points,
                [&](const cv::Point2f& p) { return cv::pointPolygonTest(outline, p, false) >= 0; });
}

void board_pair_matches(const BoardTracks& tracks, std::size_t a, std::size_t b,
                        std::vector<cv::Point2f>& xa, std::vector<cv::Point2f>& xb) {
  for (const BoardPlacement& p : tracks.placements) {
    std::map<int, cv::Point2f> in_a;
    for (const BoardObservation& o : p.seen)
      if (o.camera == a) in_a[o.corner] = o.pixel;
    if (in_a.empty()) continue;
    for (const BoardObservation& o : p.seen) {
      if (o.camera != b) continue;
      const auto it = in_a.find(o.corner);
      if (it == in_a.end()) continue;
      xa.push_back(it->second);
      xb.push_back(o.pixel);
    }
  }
}

std::string board_advice(const BoardTracks& tracks, const config::Rig& rig, std::size_t a,
                         std::size_t b) {
  std::vector<std::size_t> in_a, in_b, together;
  for (std::size_t s = 0; s < tracks.found.size(); ++s) {
    if (tracks.found[s][a]) in_a.push_back(s);
    if (tracks.found[s][b]) in_b.push_back(s);
  }
  for (const BoardPlacement& p : tracks.placements) {
    const auto has = [&](std::size_t c) {
      return std::find(p.cameras.begin(), p.cameras.end(), c) != p.cameras.end();
    };
    if (has(a) && has(b) && std::find(together.begin(), together.end(), p.set) == together.end()) {
      together.push_back(p.set);
    }
  }
  const std::string& ida = rig.cameras[a].id;
  const std::string& idb = rig.cameras[b].id;
  // Why views of these two were not used, where they were found in the same set.
  std::string notes;
  for (const std::string& note : tracks.notes) {
    for (std::size_t s = 0; s < tracks.found.size(); ++s) {
      if (!tracks.found[s][a] || !tracks.found[s][b]) continue;
      const std::string prefix = fmt::format("set {}, ", s);
      if (note.starts_with(prefix + ida + ":") || note.starts_with(prefix + idb + ":"))
        notes += " (" + note + ")";
    }
  }
  constexpr const char* kPlace = "place it where both see it whole, in a set of its own";
  if (in_a.empty() && in_b.empty()) {
    return fmt::format("the board (--board) was found in no image of {} or {}: {}", ida, idb,
                       kPlace);
  }
  if (in_a.empty() || in_b.empty()) {
    const bool first = !in_a.empty();
    return fmt::format("the board (--board) was found by {} ({}) but in no image of {}: {}",
                       first ? ida : idb, set_list(first ? in_a : in_b), first ? idb : ida, kPlace);
  }
  if (together.empty()) {
    return fmt::format(
        "the board (--board) was found by {} ({}) and by {} ({}), but never seen by both at "
        "once{}: {}",
        ida, set_list(in_a), idb, set_list(in_b), notes, kPlace);
  }
  std::vector<cv::Point2f> xa, xb;
  board_pair_matches(tracks, a, b, xa, xb);
  std::sort(together.begin(), together.end());
  return fmt::format(
      "the board (--board) was seen by both in {}, but they share only {} of its corners{}: {}",
      set_list(together), xa.size(), notes, kPlace);
}

}  // namespace omnicap::calib::detail
