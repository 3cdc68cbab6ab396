// The daemon's state table (state.h).

#include "omnicap/daemon/state.h"

#include <string>

namespace omnicap::daemon {
namespace {

using S = DaemonState;
using E = DaemonEvent;

/// What the refusal says to do instead, per state.
std::string hint(DaemonState s, DaemonEvent e) {
  switch (s) {
    case S::idle:
      return "start the cameras first";
    case S::starting:
      return "wait until the cameras stream";
    case S::streaming:
      return e == E::record_stop ? "nothing is being recorded" : "the cameras already stream";
    case S::recording:
      return e == E::record ? "stop the take first" : "the cameras already stream";
    case S::stopping:
      return "the daemon is shutting down";
    case S::fault:
      return "see the fault in the status; stop or restart the daemon";
  }
  return "";
}

std::string asked(DaemonEvent e) {
  switch (e) {
    case E::start:
      return "cannot start the cameras";
    case E::started:
      return "cannot report the cameras started";
    case E::record:
      return "cannot start recording";
    case E::record_stop:
      return "cannot stop recording";
    case E::stop:
      return "cannot stop";
    case E::stopped:
      return "cannot report the daemon stopped";
    case E::fault:
      return "cannot report a fault";
  }
  return "cannot";
}

}  // namespace

std::string_view to_string(DaemonState state) {
  switch (state) {
    case S::idle:
      return "idle";
    case S::starting:
      return "starting";
    case S::streaming:
      return "streaming";
    case S::recording:
      return "recording";
    case S::stopping:
      return "stopping";
    case S::fault:
      return "fault";
  }
  return "?";
}

std::string_view to_string(DaemonEvent event) {
  switch (event) {
    case E::start:
      return "start";
    case E::started:
      return "started";
    case E::record:
      return "record";
    case E::record_stop:
      return "record-stop";
    case E::stop:
      return "stop";
    case E::stopped:
      return "stopped";
    case E::fault:
      return "fault";
  }
  return "?";
}

Result<DaemonState> next_daemon_state(DaemonState s, DaemonEvent e) {
  switch (e) {
    case E::start:
      if (s == S::idle || s == S::fault) return S::starting;
      break;
    case E::started:
      if (s == S::starting) return S::streaming;
      break;
    case E::record:
      if (s == S::streaming) return S::recording;
      break;
    case E::record_stop:
      if (s == S::recording) return S::streaming;
      break;
    case E::stop:
      if (s != S::idle && s != S::stopping) return S::stopping;
      break;
    case E::stopped:
      if (s == S::stopping) return S::idle;
      break;
    case E::fault:
      if (s != S::idle) return S::fault;
      break;
  }
  return fail("daemon",
              asked(e) + ": the daemon is " + std::string(to_string(s)) + "; " + hint(s, e));
}

}  // namespace omnicap::daemon
