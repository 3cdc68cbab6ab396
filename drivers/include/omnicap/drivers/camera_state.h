#pragma once
// The camera state machine every driver runs (libcamera's Camera states, DESIGN.md): which calls
// a camera in each state accepts, and the reason it refuses the others.
//
//   state \ action  open  configure   start      trigger    stop        close   lose          back
//   closed          open  -           -          -          -           -       -             -
//   open            -     configured  -          -          -           closed  -             -
//   configured      -     configured  streaming  -          -           closed  -             -
//   streaming       -     -           -          streaming  configured  closed  disconnected  -
//   disconnected    -     -           -          -          configured  closed  - streaming
//
// Every pair marked "-" is refused: next_state() returns an Error whose `where` is the camera's
// name and whose reason says what was asked, in which state, and what to do instead ("cannot
// start: camera is open, not configured; configure it first"). The table is tested pair by pair
// (tests/drivers/camera_state_test.cpp).

#include <atomic>
#include <cstdint>
#include <string>
#include <string_view>
#include <utility>

#include "omnicap/core/error.h"

namespace omnicap::drivers {

enum class CameraState : std::uint8_t {
  closed,        ///< not connected (the state after discovery and after close)
  open,          ///< connected, not configured
  configured,    ///< configured, not streaming
  streaming,     ///< the driver thread delivers frames
  disconnected,  ///< was streaming and lost the device; on_back() resumes streaming
};

/// Everything that moves a camera: the control calls and the two events of a lost connection.
enum class CameraAction : std::uint8_t {
  open,
  configure,
  start,
  trigger,
  stop,
  close,
  lose_connection,  ///< the driver saw the device go away (on_error with connection_lost)
  reconnect,        ///< the device answers again (on_back)
};

inline constexpr CameraState kAllCameraStates[] = {CameraState::closed, CameraState::open,
                                                   CameraState::configured, CameraState::streaming,
                                                   CameraState::disconnected};
inline constexpr CameraAction kAllCameraActions[] = {CameraAction::open,
                                                     CameraAction::configure,
                                                     CameraAction::start,
                                                     CameraAction::trigger,
                                                     CameraAction::stop,
                                                     CameraAction::close,
                                                     CameraAction::lose_connection,
                                                     CameraAction::reconnect};

/// Names for messages: "closed", ..., "lose-connection". Any thread.
[[nodiscard]] std::string_view to_string(CameraState state);
[[nodiscard]] std::string_view to_string(CameraAction action);

/// The state `action` leads to from `state`, or why it is refused (`where` = `camera`). A pure
/// function of its arguments; any thread.
[[nodiscard]] Result<CameraState> next_state(CameraState state, CameraAction action,
                                             std::string_view camera = {});

/// One camera's state, shared by its control thread and its driver threads: apply() is an atomic
/// compare-and-swap on the state, so a control call and a lost connection racing each other
/// both see a consistent state and exactly one of two conflicting transitions wins. Any thread.
class CameraStateMachine {
 public:
  /// `camera` names the camera in every refusal ("sim:cam03").
  explicit CameraStateMachine(std::string camera) : camera_(std::move(camera)) {}

  [[nodiscard]] CameraState state() const noexcept {
    return state_.load(std::memory_order_acquire);
  }
  [[nodiscard]] const std::string& camera() const noexcept { return camera_; }

  /// Whether `action` is allowed now, without changing anything.
  [[nodiscard]] Result<CameraState> check(CameraAction action) const {
    return next_state(state(), action, camera_);
  }

  /// Moves the camera by `action`; returns the new state, or why the current state refuses it
  /// (the state is then unchanged). A driver calls it when the action has succeeded on the
  /// device, or calls check() first and apply() after (then apply() can still lose a race to a
  /// lost connection, and says so).
  [[nodiscard]] Result<CameraState> apply(CameraAction action);

 private:
  std::string camera_;
  std::atomic<CameraState> state_{CameraState::closed};
};

}  // namespace omnicap::drivers
