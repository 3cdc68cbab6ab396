// Frame-id gaps across the 16-bit wrap of GigE Vision block ids, and other cycles.

#include <cstdint>

#include <gtest/gtest.h>

#include "omnicap/pipeline/frame_id.h"

namespace omnicap::pipeline {
namespace {

TEST(FrameIdTracker, GigEVisionWrapsFrom65535To1) {
  FrameIdTracker t(FrameIdSpace::gige_vision());
  std::uint64_t missing = 0;
  for (std::uint64_t id = 65400; id <= 65535; ++id) missing += t.observe(id).missing;
  for (std::uint64_t id = 1; id <= 100; ++id) missing += t.observe(id).missing;
  EXPECT_EQ(missing, 0u) << "0 is never an id: 65535 -> 1 is no gap";
  EXPECT_EQ(t.observe(103).missing, 2u);
  FrameIdTracker u(FrameIdSpace::gige_vision());
  (void)u.observe(65534);
  EXPECT_EQ(u.observe(1).missing, 1u) << "65535 was lost";
  EXPECT_EQ(u.observe(1).repeated, true);
  EXPECT_EQ(u.observe(65530).restarted, true) << "a jump back is a restart, not a gap";
  EXPECT_EQ(u.observe(3).missing, 7u) << "65531..65535, 1, 2";
  EXPECT_EQ(u.missing(), 8u);
  EXPECT_EQ(u.restarts(), 1u);
  u.reset();
  EXPECT_EQ(u.observe(500).missing, 0u) << "after a reset the next id starts a new run";
}

TEST(FrameIdTracker, SixtyFourBitAndOtherCycles) {
  FrameIdTracker t;
  (void)t.observe(10);
  EXPECT_EQ(t.observe(11).missing, 0u);
  EXPECT_EQ(t.observe(20).missing, 8u);
  EXPECT_TRUE(t.observe(5).restarted);
  FrameIdTracker w(FrameIdSpace{256, false});  // an 8-bit counter through 0
  (void)w.observe(254);
  EXPECT_EQ(w.observe(255).missing, 0u);
  EXPECT_EQ(w.observe(0).missing, 0u);
  EXPECT_EQ(w.observe(2).missing, 1u);
  EXPECT_EQ(FrameIdSpace::from_cycle(65535).skips_zero, true);
}

}  // namespace
}  // namespace omnicap::pipeline
