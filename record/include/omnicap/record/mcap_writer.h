#pragma once
// Writing MCAP files: ChunkBuilder assembles one Chunk record (its records uncompressed or
// compressed with zstd or lz4, mcap_compression.h; the CRC of the uncompressed records) followed
// by its Message Index records in one aligned buffer, a ChunkBlock. A block holds no
// file offsets, so it can be appended to any file: that is how a recorder moves to the next shard
// with the block that failed. SegmentWriter is one file: written as NAME.partial (magic, Header,
// the Schemas, Channels and leading Metadata in the data section, then whole blocks, each with one
// pwrite), and on close() Data End (with the data section CRC), the summary (Schemas, Channels,
// Statistics, Chunk Indexes, Metadata Indexes, grouped by opcode), Summary Offsets and the Footer
// (with the summary CRC), fdatasync, and the rename to NAME.
//
// Direct writes (WriteOptions::direct). The kernel's page-cache copy of a buffered write() is
// the recorder's largest CPU cost at 16 x 1 MiB a set (build/bench/bench_record --write both),
// so a segment can be written with O_DIRECT instead. We follow open(2), NOTES, "O_DIRECT"
// (man-pages 6.03): it "may impose alignment restrictions on the length and address of
// user-space buffers and the file offset of I/Os", misaligned I/Os "can either fail with EINVAL
// or fall back to buffered I/O", "since Linux 6.1, O_DIRECT support and alignment restrictions for
// a file can be queried using statx(2), using the STATX_DIOALIGN flag" (else the logical block
// size, typically 512, suffices since Linux 2.6), and O_DIRECT I/O on a private mapping must not
// run concurrently with fork(2) unless the buffer is advised MADV_DONTFORK. So we align address,
// length and offset to 4096 (or more where statx asks for it), and the writer keeps the file's
// last partial block (the tail, fewer than alignment() bytes) at the start of a staging buffer
// (a mapping of its own, advised MADV_DONTFORK), copies each append behind it, and writes
// from the tail's aligned offset through the end of the append, padded with zeros to a whole
// block: every append ends with the padded tail on disk, so a kill -9 loses exactly what it
// loses with buffered writes (nothing appended), and the next append rewrites that block with
// the same leading bytes. The file between appends is the true data and then fewer than
// alignment() zero bytes; the reader takes a zero tail as padding, never as data or damage
// (mcap_reader.h). An appended block need not be copied: where its own buffer has room for the
// tail in front of its bytes and that room starts on a page (ChunkBlock::bytes' front(), which
// the recorder chooses so: recorder.h), the tail is copied there and the write goes out of the
// block's buffer (a staging copy would be 10-18 % of the writer's time at full rate; bench_record);
// the bytes on disk are the same. close() writes the summary the same way, then ftruncate()s the
// file to its true length before its fdatasync and rename: a segment killed in between is a
// .partial whose Footer is followed by zeros, which recovery rebuilds. Where the filesystem refuses
// O_DIRECT (statx says it has no direct I/O for the file, fcntl(F_SETFL, O_DIRECT) fails, or the
// first aligned write returns EINVAL) the writer writes buffered, and direct_refused() says why.
// The bytes written are the same either way.
//
// Preallocation (WriteOptions::preallocate). An extending write makes the filesystem allocate
// the blocks it lands in, in the write's own path; the writer can instead allocate them ahead,
// a large step at a time, with fallocate(2) and FALLOC_FL_KEEP_SIZE, which leaves the file's
// length (st_size) at the end of its data: what a reader, recovery or a kill -9 sees is exactly
// what it sees without preallocation; only the blocks past the end (st_blocks) differ until
// close(), whose ftruncate(2) to the true length releases them. A segment left .partial keeps
// them until recovery, which writes a new file (take.h) and releases those of a damaged original
// it keeps. fallocate is skipped where the filesystem lacks it (EOPNOTSUPP: ramfs, some FUSE and
// network filesystems) or fails (ENOSPC), and preallocation_refused() says why.
//
// Spec sections: "File Structure", "Chunk", "Message Index", "Chunk Index", "Data End",
// "Statistics", "Summary Offset", "Footer".
//
// Threading: a ChunkBuilder or a SegmentWriter is used by one thread at a time, except sync().

#include <sys/types.h>

#include <cstdint>
#include <filesystem>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "omnicap/core/error.h"
#include "omnicap/record/mcap.h"
#include "omnicap/record/mcap_compression.h"

namespace omnicap::record {

/// One Chunk record and its Message Index records, position-independent.
struct ChunkBlock {
  mcap::ByteBuffer bytes;
  std::uint64_t chunk_length = 0;  ///< the Chunk record's bytes (prefix included)
  std::uint64_t records_size = 0;  ///< uncompressed (the Chunk's uncompressed_size)
  std::uint32_t records_crc = 0;   ///< of the uncompressed records (its uncompressed_crc)
  Compression compression = Compression::none;
  /// The `records` field as it is in the file (compressed, or the same as records_*): its length
  /// and CRC (what the data section CRC takes).
  std::uint64_t stored_size = 0;
  std::uint32_t stored_crc = 0;
  std::uint64_t start_time = 0;
  std::uint64_t end_time = 0;
  /// Channel -> offset of its Message Index record from the start of the block.
  std::vector<std::pair<std::uint16_t, std::uint64_t>> index_offsets;
  /// Channel -> messages in the chunk.
  std::vector<std::pair<std::uint16_t, std::uint64_t>> counts;
  std::uint64_t messages = 0;
  // The recorder's bookkeeping (not written): where the block starts in the encoder's stream of
  // blocks (how it chose bytes' front()), the sets and frames inside.
  std::uint64_t stream_offset = 0;
  std::uint64_t sets = 0;
  std::uint64_t frames = 0;
  std::uint64_t first_set = 0;
  std::uint64_t last_set = 0;
  std::uint64_t first_set_time = 0;  ///< log times of the first and last set
  std::uint64_t last_set_time = 0;
  /// Per camera, the sets by the camera's member status (the recorder's layout; sized once).
  std::vector<std::uint64_t> member_status;

  [[nodiscard]] bool empty() const noexcept { return messages == 0; }
};

class ChunkBuilder {
 public:
  /// Channels with ids below `channel_limit` may be used; finish() compresses the records with
  /// `compression`. Any thread (then one at a time).
  explicit ChunkBuilder(std::uint16_t channel_limit, Compression compression = Compression::none);

  /// Starts a chunk in `block` (its buffer is reused), its bytes `front` bytes into the buffer's
  /// storage (room a direct write can use: SegmentWriter::append).
  void begin(ChunkBlock& block, std::size_t front = 0);
  /// Appends a Message record whose data is `prefix` then `payload`.
  void add(const mcap::MessageHeader& header, std::span<const std::byte> prefix,
           std::span<const std::byte> payload);
  /// Bytes of records so far (uncompressed).
  [[nodiscard]] std::uint64_t records_size() const noexcept;
  /// Closes the chunk: its sizes, times and CRC (of the uncompressed records), the records
  /// compressed in place (where the block's bytes start: its front() is kept), then the Message
  /// Index records (offsets into the uncompressed records, as the spec says).
  void finish();
  [[nodiscard]] Compression compression() const noexcept { return compressor_.compression(); }

 private:
  Compressor compressor_;
  mcap::ByteBuffer compressed_;  // reused: no allocation per chunk in steady state
  ChunkBlock* block_ = nullptr;
  std::size_t records_at_ = 0;
  std::vector<std::vector<std::pair<std::uint64_t, std::uint64_t>>> index_;  // per channel
  std::vector<std::uint16_t> used_;  // channels with messages, in first-use order
};

/// What a segment starts with: every record of the data section before the first chunk.
struct SegmentStart {
  mcap::Header header;
  std::vector<mcap::Schema> schemas;
  std::vector<mcap::Channel> channels;
  std::vector<mcap::Metadata> metadata;
};

/// How a segment is written.
struct WriteOptions {
  /// O_DIRECT through an aligned staging buffer (see the top of this file); buffered where the
  /// filesystem refuses it.
  bool direct = false;
  /// Allocate the file's blocks ahead of the writes in steps of this many bytes (0: never):
  /// fallocate(2) with FALLOC_FL_KEEP_SIZE, so the file's length stays that of its data (readers,
  /// recovery and a kill -9 see exactly what they see without it) and close() releases what was
  /// not used. Where the filesystem has no fallocate (EOPNOTSUPP) it is skipped and
  /// preallocation_refused() says so; where it fails otherwise (a full disk) the write goes on
  /// without it.
  std::uint64_t preallocate = 0;
};

/// Where a segment writer's time went (steady clock, ns), for benchmarks and stats.
struct WriteTimes {
  std::uint64_t copy_ns = 0;      ///< copying appends into the direct-write staging buffer
  std::uint64_t write_ns = 0;     ///< in pwrite
  std::uint64_t allocate_ns = 0;  ///< in fallocate
  std::uint64_t allocations = 0;  ///< fallocate calls that succeeded
  std::uint64_t in_place = 0;     ///< direct appends written out of the block's own buffer
};

class SegmentWriter {
 public:
  /// Creates `path`.partial (refused if it or `path` exists) and writes the start. Errors name
  /// the file and the system's reason.
  [[nodiscard]] static Result<std::unique_ptr<SegmentWriter>> create(std::filesystem::path path,
                                                                     const SegmentStart& start,
                                                                     WriteOptions options = {});
  /// Closes the descriptor; a segment not closed with close() stays NAME.partial.
  ~SegmentWriter();
  SegmentWriter(const SegmentWriter&) = delete;
  SegmentWriter& operator=(const SegmentWriter&) = delete;

  /// Appends a finished block with one write. On failure (a full disk, an I/O error) the file is
  /// cut back to where it was, so it still ends on a whole record, and the error says why.
  /// A direct write may go out of the block's own buffer (see the top of this file): it then
  /// writes into the buffer's room before and behind the block's bytes, never into them.
  [[nodiscard]] Result<void> append(ChunkBlock& block);
  /// Appends a Metadata record to the data section.
  [[nodiscard]] Result<void> append(const mcap::Metadata& metadata);
  /// fdatasync: what was appended survives a power loss. It touches only the descriptor, so it
  /// may run on another thread beside append() (not beside close() or the destructor).
  [[nodiscard]] Result<void> sync() const;
  /// Writes Data End, the summary and the Footer, syncs and renames NAME.partial to NAME.
  [[nodiscard]] Result<void> close();
  /// The file is gone from its directory (deleted, or its directory removed).
  [[nodiscard]] bool removed() const;

  [[nodiscard]] std::uint64_t size() const noexcept { return size_; }
  [[nodiscard]] std::uint64_t chunks() const noexcept { return chunk_indexes_.size(); }
  [[nodiscard]] std::uint64_t messages() const noexcept { return stats_.message_count; }
  [[nodiscard]] const std::filesystem::path& path() const noexcept { return path_; }
  [[nodiscard]] std::filesystem::path partial_path() const;
  [[nodiscard]] bool closed() const noexcept { return closed_; }
  /// Writes go out with O_DIRECT (asked for, and not refused so far).
  [[nodiscard]] bool direct() const noexcept { return direct_; }
  /// Why O_DIRECT was asked for and is not used (empty otherwise): the call and the system's
  /// reason.
  [[nodiscard]] const std::string& direct_refused() const noexcept { return direct_refused_; }
  /// The block size direct writes are aligned to (4096, or more where statx asks for more).
  [[nodiscard]] std::size_t alignment() const noexcept { return align_; }
  /// The bytes of the file's last partial block (size() - tail() is aligned; 0 when buffered):
  /// the room a block's buffer needs in front of its bytes for a direct write out of it.
  [[nodiscard]] std::size_t tail() const noexcept { return tail_; }
  /// Why preallocation was asked for and is not used (empty otherwise): fallocate's reason.
  [[nodiscard]] const std::string& preallocation_refused() const noexcept {
    return preallocation_refused_;
  }
  /// Where the blocks allocated ahead end (0 without preallocation); size() or more.
  [[nodiscard]] std::uint64_t allocated_end() const noexcept { return allocated_end_; }
  [[nodiscard]] const WriteTimes& times() const noexcept { return times_; }

 private:
  SegmentWriter(std::filesystem::path path, int fd);
  /// Tries to turn O_DIRECT on; on refusal leaves the descriptor buffered and says why.
  void enable_direct();
  /// Writes `bytes` at size() (direct or buffered) and advances size(); on failure the file is
  /// cut back to size() and the error says why. The data CRC is the callers'.
  /// `own`: the buffer holding `bytes`, if a direct write may use its room (put_direct()).
  [[nodiscard]] Result<void> put(std::span<const std::byte> bytes, mcap::ByteBuffer* own = nullptr);
  [[nodiscard]] Result<void> put_buffered(std::span<const std::byte> bytes);
  [[nodiscard]] Result<void> put_direct(std::span<const std::byte> bytes, mcap::ByteBuffer* own);
  /// The stage holds at least `bytes` (false: mmap failed, errno says why).
  [[nodiscard]] bool grow_stage(std::size_t bytes);
  [[nodiscard]] Result<void> write_all(std::span<const std::byte> bytes);
  /// A write failed with `err`: the file cut back to size(), and the error naming it.
  [[nodiscard]] Result<void> cut_back(int err);
  /// Preallocates (WriteOptions::preallocate) so that `end` lies in allocated blocks.
  void allocate_to(std::uint64_t end);

  std::filesystem::path path_;
  int fd_ = -1;
  bool closed_ = false;
  std::uint64_t size_ = 0;
  std::uint32_t data_crc_ = 0;
  bool direct_ = false;
  bool was_direct_ = false;  // padded tails may lie past size_: close() truncates
  std::string direct_refused_;
  std::size_t align_ = 4096;
  std::uint64_t preallocate_ = 0;    // the step; 0 when off or refused
  std::uint64_t allocated_end_ = 0;  // blocks allocated ahead up to here (past size_)
  std::string preallocation_refused_;
  WriteTimes times_;
  // Direct writes: the staging buffer; its first tail_ bytes are the file's last partial block
  // (size_ - tail_ is aligned).
  std::byte* stage_ = nullptr;  // mmap'd, stage_capacity_ bytes
  std::size_t stage_capacity_ = 0;
  std::size_t tail_ = 0;
  std::vector<mcap::Schema> schemas_;
  std::vector<mcap::Channel> channels_;
  std::vector<mcap::ChunkIndex> chunk_indexes_;
  std::vector<mcap::MetadataIndex> metadata_indexes_;
  mcap::Statistics stats_;
  std::vector<std::uint64_t> channel_counts_;  // by channel id
};

}  // namespace omnicap::record
