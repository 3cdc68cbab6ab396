// The omnicap-gv-emulator processes of the aravis tests (fake_camera.h, EmulatedCamera).

#include <signal.h>
#include <sys/wait.h>

#include <string>
#include <utility>
#include <vector>

#include "fake_camera.h"

namespace omnicap::test {

EmulatedCamera::EmulatedCamera(std::string address, std::string serial,
                               std::vector<std::string> options)
    : address_(std::move(address)), serial_(std::move(serial)) {
  std::vector<std::string> args = {OMNICAP_GV_EMULATOR_PATH, "--interface", address_, "--serial",
                                   serial_};
  args.insert(args.end(), options.begin(), options.end());
  pid_ = spawn_camera(std::move(args));
  wait_until_gvcp_bound(address_);
}

EmulatedCamera::~EmulatedCamera() {
  if (pid_ <= 0) return;
  ::kill(pid_, SIGKILL);
  int status = 0;
  ::waitpid(pid_, &status, 0);
}

}  // namespace omnicap::test
