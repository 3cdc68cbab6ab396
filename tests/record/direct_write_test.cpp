// The MCAP writer's O_DIRECT path (mcap_writer.h, "Direct writes"): the same bytes as buffered
// writes for the same input (odd record sizes, Metadata between chunks, a sync in the middle),
// the padded last block on disk between appends, the fallback where a filesystem refuses
// O_DIRECT (ramfs; /dev/shm where its kernel refuses it), and a segment cut while its last block
// is padded (killed between appends, or between close's write and its ftruncate) recovering
// every chunk and never reading the zeros as data. Preallocation (WriteOptions::preallocate):
// the same file lengths and bytes, blocks allocated ahead that close() and recovery release, and
// filesystems without fallocate (ramfs) writing the same bytes without it, saying why.

#include <fcntl.h>
#include <sched.h>
#include <sys/mount.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "omnicap/config/rig.h"
#include "omnicap/record/mcap_reader.h"
#include "omnicap/record/mcap_writer.h"
#include "omnicap/record/take.h"
#include "omnicap/record/take_format.h"
#include "record/record_support.h"
#include "support/cli.h"
#include "support/small_rig.h"

namespace omnicap::test {
namespace {

namespace fs = std::filesystem;
using namespace omnicap::record;

SegmentStart segment_start() {
  return test_segment_start(1);
}

/// Payload sizes that put the chunk ends at every kind of offset within a 4096-byte block.
constexpr std::size_t kSizes[] = {1, 4095, 4096, 4097, 12345, (1u << 20) + 3, 7, 65536 - 9, 333};

/// A RawImage message (n x 1 Mono8) of n pixel bytes, as a camera channel carries.
std::vector<std::byte> image(std::size_t n, std::uint32_t seed, std::uint64_t t) {
  mcap::ByteBuffer prefix;
  write_raw_image_prefix(prefix, t, "c0", static_cast<std::uint32_t>(n), 1, "mono8",
                         static_cast<std::uint32_t>(n), static_cast<std::uint32_t>(n));
  std::vector<std::byte> m(prefix.span().begin(), prefix.span().end());
  for (std::size_t i = 0; i < n; ++i) m.push_back(std::byte((i * 131 + seed * 17 + 1) & 0xff));
  return m;
}

/// What the test writes: per chunk, its messages.
struct Script {
  std::vector<std::vector<std::pair<Key, std::vector<std::byte>>>> chunks;
};

Script script() {
  Script s;
  std::uint32_t seq = 0;
  for (std::size_t c = 0; c < std::size(kSizes); ++c) {
    s.chunks.emplace_back();
    for (std::size_t m = 0; m < 1 + c % 3; ++m, ++seq) {
      const std::uint64_t t = 1'700'000'000'000'000'000ull + seq * 1'000'000;
      s.chunks.back().push_back(
          {{camera_channel_id(0), seq, t}, image(kSizes[(c + m) % std::size(kSizes)], seq, t)});
    }
  }
  return s;
}

Messages all_messages(const Script& s, std::size_t chunks = SIZE_MAX) {
  Messages out;
  for (std::size_t c = 0; c < s.chunks.size() && c < chunks; ++c) {
    for (const auto& [k, v] : s.chunks[c]) out[k] = v;
  }
  return out;
}

/// Called after each append with the writer and the bytes of its file so far.
using AfterAppend = std::function<void(const SegmentWriter&, std::size_t appended)>;
/// Where each block begins in its buffer (ChunkBlock::bytes' front()), from the writer.
using FrontOf = std::function<std::size_t(const SegmentWriter&)>;

/// Writes `s` into `path` (chunk by chunk, a Metadata record after the third, a sync after the
/// fifth); closes it unless `close` is false (then it stays .partial, as after a kill -9).
std::unique_ptr<SegmentWriter> write_segment(const fs::path& path, const Script& s,
                                             WriteOptions options, bool close = true,
                                             std::size_t chunks = SIZE_MAX,
                                             const AfterAppend& after = {},
                                             const FrontOf& front_of = {}) {
  auto w = SegmentWriter::create(path, segment_start(), options);
  EXPECT_TRUE(w) << w.error().message();
  if (!w) return nullptr;
  ChunkBuilder builder(camera_channel_id(1));
  ChunkBlock block;
  std::size_t appended = 0;
  for (std::size_t c = 0; c < s.chunks.size() && c < chunks; ++c) {
    builder.begin(block, front_of ? front_of(**w) : 0);
    for (const auto& [k, v] : s.chunks[c]) {
      builder.add({std::get<0>(k), std::get<1>(k), std::get<2>(k), std::get<2>(k) + 1}, {}, v);
    }
    builder.finish();
    // A write out of the block's own buffer uses the room around its bytes, never the bytes.
    const std::vector<std::byte> before(block.bytes.span().begin(), block.bytes.span().end());
    EXPECT_TRUE((*w)->append(block));
    EXPECT_TRUE(std::equal(before.begin(), before.end(), block.bytes.span().begin(),
                           block.bytes.span().end()));
    if (after) after(**w, ++appended);
    if (c == 2) {
      EXPECT_TRUE((*w)->append(mcap::Metadata{"omnicap.note", {{"odd", std::string(77, 'x')}}}));
      if (after) after(**w, ++appended);
    }
    if (c == 4) {
      EXPECT_TRUE((*w)->sync());
    }
  }
  if (close) {
    EXPECT_TRUE((*w)->close());
  }
  return std::move(*w);
}

/// Whether a file in `dir` can be opened with O_DIRECT.
bool takes_o_direct(const fs::path& dir) {
  const fs::path probe = dir / ".o_direct_probe";
  const int fd = ::open(probe.c_str(), O_WRONLY | O_CREAT | O_DIRECT | O_CLOEXEC, 0644);
  if (fd >= 0) ::close(fd);
  std::error_code ec;
  fs::remove(probe, ec);
  return fd >= 0;
}

TEST(DirectWrite, WritesTheSameBytesAsBufferedWritesWithThePaddedTailOnDiskBetweenAppends) {
  TempDir dir;
  if (!takes_o_direct(dir.path())) GTEST_SKIP() << dir.path() << " refuses O_DIRECT";
  const Script s = script();
  const fs::path buffered = dir.path() / "buffered.mcap";
  const fs::path direct = dir.path() / "direct.mcap";
  // The buffered file after every append, to compare the direct one against as it grows.
  std::vector<std::vector<std::byte>> buffered_states;
  (void)write_segment(buffered, s, {false}, true, SIZE_MAX, [&](const SegmentWriter& w, auto) {
    buffered_states.push_back(read_file(w.partial_path()));
  });
  std::size_t checked = 0;
  auto dw = write_segment(
      direct, s, {true}, true, SIZE_MAX, [&](const SegmentWriter& w, std::size_t appended) {
        ASSERT_TRUE(w.direct()) << w.direct_refused();
        const auto& expect = buffered_states.at(appended - 1);
        const auto got = read_file(w.partial_path());
        ASSERT_EQ(w.size(), expect.size());
        // The true bytes, then zeros to a whole block: nothing held back.
        ASSERT_EQ(got.size() % w.alignment(), 0u);
        ASSERT_GE(got.size(), expect.size());
        ASSERT_LT(got.size() - expect.size(), w.alignment());
        EXPECT_TRUE(std::equal(expect.begin(), expect.end(), got.begin()));
        EXPECT_TRUE(std::all_of(got.begin() + std::ptrdiff_t(expect.size()), got.end(),
                                [](std::byte b) { return b == std::byte{0}; }));
        ++checked;
      });
  ASSERT_TRUE(dw);
  EXPECT_TRUE(dw->direct());
  EXPECT_TRUE(dw->direct_refused().empty());
  EXPECT_EQ(checked, buffered_states.size());
  const auto a = read_file(buffered);
  const auto b = read_file(direct);
  EXPECT_NE(a.size() % 4096, 0u);  // the test means something: the true length is not aligned
  ASSERT_EQ(a.size(), b.size());
  EXPECT_TRUE(a == b) << "the direct file differs from the buffered one";
  FileScan scanned;
  EXPECT_EQ(messages_of_file(direct, &scanned), all_messages(s));
  EXPECT_TRUE(scanned.complete());
  EXPECT_EQ(scanned.zero_padding, 0u);
}

TEST(DirectWrite, ABlockBegunAtTheWritersTailIsWrittenOutOfItsOwnBufferWithTheSameBytes) {
  TempDir dir;
  if (!takes_o_direct(dir.path())) GTEST_SKIP() << dir.path() << " refuses O_DIRECT";
  const Script s = script();
  const fs::path buffered = dir.path() / "buffered.mcap";
  (void)write_segment(buffered, s, {false});
  const auto reference = read_file(buffered);
  // Begun where the file's partial last block will sit in front of it: written in place (the
  // recorder's blocks); begun anywhere else: copied into the stage. The same bytes either way.
  const std::vector<std::pair<std::string, FrontOf>> fronts = {
      {"at the tail", [](const SegmentWriter& w) { return w.tail(); }},
      {"one past it", [](const SegmentWriter& w) { return w.tail() + 1; }},
      {"at 0", [](const SegmentWriter&) { return std::size_t{0}; }}};
  for (const auto& [name, front_of] : fronts) {
    const fs::path direct = dir.path() / ("direct " + name + ".mcap");
    auto w = write_segment(direct, s, {true}, true, SIZE_MAX, {}, front_of);
    ASSERT_TRUE(w);
    ASSERT_TRUE(w->direct()) << w->direct_refused();
    if (name == "at the tail") {
      EXPECT_EQ(w->times().in_place, s.chunks.size());
    } else if (name == "one past it") {
      EXPECT_EQ(w->times().in_place, 0u);
    }
    EXPECT_TRUE(read_file(direct) == reference) << name;
    EXPECT_EQ(messages_of_file(direct), all_messages(s)) << name;
  }
}

/// Runs `body` in a child process with a ramfs (which has no O_DIRECT) mounted on `mount_at`
/// in a mount namespace of its own; its exit status, or -1 when the namespace or the mount
/// cannot be had here.
int in_ramfs(const fs::path& mount_at, const std::function<int()>& body) {
  fs::create_directories(mount_at);
  const pid_t pid = ::fork();
  if (pid == 0) {
    if (::unshare(CLONE_NEWNS) != 0 && ::unshare(CLONE_NEWUSER | CLONE_NEWNS) != 0) ::_exit(200);
    if (::mount(nullptr, "/", nullptr, MS_REC | MS_PRIVATE, nullptr) != 0) ::_exit(201);
    if (::mount("omnicap-test", mount_at.c_str(), "ramfs", 0, nullptr) != 0) ::_exit(202);
    ::_exit(body());
  }
  int status = 0;
  if (pid < 0 || ::waitpid(pid, &status, 0) != pid || !WIFEXITED(status)) return -2;
  const int code = WEXITSTATUS(status);
  return code >= 200 ? -1 : code;
}

TEST(DirectWrite, FallsBackToBufferedWritesWhereTheFilesystemRefusesODirectAndSaysWhy) {
  TempDir dir;
  const Script s = script();
  const fs::path reference = dir.path() / "reference.mcap";
  (void)write_segment(reference, s, {false});
  const fs::path why_file = dir.path() / "why.txt";
  // The writing, wherever the refusing filesystem is: 0 when the writer fell back and wrote.
  auto write_on = [&](const fs::path& where) {
    auto w = write_segment(where / "seg.mcap", s, {true});
    if (!w || w->direct() || w->direct_refused().empty()) return 1;
    std::ofstream(why_file) << w->direct_refused();
    std::error_code ec;
    fs::copy_file(where / "seg.mcap", dir.path() / "fallback.mcap", ec);
    return ec ? 2 : 0;
  };
  // /dev/shm (tmpfs) refuses O_DIRECT on kernels before 6.6; ramfs refuses it everywhere.
  const fs::path shm = "/dev/shm";
  int code = -1;
  if (fs::is_directory(shm) && !takes_o_direct(shm)) {
    const fs::path where = shm / fs::path(dir.path()).filename();
    fs::create_directories(where);
    code = write_on(where);
    fs::remove_all(where);
  } else {
    code = in_ramfs(dir.path() / "ramfs", [&] { return write_on(dir.path() / "ramfs"); });
  }
  if (code == -1) GTEST_SKIP() << "no filesystem refusing O_DIRECT here (no ramfs mount)";
  ASSERT_EQ(code, 0);
  std::string why;
  std::getline(std::ifstream(why_file), why);
  EXPECT_NE(why.find("O_DIRECT"), std::string::npos) << why;
  EXPECT_NE(why.find("Invalid argument"), std::string::npos) << why;
  EXPECT_TRUE(read_file(reference) == read_file(dir.path() / "fallback.mcap"));
}

TEST(DirectWrite, TheRecorderOnAFilesystemWithoutODirectOrFallocateRecordsBufferedAndLogsWhy) {
  TempDir dir;
  const fs::path rig = dir.path() / "rig.yaml";
  ASSERT_TRUE(config::save_rig_file(small_rig(4, 32), rig));
  const fs::path log = dir.path() / "record.log";
  const fs::path take = dir.path() / "ramfs" / "take";
  const int code = in_ramfs(dir.path() / "ramfs", [&] {
    const auto r = omnicap({"record", "--rig", rig.string(), "--seconds", "1", "--fps", "30",
                            "--out", take.string(), "--json"});
    const auto v = omnicap({"take", "verify", take.string(), "--json"});
    std::ofstream(log) << r.err;
    if (r.exit_code != 0) return 1;
    return nlohmann::json::parse(v.out)["ok"] == true ? 0 : 2;
  });
  if (code == -1) GTEST_SKIP() << "no ramfs mount here";
  std::string err;
  std::getline(std::ifstream(log), err, '\0');
  ASSERT_EQ(code, 0) << err;
  EXPECT_NE(err.find("O_DIRECT refused, writing buffered: fcntl(F_SETFL, O_DIRECT): Invalid"),
            std::string::npos)
      << err;
  // ramfs has no fallocate either: said once, and the take above verified.
  const std::string no_fallocate =
      "writing without preallocation: fallocate(FALLOC_FL_KEEP_SIZE): " +
      std::string(std::strerror(EOPNOTSUPP));
  EXPECT_NE(err.find(no_fallocate), std::string::npos) << err;
  EXPECT_EQ(err.find(no_fallocate), err.rfind(no_fallocate)) << err;
}

TEST(DirectWrite, ASegmentCutWithItsLastBlockPaddedRecoversEveryChunkAndNoZeros) {
  TempDir dir;
  if (!takes_o_direct(dir.path())) GTEST_SKIP() << dir.path() << " refuses O_DIRECT";
  const Script s = script();
  // Killed between two appends: the file is the true bytes, then the padded last block.
  const fs::path take = dir.path() / "take";
  fs::create_directories(take);
  constexpr std::size_t kChunks = 6;
  std::uint64_t true_size = 0;
  {
    auto w = write_segment(take / "seg-00000.mcap", s, {true}, false, kChunks);
    ASSERT_TRUE(w);
    ASSERT_TRUE(w->direct()) << w->direct_refused();
    true_size = w->size();
  }  // destroyed without close(): it stays .partial, as after a kill -9
  const fs::path partial = take / "seg-00000.mcap.partial";
  const std::uint64_t file_size = fs::file_size(partial);
  ASSERT_EQ(file_size % 4096, 0u);
  ASSERT_GT(file_size, true_size);
  FileScan before;
  EXPECT_EQ(messages_of_file(partial, &before), all_messages(s, kChunks));
  EXPECT_EQ(before.zero_padding, file_size - true_size);
  EXPECT_TRUE(before.damage.empty()) << before.damage.front().reason;
  EXPECT_EQ(before.valid_end, true_size);
  EXPECT_EQ(before.chunks.size(), kChunks);
  EXPECT_FALSE(before.complete());
  auto t = inspect_take(take);
  ASSERT_TRUE(t);
  EXPECT_FALSE(t->ok);

  auto r = recover_take(take, "omnicap test");
  ASSERT_TRUE(r) << r.error().message();
  ASSERT_EQ(r->segments.size(), 1u);
  const auto& seg = r->segments[0];
  EXPECT_EQ(seg.action, "recovered");
  EXPECT_EQ(seg.kept_frames, all_messages(s, kChunks).size());
  EXPECT_EQ(seg.lost_bytes, 0u);
  EXPECT_EQ(seg.zero_padding, file_size - true_size);
  EXPECT_EQ(seg.damaged_chunks, 0u);
  EXPECT_TRUE(seg.kept_original.empty());  // only cut short: nothing else to keep
  FileScan after;
  EXPECT_EQ(messages_of_file(seg.recovered, &after), all_messages(s, kChunks));
  EXPECT_TRUE(after.complete());
  t = inspect_take(take);
  ASSERT_TRUE(t);
  EXPECT_TRUE(t->ok) << (t->problems.empty() ? "" : t->problems[0]);
  EXPECT_FALSE(fs::exists(partial));
}

TEST(DirectWrite, ASegmentKilledBetweenClosesWriteAndItsTruncateRecoversWhole) {
  TempDir dir;
  const Script s = script();
  const fs::path take = dir.path() / "take";
  fs::create_directories(take);
  const fs::path closed = dir.path() / "closed.mcap";
  (void)write_segment(closed, s, {true});
  // The state close() leaves for an instant: Footer and magic, then zeros to a whole block,
  // still .partial.
  std::vector<std::byte> bytes = read_file(closed);
  const std::size_t true_size = bytes.size();
  bytes.resize((bytes.size() + 4095) / 4096 * 4096);
  ASSERT_GT(bytes.size(), true_size);
  write_file(take / "seg-00000.mcap.partial", bytes);
  FileScan before;
  EXPECT_EQ(messages_of_file(take / "seg-00000.mcap.partial", &before), all_messages(s));
  EXPECT_TRUE(before.data_end);
  EXPECT_TRUE(before.summary_ok);  // found before the padding
  EXPECT_EQ(before.zero_padding, bytes.size() - true_size);
  EXPECT_FALSE(before.complete());
  auto r = recover_take(take, "omnicap test");
  ASSERT_TRUE(r) << r.error().message();
  ASSERT_EQ(r->segments.size(), 1u);
  EXPECT_EQ(r->segments[0].action, "recovered");
  EXPECT_EQ(r->segments[0].lost_bytes, 0u);
  FileScan after;
  EXPECT_EQ(messages_of_file(r->segments[0].recovered, &after), all_messages(s));
  EXPECT_TRUE(after.complete());
  auto t = inspect_take(take);
  ASSERT_TRUE(t);
  EXPECT_TRUE(t->ok) << (t->problems.empty() ? "" : t->problems[0]);
}

bool holds_only_its_data(const fs::path& p) {
  return allocated_bytes(p) <= data_blocks_bound(p);
}

// The script's segment is about 3.5 MiB: 1 MiB steps are allocated several times over.
constexpr std::uint64_t kStep = 1u << 20;

TEST(Preallocation, AllocatesAheadWithoutChangingTheFilesLengthOrBytesAndCloseReleasesTheRest) {
  TempDir dir;
  const bool direct = takes_o_direct(dir.path());
  const Script s = script();
  for (const bool with_direct : {false, direct}) {
    SCOPED_TRACE(with_direct ? "direct" : "buffered");
    const fs::path reference = dir.path() / (with_direct ? "ref-direct.mcap" : "ref.mcap");
    const fs::path preallocated = dir.path() / (with_direct ? "pre-direct.mcap" : "pre.mcap");
    std::vector<std::uintmax_t> lengths;  // of the reference after every append
    (void)write_segment(
        reference, s, {with_direct, 0}, true, SIZE_MAX,
        [&](const SegmentWriter& w, auto) { lengths.push_back(fs::file_size(w.partial_path())); });
    std::uint64_t most_allocated = 0;
    auto w = write_segment(
        preallocated, s, {with_direct, kStep}, true, SIZE_MAX,
        [&](const SegmentWriter& sw, std::size_t appended) {
          ASSERT_TRUE(sw.preallocation_refused().empty()) << sw.preallocation_refused();
          // What a reader sees is what it sees without preallocation.
          EXPECT_EQ(fs::file_size(sw.partial_path()), lengths.at(appended - 1));
          EXPECT_EQ(sw.allocated_end() % kStep, 0u);
          EXPECT_GE(sw.allocated_end(), sw.size());
          EXPECT_GE(allocated_bytes(sw.partial_path()), sw.allocated_end());
          most_allocated = std::max(most_allocated, allocated_bytes(sw.partial_path()));
        });
    ASSERT_TRUE(w);
    EXPECT_GE(w->times().allocations, 3u);
    EXPECT_GT(most_allocated, fs::file_size(reference) + 64 * 1024);  // it did allocate ahead
    EXPECT_EQ(fs::file_size(preallocated), w->size());
    EXPECT_TRUE(read_file(reference) == read_file(preallocated));
    EXPECT_TRUE(holds_only_its_data(preallocated)) << allocated_bytes(preallocated);
  }
}

TEST(Preallocation, AKilledWritersSegmentIsTheSameAndRecoversToExactlyItsData) {
  TempDir dir;
  const bool direct = takes_o_direct(dir.path());
  const Script s = script();
  constexpr std::size_t kChunks = 7;
  // The same segment killed after kChunks chunks (destroyed without close(), as by a kill -9),
  // written without and with preallocation, each in a take of its own, then recovered.
  std::vector<std::vector<std::byte>> partials;
  std::vector<std::vector<std::byte>> recovered;
  for (const std::uint64_t step : {std::uint64_t{0}, kStep}) {
    const fs::path take = dir.path() / (step > 0 ? "pre" : "ref");
    fs::create_directories(take);
    (void)write_segment(take / "seg-00000.mcap", s, {direct, step}, false, kChunks);
    const fs::path partial = take / "seg-00000.mcap.partial";
    if (step > 0) {
      EXPECT_GT(allocated_bytes(partial), fs::file_size(partial) + 64 * 1024);  // kept until...
    }
    partials.push_back(read_file(partial));
    auto r = recover_take(take, "omnicap test");
    ASSERT_TRUE(r) << r.error().message();
    ASSERT_EQ(r->segments.size(), 1u);
    EXPECT_EQ(r->segments[0].action, "recovered");
    EXPECT_EQ(r->segments[0].kept_frames, all_messages(s, kChunks).size());
    EXPECT_EQ(r->segments[0].lost_bytes, 0u);
    EXPECT_FALSE(fs::exists(partial));
    const fs::path seg = r->segments[0].recovered;
    recovered.push_back(read_file(seg));
    EXPECT_TRUE(holds_only_its_data(seg)) << allocated_bytes(seg);  // ...recovery
    FileScan after;
    EXPECT_EQ(messages_of_file(seg, &after), all_messages(s, kChunks));
    EXPECT_TRUE(after.complete());
  }
  EXPECT_TRUE(partials[0] == partials[1]) << "the killed segments differ";
  EXPECT_TRUE(recovered[0] == recovered[1]) << "the recovered segments differ";
}

TEST(Preallocation, AFilesystemWithoutFallocateWritesTheSameBytesWithoutItAndSaysWhy) {
  TempDir dir;
  const Script s = script();
  const fs::path reference = dir.path() / "reference.mcap";
  (void)write_segment(reference, s, {false});
  const fs::path why_file = dir.path() / "why.txt";
  const fs::path where = dir.path() / "ramfs";
  const int code = in_ramfs(where, [&] {
    auto w = write_segment(where / "seg.mcap", s, {true, kStep});
    if (!w || w->preallocation_refused().empty() || w->allocated_end() != 0) return 1;
    std::ofstream(why_file) << w->preallocation_refused();
    std::error_code ec;
    fs::copy_file(where / "seg.mcap", dir.path() / "copy.mcap", ec);
    return ec ? 2 : 0;
  });
  if (code == -1) GTEST_SKIP() << "no ramfs mount here";
  ASSERT_EQ(code, 0);
  std::string why;
  std::getline(std::ifstream(why_file), why);
  EXPECT_EQ(why, "fallocate(FALLOC_FL_KEEP_SIZE): " + std::string(std::strerror(EOPNOTSUPP)));
  EXPECT_TRUE(read_file(reference) == read_file(dir.path() / "copy.mcap"));
}

TEST(DirectWrite, TheReaderTakesAShortZeroTailAsPaddingAndALongOneAsDamage) {
  TempDir dir;
  const Script s = script();
  const fs::path path = dir.path() / "seg.mcap";
  (void)write_segment(path, s, {false}, false, 4);  // .partial: data section only
  const std::vector<std::byte> file = read_file(dir.path() / "seg.mcap.partial");
  for (const std::size_t zeros :
       {std::size_t{1}, std::size_t{8}, std::size_t{4095}, std::size_t{60000}}) {
    std::vector<std::byte> padded = file;
    padded.resize(file.size() + zeros);
    MemorySource src(padded);
    FileScan scanned;
    EXPECT_EQ(messages_of(src, &scanned), all_messages(s, 4)) << zeros;
    EXPECT_EQ(scanned.zero_padding, zeros);
    EXPECT_TRUE(scanned.damage.empty()) << zeros;
    EXPECT_EQ(scanned.valid_end, file.size());
  }
  std::vector<std::byte> long_run = file;
  long_run.resize(file.size() + kMaxZeroPadding);
  MemorySource src(long_run);
  FileScan scanned;
  EXPECT_EQ(messages_of(src, &scanned), all_messages(s, 4));
  EXPECT_EQ(scanned.zero_padding, 0u);
  ASSERT_EQ(scanned.damage.size(), 1u);
  EXPECT_EQ(scanned.damage[0].offset, file.size());
  EXPECT_EQ(scanned.damage[0].length, kMaxZeroPadding);
}

}  // namespace
}  // namespace omnicap::test
