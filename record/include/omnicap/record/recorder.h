#pragma once
// The recorder: a lossless consumer of the frame ring that writes a take (take.h's layout).
//
//   ring --LosslessConsumer--> encoder thread --blocks (write_queue_bytes)--> writer thread
//                              a set -> its messages                          --> segments
//                              into a ChunkBlock             one pwrite a chunk, split, sync,
//                                                            shard, faults
//
// Chunks close on a set boundary once they hold chunk_bytes or their first set is chunk_ns old,
// so a chunk is whole sets. Each block is written as soon as the writer reaches it, with
// O_DIRECT, so what is written is in the disk's hands at once: a crash of the process (kill -9)
// loses the chunk being filled (at most chunk_ns of sets, 100 ms by default) plus what waits in
// the ring and in the write queue, which is empty while the disk keeps up (at 30 fps of 16 MiB
// sets here: 1-2 blocks) and holds up to write_queue_bytes (1 GiB, about 2 s at 16 x 1 MiB and 30
// fps) while the disk stalls or, at the maximum rate, always. An fdatasync starts every sync_ns
// (5 s; on a thread of its own, so the writer goes on meanwhile), or once sync_bytes were written
// since the last (off by default), so a power loss or a kernel crash costs at most that much
// more plus the time the last sync took (0.3-4 s on the project's VM disk) plus the queue. Why
// 5 s and not 1 s: on a disk whose host flushes its cache on each fdatasync (a VM's virtio disk)
// a flush costs 0.3-2 s almost whatever it follows, and writes wait meanwhile, so at the maximum
// rate syncing every second writes 4-18 % less than every 5 s (build/bench/bench_record
// --compare-sync-ms 1000, bench/README.md); the 1 GiB queue rides out the longer flushes at 30
// fps (it holds about 2 s of sets, the ring half a second more). The bound is time, not bytes,
// because the operator thinks in seconds of take and because such a flush costs about the same
// after 1 s or 5 s of writes; sync_bytes is there for a disk whose flush grows with what it
// holds.
//
// The write queue. The ring holds a camera's few buffers (about half a second at 30 fps); the
// blocks between the encoder and the writer hold seconds, allocated as the backlog first needs
// them (as large as the largest block so far, faulted in at once: a new block is needed while
// the writer is behind, and touching fresh memory then costs frames at 30 fps; bench_record)
// and kept for the take (memory: what the deepest backlog needed, about
// write_queue_bytes at most). The encoder begins each block in its buffer where the segment's
// partial last block will sit in front of it, so that the writer writes the block out of its own
// buffer without copying it (mcap_writer.h); after a new segment or an events block the blocks
// already queued are copied once.
//
// Writes. Segments are written with O_DIRECT by default (RecorderOptions::direct_io;
// mcap_writer.h): the same bytes without the kernel's page-cache copy, which was the recorder's
// largest CPU cost; each block still reaches the file (its last partial 4 KiB block padded with
// zeros until the next one) as soon as it is written, so a kill -9 loses no more than with
// buffered writes. Where a filesystem refuses O_DIRECT the segment is written buffered, the log
// says why once, and stats() carries the reason. Each segment's blocks are allocated ahead of its
// writes, 256 MiB at a time (RecorderOptions::preallocate_bytes; fallocate(2) with
// FALLOC_FL_KEEP_SIZE), so that a write lands in blocks the filesystem already has; the file's
// length stays that of its data, so readers, recovery and a kill -9 see what they saw without
// it, and close() releases what a segment did not use. Where a filesystem has no fallocate it is
// skipped and the log says so once.
//
// Faults. A write that fails (a full disk, an I/O error) is cut back so the segment still ends on
// a whole record; the segment is closed if it can be (a reserve file in each shard is deleted
// first to make room for the summary), and the block goes to a new segment on the next shard
// still alive. A segment whose file vanished (its directory removed) is given up, its sets
// counted lost. With no shard left the recorder stops writing, keeps taking sets from the ring
// (so the cameras do not stall) and counts them, and at finish() writes the loss into the take
// (an events message and the summary metadata) in the reserve's room.
//
// Summary. At a clean close (finish()) the last segment gets an `omnicap.summary` Metadata record
// (take_format.h has its keys): the sets and frames written, per camera its frames and its
// members by status, the sets lost and why, the camera frames lost, the sequence range, and the
// take's duration. It counts what reached the disk: a block whose write failed is counted lost.
// Sets the ring dropped for the recorder (backlog overflow: a slow disk) are written as an events
// message in the chunk that follows them. Every loss is in the take and in stats().
//
// Threading: create(), start() and finish() from the control thread (start() after the ring
// started, finish() after the ring stopped: the consumer is closed then, or after
// request_stop(): a take that ends while the ring goes on, as omnicapd's do); request_stop() and
// stats() from any thread.

#include <array>
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <filesystem>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "omnicap/core/error.h"
#include "omnicap/pipeline/frame_ring.h"
#include "omnicap/record/mcap_writer.h"
#include "omnicap/record/take.h"
#include "omnicap/record/take_geometry.h"

namespace omnicap::record {

inline constexpr std::size_t kMemberStatuses =
    static_cast<std::size_t>(pipeline::MemberStatus::not_started) + 1;

struct RecorderOptions {
  std::filesystem::path take_dir;  ///< created; must not exist or be empty
  /// More directories (other disks) to write segments to: SHARD/<take name>/.
  std::vector<std::filesystem::path> shards;
  std::vector<std::string> camera_ids;  ///< in ring order
  std::uint64_t chunk_bytes = 8ull << 20;
  std::int64_t chunk_ns = 100'000'000;
  /// Start a new segment past this size or age (0: never).
  std::uint64_t split_bytes = 0;
  std::int64_t split_ns = 0;
  std::int64_t sync_ns = 5'000'000'000;
  /// Also start an fdatasync once this many bytes were written since the last one started (0:
  /// by time only): a flush costs about what the disk holds since the last one, so this bounds
  /// how long one takes (and so how long it may hold the writer back) at any rate.
  std::uint64_t sync_bytes = 0;
  /// Run each fdatasync on a thread of its own so that the writer goes on writing while the disk
  /// flushes (one in flight at a time; a sync due while one runs starts when it has finished);
  /// false: the writer thread syncs and waits.
  bool sync_in_background = true;
  /// Bytes kept free in each shard for closing a segment on a full disk.
  std::uint64_t reserve_bytes = 1ull << 20;
  /// Write segments with O_DIRECT (mcap_writer.h: the same bytes, without the kernel's page-cache
  /// copy); where a filesystem refuses it the segment is written buffered and the log says why.
  bool direct_io = true;
  /// Allocate each segment's blocks ahead of its writes in steps of this many bytes (0: never;
  /// mcap_writer.h, WriteOptions::preallocate): fallocate(2) with FALLOC_FL_KEEP_SIZE, the file's
  /// length still that of its data; a closed segment keeps only the blocks of its data. Skipped,
  /// with the reason logged once, where the filesystem has no fallocate.
  std::uint64_t preallocate_bytes = 256ull << 20;
  /// The blocks handed from the encoder to the writer and not yet written hold at most about
  /// this many bytes, so that the recorder rides out a disk that stalls for a while (an
  /// fdatasync of a second or more on a VM's disk) without the ring dropping sets: the ring
  /// holds a camera's few buffers, this holds seconds. Beyond the 4 blocks allocated at create(),
  /// blocks are allocated when the queue first needs them (at most write_queue_bytes /
  /// chunk_bytes of them) and kept for the take, so the memory used is what the deepest backlog
  /// needed, about write_queue_bytes at most. 0: the 4 blocks only. create() refuses more than
  /// half the host's memory.
  std::uint64_t write_queue_bytes = 1ull << 30;
  /// A slow disk, for rehearsals and tests: the writer writes at most this many bytes a second
  /// (0: as fast as the disk goes).
  double max_write_rate = 0;
  /// Metadata records written at the start of every segment (rig file, config, version).
  std::vector<mcap::Metadata> metadata;
  /// The omnicap.take record's `library` (the tool). The MCAP Header's is writer_library().
  std::string library = "omnicap";
  /// Chunk compression (mcap_compression.h): each chunk's records compressed on the encoder
  /// thread as the chunk closes (zstd level 1 or lz4's frame format); none by default.
  Compression compression = Compression::none;
  /// The cameras' calibration and poses, in ring order (one per camera_ids entry, the same ids;
  /// empty: none): written at the start of every segment, in its first chunk, as
  /// foxglove.CameraCalibration on /camera/<id>/calibration and foxglove.FrameTransform on /tf
  /// (take_geometry.h), so that each segment opens in Foxglove's 3D and Image panels on its own.
  std::vector<CameraGeometry> geometry;
};

/// Per camera, what the written sets hold of it.
struct CameraTally {
  std::uint64_t frames = 0;  ///< present in written sets
  /// Written sets by this camera's member status (pipeline::MemberStatus order).
  std::array<std::uint64_t, kMemberStatuses> by_status{};
};

struct RecorderStats {
  std::uint64_t sets_written = 0;
  std::uint64_t frames_written = 0;
  std::vector<CameraTally> cameras;  ///< in ring order
  std::uint64_t first_sequence = 0;  ///< of the written sets
  std::uint64_t last_sequence = 0;
  std::uint64_t first_set_time_ns = 0;  ///< log times (Unix ns) of the first and last written set
  std::uint64_t last_set_time_ns = 0;
  std::uint64_t bytes_written = 0;
  /// What bytes_written would have been with the chunks' records uncompressed (the same without
  /// compression): bytes_written / this is the compression ratio.
  std::uint64_t uncompressed_bytes = 0;
  std::uint64_t segments = 0;
  std::uint64_t sets_lost_overflow = 0;  ///< dropped by the ring for the recorder
  std::uint64_t sets_lost_write = 0;     ///< taken but not written (no disk left, a lost segment)
  std::uint64_t shard_moves = 0;
  std::uint64_t blocks = 0;            ///< allocated between the encoder and the writer
  std::uint64_t queue_peak_bytes = 0;  ///< the most bytes handed to the writer and not yet written
  bool failed = false;                 ///< no shard left: writing stopped
  std::string error;                   ///< the last write error, if any
  std::uint64_t free_bytes = 0;        ///< on the current shard
  std::filesystem::path current_segment;
  bool direct_io = false;             ///< the current (or last) segment is written with O_DIRECT
  std::string direct_io_refused;      ///< why not, when it was asked for (the last refusal)
  std::string preallocation_refused;  ///< why segments are not preallocated (the last reason)
  /// Where the threads' time went, in seconds: the writer waiting for a block, in append()
  /// (copying into the direct-write staging buffer, pwrite, fallocate are parts of it) and in
  /// fdatasync; the encoder waiting for a free block (the writer behind: back-pressure).
  struct Times {
    double writer_idle_s = 0;
    double append_s = 0;
    double copy_s = 0;
    double pwrite_s = 0;
    double allocate_s = 0;
    double sync_s = 0;
    double sync_max_s = 0;  ///< the longest single fdatasync
    std::uint64_t syncs = 0;
    double close_s = 0;         ///< closing segments (the last one's summary, fdatasync and rename)
    std::uint64_t appends = 0;  ///< blocks written
    std::uint64_t in_place = 0;  ///< of them, written out of their own buffer (no copy)
    double encoder_wait_s = 0;
  } times;
};

class Recorder {
 public:
  /// Creates the take directory (and the shards' take directories), the manifest and the
  /// reserves; allocates the blocks. Nothing is written to a segment yet. Control thread.
  [[nodiscard]] static Result<std::unique_ptr<Recorder>> create(pipeline::LosslessConsumer& input,
                                                                RecorderOptions options);
  /// Joins the threads (finish() first).
  ~Recorder();
  Recorder(const Recorder&) = delete;
  Recorder& operator=(const Recorder&) = delete;

  /// Starts the encoder and writer threads. Control thread.
  void start();
  /// Waits for the consumer to close (the ring stopped) and everything to be written, closes
  /// the last segment (renamed from .partial) and joins the threads. Returns the final stats;
  /// an error only when the take could not be closed at all. Control thread.
  [[nodiscard]] Result<RecorderStats> finish();
  /// Ends the take at the next set boundary while the ring goes on streaming: the encoder takes
  /// no more sets, so finish() returns without waiting for the ring to stop, and the consumer is
  /// the caller's again once finish() has returned (the next set it pops is the first not in the
  /// take). Any thread.
  void request_stop() noexcept { stop_requested_.store(true, std::memory_order_release); }
  /// Any thread.
  [[nodiscard]] RecorderStats stats() const;

 private:
  struct Shard {
    std::filesystem::path dir;
    bool alive = true;
    std::uint64_t closed_sets = 0;  // in segments closed there (lost too if the directory goes)
    std::uint64_t closed_frames = 0;
  };
  void shard_gone(Shard& shard, std::uint64_t open_sets, std::uint64_t open_frames,
                  const std::string& why);

  Recorder(pipeline::LosslessConsumer& input, RecorderOptions options);
  void encode_loop();
  void write_loop();
  void encode_set(const pipeline::RigFrameSet& set);
  void add_event(const std::string& json);
  void close_block();
  ChunkBlock* take_free_block();
  ChunkBlock* new_block();
  /// open_: a free block, begun where the writer can write it in place, aged from `since_ns`.
  void begin_block(std::int64_t since_ns);
  void write_block(ChunkBlock& block);
  /// `first_log_time`: of the block that needs it (its calibration is logged then; 0: now).
  bool open_segment(std::uint64_t first_log_time = 0);
  void close_segment();
  void give_up_segment(const std::string& why);
  /// The writer's pending events in a chunk of their own; with `segment_start` (a new
  /// segment's first chunk) the cameras' calibration and transforms first, logged at
  /// `log_time` (Unix ns; 0: now).
  bool write_events_block(bool segment_start = false, std::uint64_t log_time = 0);
  void release_reserve(const std::filesystem::path& dir);
  void write_summary();
  void save_manifest();  // manifest_ into the take folder's take.json; writer thread
  /// Counts lost the closed segments whose files vanished; writer thread.
  void check_closed_segments();
  void note_write_mode();
  void count_write_times();  // the open segment's WriteTimes since last counted, into stats_
  /// Adds the seconds since `since_ns` (steady_ns) to one of stats_.times' figures.
  void add_time(double RecorderStats::Times::*figure, std::int64_t since_ns);
  void start_sync();  // the open segment's fdatasync, inline or on syncer_
  void wait_sync();   // for the one in flight, before the segment goes
  [[nodiscard]] std::uint64_t unix_ns(std::int64_t steady_ns) const noexcept {
    return static_cast<std::uint64_t>(steady_ns + clock_offset_ns_);
  }

  pipeline::LosslessConsumer& input_;
  RecorderOptions options_;
  std::int64_t clock_offset_ns_ = 0;  // Unix minus steady clock
  std::string take_id_;
  std::vector<Shard> shards_;

  // Blocks, moving free -> encoder -> queue -> writer -> free; more are allocated (by the encoder)
  // while the queue holds less than write_queue_bytes.
  std::vector<std::unique_ptr<ChunkBlock>> blocks_;
  std::size_t max_blocks_ = 0;
  std::mutex mutex_;
  std::condition_variable cv_;
  std::vector<ChunkBlock*> free_;
  std::deque<ChunkBlock*> queue_;
  std::uint64_t queued_bytes_ = 0;  // in queue_ and the block being written
  bool encoder_done_ = false;

  // Where the encoder begins a block in its buffer (ChunkBlock::bytes' front()) so that a direct
  // write can go out of it in place (mcap_writer.h): the segment's tail when the block is written.
  // The writer publishes, from the block it writes, the segment's alignment A (high 32 bits)
  // and (tail - stream_offset) mod A (low 32 bits); the encoder begins a block at stream offset
  // S at (S + that) mod A. Exact while the blocks follow each other in one segment; after
  // anything else (a new segment, an events block, a shard move) the blocks already queued are
  // copied once and the next ones fit again.
  std::atomic<std::uint64_t> front_hint_{std::uint64_t{4096} << 32};

  // Encoder thread.
  std::uint64_t stream_offset_ = 0;  // bytes of the blocks closed so far
  std::uint64_t largest_block_ = 0;  // of the blocks closed so far (front room included)
  ChunkBuilder builder_;
  ChunkBlock* open_ = nullptr;
  std::int64_t open_since_ns_ = 0;
  mcap::ByteBuffer scratch_;
  std::string text_;
  std::vector<std::string> pending_events_;

  // Writer thread.
  std::unique_ptr<SegmentWriter> segment_;
  std::uint64_t next_segment_ = 0;
  std::size_t shard_cursor_ = 0;
  std::int64_t segment_opened_ns_ = 0;
  std::int64_t last_sync_ns_ = 0;
  std::uint64_t bytes_since_sync_ = 0;
  std::thread syncer_;  // the background fdatasync, if one was started
  std::atomic<bool> sync_running_{false};
  std::uint64_t segment_sets_ = 0;
  std::uint64_t segment_frames_ = 0;
  std::uint64_t segment_index_ = 0;  // the open segment's NNNNN
  std::size_t segment_shard_ = 0;    // and its shard
  TakeManifest manifest_;            // the take's index (take.h), rewritten at each close
  std::uint64_t segment_first_set_ = 0;
  std::uint64_t segment_last_set_ = 0;
  std::vector<std::string> writer_events_;  // to write into the next segment
  ChunkBuilder events_builder_;  // the writer's events; each segment's calibration, transforms
  ChunkBlock events_block_;
  std::uint64_t lost_first_ = 0;  // sets not written since writing stopped
  std::uint64_t lost_last_ = 0;
  std::string direct_refused_logged_;  // the refusal last logged (once per reason)
  std::string preallocation_refused_logged_;
  WriteTimes counted_times_;  // of the open segment, already in stats_
  std::int64_t throttle_start_ns_ = 0;
  std::uint64_t throttle_bytes_ = 0;

  std::int64_t started_ns_ = 0;
  std::thread encoder_;
  std::thread writer_;
  bool started_ = false;
  bool finished_ = false;
  std::atomic<bool> stop_requested_{false};

  // Counters (stats()).
  mutable std::mutex stats_mutex_;
  RecorderStats stats_;
};

}  // namespace omnicap::record
