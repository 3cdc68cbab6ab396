#pragma once
// MCAP records: our own encoder and decoder, written from the MCAP specification
// (foxglove/mcap, website/docs/spec/index.md; section names below are the spec's headings).
//
//   file = Magic Header <data section> [summary] [summary offsets] Footer Magic     ("File
//   Structure") record = <opcode u8><content length u64><content> ("Records")
//
// Integers are little-endian; a String is a u32 byte length and the bytes; a Map and an Array are a
// u32 byte length and the serialized entries ("Serialization"). The CRC is zlib's crc32.
//
// Encoding appends to a ByteBuffer (4 KiB-aligned storage, grown only when too small, so a reused
// buffer allocates nothing in steady state). Decoding reads from a span through a bounds-checked
// Cursor: every parse_* function returns false on content that is short, oversized or otherwise
// malformed, and never reads outside the span (the reader is fuzzed: tests/record/fuzz).
//
// Threading: everything here is a pure function or a value type; use one buffer per thread.

#include <algorithm>
#include <array>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace omnicap::record::mcap {

/// "Magic": 0x89 M C A P 0 \r \n (major version '0').
inline constexpr std::array<std::uint8_t, 8> kMagic = {0x89, 'M', 'C', 'A', 'P', 0x30, '\r', '\n'};
/// Opcode byte + u64 content length.
inline constexpr std::size_t kRecordPrefix = 9;

enum class Op : std::uint8_t {
  header = 0x01,
  footer = 0x02,
  schema = 0x03,
  channel = 0x04,
  message = 0x05,
  chunk = 0x06,
  message_index = 0x07,
  chunk_index = 0x08,
  attachment = 0x09,
  attachment_index = 0x0a,
  statistics = 0x0b,
  metadata = 0x0c,
  metadata_index = 0x0d,
  summary_offset = 0x0e,
  data_end = 0x0f,
};

/// The CRC-32 of bytes (zlib's, computed by libdeflate), continuing from `crc` (0 to start). Any
/// thread.
[[nodiscard]] std::uint32_t crc32(std::span<const std::byte> bytes, std::uint32_t crc = 0);
/// The crc32 of A followed by B from crc32(A), crc32(B) and B's length (zlib crc32_combine).
[[nodiscard]] std::uint32_t crc32_combine(std::uint32_t crc_a, std::uint32_t crc_b,
                                          std::uint64_t length_b);

/// A growable byte buffer with 4 KiB-aligned storage (for large aligned writes). Its bytes may
/// start `front()` bytes into the storage (clear_at()): room a direct write can use in front of
/// them (SegmentWriter puts a file's partial last block there, mcap_writer.h).
class ByteBuffer {
 public:
  ByteBuffer() = default;
  ByteBuffer(ByteBuffer&&) noexcept = default;
  ByteBuffer& operator=(ByteBuffer&&) noexcept = default;

  /// Room for `capacity` bytes from data() on.
  void reserve(std::size_t capacity);
  void clear() noexcept { size_ = 0; }
  /// Empties the buffer and starts its bytes `front` bytes into the storage.
  void clear_at(std::size_t front);
  /// Faults the storage in now (madvise MADV_POPULATE_WRITE), so that filling it later does not
  /// (where the kernel cannot, filling it faults it in as usual).
  void populate() noexcept;
  void resize(std::size_t size) {
    reserve(size);
    size_ = size;
  }
  [[nodiscard]] std::size_t size() const noexcept { return size_; }
  /// From data() on.
  [[nodiscard]] std::size_t capacity() const noexcept { return capacity_ - front_; }
  /// Bytes of storage before data() (its start is 4 KiB-aligned).
  [[nodiscard]] std::size_t front() const noexcept { return front_; }
  [[nodiscard]] std::byte* data() noexcept { return data_.get() + front_; }
  [[nodiscard]] const std::byte* data() const noexcept { return data_.get() + front_; }
  [[nodiscard]] std::span<const std::byte> span() const noexcept { return {data(), size_}; }

  void append(const void* bytes, std::size_t n) {
    if (size_ + n > capacity()) reserve(std::max(size_ + n, capacity() * 2));
    if (n > 0) std::memcpy(data() + size_, bytes, n);
    size_ += n;
  }
  void u8(std::uint8_t v) { append(&v, 1); }
  void u16(std::uint16_t v) { le(v); }
  void u32(std::uint32_t v) { le(v); }
  void u64(std::uint64_t v) { le(v); }
  /// "String": u32 length + bytes.
  void str(std::string_view s) {
    u32(static_cast<std::uint32_t>(s.size()));
    append(s.data(), s.size());
  }
  /// Overwrites a little-endian value already appended at `at`.
  void patch_u32(std::size_t at, std::uint32_t v) noexcept { patch(at, v); }
  void patch_u64(std::size_t at, std::uint64_t v) noexcept { patch(at, v); }

  /// Starts a record: writes the opcode and a placeholder length; returns where it starts.
  std::size_t begin_record(Op op) {
    const std::size_t at = size_;
    u8(static_cast<std::uint8_t>(op));
    u64(0);
    return at;
  }
  /// Ends the record begun at `at`: fills in its content length.
  void end_record(std::size_t at) noexcept { patch_u64(at + 1, size_ - at - kRecordPrefix); }

 private:
  struct Free {
    void operator()(std::byte* p) const noexcept;
  };
  template <typename T>
  void le(T v) {
    std::array<std::uint8_t, sizeof(T)> b{};
    for (std::size_t i = 0; i < sizeof(T); ++i) b[i] = static_cast<std::uint8_t>(v >> (8 * i));
    append(b.data(), b.size());
  }
  template <typename T>
  void patch(std::size_t at, T v) noexcept {
    for (std::size_t i = 0; i < sizeof(T); ++i) {
      data()[at + i] = static_cast<std::byte>(v >> (8 * i));
    }
  }

  std::unique_ptr<std::byte[], Free> data_;
  std::size_t front_ = 0;
  std::size_t size_ = 0;
  std::size_t capacity_ = 0;  // of the storage, front_ included
};

/// A bounds-checked reader over a span: each read fails (false) rather than run past the end,
/// and the cursor stays failed.
class Cursor {
 public:
  explicit Cursor(std::span<const std::byte> bytes) : bytes_(bytes) {}

  bool u8(std::uint8_t& v) { return le(v); }
  bool u16(std::uint16_t& v) { return le(v); }
  bool u32(std::uint32_t& v) { return le(v); }
  bool u64(std::uint64_t& v) { return le(v); }
  bool str(std::string& s) {
    std::span<const std::byte> b;
    if (!prefixed32(b)) return false;
    s.assign(reinterpret_cast<const char*>(b.data()), b.size());
    return true;
  }
  /// A u32-length-prefixed run of bytes (a String's, a Map's or an Array's body).
  bool prefixed32(std::span<const std::byte>& out) {
    std::uint32_t n = 0;
    return u32(n) && take(n, out);
  }
  bool prefixed64(std::span<const std::byte>& out) {
    std::uint64_t n = 0;
    return u64(n) && take(n, out);
  }
  bool take(std::uint64_t n, std::span<const std::byte>& out) {
    if (!ok_ || n > remaining()) return ok_ = false;
    out = bytes_.subspan(at_, static_cast<std::size_t>(n));
    at_ += static_cast<std::size_t>(n);
    return true;
  }
  [[nodiscard]] std::size_t remaining() const noexcept { return bytes_.size() - at_; }
  [[nodiscard]] std::size_t position() const noexcept { return at_; }
  [[nodiscard]] bool ok() const noexcept { return ok_; }
  [[nodiscard]] std::span<const std::byte> rest() const noexcept { return bytes_.subspan(at_); }

 private:
  template <typename T>
  bool le(T& v) {
    if (!ok_ || remaining() < sizeof(T)) return ok_ = false;
    T r = 0;
    for (std::size_t i = 0; i < sizeof(T); ++i) {
      r = static_cast<T>(r | static_cast<T>(static_cast<T>(bytes_[at_ + i]) << (8 * i)));
    }
    v = r;
    at_ += sizeof(T);
    return true;
  }

  std::span<const std::byte> bytes_;
  std::size_t at_ = 0;
  bool ok_ = true;
};

using StringMap = std::vector<std::pair<std::string, std::string>>;

// ---- Records (spec section "Records"; fields in the spec's order) ------------------------------

struct Header {  // op 0x01
  std::string profile;
  std::string library;
};
struct Footer {  // op 0x02
  std::uint64_t summary_start = 0;
  std::uint64_t summary_offset_start = 0;
  std::uint32_t summary_crc = 0;
};
struct Schema {  // op 0x03
  std::uint16_t id = 0;
  std::string name;
  std::string encoding;
  std::string data;
  bool operator==(const Schema&) const = default;
};
struct Channel {  // op 0x04
  std::uint16_t id = 0;
  std::uint16_t schema_id = 0;
  std::string topic;
  std::string message_encoding;
  StringMap metadata;
  bool operator==(const Channel&) const = default;
};
struct MessageHeader {  // op 0x05 without its data
  std::uint16_t channel_id = 0;
  std::uint32_t sequence = 0;
  std::uint64_t log_time = 0;
  std::uint64_t publish_time = 0;
};
inline constexpr std::size_t kMessageHeaderBytes = 2 + 4 + 8 + 8;
struct MessageView {
  MessageHeader header;
  std::span<const std::byte> data;
};
/// Chunk (op 0x06) fields before `records`, for an uncompressed chunk:
/// u64 start, u64 end, u64 uncompressed_size, u32 crc, String compression (""), u64 records length.
inline constexpr std::size_t kChunkFieldsBytes = 8 + 8 + 8 + 4 + 4 + 8;
struct ChunkView {
  std::uint64_t message_start_time = 0;
  std::uint64_t message_end_time = 0;
  std::uint64_t uncompressed_size = 0;
  std::uint32_t uncompressed_crc = 0;
  std::string compression;
  std::span<const std::byte> records;
};
struct MessageIndex {  // op 0x07
  std::uint16_t channel_id = 0;
  std::vector<std::pair<std::uint64_t, std::uint64_t>> records;  // (log_time, offset in chunk)
};
struct ChunkIndex {  // op 0x08
  std::uint64_t message_start_time = 0;
  std::uint64_t message_end_time = 0;
  std::uint64_t chunk_start_offset = 0;
  std::uint64_t chunk_length = 0;
  std::vector<std::pair<std::uint16_t, std::uint64_t>> message_index_offsets;
  std::uint64_t message_index_length = 0;
  std::string compression;
  std::uint64_t compressed_size = 0;
  std::uint64_t uncompressed_size = 0;
};
struct Statistics {  // op 0x0b
  std::uint64_t message_count = 0;
  std::uint16_t schema_count = 0;
  std::uint32_t channel_count = 0;
  std::uint32_t attachment_count = 0;
  std::uint32_t metadata_count = 0;
  std::uint32_t chunk_count = 0;
  std::uint64_t message_start_time = 0;
  std::uint64_t message_end_time = 0;
  std::vector<std::pair<std::uint16_t, std::uint64_t>> channel_message_counts;
};
struct Metadata {  // op 0x0c
  std::string name;
  StringMap metadata;
};
struct MetadataIndex {  // op 0x0d
  std::uint64_t offset = 0;
  std::uint64_t length = 0;
  std::string name;
};
struct SummaryOffset {  // op 0x0e
  std::uint8_t group_opcode = 0;
  std::uint64_t group_start = 0;
  std::uint64_t group_length = 0;
};

// ---- Encoding: each appends one whole record --------------------------------------------------

void write_magic(ByteBuffer& out);
void write(ByteBuffer& out, const Header& r);
void write(ByteBuffer& out, const Footer& r);
void write(ByteBuffer& out, const Schema& r);
void write(ByteBuffer& out, const Channel& r);
void write_message(ByteBuffer& out, const MessageHeader& h, std::span<const std::byte> data);
void write(ByteBuffer& out, const MessageIndex& r);
void write(ByteBuffer& out, const ChunkIndex& r);
void write(ByteBuffer& out, const Statistics& r);
void write(ByteBuffer& out, const Metadata& r);
void write(ByteBuffer& out, const MetadataIndex& r);
void write(ByteBuffer& out, const SummaryOffset& r);
/// Data End (op 0x0f): the CRC of every byte of the file before this record.
void write_data_end(ByteBuffer& out, std::uint32_t data_section_crc);

// ---- Decoding: each parses one record's content (after the 9-byte prefix) ----------------------
// "Records may be extended by adding new fields at the end": trailing bytes are ignored except
// where the spec fixes the size (Message, Data End, Footer).

[[nodiscard]] bool parse(std::span<const std::byte> content, Header& r);
[[nodiscard]] bool parse(std::span<const std::byte> content, Footer& r);
[[nodiscard]] bool parse(std::span<const std::byte> content, Schema& r);
[[nodiscard]] bool parse(std::span<const std::byte> content, Channel& r);
[[nodiscard]] bool parse(std::span<const std::byte> content, MessageView& r);
[[nodiscard]] bool parse(std::span<const std::byte> content, ChunkView& r);
[[nodiscard]] bool parse(std::span<const std::byte> content, MessageIndex& r);
[[nodiscard]] bool parse(std::span<const std::byte> content, ChunkIndex& r);
[[nodiscard]] bool parse(std::span<const std::byte> content, Statistics& r);
[[nodiscard]] bool parse(std::span<const std::byte> content, Metadata& r);
[[nodiscard]] bool parse(std::span<const std::byte> content, MetadataIndex& r);
[[nodiscard]] bool parse(std::span<const std::byte> content, SummaryOffset& r);
[[nodiscard]] bool parse_data_end(std::span<const std::byte> content, std::uint32_t& crc);

/// One record in a run of records (a chunk's `records`, or a whole section in memory).
struct RecordView {
  std::uint8_t opcode = 0;
  std::span<const std::byte> content;
  std::size_t offset = 0;  ///< of the opcode, from the start of the run
};
/// Splits `run` into records; stops (returns false) at the first record whose length runs past
/// the end, leaving the records before it in `out`.
[[nodiscard]] bool split_records(std::span<const std::byte> run, std::vector<RecordView>& out);

}  // namespace omnicap::record::mcap
