// omnicap calibrate board | intrinsics | extrinsics (issue 26): the `calibrate` command and its
// subcommands, each in a file of its own.

#include "cli.h"

namespace omnicap::cli {

void add_calibrate_commands(CLI::App& app) {
  auto* calibrate = app.add_subcommand(
      "calibrate",
      "Calibrate a rig: lens intrinsics from a board, the ring's poses from the scene");
  calibrate->require_subcommand(1);
  add_calibrate_extrinsics(*calibrate);
}

}  // namespace omnicap::cli
