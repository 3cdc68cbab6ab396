// omnicapd: the capture daemon. Runs a rig's cameras, records takes on request and serves the
// control API (docs/daemon.md); a systemd Type=notify service (systemd/omnicapd.service).
//
// The main thread owns the lifecycle: signals are blocked in every thread and taken here with
// sigtimedwait (no async handlers), so SIGTERM finalizes the take on this thread and SIGHUP
// reloads between two polls. Exit 0 after SIGTERM/SIGINT, 2 for a bad command line or config, 1
// when the cameras or the API cannot start.

#include <pthread.h>
#include <signal.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <future>
#include <iostream>
#include <memory>
#include <string>

#include <fmt/core.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>
#include <CLI/CLI.hpp>
#include <opencv2/core.hpp>

#include "omnicap/config/daemon_config.h"
#include "omnicap/daemon/api_server.h"
#include "omnicap/daemon/daemon.h"
#include "omnicap/daemon/journal.h"
#include "omnicap/daemon/notify.h"
#include "omnicap/daemon/status_json.h"
#include "omnicap/pipeline/mat_pool.h"
#include "omnicap/pipeline/preview_channel.h"

namespace {

using namespace omnicap;
using namespace std::chrono_literals;

constexpr int kExitOk = 0;
constexpr int kExitFailure = 1;
constexpr int kExitBadInput = 2;
/// How long a SIGTERM during start-up waits for the start to give up before leaving without it.
constexpr auto kStartGiveUp = std::chrono::milliseconds(500);

struct Args {
  std::string config;
  std::string rig;
  std::string record_dir;
  std::string api;
  bool api_given = false;  // --api '' is an error, not the default
  bool simulate = false;
  double fps = 0;
  std::string trigger;  // empty: the config's
  bool ptp = false;
  std::string log_level = "info";
};

void notify(const daemon::Notifier& n, const std::string& state) {
  if (auto ok = n.send(state); !ok) {
    // A missed watchdog ping is retried within a third of the interval: no need to shout.
    spdlog::log(state == "WATCHDOG=1" ? spdlog::level::debug : spdlog::level::warn,
                "sd_notify {}: {}", state.substr(0, state.find('\n')), ok.error().message());
  }
}

/// The config from the file or from --rig, with the command line's overrides.
Result<config::DaemonConfig> load_config(const Args& a) {
  config::DaemonConfig c;
  if (!a.config.empty()) {
    auto loaded = config::load_daemon_config_file(a.config);
    if (!loaded) return loaded;
    c = std::move(*loaded);
  }
  if (!a.rig.empty()) c.rig = a.rig;
  if (!a.record_dir.empty()) c.recording.dir = a.record_dir;
  if (a.simulate) c.simulate = true;
  if (a.fps > 0) c.cameras.fps = a.fps;
  if (!a.trigger.empty()) c.cameras.trigger = a.trigger;
  if (a.ptp) c.cameras.ptp = true;
  if (a.api_given) {
    auto address = config::parse_api_address(a.api, "--api");
    if (!address) return tl::unexpected(address.error());
    c.api.address = *address;
  }
  if (auto ok = config::check_daemon_config(c); !ok) {
    // A field the command line set is reported under its option; the rest under the config
    // file (its own checks ran located) or, started with --rig alone, by field.
    const std::string& where = ok.error().where;
    const auto field = [&](const char* name) { return where.rfind(name, 0) == 0; };
    std::string option;
    if (a.api_given && field("api.address")) option = "--api";
    if (!a.rig.empty() && field("rig")) option = "--rig";
    if (!a.record_dir.empty() && field("recording.dir")) option = "--record-dir";
    if (a.fps > 0 && field("cameras.fps")) option = "--fps";
    if (a.ptp && field("cameras.shared_clock")) option = "--ptp";
    if (!option.empty()) return fail(option + " (" + where + ")", ok.error().reason);
    return fail(a.config.empty() ? where : a.config + ": " + where, ok.error().reason);
  }
  return c;
}

std::string monotonic_usec() {
  timespec ts{};
  ::clock_gettime(CLOCK_MONOTONIC, &ts);
  return std::to_string(static_cast<long long>(ts.tv_sec) * 1000000 + ts.tv_nsec / 1000);
}

/// Segments of daemons that were killed (SIGKILL, a crash), on any port: removed now. A live
/// daemon's is kept (pipeline/preview_channel.h says how they are told apart).
void remove_stale_preview_channels() {
  for (const pipeline::StaleChannel& s : pipeline::remove_stale_preview_channels()) {
    if (s.error.empty()) {
      spdlog::info("preview: removed the stale shared-memory segment {} (writer pid {}): {}",
                   s.path, s.writer_pid, s.why);
    } else {
      spdlog::warn(
          "preview: cannot remove the stale shared-memory segment {} (writer pid {}, {}): "
          "{}",
          s.path, s.writer_pid, s.why, s.error);
    }
  }
}

/// SIGHUP: the config file read again, what can change now applied, the rest logged.
void reload_config(const Args& a, daemon::Daemon& d, daemon::ApiServer& api) {
  if (a.config.empty()) {
    spdlog::info("SIGHUP: no config file (started with --rig): nothing to reload");
  } else if (auto next = load_config(a); !next) {
    spdlog::error("SIGHUP: {}: keeping the running config", next.error().message());
  } else {
    const daemon::Daemon::Reload r = d.reload(*next);
    api.set_auth(next->api.token, next->api.loopback_without_token);
    for (const auto& s : r.applied) spdlog::info("SIGHUP: reloaded {}", s);
    for (const auto& s : r.errors) spdlog::error("SIGHUP: {}", s);
    for (const auto& s : r.needs_restart) spdlog::warn("SIGHUP: {} changed: needs a restart", s);
    if (r.applied.empty() && r.needs_restart.empty() && r.errors.empty()) {
      spdlog::info("SIGHUP: the config is unchanged");
    }
  }
}

/// SIGTERM, SIGINT: the take finalized, the cameras and the API stopped. Exit 0.
int shut_down(daemon::Daemon& d, daemon::ApiServer& api, std::future<Result<void>>& starting) {
  // stop() also ends a start still opening the cameras, between two sim cameras' renders.
  if (auto take = d.stop()) spdlog::info("take closed: {}", daemon::take_summary_json(take).dump());
  if (starting.valid() && starting.wait_for(kStartGiveUp) != std::future_status::ready) {
    // One camera's render can take seconds on a loaded machine. No take is open and no camera
    // streams yet: nothing is left to finalize, so the process ends without waiting for it
    // (_Exit: the start thread still uses the Daemon that exit() would destroy).
    api.stop();
    spdlog::info("stopped (the sim's images were still rendering: not waited for)");
    spdlog::default_logger()->flush();
    std::_Exit(kExitOk);
  }
  if (starting.valid()) (void)starting.get();
  api.stop();
  spdlog::info("stopped");
  return kExitOk;
}

int run(const Args& a) {
  auto cfg = load_config(a);
  if (!cfg) {
    std::cerr << "omnicapd: " << cfg.error().message() << "\n";
    return kExitBadInput;
  }
#if defined(__SANITIZE_THREAD__)
  // As in omnicap's main (tools/src/main.cpp): a TSan build runs OpenCV's loops on the calling
  // thread, since TSan cannot see oneTBB's hand-offs; what it checks is our own threads.
  cv::setNumThreads(0);
#endif
  auto made = daemon::Daemon::create(*cfg);
  if (!made) {
    std::cerr << "omnicapd: " << made.error().message() << "\n";
    return kExitBadInput;
  }
  daemon::Daemon& d = **made;
  daemon::Notifier notifier;
  if (auto n = daemon::Notifier::from_environment()) {
    notifier = std::move(*n);
  } else {
    spdlog::warn("{}: not notifying systemd", n.error().message());
  }
  auto api = daemon::ApiServer::create(d, cfg->api);
  if (!api) {
    std::cerr << "omnicapd: " << api.error().message() << "\n";
    return kExitFailure;
  }
  (*api)->start();
  const std::string url = fmt::format("http://{}:{}", cfg->api.address.host, (*api)->port());
  spdlog::info("api: listening on {}", url);
  remove_stale_preview_channels();
  // The preview's shared-memory channel is named by the API's port, so that daemons on other
  // ports (tests, two rigs) do not share one; /status says the name (preview.shm).
  if (auto ok = d.set_preview_channel(pipeline::preview_channel_name((*api)->port())); !ok) {
    std::cerr << "omnicapd: " << ok.error().message() << "\n";
    (*api)->stop();
    return kExitFailure;
  }
  notify(notifier, "STATUS=starting the cameras");
  // The cameras start on a thread of their own (seconds for the sim's images): meanwhile the
  // API answers (/status "starting", requests refused with 409) and SIGTERM is taken here.
  std::future<Result<void>> starting = std::async(std::launch::async, [&d] { return d.start(); });
  bool ready = false;
  bool reload_pending = false;  // a SIGHUP that came while the cameras started
  std::string ready_status;
  const auto reload = [&] {
    notify(notifier, "RELOADING=1\nMONOTONIC_USEC=" + monotonic_usec() + "\nSTATUS=reloading");
    reload_config(a, d, **api);
    notify(notifier, "READY=1\n" + ready_status);
  };

  sigset_t signals;
  sigemptyset(&signals);
  for (int s : {SIGTERM, SIGINT, SIGHUP}) sigaddset(&signals, s);
  // Feed the watchdog at least three times per interval; poll about once a second.
  auto tick = std::chrono::microseconds(500ms);
  if (notifier.watchdog()) tick = std::min(tick, *notifier.watchdog() / 3);
  auto last_poll = std::chrono::steady_clock::now();
  bool healthy = true;
  while (true) {
    // Short waits while starting: READY=1 follows the start closely.
    const auto wait = ready ? tick : std::min(tick, std::chrono::microseconds(50ms));
    timespec timeout{};
    timeout.tv_sec = static_cast<time_t>(wait.count() / 1000000);
    timeout.tv_nsec = static_cast<long>(wait.count() % 1000000) * 1000;
    const int sig = ::sigtimedwait(&signals, nullptr, &timeout);
    if (sig == SIGTERM || sig == SIGINT) {
      spdlog::info("{}: stopping{}", sig == SIGTERM ? "SIGTERM" : "SIGINT",
                   ready ? "" : " (while the cameras start)");
      break;
    }
    if (!ready && starting.wait_for(0s) == std::future_status::ready) {
      if (auto ok = starting.get(); !ok) {
        std::cerr << "omnicapd: cannot start the cameras: " << ok.error().message() << "\n";
        (*api)->stop();
        return kExitFailure;
      }
      ready = true;
      ready_status =
          fmt::format("STATUS=streaming {} cameras; API on {}", d.status().cameras.size(), url);
      notify(notifier, "READY=1\n" + ready_status);
    }
    if (sig == SIGHUP && !ready) {
      spdlog::info("SIGHUP: reloading once the cameras have started");
      reload_pending = true;
    }
    if (ready && (sig == SIGHUP || reload_pending)) {
      reload_pending = false;
      reload();
    }
    if (!ready) continue;
    const auto now = std::chrono::steady_clock::now();
    if (now - last_poll >= 1s) {
      last_poll = now;
      const bool was_healthy = healthy;
      healthy = d.poll();
      if (!healthy && was_healthy) {
        spdlog::error("unhealthy ({}): the watchdog is no longer fed",
                      daemon::to_string(d.state()));
      }
    }
    if (notifier.watchdog() && healthy) notify(notifier, "WATCHDOG=1");
  }
  notify(notifier, "STOPPING=1\nSTATUS=finalizing the take and stopping the cameras");
  return shut_down(d, **api, starting);
}

}  // namespace

int main(int argc, char** argv) {
  // Block the signals the main loop takes before any thread starts, so every thread inherits
  // the mask and they all arrive at sigtimedwait.
  sigset_t signals;
  sigemptyset(&signals);
  for (int s : {SIGTERM, SIGINT, SIGHUP}) sigaddset(&signals, s);
  ::pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  ::signal(SIGPIPE, SIG_IGN);  // a client that goes away mid-response is not our death
  // The preview renderer's images come from the Mat pool (pipeline/mat_pool.h): set after set,
  // the same sizes, taken from the heap once.
  omnicap::pipeline::install_mat_pool();

  CLI::App app{
      "omnicapd: the omnicap capture daemon. Runs the rig's cameras into the frame ring, records "
      "takes on request and serves the control API (docs/daemon.md). SIGTERM finalizes the take "
      "and exits 0; SIGHUP reloads the config file.",
      "omnicapd"};
  Args a;
  auto* config = app.add_option("--config", a.config, "Daemon config file (YAML, docs/daemon.md)");
  app.add_option("--rig", a.rig, "Rig file (instead of, or overriding, the config's)");
  app.add_option("--record-dir", a.record_dir, "Where takes go (default: ./takes)");
  auto* api = app.add_option("--api", a.api,
                             "API address HOST:PORT (default: 127.0.0.1:8741; port 0: any)");
  app.add_flag("--simulate", a.simulate, "Run every camera of the rig on the sim (a rehearsal)");
  app.add_option("--fps", a.fps, "Frame rate (overrides cameras.fps)")
      ->check(CLI::Range(0.01, 1000.0));
  app.add_option("--trigger", a.trigger,
                 "Trigger mode (overrides cameras.trigger): free-running, software, hardware, or "
                 "action (scheduled GigE Vision action commands on the PTP clock, with --ptp)")
      ->check(CLI::IsMember({"free-running", "software", "hardware", "action"}));
  app.add_flag("--ptp", a.ptp,
               "Enable PTP on the Aravis cameras (sets cameras.ptp); the rig is one clock once "
               "every camera is locked");
  app.add_option("--log-level", a.log_level, "How much to log on stderr")
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error", "critical", "off"}))
      ->capture_default_str();
  app.set_version_flag("--version", std::string("omnicapd ") + OMNICAP_VERSION);
  try {
    app.parse(argc, argv);
    a.api_given = api->count() > 0;
    if (config->count() == 0 && a.rig.empty()) {
      throw CLI::RequiredError("--config or --rig");
    }
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::cerr << "omnicapd: " << e.what() << "\nRun `omnicapd --help` for usage.\n";
    return kExitBadInput;
  }
  auto logger = daemon::make_stderr_logger("omnicapd");  // <N> priorities under journald
  logger->set_level(spdlog::level::from_str(a.log_level));
  spdlog::set_default_logger(logger);
  try {
    return run(a);
  } catch (const std::exception& e) {
    std::cerr << "omnicapd: internal error: " << e.what() << "\n";
    return kExitFailure;
  }
}
