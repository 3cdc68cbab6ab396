// systemd/omnicapd.service, as the build fills it in (its ExecStart the built omnicapd), checked
// by systemd-analyze verify. It exits 0 on some errors (DESIGN.md), so its output is read: a
// clean unit prints nothing about itself; and a broken copy shows the check would catch one.
// Its hardening scored by systemd-analyze security, and the unit run by a real systemd booted
// in a namespace of its own (boot_systemd.sh), as root.

#include <gtest/gtest.h>

#include <sys/stat.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "daemon_support.h"
#include "support/cli.h"

namespace omnicap::test {
namespace {

namespace fs = std::filesystem;

std::string verify(const fs::path& unit) {
  const auto r = run_process("/usr/bin/systemd-analyze", {"verify", unit.string()});
  return r.out + r.err;
}

std::string text_of(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

TEST(Systemd, UnitVerifiesWithoutAWord) {
  if (!fs::exists("/usr/bin/systemd-analyze")) GTEST_SKIP() << "no systemd-analyze";
  const std::string out = verify(OMNICAP_TEST_UNIT);
  EXPECT_EQ(out.find("omnicapd.service"), std::string::npos) << out;
  EXPECT_EQ(out, "") << out;

  // What the issue asks of the unit, as written.
  const std::string unit = text_of(OMNICAP_TEST_UNIT);
  for (const char* line :
       {"Type=notify\n", "Restart=on-failure\n", "ProtectSystem=strict\n", "NoNewPrivileges=yes\n",
        "User=omnicap\n", "SupplementaryGroups=video plugdev\n",
        "ReadWritePaths=/var/lib/omnicap/takes\n", "ExecReload=/bin/kill -HUP $MAINPID\n",
        "WatchdogSec="}) {
    EXPECT_NE(unit.find(line), std::string::npos) << line;
  }
  EXPECT_NE(unit.find(std::string("ExecStart=") + OMNICAP_DAEMON_PATH + " --config "),
            std::string::npos);
  // The preview's shared-memory channel lives in the host's /dev/shm, read by other users'
  // omnicap preview: nothing may give the service a /dev of its own or hide /dev/shm.
  for (const char* setting : {"PrivateDevices=yes", "InaccessiblePaths=", "TemporaryFileSystem="}) {
    EXPECT_EQ(unit.find(std::string("\n") + setting), std::string::npos) << setting;
  }
}

/// `systemd-analyze security --offline=yes`'s overall exposure of `unit` (0 safest .. 10), or -1
/// when its output has none.
double exposure(const fs::path& unit, std::string& out) {
  const auto r =
      run_process("/usr/bin/systemd-analyze", {"security", "--offline=yes", unit.string()});
  out = r.out + r.err;
  const std::string mark = "Overall exposure level for omnicapd.service: ";
  const std::size_t at = out.find(mark);
  return at == std::string::npos ? -1 : std::stod(out.substr(at + mark.size()));
}

TEST(Systemd, TheUnitIsHardened) {
  if (!fs::exists("/usr/bin/systemd-analyze")) GTEST_SKIP() << "no systemd-analyze";
  std::string out;
  const double score = exposure(OMNICAP_TEST_UNIT, out);
  EXPECT_GE(score, 0) << out;
  EXPECT_LE(score, 2.5) << out;
  const std::string unit = text_of(OMNICAP_TEST_UNIT);
  for (const char* line :
       {"CapabilityBoundingSet=\n", "SystemCallFilter=@system-service\n", "ProtectProc=invisible\n",
        "ProcSubset=pid\n", "PrivateUsers=yes\n", "RemoveIPC=yes\n", "UMask=0027\n",
        "RestrictRealtime=yes\n", "DevicePolicy=closed\n", "DeviceAllow=char-video4linux rw\n",
        "DeviceAllow=char-usb_device rw\n",
        "MemoryMax=", "Documentation=file:" OMNICAP_SOURCE_DIR "/docs/daemon.md\n"}) {
    EXPECT_NE(unit.find(std::string("\n") + line), std::string::npos) << line;
  }
  // ...and the score does measure it: without the capability and system-call limits it is worse.
  TempDir dir;
  std::string loose = unit;
  for (const char* line : {"CapabilityBoundingSet=\n", "SystemCallFilter=@system-service\n",
                           "PrivateUsers=yes\n", "DevicePolicy=closed\n"}) {
    loose.erase(loose.find(std::string("\n") + line) + 1, std::string(line).size());
  }
  std::string loose_out;
  EXPECT_GT(exposure(dir.write("omnicapd.service", loose), loose_out), score + 1) << loose_out;
}

TEST(Systemd, TheCheckCatchesABrokenUnit) {
  if (!fs::exists("/usr/bin/systemd-analyze")) GTEST_SKIP() << "no systemd-analyze";
  TempDir dir;
  std::string unit = text_of(OMNICAP_TEST_UNIT);
  unit.replace(unit.find("\nType=notify\n"), 13, "\nTyp=notify\nRestart=sometimes\n");
  const fs::path broken = dir.write("omnicapd.service", unit);
  const std::string out = verify(broken);
  EXPECT_NE(out.find("Unknown key 'Typ' in section [Service]"), std::string::npos) << out;
  EXPECT_NE(out.find("Failed to parse service restart specifier, ignoring: sometimes"),
            std::string::npos)
      << out;
}

/// A free TCP port on loopback now (for a config file, which cannot say "any").
int free_port() {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t len = sizeof(addr);
  ::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr));
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len);
  ::close(fd);
  return ntohs(addr.sin_port);
}

/// Every cgroup directory of the host's hierarchies now.
std::set<std::string> cgroups() {
  std::set<std::string> out;
  std::error_code ec;
  for (auto it = fs::recursive_directory_iterator("/sys/fs/cgroup", ec);
       !ec && it != fs::recursive_directory_iterator(); it.increment(ec)) {
    if (it->is_directory(ec) && !it->is_symlink(ec)) out.insert(it->path().string());
  }
  return out;
}

/// systemd booted by boot_systemd.sh in the background; the namespace is killed at the end, and
/// the cgroups its systemd made (system.slice, ...: the cgroup tree is the host's) are removed.
class BootedSystemd {
 public:
  BootedSystemd(const fs::path& dir, const fs::path& log) : cgroups_before_(cgroups()) {
    const std::string script = std::string(OMNICAP_SOURCE_DIR) + "/tests/daemon/boot_systemd.sh";
    pid_ = ::fork();
    if (pid_ == 0) {
      const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      ::dup2(fd, 1);
      ::dup2(fd, 2);
      ::execl("/bin/sh", "sh", script.c_str(), dir.c_str(), OMNICAP_TEST_UNIT, nullptr);
      ::_exit(127);
    }
  }
  ~BootedSystemd() {
    if (const int p = pid1(); p > 0) ::kill(p, SIGKILL);
    ::kill(pid_, SIGKILL);
    ::waitpid(pid_, nullptr, 0);
    // Deepest first; rmdir removes only an empty cgroup, and the killed processes may take a
    // moment to leave theirs.
    eventually(
        [&] {
          std::vector<std::string> made;
          for (const auto& c : cgroups()) {
            if (!cgroups_before_.count(c)) made.push_back(c);
          }
          std::sort(made.begin(), made.end(),
                    [](const std::string& a, const std::string& b) { return a.size() > b.size(); });
          for (const auto& c : made) ::rmdir(c.c_str());
          return made.empty();
        },
        std::chrono::seconds(5));
  }
  BootedSystemd(const BootedSystemd&) = delete;
  BootedSystemd& operator=(const BootedSystemd&) = delete;

  /// systemd's pid on the host: unshare's child.
  [[nodiscard]] int pid1() const {
    std::ifstream children("/proc/" + std::to_string(pid_) + "/task/" + std::to_string(pid_) +
                           "/children");
    int p = 0;
    children >> p;
    return p;
  }
  /// A command run inside the namespace (systemctl, journalctl, stat): its stdout.
  [[nodiscard]] ProcessResult inside(const std::vector<std::string>& command) const {
    std::vector<std::string> args = {"-t", std::to_string(pid1()), "-m", "-p"};
    args.insert(args.end(), command.begin(), command.end());
    return run_process("/usr/bin/nsenter", args);
  }

 private:
  std::set<std::string> cgroups_before_;
  pid_t pid_ = -1;
};

TEST(Systemd, TheHardenedUnitRunsUnderARealSystemd) {
  if (::geteuid() != 0) GTEST_SKIP() << "needs root: systemd boots in a namespace of its own";
  for (const char* tool : {"/lib/systemd/systemd", "/usr/bin/unshare", "/usr/bin/nsenter"}) {
    if (!fs::exists(tool)) GTEST_SKIP() << "no " << tool;
  }
  const auto ns = run_process("/usr/bin/unshare", {"--pid", "--fork", "--mount", "true"});
  if (ns.exit_code != 0) GTEST_SKIP() << "no pid and mount namespaces here: " << ns.err;
  using namespace std::chrono_literals;
  TempDir dir;
  fs::permissions(dir.path(), fs::perms::owner_all | fs::perms::group_read | fs::perms::group_exec |
                                  fs::perms::others_read | fs::perms::others_exec);
  small_rig_file(dir, 4, 48);
  const int port = free_port();
  const std::string config =
      "rig: rig.yaml\nsimulate: true\ncameras: {fps: 10}\n"
      "recording: {dir: /var/lib/omnicap/takes}\n"
      "drift: {enabled: false}\napi: {address: 127.0.0.1:" +
      std::to_string(port) + "}\n";
  dir.write("omnicapd.yaml", config);
  for (const char* f : {"omnicapd.yaml", "rig.yaml"})
    fs::permissions(dir.path() / f, fs::perms(0644));
  TempDir logs;
  const fs::path log = logs.path() / "systemd.log";
  BootedSystemd systemd(dir.path(), log);
  auto journal_of = [&] {
    return systemd.inside({"journalctl", "-u", "omnicapd", "-o", "json", "--no-pager"}).out;
  };
  ASSERT_TRUE(eventually(
      [&] {
        return systemd.inside({"systemctl", "is-active", "omnicapd"}).out == "active\n";
      },
      30s))
      << text_of(log) << systemd.inside({"systemctl", "status", "omnicapd", "--no-pager"}).out
      << journal_of();
  // Type=notify: active only once READY=1 came, with every camera streaming.
  EXPECT_EQ(http(port, "GET", "/status").json()["state"], "streaming");
  // The sandbox as the kernel holds it for the daemon.
  const std::string pid =
      systemd.inside({"systemctl", "show", "omnicapd", "-p", "MainPID", "--value"}).out;
  const std::string status =
      systemd.inside({"cat", "/proc/" + pid.substr(0, pid.size() - 1) + "/status"}).out;
  for (const char* line : {"CapBnd:\t0000000000000000\n", "CapEff:\t0000000000000000\n",
                           "NoNewPrivs:\t1\n", "Seccomp:\t2\n"}) {
    EXPECT_NE(status.find(line), std::string::npos) << line << status;
  }
  // A take, in the one writable directory, 0640 (UMask=0027), the user's.
  ASSERT_EQ(http(port, "POST", "/record/start", R"({"name":"t1"})").status, 200);
  std::this_thread::sleep_for(1s);
  ASSERT_EQ(http(port, "POST", "/record/stop", "{}").json()["failed"], false);
  EXPECT_EQ(systemd.inside({"stat", "-c", "%a %U", "/var/lib/omnicap/takes/t1/take.json"}).out,
            "640 omnicap\n");
  // /metrics' process metrics read /proc/self, which ProcSubset=pid leaves.
  const std::string metrics = http(port, "GET", "/metrics").body;
  for (const char* name : {"\nprocess_resident_memory_bytes ", "\nprocess_start_time_seconds ",
                           "\nprocess_open_fds ", "\nprocess_cpu_seconds_total "}) {
    EXPECT_NE(metrics.find(name), std::string::npos) << name;
  }
  // The journal has each line's priority from its <N> prefix, and the line without it: a reload
  // whose config changed the stream settings warns that they need a restart.
  std::string c2 = config;
  c2.replace(c2.find("fps: 10"), 7, "fps: 12");
  dir.write("omnicapd.yaml", c2);
  EXPECT_EQ(systemd.inside({"systemctl", "reload", "omnicapd"}).exit_code, 0);
  std::string journal;
  EXPECT_TRUE(eventually(
      [&] {
        journal = journal_of();
        return journal.find("needs a restart") != std::string::npos;
      },
      10s))
      << journal;
  bool info = false, warning = false;
  std::istringstream lines(journal);
  for (std::string l; std::getline(lines, l);) {
    const auto j = nlohmann::json::parse(l, nullptr, false);
    if (!j.is_object() || !j.contains("MESSAGE") || !j["MESSAGE"].is_string()) continue;
    const std::string m = j["MESSAGE"];
    EXPECT_NE(m.rfind("<", 0), 0u) << m;  // the prefix is taken, not shown
    EXPECT_EQ(m.find("[info]"), std::string::npos) << m;
    if (m.rfind("api: listening on", 0) == 0) info = j["PRIORITY"] == "6";
    if (m.find("needs a restart") != std::string::npos) warning = j["PRIORITY"] == "4";
  }
  EXPECT_TRUE(info) << journal;
  EXPECT_TRUE(warning) << journal;
  // A clean stop: exit 0, and the service's IPC objects (the preview segment) gone with it.
  EXPECT_EQ(systemd.inside({"systemctl", "stop", "omnicapd"}).exit_code, 0);
  EXPECT_EQ(systemd.inside({"systemctl", "show", "omnicapd", "-p", "Result", "--value"}).out,
            "success\n");
  EXPECT_FALSE(fs::exists("/dev/shm/omnicap-preview-" + std::to_string(port)));
}

}  // namespace
}  // namespace omnicap::test
