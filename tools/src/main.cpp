// omnicap: the command-line tool. Results go to stdout, logs to stderr.

#include <malloc.h>

#include <cstdio>
#include <exception>
#include <iostream>
#include <string>

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>
#include <CLI/CLI.hpp>
#include <opencv2/core.hpp>

#include "cli.h"
#include "omnicap/pipeline/mat_pool.h"

namespace {

void set_up_logging(const std::string& level) {
  auto logger = spdlog::stderr_color_mt("omnicap");
  logger->set_pattern("%^[%l]%$ %v");
  logger->set_level(spdlog::level::from_str(level));
  spdlog::set_default_logger(logger);
}

}  // namespace

int main(int argc, char** argv) {
  using namespace omnicap::cli;
  // Keep freed blocks (frames, flow pyramids) in the process: glibc returns large ones to the
  // OS by default, and the page faults of taking them back made DIS 2x slower and stopped two
  // threads from scaling (DESIGN.md).
  mallopt(M_MMAP_THRESHOLD, 32 << 20);
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
  // The renderers' images from the Mat pool (pipeline/mat_pool.h): taken from the heap once.
  omnicap::pipeline::install_mat_pool();
#if defined(__SANITIZE_THREAD__)
  // OpenCV runs its parallel loops on oneTBB, which is not built with ThreadSanitizer: TSan
  // cannot see TBB's hand-offs and reports them as races (tests/pipeline/opencv_threads.cpp does
  // the same for the tests). A TSan build of omnicap runs OpenCV on the calling thread alone, so
  // that what TSan checks is our own threads.
  cv::setNumThreads(0);
#endif
  CLI::App app{
      "omnicap: plan, check and drive an omnistereo camera rig.\n"
      "Run `omnicap COMMAND --help` for the options of each command. Results are printed on "
      "stdout, logs on stderr; exit code 0 is success, 2 is bad input (the message says which "
      "file, field or option and why), 1 is any other failure.",
      "omnicap"};
  app.set_version_flag("--version", std::string("omnicap ") + OMNICAP_VERSION);
  std::string log_level = "warn";
  app.add_option("--log-level", log_level, "How much to log on stderr")
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error", "critical", "off"}))
      ->capture_default_str();
  app.require_subcommand(1);
  app.fallthrough();  // --log-level may follow the subcommand too
  app.parse_complete_callback([&] { set_up_logging(log_level); });

  add_rig_commands(app);
  add_analyze_commands(app);
  add_sim_commands(app);
  add_capture_command(app);
  add_render_command(app);
  add_ibr_command(app);
  add_record_command(app);
  add_take_commands(app);
  add_video_commands(app);
  add_farm_commands(app);
  add_cameras_command(app);
  add_preview_command(app);
  add_daemon_commands(app);
  add_calibrate_commands(app);
  add_help_commands(app, OMNICAP_VERSION);

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    // CLI11's own exit codes differ per error kind; every bad command line is bad input here.
    return report_parse_error(app, argc, argv, e);
  } catch (const BadInput& e) {
    std::cerr << "omnicap: " << e.what() << "\n";
    return kExitBadInput;
  } catch (const Interrupted& e) {
    return 128 + e.signal;
  } catch (const Failed&) {
    return kExitFailure;
  } catch (const CommandFailed& e) {
    std::cerr << "omnicap: " << e.what() << "\n";
    return kExitFailure;
  } catch (const std::exception& e) {
    std::cerr << "omnicap: internal error: " << e.what() << "\n";
    return kExitFailure;
  }
  std::fflush(stdout);
  return kExitOk;
}
