// The daemon's lifecycle state machine (daemon/state.h), pair by pair: every legal transition
// goes where the table says, every other pair is refused with a reason that names the request
// and the state.

#include <gtest/gtest.h>

#include <map>
#include <string>
#include <utility>

#include "omnicap/daemon/daemon.h"
#include "omnicap/daemon/state.h"

namespace omnicap::daemon {
namespace {

using S = DaemonState;
using E = DaemonEvent;

// The table of state.h, written out again here: a change to either must change both.
const std::map<std::pair<S, E>, S> kLegal = {
    {{S::idle, E::start}, S::starting},        {{S::starting, E::started}, S::streaming},
    {{S::starting, E::stop}, S::stopping},     {{S::starting, E::fault}, S::fault},
    {{S::streaming, E::record}, S::recording}, {{S::streaming, E::stop}, S::stopping},
    {{S::streaming, E::fault}, S::fault},      {{S::recording, E::record_stop}, S::streaming},
    {{S::recording, E::stop}, S::stopping},    {{S::recording, E::fault}, S::fault},
    {{S::stopping, E::stopped}, S::idle},      {{S::stopping, E::fault}, S::fault},
    {{S::fault, E::start}, S::starting},       {{S::fault, E::stop}, S::stopping},
    {{S::fault, E::fault}, S::fault},
};

TEST(DaemonState, EveryPairOfTheTable) {
  int legal = 0;
  int refused = 0;
  for (S s : kAllDaemonStates) {
    for (E e : kAllDaemonEvents) {
      const auto next = next_daemon_state(s, e);
      const auto it = kLegal.find({s, e});
      if (it != kLegal.end()) {
        ASSERT_TRUE(next) << to_string(s) << " + " << to_string(e) << ": "
                          << next.error().message();
        EXPECT_EQ(*next, it->second) << to_string(s) << " + " << to_string(e);
        ++legal;
      } else {
        ASSERT_FALSE(next) << to_string(s) << " + " << to_string(e) << " -> " << to_string(*next);
        // The reason says what was asked and in which state.
        EXPECT_NE(next.error().reason.find("cannot"), std::string::npos) << next.error().reason;
        EXPECT_NE(next.error().reason.find("the daemon is " + std::string(to_string(s))),
                  std::string::npos)
            << next.error().reason;
        ++refused;
      }
    }
  }
  EXPECT_EQ(legal, static_cast<int>(kLegal.size()));
  EXPECT_EQ(legal + refused, 6 * 7);
}

TEST(DaemonState, RefusalsSayWhatToDo) {
  EXPECT_EQ(next_daemon_state(S::recording, E::record).error().reason,
            "cannot start recording: the daemon is recording; stop the take first");
  EXPECT_EQ(next_daemon_state(S::streaming, E::record_stop).error().reason,
            "cannot stop recording: the daemon is streaming; nothing is being recorded");
  EXPECT_EQ(next_daemon_state(S::starting, E::record).error().reason,
            "cannot start recording: the daemon is starting; wait until the cameras stream");
  EXPECT_EQ(next_daemon_state(S::idle, E::record).error().reason,
            "cannot start recording: the daemon is idle; start the cameras first");
}

TEST(DaemonState, NamesOfStatesAndEvents) {
  EXPECT_EQ(to_string(S::recording), "recording");
  EXPECT_EQ(to_string(S::fault), "fault");
  EXPECT_EQ(to_string(E::record_stop), "record-stop");
}

TEST(TakeName, OnlyLettersDigitsUnderscoreDash) {
  for (const char* good : {"t1", "take_01-b", "A", "x-"})
    EXPECT_TRUE(valid_take_name(good)) << good;
  for (const char* bad : {"", "../x", "..", ".", "a/b", "/abs", "a b", "t\n", "é", "a.b", "~"}) {
    EXPECT_FALSE(valid_take_name(bad)) << bad;
  }
  EXPECT_TRUE(valid_take_name(std::string(128, 'a')));
  EXPECT_FALSE(valid_take_name(std::string(129, 'a')));
}

}  // namespace
}  // namespace omnicap::daemon
