#include "omnicap/pipeline/frame_ring.h"

#include <pthread.h>
#include <time.h>

#include <algorithm>
#include <bit>
#include <cassert>
#include <cmath>
#include <limits>
#include <utility>

#include <spdlog/spdlog.h>

namespace omnicap::pipeline {

namespace {

/// One writer: a plain load and store (no locked instruction) is enough.
template <typename T>
void bump(std::atomic<T>& counter, T by = 1) noexcept {
  counter.store(counter.load(std::memory_order_relaxed) + by, std::memory_order_relaxed);
}

template <typename T>
void raise_to(std::atomic<T>& high_water, T value) noexcept {
  if (value > high_water.load(std::memory_order_relaxed)) {
    high_water.store(value, std::memory_order_relaxed);
  }
}

std::chrono::steady_clock::time_point steady_at(std::int64_t ns) {
  return std::chrono::steady_clock::time_point(
      std::chrono::duration_cast<std::chrono::steady_clock::duration>(
          std::chrono::nanoseconds(ns)));
}

constexpr std::int64_t kIdleTickNs = 50'000'000;

}  // namespace

/// The synchronizer's view of one camera. Counters are atomics only so that stats() may read
/// them; the synchronizer is their one writer.
struct FrameRing::CameraSync {
  bool has_key = false;
  std::uint64_t last_key = 0;  // the highest set key the camera has spoken about
  ClockOffsetEstimator clock;
  std::atomic<std::int64_t> offset_ns{0};
  std::atomic<std::uint64_t> in_sets{0};
  std::atomic<std::uint64_t> late{0};
  std::atomic<std::uint64_t> rejected{0};
  std::atomic<std::uint64_t> duplicates{0};
  std::atomic<std::uint64_t> missing{0};
  std::atomic<std::uint64_t> at_edges{0};  // not in sets at the take's start or stop
  std::atomic<std::uint64_t> missing_by_status[kMemberStatusCount] = {};
};

// ---- CameraPort ---------------------------------------------------------------------------------

CameraPort::CameraPort(FrameRing& ring, std::size_t camera, std::string id, BufferPool& pool,
                       FrameIdSpace ids, std::uint32_t queue_capacity)
    : ring_(ring),
      camera_(camera),
      id_(std::move(id)),
      pool_(pool),
      queue_(queue_capacity),
      ids_(ids) {}

void CameraPort::on_frame(drivers::FrameBuffer buffer, const drivers::FrameInfo& info) noexcept {
  push(pool_.share(std::move(buffer), info));
}

void CameraPort::push(FrameRef frame) noexcept {
  if (!frame) return;
  assert(frame.pool() == &pool_ && "a frame from another camera's pool");
  bump(frames_);
  if (reset_ids_.load(std::memory_order_relaxed) &&
      reset_ids_.exchange(false, std::memory_order_acquire)) {
    ids_.reset();
    reconnect_pending_ = true;
  }
  const FrameIdTracker::Step step = ids_.observe(frame.info().frame_id);
  if (step.missing > 0) bump(id_gaps_, step.missing);
  if (step.restarted) bump(id_restarts_);
  if (step.repeated) bump(repeats_);
  missing_run_ += step.missing;

  Item item;
  item.frame = std::move(frame);
  item.ids_missing_before = static_cast<std::uint32_t>(
      std::min<std::uint64_t>(missing_run_, std::numeric_limits<std::uint32_t>::max()));
  item.dropped_before = dropped_run_;
  item.reconnected = reconnect_pending_;
  if (queue_.try_push(std::move(item))) {
    missing_run_ = 0;
    dropped_run_ = 0;
    reconnect_pending_ = false;
    raise_to(queue_high_water_, static_cast<std::uint32_t>(queue_.size()));
    ring_.waker_.notify();
  } else {
    // The synchronizer is behind: drop here, counted here, and tell the next frame's set.
    bump(overflow_);
    ++dropped_run_;
  }  // a dropped item's FrameRef goes out of scope here: the buffer returns to the pool
}

void CameraPort::on_lost(const drivers::FrameLoss& loss) noexcept {
  driver_lost_.fetch_add(loss.count, std::memory_order_relaxed);
  const auto reason = static_cast<std::size_t>(loss.reason);
  if (reason < std::size(driver_lost_by_reason_)) {
    driver_lost_by_reason_[reason].fetch_add(loss.count, std::memory_order_relaxed);
  }
}

void CameraPort::on_error(const drivers::CameraError& error) noexcept {
  errors_.fetch_add(1, std::memory_order_relaxed);
  try {
    std::lock_guard<std::mutex> lock(error_mutex_);
    last_error_ = error.message;
    spdlog::warn("{}: {}{}", id_, error.message,
                 error.connection_lost ? " (connection lost; sets stop waiting for it)" : "");
  } catch (...) {  // logging must not take a driver thread down
  }
  if (error.connection_lost) {
    disconnects_.fetch_add(1, std::memory_order_relaxed);
    connected_.store(false, std::memory_order_release);
    ring_.waker_.notify();
  }
}

void CameraPort::on_back() noexcept {
  reconnects_.fetch_add(1, std::memory_order_relaxed);
  reset_ids_.store(true, std::memory_order_release);
  connected_.store(true, std::memory_order_release);
  try {
    spdlog::info("{}: back", id_);
  } catch (...) {
  }
  ring_.waker_.notify();
}

// ---- Consumers ----------------------------------------------------------------------------------

LosslessConsumer::LosslessConsumer(FrameRing& ring, LosslessOptions options)
    : ring_(ring),
      options_(std::move(options)),
      queue_(options_.queue_capacity),
      backlog_(options_.backlog) {}

std::optional<LosslessConsumer::Delivery> LosslessConsumer::try_pop() noexcept {
  std::optional<Delivery> d = queue_.try_pop();
  // Room again: the synchronizer may hold sets for us (a notification per set, not per frame).
  if (d) ring_.waker_.notify();
  return d;
}

std::optional<LosslessConsumer::Delivery> LosslessConsumer::pop_wait(
    std::chrono::nanoseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  for (;;) {
    waker_.consume();
    if (std::optional<Delivery> d = try_pop()) return d;
    if (closed()) return try_pop();  // what was queued before closing is visible now
    if (std::chrono::steady_clock::now() >= deadline) return std::nullopt;
    waker_.wait_until(deadline);
  }
}

std::optional<SetRef> LatestConsumer::take() noexcept {
  const std::uint32_t raw = mailbox_.exchange(0, std::memory_order_acq_rel);
  if (raw == 0) return std::nullopt;
  bump(taken_);
  return ring_.sets_->from_raw(raw - 1);
}

// ---- FrameRing ----------------------------------------------------------------------------------

std::int64_t FrameRing::now_ns() noexcept {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

Result<std::unique_ptr<FrameRing>> FrameRing::create(FrameRingConfig config) {
  if (config.cameras.empty()) return fail("cameras", "a ring needs at least one camera");
  if (config.cameras.size() > 4096) return fail("cameras", "more than 4096 cameras");
  for (std::size_t i = 0; i < config.cameras.size(); ++i) {
    RingCamera& c = config.cameras[i];
    const std::string where = "cameras[" + std::to_string(i) + "]";
    if (c.id.empty()) c.id = "cam" + std::to_string(i);
    if (c.buffers == 0 || c.buffers > 65536) {
      return fail(where + ".buffers", std::to_string(c.buffers) + " is outside 1..65536");
    }
    if (c.buffer_bytes == 0) return fail(where + ".buffer_bytes", "must be positive");
  }
  if (config.group_by == GroupBy::timestamp && config.frame_period_ns <= 0) {
    return fail("frame_period_ns", "must be positive for timestamp grouping");
  }
  if (config.tolerance_ns < 0) return fail("tolerance_ns", "must not be negative");
  if (config.deadline_ns <= 0) return fail("deadline_ns", "must be positive");
  if (config.queue_capacity < 2 || config.queue_capacity > (1u << 20)) {
    return fail("queue_capacity", std::to_string(config.queue_capacity) + " is outside 2..2^20");
  }
  if (config.window == 0 || config.window > (1u << 16)) {
    return fail("window", std::to_string(config.window) + " is outside 1..65536");
  }
  if (!(config.phase_gain >= 0 && config.phase_gain <= 1)) {
    return fail("phase_gain", "must be in [0, 1]");
  }
  if (!(config.offset_rise_gain > 0 && config.offset_rise_gain <= 1)) {
    return fail("offset_rise_gain", "must be in (0, 1]");
  }
  for (std::size_t i = 0; i < config.lossless.size(); ++i) {
    if (config.lossless[i].queue_capacity == 0 || config.lossless[i].queue_capacity > (1u << 16)) {
      return fail("lossless[" + std::to_string(i) + "].queue_capacity", "is outside 1..65536");
    }
    if (config.lossless[i].backlog > (1u << 16)) {
      return fail("lossless[" + std::to_string(i) + "].backlog", "is above 65536");
    }
  }
  return std::unique_ptr<FrameRing>(new FrameRing(std::move(config)));
}

FrameRing::FrameRing(FrameRingConfig config) : config_(std::move(config)) {
  const std::size_t n = config_.cameras.size();
  pools_.reserve(n);
  ports_.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    const RingCamera& c = config_.cameras[i];
    pools_.push_back(std::move(*BufferPool::create(c.id, c.buffers, c.buffer_bytes)));
  }
  // Every set that can exist at once: the open window, each lossless consumer's queue, backlog
  // and the one it holds, each mailbox and the one its consumer holds, and some to spare.
  std::uint64_t slots = config_.window + config_.extra_sets + 1;
  for (const LosslessOptions& l : config_.lossless) {
    slots += std::bit_ceil(std::max<std::uint32_t>(l.queue_capacity, 2)) + l.backlog + 1;
  }
  slots += 2 * config_.latest.size();
  sets_ = std::make_unique<SetPool>(static_cast<std::uint32_t>(slots), n);
  for (std::size_t i = 0; i < n; ++i) {
    const RingCamera& c = config_.cameras[i];
    ports_.push_back(std::unique_ptr<CameraPort>(
        new CameraPort(*this, i, c.id, *pools_[i], c.frame_ids, config_.queue_capacity)));
  }
  sync_ = std::vector<CameraSync>(n);
  connected_.assign(n, 1);
  times_.assign(n, 0.0);
  for (CameraSync& s : sync_) s.clock = ClockOffsetEstimator(config_.offset_rise_gain);
  window_.resize(config_.window);
  for (const LosslessOptions& l : config_.lossless) {
    lossless_.push_back(std::unique_ptr<LosslessConsumer>(new LosslessConsumer(*this, l)));
  }
  for (const LatestOptions& l : config_.latest) {
    latest_.push_back(std::unique_ptr<LatestConsumer>(new LatestConsumer(*this, l)));
  }
}

FrameRing::~FrameRing() {
  stop();
  // Mailboxes hold plain set numbers: give those references back while the set pool lives. The
  // rest (queues, backlogs, the window) are SetRefs and FrameRefs the members' destructors drop,
  // consumers before sets before pools.
  for (auto& l : latest_) (void)l->take();
}

Result<void> FrameRing::start() {
  if (started_) return fail("frame ring", "already started");
  if (stepped_) return fail("frame ring", "driven by step(); cannot also run a thread");
  started_ = true;
  thread_ = std::thread([this] { run(); });
  return {};
}

void FrameRing::stop() {
  if (!started_ || stopped_) return;
  stopped_ = true;
  stop_requested_.store(true, std::memory_order_release);
  waker_.notify();
  thread_.join();
}

void FrameRing::record_cpu_time() noexcept {
  timespec ts{};
  if (clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts) == 0) {
    cpu_ns_.store(static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec,
                  std::memory_order_relaxed);
  }
}

void FrameRing::run() {
  std::uint32_t busy_rounds = 0;
  for (;;) {
    waker_.consume();
    const bool stopping = stop_requested_.load(std::memory_order_acquire);
    const std::int64_t now = now_ns();
    const StepResult r = step_impl(now);
    if (stopping) break;
    if (r.progress) {
      if (++busy_rounds % 1024 == 0) record_cpu_time();
      continue;
    }
    record_cpu_time();
    std::int64_t wake = now + kIdleTickNs;
    if (r.next_deadline_ns) wake = std::min(wake, *r.next_deadline_ns);
    waker_.wait_until(steady_at(wake));
  }
  finish(now_ns());
  // Give lossless consumers time to take what is held for them.
  const std::int64_t until = now_ns() + config_.stop_drain_ns;
  for (;;) {
    waker_.consume();
    flush_backlogs();
    bool held = false;
    for (const auto& l : lossless_) held = held || l->backlog_size_ > 0;
    const std::int64_t now = now_ns();
    if (!held || now >= until) break;
    waker_.wait_until(steady_at(std::min(until, now + kIdleTickNs)));
  }
  close_all();
  record_cpu_time();
}

void FrameRing::close_all() {
  for (auto& l : lossless_) {
    if (l->backlog_size_ > 0) {
      bump(l->overflow_sets_, static_cast<std::uint64_t>(l->backlog_size_));
      spdlog::error("{}: stopped with {} sets it never took", l->name(), l->backlog_size_);
      for (; l->backlog_size_ > 0; --l->backlog_size_) {
        l->backlog_[l->backlog_head_] = {};
        l->backlog_head_ = (l->backlog_head_ + 1) % l->backlog_.size();
      }
    }
    l->closed_.store(true, std::memory_order_release);
    l->waker_.notify();
  }
}

void FrameRing::close_consumers() {
  close_all();
}

StepResult FrameRing::step(std::int64_t now_ns) {
  assert(!started_ && "step() on a ring that runs its own thread");
  stepped_ = true;
  return step_impl(now_ns);
}

void FrameRing::finish(std::int64_t now_ns) {
  step_impl(now_ns);
  finishing_ = true;
  publish_ready(now_ns, true);
  finishing_ = false;
  flush_backlogs();
}

StepResult FrameRing::step_impl(std::int64_t now_ns) {
  StepResult r;
  for (std::size_t c = 0; c < ports_.size(); ++c) connected_[c] = ports_[c]->connected() ? 1 : 0;
  r.progress = drain(now_ns);
  r.progress = publish_ready(now_ns, false) || r.progress;
  r.progress = flush_backlogs() || r.progress;
  if (next_key_ < end_key_) {
    const OpenSet& head = window_[next_key_ % window_.size()];
    if (head.set) r.next_deadline_ns = head.deadline_ns;
  }
  return r;
}

bool FrameRing::drain(std::int64_t now_ns) {
  bool any = false;
  for (std::size_t c = 0; c < ports_.size(); ++c) {
    SpscQueue<CameraPort::Item>& q = ports_[c]->queue_;
    // At most one queue's worth per round, so that one busy camera cannot starve the others.
    for (std::size_t k = q.capacity(); k > 0; --k) {
      std::optional<CameraPort::Item> item = q.try_pop();
      if (!item) break;
      any = true;
      place(c, std::move(*item), now_ns);
    }
  }
  return any;
}

void FrameRing::count_camera_reject(std::size_t camera) {
  bump(sync_[camera].rejected);
}

FrameRing::OpenSet* FrameRing::open_set(std::uint64_t key, std::int64_t now_ns) {
  OpenSet& os = window_[key % window_.size()];
  if (os.set) {
    assert(os.set->sequence() == key);
    return &os;
  }
  std::optional<SetRef> ref = sets_->acquire();
  if (!ref) {
    bump(set_pool_exhausted_);
    return nullptr;
  }
  sets_->mutable_set(*ref).sequence_ = key;
  os.set = std::move(*ref);
  os.deadline_ns = now_ns + config_.deadline_ns;
  ++open_count_;
  open_sets_.store(open_count_, std::memory_order_relaxed);
  raise_to(open_sets_high_water_, open_count_);
  end_key_ = std::max(end_key_, key + 1);
  return &os;
}

void FrameRing::mark_gap(std::size_t camera, std::uint64_t from, std::uint64_t to, MemberStatus why,
                         std::int64_t now_ns) {
  for (std::uint64_t k = std::max(from, next_key_); k < to; ++k) {
    OpenSet* os = open_set(k, now_ns);
    if (os == nullptr) continue;
    SetMember& m = sets_->mutable_set(os->set).members_[camera];
    if (m.status == MemberStatus::timeout) m.status = why;
  }
}

void FrameRing::place(std::size_t camera, CameraPort::Item&& item, std::int64_t now_ns) {
  CameraSync& cs = sync_[camera];
  const drivers::FrameInfo& info = item.frame.info();
  if (item.reconnected) cs.clock.reset();  // a camera that came back may have reset its clock
  const std::int64_t rig_time =
      config_.clock == ClockDomain::shared
          ? info.device_timestamp_ns
          : cs.clock.update(info.device_timestamp_ns, info.host_timestamp_ns);
  cs.offset_ns.store(config_.clock == ClockDomain::shared ? 0 : cs.clock.offset_ns(),
                     std::memory_order_relaxed);

  // The frame's key, and whether it fits its slot.
  std::uint64_t key = 0;
  bool within_tolerance = true;
  if (config_.group_by == GroupBy::trigger_sequence) {
    if (!info.trigger_sequence) {
      count_camera_reject(camera);
      return;
    }
    key = *info.trigger_sequence;
    if (!keyed_) {
      keyed_ = true;
      next_key_ = end_key_ = key;
    }
  } else {
    if (!keyed_) {
      keyed_ = true;
      grid_origin_ns_ = static_cast<double>(rig_time);
      next_key_ = end_key_ = 0;
    }
    const double period = static_cast<double>(config_.frame_period_ns);
    const double slot = std::nearbyint((static_cast<double>(rig_time) - grid_origin_ns_) / period);
    if (slot < static_cast<double>(next_key_)) {
      bump(cs.late);
      return;
    }
    key = static_cast<std::uint64_t>(slot);
    const double residual = static_cast<double>(rig_time) - (grid_origin_ns_ + slot * period);
    within_tolerance = std::abs(residual) <= static_cast<double>(config_.tolerance_ns);
  }
  if (key < next_key_) {
    bump(cs.late);
    return;
  }

  // Keep the key inside the window: publish the oldest sets early if need be.
  const std::uint64_t window = window_.size();
  while (key >= next_key_ + window) {
    if (open_count_ == 0) {
      // Nothing open: jump over the keys nobody delivered anything for.
      const std::uint64_t first = key - window + 1;
      bump(keys_skipped_, first - next_key_);
      next_key_ = first;
      end_key_ = std::max(end_key_, next_key_);
      break;
    }
    publish_head(true);
  }

  // What this frame says about the sets the camera skipped since its previous one.
  const std::uint64_t from = cs.has_key ? cs.last_key + 1 : next_key_;
  if (key > from) {
    // Sets before a camera's very first frame: it had not begun (publish_head checks that they
    // are from the start of the take).
    const MemberStatus why = !cs.has_key                   ? MemberStatus::not_started
                             : item.dropped_before > 0     ? MemberStatus::overflow
                             : item.ids_missing_before > 0 ? MemberStatus::lost
                             : item.reconnected            ? MemberStatus::disconnected
                                                           : MemberStatus::skipped;
    mark_gap(camera, from, key, why, now_ns);
  }
  if (!cs.has_key || key > cs.last_key) {
    cs.has_key = true;
    cs.last_key = key;
  }

  OpenSet* os = open_set(key, now_ns);
  if (os == nullptr) {
    count_camera_reject(camera);
    return;
  }
  RigFrameSet& set = sets_->mutable_set(os->set);
  SetMember& m = set.members_[camera];
  if (m.status == MemberStatus::present) {
    // Counted as a duplicate only: each frame is in exactly one of the camera's counts.
    bump(cs.duplicates);
    return;
  }
  if (!within_tolerance) {
    m.status = MemberStatus::rejected;
    m.rig_time_ns = rig_time;  // where the camera is: the grid's phase follows it too
    count_camera_reject(camera);
    return;
  }
  m.frame = std::move(item.frame);
  m.status = MemberStatus::present;
  m.rig_time_ns = rig_time;
  ++set.present_;
}

bool FrameRing::decided(const RigFrameSet& set) const {
  for (std::size_t c = 0; c < set.members_.size(); ++c) {
    if (set.members_[c].status == MemberStatus::timeout && connected_[c] != 0) return false;
  }
  return true;
}

bool FrameRing::publish_ready(std::int64_t now_ns, bool everything) {
  bool progress = false;
  while (next_key_ < end_key_) {
    OpenSet& os = window_[next_key_ % window_.size()];
    if (os.set && !everything && now_ns < os.deadline_ns && !decided(*os.set)) break;
    publish_head(false);
    progress = true;
  }
  return progress;
}

// The grid's phase follows the cameras: the median of their times in a published set, so that
// one camera drifting off (a bad clock) cannot drag the grid away from the others. Frames refused
// for being off their slot count too: when most of the rig's cameras are off (the grid was
// anchored to a first frame that came late, and its offset estimate then dropped), the grid moves
// to them at once instead of rejecting the whole take. A set that holds no frame but a minority
// of refused ones (the others late on a loaded host: the drifting camera alone) moves it not at
// all: jumping to the drifting camera would refuse every other camera's frames until the grid
// came back, a dozen sets (FrameRing.ASetHoldingOnlyARefusedFrameDoesNotMoveTheGrid).
void FrameRing::follow_phase(const RigFrameSet& set) {
  std::size_t n = 0;
  for (const SetMember& m : set.members_) {
    if (m.status == MemberStatus::present || m.status == MemberStatus::rejected) {
      times_[n++] = static_cast<double>(m.rig_time_ns);
    }
  }
  if (n == 0) return;
  if (set.present_ == 0 && 2 * n <= set.members_.size()) return;
  const auto middle = times_.begin() + static_cast<std::ptrdiff_t>(n / 2);
  std::nth_element(times_.begin(), middle, times_.begin() + static_cast<std::ptrdiff_t>(n));
  double median = *middle;
  if (n % 2 == 0) median = (median + *std::max_element(times_.begin(), middle)) / 2;
  const double residual =
      median - (grid_origin_ns_ +
                static_cast<double>(set.sequence_) * static_cast<double>(config_.frame_period_ns));
  grid_origin_ns_ += (set.present_ == 0 ? 1.0 : config_.phase_gain) * residual;
}

void FrameRing::publish_head(bool forced) {
  OpenSet& os = window_[next_key_ % window_.size()];
  ++next_key_;
  if (!os.set) {
    bump(keys_skipped_);
    return;
  }
  RigFrameSet& set = sets_->mutable_set(os.set);
  std::int64_t lo = std::numeric_limits<std::int64_t>::max();
  std::int64_t hi = std::numeric_limits<std::int64_t>::min();
  double sum = 0;
  for (const SetMember& m : set.members_) {
    if (m.status != MemberStatus::present) continue;
    lo = std::min(lo, m.rig_time_ns);
    hi = std::max(hi, m.rig_time_ns);
    sum += static_cast<double>(m.rig_time_ns);
  }
  // A camera that had sent nothing yet is not_started in a set from the take's start: before
  // every camera was streaming (mark_take_start), give or take a deadline for the first frames
  // to come (rig times carry the transfer latency until the clock estimates settle); and in every
  // set published while the cameras are still being started (mark_take_starting). Later, or
  // without a take start, it is a loss like any other.
  const std::int64_t take_start = take_start_ns_.load(std::memory_order_relaxed);
  const bool at_take_start =
      take_start == kTakeStarting ||
      (take_start != kNoTakeStart && set.present_ > 0 &&
       sum / static_cast<double>(set.present_) <
           static_cast<double>(take_start) + static_cast<double>(config_.deadline_ns));
  MemberStatus edge = MemberStatus::present;  // what every missing camera is, if all the same
  for (std::size_t c = 0; c < set.members_.size(); ++c) {
    SetMember& m = set.members_[c];
    if (m.status == MemberStatus::present) {
      bump(sync_[c].in_sets);
      continue;
    }
    if (m.status == MemberStatus::timeout && !sync_[c].has_key)
      m.status = MemberStatus::not_started;
    if (m.status == MemberStatus::not_started && !at_take_start) {
      m.status = sync_[c].has_key ? MemberStatus::skipped : MemberStatus::timeout;
    }
    if (m.status == MemberStatus::timeout && connected_[c] == 0) {
      m.status = MemberStatus::disconnected;
    } else if (m.status == MemberStatus::timeout && finishing_) {
      m.status = MemberStatus::stopped;
    }
    const bool at_edge = m.status == MemberStatus::not_started || m.status == MemberStatus::stopped;
    edge = edge == MemberStatus::present && at_edge ? m.status
           : at_edge && edge == m.status            ? edge
                                                    : MemberStatus::timeout;
    bump(at_edge ? sync_[c].at_edges : sync_[c].missing);
    if (!at_edge) bump(sync_[c].missing_by_status[static_cast<std::size_t>(m.status)]);
  }
  if (set.present_ > 0) {
    set.time_ns_ = static_cast<std::int64_t>(sum / static_cast<double>(set.present_));
    set.skew_ns_ = hi - lo;
    if (set.present_ >= 2) {
      skew_.record(set.skew_ns_);
      skew_bounded_.record(set.skew_ns_);
    }
  }
  if (config_.group_by == GroupBy::timestamp) {
    follow_phase(set);
  } else if (set.present_ > 0 && set.skew_ns_ > config_.tolerance_ns) {
    set.skew_exceeded_ = true;
    bump(sets_skew_exceeded_);
  }
  bump(set.complete()                      ? sets_complete_
       : edge == MemberStatus::not_started ? sets_cut_at_start_
       : edge == MemberStatus::stopped     ? sets_cut_at_stop_
                                           : sets_incomplete_);
  if (forced) bump(sets_forced_);
  SetRef published = std::move(os.set);
  --open_count_;
  open_sets_.store(open_count_, std::memory_order_relaxed);
  deliver(published);
}

void FrameRing::deliver(const SetRef& set) {
  const bool complete = set->complete();
  for (auto& lp : lossless_) {
    LosslessConsumer& l = *lp;
    LosslessConsumer::Delivery d{set, l.lost_run_};
    if (l.backlog_size_ == 0 && l.queue_.try_push(std::move(d))) {
      l.lost_run_ = 0;
      bump(l.delivered_);
      raise_to(l.queue_high_water_, static_cast<std::uint32_t>(l.queue_.size()));
      l.waker_.notify();
    } else if (l.backlog_size_ < l.backlog_.size()) {
      // Back-pressure: hold it, in order, until the consumer has room. (try_push moves from d
      // only when it succeeds.)
      // NOLINTNEXTLINE(bugprone-use-after-move)
      l.backlog_[(l.backlog_head_ + l.backlog_size_) % l.backlog_.size()] = std::move(d);
      ++l.backlog_size_;
      l.lost_run_ = 0;
      raise_to(l.backlog_high_water_, static_cast<std::uint32_t>(l.backlog_size_));
    } else {
      // Overflow anyway: the whole set is lost to this consumer. A fault, loud and counted.
      ++l.lost_run_;
      bump(l.overflow_sets_);
      const std::uint64_t n = l.overflow_sets_.load(std::memory_order_relaxed);
      if (std::has_single_bit(n)) {
        spdlog::error(
            "{}: FAULT: lossless consumer fell behind; set {} dropped whole ({} sets lost so "
            "far; queue {} + backlog {} full)",
            l.name(), set->sequence(), n, l.queue_.capacity(), l.backlog_.size());
      }
    }
  }
  for (auto& lp : latest_) {
    LatestConsumer& l = *lp;
    if (l.options_.complete_only && !complete) {
      bump(l.incomplete_skipped_);
      continue;
    }
    SetRef copy = set;
    const std::uint32_t raw = SetPool::into_raw(std::move(copy)) + 1;
    bump(l.offered_);
    const std::uint32_t old = l.mailbox_.exchange(raw, std::memory_order_acq_rel);
    if (old != 0) {
      bump(l.skipped_);
      sets_->from_raw(old - 1).reset();
    }
  }
}

bool FrameRing::flush_backlogs() {
  bool progress = false;
  for (auto& lp : lossless_) {
    LosslessConsumer& l = *lp;
    while (l.backlog_size_ > 0) {
      LosslessConsumer::Delivery& d = l.backlog_[l.backlog_head_];
      if (!l.queue_.try_push(std::move(d))) break;
      d = {};
      l.backlog_head_ = (l.backlog_head_ + 1) % l.backlog_.size();
      --l.backlog_size_;
      bump(l.delivered_);
      raise_to(l.queue_high_water_, static_cast<std::uint32_t>(l.queue_.size()));
      l.waker_.notify();
      progress = true;
    }
  }
  return progress;
}

RingStats FrameRing::stats() const {
  RingStats s;
  s.sets_complete = sets_complete_.load(std::memory_order_relaxed);
  s.sets_incomplete = sets_incomplete_.load(std::memory_order_relaxed);
  s.sets_cut_at_stop = sets_cut_at_stop_.load(std::memory_order_relaxed);
  s.sets_cut_at_start = sets_cut_at_start_.load(std::memory_order_relaxed);
  s.sets_skew_exceeded = sets_skew_exceeded_.load(std::memory_order_relaxed);
  s.sets_forced = sets_forced_.load(std::memory_order_relaxed);
  s.keys_skipped = keys_skipped_.load(std::memory_order_relaxed);
  s.skew_p50_ns = skew_.quantile(0.5);
  s.skew_p99_ns = skew_.quantile(0.99);
  s.skew_max_ns = skew_.max();
  s.skew_histogram = skew_bounded_.snapshot();
  s.open_sets = open_sets_.load(std::memory_order_relaxed);
  s.open_sets_high_water = open_sets_high_water_.load(std::memory_order_relaxed);
  s.window = static_cast<std::uint32_t>(window_.size());
  s.sets_in_use = sets_->in_use();
  s.sets_high_water = sets_->high_water();
  s.set_slots = sets_->count();
  s.set_pool_exhausted = set_pool_exhausted_.load(std::memory_order_relaxed);
  s.synchronizer_cpu_ns = cpu_ns_.load(std::memory_order_relaxed);
  for (std::size_t c = 0; c < ports_.size(); ++c) {
    const CameraPort& p = *ports_[c];
    const CameraSync& y = sync_[c];
    const BufferPool& pool = *pools_[c];
    CameraStats cs;
    cs.id = p.id_;
    cs.frames = p.frames_.load(std::memory_order_relaxed);
    cs.in_sets = y.in_sets.load(std::memory_order_relaxed);
    cs.id_gaps = p.id_gaps_.load(std::memory_order_relaxed);
    cs.id_restarts = p.id_restarts_.load(std::memory_order_relaxed);
    cs.repeated_ids = p.repeats_.load(std::memory_order_relaxed);
    cs.driver_lost = p.driver_lost_.load(std::memory_order_relaxed);
    cs.driver_lost_no_buffer =
        p.driver_lost_by_reason_[static_cast<std::size_t>(drivers::LossReason::no_buffer)].load(
            std::memory_order_relaxed);
    cs.pool_exhausted = pool.exhausted();
    cs.overflow = p.overflow_.load(std::memory_order_relaxed);
    cs.late = y.late.load(std::memory_order_relaxed);
    cs.rejected = y.rejected.load(std::memory_order_relaxed);
    cs.duplicates = y.duplicates.load(std::memory_order_relaxed);
    cs.missing_in_sets = y.missing.load(std::memory_order_relaxed);
    for (std::size_t k = 0; k < kMemberStatusCount; ++k) {
      cs.missing_by_status[k] = y.missing_by_status[k].load(std::memory_order_relaxed);
    }
    for (std::size_t k = 0; k < cs.driver_lost_by_reason.size(); ++k) {
      cs.driver_lost_by_reason[k] = p.driver_lost_by_reason_[k].load(std::memory_order_relaxed);
    }
    cs.edge_sets = y.at_edges.load(std::memory_order_relaxed);
    cs.errors = p.errors_.load(std::memory_order_relaxed);
    cs.disconnects = p.disconnects_.load(std::memory_order_relaxed);
    cs.reconnects = p.reconnects_.load(std::memory_order_relaxed);
    cs.connected = p.connected();
    {
      std::lock_guard<std::mutex> lock(p.error_mutex_);
      cs.last_error = p.last_error_;
    }
    cs.clock_offset_ns = y.offset_ns.load(std::memory_order_relaxed);
    cs.queue_depth = static_cast<std::uint32_t>(p.queue_.size());
    cs.queue_high_water = p.queue_high_water_.load(std::memory_order_relaxed);
    cs.queue_capacity = static_cast<std::uint32_t>(p.queue_.capacity());
    cs.buffers_in_use = pool.in_use();
    cs.buffers_high_water = pool.in_use_high_water();
    cs.buffers = pool.count();
    s.cameras.push_back(std::move(cs));
  }
  for (const auto& l : lossless_) {
    ConsumerStats c;
    c.name = l->name();
    c.lossless = true;
    c.delivered = l->delivered_.load(std::memory_order_relaxed);
    c.overflow_sets = l->overflow_sets_.load(std::memory_order_relaxed);
    c.backlog_high_water = l->backlog_high_water_.load(std::memory_order_relaxed);
    c.queue_high_water = l->queue_high_water_.load(std::memory_order_relaxed);
    s.consumers.push_back(std::move(c));
  }
  for (const auto& l : latest_) {
    ConsumerStats c;
    c.name = l->name();
    c.delivered = l->taken_.load(std::memory_order_relaxed);
    c.offered = l->offered_.load(std::memory_order_relaxed);
    c.skipped = l->skipped_.load(std::memory_order_relaxed);
    c.incomplete_skipped = l->incomplete_skipped_.load(std::memory_order_relaxed);
    s.consumers.push_back(std::move(c));
  }
  return s;
}

}  // namespace omnicap::pipeline
