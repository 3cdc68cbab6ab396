// The command line's own messages (an unknown command or option named with a suggestion, a
// value that is not a number, the subcommand's own --help), `take info` on a folder that is not
// a take, and the shell completions and man pages generated from the command tree, each run as
// a user runs it.

#include <filesystem>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "support/cli.h"

namespace omnicap {
namespace {

using test::omnicap;
using test::run_process;
using test::TempDir;
using ::testing::HasSubstr;
using ::testing::Not;
namespace fs = std::filesystem;

/// Runs omnicap with `args`, expects exit 2 and that stderr holds each of `texts`.
void expect_refused(const std::vector<std::string>& args, const std::vector<std::string>& texts) {
  const auto r = omnicap(args);
  EXPECT_EQ(r.exit_code, 2) << r.err;
  for (const auto& t : texts) EXPECT_THAT(r.err, HasSubstr(t)) << "args: " << args[0];
}

TEST(CliErrors, AnUnknownCommandIsNamedWithASuggestion) {
  expect_refused({"rgi", "check", "x.yaml"}, {"omnicap: unknown command 'rgi'; did you mean 'rig'?",
                                              "Run `omnicap --help` for usage."});
  expect_refused({"take", "inof", "x"}, {"omnicap take: unknown command 'inof'; did you mean "
                                         "'info'?",
                                         "Run `omnicap take --help` for usage."});
  // Nothing near: named, no suggestion.
  const auto far = omnicap({"zzzzzzzz"});
  EXPECT_EQ(far.exit_code, 2);
  EXPECT_THAT(far.err, HasSubstr("unknown command 'zzzzzzzz'"));
  EXPECT_THAT(far.err, Not(HasSubstr("did you mean")));
}

TEST(CliErrors, AnUnknownOptionIsNamedWithASuggestion) {
  expect_refused({"analyze", "coverage", "--camras", "12", "--radius-m", "0.3", "--hfov-deg", "90"},
                 {"omnicap analyze coverage: unknown option --camras; did you mean '--cameras'?",
                  "Run `omnicap analyze coverage --help` for usage."});
  expect_refused(
      {"take", "export", "t", "--out", "o", "--fvv1"},
      {"unknown option --fvv1; did you mean '--ffv1'?", "Run `omnicap take export --help`"});
}

TEST(CliErrors, AValueThatIsNotANumberSaysSo) {
  expect_refused(
      {"analyze", "coverage", "--cameras", "abc", "--radius-m", "0.3", "--hfov-deg", "90"},
      {"omnicap analyze coverage --cameras: 'abc' is not a number",
       "Run `omnicap analyze coverage --help`"});
  expect_refused({"analyze", "coverage", "--cameras", "12", "--radius-m=0.3m", "--hfov-deg", "90"},
                 {"--radius-m: '0.3m' is not a number"});
  // A number out of range keeps CLI11's words, and the pointer to the subcommand's help.
  expect_refused({"analyze", "coverage", "--cameras", "1", "--radius-m", "0.3", "--hfov-deg", "90"},
                 {"omnicap analyze coverage: --cameras: Value 1 not in range",
                  "Run `omnicap analyze coverage --help`"});
}

TEST(CliErrors, OtherErrorsPointAtTheSubcommandsHelp) {
  expect_refused({"take", "export", "t"}, {"omnicap take export: ", "--out is required",
                                           "Run `omnicap take export --help` for usage."});
}

TEST(CliErrors, TakeInfoOnAFolderThatIsNotATake) {
  TempDir dir;
  expect_refused(
      {"take", "info", dir.path().string()},
      {dir.path().string() + ": not a take: it has no take.json and no segments (seg-*.mcap)"});
  expect_refused({"take", "info", (dir.path() / "missing").string()}, {"not a take directory"});
}

TEST(CliCompletion, BashCompletesCommandsAndOptionsOfTheCommandTyped) {
  TempDir dir;
  const auto script = omnicap({"completion", "bash"});
  ASSERT_EQ(script.exit_code, 0) << script.err;
  const fs::path file = dir.write("omnicap.bash", script.out);
  // What bash's programmable completion would offer after each partial line.
  auto complete = [&](const std::string& words, int cword) {
    const auto r =
        run_process("/bin/bash", {"-c", "source '" + file.string() + "'; COMP_WORDS=(" + words +
                                            "); COMP_CWORD=" + std::to_string(cword) +
                                            "; _omnicap; printf '%s\\n' \"${COMPREPLY[@]}\""});
    EXPECT_EQ(r.exit_code, 0) << r.err;
    return r.out;
  };
  EXPECT_EQ(complete("omnicap ri", 1), "rig\n");
  EXPECT_THAT(complete("omnicap take ''", 2), HasSubstr("export\n"));
  EXPECT_EQ(complete("omnicap analyze coverage --cam", 3), "--cameras\n");
  EXPECT_EQ(complete("omnicap --log-level warn take export t --ff", 6), "--ffv1\n");
  EXPECT_EQ(complete("omnicap compl", 1), "completion\n");
  // A leaf command's positional: nothing from us (bash then completes file names).
  EXPECT_EQ(complete("omnicap rig check ''", 3), "\n");
}

TEST(CliCompletion, ZshScriptIsValidAndHoldsTheTree) {
  const auto script = omnicap({"completion", "zsh"});
  ASSERT_EQ(script.exit_code, 0) << script.err;
  EXPECT_EQ(script.out.rfind("#compdef omnicap\n", 0), 0u);
  for (const char* text : {"(\"omnicap take export\")", "--ffv1", "'export:", "--cameras"}) {
    EXPECT_THAT(script.out, HasSubstr(text));
  }
  ASSERT_TRUE(fs::exists("/usr/bin/zsh")) << "zsh not found (scripts/install-deps installs it)";
  TempDir dir;
  const fs::path file = dir.write("_omnicap", script.out);
  const auto check = run_process("/usr/bin/zsh", {"-n", file.string()});
  EXPECT_EQ(check.exit_code, 0) << check.err;
  expect_refused({"completion", "fish"}, {"fish not in {bash,zsh}"});
}

TEST(CliManPages, OnePerCommandThatManRenders) {
  TempDir dir;
  const auto r = omnicap({"man", "--out", dir.path().string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  for (const char* page : {"omnicap.1", "omnicap-take.1", "omnicap-take-export.1",
                           "omnicap-analyze-coverage.1", "omnicap-completion.1"}) {
    EXPECT_TRUE(fs::exists(dir.path() / page)) << page;
  }
  ASSERT_TRUE(fs::exists("/usr/bin/man"));
  const auto shown = run_process(
      "/bin/sh",
      {"-c", "MANWIDTH=100 man -l '" + (dir.path() / "omnicap-take-export.1").string() + "'"});
  ASSERT_EQ(shown.exit_code, 0) << shown.err;
  for (const char* text :
       {"omnicap-take-export - Frames as PNG", "SYNOPSIS", "omnicap take export", "--ffv1",
        "Per-camera FFV1 video in Matroska", "--out", "(required)", "omnicap-take(1)"}) {
    EXPECT_THAT(shown.out, HasSubstr(text));
  }
  // The build made them too, where the install takes them from.
  EXPECT_TRUE(fs::exists(fs::path(OMNICAP_CLI_PATH).parent_path().parent_path() / "generated" /
                         "man" / "omnicap-take-export.1"));
}

}  // namespace
}  // namespace omnicap
