// The rig's action-command trigger (AravisDriver::action_trigger, aravis_driver.h): one
// scheduled GigE Vision ACTION_CMD per set to every camera, on the PTP time line.
//
// The time line. The host need not run PTP itself: it reads the master's time from a locked
// camera (TimestampLatch) and carries it forward on its steady clock, reading it again every
// kRelatchNs so that the two clocks' drift (tens of ppm) never adds up. Only the moment a
// command is sent depends on that reading, never the time it carries: action k is at
// first + k * period on the cameras' clock, exactly.
//
// Each camera gets its own datagram (the scheduled time is in its own ticks, and a broadcast
// does not reach every network a rig is on); every one asks for an acknowledge (GigE Vision
// 2.x, "ACTION_ACK"), so that a camera that will not act (a wrong key, gone from the network)
// is named. A camera acknowledges a scheduled action when it receives it, so the wait for the
// acknowledges is short.

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>

#include "aravis_support.h"
#include "omnicap/drivers/aravis/aravis_driver.h"
#include "omnicap/drivers/aravis/gvcp_action.h"

namespace omnicap::drivers::aravis {
namespace {

constexpr std::int64_t kRelatchNs = 2'000'000'000;
/// GigE Vision's ACTION_ACK status for an action whose time had passed (done at once).
constexpr std::uint16_t kStatusActionLate = 0x8016;

/// ns on a clock of `tick_hz` ticks per second (0: ns already) as ticks.
std::uint64_t ns_to_ticks(std::int64_t ns, std::uint64_t tick_hz) {
  if (tick_hz == 0 || tick_hz == 1'000'000'000) return static_cast<std::uint64_t>(ns);
  __extension__ using Wide = unsigned __int128;  // ns * tick_hz overflows 64 bits
  return static_cast<std::uint64_t>(static_cast<Wide>(ns) * tick_hz / 1'000'000'000U);
}

class ActionTrigger final : public RigTrigger {
 public:
  struct Target {
    AravisCamera* camera = nullptr;
    std::string address;
    std::uint64_t tick_hz = 0;
  };

  ActionTrigger(std::vector<Target> targets, AravisCamera* time_source, ActionSocket socket,
                ActionKeys keys, std::chrono::milliseconds lead)
      : targets_(std::move(targets)),
        time_source_(time_source),
        socket_(std::move(socket)),
        keys_(keys),
        lead_ns_(std::chrono::duration_cast<std::chrono::nanoseconds>(lead).count()) {}

  Result<void> start(double rate_hz) override {
    if (!(rate_hz > 0)) return fail("action trigger", "the trigger rate must be positive");
    period_ns_ = 1e9 / rate_hz;
    if (auto ok = relatch(); !ok) return ok;
    // The first action a lead and a period ahead: time for the first command to reach every
    // camera, whatever the host does meanwhile.
    first_ns_ = ptp_now() + lead_ns_ + static_cast<std::int64_t>(period_ns_);
    return {};
  }

  Result<RigTriggerReport> fire(std::uint64_t sequence) override {
    const std::int64_t at_ns =
        first_ns_ + static_cast<std::int64_t>(static_cast<double>(sequence) * period_ns_);
    if (steady_ns() - latched_.host_ns > kRelatchNs) {
      if (auto ok = relatch(); !ok) return tl::unexpected(ok.error());
    }
    // Sent a lead before the action's time; a host that wakes too late sends at once (the
    // cameras act at once and say ACTION_LATE, which is counted).
    const std::int64_t send_host_ns = host_of(at_ns - lead_ns_);
    const std::int64_t wait_ns = send_host_ns - steady_ns();
    if (wait_ns > 0) std::this_thread::sleep_for(std::chrono::nanoseconds(wait_ns));
    ActionCommand command;
    command.device_key = keys_.device_key;
    command.group_key = keys_.group_key;
    command.group_mask = keys_.group_mask;
    command.ack_required = true;
    std::vector<std::uint16_t> ids;
    for (std::size_t i = 0; i < targets_.size(); ++i) {
      command.request_id = next_request_id();
      command.action_time = ns_to_ticks(at_ns, targets_[i].tick_hz);
      ids.push_back(command.request_id);
      if (auto sent = socket_.send(command, targets_[i].address); !sent) {
        return fail(
            fmt::format("{}: action command {}", targets_[i].camera->info().device, sequence),
            sent.error().message());
      }
    }
    // The acknowledges come within a millisecond on a camera network; at most a quarter of the
    // period, so a missing one never holds the next trigger.
    const auto wait = std::chrono::milliseconds(
        std::clamp<std::int64_t>(static_cast<std::int64_t>(period_ns_ / 4e6), 1, 20));
    auto acks = socket_.receive_acks(wait, ids);
    if (!acks) return tl::unexpected(acks.error());
    RigTriggerReport report;
    for (std::size_t i = 0; i < targets_.size(); ++i) {
      const auto ack = std::find_if(acks->begin(), acks->end(), [&](const ActionAck& a) {
        return a.request_id == ids[i] && a.from == targets_[i].address;
      });
      if (ack == acks->end()) {
        report.unanswered.push_back(targets_[i].camera->info().device);
      } else if (ack->status == kStatusActionLate) {
        report.late.push_back(targets_[i].camera->info().device);
      }
    }
    return report;
  }

 private:
  Result<void> relatch() {
    auto t = time_source_->latch_time();
    if (!t) {
      return fail("action trigger", "cannot read the PTP time from " + time_source_->info().device +
                                        ": " + t.error().message());
    }
    latched_ = *t;
    return {};
  }
  [[nodiscard]] std::int64_t ptp_now() const {
    return latched_.device_ns + (steady_ns() - latched_.host_ns);
  }
  [[nodiscard]] std::int64_t host_of(std::int64_t ptp_ns) const {
    return latched_.host_ns + (ptp_ns - latched_.device_ns);
  }
  std::uint16_t next_request_id() {
    if (++request_id_ == 0) request_id_ = 1;  // 0 is not a request id
    return request_id_;
  }

  std::vector<Target> targets_;
  AravisCamera* time_source_;
  ActionSocket socket_;
  ActionKeys keys_;
  std::int64_t lead_ns_;
  double period_ns_ = 0;
  std::int64_t first_ns_ = 0;
  AravisCamera::LatchedTime latched_;
  std::uint16_t request_id_ = 0;
};

}  // namespace

Result<std::unique_ptr<RigTrigger>> AravisDriver::action_trigger(
    const std::vector<AravisCamera*>& cameras, AravisCamera* time_source) const {
  if (cameras.empty()) return fail("action trigger", "no camera to trigger");
  if (time_source == nullptr) return fail("action trigger", "no camera to read the time from");
  std::vector<ActionTrigger::Target> targets;
  for (AravisCamera* camera : cameras) {
    const DeviceEntry& d = camera->device();
    if (d.interface != "GigEVision" || d.address.empty()) {
      return fail("aravis:" + d.id, "action commands are GigE Vision's: the camera is on " +
                                        (d.interface.empty() ? "no network" : d.interface));
    }
    targets.push_back({camera, d.address, camera->stats().timestamp_tick_hz});
  }
  auto socket = ActionSocket::open();
  if (!socket) return tl::unexpected(socket.error());
  return std::unique_ptr<RigTrigger>(new ActionTrigger(
      std::move(targets), time_source, std::move(*socket), options_.action, options_.action_lead));
}

}  // namespace omnicap::drivers::aravis
