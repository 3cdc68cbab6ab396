#pragma once
// `omnicap render`'s options, shared by its two inputs: one set of frames (--frames,
// render_command.cpp) and a take (--take, render_take_command.cpp).

#include <optional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "omnicap/config/rig.h"
#include "omnicap/pipeline/equirect.h"
#include "omnicap/pipeline/omnistereo_renderer.h"
#include "omnicap/render/take_render.h"

namespace omnicap::cli {

/// Version of render.json's layout, for a set and for a take; bump when a field changes meaning
/// (interfaces.md).
inline constexpr int kRenderJsonSchema = 1;

struct RenderArgs {
  std::string rig_path;
  std::string frames_dir;
  std::string take_dir;
  std::vector<std::string> shard_dirs;  // --take's shards on other disks
  std::string out_dir;
  std::string quality = "balanced";
  std::string method = "slice-mapping";
  double ipd_mm = 64;
  double scale = 1;
  std::optional<int> slices;
  std::optional<double> max_omega_deg;
  unsigned threads = 0;
  bool no_skip_flow = false;
  bool json = false;
  // Projection (--frames and --take): empty = cylindrical for --frames, equirect for --take.
  std::string projection;
  bool crop = false;
  int width = 0;
  // --take only.
  std::string sets;
  std::string shard;
  std::string video;
  std::string codec;  // empty: prores for .mov, h264 otherwise
  std::optional<int> crf;
  std::string preset = "medium";
  unsigned segment_sets = 150;
  unsigned reuse_sets = 30;  // key sets of the temporal reuse (render/take_render.h); 1 = none
};

/// Which command the options are for (their help texts differ).
enum class RenderOptionsOf { render, farm };
/// The options that decide how a take renders, which `render` and `farm submit` share: --rig,
/// --take-shard, --quality, --method, --ipd-mm, --scale, --threads, --no-skip-flow,
/// --projection, --crop, --width, --sets, --codec, --crf, --preset, --segment-sets,
/// --reuse-sets.
void add_shared_render_options(CLI::App& cmd, RenderArgs& a, RenderOptionsOf of);
/// Those of them that differ from their defaults, as `omnicap render` arguments again (a farm's
/// parts get them).
[[nodiscard]] std::vector<std::string> shared_render_arguments(const RenderArgs& a);

/// A take's render with every option checked (BadInput) and the take opened, before anything is
/// written.
struct PreparedTakeRender {
  render::TakeSource take;
  render::TakeRenderOptions options;
  std::optional<render::ShardSpec> shard;
};
[[nodiscard]] PreparedTakeRender prepare_take_render(const RenderArgs& a);

/// The renderer's settings from the options, each checked with the option's name (BadInput).
[[nodiscard]] pipeline::RenderSettings settings_of(const RenderArgs& a, const config::Rig& rig);

/// Refuses --crop and --width without --projection equirect (BadInput).
void check_projection_options(const RenderArgs& a, render::Projection projection);

/// render.json's "equirect" object.
[[nodiscard]] nlohmann::ordered_json equirect_json(const pipeline::EquirectLayout& layout);

/// `omnicap render --take`: throws BadInput, CommandFailed or Interrupted.
void run_render_take(const RenderArgs& a);

}  // namespace omnicap::cli
