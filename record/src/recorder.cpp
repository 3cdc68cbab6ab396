// The lossless recorder (recorder.h).

#include "omnicap/record/recorder.h"

#include <fcntl.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <ctime>

#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <nlohmann/json.hpp>

#include "omnicap/record/take.h"
#include "omnicap/record/take_format.h"

namespace omnicap::record {

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

constexpr std::size_t kBlocks = 4;  // allocated at create(); more as write_queue_bytes allows

std::int64_t steady_ns() {
  return pipeline::FrameRing::now_ns();
}

std::uint64_t free_bytes(const fs::path& dir) {
  struct statvfs v {};
  if (::statvfs(dir.c_str(), &v) != 0) return 0;
  return static_cast<std::uint64_t>(v.f_bavail) * v.f_frsize;
}

std::span<const std::byte> bytes_of(const std::string& s) {
  return {reinterpret_cast<const std::byte*>(s.data()), s.size()};
}

Result<void> make_reserve(const fs::path& dir, std::uint64_t bytes) {
  if (bytes == 0) return {};
  const fs::path p = dir / kReserveFile;
  const int fd = ::open(p.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return fail(p.string(), std::string("cannot create: ") + std::strerror(errno));
  const int err = ::posix_fallocate(fd, 0, static_cast<off_t>(bytes));
  ::close(fd);
  if (err != 0) {
    ::unlink(p.c_str());
    return fail(dir.string(),
                fmt::format("cannot reserve {} bytes: {}", bytes, std::strerror(err)));
  }
  return {};
}

}  // namespace

Recorder::Recorder(pipeline::LosslessConsumer& input, RecorderOptions options)
    : input_(input),
      options_(std::move(options)),
      builder_(camera_channel_id(options_.camera_ids.size()), options_.compression),
      events_builder_(calibration_channel_id(options_.camera_ids.size()), options_.compression) {}

Recorder::~Recorder() {
  if (started_ && !finished_) (void)finish();
}

Result<std::unique_ptr<Recorder>> Recorder::create(pipeline::LosslessConsumer& input,
                                                   RecorderOptions options) {
  if (options.camera_ids.empty()) return fail("recorder", "no cameras");
  if (options.camera_ids.size() > kMaxCameras) return fail("recorder", "too many cameras");
  if (!options.geometry.empty()) {
    if (options.geometry.size() != options.camera_ids.size()) {
      return fail("recorder", fmt::format("geometry: {} cameras, the ring has {}",
                                          options.geometry.size(), options.camera_ids.size()));
    }
    for (std::size_t i = 0; i < options.geometry.size(); ++i) {
      if (options.geometry[i].id != options.camera_ids[i]) {
        return fail("recorder", fmt::format("geometry: camera {} is '{}', the ring's is '{}'", i,
                                            options.geometry[i].id, options.camera_ids[i]));
      }
    }
  }
  const auto memory = static_cast<std::uint64_t>(::sysconf(_SC_PHYS_PAGES)) *
                      static_cast<std::uint64_t>(::sysconf(_SC_PAGESIZE));
  if (options.write_queue_bytes > memory / 2) {
    return fail("recorder", fmt::format("write_queue_bytes: {} MiB is more than half this host's "
                                        "memory ({} MiB)",
                                        options.write_queue_bytes >> 20, memory >> 20));
  }
  std::error_code ec;
  const fs::path dir = options.take_dir;
  if (fs::exists(dir, ec) && !(fs::is_directory(dir, ec) && fs::is_empty(dir, ec))) {
    return fail(dir.string(),
                "already exists and is not an empty directory (a take is never "
                "overwritten)");
  }
  fs::create_directories(dir, ec);
  if (ec) return fail(dir.string(), "cannot create: " + ec.message());
  std::unique_ptr<Recorder> r(new Recorder(input, std::move(options)));
  const RecorderOptions& o = r->options_;
  r->shards_.push_back({fs::absolute(dir), true});
  for (const auto& s : o.shards) {
    const fs::path d = fs::absolute(s) / fs::absolute(dir).filename();
    fs::create_directories(d, ec);
    if (ec) return fail(d.string(), "cannot create the shard's take directory: " + ec.message());
    r->shards_.push_back({d, true});
  }
  for (const auto& s : r->shards_) {
    auto reserved = make_reserve(s.dir, o.reserve_bytes);
    if (!reserved) return tl::unexpected(reserved.error());
  }
  const auto wall = std::chrono::system_clock::now();
  r->clock_offset_ns_ =
      std::chrono::duration_cast<std::chrono::nanoseconds>(wall.time_since_epoch()).count() -
      steady_ns();
  const std::time_t t = std::chrono::system_clock::to_time_t(wall);
  std::tm tm{};
  ::gmtime_r(&t, &tm);
  r->take_id_ =
      fmt::format("{:04d}{:02d}{:02d}T{:02d}{:02d}{:02d}Z-{}", tm.tm_year + 1900, tm.tm_mon + 1,
                  tm.tm_mday, tm.tm_hour, tm.tm_min, tm.tm_sec, ::getpid());
  // The take's folder names its files only relative to itself; a shard on another disk is named
  // for messages only, and holds a take.json of its own that says whose shard it is.
  r->manifest_.take_id = r->take_id_;
  for (std::size_t i = 1; i < r->shards_.size(); ++i) {
    r->manifest_.external_shards.push_back(r->shards_[i].dir.string());
    TakeManifest shard;
    shard.take_id = r->take_id_;
    shard.role = "shard";
    auto m = write_manifest(r->shards_[i].dir, shard);
    if (!m) return tl::unexpected(m.error());
  }
  auto m = write_manifest(dir, r->manifest_);
  if (!m) return tl::unexpected(m.error());
  r->stats_.cameras.resize(o.camera_ids.size());
  // A block holds about chunk_bytes or more (less only when closed by chunk_ns).
  r->max_blocks_ = std::max<std::size_t>(
      kBlocks, o.write_queue_bytes / std::max<std::uint64_t>(o.chunk_bytes, 1u << 20));
  for (std::size_t i = 0; i < kBlocks; ++i) r->free_.push_back(r->new_block());
  r->scratch_.reserve(4096);
  return r;
}

void Recorder::start() {
  started_ = true;
  started_ns_ = steady_ns();
  encoder_ = std::thread([this] { encode_loop(); });
  writer_ = std::thread([this] { write_loop(); });
}

Result<RecorderStats> Recorder::finish() {
  if (!started_) return fail(options_.take_dir.string(), "the recorder was not started");
  if (finished_) return stats();
  finished_ = true;
  if (encoder_.joinable()) encoder_.join();
  if (writer_.joinable()) writer_.join();
  for (const auto& s : shards_) {
    std::error_code ec;
    fs::remove(s.dir / kReserveFile, ec);
  }
  return stats();
}

RecorderStats Recorder::stats() const {
  std::lock_guard<std::mutex> lock(stats_mutex_);
  return stats_;
}

// ---- Encoder thread ----------------------------------------------------------------------------

ChunkBlock* Recorder::new_block() {
  blocks_.push_back(std::make_unique<ChunkBlock>());
  ChunkBlock* b = blocks_.back().get();
  // As large as the largest block so far (so that it need not grow and copy itself while
  // filling) and faulted in now: a block is new when the writer is behind, while the encoder
  // must keep up with the cameras: page faults while it fills a fresh block cost frames at 30
  // fps (build/bench/bench_record; bench/history.md).
  b->bytes.reserve(std::max<std::uint64_t>(options_.chunk_bytes, largest_block_) + (1u << 20));
  b->bytes.populate();
  b->member_status.assign(options_.camera_ids.size() * kMemberStatuses, 0);
  std::lock_guard<std::mutex> lock(stats_mutex_);
  stats_.blocks = blocks_.size();
  return b;
}

ChunkBlock* Recorder::take_free_block() {
  std::unique_lock<std::mutex> lock(mutex_);
  // The queue may deepen while it holds less than write_queue_bytes (with room for one more
  // chunk): a new block, allocated once and kept. Only this thread adds to blocks_.
  if (free_.empty() && blocks_.size() < max_blocks_ &&
      queued_bytes_ + options_.chunk_bytes <= options_.write_queue_bytes) {
    lock.unlock();
    return new_block();
  }
  // Waiting here is back-pressure: the ring holds the sets meanwhile (and counts what it drops).
  if (free_.empty()) {
    const std::int64_t t0 = steady_ns();
    cv_.wait(lock, [&] { return !free_.empty(); });
    add_time(&RecorderStats::Times::encoder_wait_s, t0);
  }
  ChunkBlock* b = free_.back();
  free_.pop_back();
  return b;
}

void Recorder::begin_block(std::int64_t since_ns) {
  open_ = take_free_block();
  const std::uint64_t hint = front_hint_.load(std::memory_order_relaxed);
  const std::uint64_t align = hint >> 32;
  open_->stream_offset = stream_offset_;
  builder_.begin(*open_, static_cast<std::size_t>((stream_offset_ + (hint & 0xffffffffu)) % align));
  open_since_ns_ = since_ns;
}

void Recorder::close_block() {
  if (open_ == nullptr) return;
  builder_.finish();
  stream_offset_ += open_->bytes.size();
  // As filled, before compression (a compressed block needed its uncompressed size to fill).
  largest_block_ =
      std::max<std::uint64_t>(largest_block_, open_->bytes.front() + open_->bytes.size() -
                                                  open_->stored_size + open_->records_size);
  std::uint64_t queued = 0;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    queue_.push_back(open_);
    queued = queued_bytes_ += open_->bytes.size();
  }
  {
    std::lock_guard<std::mutex> lock(stats_mutex_);
    stats_.queue_peak_bytes = std::max(stats_.queue_peak_bytes, queued);
  }
  cv_.notify_all();
  open_ = nullptr;
}

void Recorder::add_event(const std::string& text) {
  if (open_ == nullptr) begin_block(steady_ns());
  const std::uint64_t t = unix_ns(steady_ns());
  builder_.add({kEventsChannelId, 0, t, t}, {}, bytes_of(text));
}

void Recorder::encode_set(const pipeline::RigFrameSet& set) {
  const std::int64_t now = steady_ns();
  // The chunk's age counts from the set's arrival, a wait for a free block included.
  if (open_ == nullptr) begin_block(now);
  const std::uint64_t log_time = unix_ns(set.time_ns() != 0 ? set.time_ns() : now);
  const auto seq32 = static_cast<std::uint32_t>(set.sequence());
  // The set's message first: a reader meets it before the set's images.
  text_.clear();
  auto out = std::back_inserter(text_);
  fmt::format_to(out, R"({{"sequence":{},"time_ns":{},"skew_ns":{},"complete":{},"members":[)",
                 set.sequence(), log_time, set.skew_ns(), set.complete() ? "true" : "false");
  for (std::size_t i = 0; i < set.camera_count(); ++i) {
    const pipeline::SetMember& m = set[i];
    fmt::format_to(out, R"({}{{"camera":"{}","status":"{}")", i == 0 ? "" : ",",
                   options_.camera_ids[i], pipeline::to_string(m.status));
    if (m.status == pipeline::MemberStatus::present) {
      const drivers::FrameInfo& info = m.frame.info();
      fmt::format_to(out, R"(,"frame_id":{},"device_ns":{},"host_ns":{},"rig_ns":{})",
                     info.frame_id, info.device_timestamp_ns, info.host_timestamp_ns,
                     m.rig_time_ns);
    }
    text_.push_back('}');
  }
  text_ += "]}";
  builder_.add({kSetsChannelId, seq32, log_time, log_time}, {}, bytes_of(text_));
  std::uint64_t frames = 0;
  for (std::size_t i = 0; i < set.camera_count(); ++i) {
    const pipeline::SetMember& m = set[i];
    ++open_->member_status[i * kMemberStatuses + static_cast<std::size_t>(m.status)];
    if (m.status != pipeline::MemberStatus::present) continue;
    const drivers::FrameInfo& info = m.frame.info();
    const auto data = m.frame.data();
    const std::uint32_t step =
        info.stride > 0
            ? static_cast<std::uint32_t>(info.stride)
            : static_cast<std::uint32_t>(info.width * drivers::bytes_per_pixel(info.pixel_format));
    scratch_.clear();
    write_raw_image_prefix(
        scratch_, unix_ns(m.rig_time_ns), options_.camera_ids[i],
        static_cast<std::uint32_t>(info.width), static_cast<std::uint32_t>(info.height),
        raw_image_encoding(info.pixel_format), step, static_cast<std::uint32_t>(data.size()));
    builder_.add({camera_channel_id(i), seq32, log_time, unix_ns(info.host_timestamp_ns)},
                 scratch_.span(), data);
    ++frames;
  }
  if (open_->sets == 0) {
    open_->first_set = set.sequence();
    open_->first_set_time = log_time;
  }
  open_->last_set = set.sequence();
  open_->last_set_time = log_time;
  ++open_->sets;
  open_->frames += frames;
}

void Recorder::encode_loop() {
  // Checked before every pop: at 30 sets/s the queue is never empty long enough for a timeout.
  while (!stop_requested_.load(std::memory_order_acquire)) {
    auto delivery = input_.pop_wait(std::chrono::milliseconds(20));
    if (delivery) {
      if (delivery->lost_before > 0) {
        const std::uint64_t seq = delivery->set->sequence();
        {
          std::lock_guard<std::mutex> lock(stats_mutex_);
          stats_.sets_lost_overflow += delivery->lost_before;
        }
        add_event(json{
            {"kind", "sets_lost"},
            {"message", fmt::format("the ring dropped {} sets for the recorder (it fell "
                                    "behind: a slow disk?)",
                                    delivery->lost_before)},
            {"sets_lost", delivery->lost_before},
            {"first_sequence", seq - delivery->lost_before},
            {"last_sequence",
             seq - 1}}.dump());
      }
      encode_set(*delivery->set);
      delivery.reset();  // the frames go back to their pools now: they are copied
    } else if (input_.closed()) {
      break;
    }
    if (open_ != nullptr && (builder_.records_size() >= options_.chunk_bytes ||
                             steady_ns() - open_since_ns_ >= options_.chunk_ns)) {
      close_block();
    }
  }
  close_block();
  {
    std::lock_guard<std::mutex> lock(mutex_);
    encoder_done_ = true;
  }
  cv_.notify_all();
}

// ---- Writer thread -----------------------------------------------------------------------------

void Recorder::write_loop() {
  while (true) {
    ChunkBlock* b = nullptr;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      if (queue_.empty() && !encoder_done_) {
        const std::int64_t t0 = steady_ns();
        cv_.wait(lock, [&] { return !queue_.empty() || encoder_done_; });
        add_time(&RecorderStats::Times::writer_idle_s, t0);
      }
      if (queue_.empty()) break;
      b = queue_.front();
      queue_.pop_front();
    }
    write_block(*b);
    {
      std::lock_guard<std::mutex> lock(mutex_);
      queued_bytes_ -= b->bytes.size();
      free_.push_back(b);
    }
    cv_.notify_all();
  }
  bool failed = false;
  std::uint64_t lost = 0;
  {
    std::lock_guard<std::mutex> lock(stats_mutex_);
    failed = stats_.failed;
    lost = stats_.sets_lost_write;
  }
  if (failed && lost > 0) {
    // Writing stopped: the loss still goes into the take, in a last small segment written in
    // the room the reserves left.
    writer_events_.push_back(json{
        {"kind", "sets_lost"},
        {"message", "not written: no disk left to write to"},
        {"sets_lost", lost},
        {"first_sequence", lost_first_},
        {"last_sequence",
         lost_last_}}.dump());
    for (auto& s : shards_) {
      release_reserve(s.dir);
      s.alive = true;
    }
    if (!open_segment()) {
      spdlog::error("recorder: the loss of {} sets could not be written into the take", lost);
    }
  }
  write_summary();
  close_segment();
  save_manifest();  // with the summary, also when no segment was left open to carry it
}

void Recorder::save_manifest() {
  auto m = write_manifest(shards_.front().dir, manifest_);
  if (!m) spdlog::error("recorder: the take's index could not be written: {}", m.error().message());
}

void Recorder::write_summary() {
  (void)write_events_block();
  RecorderStats s = stats();
  json cameras = json::array();
  std::uint64_t frames_lost = 0;
  for (std::size_t c = 0; c < s.cameras.size(); ++c) {
    const CameraTally& t = s.cameras[c];
    json by_status = json::object();
    std::uint64_t missing = 0;
    for (std::size_t k = 0; k < kMemberStatuses; ++k) {
      const auto status = static_cast<pipeline::MemberStatus>(k);
      if (status == pipeline::MemberStatus::present || t.by_status[k] == 0) continue;
      const std::string name(pipeline::to_string(status));
      by_status[name] = t.by_status[k];
      if (is_loss(name)) missing += t.by_status[k];
    }
    frames_lost += missing;
    cameras.push_back({{"camera", options_.camera_ids[c]},
                       {"frames", t.frames},
                       {"missing", missing},
                       {"by_status", by_status}});
  }
  const std::uint64_t sets_lost = s.sets_lost_overflow + s.sets_lost_write;
  // Sets the recorder lost took every camera's frame with them.
  frames_lost += sets_lost * s.cameras.size();
  const double duration_s =
      s.sets_written > 0 ? static_cast<double>(s.last_set_time_ns - s.first_set_time_ns) / 1e9
                         : 0.0;
  mcap::Metadata summary{
      std::string(kSummaryMetadata),
      {{"sets", std::to_string(s.sets_written)},
       {"frames", std::to_string(s.frames_written)},
       {"cameras", std::to_string(s.cameras.size())},
       {"frames_lost", std::to_string(frames_lost)},
       {"sets_lost", std::to_string(sets_lost)},
       {"sets_lost_overflow", std::to_string(s.sets_lost_overflow)},
       {"sets_lost_write", std::to_string(s.sets_lost_write)},
       {"first_sequence", std::to_string(s.first_sequence)},
       {"last_sequence", std::to_string(s.last_sequence)},
       {"duration_s", fmt::format("{:.6f}", duration_s)},
       {"recording_s", fmt::format("{:.3f}", static_cast<double>(steady_ns() - started_ns_) / 1e9)},
       {"segments", std::to_string(s.segments)},
       {"bytes", std::to_string(s.bytes_written)},
       {"per_camera", cameras.dump()}}};
  manifest_.summary.emplace(summary.metadata.begin(), summary.metadata.end());
  if (!segment_) return;  // nothing was written, or no disk is left for it: take.json has it
  if (auto ok = segment_->append(summary); !ok) {
    spdlog::error("recorder: the summary could not be written: {}", ok.error().message());
  }
}

void Recorder::release_reserve(const fs::path& dir) {
  std::error_code ec;
  fs::remove(dir / kReserveFile, ec);
}

bool Recorder::write_events_block(bool segment_start, std::uint64_t log_time) {
  const bool geometry = segment_start && !options_.geometry.empty();
  if ((writer_events_.empty() && !geometry) || !segment_) return true;
  events_builder_.begin(events_block_);
  const std::uint64_t t = unix_ns(steady_ns());
  if (geometry) {
    // Each segment describes its cameras itself, in its first chunk: their poses on /tf, then
    // each one's calibration, stamped no later than the segment's first set.
    const std::uint64_t at = log_time != 0 ? std::min(log_time, t) : t;
    for (const auto& g : options_.geometry) {
      events_builder_.add({kTransformsChannelId, 0, at, at}, {},
                          bytes_of(frame_transform_json(g, at)));
    }
    for (std::size_t c = 0; c < options_.geometry.size(); ++c) {
      events_builder_.add({calibration_channel_id(c), 0, at, at}, {},
                          bytes_of(camera_calibration_json(options_.geometry[c], at)));
    }
  }
  for (const auto& e : writer_events_) {
    events_builder_.add({kEventsChannelId, 0, t, t}, {}, bytes_of(e));
  }
  events_builder_.finish();
  auto r = segment_->append(events_block_);
  if (!r) return false;
  writer_events_.clear();
  return true;
}

bool Recorder::open_segment(std::uint64_t first_log_time) {
  const std::size_t n = shards_.size();
  for (std::size_t k = 0; k < n; ++k) {
    const std::size_t i = (shard_cursor_ + k) % n;
    if (!shards_[i].alive) continue;
    SegmentStart start;
    start.header = {std::string(kProfile), writer_library()};
    start.schemas = {raw_image_schema(), set_schema(), event_schema()};
    if (!options_.geometry.empty()) {
      start.schemas.push_back(camera_calibration_schema());
      start.schemas.push_back(frame_transform_schema());
    }
    start.channels.push_back({kSetsChannelId, kSetSchemaId, std::string(kSetsTopic), "json", {}});
    start.channels.push_back(
        {kEventsChannelId, kEventSchemaId, std::string(kEventsTopic), "json", {}});
    for (std::size_t c = 0; c < options_.camera_ids.size(); ++c) {
      start.channels.push_back(
          {camera_channel_id(c),
           kRawImageSchemaId,
           camera_topic(options_.camera_ids[c]),
           "cdr",
           {{"camera", options_.camera_ids[c]}, {"index", std::to_string(c)}}});
    }
    if (!options_.geometry.empty()) {
      start.channels.push_back({kTransformsChannelId,
                                kFrameTransformSchemaId,
                                std::string(kTransformsTopic),
                                "json",
                                {}});
      for (std::size_t c = 0; c < options_.camera_ids.size(); ++c) {
        start.channels.push_back({calibration_channel_id(c),
                                  kCalibrationSchemaId,
                                  calibration_topic(options_.camera_ids[c]),
                                  "json",
                                  {{"camera", options_.camera_ids[c]}}});
      }
    }
    start.metadata.push_back({"omnicap.take",
                              {{"take_id", take_id_},
                               {"segment", std::to_string(next_segment_)},
                               {"library", options_.library},
                               {"compression", std::string(to_string(options_.compression))},
                               {"clock",
                                "log_time: set rig time, Unix ns; publish_time: host "
                                "arrival, Unix ns"},
                               {"unix_minus_steady_ns", std::to_string(clock_offset_ns_)}}});
    for (const auto& m : options_.metadata) start.metadata.push_back(m);
    const fs::path path = segment_path(shards_[i].dir, next_segment_);
    auto w = SegmentWriter::create(path, start,
                                   WriteOptions{options_.direct_io, options_.preallocate_bytes});
    std::error_code gone;
    if (!w && !fs::is_directory(shards_[i].dir, gone) && shards_[i].closed_sets > 0) {
      shard_gone(shards_[i], 0, 0,
                 fmt::format("{}: the directory is gone, and {} sets in the segments closed there",
                             shards_[i].dir.string(), shards_[i].closed_sets));
      continue;
    }
    if (!w) {
      spdlog::error("recorder: {}", w.error().message());
      shards_[i].alive = false;
      writer_events_.push_back(
          json{{"kind", "shard_failed"}, {"message", w.error().message()}}.dump());
      std::lock_guard<std::mutex> lock(stats_mutex_);
      stats_.error = w.error().message();
      continue;
    }
    segment_ = std::move(*w);
    segment_index_ = next_segment_;
    segment_shard_ = i;
    counted_times_ = {};
    note_write_mode();
    ++next_segment_;
    shard_cursor_ = i + 1;
    segment_opened_ns_ = last_sync_ns_ = steady_ns();
    bytes_since_sync_ = 0;
    segment_sets_ = 0;
    segment_frames_ = 0;
    (void)write_events_block(true, first_log_time);
    std::lock_guard<std::mutex> lock(stats_mutex_);
    ++stats_.segments;
    stats_.current_segment = segment_->partial_path();
    stats_.free_bytes = free_bytes(shards_[i].dir);
    return true;
  }
  return false;
}

void Recorder::start_sync() {
  auto run = [this](SegmentWriter* w) {
    const std::int64_t t0 = steady_ns();
    auto synced = w->sync();
    const double took = static_cast<double>(steady_ns() - t0) / 1e9;
    if (!synced) spdlog::warn("recorder: {}", synced.error().message());
    std::lock_guard<std::mutex> lock(stats_mutex_);
    stats_.times.sync_s += took;
    stats_.times.sync_max_s = std::max(stats_.times.sync_max_s, took);
    ++stats_.times.syncs;
  };
  if (!options_.sync_in_background) {
    run(segment_.get());
    return;
  }
  wait_sync();  // finished already (sync_running_ is false): only joins
  sync_running_.store(true, std::memory_order_release);
  // SegmentWriter::sync() may run beside append() (mcap_writer.h); the segment stays open until
  // wait_sync() has joined this thread.
  syncer_ = std::thread([this, run, w = segment_.get()] {
    run(w);
    sync_running_.store(false, std::memory_order_release);
  });
}

void Recorder::wait_sync() {
  if (syncer_.joinable()) syncer_.join();
}

void Recorder::close_segment() {
  const std::int64_t t0 = steady_ns();
  wait_sync();
  if (!segment_) return;
  (void)write_events_block();
  // What this segment holds, in itself and in take.json: so that a take knows what it should
  // hold when any one segment, the last included, is lost or damaged.
  SegmentEntry entry;
  entry.index = segment_index_;
  entry.shard = segment_shard_;
  entry.sets = segment_sets_;
  entry.frames = segment_frames_;
  if (segment_sets_ > 0) {
    entry.first_set = segment_first_set_;
    entry.last_set = segment_last_set_;
  }
  (void)segment_->append(
      mcap::Metadata{std::string(kSegmentMetadata),
                     {{"index", std::to_string(entry.index)},
                      {"sets", std::to_string(entry.sets)},
                      {"frames", std::to_string(entry.frames)},
                      {"first_set", entry.first_set ? std::to_string(*entry.first_set) : ""},
                      {"last_set", entry.last_set ? std::to_string(*entry.last_set) : ""}}});
  auto r = segment_->close();
  if (!r) {
    // Make room from the reserve and try once more; otherwise it stays .partial (recover).
    release_reserve(segment_->path().parent_path());
    r = segment_->close();
  }
  count_write_times();
  if (r) {
    for (auto& s : shards_) {
      if (s.dir == segment_->path().parent_path()) {
        s.closed_sets += segment_sets_;
        s.closed_frames += segment_frames_;
      }
    }
  } else {
    spdlog::error("recorder: {} (left as .partial: `omnicap take recover` rebuilds its index)",
                  r.error().message());
    std::lock_guard<std::mutex> lock(stats_mutex_);
    stats_.error = r.error().message();
  }
  entry.bytes = segment_->size();
  entry.closed = static_cast<bool>(r);
  manifest_.segments.push_back(entry);
  segment_.reset();
  check_closed_segments();
  save_manifest();
  add_time(&RecorderStats::Times::close_s, t0);
}

void Recorder::note_write_mode() {
  const std::string& why = segment_->direct_refused();
  if (!why.empty() && why != direct_refused_logged_) {
    spdlog::warn("recorder: {}: O_DIRECT refused, writing buffered: {}",
                 segment_->partial_path().string(), why);
    direct_refused_logged_ = why;
  }
  const std::string& no_prealloc = segment_->preallocation_refused();
  if (!no_prealloc.empty() && no_prealloc != preallocation_refused_logged_) {
    spdlog::warn("recorder: {}: writing without preallocation: {}",
                 segment_->partial_path().string(), no_prealloc);
    preallocation_refused_logged_ = no_prealloc;
  }
  std::lock_guard<std::mutex> lock(stats_mutex_);
  stats_.direct_io = segment_->direct();
  if (!why.empty()) stats_.direct_io_refused = why;
  if (!no_prealloc.empty()) stats_.preallocation_refused = no_prealloc;
}

void Recorder::add_time(double RecorderStats::Times::*figure, std::int64_t since_ns) {
  const double seconds = static_cast<double>(steady_ns() - since_ns) / 1e9;
  std::lock_guard<std::mutex> lock(stats_mutex_);
  stats_.times.*figure += seconds;
}

void Recorder::count_write_times() {
  if (!segment_) return;
  const WriteTimes& now = segment_->times();
  auto s = [](std::uint64_t ns) { return static_cast<double>(ns) / 1e9; };
  std::lock_guard<std::mutex> lock(stats_mutex_);
  stats_.times.copy_s += s(now.copy_ns - counted_times_.copy_ns);
  stats_.times.pwrite_s += s(now.write_ns - counted_times_.write_ns);
  stats_.times.allocate_s += s(now.allocate_ns - counted_times_.allocate_ns);
  stats_.times.in_place += now.in_place - counted_times_.in_place;
  counted_times_ = now;
}

void Recorder::check_closed_segments() {
  // A folder removed while a new file is created in it can lose some segments and keep the rest
  // (remove_all, then rmdir fails): the shard lives on and only a look at each file tells.
  for (auto& e : manifest_.segments) {
    if (e.lost_while_recording) continue;
    Shard& shard = shards_[e.shard];
    std::error_code ec;
    const fs::path file = segment_path(shard.dir, e.index);
    if (fs::exists(file, ec) || fs::exists(file.string() + ".partial", ec) || ec) continue;
    e.lost_while_recording = true;
    const std::string why = fmt::format("{}: the segment is gone (removed?): its {} sets are lost",
                                        file.string(), e.sets);
    spdlog::error("recorder: {}", why);
    writer_events_.push_back(
        json{{"kind", "segment_lost"}, {"message", why}, {"sets_lost", e.sets}}.dump());
    shard.closed_sets -= std::min(shard.closed_sets, e.sets);
    shard.closed_frames -= std::min(shard.closed_frames, e.frames);
    std::lock_guard<std::mutex> lock(stats_mutex_);
    stats_.sets_lost_write += e.sets;
    stats_.sets_written -= std::min(stats_.sets_written, e.sets);
    stats_.frames_written -= std::min(stats_.frames_written, e.frames);
    stats_.error = why;
  }
}

void Recorder::shard_gone(Shard& shard, std::uint64_t open_sets, std::uint64_t open_frames,
                          const std::string& why) {
  // Everything written to that directory went with it: the open segment and the closed ones.
  const std::uint64_t lost = open_sets + shard.closed_sets;
  const std::uint64_t lost_frames = open_frames + shard.closed_frames;
  const auto k = static_cast<std::size_t>(&shard - shards_.data());
  for (auto& e : manifest_.segments) {
    if (e.shard == k) e.lost_while_recording = true;  // counted by the event below
  }
  save_manifest();
  shard.alive = false;
  shard.closed_sets = 0;
  shard.closed_frames = 0;
  spdlog::error("recorder: {}", why);
  writer_events_.push_back(
      json{{"kind", "segment_lost"}, {"message", why}, {"sets_lost", lost}}.dump());
  std::lock_guard<std::mutex> lock(stats_mutex_);
  stats_.sets_lost_write += lost;
  stats_.sets_written -= lost;
  stats_.frames_written -= lost_frames;
  stats_.error = why;
}

void Recorder::give_up_segment(const std::string& why) {
  wait_sync();
  for (auto& s : shards_) {
    if (s.dir == segment_->path().parent_path()) {
      shard_gone(
          s, segment_sets_, segment_frames_,
          fmt::format("{}; with {} sets in segments closed there before", why, s.closed_sets));
    }
  }
  segment_.reset();
}

void Recorder::write_block(ChunkBlock& block) {
  const std::int64_t now = steady_ns();
  // A sync due while the last one still runs waits for the next block (not a whole period).
  if (segment_ &&
      (now - last_sync_ns_ >= options_.sync_ns ||
       (options_.sync_bytes > 0 && bytes_since_sync_ >= options_.sync_bytes)) &&
      !sync_running_.load(std::memory_order_acquire)) {
    last_sync_ns_ = now;
    bytes_since_sync_ = 0;
    if (segment_->removed()) {
      give_up_segment(
          fmt::format("{}: the file is gone (its directory removed?): its {} sets are "
                      "lost",
                      segment_->partial_path().string(), segment_sets_));
    } else {
      start_sync();
      std::lock_guard<std::mutex> lock(stats_mutex_);
      stats_.free_bytes = free_bytes(segment_->path().parent_path());
    }
  }
  bool failed = false;
  {
    std::lock_guard<std::mutex> lock(stats_mutex_);
    failed = stats_.failed;
  }
  if (segment_ && segment_->chunks() > 0 &&
      ((options_.split_bytes > 0 && segment_->size() + block.bytes.size() > options_.split_bytes) ||
       (options_.split_ns > 0 && now - segment_opened_ns_ >= options_.split_ns))) {
    close_segment();
  }
  while (!failed) {
    if (!segment_ && !open_segment(block.start_time)) {
      failed = true;
      break;
    }
    if (options_.max_write_rate > 0) {
      // The slow disk of a rehearsal: hold the write until the rate allows it.
      if (throttle_start_ns_ == 0) throttle_start_ns_ = now;
      throttle_bytes_ += block.bytes.size();
      const auto due =
          throttle_start_ns_ + static_cast<std::int64_t>(static_cast<double>(throttle_bytes_) /
                                                         options_.max_write_rate * 1e9);
      const std::int64_t wait = due - steady_ns();
      if (wait > 0) std::this_thread::sleep_for(std::chrono::nanoseconds(wait));
    }
    if (segment_->direct()) {
      const std::uint64_t align = segment_->alignment();
      const std::uint64_t bias = (segment_->tail() + align - block.stream_offset % align) % align;
      front_hint_.store(align << 32 | bias, std::memory_order_relaxed);
    }
    const std::int64_t t0 = steady_ns();
    auto r = segment_->append(block);
    add_time(&RecorderStats::Times::append_s, t0);
    count_write_times();
    // Refused mid-segment (O_DIRECT, or fallocate)?
    if ((options_.direct_io && !segment_->direct()) ||
        (options_.preallocate_bytes > 0 && !segment_->preallocation_refused().empty())) {
      note_write_mode();
    }
    if (r) {
      bytes_since_sync_ += block.bytes.size();
      if (segment_sets_ == 0) segment_first_set_ = block.first_set;
      segment_last_set_ = block.last_set;
      segment_sets_ += block.sets;
      segment_frames_ += block.frames;
      std::lock_guard<std::mutex> lock(stats_mutex_);
      if (block.sets > 0) {
        if (stats_.sets_written == 0) {
          stats_.first_sequence = block.first_set;
          stats_.first_set_time_ns = block.first_set_time;
        }
        stats_.last_sequence = block.last_set;
        stats_.last_set_time_ns = block.last_set_time;
      }
      stats_.sets_written += block.sets;
      stats_.frames_written += block.frames;
      ++stats_.times.appends;
      stats_.bytes_written += block.bytes.size();
      stats_.uncompressed_bytes += block.bytes.size() - block.stored_size + block.records_size;
      for (std::size_t c = 0; c < stats_.cameras.size(); ++c) {
        CameraTally& t = stats_.cameras[c];
        for (std::size_t k = 0; k < kMemberStatuses; ++k) {
          t.by_status[k] += block.member_status[c * kMemberStatuses + k];
        }
        t.frames = t.by_status[static_cast<std::size_t>(pipeline::MemberStatus::present)];
      }
      return;
    }
    const std::string why = r.error().message();
    spdlog::error("recorder: {}", why);
    const fs::path dir = segment_->path().parent_path();
    writer_events_.push_back(
        json{{"kind", "write_failed"},
             {"message", why + fmt::format(" (segment closed after set {}; moving to the next "
                                           "shard, if any)",
                                           segment_last_set_)}}
            .dump());
    release_reserve(dir);
    close_segment();
    for (auto& s : shards_) {
      if (s.dir == dir) s.alive = false;
    }
    std::lock_guard<std::mutex> lock(stats_mutex_);
    stats_.error = why;
    ++stats_.shard_moves;
  }
  std::lock_guard<std::mutex> lock(stats_mutex_);
  if (!stats_.failed) {
    stats_.failed = true;
    spdlog::error(
        "recorder: no shard left to write to: recording stopped (sets still arriving "
        "are counted as lost)");
  }
  stats_.sets_lost_write += block.sets;
  if (block.sets > 0) {
    if (lost_first_ == 0 && lost_last_ == 0) lost_first_ = block.first_set;
    lost_last_ = std::max(lost_last_, block.last_set);
  }
}

}  // namespace omnicap::record
