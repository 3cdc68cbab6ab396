#include "omnicap/farm/farm_status.h"

#include <algorithm>
#include <fstream>
#include <map>

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <nlohmann/json.hpp>

#include "omnicap/render/atomic_file.h"
#include "omnicap/render/video.h"

namespace omnicap::farm {

namespace fs = std::filesystem;
using json = nlohmann::json;

std::string_view to_string(PartState state) {
  switch (state) {
    case PartState::done:
      return "done";
    case PartState::pending:
      return "pending";
    case PartState::running:
      return "running";
    case PartState::failed:
      return "failed";
  }
  return "?";
}

namespace {

bool is_running_state(std::string_view s) {
  return s == "RUNNING" || s == "COMPLETING" || s == "CONFIGURING" || s == "STAGE_OUT" ||
         s == "SIGNALING";
}

/// A part's render.json, when it says the render is complete.
std::optional<json> complete_render(const FarmPart& part) {
  std::ifstream in(part.out_dir / "render.json");
  if (!in) return std::nullopt;
  json j = json::parse(in, nullptr, false);
  if (j.is_discarded() || !j.is_object() || !j.value("complete", false)) return std::nullopt;
  return j;
}

}  // namespace

Result<FarmStatus> farm_status(const FarmJob& job, const Slurm& slurm, std::int64_t now_unix_s) {
  FarmStatus status;
  std::map<std::string, TaskStates> arrays;  // asked once per submission
  const auto states_of = [&](const std::string& array_job) -> Result<const TaskStates*> {
    auto it = arrays.find(array_job);
    if (it == arrays.end()) {
      auto s = slurm.array_states(array_job);
      if (!s) return tl::unexpected(s.error());
      it = arrays.emplace(array_job, std::move(*s)).first;
    }
    return &it->second;
  };
  // The parts' state folders name their video parts by the container's extension only.
  const render::VideoCodec codec =
      job.request.container == ".mov" ? render::VideoCodec::prores : render::VideoCodec::h264;
  for (const FarmPart& part : job.parts) {
    PartStatus p;
    p.part = part;
    status.sets_total += part.sets.size();
    const Submission* last = nullptr;
    for (auto s = job.submissions.rbegin(); s != job.submissions.rend() && !last; ++s) {
      if (std::find(s->parts.begin(), s->parts.end(), part.index) != s->parts.end()) last = &*s;
    }
    if (last) {
      p.job = fmt::format("{}_{}", last->array_job, part.index);
      auto states = states_of(last->array_job);
      if (!states) return tl::unexpected(states.error());
      if (auto it = (*states)->find(part.index); it != (*states)->end()) p.slurm_state = it->second;
    }
    if (const auto rendered = complete_render(part)) {
      p.state = PartState::done;
      p.sets_done = part.sets.size();
      p.sets_per_s = rendered->value("sets_per_s", 0.0);
    } else {
      p.sets_done =
          render::sets_completed(part.out_dir, part.sets, job.request.segment_sets, codec);
      if (!last) {
        p.state = PartState::failed;
        p.reason = "never submitted";
      } else if (p.slurm_state.empty()) {
        p.state = PartState::failed;
        p.reason =
            fmt::format("Slurm no longer knows task {} and its render is not complete", p.job);
      } else if (is_running_state(p.slurm_state)) {
        p.state = PartState::running;
      } else if (!is_final_state(p.slurm_state)) {
        p.state = PartState::pending;
      } else {
        p.state = PartState::failed;
        p.reason = fmt::format("its task ended {} without a complete render (log: {})",
                               p.slurm_state, job.part_log(part.index).string());
      }
    }
    status.sets_done += p.sets_done;
    switch (p.state) {
      case PartState::done:
        ++status.done;
        break;
      case PartState::pending:
        ++status.pending;
        break;
      case PartState::running:
        ++status.running;
        break;
      case PartState::failed:
        ++status.failed;
        break;
    }
    status.parts.push_back(std::move(p));
  }
  if (!job.submissions.empty()) {
    status.merge_job = job.submissions.back().merge_job;
    if (!status.merge_job.empty()) {
      auto s = slurm.job_state(status.merge_job);
      if (!s) return tl::unexpected(s.error());
      status.merge_state = s->value_or("");
    }
    const double elapsed =
        static_cast<double>(now_unix_s - job.submissions.front().submitted_unix_s);
    if (elapsed > 0 && status.sets_done > 0) {
      status.sets_per_s = static_cast<double>(status.sets_done) / elapsed;
      status.eta_s = static_cast<double>(status.sets_total - status.sets_done) / status.sets_per_s;
    }
  }
  std::error_code ec;
  status.video_complete = status.done == job.parts.size() && fs::exists(job.video(), ec);
  return status;
}

ResumePlan plan_resume(const FarmJob& job, const FarmStatus& status) {
  ResumePlan plan;
  for (const PartStatus& p : status.parts) {
    if (p.state == PartState::failed) plan.parts.push_back(p.part.index);
    if (p.state == PartState::pending || p.state == PartState::running)
      plan.waits_for.push_back(p.job);
  }
  const bool merge_waiting = !status.merge_job.empty() && !status.merge_state.empty() &&
                             !is_final_state(status.merge_state);
  if (!plan.parts.empty()) {
    plan.merge_again = true;
    // It waits for a failed task: it can never run.
    if (merge_waiting) plan.cancel_merge = status.merge_job;
  } else if (status.done == job.parts.size() && !status.video_complete && !merge_waiting) {
    plan.merge_again = true;  // the merge failed, or was never submitted
  }
  if (!plan.merge_again) plan.waits_for.clear();
  return plan;
}

SbatchArguments sbatch_arguments(const ResumePlan& plan) {
  SbatchArguments a;
  std::vector<std::string> after;
  if (!plan.parts.empty()) {
    a.array.push_back(fmt::format("--array={}", fmt::join(plan.parts, ",")));
    after.emplace_back(kArrayJobPlaceholder);
  }
  after.insert(after.end(), plan.waits_for.begin(), plan.waits_for.end());
  if (!after.empty()) {
    a.merge.push_back(fmt::format("--dependency=afterok:{}", fmt::join(after, ":")));
    // A part that fails makes the dependency impossible: the merge job then goes, rather than
    // waiting for ever (`farm resume` submits a new one).
    a.merge.emplace_back("--kill-on-invalid-dep=yes");
  }
  return a;
}

Result<Submission> submit_farm(FarmJob& job, const Slurm& slurm, const ResumePlan& plan,
                               std::int64_t now_unix_s) {
  std::error_code ec;
  for (const fs::path& dir : {job.scripts_dir(), job.logs_dir(), job.request.out_dir / "parts"}) {
    fs::create_directories(dir, ec);
    if (ec) return fail(dir.string(), "cannot create: " + ec.message());
  }
  const auto executable = fs::perms::owner_all | fs::perms::group_read | fs::perms::group_exec |
                          fs::perms::others_read | fs::perms::others_exec;
  if (auto w =
          render::write_text_atomically(job.render_script(), render_batch_script(job), executable);
      !w)
    return tl::unexpected(w.error());
  if (auto w =
          render::write_text_atomically(job.merge_script(), merge_batch_script(job), executable);
      !w)
    return tl::unexpected(w.error());

  const SbatchArguments args = sbatch_arguments(plan);
  Submission sub;
  sub.parts = plan.parts;
  sub.submitted_unix_s = now_unix_s;
  // Each job is written down as soon as it exists, so that no failure on the way loses one.
  const auto record = [&]() -> Result<void> {
    FarmJob saved = job;
    saved.submissions.push_back(sub);
    return save_farm_job(saved);
  };
  if (!plan.parts.empty()) {
    auto id = slurm.submit(job.render_script(), args.array);
    if (!id) return tl::unexpected(id.error());
    sub.array_job = *id;
    if (auto r = record(); !r) return tl::unexpected(r.error());
  }
  if (!plan.cancel_merge.empty()) {
    if (auto r = slurm.cancel(plan.cancel_merge); !r) return tl::unexpected(r.error());
  }
  if (plan.merge_again) {
    std::vector<std::string> merge_args = args.merge;
    for (std::string& a : merge_args) {
      const auto at = a.find(kArrayJobPlaceholder);
      if (at != std::string::npos) a.replace(at, kArrayJobPlaceholder.size(), sub.array_job);
    }
    auto id = slurm.submit(job.merge_script(), merge_args);
    if (!id) return tl::unexpected(id.error());
    sub.merge_job = *id;
  }
  if (auto r = record(); !r) return tl::unexpected(r.error());
  job.submissions.push_back(sub);
  return sub;
}

}  // namespace omnicap::farm
