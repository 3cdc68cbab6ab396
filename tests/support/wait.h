#pragma once
// wait_until: polls a condition until it holds or a deadline passes, for tests that must wait for
// something another thread (or process) does. The deadline is generous (a loaded machine, a TSan
// build), so a test on an idle machine goes on as soon as the condition holds; one that never
// holds fails the test, which should say what it saw: ASSERT_TRUE(wait_until(...)) << seen.

#include <chrono>
#include <thread>

namespace omnicap::test {

inline constexpr std::chrono::milliseconds kWaitDeadline = std::chrono::seconds(30);

/// True as soon as `done()` holds; false if it still does not after `timeout`.
template <typename Done>
bool wait_until(Done done, std::chrono::milliseconds timeout = kWaitDeadline,
                std::chrono::microseconds poll = std::chrono::milliseconds(5)) {
  const auto until = std::chrono::steady_clock::now() + timeout;
  while (!done()) {
    if (std::chrono::steady_clock::now() >= until) return done();
    std::this_thread::sleep_for(poll);
  }
  return true;
}

}  // namespace omnicap::test
