#include "gv_emulator/device_clock.h"

#include <cmath>
#include <cstdlib>

namespace omnicap::test::gv {

std::string_view to_string(PtpState state) {
  switch (state) {
    case PtpState::disabled:
      return "Disabled";
    case PtpState::listening:
      return "Listening";
    case PtpState::uncalibrated:
      return "Uncalibrated";
    case PtpState::slave:
      return "Slave";
  }
  return "Faulty";
}

std::optional<PtpBehaviour> parse_ptp_behaviour(std::string_view text) {
  if (text == "lock") return PtpBehaviour{PtpBehaviour::Kind::lock, 0};
  if (text == "never") return PtpBehaviour{PtpBehaviour::Kind::never, 0};
  constexpr std::string_view kLose = "lose-after:";
  if (text.substr(0, kLose.size()) != kLose) return std::nullopt;
  const std::string seconds(text.substr(kLose.size()));
  char* end = nullptr;
  const double s = std::strtod(seconds.c_str(), &end);
  if (seconds.empty() || end != seconds.c_str() + seconds.size() || !(s > 0) || !std::isfinite(s))
    return std::nullopt;
  return PtpBehaviour{PtpBehaviour::Kind::lose_after, s};
}

DeviceClock::DeviceClock(std::int64_t start_ns, std::int64_t offset_ns, double drift_ppm,
                         PtpBehaviour behaviour)
    : start_ns_(start_ns), offset_ns_(offset_ns), drift_(drift_ppm * 1e-6), behaviour_(behaviour) {}

double DeviceClock::drifted(double offset, std::int64_t from, std::int64_t t) const {
  return offset + drift_ * static_cast<double>(t - from);
}

// The offset, piecewise: free-running before PtpEnable (and for ever with `never`), listening
// (still drifting), the servo's exponential decay to the residual, and, lost, drifting again.
double DeviceClock::offset_at(std::int64_t t) const {
  if (!enabled_ || t < enabled_at_) return drifted(static_cast<double>(offset_ns_), start_ns_, t);
  const std::int64_t listened = enabled_at_ + kListeningNs;
  if (behaviour_.kind == PtpBehaviour::Kind::never || t < listened)
    return drifted(offset_when_enabled_, enabled_at_, t);
  const double o_u = drifted(offset_when_enabled_, enabled_at_, listened);
  const double residual = kResidualFraction * kLockedBelowNs;
  const auto servo = [&](std::int64_t at) {
    const double decayed =
        std::abs(o_u) * std::exp(-static_cast<double>(at - listened) / kServoTauNs);
    return std::copysign(std::abs(o_u) <= residual ? std::abs(o_u) : std::max(residual, decayed),
                         o_u);
  };
  if (behaviour_.kind == PtpBehaviour::Kind::lose_after) {
    const std::int64_t lost = slave_at() + static_cast<std::int64_t>(behaviour_.lose_after_s * 1e9);
    if (t >= lost) return drifted(servo(lost), lost, t);
  }
  return servo(t);
}

std::int64_t DeviceClock::slave_at() const {
  const std::int64_t listened = enabled_at_ + kListeningNs;
  const double o_u = std::abs(drifted(offset_when_enabled_, enabled_at_, listened));
  if (o_u < kLockedBelowNs - 1) return listened;
  // |o_u| e^(-dt/tau) = kLockedBelowNs - 1: what PtpOffsetFromMaster reports (whole
  // nanoseconds) is below kLockedBelowNs too.
  const double below = kLockedBelowNs - 1;
  return listened + static_cast<std::int64_t>(std::ceil(kServoTauNs * std::log(o_u / below))) + 1;
}

void DeviceClock::set_ptp_enabled(bool enabled, std::int64_t master_ns) {
  const double offset = offset_at(master_ns);
  // From now on the clock continues from where it is, free-running or steered.
  offset_ns_ = static_cast<std::int64_t>(std::llround(offset));
  start_ns_ = master_ns;
  enabled_ = enabled;
  enabled_at_ = master_ns;
  offset_when_enabled_ = offset;
}

std::int64_t DeviceClock::device_ns(std::int64_t master_ns) const {
  return master_ns + static_cast<std::int64_t>(std::llround(offset_at(master_ns)));
}

std::int64_t DeviceClock::offset_from_master_ns(std::int64_t master_ns) const {
  return static_cast<std::int64_t>(std::llround(offset_at(master_ns)));
}

PtpState DeviceClock::state(std::int64_t t) const {
  if (!enabled_) return PtpState::disabled;
  const std::int64_t listened = enabled_at_ + kListeningNs;
  if (behaviour_.kind == PtpBehaviour::Kind::never || t < listened) return PtpState::listening;
  const std::int64_t slave = slave_at();
  if (t < slave) return PtpState::uncalibrated;
  if (behaviour_.kind == PtpBehaviour::Kind::lose_after &&
      t >= slave + static_cast<std::int64_t>(behaviour_.lose_after_s * 1e9))
    return PtpState::listening;
  return PtpState::slave;
}

std::int64_t DeviceClock::master_ns_at(std::int64_t device_time, std::int64_t after) const {
  // device_ns(t) = t + offset(t), and the offset changes slowly (drift of ppm, a servo of a time
  // constant of 0.3 s): a fixed point from the offset at `after` converges in a few steps.
  std::int64_t t = device_time - offset_from_master_ns(after);
  for (int i = 0; i < 8; ++i) {
    const std::int64_t next = device_time - offset_from_master_ns(t);
    if (next == t) break;
    t = next;
  }
  return t;
}

}  // namespace omnicap::test::gv
