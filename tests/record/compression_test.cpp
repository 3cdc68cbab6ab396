// Compressed chunks (mcap_compression.h) and the rig's geometry in a take (take_geometry.h), in
// process: zstd and lz4 chunks through the writer (buffered and O_DIRECT, blocks placed where
// the file's last partial block goes) and the reader, every message identical to what was
// written; a flipped byte anywhere inside a compressed chunk detected and counted like a CRC
// failure (never a crash, never a message that was not written, the chunks after it still read,
// its Message Index counting the loss), and recovery keeping the rest; the decompressor refusing
// truncated data and lying sizes; and the FrameTransform of a camera checked numerically against
// the rig's pose (a world point through the message's rotation and translation lands where
// x_cam = R X + t says).

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include "omnicap/record/mcap_compression.h"
#include "omnicap/record/mcap_reader.h"
#include "omnicap/record/mcap_writer.h"
#include "omnicap/record/take.h"
#include "omnicap/record/take_format.h"
#include "omnicap/record/take_geometry.h"
#include "record/record_support.h"
#include "support/cli.h"
#include "support/small_rig.h"

namespace omnicap::test {
namespace {

namespace fs = std::filesystem;
using namespace omnicap::record;
using json = nlohmann::json;

constexpr int kCameras = 2;
constexpr std::uint32_t kSide = 64;

/// A camera image that compresses (smooth, with a little noise): kSide x kSide Mono8.
std::vector<std::byte> pixels(std::uint32_t seq, std::size_t camera, std::mt19937& rng) {
  std::vector<std::byte> p(std::size_t{kSide} * kSide);
  for (std::uint32_t y = 0; y < kSide; ++y) {
    for (std::uint32_t x = 0; x < kSide; ++x) {
      const auto v = (x / 4 + y / 4 + seq * 3 + camera * 40 + (rng() % 8 == 0 ? 1 : 0)) & 0xff;
      p[std::size_t{y} * kSide + x] = std::byte(v);
    }
  }
  return p;
}

struct Written {
  fs::path file;
  Messages messages;
  std::vector<std::pair<std::uint64_t, std::uint64_t>> chunks;  // [offset, end of its indexes)
  std::vector<std::vector<Key>> chunk_messages;
  std::vector<ChunkBlock> blocks;  // copies of what was appended: sizes, compression
};

/// A segment of kCameras cameras, 5 chunks of 3 sets each, compressed with `c`.
Written compressed_segment(const fs::path& dir, Compression c, bool direct) {
  Written out;
  out.file = dir / "seg-00000.mcap";
  auto w = SegmentWriter::create(out.file, test_segment_start(kCameras), WriteOptions{direct, 0});
  EXPECT_TRUE(w) << w.error().message();
  if (!w) return out;
  ChunkBuilder builder(camera_channel_id(kCameras), c);
  ChunkBlock block;
  mcap::ByteBuffer prefix;
  std::mt19937 rng(3);
  std::uint32_t seq = 0;
  for (int chunk = 0; chunk < 5; ++chunk) {
    // Begun where the file's partial last block goes (the recorder's placement: recorder.h), so
    // that a direct write goes out of the block's own buffer.
    builder.begin(block, (*w)->tail());
    out.chunk_messages.emplace_back();
    for (int s = 0; s < 3; ++s, ++seq) {
      const std::uint64_t t = 1'700'000'000'000'000'000ull + seq * 33'000'000ull;
      const std::string set = R"({"sequence":)" + std::to_string(seq) +
                              R"(,"members":[{"camera":"c0","status":"present"},)"
                              R"({"camera":"c1","status":"present"}]})";
      const auto set_bytes = std::span(reinterpret_cast<const std::byte*>(set.data()), set.size());
      builder.add({kSetsChannelId, seq, t, t}, {}, set_bytes);
      out.messages[{kSetsChannelId, seq, t}].assign(set_bytes.begin(), set_bytes.end());
      out.chunk_messages.back().push_back({kSetsChannelId, seq, t});
      for (std::size_t cam = 0; cam < kCameras; ++cam) {
        const auto px = pixels(seq, cam, rng);
        prefix.clear();
        write_raw_image_prefix(prefix, t, "c" + std::to_string(cam), kSide, kSide, "mono8", kSide,
                               static_cast<std::uint32_t>(px.size()));
        builder.add({camera_channel_id(cam), seq, t, t + 7}, prefix.span(), px);
        const Key k{camera_channel_id(cam), seq, t};
        auto& m = out.messages[k];
        m.assign(prefix.span().begin(), prefix.span().end());
        m.insert(m.end(), px.begin(), px.end());
        out.chunk_messages.back().push_back(k);
      }
    }
    builder.finish();
    const std::uint64_t at = (*w)->size();
    EXPECT_TRUE((*w)->append(block));
    out.chunks.emplace_back(at, (*w)->size());
    ChunkBlock copy;
    copy.records_size = block.records_size;
    copy.stored_size = block.stored_size;
    copy.compression = block.compression;
    out.blocks.push_back(std::move(copy));
  }
  if (direct) {
    EXPECT_GT((*w)->times().in_place, 0u) << "no block went out of its own buffer";
  }
  EXPECT_TRUE((*w)->close());
  return out;
}

class Compressed : public ::testing::TestWithParam<Compression> {};

TEST_P(Compressed, RoundTripsEveryMessageThroughWriterAndReader) {
  for (const bool direct : {false, true}) {
    TempDir dir;
    const Written w = compressed_segment(dir.path(), GetParam(), direct);
    FileScan s;
    const Messages got = messages_of_file(w.file, &s);
    EXPECT_TRUE(s.complete()) << direct;
    EXPECT_EQ(s.crc_errors(), 0u);
    EXPECT_EQ(got, w.messages) << "direct " << direct;
    ASSERT_EQ(s.chunks.size(), 5u);
    for (std::size_t c = 0; c < s.chunks.size(); ++c) {
      EXPECT_EQ(s.chunks[c].compression, chunk_compression_field(GetParam()));
      EXPECT_TRUE(s.chunks[c].crc_ok) << s.chunks[c].problem;
      // Camera images like these compress: the chunk on disk is smaller than its records.
      EXPECT_LT(w.blocks[c].stored_size, w.blocks[c].records_size * 3 / 4) << c;
    }
    ASSERT_TRUE(s.statistics);
    EXPECT_EQ(s.statistics->message_count, w.messages.size());
    // The take tools read it as any other: every frame, every set, whole.
    auto t = inspect_take(dir.path());
    ASSERT_TRUE(t);
    EXPECT_TRUE(t->ok) << (t->problems.empty() ? "" : t->problems[0]);
    EXPECT_EQ(t->frames, 5u * 3 * kCameras);
    EXPECT_EQ(t->sets, 15u);
  }
}

TEST_P(Compressed, AFlippedByteInsideACompressedChunkIsCountedNotACrash) {
  TempDir dir;
  const Written w = compressed_segment(dir.path(), GetParam(), true);
  const std::vector<std::byte> file = read_file(w.file);
  // Every 7th byte of chunk 2's records (the compressed data and its fields), one at a time.
  const std::uint64_t begin = w.chunks[2].first + mcap::kRecordPrefix + 8 + 8 + 8;
  const std::uint64_t end = w.chunks[2].first + mcap::kRecordPrefix + mcap::kChunkFieldsBytes +
                            chunk_compression_field(GetParam()).size() + w.blocks[2].stored_size;
  int damaged = 0;
  for (std::uint64_t at = begin; at < end; at += 7) {
    std::vector<std::byte> bad = file;
    bad[at] ^= std::byte{0x5a};
    MemorySource src(bad);
    FileScan s;
    const Messages got = messages_of(src, &s);
    // Never a message that was not written; every other chunk's messages still there.
    for (const auto& [k, data] : got) {
      auto it = w.messages.find(k);
      ASSERT_NE(it, w.messages.end()) << at << ": a message that was never written";
      ASSERT_EQ(data, it->second) << at;
    }
    for (std::size_t c = 0; c < w.chunks.size(); ++c) {
      if (c == 2) continue;
      for (const Key& k : w.chunk_messages[c]) ASSERT_EQ(got.count(k), 1u) << at << " chunk " << c;
    }
    // Always seen: the data section CRC covers the bytes as stored.
    EXPECT_GE(s.crc_errors(), 1u) << at;
    EXPECT_FALSE(s.complete()) << at;
    // (A flip that leaves the records as they were, a frame header bit the decompressor ignores,
    // costs no message.)
    if (got.size() == w.messages.size()) continue;
    ++damaged;
    // Found as a chunk (its length was not hit): damaged like a CRC failure, its Message
    // Indexes counting what it held.
    const auto bad_chunk =
        std::find_if(s.chunks.begin(), s.chunks.end(), [](const auto& c) { return !c.crc_ok; });
    if (bad_chunk != s.chunks.end() && bad_chunk->offset == w.chunks[2].first) {
      EXPECT_FALSE(bad_chunk->problem.empty());
      std::uint64_t counted = 0;
      for (const auto& [ch, n] : bad_chunk->counts) counted += n;
      EXPECT_EQ(counted, w.chunk_messages[2].size()) << at << ": " << bad_chunk->problem;
    }
  }
  EXPECT_GT(damaged, 0);

  // One flip in the middle of the compressed data: the take says what was lost, recovery keeps
  // the rest (written uncompressed: docs/take-format.md).
  std::vector<std::byte> bad = file;
  const std::uint64_t mid = (w.chunks[2].first + w.chunks[2].second) / 2;
  bad[mid] ^= std::byte{0x01};
  write_file(w.file, bad);
  auto t = inspect_take(dir.path());
  ASSERT_TRUE(t);
  EXPECT_FALSE(t->ok);
  EXPECT_EQ(t->crc_errors, 2u);  // the chunk and the data section
  EXPECT_EQ(t->lost_in_damage, 3u * kCameras);
  EXPECT_EQ(t->frames, 4u * 3 * kCameras);
  auto r = recover_take(dir.path(), "omnicap test");
  ASSERT_TRUE(r) << r.error().message();
  ASSERT_EQ(r->segments.size(), 1u);
  EXPECT_EQ(r->segments[0].action, "recovered");
  EXPECT_EQ(r->segments[0].damaged_chunks, 1u);
  EXPECT_EQ(r->segments[0].lost_frames, 3u * kCameras);
  EXPECT_EQ(r->segments[0].lost_sets, 3u);
  FileScan rs;
  const Messages kept = messages_of_file(r->segments[0].recovered, &rs);
  EXPECT_TRUE(rs.complete());
  Messages expect = w.messages;
  for (const Key& k : w.chunk_messages[2]) expect.erase(k);
  EXPECT_EQ(kept, expect);
  for (const auto& c : rs.chunks) EXPECT_EQ(c.compression, "");  // recovery writes uncompressed
}

INSTANTIATE_TEST_SUITE_P(TakeCompression, Compressed,
                         ::testing::Values(Compression::zstd, Compression::lz4),
                         [](const auto& p) { return std::string(to_string(p.param)); });

TEST(TakeCompression, AnUncompressedChunksMessagesCanBeKeptPastTheScanACompressedOnesCannot) {
  // A reader that hands frames on without copying them (render --take) keeps ScannedChunk::bytes
  // with its views: the scan must not read later chunks into a buffer still kept.
  for (const Compression c : {Compression::none, Compression::zstd}) {
    TempDir dir;
    const Written w = compressed_segment(dir.path(), c, false);
    auto src = FileSource::open(w.file);
    ASSERT_TRUE(src);
    std::vector<std::pair<Key, std::span<const std::byte>>> views;
    std::vector<std::shared_ptr<const void>> kept;
    std::size_t without_owner = 0;
    const FileScan s = scan(**src, [&](const ScannedChunk& chunk, const mcap::MessageView& m) {
      if (!chunk.bytes) {
        ++without_owner;
        return;
      }
      if (kept.empty() || kept.back() != chunk.bytes) kept.push_back(chunk.bytes);
      views.emplace_back(Key{m.header.channel_id, m.header.sequence, m.header.log_time}, m.data);
    });
    EXPECT_TRUE(s.complete());
    for (const auto& chunk : s.chunks) EXPECT_FALSE(chunk.bytes) << "set only during the callback";
    if (c != Compression::none) {
      EXPECT_TRUE(views.empty()) << to_string(c) << ": its buffer is reused";
      EXPECT_EQ(without_owner, w.messages.size());
      continue;
    }
    EXPECT_EQ(kept.size(), s.chunks.size()) << "one buffer a chunk";
    ASSERT_EQ(views.size(), w.messages.size());
    for (const auto& [key, data] : views) {
      const auto& expect = w.messages.at(key);
      EXPECT_TRUE(std::equal(data.begin(), data.end(), expect.begin(), expect.end()))
          << "message " << std::get<1>(key) << " of channel " << std::get<0>(key)
          << " changed after its chunk was read";
    }
  }
}

TEST(TakeCompression, TheDecompressorRefusesTruncatedDataAndLyingSizes) {
  std::vector<std::byte> records(100'000);
  for (std::size_t i = 0; i < records.size(); ++i) records[i] = std::byte((i / 13) & 0xff);
  for (const Compression c : {Compression::zstd, Compression::lz4}) {
    Compressor z(c);
    mcap::ByteBuffer packed;
    z.compress(records, packed);
    ASSERT_LT(packed.size(), records.size() / 4);
    Decompressor d;
    mcap::ByteBuffer out;
    std::string why;
    const auto name = chunk_compression_field(c);
    ASSERT_TRUE(d.decompress(name, packed.span(), records.size(), out, why)) << why;
    EXPECT_TRUE(std::equal(out.span().begin(), out.span().end(), records.begin(), records.end()));
    // The same context again (reused from chunk to chunk).
    ASSERT_TRUE(d.decompress(name, packed.span(), records.size(), out, why)) << why;
    EXPECT_EQ(out.size(), records.size());
    EXPECT_FALSE(
        d.decompress(name, packed.span().first(packed.size() / 2), records.size(), out, why));
    EXPECT_NE(why.find(name), std::string::npos) << why;
    EXPECT_FALSE(d.decompress(name, packed.span(), records.size() - 1, out, why));
    EXPECT_FALSE(d.decompress(name, packed.span(), records.size() + 1, out, why)) << name;
    EXPECT_NE(why.find("uncompressed_size"), std::string::npos) << why;
    // A size far beyond what the data holds allocates only what it decompresses to.
    EXPECT_FALSE(d.decompress(name, packed.span(), 1ull << 38, out, why));
    EXPECT_LE(out.capacity(), std::size_t{4} << 20);
    EXPECT_FALSE(d.decompress(name, {}, 10, out, why));
  }
  Decompressor d;
  mcap::ByteBuffer out;
  std::string why;
  EXPECT_FALSE(d.decompress("gzip", {}, 0, out, why));
  EXPECT_NE(why.find("unknown compression 'gzip'"), std::string::npos) << why;
  EXPECT_EQ(parse_compression("zstd"), Compression::zstd);
  EXPECT_EQ(parse_compression("none"), Compression::none);
  EXPECT_FALSE(parse_compression("ZSTD"));
  EXPECT_FALSE(parse_compression(""));
}

// ---- Geometry -----------------------------------------------------------------------------------

TEST(TakeGeometry, TheFrameTransformTakesARigPointWhereTheCamerasPoseSays) {
  // A camera with a measured pose: rotated about every axis and off the ring.
  CameraGeometry g;
  g.id = "cam07";
  g.intrinsics = {640, 480, 500.5, 501.25, 319.75, 240.125};
  g.distortion = {-0.21, 0.05, 0.001, -0.002, 0.0003};
  const Eigen::Matrix3d r = (Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitY()) *
                             Eigen::AngleAxisd(-0.2, Eigen::Vector3d::UnitX()) *
                             Eigen::AngleAxisd(0.1, Eigen::Vector3d::UnitZ()))
                                .toRotationMatrix();
  g.cam_from_world.rotation = r;
  g.cam_from_world.translation = {0.03, -0.01, -0.2};
  const json tf = json::parse(frame_transform_json(g, 1'700'000'000'123'456'789ull));
  EXPECT_EQ(tf["parent_frame_id"], "rig");
  EXPECT_EQ(tf["child_frame_id"], "cam07");
  EXPECT_EQ(tf["timestamp"]["sec"], 1'700'000'000u);
  EXPECT_EQ(tf["timestamp"]["nsec"], 123'456'789u);
  const Eigen::Vector3d t(tf["translation"]["x"], tf["translation"]["y"], tf["translation"]["z"]);
  const Eigen::Quaterniond q(tf["rotation"]["w"], tf["rotation"]["x"], tf["rotation"]["y"],
                             tf["rotation"]["z"]);
  EXPECT_NEAR(q.norm(), 1.0, 1e-12);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-3, 3);
  for (int i = 0; i < 20; ++i) {
    const Eigen::Vector3d world(u(rng), u(rng), u(rng));
    const Eigen::Vector3d cam = g.cam_from_world.apply(world);  // x_cam = R X + t
    // FrameTransform: a point p of the child (camera) frame is q p + t in the parent (rig) frame.
    EXPECT_LT((q * cam + t - world).norm(), 1e-12) << i;
    // And the other way: the rig point, brought into the camera's frame, is R X + t.
    EXPECT_LT((q.inverse() * (world - t) - cam).norm(), 1e-12) << i;
  }
  // The translation is the camera's centre in the rig.
  EXPECT_LT((t - g.cam_from_world.centre()).norm(), 1e-15);

  const json cal = json::parse(camera_calibration_json(g, 1'700'000'000'123'456'789ull));
  EXPECT_EQ(cal["frame_id"], "cam07");
  EXPECT_EQ(cal["width"], 640);
  EXPECT_EQ(cal["height"], 480);
  EXPECT_EQ(cal["distortion_model"], "plumb_bob");
  EXPECT_EQ(cal["D"], json({-0.21, 0.05, 0.001, -0.002, 0.0003}));
  EXPECT_EQ(cal["K"], json({500.5, 0.0, 319.75, 0.0, 501.25, 240.125, 0.0, 0.0, 1.0}));
  EXPECT_EQ(cal["R"], json({1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0}));
  EXPECT_EQ(cal["P"],
            json({500.5, 0.0, 319.75, 0.0, 0.0, 501.25, 240.125, 0.0, 0.0, 0.0, 1.0, 0.0}));
  EXPECT_EQ(cal["timestamp"]["nsec"], 123'456'789u);

  // A fisheye lens goes out as Foxglove's kannala_brandt, OpenCV's fisheye k1 k2 k3 k4.
  CameraGeometry wide = g;
  wide.distortion = Distortion::fisheye_lens({0.03, -0.01, 0.002, -0.0004});
  const json fisheye = json::parse(camera_calibration_json(wide, 0));
  EXPECT_EQ(fisheye["distortion_model"], "kannala_brandt");
  EXPECT_EQ(fisheye["D"], json({0.03, -0.01, 0.002, -0.0004}));
  EXPECT_EQ(fisheye["K"], cal["K"]);
}

TEST(TakeGeometry, TheRigsIdealPosesPutEachCameraOnTheRingLookingOutward) {
  const auto geometry = rig_geometry(small_rig(4, 32, 80, 0.25));
  ASSERT_EQ(geometry.size(), 4u);
  for (std::size_t i = 0; i < geometry.size(); ++i) {
    const json tf = json::parse(frame_transform_json(geometry[i], 0));
    const Eigen::Vector3d t(tf["translation"]["x"], tf["translation"]["y"], tf["translation"]["z"]);
    const Eigen::Quaterniond q(tf["rotation"]["w"], tf["rotation"]["x"], tf["rotation"]["y"],
                               tf["rotation"]["z"]);
    const double a = M_PI / 2 * static_cast<double>(i);
    // geometry.md: C = r (cos a, 0, -sin a), looking along (cos a, 0, -sin a): the camera's +z.
    EXPECT_LT((t - 0.25 * Eigen::Vector3d(std::cos(a), 0, -std::sin(a))).norm(), 1e-12) << i;
    EXPECT_LT((q * Eigen::Vector3d::UnitZ() - Eigen::Vector3d(std::cos(a), 0, -std::sin(a))).norm(),
              1e-12)
        << i;
    EXPECT_LT((q * Eigen::Vector3d::UnitY() - Eigen::Vector3d::UnitY()).norm(), 1e-12) << i;
    EXPECT_EQ(tf["child_frame_id"], geometry[i].id);
  }
  // The schemas Foxglove recognizes by name.
  EXPECT_EQ(camera_calibration_schema().name, "foxglove.CameraCalibration");
  EXPECT_EQ(camera_calibration_schema().encoding, "jsonschema");
  EXPECT_EQ(frame_transform_schema().name, "foxglove.FrameTransform");
  EXPECT_FALSE(json::parse(camera_calibration_schema().data).is_discarded());
  EXPECT_FALSE(json::parse(frame_transform_schema().data).is_discarded());
  // Their channels are not image channels.
  EXPECT_FALSE(is_camera_channel(kTransformsChannelId));
  EXPECT_FALSE(is_camera_channel(calibration_channel_id(0)));
  EXPECT_TRUE(is_camera_channel(camera_channel_id(kMaxCameras - 1)));
  EXPECT_FALSE(is_camera_channel(camera_channel_id(kMaxCameras)));
}

}  // namespace
}  // namespace omnicap::test
