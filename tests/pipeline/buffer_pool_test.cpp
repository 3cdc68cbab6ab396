// The buffer pool's leases, shared frames and exhaustion.

#include <cstring>

#include <gtest/gtest.h>

#include "omnicap/pipeline/buffer_pool.h"

namespace omnicap::pipeline {
namespace {

TEST(BufferPool, LeasesSharedFramesAndExhaustion) {
  auto pool = BufferPool::create("cam00", 3, 100);
  ASSERT_TRUE(pool.has_value());
  BufferPool& p = **pool;
  EXPECT_EQ(p.buffer_bytes(), 100u);
  EXPECT_FALSE(p.acquire(101));
  EXPECT_EQ(p.too_large(), 1u);

  drivers::FrameBuffer a = p.acquire(100);
  drivers::FrameBuffer b = p.acquire(50);
  drivers::FrameBuffer c = p.acquire(1);
  ASSERT_TRUE(a && b && c);
  EXPECT_FALSE(p.acquire(1));
  EXPECT_EQ(p.exhausted(), 1u);
  EXPECT_EQ(p.in_use(), 3u);
  b.reset();
  EXPECT_EQ(p.in_use(), 2u);

  std::memset(a.data().data(), 0x5a, 10);
  drivers::FrameInfo info;
  info.frame_id = 42;
  info.bytes_used = 10;
  FrameRef f = p.share(std::move(a), info);
  EXPECT_FALSE(a);  // NOLINT(bugprone-use-after-move)
  ASSERT_TRUE(f);
  EXPECT_EQ(f.info().frame_id, 42u);
  EXPECT_EQ(f.data().size(), 10u);
  EXPECT_EQ(f.data()[9], std::byte{0x5a});
  {
    FrameRef g = f;  // a second consumer
    FrameRef h;
    h = g;
    EXPECT_EQ(f.use_count(), 3u);
    f.reset();
    EXPECT_EQ(p.in_use(), 2u) << "the buffer stays while a consumer holds the frame";
    EXPECT_EQ(g.data()[0], std::byte{0x5a});
  }
  EXPECT_EQ(p.in_use(), 1u) << "the last consumer gave it back";
  c.reset();
  EXPECT_EQ(p.in_use(), 0u);
  EXPECT_EQ(p.in_use_high_water(), 3u);

  EXPECT_FALSE(BufferPool::create("cam01", 0, 10).has_value());
  EXPECT_EQ(BufferPool::create("cam01", 0, 10).error().message(),
            "cam01: buffer count 0 is outside 1..65536");
  EXPECT_FALSE(BufferPool::create("cam01", 1, 0).has_value());
}

}  // namespace
}  // namespace omnicap::pipeline
