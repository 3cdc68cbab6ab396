// MCAP writing: chunks and segment files (mcap_writer.h).

#include "omnicap/record/mcap_writer.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstring>

namespace omnicap::record {

namespace fs = std::filesystem;

// ---- ChunkBuilder ------------------------------------------------------------------------------

ChunkBuilder::ChunkBuilder(std::uint16_t channel_limit, Compression compression)
    : compressor_(compression), index_(channel_limit) {
  used_.reserve(channel_limit);
}

void ChunkBuilder::begin(ChunkBlock& block, std::size_t front) {
  block_ = &block;
  block.bytes.clear_at(front);
  block.index_offsets.clear();
  block.counts.clear();
  block.messages = block.sets = block.frames = 0;
  block.first_set = block.last_set = 0;
  block.first_set_time = block.last_set_time = 0;
  std::fill(block.member_status.begin(), block.member_status.end(), 0);
  block.start_time = block.end_time = 0;
  block.compression = compressor_.compression();
  for (std::uint16_t c : used_) index_[c].clear();
  used_.clear();
  // "Chunk (op=0x06)": the fields are filled in by finish().
  block.bytes.begin_record(mcap::Op::chunk);
  block.bytes.u64(0);                                           // message_start_time
  block.bytes.u64(0);                                           // message_end_time
  block.bytes.u64(0);                                           // uncompressed_size
  block.bytes.u32(0);                                           // uncompressed_crc
  block.bytes.str(chunk_compression_field(block.compression));  // "", "zstd" or "lz4"
  block.bytes.u64(0);                                           // records length
  records_at_ = block.bytes.size();
}

void ChunkBuilder::add(const mcap::MessageHeader& header, std::span<const std::byte> prefix,
                       std::span<const std::byte> payload) {
  ChunkBlock& b = *block_;
  auto& index = index_.at(header.channel_id);
  if (index.empty()) used_.push_back(header.channel_id);
  index.emplace_back(header.log_time, b.bytes.size() - records_at_);
  b.bytes.u8(static_cast<std::uint8_t>(mcap::Op::message));
  b.bytes.u64(mcap::kMessageHeaderBytes + prefix.size() + payload.size());
  b.bytes.u16(header.channel_id);
  b.bytes.u32(header.sequence);
  b.bytes.u64(header.log_time);
  b.bytes.u64(header.publish_time);
  b.bytes.append(prefix.data(), prefix.size());
  b.bytes.append(payload.data(), payload.size());
  if (b.messages == 0 || header.log_time < b.start_time) b.start_time = header.log_time;
  if (b.messages == 0 || header.log_time > b.end_time) b.end_time = header.log_time;
  ++b.messages;
}

std::uint64_t ChunkBuilder::records_size() const noexcept {
  return block_ == nullptr ? 0 : block_->bytes.size() - records_at_;
}

void ChunkBuilder::finish() {
  ChunkBlock& b = *block_;
  b.records_size = b.bytes.size() - records_at_;
  b.records_crc = mcap::crc32(b.bytes.span().subspan(records_at_));
  b.stored_size = b.records_size;
  b.stored_crc = b.records_crc;
  if (b.compression != Compression::none) {
    // "Chunk": `records` "compressed with the algorithm in the compression field";
    // uncompressed_size and uncompressed_crc are the uncompressed records'. Compressed aside, then
    // copied back over the records: the block's front (its place in the file's last block) stays.
    compressor_.compress(b.bytes.span().subspan(records_at_), compressed_);
    b.bytes.resize(records_at_);
    b.bytes.append(compressed_.data(), compressed_.size());
    b.stored_size = compressed_.size();
    b.stored_crc = mcap::crc32(compressed_.span());
  }
  b.bytes.end_record(0);
  b.bytes.patch_u64(mcap::kRecordPrefix + 0, b.start_time);
  b.bytes.patch_u64(mcap::kRecordPrefix + 8, b.end_time);
  b.bytes.patch_u64(mcap::kRecordPrefix + 16, b.records_size);
  b.bytes.patch_u32(mcap::kRecordPrefix + 24, b.records_crc);
  b.bytes.patch_u64(records_at_ - 8, b.stored_size);
  b.chunk_length = b.bytes.size();
  // "A sequence of Message Index records occurs immediately after each chunk", one per channel.
  mcap::MessageIndex mi;
  for (std::uint16_t c : used_) {
    b.index_offsets.emplace_back(c, b.bytes.size());
    b.counts.emplace_back(c, index_[c].size());
    mi.channel_id = c;
    mi.records.swap(index_[c]);
    mcap::write(b.bytes, mi);
    mi.records.swap(index_[c]);
  }
}

// ---- SegmentWriter -----------------------------------------------------------------------------

namespace {

std::string sys_error(int err) {
  return std::strerror(err);
}

constexpr std::size_t kMinAlignment = 4096;
constexpr std::size_t kPage = 4096;

std::size_t round_up(std::size_t n, std::size_t to) {
  return (n + to - 1) / to * to;
}

std::uint64_t now_ns() {
  return static_cast<std::uint64_t>(std::chrono::duration_cast<std::chrono::nanoseconds>(
                                        std::chrono::steady_clock::now().time_since_epoch())
                                        .count());
}

}  // namespace

SegmentWriter::SegmentWriter(fs::path path, int fd) : path_(std::move(path)), fd_(fd) {}

SegmentWriter::~SegmentWriter() {
  if (fd_ >= 0) ::close(fd_);
  if (stage_ != nullptr) ::munmap(stage_, stage_capacity_);
}

void SegmentWriter::enable_direct() {
  // open(2), NOTES, "O_DIRECT": since Linux 6.1 statx(2) with STATX_DIOALIGN says whether the
  // file takes direct I/O and how it must be aligned; where it does not say, try it.
  struct statx sx {};
  if (::statx(fd_, "", AT_EMPTY_PATH, STATX_DIOALIGN, &sx) == 0 &&
      (sx.stx_mask & STATX_DIOALIGN) != 0) {
    if (sx.stx_dio_offset_align == 0) {
      direct_refused_ = "statx: the filesystem has no direct I/O for this file";
      return;
    }
    if (sx.stx_dio_mem_align > kPage) {
      direct_refused_ =
          "statx: direct I/O needs buffers aligned to " + std::to_string(sx.stx_dio_mem_align);
      return;
    }
    align_ = std::max<std::size_t>(kMinAlignment, sx.stx_dio_offset_align);
  }
  const int flags = ::fcntl(fd_, F_GETFL);
  if (flags < 0 || ::fcntl(fd_, F_SETFL, flags | O_DIRECT) != 0) {
    direct_refused_ = "fcntl(F_SETFL, O_DIRECT): " + sys_error(errno);
    return;
  }
  direct_ = was_direct_ = true;
}

fs::path SegmentWriter::partial_path() const {
  return fs::path(path_.string() + ".partial");
}

Result<std::unique_ptr<SegmentWriter>> SegmentWriter::create(fs::path path,
                                                             const SegmentStart& start,
                                                             WriteOptions options) {
  std::error_code ec;
  if (fs::exists(path, ec)) return fail(path.string(), "already exists");
  const fs::path partial(path.string() + ".partial");
  const int fd = ::open(partial.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd < 0) return fail(partial.string(), "cannot create: " + sys_error(errno));
  std::unique_ptr<SegmentWriter> w(new SegmentWriter(std::move(path), fd));
  if (options.direct) w->enable_direct();
  w->preallocate_ = options.preallocate;
  w->schemas_ = start.schemas;
  w->channels_ = start.channels;
  std::uint16_t top = 0;
  for (const auto& c : start.channels) top = std::max(top, c.id);
  w->channel_counts_.assign(std::size_t{top} + 1, 0);

  mcap::ByteBuffer out;
  mcap::write_magic(out);
  mcap::write(out, start.header);
  for (const auto& s : start.schemas) mcap::write(out, s);
  for (const auto& c : start.channels) mcap::write(out, c);
  for (const auto& m : start.metadata) {
    const std::size_t at = out.size();
    mcap::write(out, m);
    w->metadata_indexes_.push_back({at, out.size() - at, m.name});
  }
  auto written = w->write_all(out.span());
  if (!written) return tl::unexpected(written.error());
  return w;
}

Result<void> SegmentWriter::put(std::span<const std::byte> bytes, mcap::ByteBuffer* own) {
  return direct_ ? put_direct(bytes, own) : put_buffered(bytes);
}

void SegmentWriter::allocate_to(std::uint64_t end) {
  if (preallocate_ == 0 || end <= allocated_end_) return;
  // fallocate(2): with FALLOC_FL_KEEP_SIZE "the file size (as reported by stat(2)) will not be
  // changed even if offset+len is greater than the file size. Preallocating zeroed blocks beyond
  // the end of the file in this manner is useful for optimizing append workloads." Filesystems
  // without it fail with EOPNOTSUPP. Blocks past the end are released by ftruncate(2) (close()).
  const std::uint64_t to = (end + preallocate_ - 1) / preallocate_ * preallocate_;
  const std::uint64_t t0 = now_ns();
  int rc = 0;
  do {
    rc = ::fallocate(fd_, FALLOC_FL_KEEP_SIZE, static_cast<off_t>(allocated_end_),
                     static_cast<off_t>(to - allocated_end_));
  } while (rc != 0 && errno == EINTR);
  times_.allocate_ns += now_ns() - t0;
  if (rc == 0) {
    allocated_end_ = to;
    ++times_.allocations;
    return;
  }
  // No fallocate here (EOPNOTSUPP), or not now (ENOSPC: a nearly full disk, where the blocks it
  // did get stay this file's, released at close): write on without it in this segment.
  preallocation_refused_ = "fallocate(FALLOC_FL_KEEP_SIZE): " + sys_error(errno);
  preallocate_ = 0;
}

Result<void> SegmentWriter::cut_back(int err) {
  // Back to the last whole record so the file stays readable; that also drops a direct write's
  // padding and releases the blocks allocated ahead: no more preallocation in this segment.
  if (::ftruncate(fd_, static_cast<off_t>(size_)) != 0) { /* the error below says enough */
  }
  preallocate_ = 0;
  return fail(partial_path().string(), "write failed: " + sys_error(err));
}

Result<void> SegmentWriter::put_buffered(std::span<const std::byte> bytes) {
  allocate_to(size_ + bytes.size());
  const std::uint64_t t0 = now_ns();
  std::size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n =
        ::pwrite(fd_, bytes.data() + done, bytes.size() - done, static_cast<off_t>(size_ + done));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      times_.write_ns += now_ns() - t0;
      return cut_back(n < 0 ? errno : ENOSPC);
    }
    done += static_cast<std::size_t>(n);
  }
  times_.write_ns += now_ns() - t0;
  size_ += bytes.size();
  return {};
}

bool SegmentWriter::grow_stage(std::size_t bytes) {
  if (bytes <= stage_capacity_) return true;
  const std::size_t capacity = round_up(bytes + bytes / 4, align_);
  void* p = ::mmap(nullptr, capacity, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  if (p == MAP_FAILED) return false;
  // open(2): O_DIRECT I/O on a private mapping must not race fork(2) unless MADV_DONTFORK.
  (void)::madvise(p, capacity, MADV_DONTFORK);
  auto* stage = static_cast<std::byte*>(p);
  if (tail_ > 0) std::memcpy(stage, stage_, tail_);
  if (stage_ != nullptr) ::munmap(stage_, stage_capacity_);
  stage_ = stage;
  stage_capacity_ = capacity;
  return true;
}

Result<void> SegmentWriter::put_direct(std::span<const std::byte> bytes, mcap::ByteBuffer* own) {
  // The tail (the file's last partial block, already on disk padded with zeros) goes in front
  // of the append, and the whole goes out from the tail's aligned offset, padded to whole blocks
  // (open(2), NOTES, "O_DIRECT": address, length and offset aligned): out of `own`, the append's
  // own buffer, where the tail fits in the room before its bytes and that room starts on a page
  // (the recorder places its blocks so: ChunkBlock::bytes' front), else out of the stage, the
  // append copied in behind the tail.
  const std::uint64_t base = size_ - tail_;
  const std::size_t total = tail_ + bytes.size();
  const std::size_t padded = round_up(total, align_);
  // The stage keeps the next tail in either case.
  if (!grow_stage(own != nullptr ? align_ : padded)) {
    return fail(partial_path().string(), "mmap: " + sys_error(errno));
  }
  const std::uint64_t t0 = now_ns();
  std::byte* out = stage_;
  if (own != nullptr && own->data() == bytes.data() && own->front() >= tail_ &&
      reinterpret_cast<std::uintptr_t>(own->data() - tail_) % kPage == 0 &&
      own->capacity() >= padded - tail_) {
    out = own->data() - tail_;
    if (tail_ > 0) std::memcpy(out, stage_, tail_);
    ++times_.in_place;
  } else {
    if (!grow_stage(padded)) return fail(partial_path().string(), "mmap: " + sys_error(errno));
    out = stage_;
    if (!bytes.empty()) std::memcpy(stage_ + tail_, bytes.data(), bytes.size());
  }
  std::memset(out + total, 0, padded - total);
  const std::uint64_t t1 = now_ns();
  times_.copy_ns += t1 - t0;
  allocate_to(base + padded);
  const std::uint64_t t2 = now_ns();
  std::size_t done = 0;
  while (done < padded) {
    const ssize_t n = ::pwrite(fd_, out + done, padded - done, static_cast<off_t>(base + done));
    if (n < 0 && errno == EINTR) continue;
    if (n < 0 && errno == EINVAL && done == 0) {
      // The filesystem refuses this direct write (open(2): misaligned O_DIRECT I/Os "can fail
      // with EINVAL"): write buffered from here on, the same bytes, without the padding.
      direct_refused_ = "pwrite with O_DIRECT (" + std::to_string(align_) +
                        "-byte aligned): " + sys_error(EINVAL);
      direct_ = false;
      const int flags = ::fcntl(fd_, F_GETFL);
      if (flags < 0 || ::fcntl(fd_, F_SETFL, flags & ~O_DIRECT) != 0) {
        return fail(partial_path().string(),
                    "fcntl: cannot turn O_DIRECT off: " + sys_error(errno));
      }
      if (::ftruncate(fd_, static_cast<off_t>(size_)) != 0) {
        return fail(partial_path().string(), "ftruncate: " + sys_error(errno));
      }
      times_.write_ns += now_ns() - t2;
      tail_ = 0;
      return put_buffered(bytes);
    }
    if (n <= 0) {
      times_.write_ns += now_ns() - t2;
      return cut_back(n < 0 ? errno : ENOSPC);  // the tail stays staged
    }
    done += static_cast<std::size_t>(n);
  }
  times_.write_ns += now_ns() - t2;
  const std::size_t next_tail = total % align_;
  if (next_tail > 0 && (out != stage_ || total > next_tail)) {
    std::memmove(stage_, out + (total - next_tail), next_tail);
  }
  tail_ = next_tail;
  size_ += bytes.size();
  return {};
}

Result<void> SegmentWriter::write_all(std::span<const std::byte> bytes) {
  auto r = put(bytes);
  if (!r) return r;
  data_crc_ = mcap::crc32(bytes, data_crc_);
  return {};
}

Result<void> SegmentWriter::append(ChunkBlock& block) {
  if (closed_) return fail(path_.string(), "already closed");
  const std::uint64_t at = size_;
  // The block's records were CRC'd once when built (as stored: compressed, when they are): the
  // data section CRC takes the chunk's prefix, then combines the records' CRC, then the message
  // indexes.
  const auto bytes = block.bytes.span();
  const std::size_t records_at = block.chunk_length - block.stored_size;
  auto written = put(bytes, &block.bytes);
  if (!written) return written;
  std::uint32_t crc = mcap::crc32(bytes.first(records_at), data_crc_);
  crc = mcap::crc32_combine(crc, block.stored_crc, block.stored_size);
  data_crc_ = mcap::crc32(bytes.subspan(block.chunk_length), crc);

  mcap::ChunkIndex ci;
  ci.message_start_time = block.start_time;
  ci.message_end_time = block.end_time;
  ci.chunk_start_offset = at;
  ci.chunk_length = block.chunk_length;
  for (const auto& [c, off] : block.index_offsets)
    ci.message_index_offsets.emplace_back(c, at + off);
  ci.message_index_length = bytes.size() - block.chunk_length;
  ci.compression = std::string(chunk_compression_field(block.compression));
  ci.compressed_size = block.stored_size;
  ci.uncompressed_size = block.records_size;
  chunk_indexes_.push_back(std::move(ci));
  if (block.messages > 0) {
    if (stats_.message_count == 0 || block.start_time < stats_.message_start_time) {
      stats_.message_start_time = block.start_time;
    }
    stats_.message_end_time = std::max(stats_.message_end_time, block.end_time);
  }
  stats_.message_count += block.messages;
  for (const auto& [c, n] : block.counts) {
    if (c < channel_counts_.size()) channel_counts_[c] += n;
  }
  return {};
}

Result<void> SegmentWriter::append(const mcap::Metadata& metadata) {
  mcap::ByteBuffer out;
  mcap::write(out, metadata);
  const std::uint64_t at = size_;
  auto r = write_all(out.span());
  if (!r) return r;
  metadata_indexes_.push_back({at, out.size(), metadata.name});
  return {};
}

Result<void> SegmentWriter::sync() const {
  if (::fdatasync(fd_) != 0) return fail(partial_path().string(), "fdatasync: " + sys_error(errno));
  return {};
}

bool SegmentWriter::removed() const {
  struct stat st {};
  if (::fstat(fd_, &st) != 0 || st.st_nlink == 0) return true;
  struct stat named {};
  const fs::path name = closed_ ? path_ : partial_path();
  return ::stat(name.c_str(), &named) != 0 || named.st_ino != st.st_ino;
}

Result<void> SegmentWriter::close() {
  if (closed_) return {};
  mcap::ByteBuffer out;
  mcap::write_data_end(out, data_crc_);
  const std::uint64_t summary_start = size_ + out.size();
  const std::size_t summary_at = out.size();
  std::vector<mcap::SummaryOffset> groups;
  auto group = [&](mcap::Op op, auto&& write_records) {
    const std::size_t at = out.size();
    write_records();
    if (out.size() > at) {
      groups.push_back({static_cast<std::uint8_t>(op), size_ + at, out.size() - at});
    }
  };
  // "All records in the summary section MUST be grouped by opcode"; Channels before Statistics.
  group(mcap::Op::schema, [&] {
    for (const auto& s : schemas_) mcap::write(out, s);
  });
  group(mcap::Op::channel, [&] {
    for (const auto& c : channels_) mcap::write(out, c);
  });
  group(mcap::Op::statistics, [&] {
    mcap::Statistics st = stats_;
    st.schema_count = static_cast<std::uint16_t>(schemas_.size());
    st.channel_count = static_cast<std::uint32_t>(channels_.size());
    st.metadata_count = static_cast<std::uint32_t>(metadata_indexes_.size());
    st.chunk_count = static_cast<std::uint32_t>(chunk_indexes_.size());
    st.channel_message_counts.clear();
    for (const auto& c : channels_)
      st.channel_message_counts.emplace_back(c.id, channel_counts_[c.id]);
    mcap::write(out, st);
  });
  group(mcap::Op::chunk_index, [&] {
    for (const auto& ci : chunk_indexes_) mcap::write(out, ci);
  });
  group(mcap::Op::metadata_index, [&] {
    for (const auto& mi : metadata_indexes_) mcap::write(out, mi);
  });
  const std::uint64_t summary_offset_start = size_ + out.size();
  for (const auto& g : groups) mcap::write(out, g);
  const std::size_t footer_at = out.size();
  mcap::write(out, mcap::Footer{summary_start, summary_offset_start, 0});
  // "summary_crc: all bytes from the start of the Summary section up through ...
  // summary_offset_start in the footer record."
  const std::uint32_t summary_crc = mcap::crc32(
      out.span().subspan(summary_at, footer_at + mcap::kRecordPrefix + 16 - summary_at));
  out.patch_u32(footer_at + mcap::kRecordPrefix + 16, summary_crc);
  mcap::write_magic(out);

  // What a failed close undoes, so that it can be tried again (the recorder does, after freeing
  // its reserve): the file's length, the data CRC and the staged tail.
  const std::uint64_t before = size_;
  const std::uint32_t crc_before = data_crc_;
  const std::vector<std::byte> tail_before(stage_, stage_ + tail_);
  auto undo = [&](const std::string& what, int err) -> Result<void> {
    if (::ftruncate(fd_, static_cast<off_t>(before)) != 0) { /* reported below */
    }
    size_ = before;
    data_crc_ = crc_before;
    tail_ = tail_before.size();
    if (tail_ > 0) std::memcpy(stage_, tail_before.data(), tail_);
    return fail(partial_path().string(), what + ": " + sys_error(err));
  };
  auto r = write_all(out.span());
  if (!r) return r;  // cut back already; the CRC and the tail are as they were
  // Direct writes left the last block padded with zeros, and preallocation left blocks allocated
  // past the end: cut the file to its true length before the sync and the rename, which releases
  // both (killed in between, it is a .partial whose Footer is followed by zeros: recover rebuilds
  // it).
  if ((was_direct_ || allocated_end_ > 0) && ::ftruncate(fd_, static_cast<off_t>(size_)) != 0)
    return undo("ftruncate", errno);
  if (::fdatasync(fd_) != 0) return undo("fdatasync", errno);
  std::error_code ec;
  fs::rename(partial_path(), path_, ec);
  if (ec)
    return fail(partial_path().string(),
                "cannot rename to " + path_.string() + ": " + ec.message());
  // The rename is durable once the directory is synced.
  const int dir = ::open(path_.parent_path().c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dir >= 0) {
    ::fsync(dir);
    ::close(dir);
  }
  ::close(fd_);
  fd_ = -1;
  closed_ = true;
  return {};
}

}  // namespace omnicap::record
