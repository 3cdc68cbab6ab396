// The scanning MCAP reader (mcap_reader.h).

#include "omnicap/record/mcap_reader.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <mutex>

#include <fmt/format.h>

#include "omnicap/record/mcap_compression.h"

namespace omnicap::record {

namespace fs = std::filesystem;

namespace {

// The buffers a scan reads records into. A chunk's buffer may outlive the scan's use of it (a
// caller keeps views of its messages, ScannedChunk::bytes), so each record gets one from here,
// and one given back when its last owner lets go is handed out again: steady state reads into
// memory already touched, with no allocation and no page faults.
class RecordBuffers : public std::enable_shared_from_this<RecordBuffers> {
 public:
  // Not a std::vector: growing one zeroes what the read overwrites anyway.
  struct Bytes {
    struct Free {
      void operator()(std::byte* p) const { std::free(p); }
    };
    std::unique_ptr<std::byte[], Free> data;
    std::size_t size = 0;
    std::size_t capacity = 0;
    [[nodiscard]] std::span<std::byte> span() const { return {data.get(), size}; }
  };
  using Buffer = std::shared_ptr<Bytes>;

  /// One holding `size` bytes (their values undefined): the smallest free one large enough, so
  /// that small records do not take the chunks' buffers (and a chunk then a fresh one).
  Buffer take(std::size_t size) {
    std::unique_ptr<Bytes> b;
    {
      const std::lock_guard lock(mutex_);
      auto best = free_.end();
      for (auto it = free_.begin(); it != free_.end(); ++it) {
        if ((*it)->capacity >= size &&
            (best == free_.end() || (*it)->capacity < (*best)->capacity)) {
          best = it;
        }
      }
      if (best != free_.end()) {
        b = std::move(*best);
        free_.erase(best);
      }
    }
    if (!b) b = std::make_unique<Bytes>();
    if (b->capacity < size) {
      // A chunk's in huge pages where the kernel has them: 8 page faults for a 16 MiB chunk
      // instead of 4096, and fewer TLB misses for the CRC and the frames read from it.
      constexpr std::size_t kHuge = std::size_t{2} << 20;
      if (size >= kHuge) {
        const std::size_t bytes = (size + kHuge - 1) / kHuge * kHuge;
        b->data.reset(static_cast<std::byte*>(std::aligned_alloc(kHuge, bytes)));
        if (b->data) (void)::madvise(b->data.get(), bytes, MADV_HUGEPAGE);
      } else {
        b->data.reset(static_cast<std::byte*>(std::malloc(std::max<std::size_t>(size, 1))));
      }
      if (!b->data) throw std::bad_alloc();
      b->capacity = size;
    }
    b->size = size;
    return {b.release(), [self = shared_from_this()](Bytes* p) { self->give(p); }};
  }

 private:
  static constexpr std::size_t kKept = 8;  // a few sets in flight past the reader, small ones
  void give(Bytes* p) {
    std::unique_ptr<Bytes> b(p);
    const std::lock_guard lock(mutex_);
    if (free_.size() < kKept) {
      free_.push_back(std::move(b));
      return;
    }
    // Full: keep the larger (the chunks' are the ones worth keeping).
    auto smallest = std::min_element(free_.begin(), free_.end(), [](const auto& x, const auto& y) {
      return x->capacity < y->capacity;
    });
    if ((*smallest)->capacity < b->capacity) *smallest = std::move(b);
  }
  std::mutex mutex_;
  std::vector<std::unique_ptr<Bytes>> free_;
};

}  // namespace

Result<std::unique_ptr<FileSource>> FileSource::open(const fs::path& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return fail(path.string(), std::string("cannot open: ") + std::strerror(errno));
  struct stat st {};
  if (::fstat(fd, &st) != 0) {
    const int err = errno;
    ::close(fd);
    return fail(path.string(), std::string("cannot stat: ") + std::strerror(err));
  }
  return std::unique_ptr<FileSource>(new FileSource(fd, static_cast<std::uint64_t>(st.st_size)));
}

FileSource::~FileSource() {
  ::close(fd_);
}

bool FileSource::read(std::uint64_t offset, std::span<std::byte> out) const {
  if (offset > size_ || out.size() > size_ - offset) return false;
  std::size_t done = 0;
  while (done < out.size()) {
    const ssize_t n =
        ::pread(fd_, out.data() + done, out.size() - done, static_cast<off_t>(offset + done));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return false;
    done += static_cast<std::size_t>(n);
  }
  return true;
}

bool MemorySource::read(std::uint64_t offset, std::span<std::byte> out) const {
  if (offset > bytes_.size() || out.size() > bytes_.size() - offset) return false;
  if (!out.empty()) std::memcpy(out.data(), bytes_.data() + offset, out.size());
  return true;
}

std::uint64_t FileScan::crc_errors() const {
  std::uint64_t n = 0;
  for (const auto& c : chunks) n += c.crc_ok ? 0 : 1;
  if (data_end && !data_crc_ok) ++n;
  if (data_end && !summary_ok) ++n;
  return n;
}

bool FileScan::complete() const {
  return magic_ok && header_ok && data_end && data_crc_ok && summary_ok && damage.empty() &&
         zero_padding == 0 && crc_errors() == 0;
}

const mcap::Channel* FileScan::channel(std::uint16_t id) const {
  for (const auto& c : channels) {
    if (c.id == id) return &c;
  }
  return nullptr;
}

namespace {

// Records other than chunks are small; a larger length is damage, not a record to load.
constexpr std::uint64_t kMaxSmallRecord = 64ull << 20;
constexpr std::uint64_t kMaxChunk = 4ull << 30;

bool known_opcode(std::uint8_t op) {
  return (op >= 0x01 && op <= 0x0f) || op >= 0x80;  // 0x80-0xff: private records
}

class Scanner {
 public:
  Scanner(const ByteSource& src, const MessageCallback& cb, const ScanContinue& keep_going)
      : src_(src), cb_(cb), keep_going_(keep_going) {}

  FileScan run() {
    r_.file_size = src_.size();
    std::array<std::byte, 8> magic{};
    if (!src_.read(0, magic) || std::memcmp(magic.data(), mcap::kMagic.data(), 8) != 0) {
      r_.damage.push_back({0, r_.file_size, "not an MCAP file (no magic at the start)"});
      return std::move(r_);
    }
    r_.magic_ok = true;
    zeros_ = trailing_zeros();
    crc_ = mcap::crc32(magic);
    std::uint64_t pos = 8;
    r_.valid_end = pos;
    bool lead = true;
    while (pos < r_.file_size) {
      std::string why;
      const std::uint64_t next = record_at(pos, lead, why);
      if (next == 0 && pos >= r_.file_size - zeros_) {
        // Only zeros from here to the end: an O_DIRECT writer's padded last block, not data.
        r_.zero_padding = r_.file_size - pos;
        break;
      }
      if (next == 0) {
        // Damage: skip to the next chunk that checks out, or to the end.
        const std::uint64_t found = resync(pos + 1);
        r_.damage.push_back({pos, found - pos, why});
        damaged_ = true;
        pos = found;
        continue;
      }
      if (!damaged_) r_.valid_end = next;
      pos = next;
      if (r_.data_end) break;
      if (keep_going_ && !keep_going_(r_)) return std::move(r_);
    }
    if (r_.data_end) read_summary(pos);
    return std::move(r_);
  }

 private:
  // Reads the record at pos; returns the offset after it, or 0 with `why` on damage.
  std::uint64_t record_at(std::uint64_t pos, bool& lead, std::string& why) {
    const std::uint64_t left = r_.file_size - pos;
    std::array<std::byte, mcap::kRecordPrefix> prefix{};
    if (left < prefix.size() || !src_.read(pos, prefix)) {
      why = fmt::format("truncated: {} bytes at offset {} are less than a record", left, pos);
      return 0;
    }
    mcap::Cursor pc(prefix);
    std::uint8_t op = 0;
    std::uint64_t len = 0;
    (void)pc.u8(op);
    (void)pc.u64(len);
    if (!known_opcode(op)) {
      why = fmt::format("offset {}: invalid opcode 0x{:02x}", pos, op);
      return 0;
    }
    if (len > left - prefix.size()) {
      why = fmt::format(
          "truncated: the record at offset {} (opcode 0x{:02x}) needs {} bytes, {} "
          "are left",
          pos, op, len, left - prefix.size());
      return 0;
    }
    if (len > (op == 0x06 ? kMaxChunk : kMaxSmallRecord)) {
      why = fmt::format("offset {}: record length {} is implausible", pos, len);
      return 0;
    }
    if (pos == 8 && op != static_cast<std::uint8_t>(mcap::Op::header)) {
      why = "the first record is not a Header";
      return 0;
    }
    buf_ = buffers_->take(static_cast<std::size_t>(len));
    if (!src_.read(pos + prefix.size(), buf_->span())) {
      why = fmt::format("offset {}: cannot read {} bytes", pos, len);
      return 0;
    }
    const std::span<const std::byte> content(buf_->span());
    const std::uint64_t end = pos + prefix.size() + len;
    switch (static_cast<mcap::Op>(op)) {
      case mcap::Op::header:
        if (pos != 8 || !mcap::parse(content, r_.header)) {
          why = fmt::format("offset {}: malformed or misplaced Header", pos);
          return 0;
        }
        r_.header_ok = true;
        break;
      case mcap::Op::schema: {
        mcap::Schema s;
        if (!mcap::parse(content, s)) {
          why = fmt::format("offset {}: malformed Schema", pos);
          return 0;
        }
        add_schema(std::move(s));
        break;
      }
      case mcap::Op::channel: {
        mcap::Channel c;
        if (!mcap::parse(content, c)) {
          why = fmt::format("offset {}: malformed Channel", pos);
          return 0;
        }
        add_channel(std::move(c));
        break;
      }
      case mcap::Op::metadata: {
        mcap::Metadata m;
        if (!mcap::parse(content, m)) {
          why = fmt::format("offset {}: malformed Metadata", pos);
          return 0;
        }
        r_.metadata.push_back(std::move(m));
        break;
      }
      case mcap::Op::chunk:
        lead = false;
        if (!chunk(pos, content, prefix, false, why)) return 0;
        return end;  // the data CRC was taken by chunk()
      case mcap::Op::message_index: {
        mcap::MessageIndex mi;
        if (!mcap::parse(content, mi)) {
          why = fmt::format("offset {}: malformed Message Index", pos);
          return 0;
        }
        if (!r_.chunks.empty() && r_.chunks.back().index_end == pos) {
          ScannedChunk& c = r_.chunks.back();
          c.index_end = end;
          if (!c.crc_ok) c.counts.emplace_back(mi.channel_id, mi.records.size());
        }
        break;
      }
      case mcap::Op::message: {
        mcap::MessageView m;
        if (!mcap::parse(content, m)) {
          why = fmt::format("offset {}: malformed Message", pos);
          return 0;
        }
        if (cb_) {
          ScannedChunk outside;
          outside.offset = pos;
          outside.crc_ok = true;
          cb_(outside, m);
        }
        break;
      }
      case mcap::Op::data_end: {
        std::uint32_t stored = 0;
        if (!mcap::parse_data_end(content, stored)) {
          why = fmt::format("offset {}: malformed Data End", pos);
          return 0;
        }
        r_.data_end = true;
        r_.data_crc_ok = !damaged_ && (stored == 0 || stored == crc_);
        break;
      }
      case mcap::Op::footer:
        why = fmt::format("offset {}: Footer before Data End", pos);
        return 0;
      default:
        break;  // attachments, summary records, private records: skipped
    }
    if (lead) r_.lead_end = end;
    crc_ = mcap::crc32(prefix, crc_);
    crc_ = mcap::crc32(content, crc_);
    return end;
  }

  // A chunk's records, checked: decompressed when they are compressed (into decompressed_),
  // their size and their CRC (uncompressed_crc covers the uncompressed records) checked. Returns
  // why not when they cannot be trusted ("" when they can). A chunk that does not decompress is
  // damaged exactly like one whose CRC fails: not read, its Message Indexes count what was lost.
  // Leaves the CRC of the records as stored (what the data section CRC takes) in stored_crc_.
  std::string records_of(const mcap::ChunkView& cv, std::span<const std::byte>& records) {
    stored_crc_ = mcap::crc32(cv.records);
    records = cv.records;
    std::uint32_t crc = stored_crc_;
    if (!cv.compression.empty()) {
      std::string failed;
      if (!decompressor_.decompress(cv.compression, cv.records, cv.uncompressed_size, decompressed_,
                                    failed)) {
        return "cannot decompress: " + failed;
      }
      records = decompressed_.span();
      crc = mcap::crc32(records);
    }
    if (cv.uncompressed_size != records.size()) {
      return "uncompressed_size does not match its records";
    }
    if (cv.uncompressed_crc != 0 && cv.uncompressed_crc != crc) {
      return fmt::format("CRC mismatch (stored {:08x}, computed {:08x})", cv.uncompressed_crc, crc);
    }
    return {};
  }

  bool chunk(std::uint64_t pos, std::span<const std::byte> content,
             std::span<const std::byte> prefix, bool resyncing, std::string& why) {
    mcap::ChunkView cv;
    if (!mcap::parse(content, cv)) {
      why = fmt::format("offset {}: malformed Chunk", pos);
      return false;
    }
    ScannedChunk c;
    c.offset = pos;
    c.length = prefix.size() + content.size();
    c.start_time = cv.message_start_time;
    c.end_time = cv.message_end_time;
    c.index_end = pos + c.length;
    c.found_by_resync = resyncing;
    c.compression = cv.compression;
    std::span<const std::byte> records;
    c.problem = records_of(cv, records);
    if (c.problem.empty()) {
      records_.clear();
      if (!mcap::split_records(records, records_)) {
        c.problem = "its records run past its end";
      } else {
        c.crc_ok = true;
        for (const auto& rec : records_) {
          if (rec.opcode == static_cast<std::uint8_t>(mcap::Op::schema)) {
            mcap::Schema s;
            if (mcap::parse(rec.content, s)) add_schema(std::move(s));
          } else if (rec.opcode == static_cast<std::uint8_t>(mcap::Op::channel)) {
            mcap::Channel ch;
            if (mcap::parse(rec.content, ch)) add_channel(std::move(ch));
          } else if (rec.opcode == static_cast<std::uint8_t>(mcap::Op::message)) {
            mcap::MessageView m;
            if (!mcap::parse(rec.content, m)) continue;
            auto it = std::find_if(c.counts.begin(), c.counts.end(),
                                   [&](const auto& p) { return p.first == m.header.channel_id; });
            if (it == c.counts.end()) {
              c.counts.emplace_back(m.header.channel_id, 1);
            } else {
              ++it->second;
            }
          }
        }
      }
    }
    // The data section CRC: the chunk's bytes before its records, then the records' CRC.
    const std::size_t fields = content.size() - cv.records.size();
    crc_ = mcap::crc32(prefix, crc_);
    crc_ = mcap::crc32(content.first(fields), crc_);
    crc_ = mcap::crc32_combine(crc_, stored_crc_, cv.records.size());
    r_.chunks.push_back(std::move(c));
    ScannedChunk& scanned = r_.chunks.back();
    if (scanned.crc_ok && cb_) {
      // content is *buf_ (record_at, resync); a compressed chunk's records are decompressed_.
      if (scanned.compression.empty()) scanned.bytes = buf_;
      for (const auto& rec : records_) {
        if (rec.opcode != static_cast<std::uint8_t>(mcap::Op::message)) continue;
        mcap::MessageView m;
        if (mcap::parse(rec.content, m)) cb_(scanned, m);
      }
      scanned.bytes.reset();
    }
    return true;
  }

  // The next offset >= from where a chunk parses and its CRC (not 0) holds; the end when none.
  // A compressed chunk ("zstd" or "lz4") must also decompress to its uncompressed_size.
  std::uint64_t resync(std::uint64_t from) {
    constexpr std::size_t kWindow = 1 << 20;
    // The chunk's prefix and fields up to its records, with a compression name of up to 4 bytes.
    constexpr std::size_t kHead = mcap::kRecordPrefix + mcap::kChunkFieldsBytes;
    constexpr std::size_t kHeadMax = kHead + 4;
    std::vector<std::byte> window;
    for (std::uint64_t base = from; base + kHead <= r_.file_size; base += kWindow) {
      const std::size_t n = static_cast<std::size_t>(
          std::min<std::uint64_t>(kWindow + kHeadMax, r_.file_size - base));
      window.resize(n);
      if (!src_.read(base, window)) break;
      for (std::size_t i = 0; i + kHead <= n && i < kWindow; ++i) {
        if (window[i] != std::byte{0x06}) continue;
        mcap::Cursor h(std::span<const std::byte>(window).subspan(i, std::min(kHeadMax, n - i)));
        std::uint8_t op = 0;
        std::uint32_t crc = 0;
        std::uint64_t len = 0, t0 = 0, t1 = 0, usize = 0, rlen = 0;
        std::string compression;
        (void)h.u8(op);
        (void)h.u64(len);
        (void)h.u64(t0);
        (void)h.u64(t1);
        (void)h.u64(usize);
        (void)h.u32(crc);
        // A compression name is "", "lz4" or "zstd" (registry.md): anything longer is no chunk.
        std::uint32_t name_len = 0;
        if (!h.u32(name_len) || name_len > 4) continue;
        std::span<const std::byte> name;
        if (!h.take(name_len, name) || !h.u64(rlen)) continue;
        compression.assign(reinterpret_cast<const char*>(name.data()), name.size());
        if (!compression.empty() && compression != "zstd" && compression != "lz4") continue;
        const std::uint64_t at = base + i;
        if (crc == 0 || (compression.empty() && rlen != usize) || usize > kMaxChunk ||
            len != mcap::kChunkFieldsBytes + name_len + rlen ||
            len > r_.file_size - at - mcap::kRecordPrefix || t1 < t0) {
          continue;
        }
        auto content = buffers_->take(static_cast<std::size_t>(len));
        if (!src_.read(at + mcap::kRecordPrefix, content->span())) continue;
        mcap::ChunkView cv;
        std::span<const std::byte> records;
        if (!mcap::parse(content->span(), cv) || !records_of(cv, records).empty()) continue;
        std::string why;
        buf_ = std::move(content);
        std::array<std::byte, mcap::kRecordPrefix> prefix{};
        std::copy_n(window.begin() + static_cast<std::ptrdiff_t>(i), prefix.size(), prefix.begin());
        const bool ok = chunk(at, buf_->span(), prefix, true, why);
        if (ok) return at + mcap::kRecordPrefix + len;
      }
    }
    return r_.file_size;
  }

  // Zero bytes at the end of the file, when fewer than kMaxZeroPadding (else 0: damage).
  std::uint64_t trailing_zeros() const {
    const std::uint64_t n = std::min<std::uint64_t>(kMaxZeroPadding, r_.file_size - 8);
    std::vector<std::byte> last(static_cast<std::size_t>(n));
    if (n == 0 || !src_.read(r_.file_size - n, last)) return 0;
    std::uint64_t zeros = 0;
    while (zeros < n && last[static_cast<std::size_t>(n - 1 - zeros)] == std::byte{0}) ++zeros;
    return zeros == kMaxZeroPadding ? 0 : zeros;
  }

  void read_summary(std::uint64_t data_end) {
    // The Footer and the magic end the file, or its padding (a close killed before it truncated
    // the padded last block; the magic ends in '\n', so the zeros after it are all padding).
    if (try_summary(data_end, r_.file_size)) return;
    if (zeros_ > 0 && try_summary(data_end, r_.file_size - zeros_)) r_.zero_padding = zeros_;
  }

  bool try_summary(std::uint64_t data_end, std::uint64_t file_end) {
    r_.summary_ok = false;
    r_.statistics.reset();
    read_summary_at(data_end, file_end);
    return r_.summary_ok;
  }

  void read_summary_at(std::uint64_t data_end, std::uint64_t file_end) {
    constexpr std::uint64_t kFooter = mcap::kRecordPrefix + 20;
    if (file_end < data_end + kFooter + 8) return;
    const std::uint64_t footer_at = file_end - 8 - kFooter;
    std::array<std::byte, kFooter + 8> tail{};
    if (!src_.read(footer_at, tail)) return;
    if (std::memcmp(tail.data() + kFooter, mcap::kMagic.data(), 8) != 0) return;
    if (tail[0] != std::byte{0x02}) return;
    mcap::Cursor fc(std::span<const std::byte>(tail).first(kFooter));
    std::uint8_t op = 0;
    std::uint64_t len = 0;
    mcap::Footer f;
    if (!fc.u8(op) || !fc.u64(len) || len != 20) return;
    if (!mcap::parse(std::span<const std::byte>(tail).subspan(mcap::kRecordPrefix, 20), f)) return;
    if (f.summary_start == 0) {
      r_.summary_ok = footer_at == data_end;
      return;
    }
    if (f.summary_start != data_end || f.summary_start > footer_at) return;
    std::vector<std::byte> summary(static_cast<std::size_t>(footer_at - f.summary_start));
    if (summary.size() > kMaxSmallRecord * 4 || !src_.read(f.summary_start, summary)) return;
    std::uint32_t crc = mcap::crc32(summary);
    crc = mcap::crc32(std::span<const std::byte>(tail).first(mcap::kRecordPrefix + 16), crc);
    if (f.summary_crc != 0 && f.summary_crc != crc) return;
    std::vector<mcap::RecordView> recs;
    if (!mcap::split_records(summary, recs)) return;
    for (const auto& rec : recs) {
      if (rec.opcode == static_cast<std::uint8_t>(mcap::Op::statistics)) {
        mcap::Statistics st;
        if (mcap::parse(rec.content, st)) r_.statistics = st;
      }
    }
    r_.summary_ok = true;
  }

  void add_schema(mcap::Schema s) {
    if (s.id == 0) return;  // "A Schema record with an id of zero is invalid"
    for (const auto& have : r_.schemas) {
      if (have.id == s.id) return;
    }
    r_.schemas.push_back(std::move(s));
  }
  void add_channel(mcap::Channel c) {
    for (const auto& have : r_.channels) {
      if (have.id == c.id) return;
    }
    r_.channels.push_back(std::move(c));
  }

  const ByteSource& src_;
  const MessageCallback& cb_;
  const ScanContinue& keep_going_;
  FileScan r_;
  std::uint64_t zeros_ = 0;  // trailing_zeros()
  std::uint32_t crc_ = 0;
  bool damaged_ = false;
  std::shared_ptr<RecordBuffers> buffers_ = std::make_shared<RecordBuffers>();
  RecordBuffers::Buffer buf_;  // the record being read
  std::vector<mcap::RecordView> records_;
  Decompressor decompressor_;
  mcap::ByteBuffer decompressed_;  // a compressed chunk's records (records_ may point into it)
  std::uint32_t stored_crc_ = 0;   // records_of(): of the records as stored
};

}  // namespace

FileScan scan(const ByteSource& source, const MessageCallback& on_message,
              const ScanContinue& keep_going) {
  return Scanner(source, on_message, keep_going).run();
}

}  // namespace omnicap::record
