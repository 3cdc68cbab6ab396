// omnicap calibrate: a real rig's calibration (issue 26). The subcommands live in their own
// files: board and intrinsics in calibrate_intrinsics_command.cpp.

#include "cli.h"

namespace omnicap::cli {

void add_calibrate_commands(CLI::App& app) {
  CLI::App* calibrate = app.add_subcommand(
      "calibrate", "Calibrate a real rig: print a board, each camera's lens from board views");
  calibrate->require_subcommand(1);
  add_calibrate_board(*calibrate);
  add_calibrate_intrinsics(*calibrate);
}

}  // namespace omnicap::cli
