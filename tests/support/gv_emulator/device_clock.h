#pragma once
// The clock of an emulated GigE Vision camera (issue 30): free-running with its own offset and
// drift until PTP is enabled, then steered to the master through the IEEE 1588 port states a
// camera reports in PtpStatus (SFNC 2.x, "PtpStatus": Listening, Uncalibrated, Slave), or told
// to stay unlocked, or to lose its lock after a while.
//
// Time is a pure function of the master's time (`master_ns`, the PTP time line: the host's
// CLOCK_REALTIME in the emulator, any number in tests), so the clock is deterministic: the same
// master time gives the same device time, state and offset, whichever thread asks.
//
// The model. Free-running, device time = master time + offset + drift * (time since the clock's
// start). After PtpEnable the port listens for the master's announce messages (kListeningNs),
// then, Uncalibrated, its servo removes the offset exponentially (time constant kServoTauNs),
// and reports Slave once the offset is below kLockedBelowNs, where it stays within that bound
// (the residual of a real servo's steering, a fixed fraction here). `never` stays Listening and
// free-running; `lose-after:S` falls back to Listening S seconds after reaching Slave, drifting
// again from where it was, and stays so until PtpEnable is written again (a camera cut off from
// the master, its cable to the grandmaster's switch pulled).

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

namespace omnicap::test::gv {

enum class PtpState { disabled, listening, uncalibrated, slave };
/// SFNC's PtpStatus entry names: "Disabled", "Listening", "Uncalibrated", "Slave".
[[nodiscard]] std::string_view to_string(PtpState state);

/// How the port behaves once PTP is enabled (--ptp lock | never | lose-after:SECONDS).
struct PtpBehaviour {
  enum class Kind { lock, never, lose_after };
  Kind kind = Kind::lock;
  double lose_after_s = 0;  ///< lose_after: seconds in Slave before the lock is lost
};
/// "lock", "never" or "lose-after:SECONDS" (SECONDS > 0); none when it is neither.
[[nodiscard]] std::optional<PtpBehaviour> parse_ptp_behaviour(std::string_view text);

inline constexpr std::int64_t kListeningNs = 500'000'000;  // announce interval and timeout
inline constexpr std::int64_t kServoTauNs = 300'000'000;   // the servo's time constant
inline constexpr std::int64_t kLockedBelowNs = 1'000;      // Slave: |offset| under 1 us
inline constexpr double kResidualFraction = 0.25;          // of kLockedBelowNs, once Slave

class DeviceClock {
 public:
  /// A clock that starts at master time `start_ns` offset by `offset_ns`, drifting `drift_ppm`.
  DeviceClock(std::int64_t start_ns, std::int64_t offset_ns, double drift_ppm,
              PtpBehaviour behaviour);

  /// PtpEnable written (true) or cleared (false) at master time `master_ns`.
  void set_ptp_enabled(bool enabled, std::int64_t master_ns);
  [[nodiscard]] bool ptp_enabled() const { return enabled_; }

  /// The device's time (ns) at master time `master_ns` (not before the last set_ptp_enabled).
  [[nodiscard]] std::int64_t device_ns(std::int64_t master_ns) const;
  /// The port's state then.
  [[nodiscard]] PtpState state(std::int64_t master_ns) const;
  /// device_ns - master_ns: what PtpOffsetFromMaster reports (while not Disabled).
  [[nodiscard]] std::int64_t offset_from_master_ns(std::int64_t master_ns) const;
  /// The master time at which the device's clock reads `device_ns` (for a scheduled action:
  /// when to act). Exact to a nanosecond within the model.
  [[nodiscard]] std::int64_t master_ns_at(std::int64_t device_ns,
                                          std::int64_t after_master_ns) const;

 private:
  /// The free-running offset at master time t, starting from `offset` at `from`.
  [[nodiscard]] double drifted(double offset, std::int64_t from, std::int64_t t) const;
  /// The offset (device - master) at master time t.
  [[nodiscard]] double offset_at(std::int64_t t) const;
  /// When an enabled port reaches Slave (lock), or would (never: not used).
  [[nodiscard]] std::int64_t slave_at() const;

  std::int64_t start_ns_;
  std::int64_t offset_ns_;
  double drift_;  // ppm / 1e6
  PtpBehaviour behaviour_;
  bool enabled_ = false;
  std::int64_t enabled_at_ = 0;
  double offset_when_enabled_ = 0;
};

}  // namespace omnicap::test::gv
