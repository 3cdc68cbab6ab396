#pragma once
// The synchronized frame ring: frames from every camera of a rig in, RigFrameSets out.
//
//   driver thread, camera 0 --CameraPort 0--> SPSC queue 0 --+
//   ...   (one per camera, lock-free; drops counted)          +--> synchronizer thread -->
//   consumers driver thread, camera n --CameraPort n--> SPSC queue n --+    (groups, times out,
//   publishes)
//
// Hand-off. Each camera's driver thread calls its CameraPort (a drivers::CameraListener): the port
// turns the buffer lease into a FrameRef, counts frame-id gaps (16-bit wrap included), and pushes
// into the camera's own single-producer single-consumer queue: no lock, no allocation. A full
// queue drops the frame, counted on the camera (overflow), and the set it belonged to says so.
//
// Grouping. The synchronizer gives every frame a key: its trigger sequence (GroupBy::
// trigger_sequence), or its slot on a grid of the nominal frame period laid over the rig clock
// (GroupBy::timestamp, for free-running cameras: each camera's device clock is mapped onto the
// host clock by a ClockOffsetEstimator unless the cameras share a clock; the grid's phase follows
// the cameras). A frame more than `tolerance_ns` from its slot is rejected, counted; under trigger
// grouping a set whose skew exceeds the tolerance is flagged. Frames of one camera come in
// order, so a camera whose frame for set k arrives has said all it will about the sets before k:
// those it skipped are marked lost (frame ids skipped), overflow (dropped at the hand-off),
// skipped (no frame made) or disconnected, at once.
//
// Publishing. Sets are published strictly in key order: a set goes out when every camera has
// either delivered its frame or been accounted for, or, incomplete, when its deadline
// (`deadline_ns` after it was opened) passes, its missing cameras marked timeout (or
// disconnected). Sets still open when the ring stops go out with their missing cameras marked
// stopped (the end of the take), counted apart from the incomplete ones; so are the sets from
// before every camera was streaming (mark_take_start), their missing cameras not_started. A frame
// for a set already published is late: released and counted. At most `window` sets are open; a
// frame beyond the window forces the oldest out (counted). Per set the ring measures the skew; per
// camera frames, gaps, drops, late frames; and the occupancy of every queue, pool and the window,
// with high-water marks.
//
// Consumers, each with its policy, fixed at create():
//  - lossless (the recorder): every published set, in order, through its own SPSC queue.
//    Back-pressure: when the consumer falls behind, the ring holds its sets in a backlog (and the
//    held frames keep their buffers, so a long stall reaches the cameras as counted no-buffer
//    losses). When the backlog overflows anyway, whole sets are dropped for that consumer - never
//    part of a set - counted as a fault, logged as an error, and the consumer's next delivery
//    says how many sets it lost before it.
//  - latest-only (the preview): a one-set mailbox; each new set replaces the one not taken yet,
//    counted as skipped. By default only complete sets are offered.
//
// Memory: every queue, pool, window and backlog is allocated by create(); in steady state nothing
// is allocated per frame or per set (tests/pipeline/allocation_test.cpp counts).
//
// Threading: create(), start(), stop() and the destructor from one control thread. pool(i) and
// port(i) are handed to camera i's driver (its driver thread calls them, see CameraPort). Either
// start() runs the synchronizer on a thread of its own, or a single thread drives it by calling
// step() and finish() (deterministic tests); never both. Consumers are called from their own
// threads (see each). stats() from any thread.

#include <array>
#include <atomic>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

#include "omnicap/core/error.h"
#include "omnicap/drivers/camera.h"
#include "omnicap/pipeline/buffer_pool.h"
#include "omnicap/pipeline/cache_line.h"
#include "omnicap/pipeline/clock_offset.h"
#include "omnicap/pipeline/frame_id.h"
#include "omnicap/pipeline/histogram.h"
#include "omnicap/pipeline/rig_frame_set.h"
#include "omnicap/pipeline/spsc_queue.h"
#include "omnicap/pipeline/waker.h"

namespace omnicap::pipeline {

enum class GroupBy : std::uint8_t {
  trigger_sequence,  ///< triggered cameras: FrameInfo::trigger_sequence is the key
  timestamp,         ///< free-running cameras: the slot of the frame's rig time on the grid
};

enum class ClockDomain : std::uint8_t {
  shared,      ///< device timestamps of all cameras are on one clock (PTP, the host clock)
  per_camera,  ///< each camera has its own clock: estimate its offset to the host clock
};

struct RingCamera {
  std::string id;  ///< names the camera in statistics and messages
  std::uint32_t buffers = 32;
  std::size_t buffer_bytes = 0;
  FrameIdSpace frame_ids = FrameIdSpace::unbounded();
};

struct LosslessOptions {
  std::string name = "recorder";
  std::uint32_t queue_capacity = 16;  ///< sets in the SPSC queue to the consumer
  std::uint32_t backlog = 64;         ///< sets the ring holds while the queue is full
};

struct LatestOptions {
  std::string name = "preview";
  bool complete_only = true;  ///< offer only complete sets
};

struct FrameRingConfig {
  std::vector<RingCamera> cameras;
  GroupBy group_by = GroupBy::trigger_sequence;
  ClockDomain clock = ClockDomain::per_camera;
  /// Timestamp grouping: the nominal frame period, nanoseconds.
  std::int64_t frame_period_ns = 33'333'333;
  /// Timestamp grouping: the largest distance of a frame from its slot; trigger grouping: the
  /// largest skew of a set before it is flagged. Nanoseconds.
  std::int64_t tolerance_ns = 2'000'000;
  /// How long an open set waits for its missing cameras, nanoseconds.
  std::int64_t deadline_ns = 100'000'000;
  /// Each camera's hand-off queue (rounded up to a power of two).
  std::uint32_t queue_capacity = 64;
  /// How many sets may be open at once.
  std::uint32_t window = 64;
  /// Set slots beyond what the window, queues, backlogs and mailboxes need: for consumers that
  /// keep sets after taking them.
  std::uint32_t extra_sets = 8;
  /// Timestamp grouping: how fast the grid's phase follows the cameras (fraction per set), and
  /// how fast a clock offset estimate rises (ClockOffsetEstimator).
  double phase_gain = 0.125;
  double offset_rise_gain = 1.0 / 64;
  /// stop(): how long to wait for lossless consumers to take the sets still held for them.
  std::int64_t stop_drain_ns = 2'000'000'000;
  std::vector<LosslessOptions> lossless;
  std::vector<LatestOptions> latest;
};

class FrameRing;

/// Camera i's way into the ring, given to its driver as the CameraListener (and its pool as the
/// BufferSource): camera.start(ring.pool(i), ring.port(i)).
class CameraPort final : public drivers::CameraListener {
 public:
  /// Driver thread: the frame goes into the camera's queue (or is dropped, counted, when full).
  /// Lock-free, no allocation.
  void on_frame(drivers::FrameBuffer buffer, const drivers::FrameInfo& info) noexcept override;
  /// Any thread: counts what the driver lost, by reason.
  void on_lost(const drivers::FrameLoss& loss) noexcept override;
  /// Any thread: counts and logs; a lost connection marks the camera disconnected, so sets stop
  /// waiting for it.
  void on_error(const drivers::CameraError& error) noexcept override;
  /// Any thread: connected again; the frame-id count starts over with the next frame.
  void on_back() noexcept override;

  /// Test producers and drivers that already hold a FrameRef of this camera's pool: the same as
  /// on_frame. Driver thread.
  void push(FrameRef frame) noexcept;

  /// Any thread: the camera's index and id, and whether it is connected (no lost connection
  /// reported since the last on_back()).
  [[nodiscard]] std::size_t camera() const noexcept { return camera_; }
  [[nodiscard]] const std::string& id() const noexcept { return id_; }
  [[nodiscard]] bool connected() const noexcept {
    return connected_.load(std::memory_order_acquire);
  }

 private:
  friend class FrameRing;
  struct Item {
    FrameRef frame;
    std::uint32_t ids_missing_before = 0;  // frame-id gap right before this frame
    std::uint32_t dropped_before = 0;      // frames dropped at this queue right before it
    bool reconnected = false;              // the first frame after on_back()
  };

  CameraPort(FrameRing& ring, std::size_t camera, std::string id, BufferPool& pool,
             FrameIdSpace ids, std::uint32_t queue_capacity);

  FrameRing& ring_;
  const std::size_t camera_;
  const std::string id_;
  BufferPool& pool_;
  SpscQueue<Item> queue_;
  // Driver thread only.
  FrameIdTracker ids_;
  std::uint64_t missing_run_ = 0;  // ids missing since the last frame queued
  std::uint32_t dropped_run_ = 0;  // frames dropped since the last frame queued
  bool reconnect_pending_ = false;
  // Shared (counters: one writer each, read by stats()).
  alignas(kCacheLine) std::atomic<std::uint64_t> frames_{0};
  std::atomic<std::uint64_t> id_gaps_{0};
  std::atomic<std::uint64_t> id_restarts_{0};
  std::atomic<std::uint64_t> repeats_{0};
  std::atomic<std::uint64_t> overflow_{0};
  std::atomic<std::uint32_t> queue_high_water_{0};
  alignas(kCacheLine) std::atomic<std::uint64_t> driver_lost_{0};
  std::atomic<std::uint64_t> driver_lost_by_reason_[4] = {};
  std::atomic<std::uint64_t> errors_{0};
  std::atomic<std::uint64_t> disconnects_{0};
  std::atomic<std::uint64_t> reconnects_{0};
  std::atomic<bool> connected_{true};
  std::atomic<bool> reset_ids_{false};
  mutable std::mutex error_mutex_;  // event path only
  std::string last_error_;
};

/// A lossless consumer's end: every set, in order. Its own thread calls pop()/pop_wait().
class LosslessConsumer {
 public:
  struct Delivery {
    SetRef set;
    /// Sets this consumer lost to backlog overflow right before this one (a fault; the sequence
    /// numbers in between are the lost ones).
    std::uint64_t lost_before = 0;
  };

  /// Consumer thread: the next set, or none now. Lock-free.
  [[nodiscard]] std::optional<Delivery> try_pop() noexcept;
  /// Consumer thread: the next set, waiting up to `timeout`; none on timeout, or once the ring
  /// has stopped and everything was taken (closed()).
  [[nodiscard]] std::optional<Delivery> pop_wait(std::chrono::nanoseconds timeout);
  /// Any thread: the ring stopped and will publish nothing more to this consumer.
  [[nodiscard]] bool closed() const noexcept { return closed_.load(std::memory_order_acquire); }
  /// Consumer thread: hands every set to `on_set(Delivery&)`, in order, until the ring has
  /// stopped and all were taken. A pause (a camera missing past the set deadline) does not end
  /// it: a consumer that quit there would leave its sets holding the cameras' pool buffers, and
  /// the cameras would lose frames for want of one.
  template <typename OnSet>
  void take_until_closed(OnSet&& on_set) {
    for (;;) {
      if (std::optional<Delivery> d = pop_wait(std::chrono::milliseconds(20))) {
        on_set(*d);
      } else if (closed()) {
        // Closed after the wait timed out: what was queued before is still to be taken.
        std::optional<Delivery> last = try_pop();
        if (!last) return;
        on_set(*last);
      }
    }
  }
  /// Any thread.
  [[nodiscard]] const std::string& name() const noexcept { return options_.name; }

 private:
  friend class FrameRing;
  LosslessConsumer(FrameRing& ring, LosslessOptions options);

  FrameRing& ring_;
  LosslessOptions options_;
  SpscQueue<Delivery> queue_;
  Waker waker_;
  std::atomic<bool> closed_{false};
  // Synchronizer thread only: sets held while the queue is full (a fixed ring of Delivery).
  std::vector<Delivery> backlog_;
  std::size_t backlog_head_ = 0;
  std::size_t backlog_size_ = 0;
  std::uint64_t lost_run_ = 0;
  // Counters (written by the synchronizer, read by stats()).
  std::atomic<std::uint64_t> delivered_{0};
  std::atomic<std::uint64_t> overflow_sets_{0};
  std::atomic<std::uint32_t> backlog_high_water_{0};
  std::atomic<std::uint32_t> queue_high_water_{0};
};

/// A latest-only consumer's end: the newest set not taken yet. take() from any one thread.
class LatestConsumer {
 public:
  /// The newest published set since the last take(), or none. Lock-free.
  [[nodiscard]] std::optional<SetRef> take() noexcept;
  /// Any thread.
  [[nodiscard]] const std::string& name() const noexcept { return options_.name; }

 private:
  friend class FrameRing;
  LatestConsumer(FrameRing& ring, LatestOptions options)
      : ring_(ring), options_(std::move(options)) {}

  FrameRing& ring_;
  LatestOptions options_;
  std::atomic<std::uint32_t> mailbox_{0};  // set index + 1, 0 = empty
  std::atomic<std::uint64_t> offered_{0};
  std::atomic<std::uint64_t> taken_{0};
  std::atomic<std::uint64_t> skipped_{0};             // replaced before anyone took them
  std::atomic<std::uint64_t> incomplete_skipped_{0};  // not offered: incomplete
};

struct CameraStats {
  std::string id;
  std::uint64_t frames = 0;   ///< frames that reached the port
  std::uint64_t in_sets = 0;  ///< frames published in a set
  std::uint64_t id_gaps = 0;  ///< frames missing from the frame-id sequence (lost upstream)
  std::uint64_t id_restarts = 0;
  std::uint64_t repeated_ids = 0;
  std::uint64_t driver_lost = 0;  ///< frames the driver reported lost (on_lost)
  std::uint64_t driver_lost_no_buffer = 0;
  std::uint64_t pool_exhausted = 0;  ///< acquire() found no free buffer
  std::uint64_t overflow = 0;        ///< dropped at the hand-off: queue full
  std::uint64_t late = 0;            ///< arrived after their set was published
  std::uint64_t rejected = 0;  ///< outside the tolerance, no trigger sequence, or no room for a set
  std::uint64_t duplicates = 0;       ///< a second frame for the same set
  std::uint64_t missing_in_sets = 0;  ///< published sets without this camera (a loss)
  /// missing_in_sets by why (indexed by MemberStatus: timeout, lost, overflow, skipped,
  /// disconnected, rejected; present, stopped and not_started stay 0).
  std::array<std::uint64_t, kMemberStatusCount> missing_by_status{};
  /// driver_lost by reason (indexed by drivers::LossReason).
  std::array<std::uint64_t, 4> driver_lost_by_reason{};
  /// Published sets without it at the take's edges: not_started or stopped (not a loss).
  std::uint64_t edge_sets = 0;
  std::uint64_t errors = 0;
  std::uint64_t disconnects = 0;
  std::uint64_t reconnects = 0;
  bool connected = true;
  std::string last_error;
  std::int64_t clock_offset_ns = 0;  ///< host minus device clock, as estimated
  std::uint32_t queue_depth = 0;
  std::uint32_t queue_high_water = 0;
  std::uint32_t queue_capacity = 0;
  std::uint32_t buffers_in_use = 0;
  std::uint32_t buffers_high_water = 0;
  std::uint32_t buffers = 0;
};

struct ConsumerStats {
  std::string name;
  bool lossless = false;
  std::uint64_t delivered = 0;      ///< lossless: sets queued to it; latest: sets taken
  std::uint64_t overflow_sets = 0;  ///< lossless: sets dropped for it (a fault)
  std::uint32_t backlog_high_water = 0;
  std::uint32_t queue_high_water = 0;
  std::uint64_t offered = 0;             ///< latest: sets put in its mailbox
  std::uint64_t skipped = 0;             ///< latest: replaced before it took them
  std::uint64_t incomplete_skipped = 0;  ///< latest: incomplete sets not offered
};

/// The bounds of RingStats::skew_histogram: 0.1 ms to 100 ms, about 2.5x apart.
inline constexpr std::array<std::int64_t, 10> kSkewBoundsNs = {
    100'000,   250'000,    500'000,    1'000'000,  2'500'000,
    5'000'000, 10'000'000, 25'000'000, 50'000'000, 100'000'000};

struct RingStats {
  std::uint64_t sets_complete = 0;
  std::uint64_t sets_incomplete = 0;
  /// Published by stop() or finish() still open and missing only cameras marked `stopped`: cut
  /// by the end of the capture, not incomplete.
  std::uint64_t sets_cut_at_stop = 0;
  /// From before the take started (FrameRing::mark_take_start) and missing only cameras marked
  /// `not_started`.
  std::uint64_t sets_cut_at_start = 0;
  std::uint64_t sets_skew_exceeded = 0;
  std::uint64_t sets_forced = 0;   ///< published early: a frame came beyond the window
  std::uint64_t keys_skipped = 0;  ///< set numbers no camera delivered anything for
  std::int64_t skew_p50_ns = 0;
  std::int64_t skew_p99_ns = 0;
  std::int64_t skew_max_ns = 0;
  /// The same skews (sets of two or more cameras) at kSkewBoundsNs, for /metrics.
  BoundedHistogram::Snapshot skew_histogram;
  std::uint32_t open_sets = 0;
  std::uint32_t open_sets_high_water = 0;
  std::uint32_t window = 0;
  std::uint32_t sets_in_use = 0;
  std::uint32_t sets_high_water = 0;
  std::uint32_t set_slots = 0;
  std::uint64_t set_pool_exhausted = 0;
  std::int64_t synchronizer_cpu_ns = 0;  ///< CPU time of the synchronizer thread so far
  std::vector<CameraStats> cameras;
  std::vector<ConsumerStats> consumers;
};

/// What one step() did.
struct StepResult {
  bool progress = false;  ///< took frames, published sets or moved held sets
  /// When the oldest open set times out (steady-clock nanoseconds), if one is open.
  std::optional<std::int64_t> next_deadline_ns;
};

class FrameRing {
 public:
  /// Builds the ring: every pool, queue, window and consumer is allocated here. An error names
  /// the field (`cameras[2].buffer_bytes`). Control thread.
  [[nodiscard]] static Result<std::unique_ptr<FrameRing>> create(FrameRingConfig config);
  /// Stops (if started). Every SetRef and FrameRef taken from the ring must be gone.
  ~FrameRing();
  FrameRing(const FrameRing&) = delete;
  FrameRing& operator=(const FrameRing&) = delete;

  /// Any thread: the configuration (camera ids filled in) and the number of cameras.
  [[nodiscard]] const FrameRingConfig& config() const noexcept { return config_; }
  [[nodiscard]] std::size_t camera_count() const noexcept { return ports_.size(); }
  /// Any thread: camera i's buffer pool and port, for its driver, and consumer i of each kind
  /// (in the order of config().lossless and config().latest), for its thread.
  [[nodiscard]] BufferPool& pool(std::size_t camera) noexcept { return *pools_[camera]; }
  [[nodiscard]] CameraPort& port(std::size_t camera) noexcept { return *ports_[camera]; }
  [[nodiscard]] LosslessConsumer& lossless(std::size_t i) noexcept { return *lossless_[i]; }
  [[nodiscard]] LatestConsumer& latest(std::size_t i) noexcept { return *latest_[i]; }

  /// Control thread: runs the synchronizer on its own thread. Refused when already started,
  /// stopped, or driven by step().
  [[nodiscard]] Result<void> start();
  /// Control thread: takes what is queued, publishes every open set (missing cameras: timeout),
  /// waits up to stop_drain_ns for lossless consumers to take what is held for them (the rest
  /// counts as overflow), closes the consumers and joins the thread. Stop the cameras first;
  /// idempotent.
  void stop();

  /// The synchronizer's work, for a caller that drives it (instead of start()): takes every
  /// queued frame, publishes the sets that are decided or past their deadline at `now_ns`
  /// (steady clock), and moves held sets to consumers that have room.
  StepResult step(std::int64_t now_ns);
  /// Caller-driven: step(now_ns), then publishes every open set regardless of its deadline.
  void finish(std::int64_t now_ns);
  /// Caller-driven: closes the consumers; sets still held back for a lossless one count as its
  /// overflow (call finish() first, and let it take what is queued).
  void close_consumers();

  /// Any thread: every camera is streaming from `host_ns` (steady clock) on. In a set from
  /// before it (its mean rig time, with a deadline's grace for the clock estimates to settle), a
  /// camera that had sent no frame yet is not_started, and a set missing only such cameras is
  /// counted as cut at start, not incomplete. Later, a camera that never started is missing like
  /// any other. Free-running cameras started one after another need it; triggered rigs do not.
  void mark_take_start(std::int64_t host_ns) noexcept {
    take_start_ns_.store(host_ns, std::memory_order_relaxed);
  }
  /// Any thread, before the first camera starts: the cameras are being started, and until
  /// mark_take_start every set is from the take's start. The first cameras' frames can fill and
  /// publish sets before the starting thread gets to mark the start (a loaded host): their
  /// cameras not yet streaming are not_started, not skipped.
  void mark_take_starting() noexcept {
    take_start_ns_.store(kTakeStarting, std::memory_order_relaxed);
  }

  /// Any thread. Allocates (names, vectors): not for the per-frame path.
  [[nodiscard]] RingStats stats() const;

  /// The steady clock, nanoseconds: the time base of deadlines. Any thread.
  [[nodiscard]] static std::int64_t now_ns() noexcept;

 private:
  friend class CameraPort;
  friend class LosslessConsumer;
  friend class LatestConsumer;

  struct CameraSync;  // synchronizer-side state of one camera
  struct OpenSet {
    SetRef set;
    std::int64_t deadline_ns = 0;
  };

  explicit FrameRing(FrameRingConfig config);
  void run();
  bool drain(std::int64_t now_ns);
  void place(std::size_t camera, CameraPort::Item&& item, std::int64_t now_ns);
  OpenSet* open_set(std::uint64_t key, std::int64_t now_ns);
  void mark_gap(std::size_t camera, std::uint64_t from, std::uint64_t to, MemberStatus why,
                std::int64_t now_ns);
  bool publish_ready(std::int64_t now_ns, bool everything);
  void publish_head(bool forced);
  void follow_phase(const RigFrameSet& set);
  void deliver(const SetRef& set);
  bool flush_backlogs();
  [[nodiscard]] bool decided(const RigFrameSet& set) const;
  void count_camera_reject(std::size_t camera);

  FrameRingConfig config_;
  // Declaration order is destruction order in reverse: what holds references goes first.
  std::vector<std::unique_ptr<BufferPool>> pools_;
  std::unique_ptr<SetPool> sets_;
  std::vector<std::unique_ptr<CameraPort>> ports_;
  std::vector<CameraSync> sync_;
  // Each camera's connection as seen at the start of the step, before its queue was drained:
  // when it says disconnected, every frame the camera sent before it went is already placed.
  std::vector<char> connected_;
  std::vector<double> times_;    // publish_head's scratch: the present frames' times
  std::vector<OpenSet> window_;  // indexed by key % window
  std::vector<std::unique_ptr<LosslessConsumer>> lossless_;
  std::vector<std::unique_ptr<LatestConsumer>> latest_;

  StepResult step_impl(std::int64_t now_ns);
  void close_all();
  void record_cpu_time() noexcept;

  // Synchronizer state (its thread, or the step() caller).
  bool keyed_ = false;          // the first frame fixed the key origin
  std::uint64_t next_key_ = 0;  // the next set to publish
  std::uint64_t end_key_ = 0;   // one past the highest key opened
  double grid_origin_ns_ = 0;   // timestamp grouping: rig time of slot 0
  std::uint32_t open_count_ = 0;
  bool stepped_ = false;
  bool finishing_ = false;  // finish() publishes what is open: missing cameras are `stopped`

  // Shared.
  Waker waker_;
  std::atomic<bool> stop_requested_{false};
  std::atomic<std::int64_t> cpu_ns_{0};
  std::thread thread_;
  bool started_ = false;
  bool stopped_ = false;
  DurationHistogram skew_;
  BoundedHistogram skew_bounded_{
      std::vector<std::int64_t>(kSkewBoundsNs.begin(), kSkewBoundsNs.end())};
  alignas(kCacheLine) std::atomic<std::uint64_t> sets_complete_{0};
  std::atomic<std::uint64_t> sets_incomplete_{0};
  std::atomic<std::uint64_t> sets_cut_at_stop_{0};
  std::atomic<std::uint64_t> sets_cut_at_start_{0};
  static constexpr std::int64_t kNoTakeStart = std::numeric_limits<std::int64_t>::min();
  static constexpr std::int64_t kTakeStarting = std::numeric_limits<std::int64_t>::max();
  std::atomic<std::int64_t> take_start_ns_{kNoTakeStart};
  std::atomic<std::uint64_t> sets_skew_exceeded_{0};
  std::atomic<std::uint64_t> sets_forced_{0};
  std::atomic<std::uint64_t> keys_skipped_{0};
  std::atomic<std::uint64_t> set_pool_exhausted_{0};
  std::atomic<std::uint32_t> open_sets_{0};
  std::atomic<std::uint32_t> open_sets_high_water_{0};
};

}  // namespace omnicap::pipeline
