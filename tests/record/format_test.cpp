// The MCAP writer and the scanning reader, in process: a round trip of every record, the RawImage
// CDR form, a segment cut at every record boundary and recovered (exactly the whole chunks
// before the cut come back, nothing else), random byte corruption (recover never fails on it and
// never yields a message that was not written), and the fuzz corpus replayed.

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "fuzz/fuzz_one.h"
#include "omnicap/record/mcap_reader.h"
#include "omnicap/record/mcap_writer.h"
#include "omnicap/record/take.h"
#include "omnicap/record/take_format.h"
#include "record/record_support.h"
#include "support/cli.h"

namespace omnicap::test {
namespace {

namespace fs = std::filesystem;
using namespace omnicap::record;

struct Written {
  std::vector<std::byte> file;
  std::map<Key, std::vector<std::byte>> messages;
  std::vector<std::pair<std::uint64_t, std::uint64_t>> chunks;  // [offset, end of its indexes)
  std::vector<std::vector<Key>> chunk_messages;
};

std::span<const std::byte> bytes_of(const std::string& s) {
  return {reinterpret_cast<const std::byte*>(s.data()), s.size()};
}

/// A segment of 2 cameras (8x4 Mono8), 6 chunks of 2 sets each, written by SegmentWriter.
Written small_segment(const fs::path& dir) {
  const SegmentStart start = test_segment_start(2);
  const fs::path path = dir / "seg-00000.mcap";
  auto w = SegmentWriter::create(path, start);
  EXPECT_TRUE(w) << w.error().message();
  ChunkBuilder builder(camera_channel_id(2));
  Written out;
  ChunkBlock block;
  mcap::ByteBuffer prefix;
  std::uint64_t seq = 0;
  for (int chunk = 0; chunk < 6; ++chunk) {
    builder.begin(block);
    out.chunk_messages.emplace_back();
    for (int s = 0; s < 2; ++s, ++seq) {
      const std::uint64_t t = 1'700'000'000'000'000'000ull + seq * 20'000'000;
      const std::string set =
          R"({"sequence":)" + std::to_string(seq) +
          R"(,"members":[{"camera":"c0","status":"present"},{"camera":"c1","status":"present"}]})";
      builder.add({kSetsChannelId, static_cast<std::uint32_t>(seq), t, t}, {}, bytes_of(set));
      Key k{kSetsChannelId, static_cast<std::uint32_t>(seq), t};
      out.messages[k].assign(bytes_of(set).begin(), bytes_of(set).end());
      out.chunk_messages.back().push_back(k);
      for (std::size_t c = 0; c < 2; ++c) {
        std::vector<std::byte> pixels(32);
        for (std::size_t i = 0; i < pixels.size(); ++i) pixels[i] = std::byte(seq * 7 + c * 3 + i);
        prefix.clear();
        write_raw_image_prefix(prefix, t, c == 0 ? "c0" : "c1", 8, 4, "mono8", 8, 32);
        builder.add({camera_channel_id(c), static_cast<std::uint32_t>(seq), t, t + 5},
                    prefix.span(), pixels);
        Key kc{camera_channel_id(c), static_cast<std::uint32_t>(seq), t};
        auto& m = out.messages[kc];
        m.assign(prefix.span().begin(), prefix.span().end());
        m.insert(m.end(), pixels.begin(), pixels.end());
        out.chunk_messages.back().push_back(kc);
      }
    }
    builder.finish();
    const std::uint64_t at = (*w)->size();
    EXPECT_TRUE((*w)->append(block));
    out.chunks.emplace_back(at, (*w)->size());
  }
  EXPECT_TRUE((*w)->close());
  out.file = read_file(path);
  return out;
}

TEST(TakeFormat, TheCrcIsZlibsCrc32WholeOrInPieces) {
  // The CRC-32 check value of "123456789" (the catalogue's CRC-32/ISO-HDLC, zlib's and MCAP's).
  const std::string check = "123456789";
  const auto bytes = std::as_bytes(std::span(check.data(), check.size()));
  EXPECT_EQ(record::mcap::crc32(bytes), 0xCBF43926u);
  // A running CRC over pieces is the CRC of the whole, at any cut; and over a large buffer.
  std::vector<std::byte> big(3'000'017);
  std::mt19937 random(7);
  for (auto& b : big) b = static_cast<std::byte>(random());
  const std::uint32_t whole = record::mcap::crc32(big);
  for (const std::size_t cut :
       {std::size_t{0}, std::size_t{1}, std::size_t{4095}, big.size() / 2}) {
    const std::span<const std::byte> all(big);
    EXPECT_EQ(record::mcap::crc32(all.subspan(cut), record::mcap::crc32(all.first(cut))), whole)
        << cut;
  }
  EXPECT_EQ(
      record::mcap::crc32_combine(
          record::mcap::crc32(std::span<const std::byte>(big).first(1000)),
          record::mcap::crc32(std::span<const std::byte>(big).subspan(1000)), big.size() - 1000),
      whole);
}

TEST(TakeFormat, RoundTripsEveryMessageAndRecord) {
  TempDir dir;
  const Written w = small_segment(dir.path());
  FileScan s;
  const auto got = messages_of_file(dir.path() / "seg-00000.mcap", &s);
  EXPECT_TRUE(s.complete());
  EXPECT_EQ(s.crc_errors(), 0u);
  EXPECT_EQ(s.chunks.size(), 6u);
  EXPECT_EQ(got, w.messages);
  ASSERT_TRUE(s.statistics);
  EXPECT_EQ(s.statistics->message_count, w.messages.size());
  EXPECT_EQ(s.statistics->chunk_count, 6u);
  ASSERT_EQ(s.channels.size(), 4u);
  EXPECT_EQ(s.channels[2].topic, "/camera/c0/image");
  ASSERT_EQ(s.metadata.size(), 1u);
  EXPECT_EQ(s.metadata[0].metadata[0].second, "rig: {}");
  // RawImage decodes back to what was written.
  RawImageView img;
  const auto& first =
      w.messages.at({camera_channel_id(1), 3, 1'700'000'000'000'000'000ull + 3 * 20'000'000});
  ASSERT_TRUE(parse_raw_image(first, img));
  EXPECT_EQ(img.frame_id, "c1");
  EXPECT_EQ(img.width, 8u);
  EXPECT_EQ(img.height, 4u);
  EXPECT_EQ(img.encoding, "mono8");
  EXPECT_EQ(img.step, 8u);
  EXPECT_EQ(img.timestamp_ns, 1'700'000'000'000'000'000ull + 3 * 20'000'000);
  EXPECT_EQ(img.data[0], std::byte(3 * 7 + 3));
}

TEST(TakeFormat, ABadChunkCrcIsCaughtAndOnlyThatChunkIsLost) {
  TempDir dir;
  Written w = small_segment(dir.path());
  // A pixel byte in the middle of chunk 2.
  std::vector<std::byte> bad = w.file;
  bad[(w.chunks[2].first + w.chunks[2].second) / 2] ^= std::byte{0x40};
  MemorySource src(bad);
  FileScan s;
  const auto got = messages_of(src, &s);
  EXPECT_FALSE(s.complete());
  EXPECT_GE(s.crc_errors(), 1u);
  EXPECT_EQ(got.size(), w.messages.size() - w.chunk_messages[2].size());
  for (const Key& k : w.chunk_messages[2]) EXPECT_EQ(got.count(k), 0u);
}

/// Every offset at which a record of the data section starts, and a few inside records.
std::vector<std::uint64_t> cut_points(const std::vector<std::byte>& file) {
  std::vector<std::uint64_t> cuts = {0, 4, 8};
  mcap::Cursor c(std::span<const std::byte>(file).subspan(8));
  while (c.remaining() > 8) {
    const std::uint64_t at = 8 + c.position();
    std::uint8_t op = 0;
    std::span<const std::byte> content;
    if (!c.u8(op) || !c.prefixed64(content)) break;
    cuts.push_back(at);
    cuts.push_back(at + 5);                       // inside the length
    cuts.push_back(at + 9 + content.size() / 2);  // inside the content
  }
  cuts.push_back(file.size() - 4);
  return cuts;
}

TEST(TakeFormat, ACutAtEveryRecordBoundaryRecoversExactlyTheWholeChunksBeforeIt) {
  TempDir dir;
  const Written w = small_segment(dir.path());
  int recovered = 0;
  for (const std::uint64_t cut : cut_points(w.file)) {
    const fs::path take = dir.path() / ("cut-" + std::to_string(cut));
    fs::create_directories(take);
    write_file(take / "seg-00000.mcap.partial", std::span<const std::byte>(w.file).first(cut));
    auto r = recover_take(take, "omnicap test");
    ASSERT_TRUE(r) << cut << ": " << r.error().message();
    ASSERT_EQ(r->segments.size(), 1u);
    const auto& seg = r->segments[0];
    std::uint64_t header_len = 0;
    for (int i = 0; i < 8; ++i) header_len |= static_cast<std::uint64_t>(w.file[9 + i]) << (8 * i);
    if (cut < 8 + 9 + header_len) {  // not even a whole Header: nothing to rebuild
      EXPECT_EQ(seg.action, "unreadable") << cut;
      continue;
    }
    ASSERT_EQ(seg.action, "recovered") << cut;
    ++recovered;
    std::map<Key, std::vector<std::byte>> expect;
    for (std::size_t c = 0; c < w.chunks.size(); ++c) {
      if (w.chunks[c].first + 9 > cut) continue;
      // A chunk is kept when the chunk record itself is whole (its indexes may be cut).
      const std::uint64_t chunk_end =
          w.chunks[c].first + 9 + mcap::kChunkFieldsBytes;  // lower bound of its end
      if (chunk_end > cut) continue;
      // The chunk's record length: read from the file.
      std::uint64_t len = 0;
      for (int i = 0; i < 8; ++i) {
        len |= static_cast<std::uint64_t>(w.file[w.chunks[c].first + 1 + i]) << (8 * i);
      }
      if (w.chunks[c].first + 9 + len > cut) continue;
      for (const Key& k : w.chunk_messages[c]) expect[k] = w.messages.at(k);
    }
    FileScan s;
    const auto got = messages_of_file(seg.recovered, &s);
    EXPECT_TRUE(s.complete()) << cut;
    EXPECT_EQ(got, expect) << "cut at " << cut;
    EXPECT_EQ(seg.kept_frames + seg.kept_sets, expect.size()) << cut;
    EXPECT_TRUE(seg.kept_original.empty()) << cut;  // only cut short: nothing else to keep
    // And the take verifies whole afterwards.
    auto t = inspect_take(take);
    ASSERT_TRUE(t);
    EXPECT_TRUE(t->ok) << cut << ": " << (t->problems.empty() ? "" : t->problems[0]);
  }
  EXPECT_GT(recovered, 30);
}

TEST(TakeFormat, RandomCorruptionNeverInventsDataAndKeepsEveryChunkBeforeIt) {
  TempDir dir;
  const Written w = small_segment(dir.path());
  std::mt19937_64 rng(8);
  for (int trial = 0; trial < 150; ++trial) {
    std::vector<std::byte> bad = w.file;
    const int flips = 1 + static_cast<int>(rng() % 4);
    std::uint64_t first_flip = bad.size();
    for (int f = 0; f < flips; ++f) {
      const std::uint64_t at = 8 + rng() % (bad.size() - 8);
      bad[at] ^= std::byte(1 + rng() % 255);
      first_flip = std::min(first_flip, at);
    }
    const fs::path take = dir.path() / ("bad-" + std::to_string(trial));
    fs::create_directories(take);
    write_file(take / "seg-00000.mcap", bad);
    auto r = recover_take(take, "omnicap test");
    ASSERT_TRUE(r) << trial << ": " << r.error().message();
    const auto& seg = r->segments.at(0);
    std::map<Key, std::vector<std::byte>> got;
    if (seg.action == "recovered") {
      got = messages_of_file(seg.recovered);
    } else if (seg.action == "intact") {
      got = messages_of_file(seg.file);  // the flip hit a byte no check covers (none: see below)
    }
    for (const auto& [k, data] : got) {
      auto it = w.messages.find(k);
      ASSERT_NE(it, w.messages.end()) << trial << ": a message that was never written";
      EXPECT_EQ(data, it->second) << trial;
    }
    if (seg.action == "unreadable") continue;  // the Header itself was hit
    for (std::size_t c = 0; c < w.chunks.size(); ++c) {
      if (w.chunks[c].second > first_flip) break;
      for (const Key& k : w.chunk_messages[c]) {
        EXPECT_EQ(got.count(k), 1u) << trial << ": chunk " << c << " lies before the damage";
      }
    }
  }
}

TEST(TakeFormat, FuzzCorpusReplays) {
  // Every input the fuzzer kept (corpus/: the seeds and a coverage-minimized set) and every one
  // that once crashed the reader (crashes/, if any), through the same code as the fuzz target.
  const fs::path fuzz = fs::path(OMNICAP_SOURCE_DIR) / "tests/record/fuzz";
  std::size_t files = 0;
  for (const char* dir : {"corpus", "crashes"}) {
    if (!fs::is_directory(fuzz / dir)) continue;
    for (const auto& e : fs::directory_iterator(fuzz / dir)) {
      const auto bytes = read_file(e.path());
      const std::size_t messages =
          fuzz_one(reinterpret_cast<const std::uint8_t*>(bytes.data()), bytes.size());
      // The whole takes among the seeds read back in full.
      if (e.path().filename().string().starts_with("whole")) {
        EXPECT_GT(messages, 0u) << e.path();
      }
      ++files;
    }
  }
  EXPECT_GE(files, 4u);
}

}  // namespace
}  // namespace omnicap::test
