// omnicap sim render | perturb: the simulated rig (drivers/sim) from the command line.

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include <fmt/core.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "cli.h"
#include "frame_files.h"
#include "omnicap/config/scene.h"
#include "omnicap/core/ring_camera.h"
#include "omnicap/drivers/sim/perturb.h"
#include "omnicap/drivers/sim/render.h"
#include "rig_source.h"

namespace omnicap::cli {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

void write_png(const fs::path& path, const cv::Mat& radiance) {
  std::vector<unsigned char> bytes;
  if (!cv::imencode(".png", drivers::sim::to_bgr8(radiance), bytes)) {
    throw CommandFailed(fmt::format("cannot encode '{}' as PNG", path.string()));
  }
  write_atomically(path, bytes.data(), bytes.size());
}

/// Refuses an omega whose column u = cx + fx tan(omega) is outside the ideal image, as
/// `omnicap project` does.
void check_omega(const Intrinsics& k, double omega_deg, const std::string& option) {
  const double omega = deg_to_rad(omega_deg);
  const double u = std::abs(omega) < kPi / 2 ? column_of_angle(k, omega) : NAN;
  if (!(u >= -0.5 && u <= k.width - 0.5)) {
    throw BadInput(
        fmt::format("{} {:g}: outside the ideal camera's field of view (columns -0.5 "
                    ".. {:g} span {:.2f} .. {:.2f} deg)",
                    option, omega_deg, k.width - 0.5, rad_to_deg(column_angle(k, -0.5)),
                    rad_to_deg(column_angle(k, k.width - 0.5))));
  }
}

struct RenderCommand {
  std::string rig_path;
  std::string scene_path;
  std::string out_dir;
  double time_s = 0;
  double ipd_mm = 64;
  std::optional<int> slices;
  std::optional<double> max_omega_deg;
  int supersample = 2;
  unsigned threads = 0;
};

void run_render(const RenderCommand& o) {
  const LoadedRig loaded = load_rig_or_default(o.rig_path);
  const config::Rig& rig = loaded.rig;
  const config::Scene scene = value_or_bad_input(config::load_scene_file(o.scene_path));
  if (!std::isfinite(o.time_s)) throw BadInput("--time: not finite");

  // Every input is checked before the first file is written.
  const double eye = value_or_bad_input(eye_angle(o.ipd_mm / 1000, rig.radius_m));
  for (const double sign : {1.0, -1.0})
    check_omega(rig.ideal, sign * rad_to_deg(eye),
                fmt::format("--truth-ipd-mm {:g}: eye angle", o.ipd_mm));
  std::vector<double> slice_omegas_deg;
  if (o.slices.has_value() != o.max_omega_deg.has_value())
    throw BadInput("--truth-slices and --max-omega-deg go together");
  if (o.slices) {
    if (*o.slices < 2) throw BadInput(fmt::format("--truth-slices {}: at least 2", *o.slices));
    if (!(*o.max_omega_deg > 0))
      throw BadInput(fmt::format("--max-omega-deg {:g}: must be positive", *o.max_omega_deg));
    for (const double sign : {1.0, -1.0})
      check_omega(rig.ideal, sign * *o.max_omega_deg, "--max-omega-deg: omega");
    for (int i = 0; i < *o.slices; ++i)
      slice_omegas_deg.push_back(-*o.max_omega_deg + 2 * *o.max_omega_deg * i / (*o.slices - 1));
  }

  const fs::path out(o.out_dir);
  const fs::path truth = out / "truth";
  std::error_code ec;
  fs::create_directories(truth, ec);
  if (ec) throw BadInput(fmt::format("--out {}: cannot create: {}", truth.string(), ec.message()));

  drivers::sim::RenderOptions options;
  options.supersample = o.supersample;
  options.threads = o.threads;
  const drivers::sim::SceneSnapshot snapshot(scene, o.time_s);
  const std::size_t total = rig.cameras.size() + 2 + slice_omegas_deg.size();
  std::size_t done = 0;
  const auto started = std::chrono::steady_clock::now();
  const auto progress = [&](const fs::path& file, const cv::Mat& image, double seconds) {
    ++done;
    fmt::print(stderr, "sim render: [{}/{}] {} ({}x{}, {:.2f} s)\n", done, total, file.string(),
               image.cols, image.rows, seconds);
    std::fflush(stderr);
  };
  const auto timed = [&](const fs::path& file, const auto& render) {
    const auto t0 = std::chrono::steady_clock::now();
    const cv::Mat image = value_or_bad_input(render());
    write_png(file, image);
    progress(file, image,
             std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  };

  for (std::size_t i = 0; i < rig.cameras.size(); ++i) {
    timed(out / (rig.cameras[i].id + ".png"),
          [&] { return drivers::sim::render_rig_camera(snapshot, rig, i, options); });
  }
  const EyeColumns eyes = eye_columns(rig.ideal, eye);
  timed(truth / "left.png",
        [&] { return drivers::sim::render_truth_slice(snapshot, rig, eye, options); });
  timed(truth / "right.png",
        [&] { return drivers::sim::render_truth_slice(snapshot, rig, -eye, options); });
  json slices = json::array();
  for (std::size_t i = 0; i < slice_omegas_deg.size(); ++i) {
    const std::string name = fmt::format("slice_{:02d}.png", i);
    const double omega = deg_to_rad(slice_omegas_deg[i]);
    timed(truth / name,
          [&] { return drivers::sim::render_truth_slice(snapshot, rig, omega, options); });
    slices.push_back({{"file", name},
                      {"omega_deg", slice_omegas_deg[i]},
                      {"column", column_of_angle(rig.ideal, omega)}});
  }

  const SliceSize size = slice_size(rig.ideal);
  const json info = {{"rig", loaded.label},
                     {"scene", o.scene_path},
                     {"time_s", o.time_s},
                     {"supersample", o.supersample},
                     {"width", size.width},
                     {"height", size.height},
                     {"radius_m", rig.radius_m},
                     {"ideal",
                      {{"width", rig.ideal.width},
                       {"height", rig.ideal.height},
                       {"fx", rig.ideal.fx},
                       {"fy", rig.ideal.fy},
                       {"cx", rig.ideal.cx},
                       {"cy", rig.ideal.cy}}},
                     {"eyes",
                      {{"ipd_mm", o.ipd_mm},
                       {"omega_deg", rad_to_deg(eye)},
                       {"left", {{"file", "left.png"}, {"column", eyes.left}}},
                       {"right", {{"file", "right.png"}, {"column", eyes.right}}}}},
                     {"slices", slices}};
  const std::string text = info.dump(2) + "\n";
  write_atomically(truth / "truth.json", text.data(), text.size());
  fmt::print(stderr, "sim render: {} files in {:.2f} s\n", done + 1,
             std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count());
}

struct PerturbCommand {
  std::string rig_path;
  double rot_deg = 0;
  double trans_mm = 0;
  std::uint64_t seed = 1;
  std::string out_path;
};

void run_perturb(const PerturbCommand& o) {
  const LoadedRig loaded = load_rig_or_default(o.rig_path);
  const config::Rig rig =
      drivers::sim::perturbed_rig(loaded.rig, deg_to_rad(o.rot_deg), o.trans_mm / 1000, o.seed);
  value_or_bad_input(config::save_rig_file(rig, o.out_path));
  double worst_rotation = 0, worst_offset = 0;
  for (std::size_t i = 0; i < rig.cameras.size(); ++i) {
    const CamFromWorld ideal =
        ideal_cam_from_world(deg_to_rad(rig.cameras[i].alpha_deg), rig.radius_m);
    const CamFromWorld pose = rig.cam_from_world(i);
    const double c =
        std::clamp(((pose.rotation * ideal.rotation.transpose()).trace() - 1) / 2, -1.0, 1.0);
    worst_rotation = std::max(worst_rotation, rad_to_deg(std::acos(c)));
    worst_offset = std::max(worst_offset, (pose.centre() - ideal.centre()).norm() * 1000);
  }
  fmt::print(
      "{}: {} cameras of {} at ideal poses plus noise (seed {}): rotation errors up to "
      "{:.4f} deg (at most {:g}), centre offsets up to {:.3f} mm (at most {:g})\n",
      o.out_path, rig.cameras.size(), loaded.label, o.seed, worst_rotation, o.rot_deg, worst_offset,
      o.trans_mm);
}

}  // namespace

void add_sim_commands(CLI::App& app) {
  CLI::App* sim = app.add_subcommand(
      "sim", "The simulated rig: render a scene file from a rig, with ground truth");
  sim->require_subcommand(1);

  auto r = std::make_shared<RenderCommand>();
  CLI::App* render = sim->add_subcommand(
      "render",
      "Render every camera of a rig filming a scene (docs/scene-format.md) to OUT/<id>.png, and "
      "the ground-truth slices (shared/spec/geometry.md) to OUT/truth/: left.png and right.png "
      "for the eyes, slice_NN.png with --truth-slices, and truth.json. Each file is written "
      "atomically; a progress line per file goes to stderr.");
  render->add_option("--rig", r->rig_path, "Rig file (default: the built-in sim16)");
  render->add_option("--scene", r->scene_path, "Scene file (YAML)")->required();
  render->add_option("--out", r->out_dir, "Output directory (created when missing)")->required();
  render->add_option("--time", r->time_s, "Scene time in seconds (moves dynamic objects)")
      ->capture_default_str();
  render->add_option("--truth-ipd-mm", r->ipd_mm, "Interpupillary distance of the truth eyes")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  render->add_option("--truth-slices", r->slices,
                     "Also K truth slices at omega evenly spaced over [-W, W] (K >= 2)");
  render->add_option("--max-omega-deg", r->max_omega_deg, "W for --truth-slices, in degrees");
  render->add_option("--supersample", r->supersample, "S x S samples per pixel")
      ->check(CLI::Range(1, 16))
      ->capture_default_str();
  render->add_option("--threads", r->threads, "Render threads (0: one per core)")
      ->capture_default_str();
  render->callback([r] { run_render(*r); });

  auto p = std::make_shared<PerturbCommand>();
  CLI::App* perturb = sim->add_subcommand(
      "perturb",
      "Write a rig whose poses are the ideal ones plus seeded random noise: each camera turned "
      "about a random axis by up to --rot-deg and moved in a random direction by up to "
      "--trans-mm (both drawn uniformly). Intrinsics, lenses (distortion or fisheye) and ids are "
      "kept.");
  perturb->add_option("--rig", p->rig_path, "Rig file (default: the built-in sim16)");
  perturb->add_option("--rot-deg", p->rot_deg, "Largest rotation error, degrees")
      ->check(CLI::Range(0.0, 180.0))
      ->capture_default_str();
  perturb->add_option("--trans-mm", p->trans_mm, "Largest centre offset, millimetres")
      ->check(CLI::Range(0.0, 1e4))
      ->capture_default_str();
  perturb->add_option("--seed", p->seed, "Random seed")->capture_default_str();
  perturb->add_option("--out", p->out_path, "The rig file to write")->required();
  perturb->callback([p] { run_perturb(*p); });
}

}  // namespace omnicap::cli
