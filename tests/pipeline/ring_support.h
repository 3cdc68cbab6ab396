#pragma once
// A test producer for the frame ring: emits frames into a camera's port the way a driver does
// (acquire a buffer from the camera's pool, write a payload, on_frame), with a payload that
// says which camera and which exposure the frame is, so that consumers can check every set they
// get against what was produced (never mixed, never a reused buffer).

#include <cstdint>
#include <cstring>
#include <optional>

#include <gtest/gtest.h>

#include "omnicap/pipeline/frame_ring.h"

namespace omnicap::pipeline::testing {

/// What a test frame carries in its first bytes.
struct Payload {
  std::uint64_t camera;
  std::uint64_t exposure;  ///< the true exposure index (the trigger, or the free-running frame)
};

/// Emits one frame for `camera`; false when its pool had no free buffer (the frame is then lost
/// for want of a buffer, reported to the port like a driver would).
inline bool emit(FrameRing& ring, std::size_t camera, std::uint64_t frame_id,
                 std::optional<std::uint64_t> trigger, std::int64_t device_ns, std::int64_t host_ns,
                 std::uint64_t exposure, bool report_loss = true) {
  drivers::FrameBuffer buffer = ring.pool(camera).acquire(sizeof(Payload));
  if (!buffer) {
    if (report_loss) {
      ring.port(camera).on_lost({1, drivers::LossReason::no_buffer, frame_id});
    }
    return false;
  }
  const Payload p{camera, exposure};
  std::memcpy(buffer.data().data(), &p, sizeof p);
  drivers::FrameInfo info;
  info.frame_id = frame_id;
  info.trigger_sequence = trigger;
  info.device_timestamp_ns = device_ns;
  info.host_timestamp_ns = host_ns;
  info.width = 4;
  info.height = 4;
  info.stride = 4;
  info.bytes_used = sizeof(Payload);
  ring.port(camera).on_frame(std::move(buffer), info);
  return true;
}

/// The payload of a present member.
inline Payload payload_of(const SetMember& m) {
  Payload p{};
  std::memcpy(&p, m.frame.data().data(), sizeof p);
  return p;
}

/// Every present member of `set` holds its own camera's frame of exposure `exposure`.
inline ::testing::AssertionResult set_is_consistent(const RigFrameSet& set,
                                                    std::uint64_t exposure) {
  for (std::size_t c = 0; c < set.camera_count(); ++c) {
    const SetMember& m = set[c];
    if (m.status != MemberStatus::present) {
      if (m.frame) return ::testing::AssertionFailure() << "camera " << c << ": absent but a frame";
      continue;
    }
    const Payload p = payload_of(m);
    if (p.camera != c || p.exposure != exposure) {
      return ::testing::AssertionFailure()
             << "set " << set.sequence() << " camera " << c << " holds camera " << p.camera
             << " exposure " << p.exposure << ", expected exposure " << exposure;
    }
  }
  return ::testing::AssertionSuccess();
}

}  // namespace omnicap::pipeline::testing
