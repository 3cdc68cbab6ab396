// omnicap calibrate board | intrinsics | extrinsics (issue 26): the `calibrate` command. The
// subcommands live in their own files: board and intrinsics in calibrate_intrinsics_command.cpp,
// extrinsics in calibrate_extrinsics_command.cpp.

#include "cli.h"

namespace omnicap::cli {

void add_calibrate_commands(CLI::App& app) {
  CLI::App* calibrate = app.add_subcommand(
      "calibrate",
      "Calibrate a real rig: print a board, each camera's lens from board views, the ring's poses "
      "from the scene");
  calibrate->require_subcommand(1);
  add_calibrate_board(*calibrate);
  add_calibrate_intrinsics(*calibrate);
  add_calibrate_extrinsics(*calibrate);
}

}  // namespace omnicap::cli
