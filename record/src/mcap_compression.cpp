// Chunk compression through libzstd and liblz4's frame API (mcap_compression.h).

#include "omnicap/record/mcap_compression.h"

#include <lz4frame.h>
#include <zstd.h>

#include <algorithm>
#include <cstring>
#include <stdexcept>

#include <fmt/format.h>

namespace omnicap::record {

std::string_view chunk_compression_field(Compression c) {
  switch (c) {
    case Compression::zstd:
      return "zstd";
    case Compression::lz4:
      return "lz4";
    case Compression::none:
      break;
  }
  return "";
}

std::string_view to_string(Compression c) {
  return c == Compression::none ? "none" : chunk_compression_field(c);
}

std::optional<Compression> parse_compression(std::string_view name) {
  for (auto c : {Compression::none, Compression::zstd, Compression::lz4}) {
    if (name == to_string(c)) return c;
  }
  return std::nullopt;
}

namespace {

LZ4F_preferences_t lz4_preferences(std::size_t size) {
  LZ4F_preferences_t p;
  std::memset(&p, 0, sizeof p);
  // 4 MiB blocks (a chunk is a few MiB), the content size in the frame header (readers may size
  // their output from it), no lz4 checksums (the chunk's uncompressed_crc covers the records),
  // and autoFlush: every block goes straight to the output, nothing is held in the context.
  p.frameInfo.blockSizeID = LZ4F_max4MB;
  p.frameInfo.contentSize = size;
  p.autoFlush = 1;
  return p;
}

}  // namespace

Compressor::Compressor(Compression c, int zstd_level) : compression_(c), zstd_level_(zstd_level) {
  if (c == Compression::zstd) {
    ZSTD_CCtx* z = ZSTD_createCCtx();
    if (z == nullptr) throw std::bad_alloc();
    (void)ZSTD_CCtx_setParameter(z, ZSTD_c_compressionLevel, zstd_level_);
    (void)ZSTD_CCtx_setParameter(z, ZSTD_c_checksumFlag, 0);
    (void)ZSTD_CCtx_setParameter(z, ZSTD_c_contentSizeFlag, 1);
    context_ = z;
  } else if (c == Compression::lz4) {
    LZ4F_cctx* l = nullptr;
    if (LZ4F_isError(LZ4F_createCompressionContext(&l, LZ4F_VERSION))) throw std::bad_alloc();
    context_ = l;
  }
}

Compressor::~Compressor() {
  if (compression_ == Compression::zstd) ZSTD_freeCCtx(static_cast<ZSTD_CCtx*>(context_));
  if (compression_ == Compression::lz4) {
    (void)LZ4F_freeCompressionContext(static_cast<LZ4F_cctx*>(context_));
  }
}

void Compressor::compress(std::span<const std::byte> in, mcap::ByteBuffer& out) {
  out.clear();
  switch (compression_) {
    case Compression::none:
      out.append(in.data(), in.size());
      return;
    case Compression::zstd: {
      const std::size_t bound = ZSTD_compressBound(in.size());
      out.reserve(bound);
      const std::size_t n = ZSTD_compress2(static_cast<ZSTD_CCtx*>(context_), out.data(), bound,
                                           in.data(), in.size());
      if (ZSTD_isError(n)) {
        throw std::runtime_error(std::string("zstd compression failed: ") + ZSTD_getErrorName(n));
      }
      out.resize(n);
      return;
    }
    case Compression::lz4: {
      auto* l = static_cast<LZ4F_cctx*>(context_);
      const LZ4F_preferences_t prefs = lz4_preferences(in.size());
      const std::size_t bound = LZ4F_compressFrameBound(in.size(), &prefs);
      out.reserve(bound);
      auto* dst = reinterpret_cast<char*>(out.data());
      std::size_t at = 0;
      auto step = [&](std::size_t r) {
        if (LZ4F_isError(r)) {
          throw std::runtime_error(std::string("lz4 compression failed: ") + LZ4F_getErrorName(r));
        }
        at += r;
      };
      step(LZ4F_compressBegin(l, dst, bound, &prefs));
      step(LZ4F_compressUpdate(l, dst + at, bound - at, in.data(), in.size(), nullptr));
      step(LZ4F_compressEnd(l, dst + at, bound - at, nullptr));
      out.resize(at);
      return;
    }
  }
}

// ---- Decompression ------------------------------------------------------------------------------

namespace {

// Output room at `pos` in `out`, grown (doubling, from what the input suggests) up to `limit`
// bytes from data(): 0 when the limit is reached.
std::size_t room(mcap::ByteBuffer& out, std::size_t pos, std::size_t limit, std::size_t hint) {
  if (out.capacity() <= pos && pos < limit) {
    out.resize(pos);  // reserve() keeps size() bytes
    out.reserve(std::min(limit, std::max({pos * 2, hint, std::size_t{64} << 10})));
  }
  return std::min(out.capacity(), limit) - pos;
}

// No chunk is larger than this (the reader refuses larger records before it gets here).
constexpr std::uint64_t kMaxUncompressed = 1ull << 40;

// The first size to allocate for the output: the declared size, unless that is far more than the
// input could honestly hold at a usual ratio (then the output grows as it fills).
std::size_t first_guess(std::size_t in_size, std::uint64_t size) {
  return static_cast<std::size_t>(std::min<std::uint64_t>(
      size + 1, std::max<std::uint64_t>(std::uint64_t{in_size} * 16, std::uint64_t{1} << 20)));
}

}  // namespace

Decompressor::Decompressor() = default;

Decompressor::~Decompressor() {
  if (zstd_ != nullptr) ZSTD_freeDCtx(static_cast<ZSTD_DCtx*>(zstd_));
  if (lz4_ != nullptr) (void)LZ4F_freeDecompressionContext(static_cast<LZ4F_dctx*>(lz4_));
}

bool Decompressor::decompress(std::string_view compression, std::span<const std::byte> in,
                              std::uint64_t uncompressed_size, mcap::ByteBuffer& out,
                              std::string& why) {
  out.clear();
  if (uncompressed_size > kMaxUncompressed) {
    why = fmt::format("uncompressed_size {} is implausible", uncompressed_size);
    return false;
  }
  bool ok = false;
  if (compression == "zstd") {
    ok = zstd(in, uncompressed_size, out, why);
  } else if (compression == "lz4") {
    ok = lz4(in, uncompressed_size, out, why);
  } else {
    why = fmt::format("unknown compression '{}'", compression.substr(0, 64));
    return false;
  }
  if (ok && out.size() != uncompressed_size) {
    why = fmt::format("{} data decompresses to {} bytes; uncompressed_size says {}", compression,
                      out.size(), uncompressed_size);
    ok = false;
  }
  return ok;
}

bool Decompressor::zstd(std::span<const std::byte> in, std::uint64_t size, mcap::ByteBuffer& out,
                        std::string& why) {
  if (zstd_ == nullptr) {
    zstd_ = ZSTD_createDCtx();
    if (zstd_ == nullptr) throw std::bad_alloc();
  }
  auto* z = static_cast<ZSTD_DCtx*>(zstd_);
  (void)ZSTD_DCtx_reset(z, ZSTD_reset_session_only);
  // One byte beyond the declared size: room to see that the data holds more.
  const std::size_t limit = static_cast<std::size_t>(size) + 1;
  ZSTD_inBuffer ib{in.data(), in.size(), 0};
  std::size_t pos = 0;
  std::size_t hint = 1;  // ZSTD_decompressStream's: 0 once a frame is complete
  while (!(hint == 0 && ib.pos == ib.size)) {
    const std::size_t free = room(out, pos, limit, first_guess(in.size(), size));
    if (free == 0) break;  // more than the declared size: decompress() says so
    ZSTD_outBuffer ob{out.data(), pos + free, pos};
    const std::size_t in_before = ib.pos;
    hint = ZSTD_decompressStream(z, &ob, &ib);
    if (ZSTD_isError(hint)) {
      out.resize(pos);
      why = std::string("zstd: ") + ZSTD_getErrorName(hint);
      return false;
    }
    const bool progressed = ob.pos != pos || ib.pos != in_before;
    pos = ob.pos;
    if (hint != 0 && ib.pos == ib.size && ob.pos < ob.size) {
      out.resize(pos);
      why = "zstd: the data ends inside a frame";
      return false;
    }
    if (!progressed && ob.pos < ob.size) {
      out.resize(pos);
      why = "zstd: no progress";
      return false;
    }
  }
  out.resize(pos);
  return true;
}

bool Decompressor::lz4(std::span<const std::byte> in, std::uint64_t size, mcap::ByteBuffer& out,
                       std::string& why) {
  if (lz4_ == nullptr) {
    LZ4F_dctx* l = nullptr;
    if (LZ4F_isError(LZ4F_createDecompressionContext(&l, LZ4F_VERSION))) throw std::bad_alloc();
    lz4_ = l;
  }
  auto* l = static_cast<LZ4F_dctx*>(lz4_);
  LZ4F_resetDecompressionContext(l);
  const std::size_t limit = static_cast<std::size_t>(size) + 1;
  std::size_t src = 0;
  std::size_t pos = 0;
  std::size_t hint = 1;  // LZ4F_decompress's: 0 once a frame is complete
  while (!(hint == 0 && src == in.size())) {
    const std::size_t free = room(out, pos, limit, first_guess(in.size(), size));
    if (free == 0) break;
    std::size_t dst_n = free;
    std::size_t src_n = in.size() - src;
    hint = LZ4F_decompress(l, out.data() + pos, &dst_n, in.data() + src, &src_n, nullptr);
    if (LZ4F_isError(hint)) {
      out.resize(pos);
      why = std::string("lz4: ") + LZ4F_getErrorName(hint);
      return false;
    }
    pos += dst_n;
    src += src_n;
    if (hint != 0 && src == in.size() && dst_n < free) {
      out.resize(pos);
      why = "lz4: the data ends inside a frame";
      return false;
    }
    if (dst_n == 0 && src_n == 0) {
      out.resize(pos);
      why = "lz4: no progress";
      return false;
    }
  }
  out.resize(pos);
  return true;
}

}  // namespace omnicap::record
