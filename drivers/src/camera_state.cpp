#include "omnicap/drivers/camera_state.h"

#include <string>

namespace omnicap::drivers {

std::string_view to_string(CameraState state) {
  switch (state) {
    case CameraState::closed:
      return "closed";
    case CameraState::open:
      return "open";
    case CameraState::configured:
      return "configured";
    case CameraState::streaming:
      return "streaming";
    case CameraState::disconnected:
      return "disconnected";
  }
  return "?";
}

std::string_view to_string(CameraAction action) {
  switch (action) {
    case CameraAction::open:
      return "open";
    case CameraAction::configure:
      return "configure";
    case CameraAction::start:
      return "start";
    case CameraAction::trigger:
      return "trigger";
    case CameraAction::stop:
      return "stop";
    case CameraAction::close:
      return "close";
    case CameraAction::lose_connection:
      return "lose-connection";
    case CameraAction::reconnect:
      return "reconnect";
  }
  return "?";
}

namespace {

using S = CameraState;
using A = CameraAction;

/// The allowed transitions of the table in camera_state.h; S::closed as "refused" is never a
/// target of an allowed one except for close, which is handled first.
bool allowed(S s, A a, S& to) {
  if (a == A::close) {
    to = S::closed;
    return s != S::closed;
  }
  switch (s) {
    case S::closed:
      to = S::open;
      return a == A::open;
    case S::open:
      to = S::configured;
      return a == A::configure;
    case S::configured:
      if (a == A::configure) {
        to = S::configured;
        return true;
      }
      to = S::streaming;
      return a == A::start;
    case S::streaming:
      if (a == A::trigger) {
        to = S::streaming;
        return true;
      }
      if (a == A::stop) {
        to = S::configured;
        return true;
      }
      to = S::disconnected;
      return a == A::lose_connection;
    case S::disconnected:
      if (a == A::stop) {
        to = S::configured;
        return true;
      }
      to = S::streaming;
      return a == A::reconnect;
  }
  return false;
}

/// What to do instead, for a refused pair.
std::string advice(S s, A a) {
  if (s == S::closed) return a == A::close ? "it is already closed" : "open it first";
  switch (a) {
    case A::open:
      return "it is already open";
    case A::configure:
      return "stop it first";  // streaming or disconnected: the only states that refuse it
    case A::start:
      if (s == S::open) return "configure it first";
      return s == S::streaming ? "it is already streaming" : "stop it first";
    case A::trigger:
      return s == S::disconnected ? "wait until it is back" : "start it first";
    case A::stop:
      return "it is not streaming";
    case A::lose_connection:
      return s == S::disconnected ? "it is already disconnected"
                                  : "only a streaming camera can lose its connection";
    case A::reconnect:
      return "it was not disconnected";
    case A::close:
      break;
  }
  return "not allowed";
}

}  // namespace

Result<CameraState> next_state(CameraState state, CameraAction action, std::string_view camera) {
  CameraState to = state;
  if (allowed(state, action, to)) return to;
  return fail(std::string(camera), "cannot " + std::string(to_string(action)) + ": camera is " +
                                       std::string(to_string(state)) + "; " +
                                       advice(state, action));
}

Result<CameraState> CameraStateMachine::apply(CameraAction action) {
  CameraState from = state_.load(std::memory_order_acquire);
  for (;;) {
    Result<CameraState> to = next_state(from, action, camera_);
    if (!to) return to;
    if (state_.compare_exchange_weak(from, *to, std::memory_order_acq_rel,
                                     std::memory_order_acquire)) {
      return to;
    }
    // Another thread moved the camera meanwhile: judge the action again in its new state.
  }
}

}  // namespace omnicap::drivers
