// omnicap farm on a real one-node Slurm cluster (slurm_cluster.h) started by the test (issue
// 29): a short sim take submitted in 4 parts, its merged video equal frame for frame to one
// process's render; a part cancelled (scancel) while it renders and resumed, nothing it had done
// redone, with the same result; and bad input refused before anything is written or submitted.
// When Slurm cannot be started the tests fail saying why: they are not skipped.

#include <chrono>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "farm/slurm_cluster.h"
#include "omnicap/config/rig.h"
#include "omnicap/render/video.h"
#include "support/cli.h"
#include "support/small_rig.h"
#include "support/wait.h"

namespace omnicap::test {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;
namespace fs = std::filesystem;
using json = nlohmann::json;

/// The render options of every test here besides the quality: lossless (so that equal means
/// equal), and video parts of 3 sets, each starting the temporal reuse afresh (a key set every
/// part: no part renders sets before its own; tests/render covers parts that do).
std::vector<std::string> render_options(const std::string& quality) {
  return {"--quality", quality, "--segment-sets", "3", "--reuse-sets", "3", "--crf", "0"};
}

/// Takes that `omnicap record` films once per suite, and running the farm commands on them.
class FarmTakes : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = std::make_unique<TempDir>("omnicap-farm");
    // 110 degrees: the ring has stereo coverage (as in render/take_render_test.cpp).
    ASSERT_TRUE(config::save_rig_file(small_rig(8, 128, 110), dir_->path() / "rig.yaml"));
    // Larger frames, for parts that take seconds.
    ASSERT_TRUE(config::save_rig_file(small_rig(8, 256, 110), dir_->path() / "rig-256.yaml"));
    record("short", "1.2");
  }
  static void TearDownTestSuite() { dir_.reset(); }

  static fs::path take(const std::string& name) { return dir_->path() / ("take-" + name); }

  /// `omnicap record` of `seconds` at 10 fps with the rig `rig` of the folder, once.
  static void record(const std::string& name, const std::string& seconds,
                     const std::string& rig = "rig.yaml") {
    if (fs::exists(take(name))) return;
    const auto r = omnicap({"record", "--rig", (dir_->path() / rig).string(), "--fps", "10",
                            "--seconds", seconds, "--out", take(name).string()});
    ASSERT_EQ(r.exit_code, 0) << r.err;
  }

  static json status(const fs::path& out) {
    const auto r = omnicap({"farm", "status", out.string(), "--json"});
    EXPECT_EQ(r.exit_code, 0) << r.err;
    return r.exit_code == 0 ? json::parse(r.out) : json::object();
  }

  /// Waits until the farm's video is complete, or says what the farm did.
  static void wait_for_video(const fs::path& out) {
    json seen;
    const bool complete = wait_until(
        [&] {
          seen = status(out);
          return seen.value("video_complete", false);
        },
        std::chrono::seconds(240), std::chrono::milliseconds(500));
    ASSERT_TRUE(complete) << seen.dump(2) << cluster_->tail("slurmctld.log")
                          << omnicap({"farm", "status", out.string()}).out;
  }

  /// One process's render of the same sets, as the reference.
  static fs::path single_render(const std::string& take_name, const std::string& name,
                                const std::string& quality = "preview") {
    fs::path video = dir_->path() / (name + ".mp4");
    if (fs::exists(video)) return video;
    std::vector<std::string> args = {
        "render",  "--take",      take(take_name).string(), "--out", (dir_->path() / name).string(),
        "--video", video.string()};
    for (const std::string& o : render_options(quality)) args.push_back(o);
    const auto r = omnicap(args);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    return video;
  }

  static void expect_same_video(const fs::path& a, const fs::path& b) {
    const auto fa = render::decode_video_bgr(a);
    const auto fb = render::decode_video_bgr(b);
    ASSERT_TRUE(fa && fb);
    ASSERT_EQ(fa->size(), fb->size());
    for (std::size_t i = 0; i < fa->size(); ++i)
      EXPECT_EQ(cv::norm((*fa)[i], (*fb)[i], cv::NORM_INF), 0) << "frame " << i;
    const auto va = render::probe_video(a);
    const auto vb = render::probe_video(b);
    ASSERT_TRUE(va && vb);
    EXPECT_EQ(va->pts, vb->pts) << "the same time line";
    ASSERT_TRUE(vb->stereo && vb->projection) << "the metadata kept";
    EXPECT_EQ(*vb->stereo, *va->stereo);
    EXPECT_EQ(*vb->projection, *va->projection);
  }

  static std::vector<std::string> submit_args(const std::string& take_name, const fs::path& out,
                                              const std::string& parts,
                                              const std::string& quality = "preview") {
    std::vector<std::string> args = {
        "farm",       "submit",  "--take", take(take_name).string(), "--out",
        out.string(), "--parts", parts,    "--cpus-per-task",        "1"};
    for (const std::string& o : render_options(quality)) args.push_back(o);
    return args;
  }

  static inline std::unique_ptr<TempDir> dir_;
  static inline std::unique_ptr<SlurmCluster> cluster_;  // FarmOnSlurm's
};

/// The same, with a one-node Slurm cluster of the suite's own.
class FarmOnSlurm : public FarmTakes {
 protected:
  static void SetUpTestSuite() {
    FarmTakes::SetUpTestSuite();
    cluster_ = std::make_unique<SlurmCluster>(fs::path(OMNICAP_TEST_BUILD_DIR) /
                                              fmt::format("farm-slurm-{}", ::getpid()));
    why_not_ = cluster_->start();
  }
  static void TearDownTestSuite() {
    cluster_.reset();
    FarmTakes::TearDownTestSuite();
  }
  void SetUp() override { ASSERT_TRUE(why_not_.empty()) << "Slurm did not start: " << why_not_; }

  static inline std::string why_not_;
};

TEST_F(FarmOnSlurm, ATakeInFourPartsMergesIntoTheVideoOfOneRender) {
  const fs::path out = dir_->path() / "farm-4";
  std::vector<std::string> args = submit_args("short", out, "4");
  args.push_back("--json");
  const auto submitted = omnicap(args);
  ASSERT_EQ(submitted.exit_code, 0) << submitted.err;
  const json ids = json::parse(submitted.out);
  EXPECT_FALSE(ids.at("array_job").get<std::string>().empty());
  EXPECT_FALSE(ids.at("merge_job").get<std::string>().empty());
  EXPECT_EQ(ids.at("parts"), 4);
  wait_for_video(out);

  const json s = status(out);
  const fs::path single = single_render("short", "single-short");
  // Recording in real time, a take of 1.2 s at 10 fps holds 12 or 13 sets.
  const int sets =
      read_json(dir_->path() / "single-short" / "render.json").at("sets").at("take_sets");
  EXPECT_EQ(s.at("done"), 4);
  EXPECT_EQ(s.at("failed"), 0);
  EXPECT_EQ(s.at("sets_done"), sets);
  EXPECT_EQ(s.at("sets_total"), sets);
  EXPECT_EQ(s.at("merge").at("job"), ids.at("merge_job"));
  EXPECT_EQ(s.at("merge").at("slurm_state"), "COMPLETED");
  for (const json& p : s.at("parts")) {
    EXPECT_EQ(p.at("state"), "done");
    EXPECT_EQ(p.at("job"), fmt::format("{}_{}", ids.at("array_job").get<std::string>(),
                                       p.at("index").get<int>()));
    EXPECT_EQ(
        read_json(out / "parts" / fmt::format("{:04d}", p.at("index").get<int>()) / "render.json")
            .at("sets")
            .at("shard"),
        fmt::format("{}/4", p.at("index").get<int>()));
  }
  expect_same_video(single, out / "take.mp4");
  // The text form says the same.
  const auto text = omnicap({"farm", "status", out.string()});
  EXPECT_EQ(text.exit_code, 0) << text.err;
  EXPECT_THAT(text.out, HasSubstr(fmt::format("4 done, 0 running, 0 pending, 0 failed; sets {}/{}",
                                              sets, sets)));
  EXPECT_THAT(text.out, HasSubstr("(complete)"));
  // Nothing left to do.
  const auto again = omnicap({"farm", "resume", out.string()});
  EXPECT_EQ(again.exit_code, 0) << again.err;
  EXPECT_THAT(again.err, HasSubstr("nothing to resume"));
}

TEST_F(FarmOnSlurm, APartCancelledWhileItRendersIsResumedWithTheSameResult) {
  // Parts long enough to be caught in the middle: 3 s of take, 2 parts of 15 sets of 256 x 256
  // frames, each set at best quality on one core (about 0.5 s on an idle machine).
  record("long", "3", "rig-256.yaml");
  const fs::path out = dir_->path() / "farm-cancel";
  std::vector<std::string> args = submit_args("long", out, "2", "best");
  args.push_back("--json");
  const auto submitted = omnicap(args);
  ASSERT_EQ(submitted.exit_code, 0) << submitted.err;
  const std::string array = json::parse(submitted.out).at("array_job");
  const std::string merge = json::parse(submitted.out).at("merge_job");
  // Part 1, once it has closed a video part of its own and before it is complete.
  json seen;
  ASSERT_TRUE(wait_until(
      [&] {
        seen = status(out);
        const json& p = seen.at("parts").at(1);
        return p.at("state") != "pending" && p.at("sets_done").get<int>() > 0;
      },
      std::chrono::seconds(120), std::chrono::milliseconds(100)))
      << seen.dump(2);
  ASSERT_EQ(seen.at("parts").at(1).at("state"), "running")
      << "part 1 ended before it could be cancelled: " << seen.dump(2);
  const auto cancelled = run_process("/usr/bin/scancel", {array + "_1"});
  ASSERT_EQ(cancelled.exit_code, 0) << cancelled.err;
  ASSERT_TRUE(wait_until(
      [&] {
        seen = status(out);
        return seen.at("parts").at(1).at("state") == "failed" && seen.at("running") == 0;
      },
      std::chrono::seconds(60), std::chrono::milliseconds(250)))
      << seen.dump(2);
  EXPECT_EQ(seen.at("parts").at(1).at("slurm_state"), "CANCELLED");
  EXPECT_THAT(seen.at("parts").at(1).at("reason").get<std::string>(), HasSubstr("CANCELLED"));
  const int done_when_cancelled = seen.at("parts").at(1).at("sets_done");
  EXPECT_GT(done_when_cancelled, 0);
  EXPECT_FALSE(fs::exists(out / "take.mp4"));
  const auto failed_text = omnicap({"farm", "status", out.string()});
  EXPECT_THAT(failed_text.out, HasSubstr("failed: part 1:"));
  EXPECT_THAT(failed_text.out, HasSubstr("omnicap farm resume"));

  const auto resumed = omnicap({"farm", "resume", out.string()});
  ASSERT_EQ(resumed.exit_code, 0) << resumed.err;
  EXPECT_THAT(resumed.out, HasSubstr("(parts 1)"));
  wait_for_video(out);
  // The resumed part went on where it stopped.
  const json part1 = read_json(out / "parts" / "0001" / "render.json");
  EXPECT_EQ(part1.at("sets_done_before").get<int>(), done_when_cancelled);
  const json s = status(out);
  EXPECT_EQ(s.at("parts").at(1).at("job").get<std::string>().rfind(array + "_", 0),
            std::string::npos)
      << "part 1 is the new array's task now";
  EXPECT_NE(s.at("merge").at("job"), merge);
  // The first merge job, whose dependency could never be met, went (--kill-on-invalid-dep).
  const auto old_merge = run_process("/usr/bin/scontrol", {"--oneliner", "show", "job", merge});
  EXPECT_THAT(old_merge.out, Not(HasSubstr("JobState=PENDING"))) << old_merge.out;
  expect_same_video(single_render("long", "single-long", "best"), out / "take.mp4");
}

// No cluster: nothing here may reach Slurm.
TEST_F(FarmTakes, BadInputIsRefusedBeforeAnythingIsWrittenOrSubmitted) {
  const fs::path out = dir_->path() / "farm-bad";
  struct Case {
    std::vector<std::string> args;
    std::string says;
  };
  const std::string t = take("short").string();
  const std::vector<Case> cases = {
      {{"farm", "submit", "--take", "relative/take", "--out", out.string()},
       "--take relative/take: a relative path"},
      {{"farm", "submit", "--take", t, "--out", "out"}, "--out out: a relative path"},
      {{"farm", "submit", "--take", t, "--out", out.string(), "--parts", "50", "--segment-sets",
        "3"},
       "video parts of 3 sets (--segment-sets), and a farm's part is whole ones: use at most "
       "--parts "},
      {{"farm", "submit", "--take", t, "--out", out.string(), "--quality", "ultra"},
       "--quality ultra"},
      {{"farm", "submit", "--take", (dir_->path() / "none").string(), "--out", out.string()},
       "no such take folder"},
      {{"farm", "submit", "--take", t, "--out", out.string(), "--time", "2 hours"},
       "--time 2 hours"},
      {{"farm", "submit", "--take", t, "--out", out.string(), "--time", "1:2:3:4"},
       "--time 1:2:3:4"},
      {{"farm", "submit", "--take", t, "--out", out.string(), "--time", "2-"}, "--time 2-"},
      {{"farm", "submit", "--take", t, "--out", out.string(), "--time", "10:"}, "--time 10:"},
      {{"farm", "submit", "--take", t, "--out", out.string(), "--partition", "gpu nodes"},
       "--partition gpu nodes: not a partition name"},
      {{"farm", "submit", "--take", t, "--out", out.string(), "--omnicap", "bin/omnicap"},
       "--omnicap bin/omnicap: a relative path"},
      {{"farm", "status", out.string()}, "no farm.json"},
      {{"farm", "resume", out.string()}, "no farm.json"},
  };
  for (const Case& c : cases) {
    const auto r = omnicap(c.args);
    EXPECT_EQ(r.exit_code, 2) << c.says << ": " << r.err;
    EXPECT_THAT(r.err, HasSubstr(c.says));
    EXPECT_FALSE(fs::exists(out)) << c.says;
  }
  // Without sbatch on PATH: named, and nothing written; --dry-run needs no Slurm.
  std::vector<std::string> no_slurm = {"PATH=/nonexistent", OMNICAP_CLI_PATH};
  for (const std::string& a : submit_args("short", out, "4")) no_slurm.push_back(a);
  auto r = run_process("/usr/bin/env", no_slurm);
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_THAT(r.err, HasSubstr("sbatch: not found on PATH (/nonexistent)"));
  EXPECT_FALSE(fs::exists(out));
  // Each of sbatch's time forms is taken (sbatch(1), --time).
  for (const char* time :
       {"90", "90:30", "2:00:00", "1-12", "1-12:30", "1-12:30:00", "UNLIMITED"}) {
    std::vector<std::string> args = no_slurm;
    args.insert(args.end(), {"--dry-run", "--time", time});
    r = run_process("/usr/bin/env", args);
    EXPECT_EQ(r.exit_code, 0) << time << ": " << r.err;
    EXPECT_THAT(r.out, HasSubstr(std::string("#SBATCH --time=") + time + "\n")) << time;
  }
  // Every render option given reaches the parts as it was given (those at their defaults need
  // not).
  no_slurm.insert(no_slurm.end(),
                  {"--dry-run", "--scale", "0.5", "--ipd-mm", "63.5", "--no-skip-flow", "--crop",
                   "--width", "256", "--preset", "fast", "--method", "homography-only", "--sets",
                   "1:", "--rig", (dir_->path() / "rig.yaml").string()});
  r = run_process("/usr/bin/env", no_slurm);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out,
              HasSubstr("--shard \"$index\"/4 --rig " + (dir_->path() / "rig.yaml").string() +
                        " --quality preview --method homography-only --ipd-mm 63.5 "
                        "--scale 0.5 --threads 1 --no-skip-flow --crop --width 256 "
                        "--sets 1: --crf 0 --preset fast --segment-sets 3 --reuse-sets 3\n"));
  EXPECT_THAT(r.out, HasSubstr("--shard \"$index\"/4"));
  EXPECT_THAT(r.out, HasSubstr("sbatch --parsable --array=0,1,2,3 " +
                               (out / "farm" / "render.sbatch").string()));
  EXPECT_THAT(r.out, HasSubstr("video merge --out " + (out / "take.mp4").string()));
  EXPECT_FALSE(fs::exists(out)) << "a dry run writes nothing";

  // A folder that holds a farm already is not submitted again.
  const fs::path used = dir_->path() / "farm-used";
  fs::create_directories(used);
  std::ofstream(used / "farm.json") << "{}";
  r = omnicap(submit_args("short", used, "2"));
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_THAT(r.err, HasSubstr("holds a farm render already"));
}

}  // namespace
}  // namespace omnicap::test
