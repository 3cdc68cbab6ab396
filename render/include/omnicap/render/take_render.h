#pragma once
// A take rendered to a stereo 360 video or an image sequence (shared/spec/interfaces.md,
// "Rendering a take, and video output"): the take's sets read straight from its segments, each
// through one omnistereo renderer (its tables made once), projected (cylindrical or
// equirectangular), stacked top-bottom (left eye on top) and encoded, as a pipeline: a reader
// and an encoder job on a worker pool beside the renderer, bounded queues between them (a few
// sets in flight, never the take).
//
// The time line. Frame i is set index i (take_sets.h). A set the take lost, or one missing a
// camera's frame, repeats the frame before it (counted, with the reason), and keeps its own
// place in time: its set's time when it was recorded, else the time of the last set recorded
// before it plus the nominal period for each set between. What "before it" can reach is bounded
// by kRepeatWindow sets, so that any run that starts anywhere (a shard, a resume) decides the
// same: beyond it a frame is black (counted), and a time comes from the take's start.
//
// Resuming. The video is encoded in parts of segment_sets sets, aligned to multiples of
// segment_sets in set indices, each a complete file under OUTDIR/.render-state/ once closed; the
// image sequence is its files. A render started again with the same settings (the
// fingerprint) goes on from the first part or image not complete, and ends with the same
// output as a run never stopped. Shards split a range in whole parts, so shards joined with
// merge_videos equal one run. A stop request (SIGINT, SIGTERM) ends the part in progress short
// and joins what was done into a playable file; the short part is redone on the next start.
//
// Temporal reuse (RenderSettings::reuse, TakeRenderOptions::reuse_sets). Each set keeps the
// correspondences of what did not change since the set before; the sets whose index is a
// multiple of reuse_sets are key sets, which start afresh (the renderer forgets everything, the
// cameras' noise included). So a set's frame depends only on the sets since its key set, and a
// run that starts anywhere renders it as one run does: it first renders the sets since the key
// set before its start (not output; none where reuse_sets divides segment_sets and the run
// starts at a part), and a frame it repeats from before its start is rendered the same way.
//
// Threading: render_take() runs on its caller's thread (the renderer's), with a pool of two
// threads of its own; `progress` is called on the caller's thread; `stop` may be set from any
// thread (a signal handler included).

#include <array>
#include <atomic>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "omnicap/core/error.h"
#include "omnicap/pipeline/equirect.h"
#include "omnicap/pipeline/omnistereo_renderer.h"
#include "omnicap/render/take_sets.h"
#include "omnicap/render/video.h"

namespace omnicap::render {

/// How far back (in sets) a set that cannot be rendered looks for the frame it repeats.
inline constexpr std::uint64_t kRepeatWindow = 64;

enum class Projection { cylindrical, equirect };
[[nodiscard]] Result<Projection> parse_projection(std::string_view name);
[[nodiscard]] std::string_view to_string(Projection projection);

/// Set indices first .. end - 1.
struct SetRange {
  std::uint64_t first = 0;
  std::uint64_t end = 0;
  [[nodiscard]] std::uint64_t size() const { return end - first; }
};
/// `--sets A:B` (A or B may be left out: the take's first or end) against a take of `sets`
/// sets. Fails naming the option: not numbers, A >= B, B beyond the take.
[[nodiscard]] Result<SetRange> parse_set_range(std::string_view text, std::uint64_t sets);

struct ShardSpec {
  std::uint64_t index = 0;
  std::uint64_t count = 1;
};
/// The environment variables `--shard auto/N` takes its part I from (docs/farm.md): ours, then
/// the array runners' (Slurm job arrays, Kubernetes Indexed Jobs, AWS Batch array jobs), all
/// counting from 0. Where more than one is set they must agree.
inline constexpr std::array<const char*, 4> kShardIndexVariables = {
    "OMNICAP_SHARD_INDEX", "SLURM_ARRAY_TASK_ID", "JOB_COMPLETION_INDEX",
    "AWS_BATCH_JOB_ARRAY_INDEX"};
/// A variable's value, or null when it is not set (std::getenv's contract).
using EnvLookup = std::function<const char*(const char*)>;
/// `--shard I/N`, 0 <= I < N; or `--shard auto/N`, I from the environment
/// (kShardIndexVariables; under Slurm, SLURM_ARRAY_TASK_COUNT must be N too). Fails naming the
/// option and, for auto, the variable and its value.
[[nodiscard]] Result<ShardSpec> parse_shard(std::string_view text);
/// The same, reading the environment through `env` (tests).
[[nodiscard]] Result<ShardSpec> parse_shard(std::string_view text, const EnvLookup& env);
/// The I-th of N contiguous, near-equal parts of `range`, cut only at multiples of `unit` set
/// indices (the video's parts). Fails when the range has fewer units than N.
[[nodiscard]] Result<SetRange> shard_range(SetRange range, ShardSpec shard, std::uint64_t unit);

struct VideoOutput {
  std::filesystem::path file;
  VideoCodec codec = VideoCodec::h264;
  std::optional<int> crf;
  std::string preset = "medium";
};

struct TakeRenderOptions {
  pipeline::RenderSettings settings;
  SetRange range;
  Projection projection = Projection::equirect;
  int width = 0;  ///< equirect: 0 = the default
  bool crop = false;
  std::optional<VideoOutput> video;  ///< none: the image sequence
  std::filesystem::path out_dir;
  std::uint64_t segment_sets = 150;
  /// Key sets of the temporal reuse every reuse_sets sets (see the top); 1 = no reuse, every set
  /// on its own. settings.reuse is set from it.
  std::uint64_t reuse_sets = 30;
  /// The settings as text (the command's options): a start continues only a render of the same.
  std::string fingerprint;
};

/// A set shown as another set's frame.
struct RepeatedSet {
  std::uint64_t index = 0;
  std::string reason;                  ///< "lost in the take", "no frame of cam03", ...
  std::optional<std::uint64_t> shows;  ///< the set whose frame it shows; none: black
};

struct TakeRenderReport {
  SliceSize slice;
  std::optional<pipeline::EquirectLayout> layout;  ///< equirect
  int frame_width = 0;                             ///< top-bottom, both eyes
  int frame_height = 0;
  int bits = 8;  ///< of the rendered frames
  int channels = 1;
  SetRange range;
  std::uint64_t done_before = 0;  ///< sets a previous run had completed (resumed)
  std::uint64_t frames = 0;       ///< frames this run output (one per set index)
  std::uint64_t rendered = 0;     ///< of them, rendered from their own set
  std::uint64_t repeated = 0;     ///< of them, a repeat of an earlier set's frame (or black)
  std::uint64_t black = 0;
  /// Sets rendered only to rebuild the reuse of the run's first sets (not output; see the top).
  std::uint64_t warmed = 0;
  /// The mean share of the strips the rendered sets kept from the set before (temporal reuse).
  double reused_fraction = 0;
  std::vector<RepeatedSet> repeats;
  bool complete = false;          ///< every set of the range is in the output
  bool interrupted = false;       ///< stopped by request
  bool already_complete = false;  ///< nothing to do: a run with these settings had finished
  std::uint64_t parts = 0;        ///< video parts joined
  // Busy time of each stage, summed over the sets of this run; the set-up (the renderer's
  // tables, what earlier runs did), the pipeline's run, the join of the video's parts, and the
  // whole call.
  double read_ms = 0;
  double render_ms = 0;
  double project_ms = 0;
  double encode_ms = 0;
  double setup_ms = 0;
  double pipeline_ms = 0;
  double join_ms = 0;
  double wall_ms = 0;
  /// Frames per second of the pipeline's run.
  [[nodiscard]] double sets_per_s() const;
};

struct TakeRenderProgress {
  std::uint64_t done = 0;  ///< sets of the range in the output, earlier runs' included
  std::uint64_t total = 0;
  double sets_per_s = 0;  ///< this run's
};

/// Renders `options.range` of `take` (see the top). Fails naming the take, set, camera, file or
/// option. Files appear under their names only when complete.
[[nodiscard]] Result<TakeRenderReport> render_take(
    const TakeSource& take, const TakeRenderOptions& options,
    const std::function<void(const TakeRenderProgress&)>& progress, const std::atomic<bool>& stop);

/// The sets of `range` a render into `out_dir` has completed so far, counted from the range's
/// start as a resumed run would count them: the video parts its state folder has closed
/// (`video_codec`; parts of `segment_sets` sets) or, for an image sequence (none), its images.
/// Only the names are looked at, not the files (render_take() checks each part before it builds
/// on it): a progress figure for a render that runs elsewhere, such as a farm's part.
[[nodiscard]] std::uint64_t sets_completed(const std::filesystem::path& out_dir, SetRange range,
                                           std::uint64_t segment_sets,
                                           std::optional<VideoCodec> video_codec);

/// OUTDIR/stereo_tb_NNNNNN.png for set index i.
[[nodiscard]] std::string sequence_file_name(std::uint64_t index);

}  // namespace omnicap::render
