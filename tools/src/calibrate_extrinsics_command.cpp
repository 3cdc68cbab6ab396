// omnicap calibrate extrinsics (issue 26, shared/spec/interfaces.md "Calibration"): the ring's
// poses from ordinary scene frames, read from set folders, a recorded take or a running
// omnicapd (GET /sets/latest.tar, record/set_archive.h), estimated by
// calib::calibrate_extrinsics, written as the rig with poses; with --board, a board seen by
// neighbouring cameras adds its corners as exact matches.

#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <iostream>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <fmt/core.h>
#include <nlohmann/json.hpp>

#include "api_args.h"
#include "cli.h"
#include "frame_files.h"
#include "json_text.h"
#include "omnicap/calib/extrinsics.h"
#include "omnicap/config/board.h"
#include "omnicap/record/set_archive.h"
#include "omnicap/render/take_render.h"
#include "omnicap/render/take_sets.h"
#include "rig_source.h"

namespace omnicap::cli {
namespace {

namespace fs = std::filesystem;

struct ExtrinsicsArgs {
  std::string rig_path;
  std::vector<std::string> frames_dirs;
  std::string take_dir;
  std::string sets;
  std::string api;
  std::string token;
  std::string out;
  std::string board_path;
  bool json = false;
  bool refine_intrinsics = false;
  int max_features = 4000;
  std::size_t min_matches = 40;
  unsigned threads = 0;
};

/// The sets of a take in `range` (the take's own frames; the rig's cameras by id).
std::vector<calib::FrameSet> take_sets(const ExtrinsicsArgs& a, const config::Rig& rig,
                                       const std::string& rig_label) {
  const render::TakeSource take = value_or_bad_input(
      render::open_take_source(record::TakeLocation(a.take_dir), rig, rig_label));
  const render::SetRange range =
      a.sets.empty() ? render::SetRange{0, std::min<std::uint64_t>(1, take.sets())}
                     : value_or_bad_input(render::parse_set_range(a.sets, take.sets()));
  std::vector<calib::FrameSet> sets;
  auto read = render::read_sets(take, range.first, range.end, [&](render::TakeSet&& s) {
    // Views of the take's chunk buffers, which the set keeps: own copies outlive it.
    calib::FrameSet frames;
    for (const cv::Mat& f : s.frames) frames.push_back(f.clone());
    sets.push_back(std::move(frames));
    return true;
  });
  if (!read) throw BadInput(read.error());
  if (sets.empty()) {
    throw BadInput(fmt::format("{}: --sets {}: the take recorded none of these sets", a.take_dir,
                               a.sets.empty() ? std::string("0:1") : a.sets));
  }
  return sets;
}

/// --sets N with --api: the number of sets to grab, 1 or more.
std::uint64_t api_set_count(const std::string& text) {
  if (text.empty()) {
    throw BadInput(
        "calibrate extrinsics: --api needs --sets N, the number of sets to grab (1 or "
        "more)");
  }
  std::uint64_t n = 0;
  bool ok = text.size() <= 6 && text.find_first_not_of("0123456789") == std::string::npos;
  if (ok) n = std::stoull(text);
  if (!ok || n < 1 || n > 1000) {
    throw BadInput(fmt::format(
        "calibrate extrinsics: --sets {}: with --api, the number of sets to grab (1 to 1000)",
        text));
  }
  return n;
}

/// Throws BadInput unless the daemon's set has exactly the rig file's cameras, each of its size.
void check_daemon_cameras(const record::SetArchive& set, const LoadedRig& loaded,
                          const std::string& daemon) {
  std::map<std::string, const record::SetArchiveFrame*> by_id;
  for (const auto& f : set.frames) by_id[f.camera] = &f;
  // The cameras first, each way, then their sizes: a rig file of another rig says so before
  // its sizes differ.
  for (const config::CameraSpec& c : loaded.rig.cameras) {
    if (by_id.count(c.id) == 0) {
      throw BadInput(fmt::format(
          "camera {} of {} is not in the rig of {} ('{}': {} cameras): calibrate the rig "
          "file the daemon runs",
          c.id, loaded.label, daemon, set.rig, set.frames.size()));
    }
  }
  for (const auto& f : set.frames) {
    const bool known = std::any_of(loaded.rig.cameras.begin(), loaded.rig.cameras.end(),
                                   [&](const config::CameraSpec& c) { return c.id == f.camera; });
    if (!known) {
      throw BadInput(
          fmt::format("camera {} of {} is not in {}: calibrate the rig file the daemon "
                      "runs",
                      f.camera, daemon, loaded.label));
    }
  }
  for (const config::CameraSpec& c : loaded.rig.cameras) {
    const cv::Mat& image = by_id.at(c.id)->image;
    if (image.cols != c.intrinsics.width || image.rows != c.intrinsics.height) {
      throw BadInput(fmt::format(
          "camera {}: {} sends {}x{} frames, {} says {}x{} (the daemon's cameras.width/height, "
          "or another rig?)",
          c.id, daemon, image.cols, image.rows, loaded.label, c.intrinsics.width,
          c.intrinsics.height));
    }
  }
}

/// N distinct sets grabbed from a running omnicapd, each newer than the one before, in the rig
/// file's camera order.
std::vector<calib::FrameSet> api_sets(const ExtrinsicsArgs& a, const LoadedRig& loaded,
                                      ProgressLine& progress) {
  const std::uint64_t n = api_set_count(a.sets);
  const ApiArgs api{a.api, a.token, false};
  const std::string daemon = "omnicapd at " + a.api;
  std::vector<calib::FrameSet> sets;
  std::optional<std::uint64_t> after;
  for (std::uint64_t k = 1; k <= n; ++k) {
    progress.show(fmt::format("set {}/{}", k, n),
                  fmt::format("set {}/{} from {}{} ...", k, n, daemon,
                              after ? fmt::format(" (one newer than set {})", *after) : ""));
    // The daemon waits up to 5 s for a set newer than the last (wait_ms's default).
    const std::string body = body_or_throw(api, api_client(api).latest_set(after));
    auto archive = record::read_set_archive(body, daemon);
    if (!archive) throw CommandFailed(archive.error().message());
    if (k == 1) check_daemon_cameras(*archive, loaded, daemon);
    if (after && archive->sequence <= *after) {
      throw CommandFailed(fmt::format("{}: answered set {} when asked for one after {}", daemon,
                                      archive->sequence, *after));
    }
    std::map<std::string, cv::Mat> images;
    for (const auto& f : archive->frames) images[f.camera] = record::set_frame_image(f);
    calib::FrameSet frames;
    for (const config::CameraSpec& c : loaded.rig.cameras) {
      const auto it = images.find(c.id);
      if (it == images.end()) {
        throw CommandFailed(
            fmt::format("{}: set {} has no frame of {}", daemon, archive->sequence, c.id));
      }
      frames.push_back(it->second);
    }
    after = archive->sequence;
    sets.push_back(std::move(frames));
  }
  return sets;
}

void run_extrinsics(const ExtrinsicsArgs& a) {
  const int inputs =
      (a.frames_dirs.empty() ? 0 : 1) + (a.take_dir.empty() ? 0 : 1) + (a.api.empty() ? 0 : 1);
  if (inputs != 1) throw BadInput("calibrate extrinsics: give one of --frames, --take or --api");
  if (!a.sets.empty() && a.take_dir.empty() && a.api.empty())
    throw BadInput("calibrate extrinsics: --sets goes with --take or --api");
  if (!a.api.empty()) (void)api_set_count(a.sets);  // before the rig, and before any request
  // The board file first: a bad one is refused before any frame is read.
  std::optional<config::Board> board;
  if (!a.board_path.empty()) board = value_or_bad_input(config::load_board_file(a.board_path));
  const LoadedRig loaded = load_rig_or_default(a.rig_path);
  ProgressLine progress("calibrate");
  std::vector<calib::FrameSet> sets;
  if (!a.take_dir.empty()) {
    sets = take_sets(a, loaded.rig, loaded.label);
  } else if (!a.api.empty()) {
    sets = api_sets(a, loaded, progress);
  } else {
    for (const std::string& dir : a.frames_dirs) {
      Frames frames = read_rig_frames(loaded, dir, progress);
      sets.push_back(std::move(frames.images));
    }
  }
  calib::ExtrinsicsOptions o;
  o.refine_intrinsics = a.refine_intrinsics;
  o.max_features = a.max_features;
  o.min_pair_matches = a.min_matches;
  o.threads = a.threads;
  o.board = board;
  const auto result = value_or_bad_input(calib::calibrate_extrinsics(
      loaded.rig, sets, o, [&](const std::string& stage) { progress.show(stage, stage); }));
  progress.end();
  for (const std::string& w : result.warnings) progress.note(w);
  value_or_bad_input(config::save_rig_file(result.rig, a.out));

  const auto& rig = result.rig;
  if (a.json) {
    nlohmann::ordered_json j;
    j["rig"] = a.out;
    j["sets"] = sets.size();
    j["cameras"] = nlohmann::ordered_json::array();
    for (const auto& c : result.cameras) {
      j["cameras"].push_back({{"id", c.id},
                              {"reprojection_rms_px", c.reprojection_rms_px},
                              {"rotation_change_deg", c.rotation_change_deg},
                              {"translation_change_mm", c.translation_change_mm},
                              {"matches", c.matches},
                              {"along_ring_sigma_mm", c.along_ring_sigma_mm}});
    }
    j["pairs"] = nlohmann::ordered_json::array();
    for (const auto& p : result.pairs) {
      j["pairs"].push_back({{"a", rig.cameras[p.a].id},
                            {"b", rig.cameras[p.b].id},
                            {"matches", p.matches},
                            {"board_matches", p.board_matches},
                            {"vertical_residual_px", p.vertical_residual_px},
                            {"vertical_residual_before_px", p.vertical_residual_before_px}});
    }
    if (result.board.given) {
      const auto& b = result.board;
      j["board"] = {{"file", a.board_path},
                    {"views", b.views},
                    {"placements", b.placements},
                    {"used_views", b.used_views},
                    {"corners", b.corners},
                    {"relabelled", b.relabelled},
                    {"ring_radius_m", b.ring_radius_m},
                    {"notes", b.notes}};
    }
    j["rms_px"] = result.rms_px;
    j["seconds"] = result.seconds;
    j["warnings"] = result.warnings;
    std::cout << json_text(j, 2) << "\n";
    return;
  }
  fmt::print("{:<10} {:>8} {:>9} {:>9} {:>8} {:>10}\n", "camera", "rms_px", "turned°", "moved_mm",
             "matches", "±along_mm");
  for (const auto& c : result.cameras) {
    fmt::print("{:<10} {:>8.3f} {:>9.3f} {:>9.2f} {:>8} {:>10}\n", c.id, c.reprojection_rms_px,
               c.rotation_change_deg, c.translation_change_mm, c.matches,
               c.along_ring_sigma_mm < 0 ? std::string("?")
                                         : fmt::format("{:.2f}", c.along_ring_sigma_mm));
  }
  const bool with_board = result.board.given;
  fmt::print("{:<16} {:>8}{} {:>22}\n", "pair", "matches", with_board ? "    board" : "",
             "vertical px (before)");
  for (const auto& p : result.pairs) {
    fmt::print("{:<16} {:>8}{} {:>12.3f} ({:.3f})\n",
               rig.cameras[p.a].id + "-" + rig.cameras[p.b].id, p.matches,
               with_board ? fmt::format(" {:>8}", p.board_matches) : "", p.vertical_residual_px,
               p.vertical_residual_before_px);
  }
  if (with_board) {
    const auto& b = result.board;
    fmt::print(
        "the board ({}): found in {} images, {} placements seen by two or more cameras ({} "
        "views, {} corners in the adjustment, {} relabelled)",
        a.board_path, b.views, b.placements, b.used_views, b.corners, b.relabelled);
    if (b.ring_radius_m > 0) {
      fmt::print("; the ring's radius by the board {:.4f} m (rig {:.4f} m, {:+.2f} %)",
                 b.ring_radius_m, rig.radius_m, (b.ring_radius_m / rig.radius_m - 1) * 100);
    }
    fmt::print("\n");
    for (const std::string& note : b.notes) fmt::print("  {}\n", note);
  }
  fmt::print("{} sets, rms {:.3f} px, {:.1f} s -> {}\n", sets.size(), result.rms_px, result.seconds,
             a.out);
}

}  // namespace

void add_calibrate_extrinsics(CLI::App& calibrate) {
  auto a = std::make_shared<ExtrinsicsArgs>();
  auto* cmd = calibrate.add_subcommand(
      "extrinsics",
      "Estimate every camera's pose from ordinary scene frames (no target): features matched "
      "between ring neighbours, one bundle adjustment (docs/calibration.md). Writes the rig with "
      "poses; the report gives each camera's change and each pair's vertical residual.");
  cmd->add_option("--rig", a->rig_path, "The rig to start from (its poses, or the ideal ones)")
      ->required();
  cmd->add_option("--frames", a->frames_dirs,
                  "A folder of one synchronized set (<id>.png per camera); repeat for more sets");
  cmd->add_option("--take", a->take_dir, "A recorded take to read sets from");
  cmd->add_option("--sets", a->sets,
                  "With --take: the sets A:B to use (default: the first); with --api: how many "
                  "sets to grab, N >= 1 (each newer than the last)");
  cmd->add_option("--api", a->api,
                  "Grab --sets N synchronized full-resolution sets from a running omnicapd at "
                  "HOST:PORT (or http://HOST:PORT)");
  add_token_option(cmd, a->token);
  cmd->add_option("--out", a->out, "The calibrated rig file to write")->required();
  cmd->add_option("--board", a->board_path,
                  "A board file (as for calibrate board|intrinsics): where neighbours both see "
                  "it, its corners are exact matches (for scenes with too little texture; one "
                  "set per board position)");
  cmd->add_flag("--json", a->json, "The report as JSON on stdout");
  cmd->add_flag("--refine-intrinsics", a->refine_intrinsics,
                "Refine each camera's fx, fy, cx, cy too (distortion kept)");
  cmd->add_option("--max-features", a->max_features, "Features per image")
      ->check(CLI::Range(100, 50000))
      ->capture_default_str();
  cmd->add_option("--min-matches", a->min_matches, "Matches a ring pair needs")
      ->check(CLI::Range(8, 100000))
      ->capture_default_str();
  cmd->add_option("--threads", a->threads, "Threads (0: one per core)")->capture_default_str();
  cmd->callback([a] { run_extrinsics(*a); });
}

}  // namespace omnicap::cli
