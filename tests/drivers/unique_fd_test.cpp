// UniqueFd and BasicUniqueFd: a descriptor closed exactly once, by its last owner, on reset, and
// never after release(); with a closer of its own (as the V4L2 driver's) and with close(2).

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include "omnicap/drivers/unique_fd.h"

namespace omnicap::drivers {
namespace {

/// Records the descriptors it is asked to close.
struct RecordClose {
  std::vector<int>* closed = nullptr;
  void operator()(int fd) const noexcept { closed->push_back(fd); }
};
using RecordedFd = BasicUniqueFd<RecordClose>;

TEST(UniqueFd, ClosesOnceWhenItGoes) {
  std::vector<int> closed;
  {
    const RecordedFd fd(7, RecordClose{&closed});
    EXPECT_TRUE(fd);
    EXPECT_EQ(fd.get(), 7);
  }
  EXPECT_EQ(closed, std::vector<int>{7});
}

TEST(UniqueFd, OwnsNothingByDefaultOrForMinusOne) {
  std::vector<int> closed;
  {
    const RecordedFd none;
    const RecordedFd failed(-1, RecordClose{&closed});
    EXPECT_FALSE(none);
    EXPECT_FALSE(failed);
    EXPECT_EQ(failed.get(), -1);
  }
  EXPECT_TRUE(closed.empty());
}

TEST(UniqueFd, AMoveHandsTheDescriptorOver) {
  std::vector<int> closed;
  RecordedFd a(3, RecordClose{&closed});
  RecordedFd b(std::move(a));
  EXPECT_FALSE(a);  // NOLINT(bugprone-use-after-move): a moved-from owner holds nothing
  EXPECT_EQ(b.get(), 3);
  RecordedFd c(4, RecordClose{&closed});
  c = std::move(b);  // c's own descriptor is closed first
  EXPECT_EQ(closed, std::vector<int>{4});
  EXPECT_EQ(c.get(), 3);
  c.reset();
  EXPECT_EQ(closed, (std::vector<int>{4, 3}));
  EXPECT_FALSE(c);
  c.reset();  // nothing left to close
  EXPECT_EQ(closed.size(), 2u);
}

TEST(UniqueFd, ReleaseGivesItUpUnclosed) {
  std::vector<int> closed;
  {
    RecordedFd fd(5, RecordClose{&closed});
    EXPECT_EQ(fd.release(), 5);
    EXPECT_FALSE(fd);
  }
  EXPECT_TRUE(closed.empty());
}

TEST(UniqueFd, ClosesARealDescriptor) {
  int raw = -1;
  {
    const UniqueFd fd(::open("/dev/null", O_RDONLY | O_CLOEXEC));
    ASSERT_TRUE(fd);
    raw = fd.get();
    EXPECT_NE(::fcntl(raw, F_GETFD), -1);
  }
  errno = 0;
  EXPECT_EQ(::fcntl(raw, F_GETFD), -1);  // closed (and nothing else opened since, one thread)
  EXPECT_EQ(errno, EBADF);
}

}  // namespace
}  // namespace omnicap::drivers
