// The emulated camera's clock (tests/support/gv_emulator/device_clock.h): free-running offset and
// drift, PtpEnable through Listening and Uncalibrated to Slave within a microsecond, a port that
// never locks, one that loses its lock, and the inverse that schedules an action on the device's
// time line.

#include <cmath>
#include <cstdint>
#include <vector>

#include <gtest/gtest.h>

#include "gv_emulator/device_clock.h"

namespace omnicap::test::gv {
namespace {

constexpr std::int64_t kSecond = 1'000'000'000;
constexpr std::int64_t kStart = 1'766'000'000 * kSecond;  // a PTP time of 2025

TEST(DeviceClock, FreeRunningItKeepsItsOffsetAndDrifts) {
  const DeviceClock clock(kStart, 3'000'000, 50, {});
  EXPECT_EQ(clock.device_ns(kStart), kStart + 3'000'000);
  // 10 s at 50 ppm: 500 us more.
  EXPECT_EQ(clock.device_ns(kStart + 10 * kSecond), kStart + 10 * kSecond + 3'500'000);
  EXPECT_EQ(clock.state(kStart + 10 * kSecond), PtpState::disabled);
  EXPECT_EQ(to_string(clock.state(kStart)), "Disabled");
}

TEST(DeviceClock, PtpEnabledItListensThenLocksBelowAMicrosecond) {
  DeviceClock clock(kStart, -7'000'000, -50, {});
  const std::int64_t on = kStart + kSecond;
  clock.set_ptp_enabled(true, on);
  EXPECT_EQ(clock.state(on), PtpState::listening);
  EXPECT_EQ(clock.state(on + kListeningNs - 1), PtpState::listening);
  EXPECT_EQ(clock.state(on + kListeningNs), PtpState::uncalibrated);
  // When listening ends the offset is 7 ms and 75 us (1.5 s at -50 ppm); ln(7.075 ms / 1 us)
  // time constants later (about 2.7 s) it reads below 1 us (999 ns and less).
  const std::int64_t locked =
      on + kListeningNs + static_cast<std::int64_t>(kServoTauNs * std::log(7.075e6 / 999)) + 2;
  EXPECT_EQ(clock.state(locked - 1'000'000), PtpState::uncalibrated);
  EXPECT_EQ(clock.state(locked), PtpState::slave);
  for (std::int64_t t = locked; t < locked + 60 * kSecond; t += kSecond / 3) {
    ASSERT_EQ(clock.state(t), PtpState::slave);
    ASSERT_LT(std::abs(clock.offset_from_master_ns(t)), kLockedBelowNs) << t - locked;
  }
  // The offset only shrinks on the way (no jump back).
  std::int64_t last = std::abs(clock.offset_from_master_ns(on + kListeningNs));
  for (std::int64_t t = on + kListeningNs; t < locked; t += 10'000'000) {
    const std::int64_t now = std::abs(clock.offset_from_master_ns(t));
    ASSERT_LE(now, last);
    last = now;
  }
}

TEST(DeviceClock, SixteenClocksSpreadByMillisecondsAgreeWithinMicrosecondsOnceLocked) {
  std::vector<DeviceClock> clocks;
  for (int i = 0; i < 16; ++i) {
    clocks.emplace_back(kStart, (i - 8) * 1'300'000, (i % 2 == 0 ? 50.0 : -50.0), PtpBehaviour{});
    clocks.back().set_ptp_enabled(true, kStart);
  }
  const std::int64_t t = kStart + 10 * kSecond;
  std::int64_t lo = clocks[0].device_ns(t), hi = lo;
  for (const DeviceClock& c : clocks) {
    EXPECT_EQ(c.state(t), PtpState::slave);
    lo = std::min(lo, c.device_ns(t));
    hi = std::max(hi, c.device_ns(t));
  }
  EXPECT_LT(hi - lo, 2 * kLockedBelowNs);
  // Free-running, the same clocks are milliseconds apart.
  const DeviceClock a(kStart, -8 * 1'300'000, 50, {}), b(kStart, 7 * 1'300'000, -50, {});
  EXPECT_EQ(b.device_ns(t) - a.device_ns(t), 18'500'000);  // 19.5 ms less 10 s at 100 ppm
}

TEST(DeviceClock, APortThatNeverLocksListensAndDrifts) {
  DeviceClock clock(kStart, 2'000'000, 20, *parse_ptp_behaviour("never"));
  clock.set_ptp_enabled(true, kStart);
  const std::int64_t t = kStart + 100 * kSecond;
  EXPECT_EQ(clock.state(t), PtpState::listening);
  EXPECT_EQ(clock.offset_from_master_ns(t), 2'000'000 + 2'000'000);  // 100 s at 20 ppm
}

TEST(DeviceClock, APortThatLosesItsLockDriftsAgainUntilEnabledAgain) {
  DeviceClock clock(kStart, 1'000'000, 50, *parse_ptp_behaviour("lose-after:2"));
  clock.set_ptp_enabled(true, kStart);
  std::int64_t slave = kStart;
  while (clock.state(slave) != PtpState::slave) slave += 1'000'000;
  EXPECT_EQ(clock.state(slave + 2 * kSecond - 1'000'000), PtpState::slave);
  EXPECT_EQ(clock.state(slave + 2 * kSecond + 1'000'000), PtpState::listening);
  const std::int64_t lost = slave + 2 * kSecond + 2'000'000;
  // 10 s later it has drifted 500 us from the sub-microsecond offset it had.
  EXPECT_NEAR(static_cast<double>(clock.offset_from_master_ns(lost + 10 * kSecond)), 500'000.0,
              2'000.0);
  EXPECT_EQ(clock.state(lost + 100 * kSecond), PtpState::listening);
  // Enabled again, it locks again (from 500 us: about 2.4 s), and loses it 2 s later.
  clock.set_ptp_enabled(false, lost + 10 * kSecond);
  clock.set_ptp_enabled(true, lost + 10 * kSecond);
  EXPECT_EQ(clock.state(lost + 13 * kSecond), PtpState::slave);
  EXPECT_EQ(clock.state(lost + 15 * kSecond), PtpState::listening);
}

TEST(DeviceClock, TheMasterTimeOfADeviceTimeIsItsInverseInEveryPhase) {
  DeviceClock clock(kStart, 5'000'000, -50, {});
  clock.set_ptp_enabled(true, kStart + kSecond);
  for (std::int64_t t : {kStart, kStart + kSecond + kListeningNs / 2, kStart + 2 * kSecond,
                         kStart + 3 * kSecond, kStart + 30 * kSecond}) {
    const std::int64_t d = clock.device_ns(t) + 12'345;
    const std::int64_t m = clock.master_ns_at(d, t);
    EXPECT_LE(std::abs(clock.device_ns(m) - d), 1) << "at master " << t - kStart;
  }
}

TEST(DeviceClock, PtpBehavioursParse) {
  EXPECT_EQ(parse_ptp_behaviour("lock")->kind, PtpBehaviour::Kind::lock);
  EXPECT_EQ(parse_ptp_behaviour("lose-after:1.5")->lose_after_s, 1.5);
  EXPECT_FALSE(parse_ptp_behaviour("lose-after:"));
  EXPECT_FALSE(parse_ptp_behaviour("lose-after:-1"));
  EXPECT_FALSE(parse_ptp_behaviour("sometimes"));
}

}  // namespace
}  // namespace omnicap::test::gv
