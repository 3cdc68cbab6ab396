// The camera state machine pair by pair against a table written out here independently of the
// implementation, the wording of refusals, concurrent transitions, and the Camera interface's
// config check.

#include <atomic>
#include <map>
#include <optional>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include "omnicap/drivers/camera.h"
#include "omnicap/drivers/camera_state.h"

namespace omnicap::drivers {
namespace {

using S = CameraState;
using A = CameraAction;

/// The expected table: the allowed pairs and where they lead. Everything else is refused.
const std::map<std::pair<S, A>, S>& expected_transitions() {
  static const std::map<std::pair<S, A>, S> table = {
      {{S::closed, A::open}, S::open},
      {{S::open, A::configure}, S::configured},
      {{S::open, A::close}, S::closed},
      {{S::configured, A::configure}, S::configured},
      {{S::configured, A::start}, S::streaming},
      {{S::configured, A::close}, S::closed},
      {{S::streaming, A::trigger}, S::streaming},
      {{S::streaming, A::stop}, S::configured},
      {{S::streaming, A::close}, S::closed},
      {{S::streaming, A::lose_connection}, S::disconnected},
      {{S::disconnected, A::reconnect}, S::streaming},
      {{S::disconnected, A::stop}, S::configured},
      {{S::disconnected, A::close}, S::closed},
  };
  return table;
}

/// Drives a fresh machine into `state` through allowed actions only.
void drive_to(CameraStateMachine& m, S state) {
  const std::map<S, std::vector<A>> paths = {
      {S::closed, {}},
      {S::open, {A::open}},
      {S::configured, {A::open, A::configure}},
      {S::streaming, {A::open, A::configure, A::start}},
      {S::disconnected, {A::open, A::configure, A::start, A::lose_connection}},
  };
  for (A a : paths.at(state)) ASSERT_TRUE(m.apply(a).has_value()) << to_string(a);
  ASSERT_EQ(m.state(), state);
}

TEST(CameraState, EveryPairOfTheTable) {
  int allowed = 0;
  int refused = 0;
  for (S s : kAllCameraStates) {
    for (A a : kAllCameraActions) {
      SCOPED_TRACE(std::string(to_string(s)) + " + " + std::string(to_string(a)));
      const auto it = expected_transitions().find({s, a});
      // The pure function...
      const Result<S> pure = next_state(s, a, "sim:cam03");
      // ...and the machine, driven into s and then given a.
      CameraStateMachine m("sim:cam03");
      drive_to(m, s);
      const Result<S> checked = m.check(a);
      EXPECT_EQ(m.state(), s) << "check() must not move the machine";
      const Result<S> applied = m.apply(a);
      if (it != expected_transitions().end()) {
        ++allowed;
        ASSERT_TRUE(pure.has_value()) << pure.error().message();
        EXPECT_EQ(*pure, it->second);
        ASSERT_TRUE(checked.has_value());
        EXPECT_EQ(*checked, it->second);
        ASSERT_TRUE(applied.has_value());
        EXPECT_EQ(*applied, it->second);
        EXPECT_EQ(m.state(), it->second);
      } else {
        ++refused;
        ASSERT_FALSE(pure.has_value());
        ASSERT_FALSE(checked.has_value());
        ASSERT_FALSE(applied.has_value());
        EXPECT_EQ(m.state(), s) << "a refused action must leave the state alone";
        // The refusal names the camera, the action and the state, and says what to do.
        EXPECT_EQ(applied.error().where, "sim:cam03");
        const std::string& reason = applied.error().reason;
        EXPECT_NE(reason.find("cannot " + std::string(to_string(a))), std::string::npos) << reason;
        EXPECT_NE(reason.find("camera is " + std::string(to_string(s))), std::string::npos)
            << reason;
        EXPECT_NE(reason.find("; "), std::string::npos) << reason;
      }
    }
  }
  EXPECT_EQ(allowed, 13);
  EXPECT_EQ(refused, 5 * 8 - 13);
}

TEST(CameraState, RefusalsSayWhatToDoInstead) {
  auto reason = [](S s, A a) { return next_state(s, a, "cam").error().reason; };
  EXPECT_EQ(reason(S::open, A::start), "cannot start: camera is open; configure it first");
  EXPECT_EQ(reason(S::closed, A::configure), "cannot configure: camera is closed; open it first");
  EXPECT_EQ(reason(S::streaming, A::configure),
            "cannot configure: camera is streaming; stop it first");
  EXPECT_EQ(reason(S::closed, A::close), "cannot close: camera is closed; it is already closed");
  EXPECT_EQ(reason(S::configured, A::trigger),
            "cannot trigger: camera is configured; start it first");
  EXPECT_EQ(reason(S::disconnected, A::trigger),
            "cannot trigger: camera is disconnected; wait until it is back");
  EXPECT_EQ(next_state(S::open, A::start, "cam").error().message(),
            "cam: cannot start: camera is open; configure it first");
}

TEST(CameraState, AWholeLifeWithALostConnection) {
  CameraStateMachine m("aravis:Fake_1");
  EXPECT_EQ(m.state(), S::closed);
  EXPECT_EQ(m.camera(), "aravis:Fake_1");
  for (A a : {A::open, A::configure, A::configure, A::start, A::trigger, A::lose_connection,
              A::reconnect, A::trigger, A::stop, A::configure, A::start, A::lose_connection,
              A::stop, A::close, A::open}) {
    ASSERT_TRUE(m.apply(a).has_value()) << to_string(a);
  }
  EXPECT_EQ(m.state(), S::open);
}

// A control thread stopping the camera races the driver's monitoring thread losing it: whichever
// wins, the machine ends in a state of the table and the loser is told why.
TEST(CameraState, ConcurrentStopAndLostConnectionAgree) {
  for (int round = 0; round < 200; ++round) {
    CameraStateMachine m("cam");
    drive_to(m, S::streaming);
    std::atomic<bool> go{false};
    std::optional<Result<S>> stop_result;
    std::optional<Result<S>> lose_result;
    std::thread control([&] {
      while (!go.load(std::memory_order_acquire)) {
      }
      stop_result = m.apply(A::stop);
    });
    std::thread monitor([&] {
      while (!go.load(std::memory_order_acquire)) {
      }
      lose_result = m.apply(A::lose_connection);
    });
    go.store(true, std::memory_order_release);
    control.join();
    monitor.join();
    // stop always succeeds (from streaming or from disconnected); losing succeeds only before it.
    ASSERT_TRUE(stop_result->has_value());
    EXPECT_EQ(m.state(), S::configured);
    if (!lose_result->has_value()) {
      EXPECT_EQ(lose_result->error().reason,
                "cannot lose-connection: camera is configured; only a streaming camera can lose "
                "its connection");
    }
  }
}

CameraCapabilities caps() {
  CameraCapabilities c;
  c.max_width = 1024;
  c.max_height = 768;
  c.pixel_formats = {PixelFormat::mono8, PixelFormat::bayer_rg8};
  c.max_frame_rate_hz = 60;
  c.min_exposure_us = 10;
  c.max_exposure_us = 100000;
  c.min_gain_db = 0;
  c.max_gain_db = 24;
  c.software_trigger = true;
  c.trigger_lines = 2;
  return c;
}

CameraConfig good_config() {
  CameraConfig c;
  c.width = 1024;
  c.height = 768;
  c.pixel_format = PixelFormat::bayer_rg8;
  c.frame_rate_hz = 30;
  c.exposure_us = 5000;
  c.gain_db = 6;
  c.trigger = {TriggerMode::hardware, 1, TriggerEdge::falling};
  return c;
}

TEST(CameraConfig, CheckNamesTheFieldAndTheReason) {
  EXPECT_TRUE(check_config(good_config(), caps()).has_value());
  EXPECT_EQ(frame_bytes(good_config()), 1024u * 768u);

  auto error_of = [](auto edit) {
    CameraConfig c = good_config();
    edit(c);
    const Result<void> r = check_config(c, caps());
    return r ? std::string("ok") : r.error().message();
  };
  EXPECT_EQ(error_of([](CameraConfig& c) { c.width = 2048; }), "width: 2048 is outside 1..1024");
  EXPECT_EQ(error_of([](CameraConfig& c) { c.height = 0; }), "height: 0 is outside 1..768");
  EXPECT_EQ(error_of([](CameraConfig& c) { c.pixel_format = PixelFormat::rgb8; }),
            "pixel_format: RGB8 is not supported by the camera");
  EXPECT_EQ(error_of([](CameraConfig& c) { c.frame_rate_hz = 75; }),
            "frame_rate_hz: 75 is outside (0, 60]");
  EXPECT_EQ(error_of([](CameraConfig& c) { c.exposure_us = 200000; }),
            "exposure_us: 200000 is outside [10, 100000]");
  EXPECT_EQ(error_of([](CameraConfig& c) { c.exposure_us = 40000; }),
            "exposure_us: 40000 is longer than a frame at 30 fps");
  EXPECT_EQ(error_of([](CameraConfig& c) { c.gain_db = -1.5; }),
            "gain_db: -1.5 is outside [0, 24]");
  EXPECT_EQ(error_of([](CameraConfig& c) { c.trigger.line = 2; }),
            "trigger.line: Line2 is not one of Line0..Line1");
  CameraCapabilities no_trigger = caps();
  no_trigger.software_trigger = false;
  no_trigger.trigger_lines = 0;
  CameraConfig soft = good_config();
  soft.trigger.mode = TriggerMode::software;
  EXPECT_EQ(check_config(soft, no_trigger).error().message(),
            "trigger.mode: the camera has no software trigger");
  EXPECT_EQ(check_config(good_config(), no_trigger).error().message(),
            "trigger.line: the camera has no trigger input");
}

TEST(CameraConfig, PixelFormatsByTheirGenICamNames) {
  for (PixelFormat f :
       {PixelFormat::mono8, PixelFormat::mono16, PixelFormat::rgb8, PixelFormat::bayer_rg8}) {
    const Result<PixelFormat> parsed = parse_pixel_format(to_string(f));
    ASSERT_TRUE(parsed.has_value());
    EXPECT_EQ(*parsed, f);
  }
  EXPECT_EQ(bytes_per_pixel(PixelFormat::mono16), 2u);
  EXPECT_EQ(bytes_per_pixel(PixelFormat::rgb8), 3u);
  EXPECT_EQ(parse_pixel_format("mono8").error().message(),
            "pixel_format: unknown pixel format 'mono8' (Mono8, Mono16, RGB8, BayerRG8)");
}

/// A lease gives its buffer back exactly once, wherever it ends up.
struct CountingOwner : BufferOwner {
  std::vector<std::uint32_t> returned;
  void give_back(std::uint32_t index) noexcept override { returned.push_back(index); }
};

TEST(FrameBuffer, AMoveOnlyLeaseGivesItsBufferBackOnce) {
  CountingOwner owner;
  std::byte storage[16];
  {
    FrameBuffer a(&owner, 3, storage);
    EXPECT_TRUE(a);
    FrameBuffer b = std::move(a);
    EXPECT_FALSE(a);  // NOLINT(bugprone-use-after-move): the moved-from lease is empty
    EXPECT_EQ(b.index(), 3u);
    EXPECT_EQ(b.data().size(), 16u);
    FrameBuffer c(&owner, 5, storage);
    c = std::move(b);  // c gives 5 back, takes over 3
    EXPECT_EQ(owner.returned, std::vector<std::uint32_t>{5});
  }
  EXPECT_EQ(owner.returned, (std::vector<std::uint32_t>{5, 3}));
  FrameBuffer d(&owner, 7, storage);
  EXPECT_EQ(d.release(), 7u);
  EXPECT_FALSE(d);
  d.reset();
  EXPECT_EQ(owner.returned.size(), 2u);
}

}  // namespace
}  // namespace omnicap::drivers
