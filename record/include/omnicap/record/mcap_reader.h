#pragma once
// Reading MCAP files the way a recovery tool must: a linear scan from the first byte that checks
// every CRC (each Chunk's `uncompressed_crc`, Data End's `data_section_crc`, the Footer's
// `summary_crc`), trusts no length it has not bounded by the file's size, and on damage says
// where and why, then looks for the next chunk whose structure and CRC check out (resync), so that
// one bad byte costs one chunk, not the rest of the file. It never yields a message from a chunk
// whose CRC failed: what it reports is what was written.
//
// Compressed chunks (`zstd`, `lz4`: mcap_compression.h) are decompressed and their
// `uncompressed_crc` checked over the uncompressed records. A chunk that does not decompress (a
// damaged frame, a size other than its `uncompressed_size`, an unknown compression) is damaged
// exactly as one whose CRC fails: counted in crc_errors(), its messages not yielded, its Message
// Index records counting what was lost, and the scan goes on. The data section CRC covers the
// records as stored (compressed).
//
// Zero padding. A file written with O_DIRECT (mcap_writer.h) ends, until its close truncates it,
// in its last block padded with zeros. No record starts with opcode 0x00 and the trailing magic
// ends in '\n', so zero bytes from the end of the last record to the end of the file, fewer than
// kMaxZeroPadding, are that padding: counted in FileScan::zero_padding, never data and never
// damage (a longer zero run is damage, as any other unreadable bytes). A file with padding is not
// complete(): other readers look for the Footer at the very end.
//
// Spec sections: "File Structure", "Records", "Chunk", "Message Index", "Data End", "Footer".
//
// Threading: scan() is reentrant; a ByteSource is read from one thread at a time.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "omnicap/core/error.h"
#include "omnicap/record/mcap.h"

namespace omnicap::record {

/// Random-access bytes: a file (pread) or memory (tests, the fuzzer).
class ByteSource {
 public:
  virtual ~ByteSource() = default;
  [[nodiscard]] virtual std::uint64_t size() const = 0;
  /// Reads exactly out.size() bytes at offset; false when they are not all there.
  [[nodiscard]] virtual bool read(std::uint64_t offset, std::span<std::byte> out) const = 0;
};

class FileSource final : public ByteSource {
 public:
  [[nodiscard]] static Result<std::unique_ptr<FileSource>> open(const std::filesystem::path& path);
  ~FileSource() override;
  FileSource(const FileSource&) = delete;
  FileSource& operator=(const FileSource&) = delete;
  [[nodiscard]] std::uint64_t size() const override { return size_; }
  [[nodiscard]] bool read(std::uint64_t offset, std::span<std::byte> out) const override;

 private:
  FileSource(int fd, std::uint64_t size) : fd_(fd), size_(size) {}
  int fd_;
  std::uint64_t size_;
};

class MemorySource final : public ByteSource {
 public:
  explicit MemorySource(std::span<const std::byte> bytes) : bytes_(bytes) {}
  [[nodiscard]] std::uint64_t size() const override { return bytes_.size(); }
  [[nodiscard]] bool read(std::uint64_t offset, std::span<std::byte> out) const override;

 private:
  std::span<const std::byte> bytes_;
};

/// One Chunk record met in the data section.
struct ScannedChunk {
  std::uint64_t offset = 0;  ///< of its opcode
  std::uint64_t length = 0;  ///< the whole record
  std::uint64_t start_time = 0;
  std::uint64_t end_time = 0;
  bool crc_ok = false;      ///< it decompressed, its CRC matched and its records parsed: trusted
  std::string problem;      ///< why not, when not
  std::string compression;  ///< its `compression` field: "", "zstd", "lz4"
  /// Messages per channel: counted from its records when crc_ok, else from the Message Index
  /// records after it (what was lost), when those parse.
  std::vector<std::pair<std::uint16_t, std::uint64_t>> counts;
  /// The Message Index records after it, as read (offset and length).
  std::uint64_t index_end = 0;  ///< end of its Message Index records (or of the chunk)
  bool found_by_resync = false;
  /// Set only while its messages are handed to the callback: the buffer their data point into,
  /// for a caller that keeps views of them past the callback (a reader handing frames on without
  /// copying them). Null for a compressed chunk, whose decompressed records are overwritten by
  /// the next one.
  std::shared_ptr<const void> bytes;
};

/// A stretch of the file that could not be read as records.
struct Damage {
  std::uint64_t offset = 0;
  std::uint64_t length = 0;  ///< bytes skipped (to the next good record, or to the end)
  std::string reason;
};

/// Longer zero runs at the end are damage, not an O_DIRECT writer's padded last block.
inline constexpr std::uint64_t kMaxZeroPadding = 64 * 1024;

struct FileScan {
  std::uint64_t file_size = 0;
  /// Zero bytes after the last record to the end of the file (padding; see the top).
  std::uint64_t zero_padding = 0;
  bool magic_ok = false;
  bool header_ok = false;
  mcap::Header header;
  std::vector<mcap::Schema> schemas;
  std::vector<mcap::Channel> channels;
  std::vector<mcap::Metadata> metadata;
  std::vector<ScannedChunk> chunks;
  /// Bytes of the start of the data section before the first chunk: magic, Header, Schemas,
  /// Channels, leading Metadata (what recover copies as it is).
  std::uint64_t lead_end = 0;
  bool data_end = false;
  bool data_crc_ok = false;  ///< Data End's CRC matched (or was 0: not available)
  bool summary_ok = false;   ///< the Footer and trailing magic are there and the summary CRC holds
  std::optional<mcap::Statistics> statistics;
  std::vector<Damage> damage;
  /// End of the last record read as whole before the first damage or the end.
  std::uint64_t valid_end = 0;

  /// CRC failures: chunks, the data section, the summary.
  [[nodiscard]] std::uint64_t crc_errors() const;
  /// A whole, closed file: structure complete, every CRC holds, no damage.
  [[nodiscard]] bool complete() const;
  [[nodiscard]] const mcap::Channel* channel(std::uint16_t id) const;
};

/// Called for every message of every chunk whose CRC holds, in file order.
using MessageCallback = std::function<void(const ScannedChunk& chunk, const mcap::MessageView&)>;

/// Asked after every record: false stops the scan there (a reader that has what it wanted).
using ScanContinue = std::function<bool(const FileScan& so_far)>;

/// Scans `source` (see the top of this file). Fails only when the source cannot be read at all;
/// a damaged file is a FileScan with damage. With `keep_going`, the scan stops after the first
/// record it says false to: what the FileScan says then covers the file up to there.
[[nodiscard]] FileScan scan(const ByteSource& source, const MessageCallback& on_message = {},
                            const ScanContinue& keep_going = {});

}  // namespace omnicap::record
