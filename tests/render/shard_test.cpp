// `--shard I/N` and `--shard auto/N`: the part a task renders, from its argument or from the
// array job's environment (Slurm, Kubernetes Indexed Jobs, AWS Batch, our own variable), with
// every way that can go wrong named.

#include <map>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "omnicap/render/take_render.h"

namespace omnicap::render {
namespace {

using ::testing::HasSubstr;

/// An environment of exactly these variables.
EnvLookup env_of(std::map<std::string, std::string> vars) {
  return [vars = std::move(vars)](const char* name) -> const char* {
    const auto it = vars.find(name);
    return it == vars.end() ? nullptr : it->second.c_str();
  };
}

std::string error_of(std::string_view text, const EnvLookup& env) {
  const auto r = parse_shard(text, env);
  EXPECT_FALSE(r.has_value()) << text;
  if (r) return {};
  return r.error().where + ": " + r.error().reason;
}

TEST(Shard, AnExplicitPartIgnoresTheEnvironment) {
  const auto s = parse_shard("2/5", env_of({{"SLURM_ARRAY_TASK_ID", "4"}}));
  ASSERT_TRUE(s.has_value());
  EXPECT_EQ(s->index, 2u);
  EXPECT_EQ(s->count, 5u);
}

TEST(Shard, AutoTakesThePartFromEachArrayRunnersVariable) {
  for (const char* name : kShardIndexVariables) {
    const auto s = parse_shard("auto/4", env_of({{name, "3"}}));
    ASSERT_TRUE(s.has_value()) << name << ": " << s.error().reason;
    EXPECT_EQ(s->index, 3u) << name;
    EXPECT_EQ(s->count, 4u) << name;
  }
  // Slurm's own count agrees: fine; an empty variable counts as not set.
  const auto slurm = parse_shard("auto/4", env_of({{"SLURM_ARRAY_TASK_ID", "0"},
                                                   {"SLURM_ARRAY_TASK_COUNT", "4"},
                                                   {"JOB_COMPLETION_INDEX", ""}}));
  ASSERT_TRUE(slurm.has_value()) << slurm.error().reason;
  EXPECT_EQ(slurm->index, 0u);
}

TEST(Shard, AutoRefusesWhatWouldRenderTheWrongPartNamingTheVariable) {
  EXPECT_THAT(error_of("auto/4", env_of({})), HasSubstr("none is set"));
  EXPECT_THAT(error_of("auto/4", env_of({})), HasSubstr("SLURM_ARRAY_TASK_ID"));
  EXPECT_THAT(error_of("auto/4", env_of({{"SLURM_ARRAY_TASK_ID", "4"}})),
              HasSubstr("SLURM_ARRAY_TASK_ID=4 is not one of the 4 parts 0..3"));
  EXPECT_THAT(error_of("auto/4", env_of({{"JOB_COMPLETION_INDEX", "x1"}})),
              HasSubstr("JOB_COMPLETION_INDEX='x1' is not a part number"));
  EXPECT_THAT(
      error_of("auto/4", env_of({{"OMNICAP_SHARD_INDEX", "1"}, {"SLURM_ARRAY_TASK_ID", "2"}})),
      HasSubstr("OMNICAP_SHARD_INDEX=1 and SLURM_ARRAY_TASK_ID=2 disagree"));
  // An array of 8 tasks cutting the take in 4: half the tasks would render nothing, the other
  // half parts twice.
  EXPECT_THAT(
      error_of("auto/4", env_of({{"SLURM_ARRAY_TASK_ID", "1"}, {"SLURM_ARRAY_TASK_COUNT", "8"}})),
      HasSubstr("SLURM_ARRAY_TASK_COUNT=8"));
  EXPECT_THAT(error_of("auto/0", env_of({{"SLURM_ARRAY_TASK_ID", "0"}})),
              HasSubstr("--shard auto/0"));
  EXPECT_THAT(error_of("auto", env_of({{"SLURM_ARRAY_TASK_ID", "0"}})), HasSubstr("auto/N"));
  EXPECT_THAT(error_of("3/2", env_of({})), HasSubstr("part 3 of 2 does not exist"));
}

}  // namespace
}  // namespace omnicap::render
