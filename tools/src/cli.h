#pragma once
// Shared pieces of the omnicap subcommands: exit codes and the error type that carries a
// user-facing message to main(), the only place that turns it into an exit code.

#include <stdexcept>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "omnicap/core/error.h"

namespace omnicap::cli {

/// Exit codes of every omnicap command (shared/spec/interfaces.md).
enum ExitCode : int {
  kExitOk = 0,
  kExitFailure = 1,   // something went wrong that is not the input's fault
  kExitBadInput = 2,  // bad arguments or a bad file: the message names which and why
};

/// Thrown by a subcommand for bad input; main() prints the message and exits with 2.
class BadInput : public std::runtime_error {
 public:
  explicit BadInput(const std::string& message) : std::runtime_error(message) {}
  explicit BadInput(const Error& error) : std::runtime_error(error.message()) {}
};

/// Thrown by a subcommand that could not do what was asked, for a reason its message names (a
/// disk that refused, a take that is not whole, a daemon that is not there): not bad input, and
/// not a bug. main() prints the message and exits with kExitFailure.
class CommandFailed : public std::runtime_error {
 public:
  explicit CommandFailed(const std::string& message) : std::runtime_error(message) {}
};

/// Thrown by a subcommand that has already said on stderr what went wrong (a view written with
/// columns missing, a file that could not be written): main() exits with kExitFailure and prints
/// nothing more.
class Failed : public std::runtime_error {
 public:
  Failed() : std::runtime_error("failed") {}
};

/// Thrown by a subcommand that stopped early on SIGINT or SIGTERM after finishing cleanly (and
/// saying so): main() exits with 128 + the signal's number, as a shell reports a killed process.
class Interrupted : public std::runtime_error {
 public:
  explicit Interrupted(int by) : std::runtime_error("interrupted"), signal(by) {}
  int signal;
};

/// The value of a Result, or BadInput with its error.
template <typename T>
T value_or_bad_input(Result<T> result) {
  if (!result) throw BadInput(result.error());
  if constexpr (!std::is_void_v<T>) return std::move(*result);
}

// Each adds its subcommands to the app; their callbacks run after parsing.
void add_rig_commands(CLI::App& app);
void add_analyze_commands(CLI::App& app);
void add_sim_commands(CLI::App& app);     // sim render | perturb (sim_commands.cpp)
void add_capture_command(CLI::App& app);  // capture (capture_command.cpp)
void add_render_command(CLI::App& app);   // render (render_command.cpp)
void add_ibr_command(CLI::App& app);      // ibr (ibr_command.cpp)
void add_record_command(CLI::App& app);   // record (record_command.cpp)
void add_take_commands(CLI::App& app);    // take info|verify|recover|export (take_command.cpp)
void add_video_commands(CLI::App& app);   // video merge|info (video_command.cpp)
void add_farm_commands(CLI::App& app);    // farm submit|status|resume (farm_command.cpp)
void add_cameras_command(CLI::App& app);  // cameras (cameras_command.cpp)
void add_preview_command(CLI::App& app);  // preview (preview_command.cpp)
// status | set | snapshot, to omnicapd (daemon_commands.cpp)
void add_daemon_commands(CLI::App& app);
void add_calibrate_commands(CLI::App& app);  // calibrate ... (calibrate_command.cpp)
// calibrate board | intrinsics (calibrate_intrinsics_command.cpp)
void add_calibrate_board(CLI::App& calibrate);
void add_calibrate_intrinsics(CLI::App& calibrate);
void add_calibrate_extrinsics(CLI::App& calibrate);  // (calibrate_extrinsics_command.cpp)
void add_record_control_commands(CLI::App& record);  // record start | stop, to omnicapd
void add_analyze_sampling(CLI::App& analyze);        // Huang Sec. 3 (analyze_huang.cpp)
// completion bash|zsh and man --out DIR, generated from the app's tree (cli_help.cpp)
void add_help_commands(CLI::App& app, const std::string& version);
/// A bad command line, reported: the unknown command or option named with a suggestion, or a
/// value that is not a number, else CLI11's message; then the subcommand's own --help. Returns
/// the exit code (kExitBadInput).
int report_parse_error(const CLI::App& app, int argc, char** argv, const CLI::ParseError& e);
void add_analyze_epipolar(CLI::App& analyze);  // Huang Theorem 2.1 (analyze_huang.cpp)
void add_schroers_commands(CLI::App& app, CLI::App& analyze);  // parallax, interp-error, project

/// The minimum-depth plot of analyze coverage (Schroers Fig. 6): depth vs number of cameras for
/// each field of view, on a ring of radius_m.
void write_coverage_plot(double radius_m, const std::vector<double>& hfovs_deg,
                         const std::string& path);

}  // namespace omnicap::cli
