// MCAP records, encoded and decoded from the specification (foxglove/mcap,
// website/docs/spec/index.md): the field order and types of each record are the spec's tables.

#include "omnicap/record/mcap.h"

#include <sys/mman.h>

#include <libdeflate.h>
#include <zlib.h>

#include <cstdlib>
#include <new>

namespace omnicap::record::mcap {

std::uint32_t crc32(std::span<const std::byte> bytes, std::uint32_t crc) {
  // libdeflate's CRC-32 is zlib's (and MCAP's: the spec's "CRC32" is zlib's), computed with
  // PCLMULQDQ where the CPU has it: zlib's table-driven one would be the take reader's main
  // cost (scripts/bench-render-take times the read; bench/history.md has both figures).
  return libdeflate_crc32(crc, bytes.data(), bytes.size());
}

std::uint32_t crc32_combine(std::uint32_t crc_a, std::uint32_t crc_b, std::uint64_t length_b) {
  return static_cast<std::uint32_t>(
      ::crc32_combine64(crc_a, crc_b, static_cast<z_off64_t>(length_b)));
}

void ByteBuffer::Free::operator()(std::byte* p) const noexcept {
  std::free(p);
}

void ByteBuffer::reserve(std::size_t capacity) {
  if (front_ + capacity <= capacity_) return;
  constexpr std::size_t kAlign = 4096;
  const std::size_t rounded = (front_ + capacity + kAlign - 1) / kAlign * kAlign;
  auto* p = static_cast<std::byte*>(std::aligned_alloc(kAlign, rounded));
  if (p == nullptr) throw std::bad_alloc();
  if (size_ > 0) std::memcpy(p + front_, data(), size_);
  data_.reset(p);
  capacity_ = rounded;
}

void ByteBuffer::populate() noexcept {
  if (capacity_ > 0) (void)::madvise(data_.get(), capacity_, MADV_POPULATE_WRITE);
}

void ByteBuffer::clear_at(std::size_t front) {
  size_ = 0;
  if (front > capacity_) {
    front_ = 0;
    reserve(front);
  }
  front_ = front;
}

// ---- Encoding ----------------------------------------------------------------------------------

namespace {

void write_map(ByteBuffer& out, const StringMap& map) {
  const std::size_t at = out.size();
  out.u32(0);
  for (const auto& [k, v] : map) {
    out.str(k);
    out.str(v);
  }
  out.patch_u32(at, static_cast<std::uint32_t>(out.size() - at - 4));
}

template <typename V>
void write_u16_map(ByteBuffer& out, const std::vector<std::pair<std::uint16_t, V>>& map) {
  out.u32(static_cast<std::uint32_t>(map.size() * (2 + sizeof(V))));
  for (const auto& [k, v] : map) {
    out.u16(k);
    if constexpr (sizeof(V) == 8) out.u64(v);
  }
}

bool read_map(Cursor& c, StringMap& map) {
  std::span<const std::byte> body;
  if (!c.prefixed32(body)) return false;
  Cursor m(body);
  map.clear();
  while (m.remaining() > 0) {
    std::string k, v;
    if (!m.str(k) || !m.str(v)) return false;
    map.emplace_back(std::move(k), std::move(v));
  }
  return true;
}

bool read_u16_u64_map(Cursor& c, std::vector<std::pair<std::uint16_t, std::uint64_t>>& map) {
  std::span<const std::byte> body;
  if (!c.prefixed32(body) || body.size() % 10 != 0) return false;
  Cursor m(body);
  map.clear();
  map.reserve(body.size() / 10);
  while (m.remaining() > 0) {
    std::uint16_t k = 0;
    std::uint64_t v = 0;
    if (!m.u16(k) || !m.u64(v)) return false;
    map.emplace_back(k, v);
  }
  return true;
}

}  // namespace

void write_magic(ByteBuffer& out) {
  out.append(kMagic.data(), kMagic.size());
}

void write(ByteBuffer& out, const Header& r) {
  const std::size_t at = out.begin_record(Op::header);
  out.str(r.profile);
  out.str(r.library);
  out.end_record(at);
}

void write(ByteBuffer& out, const Footer& r) {
  const std::size_t at = out.begin_record(Op::footer);
  out.u64(r.summary_start);
  out.u64(r.summary_offset_start);
  out.u32(r.summary_crc);
  out.end_record(at);
}

void write(ByteBuffer& out, const Schema& r) {
  const std::size_t at = out.begin_record(Op::schema);
  out.u16(r.id);
  out.str(r.name);
  out.str(r.encoding);
  out.str(r.data);  // "uint32 length-prefixed Bytes": the same layout as a String
  out.end_record(at);
}

void write(ByteBuffer& out, const Channel& r) {
  const std::size_t at = out.begin_record(Op::channel);
  out.u16(r.id);
  out.u16(r.schema_id);
  out.str(r.topic);
  out.str(r.message_encoding);
  write_map(out, r.metadata);
  out.end_record(at);
}

void write_message(ByteBuffer& out, const MessageHeader& h, std::span<const std::byte> data) {
  out.u8(static_cast<std::uint8_t>(Op::message));
  out.u64(kMessageHeaderBytes + data.size());
  out.u16(h.channel_id);
  out.u32(h.sequence);
  out.u64(h.log_time);
  out.u64(h.publish_time);
  out.append(data.data(), data.size());
}

void write(ByteBuffer& out, const MessageIndex& r) {
  const std::size_t at = out.begin_record(Op::message_index);
  out.u16(r.channel_id);
  out.u32(static_cast<std::uint32_t>(r.records.size() * 16));
  for (const auto& [t, o] : r.records) {
    out.u64(t);
    out.u64(o);
  }
  out.end_record(at);
}

void write(ByteBuffer& out, const ChunkIndex& r) {
  const std::size_t at = out.begin_record(Op::chunk_index);
  out.u64(r.message_start_time);
  out.u64(r.message_end_time);
  out.u64(r.chunk_start_offset);
  out.u64(r.chunk_length);
  write_u16_map(out, r.message_index_offsets);
  out.u64(r.message_index_length);
  out.str(r.compression);
  out.u64(r.compressed_size);
  out.u64(r.uncompressed_size);
  out.end_record(at);
}

void write(ByteBuffer& out, const Statistics& r) {
  const std::size_t at = out.begin_record(Op::statistics);
  out.u64(r.message_count);
  out.u16(r.schema_count);
  out.u32(r.channel_count);
  out.u32(r.attachment_count);
  out.u32(r.metadata_count);
  out.u32(r.chunk_count);
  out.u64(r.message_start_time);
  out.u64(r.message_end_time);
  write_u16_map(out, r.channel_message_counts);
  out.end_record(at);
}

void write(ByteBuffer& out, const Metadata& r) {
  const std::size_t at = out.begin_record(Op::metadata);
  out.str(r.name);
  write_map(out, r.metadata);
  out.end_record(at);
}

void write(ByteBuffer& out, const MetadataIndex& r) {
  const std::size_t at = out.begin_record(Op::metadata_index);
  out.u64(r.offset);
  out.u64(r.length);
  out.str(r.name);
  out.end_record(at);
}

void write(ByteBuffer& out, const SummaryOffset& r) {
  const std::size_t at = out.begin_record(Op::summary_offset);
  out.u8(r.group_opcode);
  out.u64(r.group_start);
  out.u64(r.group_length);
  out.end_record(at);
}

void write_data_end(ByteBuffer& out, std::uint32_t data_section_crc) {
  const std::size_t at = out.begin_record(Op::data_end);
  out.u32(data_section_crc);
  out.end_record(at);
}

// ---- Decoding ----------------------------------------------------------------------------------

bool parse(std::span<const std::byte> content, Header& r) {
  Cursor c(content);
  return c.str(r.profile) && c.str(r.library);
}

bool parse(std::span<const std::byte> content, Footer& r) {
  Cursor c(content);
  return content.size() == 20 && c.u64(r.summary_start) && c.u64(r.summary_offset_start) &&
         c.u32(r.summary_crc);
}

bool parse(std::span<const std::byte> content, Schema& r) {
  Cursor c(content);
  return c.u16(r.id) && c.str(r.name) && c.str(r.encoding) && c.str(r.data);
}

bool parse(std::span<const std::byte> content, Channel& r) {
  Cursor c(content);
  return c.u16(r.id) && c.u16(r.schema_id) && c.str(r.topic) && c.str(r.message_encoding) &&
         read_map(c, r.metadata);
}

bool parse(std::span<const std::byte> content, MessageView& r) {
  Cursor c(content);
  if (!(c.u16(r.header.channel_id) && c.u32(r.header.sequence) && c.u64(r.header.log_time) &&
        c.u64(r.header.publish_time))) {
    return false;
  }
  r.data = c.rest();
  return true;
}

bool parse(std::span<const std::byte> content, ChunkView& r) {
  Cursor c(content);
  return c.u64(r.message_start_time) && c.u64(r.message_end_time) && c.u64(r.uncompressed_size) &&
         c.u32(r.uncompressed_crc) && c.str(r.compression) && c.prefixed64(r.records);
}

bool parse(std::span<const std::byte> content, MessageIndex& r) {
  Cursor c(content);
  std::span<const std::byte> body;
  if (!c.u16(r.channel_id) || !c.prefixed32(body) || body.size() % 16 != 0) return false;
  Cursor a(body);
  r.records.clear();
  r.records.reserve(body.size() / 16);
  while (a.remaining() > 0) {
    std::uint64_t t = 0, o = 0;
    if (!a.u64(t) || !a.u64(o)) return false;
    r.records.emplace_back(t, o);
  }
  return true;
}

bool parse(std::span<const std::byte> content, ChunkIndex& r) {
  Cursor c(content);
  return c.u64(r.message_start_time) && c.u64(r.message_end_time) && c.u64(r.chunk_start_offset) &&
         c.u64(r.chunk_length) && read_u16_u64_map(c, r.message_index_offsets) &&
         c.u64(r.message_index_length) && c.str(r.compression) && c.u64(r.compressed_size) &&
         c.u64(r.uncompressed_size);
}

bool parse(std::span<const std::byte> content, Statistics& r) {
  Cursor c(content);
  return c.u64(r.message_count) && c.u16(r.schema_count) && c.u32(r.channel_count) &&
         c.u32(r.attachment_count) && c.u32(r.metadata_count) && c.u32(r.chunk_count) &&
         c.u64(r.message_start_time) && c.u64(r.message_end_time) &&
         read_u16_u64_map(c, r.channel_message_counts);
}

bool parse(std::span<const std::byte> content, Metadata& r) {
  Cursor c(content);
  return c.str(r.name) && read_map(c, r.metadata);
}

bool parse(std::span<const std::byte> content, MetadataIndex& r) {
  Cursor c(content);
  return c.u64(r.offset) && c.u64(r.length) && c.str(r.name);
}

bool parse(std::span<const std::byte> content, SummaryOffset& r) {
  Cursor c(content);
  return c.u8(r.group_opcode) && c.u64(r.group_start) && c.u64(r.group_length);
}

bool parse_data_end(std::span<const std::byte> content, std::uint32_t& crc) {
  Cursor c(content);
  return content.size() == 4 && c.u32(crc);
}

bool split_records(std::span<const std::byte> run, std::vector<RecordView>& out) {
  Cursor c(run);
  while (c.remaining() > 0) {
    const std::size_t at = c.position();
    std::uint8_t op = 0;
    std::span<const std::byte> content;
    if (!c.u8(op) || !c.prefixed64(content)) return false;
    out.push_back({op, content, at});
  }
  return true;
}

}  // namespace omnicap::record::mcap
