// The farm's plan and its reading of Slurm, without a cluster: the parts cut as `render --shard`
// cuts them, the batch scripts (run by bash here, their words read back), farm.json read back
// and refused when damaged, scontrol's lines as Slurm 22.05 prints them, and what resume does in
// each state a farm can be in.

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "omnicap/farm/farm_job.h"
#include "omnicap/farm/farm_status.h"
#include "omnicap/farm/slurm.h"
#include "omnicap/render/take_render.h"
#include "support/cli.h"

namespace omnicap::test {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;
namespace fs = std::filesystem;

farm::FarmRequest request(const fs::path& out, std::uint64_t sets, std::uint64_t parts) {
  farm::FarmRequest r;
  r.take = "/storage/takes/t1";
  r.take_id = "take-1";
  r.out_dir = out;
  r.omnicap = "/opt/omnicap/bin/omnicap";
  r.sets = {0, sets};
  r.segment_sets = 3;
  r.parts = parts;
  r.render_options = {"--quality", "preview", "--segment-sets", "3"};
  return r;
}

TEST(FarmPlan, PartsAreTheShardsRenderCutsAndEachTaskRunsItsOwn) {
  const auto job = farm::plan_farm(request("/storage/out", 14, 4));
  ASSERT_TRUE(job) << job.error().message();
  ASSERT_EQ(job->parts.size(), 4U);
  for (const farm::FarmPart& p : job->parts) {
    const auto shard = render::shard_range({0, 14}, {p.index, 4}, 3);
    ASSERT_TRUE(shard);
    EXPECT_EQ(p.sets.first, shard->first);
    EXPECT_EQ(p.sets.end, shard->end);
  }
  EXPECT_EQ(job->parts.front().sets.first, 0U);
  EXPECT_EQ(job->parts.back().sets.end, 14U);
  EXPECT_EQ(job->parts[2].video, fs::path("/storage/out/parts/0002/part-0002.mp4"));
  EXPECT_THAT(
      job->render_command(job->parts[2]),
      ElementsAre("/opt/omnicap/bin/omnicap", "render", "--take", "/storage/takes/t1", "--out",
                  "/storage/out/parts/0002", "--video", "/storage/out/parts/0002/part-0002.mp4",
                  "--shard", "2/4", "--quality", "preview", "--segment-sets", "3"));
  const auto merge = job->merge_command();
  EXPECT_EQ(merge.size(), 5U + 4U);
  EXPECT_EQ(merge[4], "/storage/out/take.mp4");
}

TEST(FarmPlan, TheDefaultIsOnePartPerNineHundredSetsAndNeverMoreThanTheVideoParts) {
  auto r = request("/storage/out", 18000, 0);
  r.segment_sets = 150;
  auto job = farm::plan_farm(r);
  ASSERT_TRUE(job);
  EXPECT_EQ(job->parts.size(), 20U);
  r = request("/storage/out", 7, 0);
  job = farm::plan_farm(r);
  ASSERT_TRUE(job);
  EXPECT_EQ(job->parts.size(), 1U);
}

TEST(FarmPlan, MorePartsThanVideoPartsOrARelativePathAreRefusedNamingTheOption) {
  auto job = farm::plan_farm(request("/storage/out", 12, 5));
  ASSERT_FALSE(job);
  EXPECT_THAT(job.error().message(), HasSubstr("--parts 5"));
  EXPECT_THAT(job.error().message(), HasSubstr("at most --parts 4"));
  auto r = request("out", 12, 2);
  job = farm::plan_farm(r);
  ASSERT_FALSE(job);
  EXPECT_THAT(job.error().message(), HasSubstr("--out out: a relative path"));
  r = request("/storage/out", 12, 2);
  r.take = "takes/t1";
  job = farm::plan_farm(r);
  ASSERT_FALSE(job);
  EXPECT_THAT(job.error().message(), HasSubstr("--take takes/t1: a relative path"));
  r = request("/storage/my out", 12, 2);
  job = farm::plan_farm(r);
  ASSERT_FALSE(job);
  EXPECT_THAT(job.error().message(), HasSubstr("white space"));
}

/// What bash makes of `line`'s words: each on a line of its own.
std::vector<std::string> words_bash_reads(const std::string& line) {
  const auto r = run_process("/bin/bash", {"-c", "printf '%s\\n' " + line});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  std::vector<std::string> words;
  std::string word;
  for (char c : r.out) {
    if (c == '\n') {
      words.push_back(word);
      word.clear();
    } else {
      word += c;
    }
  }
  return words;
}

TEST(FarmPlan, ShellWordsReadBackAsTheSameWords) {
  const std::vector<std::string> words = {"plain", "with space", "it's",     "$HOME",
                                          "a\"b",  "*",          "--opt=1,2"};
  EXPECT_EQ(words_bash_reads(farm::shell_words(words)), words);
}

TEST(FarmPlan, TheRenderScriptRunsPartIOfTheArrayTaskI) {
  TempDir dir("omnicap-farm-script");
  auto r = request(dir.path() / "out", 12, 4);
  r.omnicap = "/bin/echo";  // the script's command printed instead of run
  r.render_options = {"--quality", "preview", "--rig", "/storage/rig with space.yaml"};
  r.slurm.partition = "render";
  r.slurm.time_limit = "02:00:00";
  r.slurm.cpus_per_task = 8;
  const auto job = farm::plan_farm(r);
  ASSERT_TRUE(job);
  const std::string script = farm::render_batch_script(*job);
  EXPECT_THAT(script, HasSubstr("#SBATCH --partition=render\n"));
  EXPECT_THAT(script, HasSubstr("#SBATCH --time=02:00:00\n"));
  EXPECT_THAT(script, HasSubstr("#SBATCH --cpus-per-task=8\n"));
  EXPECT_THAT(script,
              HasSubstr("#SBATCH --output=" + (dir.path() / "out/farm/logs/part-%a.log").string()));
  const fs::path file = dir.write("render.sbatch", script);
  const auto task2 = run_process("/usr/bin/env", {"SLURM_ARRAY_TASK_ID=2", "/bin/bash", file});
  ASSERT_EQ(task2.exit_code, 0) << task2.err;
  std::vector<std::string> expected = job->render_command(job->parts[2]);
  expected.erase(expected.begin());
  std::string echoed;
  for (const std::string& w : expected) echoed += (echoed.empty() ? "" : " ") + w;
  EXPECT_EQ(task2.out, echoed + "\n");
  // Outside an array it says how it is run.
  const auto alone = run_process("/usr/bin/env", {"-u", "SLURM_ARRAY_TASK_ID", "/bin/bash", file});
  EXPECT_NE(alone.exit_code, 0);
  EXPECT_THAT(alone.err, HasSubstr("sbatch --array=0-3"));
}

TEST(FarmJson, ItReadsBackAndADamagedOneIsRefusedNamingTheField) {
  TempDir dir("omnicap-farm-json");
  auto job = farm::plan_farm(request(dir.path(), 12, 4));
  ASSERT_TRUE(job);
  job->submissions.push_back({"41", {0, 1, 2, 3}, "42", 1000});
  job->submissions.push_back({"43", {2}, "44", 2000});
  ASSERT_TRUE(farm::save_farm_job(*job));
  const auto back = farm::load_farm_job(dir.path());
  ASSERT_TRUE(back) << back.error().message();
  EXPECT_EQ(back->parts.size(), 4U);
  EXPECT_EQ(back->request.render_options, job->request.render_options);
  ASSERT_EQ(back->submissions.size(), 2U);
  EXPECT_EQ(back->submissions[1].array_job, "43");
  EXPECT_THAT(back->submissions[1].parts, ElementsAre(2U));
  EXPECT_EQ(back->submissions[1].merge_job, "44");

  auto text = read_json(dir.path() / "farm.json");
  text.erase("segment_sets");
  dir.write("farm.json", text.dump());
  auto damaged = farm::load_farm_job(dir.path());
  ASSERT_FALSE(damaged);
  EXPECT_THAT(damaged.error().message(), HasSubstr("farm.json: segment_sets: missing"));
  dir.write("farm.json", "{ not json");
  damaged = farm::load_farm_job(dir.path());
  ASSERT_FALSE(damaged);
  EXPECT_THAT(damaged.error().message(), HasSubstr("not JSON"));
  fs::remove(dir.path() / "farm.json");
  damaged = farm::load_farm_job(dir.path());
  ASSERT_FALSE(damaged);
  EXPECT_THAT(damaged.error().message(), HasSubstr("no farm.json"));
}

TEST(SlurmOutput, ScontrolLinesGiveEachArrayTasksState) {
  // As `scontrol --oneliner show job 7` prints a job array (Slurm 22.05), shortened: a pending
  // record for tasks not yet started, and one per task that started.
  const std::string out =
      "JobId=10 ArrayJobId=7 ArrayTaskId=3-5,7%2 JobName=r JobState=PENDING Reason=None\n"
      "JobId=9 ArrayJobId=7 ArrayTaskId=2 JobName=r JobState=RUNNING Reason=None\n"
      "JobId=8 ArrayJobId=7 ArrayTaskId=1 JobName=r JobState=CANCELLED Reason=None\n"
      "JobId=7 ArrayJobId=7 ArrayTaskId=0 JobName=r JobState=COMPLETED Reason=None\n"
      "JobId=70 ArrayJobId=70 ArrayTaskId=0 JobName=x JobState=FAILED Reason=None\n";
  const farm::TaskStates states = farm::parse_array_states(out, "7");
  ASSERT_EQ(states.size(), 7U);
  EXPECT_EQ(states.at(0), "COMPLETED");
  EXPECT_EQ(states.at(1), "CANCELLED");
  EXPECT_EQ(states.at(2), "RUNNING");
  for (std::uint64_t t : {3, 4, 5, 7}) EXPECT_EQ(states.at(t), "PENDING");
  EXPECT_EQ(farm::parse_job_state("JobId=12 JobName=m JobState=PENDING Reason=Dependency\n", "12"),
            "PENDING");
  EXPECT_FALSE(farm::parse_job_state("JobId=123 JobState=PENDING\n", "12"));
  EXPECT_TRUE(farm::is_final_state("TIMEOUT"));
  EXPECT_FALSE(farm::is_final_state("PENDING"));
}

TEST(SlurmOutput, MissingClientCommandsAreNamed) {
  const auto slurm = farm::Slurm::find("/nonexistent:/also-not");
  ASSERT_FALSE(slurm);
  EXPECT_THAT(slurm.error().message(), HasSubstr("sbatch: not found on PATH"));
  EXPECT_THAT(slurm.error().message(), HasSubstr("slurm-client"));
}

farm::PartStatus part(std::uint64_t index, farm::PartState state, std::string job) {
  farm::PartStatus p;
  p.part.index = index;
  p.state = state;
  p.job = std::move(job);
  return p;
}

TEST(FarmResume, OnlyFailedPartsGoAgainAndTheNewMergeWaitsForTheRest) {
  auto job = farm::plan_farm(request("/storage/out", 12, 4));
  ASSERT_TRUE(job);
  farm::FarmStatus s;
  s.parts = {part(0, farm::PartState::done, "7_0"), part(1, farm::PartState::failed, "7_1"),
             part(2, farm::PartState::running, "7_2"), part(3, farm::PartState::failed, "7_3")};
  s.done = 1;
  s.merge_job = "8";
  s.merge_state = "PENDING";
  auto plan = farm::plan_resume(*job, s);
  EXPECT_THAT(plan.parts, ElementsAre(1U, 3U));
  EXPECT_THAT(plan.waits_for, ElementsAre("7_2"));
  EXPECT_EQ(plan.cancel_merge, "8");
  EXPECT_TRUE(plan.merge_again);
  const auto args = farm::sbatch_arguments(plan);
  EXPECT_THAT(args.array, ElementsAre("--array=1,3"));
  EXPECT_THAT(args.merge,
              ElementsAre("--dependency=afterok:ARRAY:7_2", "--kill-on-invalid-dep=yes"));

  // Nothing failed, the merge waits: nothing to do.
  s.parts = {part(0, farm::PartState::done, "7_0"), part(1, farm::PartState::running, "9_1")};
  s.done = 1;
  plan = farm::plan_resume(*job, s);
  EXPECT_TRUE(plan.parts.empty());
  EXPECT_FALSE(plan.merge_again);
  // All done but the merge failed: the merge alone, with nothing to wait for.
  s.parts = {part(0, farm::PartState::done, "7_0"), part(1, farm::PartState::done, "7_1"),
             part(2, farm::PartState::done, "7_2"), part(3, farm::PartState::done, "7_3")};
  s.done = 4;
  s.merge_state = "FAILED";
  plan = farm::plan_resume(*job, s);
  EXPECT_TRUE(plan.parts.empty());
  EXPECT_TRUE(plan.merge_again);
  EXPECT_TRUE(farm::sbatch_arguments(plan).merge.empty());
  // Complete: nothing.
  s.video_complete = true;
  plan = farm::plan_resume(*job, s);
  EXPECT_FALSE(plan.merge_again);
}

}  // namespace
}  // namespace omnicap::test
