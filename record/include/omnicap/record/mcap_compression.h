#pragma once
// Chunk compression: the MCAP registry's two well-known formats (foxglove/mcap,
// website/docs/spec/registry.md, "Compression formats": `lz4` and `zstd`; index.md, "Chunk": the
// `records` field "compressed with the algorithm in the `compression` field", `uncompressed_size`
// and `uncompressed_crc` of the uncompressed records). `lz4` is LZ4's frame format (lz4frame.h),
// as the reference readers decode it, not its raw block format; `zstd` is one Zstandard frame.
//
// A Compressor and a Decompressor keep their library contexts (and so their working memory) from
// one chunk to the next: compressing a stream of chunks allocates nothing in steady state but
// the growth of the caller's output buffer.
//
// Decompression trusts nothing: the output is grown as the data decompresses, never beyond the
// chunk's declared `uncompressed_size` (so a lying size allocates nothing it does not fill), and
// anything other than exactly that many bytes from exactly the whole input is an error with the
// reason (the reader then treats the chunk like one whose CRC failed: mcap_reader.h).
//
// Threading: one Compressor or Decompressor per thread; the free functions are pure.

#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>

#include "omnicap/record/mcap.h"

namespace omnicap::record {

enum class Compression { none, zstd, lz4 };

/// The Chunk `compression` field's value: "" (none), "zstd", "lz4".
[[nodiscard]] std::string_view chunk_compression_field(Compression c);
/// The name an option or a config key uses: "none", "zstd", "lz4".
[[nodiscard]] std::string_view to_string(Compression c);
/// Parses an option's value ("none", "zstd", "lz4"; exact); nullopt for anything else.
[[nodiscard]] std::optional<Compression> parse_compression(std::string_view name);
/// What parse_compression accepts, for messages: "none, zstd, lz4".
inline constexpr std::string_view kCompressionNames = "none, zstd, lz4";

class Compressor {
 public:
  /// zstd at `level` (1: its fastest regular level; what the recorder uses), lz4 at its default
  /// (fast) level. Compression::none copies.
  explicit Compressor(Compression c, int zstd_level = 1);
  ~Compressor();
  Compressor(const Compressor&) = delete;
  Compressor& operator=(const Compressor&) = delete;

  [[nodiscard]] Compression compression() const noexcept { return compression_; }
  /// Replaces `out`'s bytes with `in` compressed. Throws std::runtime_error only on a library
  /// failure that cannot happen with a buffer of the bound's size (a bug), std::bad_alloc.
  void compress(std::span<const std::byte> in, mcap::ByteBuffer& out);

 private:
  Compression compression_;
  int zstd_level_;
  void* context_ = nullptr;  // ZSTD_CCtx* or LZ4F_cctx*
};

class Decompressor {
 public:
  Decompressor();
  ~Decompressor();
  Decompressor(const Decompressor&) = delete;
  Decompressor& operator=(const Decompressor&) = delete;

  /// Decompresses a chunk's `records` (compressed with `compression`, a Chunk field's value:
  /// "zstd" or "lz4") into `out`, which must end up exactly `uncompressed_size` bytes long.
  /// False with `why` when the format is unknown, the data is malformed or truncated, or it
  /// decompresses to another size.
  [[nodiscard]] bool decompress(std::string_view compression, std::span<const std::byte> in,
                                std::uint64_t uncompressed_size, mcap::ByteBuffer& out,
                                std::string& why);

 private:
  [[nodiscard]] bool zstd(std::span<const std::byte> in, std::uint64_t size, mcap::ByteBuffer& out,
                          std::string& why);
  [[nodiscard]] bool lz4(std::span<const std::byte> in, std::uint64_t size, mcap::ByteBuffer& out,
                         std::string& why);
  void* zstd_ = nullptr;  // ZSTD_DCtx*, made on first use
  void* lz4_ = nullptr;   // LZ4F_dctx*
};

}  // namespace omnicap::record
