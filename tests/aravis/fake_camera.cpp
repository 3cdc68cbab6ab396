// The private network namespace and the fake camera processes of the aravis tests
// (fake_camera.h).

#include "fake_camera.h"

#include <fcntl.h>
#include <sched.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <set>
#include <thread>

#include "omnicap/drivers/aravis/aravis_driver.h"

namespace omnicap::test {
namespace {

/// Runs `argv` and waits; true when it exits 0.
bool run_quietly(std::vector<std::string> args) {
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  const pid_t pid = ::fork();
  if (pid < 0) return false;
  if (pid == 0) {
    const int null_fd = ::open("/dev/null", O_RDWR);
    ::dup2(null_fd, 1);
    ::dup2(null_fd, 2);
    ::execvp(argv[0], argv.data());
    ::_exit(127);
  }
  int status = 0;
  ::waitpid(pid, &status, 0);
  return WIFEXITED(status) && WEXITSTATUS(status) == 0;
}

struct PrivateNetwork {
  bool ready = false;
  std::string problem;

  PrivateNetwork() {
    // Before main(): no thread exists yet, so the whole process (and every child) moves.
    if (::unshare(CLONE_NEWNET) != 0) {
      problem = std::string("unshare(CLONE_NEWNET) failed (") + std::strerror(errno) +
                "): the aravis tests need root (or CAP_SYS_ADMIN) for a private network";
      return;
    }
    if (!run_quietly({"ip", "link", "set", "lo", "up"})) {
      problem = "'ip link set lo up' failed in the private network namespace";
      return;
    }
    for (int n = 1; n <= 16; ++n) {
      if (!run_quietly({"ip", "addr", "add", test_address(n) + "/8", "dev", "lo"})) {
        problem = "'ip addr add " + test_address(n) + "/8 dev lo' failed";
        return;
      }
    }
    ready = true;
  }
};

PrivateNetwork& network() {
  static PrivateNetwork net;
  return net;
}

// Enter the namespace at load time, before gtest (or anything else) starts a thread.
const bool g_entered = (network(), true);

}  // namespace

bool private_network_ready() {
  return g_entered && network().ready;
}

const std::string& private_network_problem() {
  return network().problem;
}

std::string test_address(int n) {
  return "127.0.0." + std::to_string(n + 1);
}

int spawn_camera(std::vector<std::string> args) {
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  const pid_t parent = ::getpid();
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::prctl(PR_SET_PDEATHSIG, SIGKILL);  // never outlive a crashed test
    if (::getppid() != parent) ::_exit(1);
    const int null_fd = ::open("/dev/null", O_RDWR);
    ::dup2(null_fd, 0);
    ::dup2(null_fd, 1);
    ::dup2(null_fd, 2);
    ::execvp(argv[0], argv.data());
    ::_exit(127);
  }
  return pid;
}

FakeCamera::FakeCamera(std::string address, std::string serial, int lost_per_thousand)
    : address_(std::move(address)),
      serial_(std::move(serial)),
      lost_per_thousand_(lost_per_thousand) {
  start();
}

FakeCamera::~FakeCamera() {
  kill();
}

void FakeCamera::start() {
  if (pid_ > 0) return;
  std::vector<std::string> args = {"arv-fake-gv-camera-0.8", "-i", address_, "-s", serial_};
  if (lost_per_thousand_ > 0) {
    args.push_back("-r");
    args.push_back(std::to_string(lost_per_thousand_));
  }
  pid_ = spawn_camera(std::move(args));
  wait_until_bound();
}

void FakeCamera::wait_until_bound() const {
  wait_until_gvcp_bound(address_);
}

void wait_until_gvcp_bound(const std::string& address) {
  // A camera binds its GVCP port (3956) at start-up; a discovery sent before that misses it and
  // costs a second. /proc/net/udp lists bound sockets as HEXADDR:HEXPORT, the address as the
  // network-order word printed in host order (127.0.0.2 -> 0200007F).
  unsigned a = 0, b = 0, c = 0, d = 0;
  if (std::sscanf(address.c_str(), "%u.%u.%u.%u", &a, &b, &c, &d) != 4) return;
  char wanted[32];
  std::snprintf(wanted, sizeof wanted, "%02X%02X%02X%02X:0F74", d, c, b, a);
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(3);
  while (std::chrono::steady_clock::now() < until) {
    std::ifstream udp("/proc/net/udp");
    std::string line;
    while (std::getline(udp, line)) {
      if (line.find(wanted) != std::string::npos) return;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
}

void FakeCamera::kill() {
  if (pid_ <= 0) return;
  ::kill(pid_, SIGKILL);
  int status = 0;
  ::waitpid(pid_, &status, 0);
  pid_ = -1;
}

bool wait_for_devices(drivers::aravis::AravisDriver& driver, const std::vector<std::string>& ids,
                      int timeout_ms) {
  const auto until = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
  while (std::chrono::steady_clock::now() < until) {
    auto devices = driver.refresh();
    if (devices) {
      std::set<std::string> found;
      for (const auto& d : *devices) found.insert(d.id);
      bool all = true;
      for (const std::string& id : ids) all = all && found.count(id) > 0;
      if (all) return true;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  return false;
}

}  // namespace omnicap::test
