#include "omnicap/farm/farm_job.h"

#include <algorithm>
#include <fstream>
#include <iterator>
#include <stdexcept>

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <nlohmann/json.hpp>

#include "omnicap/render/atomic_file.h"

namespace omnicap::farm {

namespace fs = std::filesystem;
using json = nlohmann::ordered_json;

namespace {

std::string part_folder(std::uint64_t index) {
  return fmt::format("{:04d}", index);
}

/// A job name Slurm shows in squeue: the take's id, in characters no shell or tool trips on.
std::string job_name(const FarmJob& job, std::string_view what) {
  std::string id = job.request.take_id.substr(0, 40);
  std::replace_if(
      id.begin(), id.end(),
      [](char c) { return !(std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_'); },
      '_');
  return fmt::format("omnicap-{}-{}", what, id.empty() ? "take" : id);
}

/// The #SBATCH lines both scripts share: where Slurm runs them.
std::string placement_lines(const SlurmRequest& s) {
  std::string lines;
  if (!s.partition.empty()) lines += fmt::format("#SBATCH --partition={}\n", s.partition);
  for (const std::string& o : s.sbatch_options) lines += fmt::format("#SBATCH {}\n", o);
  return lines;
}

std::string header(const FarmJob& job, std::string_view what) {
  const FarmRequest& r = job.request;
  return fmt::format(
      "#!/bin/bash\n"
      "# omnicap farm: {} of take {} ({}), sets {}:{} in {} parts (docs/farm.md).\n"
      "# Written by `omnicap farm submit`; the plan: {}\n"
      "# `omnicap farm resume {}` submits it again for the parts that failed.\n",
      what, r.take_id, r.take.string(), r.sets.first, r.sets.end, job.parts.size(),
      job.farm_file().string(), shell_words({r.out_dir.string()}));
}

}  // namespace

fs::path FarmJob::farm_file() const {
  return request.out_dir / "farm.json";
}
fs::path FarmJob::scripts_dir() const {
  return request.out_dir / "farm";
}
fs::path FarmJob::render_script() const {
  return scripts_dir() / "render.sbatch";
}
fs::path FarmJob::merge_script() const {
  return scripts_dir() / "merge.sbatch";
}
fs::path FarmJob::logs_dir() const {
  return scripts_dir() / "logs";
}
fs::path FarmJob::part_log(std::uint64_t index) const {
  return logs_dir() / fmt::format("part-{}.log", index);
}
fs::path FarmJob::merge_log() const {
  return logs_dir() / "merge.log";
}
fs::path FarmJob::video() const {
  return request.out_dir / ("take" + request.container);
}

std::vector<std::string> FarmJob::render_command(const FarmPart& part) const {
  std::vector<std::string> argv = {request.omnicap.string(),
                                   "render",
                                   "--take",
                                   request.take.string(),
                                   "--out",
                                   part.out_dir.string(),
                                   "--video",
                                   part.video.string(),
                                   "--shard",
                                   fmt::format("{}/{}", part.index, parts.size())};
  argv.insert(argv.end(), request.render_options.begin(), request.render_options.end());
  return argv;
}

std::vector<std::string> FarmJob::merge_command() const {
  std::vector<std::string> argv = {request.omnicap.string(), "video", "merge", "--out",
                                   video().string()};
  for (const FarmPart& p : parts) argv.push_back(p.video.string());
  return argv;
}

Result<void> check_node_path(const fs::path& path, std::string_view option) {
  if (!path.is_absolute()) {
    return fail(fmt::format("{} {}", option, path.string()),
                "a relative path: the nodes resolve it in their own working folder; give the "
                "absolute path on the storage every node sees");
  }
  return {};
}

Result<FarmJob> plan_farm(const FarmRequest& request) {
  for (const auto& [path, option] :
       {std::pair{request.take, "--take"}, std::pair{request.out_dir, "--out"},
        std::pair{request.omnicap, "--omnicap"}}) {
    if (auto r = check_node_path(path, option); !r) return tl::unexpected(r.error());
  }
  // #SBATCH lines end at white space (sbatch's own parsing): the log paths in them must not.
  const std::string out = request.out_dir.string();
  if (std::any_of(out.begin(), out.end(), [](char c) { return std::isspace(c) != 0; })) {
    return fail(fmt::format("--out {}", out),
                "holds white space, which the batch scripts' #SBATCH --output lines cannot "
                "carry: choose a folder without");
  }
  if (request.sets.first >= request.sets.end) return fail("--sets", "no sets to render");
  const std::uint64_t unit = std::max<std::uint64_t>(1, request.segment_sets);
  const std::uint64_t units =
      (request.sets.end + unit - 1) / unit - request.sets.first / unit;  // as shard_range counts
  std::uint64_t n = request.parts;
  if (n == 0) {
    n = std::clamp<std::uint64_t>(
        (request.sets.size() + kDefaultSetsPerPart - 1) / kDefaultSetsPerPart, 1, units);
  }
  if (n > units) {
    return fail(fmt::format("--parts {}", n),
                fmt::format("sets {}:{} ({} sets) make only {} video part{} of {} sets "
                            "(--segment-sets), and a farm's part is whole ones: use at most "
                            "--parts {}, or a smaller --segment-sets",
                            request.sets.first, request.sets.end, request.sets.size(), units,
                            units == 1 ? "" : "s", unit, units));
  }
  FarmJob job;
  job.request = request;
  job.request.parts = n;
  for (std::uint64_t i = 0; i < n; ++i) {
    auto range = render::shard_range(request.sets, {i, n}, unit);
    if (!range) return tl::unexpected(range.error());
    FarmPart part;
    part.index = i;
    part.sets = *range;
    part.out_dir = request.out_dir / "parts" / part_folder(i);
    part.video = part.out_dir / fmt::format("part-{}{}", part_folder(i), request.container);
    job.parts.push_back(std::move(part));
  }
  return job;
}

std::string shell_words(const std::vector<std::string>& argv) {
  std::string line;
  for (const std::string& word : argv) {
    if (!line.empty()) line += ' ';
    const bool plain = !word.empty() && std::all_of(word.begin(), word.end(), [](char c) {
      return std::isalnum(static_cast<unsigned char>(c)) ||
             std::string_view("/._-:=,+@%").find(c) != std::string_view::npos;
    });
    if (plain) {
      line += word;
      continue;
    }
    // Single quotes keep everything but a single quote, which closes, is escaped and reopens.
    line += '\'';
    for (char c : word) line += c == '\'' ? std::string("'\\''") : std::string(1, c);
    line += '\'';
  }
  return line;
}

std::string render_batch_script(const FarmJob& job) {
  const FarmRequest& r = job.request;
  std::string s = header(job, "the render");
  s += "# Task I renders part I: `omnicap render --shard I/N`, which resumes on its own.\n";
  s += fmt::format("#SBATCH --job-name={}\n", job_name(job, "render"));
  // %a: the task's index. Appended: a resumed part's log keeps the run before.
  s += fmt::format("#SBATCH --output={}\n", (job.logs_dir() / "part-%a.log").string());
  s += "#SBATCH --open-mode=append\n";
  if (!r.slurm.time_limit.empty()) s += fmt::format("#SBATCH --time={}\n", r.slurm.time_limit);
  if (r.slurm.cpus_per_task > 0) {
    s += fmt::format("#SBATCH --cpus-per-task={}\n", r.slurm.cpus_per_task);
  } else {
    s += "#SBATCH --exclusive\n";
  }
  s += placement_lines(r.slurm);
  s += "set -euo pipefail\n";
  s += "index=${SLURM_ARRAY_TASK_ID:?run as a task of the job array: sbatch --array=0-" +
       std::to_string(job.parts.size() - 1) + " " + shell_words({job.render_script().string()}) +
       "}\n";
  s += "part=$(printf '%04d' \"$index\")\n";
  const fs::path parts = r.out_dir / "parts";
  std::vector<std::string> options = r.render_options;
  s += fmt::format(
      "exec {} render --take {} --out {}/\"$part\" --video {}/\"$part\"/part-\"$part\"{} "
      "--shard \"$index\"/{}{}{}\n",
      shell_words({r.omnicap.string()}), shell_words({r.take.string()}),
      shell_words({parts.string()}), shell_words({parts.string()}), r.container, job.parts.size(),
      options.empty() ? "" : " ", shell_words(options));
  return s;
}

std::string merge_batch_script(const FarmJob& job) {
  const FarmRequest& r = job.request;
  std::string s = header(job, "the merge");
  s += "# Runs once every part's task succeeded (sbatch --dependency=afterok:...): joins the\n"
       "# parts' videos without re-encoding; `video merge` refuses parts that do not fit.\n";
  s += fmt::format("#SBATCH --job-name={}\n", job_name(job, "merge"));
  s += fmt::format("#SBATCH --output={}\n", job.merge_log().string());
  s += "#SBATCH --open-mode=append\n";
  s += "#SBATCH --cpus-per-task=1\n";
  s += placement_lines(r.slurm);
  s += "set -euo pipefail\n";
  s += "exec " + shell_words(job.merge_command()) + "\n";
  return s;
}

namespace {

/// farm.json's field `name` of `j`, or an error naming the file and the field.
template <typename T>
Result<T> field(const json& j, const char* name, const fs::path& file) {
  if (!j.is_object() || !j.contains(name))
    return fail(fmt::format("{}: {}", file.string(), name), "missing");
  try {
    return j.at(name).get<T>();
  } catch (const json::exception& e) {
    return fail(fmt::format("{}: {}", file.string(), name),
                fmt::format("wrong type ({})", e.what()));
  }
}

}  // namespace

Result<void> save_farm_job(const FarmJob& job) {
  const FarmRequest& r = job.request;
  json parts = json::array();
  for (const FarmPart& p : job.parts) {
    parts.push_back({{"index", p.index},
                     {"sets", {{"first", p.sets.first}, {"end", p.sets.end}}},
                     {"out", p.out_dir.string()},
                     {"video", p.video.string()},
                     {"log", job.part_log(p.index).string()}});
  }
  json submissions = json::array();
  for (const Submission& s : job.submissions) {
    submissions.push_back({{"array_job", s.array_job},
                           {"parts", s.parts},
                           {"merge_job", s.merge_job},
                           {"submitted_unix_s", s.submitted_unix_s}});
  }
  const json j = {
      {"schema_version", kFarmJsonSchema},
      {"take", r.take.string()},
      {"take_id", r.take_id},
      {"out", r.out_dir.string()},
      {"omnicap", r.omnicap.string()},
      {"sets", {{"first", r.sets.first}, {"end", r.sets.end}}},
      {"segment_sets", r.segment_sets},
      {"container", r.container},
      {"render_options", r.render_options},
      {"slurm",
       {{"partition", r.slurm.partition},
        {"time", r.slurm.time_limit},
        {"cpus_per_task", r.slurm.cpus_per_task},
        {"sbatch_options", r.slurm.sbatch_options}}},
      {"parts", parts},
      {"video", job.video().string()},
      {"merge_log", job.merge_log().string()},
      {"submissions", submissions},
  };
  // Readable by every node's account, whatever the submitter's umask.
  return render::write_text_atomically(job.farm_file(), j.dump(2) + "\n",
                                       fs::perms::owner_read | fs::perms::owner_write |
                                           fs::perms::group_read | fs::perms::others_read);
}

Result<FarmJob> load_farm_job(const fs::path& out_dir) {
  const fs::path file = out_dir / "farm.json";
  std::error_code ec;
  if (!fs::exists(file, ec)) {
    return fail(out_dir.string(), "no farm.json: not the output folder of `omnicap farm submit`");
  }
  std::ifstream in(file);
  const json j = json::parse(in, nullptr, false);
  if (j.is_discarded() || !j.is_object()) return fail(file.string(), "not JSON");
  const auto schema = field<int>(j, "schema_version", file);
  if (!schema) return tl::unexpected(schema.error());
  if (*schema != kFarmJsonSchema) {
    return fail(file.string(),
                fmt::format("schema_version {}: this omnicap reads {}", *schema, kFarmJsonSchema));
  }
  FarmRequest r;
  try {
    const auto get = [&](const json& o, const char* name, const auto& fallback) {
      using T = std::decay_t<decltype(fallback)>;
      auto v = field<T>(o, name, file);
      if (!v) throw std::runtime_error(v.error().message());
      return *v;
    };
    r.take = get(j, "take", std::string());
    r.take_id = get(j, "take_id", std::string());
    r.out_dir = get(j, "out", std::string());
    r.omnicap = get(j, "omnicap", std::string());
    const json sets = get(j, "sets", json::object());
    r.sets.first = get(sets, "first", std::uint64_t{0});
    r.sets.end = get(sets, "end", std::uint64_t{0});
    r.segment_sets = get(j, "segment_sets", std::uint64_t{0});
    r.container = get(j, "container", std::string());
    r.render_options = get(j, "render_options", std::vector<std::string>());
    const json slurm = get(j, "slurm", json::object());
    r.slurm.partition = get(slurm, "partition", std::string());
    r.slurm.time_limit = get(slurm, "time", std::string());
    r.slurm.cpus_per_task = get(slurm, "cpus_per_task", 0U);
    r.slurm.sbatch_options = get(slurm, "sbatch_options", std::vector<std::string>());
    r.parts = get(j, "parts", json::array()).size();
    auto job = plan_farm(r);
    if (!job) return fail(file.string(), "its plan does not hold: " + job.error().message());
    for (const json& s : get(j, "submissions", json::array())) {
      Submission sub;
      sub.array_job = get(s, "array_job", std::string());
      sub.parts = get(s, "parts", std::vector<std::uint64_t>());
      sub.merge_job = get(s, "merge_job", std::string());
      sub.submitted_unix_s = get(s, "submitted_unix_s", std::int64_t{0});
      job->submissions.push_back(std::move(sub));
    }
    if (fs::absolute(r.out_dir).lexically_normal() != fs::absolute(out_dir).lexically_normal()) {
      return fail(file.string(),
                  fmt::format("out is {}, not this folder: a farm's folder cannot be moved (its "
                              "scripts and parts' renders name it)",
                              r.out_dir.string()));
    }
    return job;
  } catch (const std::runtime_error& e) {
    return fail("", e.what());
  }
}

}  // namespace omnicap::farm
