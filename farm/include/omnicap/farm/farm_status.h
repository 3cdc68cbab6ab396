#pragma once
// What a farm is doing (`omnicap farm status`) and resubmitting what failed (`farm resume`).
//
// A part is done when its render.json says complete; otherwise its state is its task's in the
// last submission that holds it, as Slurm tells it: pending, running, or failed (it ended
// without a complete render: failed, cancelled, timed out, a lost node), also when Slurm has
// forgotten the task. Its progress is what its state folder holds (render::sets_completed).

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "omnicap/core/error.h"
#include "omnicap/farm/farm_job.h"
#include "omnicap/farm/slurm.h"

namespace omnicap::farm {

enum class PartState { done, pending, running, failed };
[[nodiscard]] std::string_view to_string(PartState state);

struct PartStatus {
  FarmPart part;
  PartState state = PartState::pending;
  std::string job;          ///< its task, "123_4"; empty: never submitted
  std::string slurm_state;  ///< Slurm's name; empty: Slurm does not know it (any more)
  std::string reason;       ///< for failed: why
  std::uint64_t sets_done = 0;
  double sets_per_s = 0;  ///< a done part's, from its render.json
};

struct FarmStatus {
  std::vector<PartStatus> parts;
  std::uint64_t done = 0, pending = 0, running = 0, failed = 0;
  std::uint64_t sets_total = 0;
  std::uint64_t sets_done = 0;
  /// Sets done over the time since the first submission (queueing included: what the farm
  /// delivers), and the time the rest takes at that rate; none before anything is done.
  double sets_per_s = 0;
  std::optional<double> eta_s;
  std::string merge_job;        ///< the last submission's
  std::string merge_state;      ///< Slurm's; empty when it does not know it
  bool video_complete = false;  ///< OUTDIR/take.mp4 there, and every part done
};

/// The status of `job` at `now_unix_s`.
[[nodiscard]] Result<FarmStatus> farm_status(const FarmJob& job, const Slurm& slurm,
                                             std::int64_t now_unix_s);

/// What `farm resume` does: the failed parts (again as an array of their indices: the render
/// resumes each where it stopped) and a new merge job after them and after the parts still
/// pending or running; the old merge job, which can never run, is cancelled.
struct ResumePlan {
  std::vector<std::uint64_t> parts;    ///< to submit again
  std::vector<std::string> waits_for;  ///< tasks of earlier submissions still to finish
  std::string cancel_merge;            ///< the earlier merge job to cancel; empty: none
  bool merge_again = false;            ///< a new merge job (false: nothing to do)
};
[[nodiscard]] ResumePlan plan_resume(const FarmJob& job, const FarmStatus& status);

/// Submits a plan of plan_resume() (or the first submission: every part, nothing to wait for),
/// records it in farm.json, and returns it. Writes the scripts when they are missing.
[[nodiscard]] Result<Submission> submit_farm(FarmJob& job, const Slurm& slurm,
                                             const ResumePlan& plan, std::int64_t now_unix_s);

/// The sbatch arguments of a plan: the array's and the merge job's (the merge job's dependency
/// names the array as ARRAY, which sbatch's answer replaces).
struct SbatchArguments {
  std::vector<std::string> array;
  std::vector<std::string> merge;
};
inline constexpr std::string_view kArrayJobPlaceholder = "ARRAY";
[[nodiscard]] SbatchArguments sbatch_arguments(const ResumePlan& plan);

}  // namespace omnicap::farm
