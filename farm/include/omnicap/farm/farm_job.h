#pragma once
// A take rendered on a cluster (docs/farm.md): N parts, each `omnicap render --take TAKE --shard
// I/N` into OUTDIR/parts/NNNN/, run as the tasks of one Slurm job array, then one merge job
// (`afterok` on the array) that joins the parts' videos with `omnicap video merge` into
// OUTDIR/take.mp4 (take.mov for ProRes). The plan and every submission are written down in
// OUTDIR/farm.json, so that `farm status` and `farm resume` need nothing but OUTDIR.
//
// Every path in the plan is absolute: the scripts run on other machines, which see the take and
// OUTDIR on shared storage under the same names.

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "omnicap/core/error.h"
#include "omnicap/render/take_render.h"

namespace omnicap::farm {

/// Version of farm.json's layout; bump when a field changes meaning.
inline constexpr int kFarmJsonSchema = 1;
/// Sets a part holds when --parts is not given (docs/farm.md, "How many parts").
inline constexpr std::uint64_t kDefaultSetsPerPart = 900;

/// What Slurm is asked for, beyond the array itself.
struct SlurmRequest {
  std::string partition;       ///< empty: the cluster's default
  std::string time_limit;      ///< each task's, as sbatch takes it; empty: the partition's default
  unsigned cpus_per_task = 0;  ///< 0: a whole node per task (--exclusive)
  std::vector<std::string> sbatch_options;  ///< more, as given ("--account=vfx", "--mem=16G")
};

/// One part: a shard of the take's sets and where it goes.
struct FarmPart {
  std::uint64_t index = 0;
  render::SetRange sets;
  std::filesystem::path out_dir;  ///< OUTDIR/parts/NNNN
  std::filesystem::path video;    ///< OUTDIR/parts/NNNN/part-NNNN.mp4
};

/// One sbatch of the farm's: the array's tasks (part indices) and the merge job after them.
struct Submission {
  std::string array_job;
  std::vector<std::uint64_t> parts;
  std::string merge_job;
  std::int64_t submitted_unix_s = 0;
};

/// What `farm submit` is asked to do: the take, the output and the render (checked by the
/// caller, who opened the take), and how to cut and run it.
struct FarmRequest {
  std::filesystem::path take;
  std::string take_id;
  std::filesystem::path out_dir;
  std::filesystem::path omnicap;  ///< the executable the nodes run
  render::SetRange sets;          ///< of the take, to render
  std::uint64_t segment_sets = 150;
  std::uint64_t parts = 0;         ///< 0: one per kDefaultSetsPerPart sets
  std::string container = ".mp4";  ///< the video's (".mov" for ProRes)
  /// `omnicap render` options every part gets besides --take, --out, --video and --shard.
  std::vector<std::string> render_options;
  SlurmRequest slurm;
};

struct FarmJob {
  FarmRequest request;
  std::vector<FarmPart> parts;
  std::vector<Submission> submissions;

  [[nodiscard]] std::filesystem::path farm_file() const;      ///< OUTDIR/farm.json
  [[nodiscard]] std::filesystem::path scripts_dir() const;    ///< OUTDIR/farm/
  [[nodiscard]] std::filesystem::path render_script() const;  ///< OUTDIR/farm/render.sbatch
  [[nodiscard]] std::filesystem::path merge_script() const;   ///< OUTDIR/farm/merge.sbatch
  [[nodiscard]] std::filesystem::path logs_dir() const;       ///< OUTDIR/farm/logs/
  [[nodiscard]] std::filesystem::path part_log(std::uint64_t index) const;
  [[nodiscard]] std::filesystem::path merge_log() const;
  [[nodiscard]] std::filesystem::path video() const;  ///< OUTDIR/take.mp4
  /// The part's render as one command (argv): what its task runs, and what a single machine
  /// would run to render that part alone.
  [[nodiscard]] std::vector<std::string> render_command(const FarmPart& part) const;
  /// The merge as one command (argv).
  [[nodiscard]] std::vector<std::string> merge_command() const;
};

/// A path the nodes use must be absolute: a node resolves a relative one in its own working
/// folder. Fails naming the option.
[[nodiscard]] Result<void> check_node_path(const std::filesystem::path& path,
                                           std::string_view option);

/// The parts of `request`: checks that its paths are absolute (a node resolves a relative one
/// against its own folder) and that the sets make as many parts (whole video parts of
/// segment_sets sets, as `render --shard` cuts them). Fails naming the option.
[[nodiscard]] Result<FarmJob> plan_farm(const FarmRequest& request);

/// The job array's batch script: task I renders part I (`--shard $SLURM_ARRAY_TASK_ID/N`).
[[nodiscard]] std::string render_batch_script(const FarmJob& job);
/// The merge job's batch script.
[[nodiscard]] std::string merge_batch_script(const FarmJob& job);

/// OUTDIR/farm.json written (atomically: a temporary file renamed), and read back. Reading fails
/// naming the file and the field.
[[nodiscard]] Result<void> save_farm_job(const FarmJob& job);
[[nodiscard]] Result<FarmJob> load_farm_job(const std::filesystem::path& out_dir);

/// `argv` as one line a POSIX shell reads back into the same words.
[[nodiscard]] std::string shell_words(const std::vector<std::string>& argv);

}  // namespace omnicap::farm
