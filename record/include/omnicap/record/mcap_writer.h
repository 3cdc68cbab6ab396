#pragma once
// Writing MCAP files: ChunkBuilder assembles one Chunk record (uncompressed, CRC of its records)
// followed by its Message Index records in one aligned buffer, a ChunkBlock. A block holds no
// file offsets, so it can be appended to any file: that is how a recorder moves to the next shard
// with the block that failed. SegmentWriter is one file: written as NAME.partial (magic, Header,
// the Schemas, Channels and leading Metadata in the data section, then whole blocks, each with one
// pwrite), and on close() Data End (with the data section CRC), the summary (Schemas, Channels,
// Statistics, Chunk Indexes, Metadata Indexes, grouped by opcode), Summary Offsets and the Footer
// (with the summary CRC), fdatasync, and the rename to NAME.
//
// Spec sections: "File Structure", "Chunk", "Message Index", "Chunk Index", "Data End",
// "Statistics", "Summary Offset", "Footer".
//
// Threading: a ChunkBuilder or a SegmentWriter is used by one thread at a time.

#include <sys/types.h>

#include <cstdint>
#include <filesystem>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "omnicap/core/error.h"
#include "omnicap/record/mcap.h"

namespace omnicap::record {

/// One Chunk record and its Message Index records, position-independent.
struct ChunkBlock {
  mcap::ByteBuffer bytes;
  std::uint64_t chunk_length = 0;  ///< the Chunk record's bytes (prefix included)
  std::uint64_t records_size = 0;
  std::uint32_t records_crc = 0;
  std::uint64_t start_time = 0;
  std::uint64_t end_time = 0;
  /// Channel -> offset of its Message Index record from the start of the block.
  std::vector<std::pair<std::uint16_t, std::uint64_t>> index_offsets;
  /// Channel -> messages in the chunk.
  std::vector<std::pair<std::uint16_t, std::uint64_t>> counts;
  std::uint64_t messages = 0;
  // The recorder's bookkeeping (not written): the sets and frames inside.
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
  /// Channels with ids below `channel_limit` may be used. Any thread (then one at a time).
  explicit ChunkBuilder(std::uint16_t channel_limit);

  /// Starts a chunk in `block` (its buffer is reused).
  void begin(ChunkBlock& block);
  /// Appends a Message record whose data is `prefix` then `payload`.
  void add(const mcap::MessageHeader& header, std::span<const std::byte> prefix,
           std::span<const std::byte> payload);
  /// Bytes of records so far.
  [[nodiscard]] std::uint64_t records_size() const noexcept;
  /// Closes the chunk: its sizes, times and CRC, then the Message Index records.
  void finish();

 private:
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

class SegmentWriter {
 public:
  /// Creates `path`.partial (refused if it or `path` exists) and writes the start. Errors name
  /// the file and the system's reason.
  [[nodiscard]] static Result<std::unique_ptr<SegmentWriter>> create(std::filesystem::path path,
                                                                     const SegmentStart& start);
  /// Closes the descriptor; a segment not closed with close() stays NAME.partial.
  ~SegmentWriter();
  SegmentWriter(const SegmentWriter&) = delete;
  SegmentWriter& operator=(const SegmentWriter&) = delete;

  /// Appends a finished block with one write. On failure (a full disk, an I/O error) the file is
  /// cut back to where it was, so it still ends on a whole record, and the error says why.
  [[nodiscard]] Result<void> append(const ChunkBlock& block);
  /// Appends a Metadata record to the data section.
  [[nodiscard]] Result<void> append(const mcap::Metadata& metadata);
  /// fdatasync: what was appended survives a power loss.
  [[nodiscard]] Result<void> sync();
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

 private:
  SegmentWriter(std::filesystem::path path, int fd);
  [[nodiscard]] Result<void> write_all(std::span<const std::byte> bytes);

  std::filesystem::path path_;
  int fd_ = -1;
  bool closed_ = false;
  std::uint64_t size_ = 0;
  std::uint32_t data_crc_ = 0;
  std::vector<mcap::Schema> schemas_;
  std::vector<mcap::Channel> channels_;
  std::vector<mcap::ChunkIndex> chunk_indexes_;
  std::vector<mcap::MetadataIndex> metadata_indexes_;
  mcap::Statistics stats_;
  std::vector<std::uint64_t> channel_counts_;  // by channel id
};

}  // namespace omnicap::record
