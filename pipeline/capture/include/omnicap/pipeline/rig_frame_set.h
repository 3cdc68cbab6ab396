#pragma once
// RigFrameSet, the unit of work (DESIGN.md; like a libcamera Request): one frame per camera, a
// sequence number, per-camera timestamps, the measured skew, and for every camera without a
// frame the reason. Sets live in a fixed pool (SetPool) allocated once; a SetRef is a shared,
// reference-counted handle on one, and the last SetRef to go releases the set's frames (their
// buffers go back to the cameras' pools) and returns the set to the pool. Once published a set
// is immutable: consumers read it from any thread.
//
// Threading: the synchronizer fills a set before publishing it (SetPool::acquire and the
// mutable access are its alone); SetRefs are copied and dropped on any threads.

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string_view>
#include <utility>
#include <vector>

#include "omnicap/pipeline/buffer_pool.h"
#include "omnicap/pipeline/index_stack.h"
#include "omnicap/pipeline/pooled_ref.h"

namespace omnicap::pipeline {

/// Why a camera has no frame in a set (or `present`).
enum class MemberStatus : std::uint8_t {
  present,
  /// Nothing came from the camera before the set's deadline: stalled, slow, or stopped.
  timeout,
  /// The camera's next frame skipped frame ids: this one was lost before the host had it (in
  /// the camera, on the link, in the driver, or for want of a free buffer).
  lost,
  /// Dropped at the hand-off: the camera's queue to the synchronizer was full.
  overflow,
  /// The camera's next frame belongs to a later set and no frame id is missing: it made no frame
  /// for this one (a missed trigger, a free-running clock slipping a frame).
  skipped,
  /// The camera had lost its connection.
  disconnected,
  /// Its frame came but was refused: outside the timestamp tolerance, or no room for the set.
  rejected,
  /// The capture stopped before its frame for this set came (the set was still open at stop,
  /// within its deadline): the end of a take, not a loss.
  stopped,
  /// The set is from before every camera was streaming (FrameRing::mark_take_start) and this one
  /// had not begun yet: the start of a take, not a loss.
  not_started,
};
/// How many MemberStatus values there are (for tables indexed by one).
inline constexpr std::size_t kMemberStatusCount = 9;
static_assert(static_cast<std::size_t>(MemberStatus::not_started) + 1 == kMemberStatusCount);

[[nodiscard]] constexpr std::string_view to_string(MemberStatus status) {
  switch (status) {
    case MemberStatus::present:
      return "present";
    case MemberStatus::timeout:
      return "timeout";
    case MemberStatus::lost:
      return "lost";
    case MemberStatus::overflow:
      return "overflow";
    case MemberStatus::skipped:
      return "skipped";
    case MemberStatus::disconnected:
      return "disconnected";
    case MemberStatus::rejected:
      return "rejected";
    case MemberStatus::stopped:
      return "stopped";
    case MemberStatus::not_started:
      return "not-started";
  }
  return "?";
}

/// One camera's place in a set.
struct SetMember {
  FrameRef frame;  ///< empty unless status is present
  MemberStatus status = MemberStatus::timeout;
  /// Present: the frame's exposure start on the rig's clock (the host clock, through the
  /// camera's estimated offset unless the cameras share a clock), nanoseconds. Rejected: that of
  /// the frame that was refused for lying off the set's slot.
  std::int64_t rig_time_ns = 0;
};

class RigFrameSet {
 public:
  /// The set's number: the trigger sequence, or the slot of the timestamp grid (0 = the first).
  [[nodiscard]] std::uint64_t sequence() const noexcept { return sequence_; }
  /// The mean rig time of the present frames, nanoseconds (0 when none is present).
  [[nodiscard]] std::int64_t time_ns() const noexcept { return time_ns_; }
  /// Largest minus smallest rig time of the present frames (0 with fewer than two).
  [[nodiscard]] std::int64_t skew_ns() const noexcept { return skew_ns_; }
  /// Trigger grouping: the skew exceeded the configured tolerance.
  [[nodiscard]] bool skew_exceeded() const noexcept { return skew_exceeded_; }
  [[nodiscard]] std::size_t camera_count() const noexcept { return members_.size(); }
  [[nodiscard]] std::size_t present_count() const noexcept { return present_; }
  [[nodiscard]] bool complete() const noexcept { return present_ == members_.size(); }
  [[nodiscard]] const SetMember& operator[](std::size_t camera) const noexcept {
    return members_[camera];
  }
  [[nodiscard]] std::span<const SetMember> members() const noexcept { return members_; }

 private:
  friend class SetPool;
  friend class FrameRing;
  void clear() noexcept {
    for (SetMember& m : members_) m = SetMember{};
    sequence_ = 0;
    time_ns_ = 0;
    skew_ns_ = 0;
    skew_exceeded_ = false;
    present_ = 0;
  }

  std::vector<SetMember> members_;  // sized once, never reallocated
  std::uint64_t sequence_ = 0;
  std::int64_t time_ns_ = 0;
  std::int64_t skew_ns_ = 0;
  bool skew_exceeded_ = false;
  std::size_t present_ = 0;
};

class SetPool;

/// A shared handle on a published set (const access), a PooledRef: copy = one more reference;
/// the last one returns the set to its pool. Any thread; one SetRef object is not shared between
/// threads unsynchronized.
class SetRef : public PooledRef<SetPool> {
 public:
  SetRef() = default;

  [[nodiscard]] const RigFrameSet& operator*() const noexcept;
  [[nodiscard]] const RigFrameSet* operator->() const noexcept { return &**this; }

 private:
  friend class SetPool;
  SetRef(SetPool* pool, std::uint32_t index) noexcept : PooledRef(pool, index) {}
};

/// A fixed number of sets of `cameras` members each, allocated at construction.
class SetPool {
 public:
  /// Any thread (construction allocates: do it at start-up).
  SetPool(std::uint32_t count, std::size_t cameras)
      : count_(count), slots_(std::make_unique<Slot[]>(count)), free_(count) {
    for (std::uint32_t i = 0; i < count; ++i) slots_[i].set.members_.resize(cameras);
  }
  SetPool(const SetPool&) = delete;
  SetPool& operator=(const SetPool&) = delete;

  /// Filling thread: an empty set, or none when every set is in use. Lock-free, no allocation.
  [[nodiscard]] std::optional<SetRef> acquire() noexcept {
    const std::optional<std::uint32_t> index = free_.pop();
    if (!index) return std::nullopt;
    slots_[*index].refs.store(1, std::memory_order_relaxed);
    const std::uint32_t used = in_use_.fetch_add(1, std::memory_order_relaxed) + 1;
    if (used > high_water_.load(std::memory_order_relaxed)) {
      high_water_.store(used, std::memory_order_relaxed);
    }
    return SetRef(this, *index);
  }

  /// Filling thread: write access to a set it acquired and has not published yet.
  [[nodiscard]] RigFrameSet& mutable_set(const SetRef& ref) noexcept {
    return slots_[ref.index_].set;
  }

  /// Any thread: sets in use now, the most ever, and the pool's size.
  [[nodiscard]] std::uint32_t in_use() const noexcept {
    return in_use_.load(std::memory_order_relaxed);
  }
  [[nodiscard]] std::uint32_t high_water() const noexcept {
    return high_water_.load(std::memory_order_relaxed);
  }
  [[nodiscard]] std::uint32_t count() const noexcept { return count_; }

  /// A reference as a plain number and back, for lock-free mailboxes (an atomic index): the
  /// reference moves into the number and out of it again, no count changes. Any thread.
  [[nodiscard]] static std::uint32_t into_raw(SetRef&& ref) noexcept {
    ref.pool_ = nullptr;
    return ref.index_;
  }
  [[nodiscard]] SetRef from_raw(std::uint32_t index) noexcept { return SetRef(this, index); }

 private:
  friend class SetRef;
  friend class PooledRef<SetPool>;
  struct alignas(kCacheLine) Slot {
    std::atomic<std::uint32_t> refs{0};
    RigFrameSet set;
  };

  void add_ref(std::uint32_t index) noexcept {
    slots_[index].refs.fetch_add(1, std::memory_order_relaxed);
  }
  void drop_ref(std::uint32_t index) noexcept {
    if (slots_[index].refs.fetch_sub(1, std::memory_order_acq_rel) == 1) {
      slots_[index].set.clear();  // drops the frames: their buffers go home
      in_use_.fetch_sub(1, std::memory_order_relaxed);
      free_.push(index);
    }
  }

  std::uint32_t count_;
  std::unique_ptr<Slot[]> slots_;
  IndexStack free_;
  std::atomic<std::uint32_t> in_use_{0};
  std::atomic<std::uint32_t> high_water_{0};
};

inline const RigFrameSet& SetRef::operator*() const noexcept {
  return pool_->slots_[index_].set;
}

}  // namespace omnicap::pipeline
