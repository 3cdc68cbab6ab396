#pragma once
// Real Aravis fake cameras for the aravis tests: arv-fake-gv-camera-0.8 processes, each a GigE
// Vision camera on UDP at its own address, in a private network namespace.
//
// The namespace. Every test binary of this area moves itself into a new network namespace before
// main() (netns.cpp: unshare(CLONE_NEWNET), as root), brings its loopback up and gives it
// 127.0.0.2 .. 127.0.0.17 besides 127.0.0.1: ctest runs each test as its own process, so each
// test has a network of its own - no other test, program or camera on the machine sees its
// fakes or disturbs them, and 16 fakes each get their own address (a fake binds one address; two
// on one address do not both answer). Where unshare is refused (not root), the tests that need
// it skip, saying so.

#include <csignal>
#include <string>
#include <vector>

#include "omnicap/drivers/aravis/aravis_driver.h"

namespace omnicap::test {

/// Whether the process runs in its own network namespace with the test addresses up; when
/// not, why (for GTEST_SKIP).
bool private_network_ready();
const std::string& private_network_problem();

/// 127.0.0.(n+1): the n-th test address, n in 1..16 (n = 0 is 127.0.0.1).
std::string test_address(int n);

/// One arv-fake-gv-camera-0.8 process. Killed (SIGKILL) and reaped by the destructor; it also
/// dies with the test process (PR_SET_PDEATHSIG).
class FakeCamera {
 public:
  /// Starts a fake on `address` with `serial`; `lost_per_thousand` > 0 drops that share of its
  /// GVSP packets (the fake's -r option).
  FakeCamera(std::string address, std::string serial, int lost_per_thousand = 0);
  ~FakeCamera();
  FakeCamera(const FakeCamera&) = delete;
  FakeCamera& operator=(const FakeCamera&) = delete;

  /// Starts the process (again) and waits until its GVCP port is bound.
  void start();
  /// Kills the process at once (a camera whose power or cable went).
  void kill();

  [[nodiscard]] const std::string& address() const { return address_; }
  [[nodiscard]] const std::string& serial() const { return serial_; }
  /// Aravis' device id for it ("Aravis-Fake-" + serial).
  [[nodiscard]] std::string id() const { return "Aravis-Fake-" + serial_; }
  [[nodiscard]] bool running() const { return pid_ > 0; }
  [[nodiscard]] int pid() const { return pid_; }

 private:
  void wait_until_bound() const;
  std::string address_;
  std::string serial_;
  int lost_per_thousand_ = 0;
  int pid_ = -1;
};

/// Forks `args` (no shell: args[0] found on PATH) as a camera process that dies with this one,
/// its output to /dev/null; its pid.
int spawn_camera(std::vector<std::string> args);

/// Waits (at most 3 s) until a camera process has bound `address`:3956.
void wait_until_gvcp_bound(const std::string& address);

/// One omnicap-gv-emulator process (tests/support/gv_emulator/emulator.h): a GigE Vision camera of
/// our own with PTP, chunks and action commands. Killed (SIGKILL) and reaped by the destructor;
/// it also dies with the test process.
class EmulatedCamera {
 public:
  /// Starts one on `address` with `serial` and the emulator's further options (--fps 20,
  /// --chunks, --clock-offset-ms 3, ...), and waits until its GVCP port is bound.
  EmulatedCamera(std::string address, std::string serial, std::vector<std::string> options = {});
  ~EmulatedCamera();
  EmulatedCamera(const EmulatedCamera&) = delete;
  EmulatedCamera& operator=(const EmulatedCamera&) = delete;

  [[nodiscard]] const std::string& address() const { return address_; }
  /// Aravis' device id for it: vendor-model-serial.
  [[nodiscard]] std::string id() const { return "omnicap-GVEmulator-" + serial_; }

 private:
  std::string address_;
  std::string serial_;
  int pid_ = -1;
};

/// Waits until `driver`'s discovery lists every one of `ids` (starting a fake on an address that
/// does not exist exits 0 after an error message, so waiting for discovery is the only check);
/// the driver remembers what it found. False after `timeout_ms`.
bool wait_for_devices(drivers::aravis::AravisDriver& driver, const std::vector<std::string>& ids,
                      int timeout_ms = 8000);

}  // namespace omnicap::test
