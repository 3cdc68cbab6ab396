#pragma once
// The daemon's lifecycle state machine (DESIGN.md; like the cameras', camera_state.h): which
// request or event each state accepts, and the reason it refuses the others.
//
//   state \ event  start     started    record     record_stop  stop      stopped  fault
//   idle           starting  -          -          -            -         -        -
//   starting       -         streaming  -          -            stopping  -        fault
//   streaming      -         -          recording  -            stopping  -        fault
//   recording      -         -          -          streaming    stopping  -        fault
//   stopping       -         -          -          -            -         idle     fault
//   fault          starting  -          -          -            stopping  -        fault
//
// start, record, record_stop and stop are requests (the command line, the API, signals);
// started, stopped and fault are what the daemon itself reports. Every "-" is refused with an
// Error whose reason says what was asked, in which state, and what to do instead ("cannot start
// recording: the daemon is recording already (take 't1'); stop it first"). The table is tested
// pair by pair (tests/daemon/state_test.cpp).
//
// Threading: next_daemon_state() and to_string() are pure; any thread.

#include <cstdint>
#include <string_view>

#include "omnicap/core/error.h"

namespace omnicap::daemon {

enum class DaemonState : std::uint8_t {
  idle,       ///< no cameras open
  starting,   ///< opening and starting the cameras
  streaming,  ///< cameras stream into the ring; preview runs; nothing recorded
  recording,  ///< streaming, and the recorder writes a take
  stopping,   ///< finalizing the take and stopping the cameras
  fault,      ///< something failed (a camera did not start, the recorder lost its disks)
};

enum class DaemonEvent : std::uint8_t {
  start,        ///< open and start the cameras
  started,      ///< every camera streams
  record,       ///< start a take
  record_stop,  ///< end the take
  stop,         ///< stop everything (SIGTERM)
  stopped,      ///< everything stopped
  fault,        ///< a failure the daemon cannot go on from in its state
};

inline constexpr DaemonState kAllDaemonStates[] = {DaemonState::idle,      DaemonState::starting,
                                                   DaemonState::streaming, DaemonState::recording,
                                                   DaemonState::stopping,  DaemonState::fault};
inline constexpr DaemonEvent kAllDaemonEvents[] = {
    DaemonEvent::start, DaemonEvent::started, DaemonEvent::record, DaemonEvent::record_stop,
    DaemonEvent::stop,  DaemonEvent::stopped, DaemonEvent::fault};

/// "idle", ..., "fault"; "start", ..., "record-stop", .... Pure.
[[nodiscard]] std::string_view to_string(DaemonState state);
[[nodiscard]] std::string_view to_string(DaemonEvent event);

/// The state `event` leads to from `state`, or why it is refused there. Pure.
[[nodiscard]] Result<DaemonState> next_daemon_state(DaemonState state, DaemonEvent event);

}  // namespace omnicap::daemon
