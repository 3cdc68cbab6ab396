// omnicap farm submit | status | resume: a take rendered on a Slurm cluster (farm/; docs/farm.md).
// submit checks the take and every render option here, on the login node, before anything is
// written or submitted: a mistake found by N tasks on the nodes is found N times, late.

#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include <fmt/core.h>
#include <fmt/ranges.h>
#include <nlohmann/json.hpp>

#include "cli.h"
#include "omnicap/farm/farm_job.h"
#include "omnicap/farm/farm_status.h"
#include "omnicap/farm/slurm.h"
#include "omnicap/render/video.h"
#include "render_args.h"

namespace omnicap::cli {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::ordered_json;

struct FarmArgs {
  RenderArgs render;
  std::uint64_t parts = 0;
  farm::SlurmRequest slurm;
  std::string omnicap;
  std::string out_dir;  // status, resume
  bool dry_run = false;
  bool json = false;
};

std::int64_t now_unix_s() {
  return std::chrono::duration_cast<std::chrono::seconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

farm::Slurm find_slurm() {
  const char* path = std::getenv("PATH");
  return value_or_bad_input(farm::Slurm::find(path ? path : ""));
}

/// The executable the nodes run: --omnicap, or this one.
fs::path omnicap_executable(const std::string& given) {
  if (given.empty()) {
    std::error_code ec;
    fs::path self = fs::read_symlink("/proc/self/exe", ec);
    if (ec) throw BadInput("cannot tell where this omnicap is (/proc/self/exe): give --omnicap");
    return self;
  }
  fs::path p(given);
  if (!p.is_absolute()) {
    throw BadInput(
        fmt::format("--omnicap {}: a relative path: give the absolute path at which "
                    "every node has omnicap",
                    given));
  }
  return p;
}

/// Checks a path the nodes read or write and says why it will not do.
void check_shared_folder(const std::string& path, const char* option) {
  if (auto r = farm::check_node_path(path, option); !r) throw BadInput(r.error());
}

bool all_digits(std::string_view s) {
  return !s.empty() && std::all_of(s.begin(), s.end(), [](char c) { return c >= '0' && c <= '9'; });
}

/// sbatch's forms: minutes, MM:SS, HH:MM:SS, D-HH, D-HH:MM, D-HH:MM:SS (sbatch(1), --time).
/// Hand-written rather than std::regex: GCC 12's <regex> trips -Wmaybe-uninitialized at -O1
/// with the sanitizers, which the ASan build turns into an error.
bool is_slurm_time(std::string_view t) {
  if (t == "UNLIMITED" || t == "INFINITE") return true;
  if (const auto dash = t.find('-'); dash != std::string_view::npos) {
    if (!all_digits(t.substr(0, dash))) return false;
    t.remove_prefix(dash + 1);
  }
  int fields = 0;
  for (;;) {
    const auto colon = t.find(':');
    if (!all_digits(t.substr(0, colon)) || ++fields > 3) return false;
    if (colon == std::string_view::npos) return true;
    t.remove_prefix(colon + 1);
  }
}

bool is_partition_name(std::string_view p) {
  return !p.empty() && std::all_of(p.begin(), p.end(), [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '.' || c == ',' ||
           c == '-';
  });
}

void check_slurm_request(const farm::SlurmRequest& s) {
  if (!s.time_limit.empty() && !is_slurm_time(s.time_limit)) {
    throw BadInput(
        fmt::format("--time {}: sbatch takes MM, MM:SS, HH:MM:SS or D-HH:MM:SS", s.time_limit));
  }
  if (!s.partition.empty() && !is_partition_name(s.partition))
    throw BadInput(fmt::format("--partition {}: not a partition name", s.partition));
  for (const std::string& o : s.sbatch_options) {
    if (o.rfind("--", 0) != 0 || o.find_first_of(" \t\n") != std::string::npos) {
      throw BadInput(
          fmt::format("--sbatch-option {}: one long sbatch option with its value, "
                      "such as --sbatch-option=--account=vfx",
                      o));
    }
  }
}

std::string eta_text(const farm::FarmStatus& status) {
  if (status.sets_done == status.sets_total) return "every set done";
  const std::optional<double>& eta_s = status.eta_s;
  if (!eta_s) return "ETA unknown (nothing done yet)";
  const long long s = std::llround(*eta_s);
  if (s >= 3600) return fmt::format("ETA {}h{:02d}m", s / 3600, (s / 60) % 60);
  if (s >= 60) return fmt::format("ETA {}m{:02d}s", s / 60, s % 60);
  return fmt::format("ETA {} s", s);
}

void print_sbatch(const fs::path& script, const std::vector<std::string>& args) {
  std::vector<std::string> argv = {"sbatch", "--parsable"};
  argv.insert(argv.end(), args.begin(), args.end());
  argv.push_back(script.string());
  fmt::print("{}\n", farm::shell_words(argv));
}

void run_submit(FarmArgs& a) {
  render::log_ffmpeg_errors_only();
  RenderArgs& r = a.render;
  check_shared_folder(r.take_dir, "--take");
  check_shared_folder(a.out_dir, "--out");
  if (!r.rig_path.empty()) check_shared_folder(r.rig_path, "--rig");
  for (const std::string& dir : r.shard_dirs) check_shared_folder(dir, "--take-shard");
  check_slurm_request(a.slurm);
  const fs::path omnicap = omnicap_executable(a.omnicap);
  if (::access(r.take_dir.c_str(), R_OK | X_OK) != 0 && fs::is_directory(r.take_dir))
    throw BadInput(fmt::format("--take {}: not readable", r.take_dir));
  const fs::path out_dir(a.out_dir);
  std::error_code ec;
  if (fs::exists(out_dir / "farm.json", ec)) {
    throw BadInput(
        fmt::format("--out {}: holds a farm render already: `omnicap farm status {}` "
                    "tells where it is, `omnicap farm resume {}` goes on with it",
                    a.out_dir, a.out_dir, a.out_dir));
  }
  const fs::path writable = fs::exists(out_dir, ec) ? out_dir : out_dir.parent_path();
  if (!fs::is_directory(writable, ec) || ::access(writable.c_str(), W_OK) != 0) {
    throw BadInput(
        fmt::format("--out {}: {} is not a writable folder", a.out_dir, writable.string()));
  }

  // Every render option as a part checks it: the first part's, which names the video's kind.
  const bool prores = r.codec == "prores";
  const std::string container = prores ? ".mov" : ".mp4";
  if (a.slurm.cpus_per_task > 0 && r.threads == 0) r.threads = a.slurm.cpus_per_task;
  RenderArgs first = r;
  first.out_dir = (out_dir / "parts" / "0000").string();
  first.video = (out_dir / "parts" / "0000" / ("part-0000" + container)).string();
  const PreparedTakeRender checked = prepare_take_render(first);
  for (const std::string& w : checked.take.warnings)
    fmt::print(stderr, "farm submit: warning: {}\n", w);

  farm::FarmRequest request;
  request.take = r.take_dir;
  request.take_id = checked.take.take_id;
  request.out_dir = out_dir;
  request.omnicap = omnicap;
  request.sets = checked.options.range;
  request.segment_sets = r.segment_sets;
  request.parts = a.parts;
  request.container = container;
  request.render_options = shared_render_arguments(r);
  request.slurm = a.slurm;
  farm::FarmJob job = value_or_bad_input(farm::plan_farm(request));
  farm::ResumePlan all;
  for (const farm::FarmPart& p : job.parts) all.parts.push_back(p.index);
  all.merge_again = true;

  if (a.dry_run) {
    fmt::print("# {}\n{}\n# {}\n{}\n# submitted as (ARRAY: the job id the first sbatch answers):\n",
               job.render_script().string(), farm::render_batch_script(job),
               job.merge_script().string(), farm::merge_batch_script(job));
    const farm::SbatchArguments args = farm::sbatch_arguments(all);
    print_sbatch(job.render_script(), args.array);
    print_sbatch(job.merge_script(), args.merge);
    fmt::print(stderr, "farm submit: dry run, nothing written or submitted\n");
    return;
  }
  const farm::Slurm slurm = find_slurm();
  fs::create_directories(out_dir, ec);
  if (ec) throw BadInput(fmt::format("--out {}: cannot create: {}", a.out_dir, ec.message()));
  const farm::Submission sub = value_or_bad_input(farm::submit_farm(job, slurm, all, now_unix_s()));
  fmt::print(stderr,
             "farm submit: {} ({} sets {}:{}) in {} parts of about {} sets -> {}\n"
             "farm submit: `omnicap farm status {}` tells how it goes\n",
             r.take_dir, request.sets.size(), request.sets.first, request.sets.end,
             job.parts.size(), request.sets.size() / job.parts.size(), job.video().string(),
             a.out_dir);
  if (a.json) {
    std::cout << json{{"array_job", sub.array_job},
                      {"merge_job", sub.merge_job},
                      {"parts", job.parts.size()},
                      {"farm", job.farm_file().string()},
                      {"video", job.video().string()}}
                     .dump(2)
              << "\n";
  } else {
    fmt::print("job array {} ({} tasks), merge job {}\n", sub.array_job, job.parts.size(),
               sub.merge_job);
  }
}

json status_json(const farm::FarmJob& job, const farm::FarmStatus& s) {
  json parts = json::array();
  for (const farm::PartStatus& p : s.parts) {
    parts.push_back({{"index", p.part.index},
                     {"sets", {{"first", p.part.sets.first}, {"end", p.part.sets.end}}},
                     {"state", farm::to_string(p.state)},
                     {"job", p.job},
                     {"slurm_state", p.slurm_state},
                     {"reason", p.reason},
                     {"sets_done", p.sets_done},
                     {"sets_per_s", p.sets_per_s},
                     {"log", job.part_log(p.part.index).string()}});
  }
  return {{"out", job.request.out_dir.string()},
          {"take", job.request.take.string()},
          {"parts", parts},
          {"done", s.done},
          {"running", s.running},
          {"pending", s.pending},
          {"failed", s.failed},
          {"sets_total", s.sets_total},
          {"sets_done", s.sets_done},
          {"sets_per_s", s.sets_per_s},
          {"eta_s", s.eta_s ? json(*s.eta_s) : json(nullptr)},
          {"merge", {{"job", s.merge_job}, {"slurm_state", s.merge_state}}},
          {"video", job.video().string()},
          {"video_complete", s.video_complete}};
}

void run_status(const FarmArgs& a) {
  const farm::FarmJob job = value_or_bad_input(farm::load_farm_job(a.out_dir));
  const farm::Slurm slurm = find_slurm();
  const farm::FarmStatus s = value_or_bad_input(farm::farm_status(job, slurm, now_unix_s()));
  if (a.json) {
    std::cout << status_json(job, s).dump(2) << "\n";
    return;
  }
  fmt::print("farm {}: take {}, sets {}:{} in {} parts\n", a.out_dir, job.request.take.string(),
             job.request.sets.first, job.request.sets.end, job.parts.size());
  fmt::print("  {:>5}  {:>13}  {:<8}  {:>13}  {:<12}  {}\n", "part", "sets", "state", "done", "job",
             "slurm");
  for (const farm::PartStatus& p : s.parts) {
    fmt::print("  {:>5}  {:>13}  {:<8}  {:>13}  {:<12}  {}{}\n", p.part.index,
               fmt::format("{}:{}", p.part.sets.first, p.part.sets.end), farm::to_string(p.state),
               fmt::format("{}/{}", p.sets_done, p.part.sets.size()), p.job.empty() ? "-" : p.job,
               p.slurm_state.empty() ? "-" : p.slurm_state,
               p.sets_per_s > 0 ? fmt::format(" ({:.2f} sets/s)", p.sets_per_s) : "");
  }
  fmt::print(
      "parts: {} done, {} running, {} pending, {} failed; sets {}/{}, {:.2f} sets/s over "
      "the farm since it was submitted, {}\n",
      s.done, s.running, s.pending, s.failed, s.sets_done, s.sets_total, s.sets_per_s, eta_text(s));
  fmt::print("merge: {} -> {}{}\n",
             s.merge_job.empty() ? std::string("not submitted")
                                 : fmt::format("job {} {}", s.merge_job,
                                               s.merge_state.empty() ? "(no longer known to Slurm)"
                                                                     : s.merge_state),
             job.video().string(), s.video_complete ? " (complete)" : "");
  for (const farm::PartStatus& p : s.parts) {
    if (p.state == farm::PartState::failed)
      fmt::print("failed: part {}: {}\n", p.part.index, p.reason);
  }
  if (s.failed > 0)
    fmt::print(
        "`omnicap farm resume {}` submits the failed parts again; each goes on where it "
        "stopped\n",
        a.out_dir);
}

void run_resume(const FarmArgs& a) {
  farm::FarmJob job = value_or_bad_input(farm::load_farm_job(a.out_dir));
  const farm::Slurm slurm = find_slurm();
  const farm::FarmStatus s = value_or_bad_input(farm::farm_status(job, slurm, now_unix_s()));
  const farm::ResumePlan plan = farm::plan_resume(job, s);
  if (plan.parts.empty() && !plan.merge_again) {
    fmt::print(stderr, "farm resume: nothing to resume: {}\n",
               s.video_complete ? fmt::format("{} is complete", job.video().string())
                                : fmt::format("{} parts running or pending, {} done, and the "
                                              "merge job {} waits for them",
                                              s.running + s.pending, s.done, s.merge_job));
    return;
  }
  const farm::SbatchArguments args = farm::sbatch_arguments(plan);
  if (a.dry_run) {
    if (!plan.cancel_merge.empty()) fmt::print("scancel {}\n", plan.cancel_merge);
    if (!plan.parts.empty()) print_sbatch(job.render_script(), args.array);
    print_sbatch(job.merge_script(), args.merge);
    fmt::print(stderr, "farm resume: dry run, nothing submitted\n");
    return;
  }
  const farm::Submission sub =
      value_or_bad_input(farm::submit_farm(job, slurm, plan, now_unix_s()));
  if (!plan.parts.empty()) {
    fmt::print("job array {} (parts {}), merge job {}\n", sub.array_job, fmt::join(plan.parts, ","),
               sub.merge_job);
  } else {
    fmt::print("merge job {}\n", sub.merge_job);
  }
}

}  // namespace

void add_farm_commands(CLI::App& app) {
  auto a = std::make_shared<FarmArgs>();
  CLI::App* farm = app.add_subcommand(
      "farm", "Render a take on a Slurm cluster: a job array of render parts and a merge job");
  farm->require_subcommand(1);
  CLI::App* submit = farm->add_subcommand(
      "submit",
      "Write and submit (sbatch) one job array of N tasks, task I running `omnicap render "
      "--take TAKE --shard I/N` into OUT/parts/, and a merge job after the whole array "
      "(afterok) that joins the parts into OUT/take.mp4 (take.mov for ProRes) with `omnicap "
      "video merge`. The take and OUT are on storage every node sees, under absolute paths; "
      "every node runs omnicap at the same path (--omnicap). Prints the job ids.");
  submit->add_option("--take", a->render.take_dir, "The take's folder (absolute)")->required();
  submit->add_option("--out", a->out_dir, "The farm's folder (absolute; created when missing)")
      ->required();
  submit->add_option("--parts", a->parts,
                     "N, the array's tasks (default: one per 900 sets, at most one per video "
                     "part of --segment-sets sets)");
  submit->add_option("--partition", a->slurm.partition,
                     "Slurm partition (default: the "
                     "cluster's)");
  submit->add_option("--time", a->slurm.time_limit,
                     "Each task's time limit, HH:MM:SS (default: the partition's)");
  submit->add_option("--cpus-per-task", a->slurm.cpus_per_task,
                     "Cores per task, which its render's threads use (default 0: a whole "
                     "node each, --exclusive)");
  submit->add_option("--sbatch-option", a->slurm.sbatch_options,
                     "One more sbatch option for both jobs, as --sbatch-option=--account=vfx; "
                     "repeatable");
  submit->add_option("--omnicap", a->omnicap,
                     "The omnicap every node runs (absolute; default: this one)");
  submit->add_flag("--dry-run", a->dry_run,
                   "Print the two batch scripts and the sbatch commands; write and submit "
                   "nothing");
  submit->add_flag("--json", a->json, "Print the job ids as one JSON object");
  add_shared_render_options(*submit, a->render, RenderOptionsOf::farm);
  submit->callback([a] { run_submit(*a); });

  CLI::App* status = farm->add_subcommand(
      "status",
      "Each part done, running, pending or failed (Slurm's state and the part's own "
      "render.json), the sets done, sets/s over the farm, the ETA, and the merge job");
  status->add_option("out", a->out_dir, "The farm's folder (farm submit --out)")->required();
  status->add_flag("--json", a->json, "As one JSON object");
  status->callback([a] { run_status(*a); });

  CLI::App* resume = farm->add_subcommand(
      "resume",
      "Submit the failed parts again (each render goes on where it stopped: nothing done is "
      "redone) and a new merge job after them and the parts still running");
  resume->add_option("out", a->out_dir, "The farm's folder (farm submit --out)")->required();
  resume->add_flag("--dry-run", a->dry_run, "Print what would be cancelled and submitted");
  resume->callback([a] { run_resume(*a); });
}

}  // namespace omnicap::cli
