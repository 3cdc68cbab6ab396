// omnicapd's log lines under journald: with $JOURNAL_STREAM naming its stderr, each line starts
// with an sd-daemon(3) priority (`<6>` info, `<4>` warning, ...); with the variable unset, or
// naming another file (inherited by a process whose stderr was redirected), they stay plain.

#include <gtest/gtest.h>

#include <fcntl.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <string>
#include <vector>

#include "daemon_support.h"

namespace omnicap::test {
namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;

/// Runs omnicapd with stderr into `log` and JOURNAL_STREAM as `stream(log)` says ("" unset)
/// until it has logged that the API listens, then SIGTERM; its log.
std::string run_daemon(const TempDir& dir, const fs::path& log,
                       const std::function<std::string(const fs::path&)>& stream) {
  const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  std::vector<std::string> env;
  for (char** e = environ; *e != nullptr; ++e) {
    const std::string v = *e;
    if (v.rfind("JOURNAL_STREAM=", 0) != 0 && v.rfind("NOTIFY_SOCKET=", 0) != 0) env.push_back(v);
  }
  const std::string value = stream(log);
  if (!value.empty()) env.push_back("JOURNAL_STREAM=" + value);
  std::vector<std::string> args = {
      daemon_path(), "--rig",        small_rig_file(dir, 4, 32),     "--api",
      "127.0.0.1:0", "--record-dir", (dir.path() / "takes").string()};
  std::vector<char*> argv, envp;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  for (auto& e : env) envp.push_back(e.data());
  envp.push_back(nullptr);
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::dup2(fd, 1);
    ::dup2(fd, 2);
    ::execve(daemon_path(), argv.data(), envp.data());
    ::_exit(127);
  }
  ::close(fd);
  auto text = [&] {
    std::ifstream in(log);
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
  };
  EXPECT_TRUE(
      eventually([&] { return text().find("api: listening on") != std::string::npos; }, 20s))
      << text();
  ::kill(pid, SIGTERM);
  int status = 0;
  ::waitpid(pid, &status, 0);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << text();
  return text();
}

std::string dev_ino(const fs::path& p) {
  struct stat st {};
  if (::stat(p.c_str(), &st) != 0) return "";
  return std::to_string(st.st_dev) + ":" + std::to_string(st.st_ino);
}

TEST(DaemonJournal, PrioritiesWhenStderrIsTheJournalStream) {
  TempDir dir;
  const std::string log = run_daemon(dir, dir.path() / "journal.log", dev_ino);
  EXPECT_NE(log.find("<6>api: listening on http://127.0.0.1:"), std::string::npos) << log;
  EXPECT_NE(log.find("\n<6>stopped\n"), std::string::npos) << log;
  std::istringstream lines(log);
  for (std::string l; std::getline(lines, l);) {
    EXPECT_TRUE(l.size() > 3 && l[0] == '<' && l[1] >= '0' && l[1] <= '7' && l[2] == '>') << l;
  }
  EXPECT_EQ(log.find("[info]"), std::string::npos) << log;
  EXPECT_EQ(log.find("\x1b["), std::string::npos) << log;  // no colour either
}

TEST(DaemonJournal, PlainWhenNotUnderJournald) {
  TempDir dir;
  for (const auto& stream : std::vector<std::function<std::string(const fs::path&)>>{
           [](const fs::path&) { return std::string(); },
           // Another file's device and inode: the variable was inherited, stderr redirected.
           [&](const fs::path&) { return dev_ino(dir.path()); },
           [](const fs::path&) { return std::string("garbage"); }}) {
    const std::string log = run_daemon(dir, dir.path() / "plain.log", stream);
    EXPECT_NE(log.find("[info] api: listening on http://127.0.0.1:"), std::string::npos) << log;
    EXPECT_EQ(log.find("<6>"), std::string::npos) << log;
  }
}

}  // namespace
}  // namespace omnicap::test
