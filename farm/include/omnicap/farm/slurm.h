#pragma once
// Slurm's client commands, run as programs (the documented interface of a Slurm cluster; there
// is no client library to link that every site has): sbatch submits, `scontrol show job` tells a
// job's tasks' states while the controller remembers them (MinJobAge, 300 s by default, after
// they end), scancel cancels. sacct would remember longer, but only where the site runs the
// accounting database (slurmdbd); the farm's own record (farm.json, the parts' render.json) is
// what holds beyond that. The commands are found on PATH and read SLURM_CONF like any other
// Slurm client.

#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "omnicap/core/error.h"

namespace omnicap::farm {

/// A program's exit code and what it wrote.
struct ProgramResult {
  int exit_code = -1;  ///< 128 + signal when a signal ended it
  std::string out;
  std::string err;
};
/// Runs `program` (a path) with `args`, no shell, stdin from /dev/null. Fails only when it could
/// not be started.
[[nodiscard]] Result<ProgramResult> run_program(const std::filesystem::path& program,
                                                const std::vector<std::string>& args);

/// The program `name` on `path` (a PATH value: folders separated by ':'), or none.
[[nodiscard]] std::optional<std::filesystem::path> find_on_path(std::string_view name,
                                                                std::string_view path);

/// A job array task's state as Slurm names it (PENDING, RUNNING, COMPLETED, FAILED, CANCELLED,
/// TIMEOUT, NODE_FAIL, OUT_OF_MEMORY, ...).
using TaskStates = std::map<std::uint64_t, std::string>;

/// Whether a state is one a job leaves no more (it ended, well or not).
[[nodiscard]] bool is_final_state(std::string_view state);

/// `scontrol --oneliner show job` output: each array task's state (a pending array's range of
/// tasks, "ArrayTaskId=0-3,5", is each of them). Lines of other jobs are ignored.
[[nodiscard]] TaskStates parse_array_states(std::string_view scontrol_output,
                                            std::string_view array_job);
/// The state of a job that is no array (JobState= of its line), or none.
[[nodiscard]] std::optional<std::string> parse_job_state(std::string_view scontrol_output,
                                                         std::string_view job);

class Slurm {
 public:
  /// Finds sbatch, scontrol and scancel on `path` (PATH's value); fails naming the first missing.
  [[nodiscard]] static Result<Slurm> find(std::string_view path);

  /// `sbatch --parsable ARGS SCRIPT`: the job's id. Fails with sbatch's own message.
  [[nodiscard]] Result<std::string> submit(const std::filesystem::path& script,
                                           const std::vector<std::string>& args) const;
  /// The states of the tasks of array job `job` the controller still knows (none once it has
  /// forgotten the job).
  [[nodiscard]] Result<TaskStates> array_states(const std::string& job) const;
  /// The state of job `job` (not an array), or none once the controller has forgotten it.
  [[nodiscard]] Result<std::optional<std::string>> job_state(const std::string& job) const;
  /// scancel `job` ("123", or a task "123_4").
  [[nodiscard]] Result<void> cancel(const std::string& job) const;

 private:
  /// The output of `scontrol --oneliner show job JOB`; empty when the job is unknown.
  [[nodiscard]] Result<std::string> show_job(const std::string& job) const;

  std::filesystem::path sbatch_;
  std::filesystem::path scontrol_;
  std::filesystem::path scancel_;
};

}  // namespace omnicap::farm
