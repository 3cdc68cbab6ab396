// systemd/omnicapd.service, as the build fills it in (its ExecStart the built omnicapd), checked
// by systemd-analyze verify. It exits 0 on some errors (DESIGN.md), so its output is read: a
// clean unit prints nothing about itself; and a broken copy shows the check would catch one.

#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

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

}  // namespace
}  // namespace omnicap::test
