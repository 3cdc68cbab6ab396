// A take as files a user copies, moves, backs up and damages: every take tool reads and writes the
// folder it is given and nothing else; a take knows what it should hold even when the segment
// with its summary is lost; recovery records what it dropped, so that verify never calls a take
// with sets missing whole; and no input, however damaged, makes a take command fail with an
// internal error, a signal or a hang.

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "omnicap/config/rig.h"
#include "record/record_support.h"
#include "support/cli.h"
#include "support/small_rig.h"

namespace omnicap::test {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

/// Every file under `dir` and a hash of its bytes: what "untouched" means.
std::map<std::string, std::size_t> checksums(const fs::path& dir) {
  std::map<std::string, std::size_t> out;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    if (!e.is_regular_file()) continue;
    const auto bytes = read_file(e.path());
    const std::string_view view(reinterpret_cast<const char*>(bytes.data()), bytes.size());
    out[fs::relative(e.path(), dir).string()] = std::hash<std::string_view>{}(view);
  }
  return out;
}

json verify(const fs::path& take) {
  const auto r = omnicap({"take", "verify", take.string(), "--json"});
  EXPECT_TRUE(r.exit_code == 0 || r.exit_code == 1) << r.err;
  return json::parse(r.out);
}

/// A small take in several segments: 3 cameras of 16 px, 20 sets a second for 1 s, a new segment
/// every 0.3 s.
struct SmallTake {
  fs::path dir;
  json recorded;  // omnicap record --json
};

SmallTake record_small_take(const TempDir& tmp, const std::string& name,
                            const std::vector<std::string>& extra = {}) {
  const auto rig = tmp.path() / "rig.yaml";
  EXPECT_TRUE(config::save_rig_file(small_rig(3, 16), rig));
  SmallTake t{tmp.path() / name, {}};
  std::vector<std::string> args = {
      "record", "--rig", rig.string(),   "--seconds",       "1",   "--fps",
      "20",     "--out", t.dir.string(), "--split-seconds", "0.3", "--json"};
  args.insert(args.end(), extra.begin(), extra.end());
  const auto r = omnicap(args);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  t.recorded = json::parse(r.out);
  return t;
}

void copy_take(const fs::path& from, const fs::path& to) {
  fs::copy(from, to, fs::copy_options::recursive);
}

std::vector<fs::path> segments_of(const fs::path& take) {
  std::vector<fs::path> out;
  for (const auto& e : fs::directory_iterator(take)) {
    if (e.path().filename().string().starts_with("seg-")) out.push_back(e.path());
  }
  std::sort(out.begin(), out.end());
  return out;
}

/// Zeroes `length` bytes of `file` from `offset` (cut to the file).
void zero_range(const fs::path& file, std::size_t offset, std::size_t length) {
  auto bytes = read_file(file);
  for (std::size_t i = offset; i < std::min(bytes.size(), offset + length); ++i) bytes[i] = {};
  write_file(file, bytes);
}

TEST(TakeFiles, ACopyAMoveAndABackupAreEachATakeOfTheirOwn) {
  TempDir tmp;
  const SmallTake orig = record_small_take(tmp, "orig");
  const auto sets = orig.recorded["sets_written"].get<int>();
  ASSERT_GE(orig.recorded["segments"].get<int>(), 3);
  // take.json names the take's files relative to its folder only.
  const json manifest = json::parse(std::ifstream(orig.dir / "take.json"));
  EXPECT_EQ(manifest["version"], 2);
  EXPECT_EQ(manifest["shards"], json::array({"."}));
  EXPECT_EQ(manifest["segments"].size(), orig.recorded["segments"].get<std::size_t>());
  EXPECT_EQ(manifest["summary"]["sets"], std::to_string(sets));
  EXPECT_EQ(manifest.dump().find(tmp.path().string()), std::string::npos) << manifest;

  const fs::path backup = tmp.path() / "backup";
  copy_take(orig.dir, backup);
  const auto before = checksums(orig.dir);

  // A backup copy that is damaged is repaired in place; the original is never read or touched.
  const auto segs = segments_of(backup);
  ASSERT_GE(segs.size(), 3u);
  fs::resize_file(segs.back(), fs::file_size(segs.back()) / 2);
  EXPECT_EQ(verify(backup)["ok"], false);
  EXPECT_EQ(verify(orig.dir)["ok"], true);
  const auto rec = json_of({"take", "recover", backup.string(), "--json"});
  for (const auto& s : rec["segments"]) {
    EXPECT_EQ(fs::path(s["file"].get<std::string>()).parent_path(), backup) << s;
  }
  EXPECT_EQ(checksums(orig.dir), before);
  const auto repaired = verify(backup);
  EXPECT_LT(repaired["sets"].get<int>(), sets);
  EXPECT_EQ(repaired["ok"], false) << "sets were lost with the cut: the take is not whole";

  // A move and a rename: the take goes with its folder.
  const fs::path moved = tmp.path() / "elsewhere" / "renamed";
  fs::create_directories(moved.parent_path());
  copy_take(orig.dir, tmp.path() / "to-move");
  fs::rename(tmp.path() / "to-move", moved);
  const auto v = verify(moved);
  EXPECT_EQ(v["ok"], true) << v;
  EXPECT_EQ(v["sets"], sets);
  const auto info = json_of({"take", "info", moved.string(), "--json"});
  EXPECT_EQ(info["sets"], sets);
  for (const auto& s : info["segments"]) {
    EXPECT_EQ(fs::path(s["file"].get<std::string>()).parent_path(), moved) << s;
  }
  const auto exported = json_of({"take", "export", moved.string(), "--set", "3", "--out",
                                 (tmp.path() / "set3").string(), "--json"});
  EXPECT_EQ(exported["frames"], 3);
  EXPECT_EQ(json_of({"take", "recover", moved.string(), "--json"})["segments"][0]["action"],
            "intact");
  EXPECT_EQ(checksums(orig.dir), before);
}

TEST(TakeFiles, ATakeJsonThatPointsOutsideItsFolderIsRefusedNamingTheField) {
  TempDir tmp;
  const SmallTake t = record_small_take(tmp, "take");
  json manifest = json::parse(std::ifstream(t.dir / "take.json"));
  for (const char* bad : {"/etc", "../other", "sub/../../x"}) {
    manifest["shards"] = json::array({bad});
    std::ofstream(t.dir / "take.json") << manifest.dump();
    for (const char* command : {"verify", "info", "recover"}) {
      const auto r = omnicap({"take", command, t.dir.string()});
      EXPECT_EQ(r.exit_code, 2) << command << " " << bad << ": " << r.err;
      EXPECT_NE(r.err.find((t.dir / "take.json").string() + ": shards[0]: '" + bad +
                           "' leaves the take's folder"),
                std::string::npos)
          << r.err;
    }
  }
}

TEST(TakeFiles, AnOlderTakeWithAbsolutePathsIsReadInTheFolderGivenWithAWarning) {
  TempDir tmp;
  const SmallTake orig = record_small_take(tmp, "orig");
  const fs::path copy = tmp.path() / "copy";
  copy_take(orig.dir, copy);
  // take.json as version 1 wrote it: the shards' absolute paths, the original's.
  std::ofstream(copy / "take.json") << json{
      {"format", "omnicap-take"},
      {"version", 1},
      {"take_id", "t"},
      {"shards",
       json::array({orig.dir.string()})}}.dump();
  // The copy is damaged, the original whole: what verify says is the copy's.
  const auto segs = segments_of(copy);
  fs::resize_file(segs.back(), fs::file_size(segs.back()) / 2);
  const auto before = checksums(orig.dir);
  const auto r = omnicap({"take", "verify", copy.string(), "--json"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(json::parse(r.out)["ok"], false);
  EXPECT_NE(r.err.find("warning: " + (copy / "take.json").string() +
                       ": shards[0] is the absolute "
                       "path '" +
                       orig.dir.string() + "'"),
            std::string::npos)
      << r.err;
  ASSERT_EQ(omnicap({"take", "recover", copy.string()}).exit_code, 0);
  EXPECT_EQ(checksums(orig.dir), before);
  EXPECT_LT(verify(copy)["sets"], verify(orig.dir)["sets"]);
}

TEST(TakeFiles, DamageToTheLastSegmentIsStillCountedAfterRecover) {
  TempDir tmp;
  const SmallTake t = record_small_take(tmp, "take");
  const auto sets = t.recorded["sets_written"].get<std::uint64_t>();
  const auto frames = t.recorded["frames_written"].get<std::uint64_t>();
  // Zeroes from a quarter of the last segment to its end: chunks, the summary and the index.
  const auto last = segments_of(t.dir).back();
  zero_range(last, fs::file_size(last) / 4, fs::file_size(last));
  const auto damaged = verify(t.dir);
  EXPECT_EQ(damaged["ok"], false);
  const auto rec = json_of({"take", "recover", t.dir.string(), "--json"});
  const auto& seg = rec["segments"].back();
  EXPECT_EQ(seg["action"], "recovered");
  EXPECT_TRUE(seg["expected_sets"].is_number()) << seg;
  const auto kept = seg["kept_sets"].get<std::uint64_t>();
  EXPECT_EQ(seg["lost_sets"].get<std::uint64_t>(),
            seg["expected_sets"].get<std::uint64_t>() - kept);
  EXPECT_GT(seg["lost_sets"].get<std::uint64_t>(), 0u);
  // After recover: what is missing is still counted, and the take is not whole.
  const auto after = verify(t.dir);
  EXPECT_EQ(after["ok"], false) << after;
  const auto missing_frames = frames - after["frames"].get<std::uint64_t>();
  EXPECT_GT(missing_frames, 0u);
  EXPECT_EQ(after["lost"].get<std::uint64_t>(), missing_frames) << after;
  const auto info = json_of({"take", "info", t.dir.string(), "--json"});
  EXPECT_EQ(info["sets_expected"], sets);
  EXPECT_EQ(info["sets"].get<std::uint64_t>() + info["sets_lost_in_files"].get<std::uint64_t>(),
            sets);
  // The summary survives in take.json, and info no longer asks for a recover.
  EXPECT_EQ(info["summary_from"], "take.json");
  EXPECT_EQ(info["summary"]["sets"], sets);
  ASSERT_EQ(info["recoveries"].size(), 1u);
  EXPECT_EQ(info["recoveries"][0]["software"].get<std::string>().rfind("omnicap ", 0), 0u);
  const auto text = omnicap({"take", "info", t.dir.string()});
  EXPECT_EQ(text.out.find("take recover`"), std::string::npos) << text.out;
  EXPECT_NE(text.out.find("recovered "), std::string::npos) << text.out;
  // No scratch file stays behind.
  for (const auto& e : fs::directory_iterator(t.dir)) {
    const std::string name = e.path().filename().string();
    EXPECT_TRUE(name == "take.json" || name.starts_with("seg-")) << name;
  }
}

TEST(TakeFiles, DamageToAnEarlierSegmentKeepsItsCountsAfterRecover) {
  TempDir tmp;
  const SmallTake t = record_small_take(tmp, "take");
  const auto frames = t.recorded["frames_written"].get<std::uint64_t>();
  // Flips bytes in the middle of the first segment's chunks: CRC errors, not a cut.
  const auto first = segments_of(t.dir).front();
  auto bytes = read_file(first);
  for (std::size_t i = bytes.size() / 3; i < bytes.size() / 2; i += 97) bytes[i] ^= std::byte{0x5A};
  write_file(first, bytes);
  const auto before = verify(t.dir);
  EXPECT_EQ(before["ok"], false);
  EXPECT_GT(before["crc_errors"].get<int>(), 0);
  EXPECT_GT(before["lost"].get<int>(), 0);
  ASSERT_EQ(omnicap({"take", "recover", t.dir.string()}).exit_code, 0);
  const auto after = verify(t.dir);
  EXPECT_EQ(after["ok"], false);
  EXPECT_EQ(after["crc_errors"], before["crc_errors"]) << "the CRC errors recover dropped";
  EXPECT_EQ(after["lost"].get<std::uint64_t>(), frames - after["frames"].get<std::uint64_t>());
  EXPECT_GE(after["lost"].get<int>(), before["lost"].get<int>());
  EXPECT_TRUE(fs::exists(first.string() + ".damaged")) << "the original is kept";
}

TEST(TakeFiles, ASegmentRemovedFromTheFolderIsCountedLost) {
  TempDir tmp;
  const SmallTake t = record_small_take(tmp, "take");
  const auto frames = t.recorded["frames_written"].get<std::uint64_t>();
  const auto segs = segments_of(t.dir);
  ASSERT_GE(segs.size(), 3u);
  fs::remove(segs[1]);
  const auto v = verify(t.dir);
  EXPECT_EQ(v["ok"], false);
  EXPECT_EQ(v["lost"].get<std::uint64_t>(), frames - v["frames"].get<std::uint64_t>()) << v;
  const auto r = omnicap({"take", "verify", t.dir.string()});
  EXPECT_NE(r.err.find(segs[1].filename().string() + ": missing: take.json lists it with"),
            std::string::npos)
      << r.err;
}

TEST(TakeFiles, ASegmentRemovedWhileRecordingIsCountedLostByTheRecorder) {
  TempDir tmp;
  const auto rig = tmp.path() / "rig.yaml";
  ASSERT_TRUE(config::save_rig_file(small_rig(3, 16), rig));
  const fs::path take = tmp.path() / "take";
  std::thread remover([&] {
    // Once the second segment is open the first is closed: it goes, as a careless `rm` would.
    for (int i = 0; i < 1000 && !fs::exists(take / "seg-00001.mcap.partial"); ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    std::error_code ec;
    fs::remove(take / "seg-00000.mcap", ec);
  });
  const auto r = omnicap({"record", "--rig", rig.string(), "--seconds", "2", "--fps", "20", "--out",
                          take.string(), "--split-seconds", "0.3", "--json"});
  remover.join();
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = json::parse(r.out);
  ASSERT_FALSE(fs::exists(take / "seg-00000.mcap"));
  // The recorder saw it go at its next split: its sets are counted lost, not written.
  EXPECT_GT(j["sets_lost_write"].get<int>(), 0) << j;
  EXPECT_NE(r.err.find("seg-00000.mcap: the segment is gone"), std::string::npos) << r.err;
  const auto v = verify(take);
  EXPECT_EQ(v["sets"], j["sets_written"]);
  EXPECT_EQ(v["lost"].get<std::uint64_t>(), j["sets_lost_write"].get<std::uint64_t>() * 3) << v;
  EXPECT_EQ(v["ok"], true) << "the files hold all the recorder says it wrote: " << v;
}

TEST(TakeFiles, AShardOnAnotherDiskIsReadWhenGivenAndRefusedWhenOfAnotherTake) {
  TempDir tmp;
  const fs::path disk2 = tmp.path() / "disk2";
  fs::create_directories(disk2);
  // A tiny split size sends segments to both folders in turn.
  const SmallTake t = record_small_take(tmp, "take", {"--shard", disk2.string()});
  const fs::path shard = disk2 / "take";
  ASSERT_FALSE(segments_of(shard).empty()) << "the recorder wrote no segment to the shard";
  const json manifest = json::parse(std::ifstream(shard / "take.json"));
  EXPECT_EQ(manifest["role"], "shard");
  // Without its shard the take is not whole, and verify says where the rest was recorded.
  const auto alone = omnicap({"take", "verify", t.dir.string()});
  EXPECT_EQ(alone.exit_code, 1);
  EXPECT_NE(alone.err.find("recorded on another disk (" + shard.string() + ")"), std::string::npos)
      << alone.err;
  const auto whole =
      json_of({"take", "verify", t.dir.string(), "--shard", shard.string(), "--json"});
  EXPECT_EQ(whole["ok"], true) << whole;
  EXPECT_EQ(whole["sets"], t.recorded["sets_written"]);
  // Another take's folder is no shard of this one.
  const SmallTake other = record_small_take(tmp, "other");
  const auto wrong = omnicap({"take", "verify", t.dir.string(), "--shard", other.dir.string()});
  EXPECT_EQ(wrong.exit_code, 2);
  EXPECT_NE(wrong.err.find(other.dir.string() + ": a shard of take"), std::string::npos)
      << wrong.err;
}

/// One of the mutations of issue 24: bit flips, a cut at a random offset, a zeroed range.
void mutate(const fs::path& file, std::mt19937& rng, int kind) {
  auto bytes = read_file(file);
  if (bytes.empty()) return;
  std::uniform_int_distribution<std::size_t> at(0, bytes.size() - 1);
  switch (kind) {
    case 0:
      for (int i = 0, n = 1 + static_cast<int>(rng() % 8); i < n; ++i) {
        bytes[at(rng)] ^= static_cast<std::byte>(1u << (rng() % 8));
      }
      write_file(file, bytes);
      break;
    case 1:
      fs::resize_file(file, at(rng));
      break;
    default: {
      const std::size_t from = at(rng);
      zero_range(file, from, 1 + rng() % 4096);
    }
  }
}

// Under the sanitizers, where each of these 400 runs of omnicap takes several times as long, a
// third of the copies: the release run takes all 100.
#if defined(__SANITIZE_ADDRESS__)
constexpr int kDamagedCopies = 34;
#else
constexpr int kDamagedCopies = 100;
#endif

TEST(TakeFiles, ASchemaDamagedBeforeTheFirstChunkIsRebuiltSoThatOtherReadersReadTheFile) {
  // A bit flipped in the id of the event schema's record (covered by no CRC but the data
  // section's) once made recover copy a schema of id 16387 and a channel naming schema 3, which
  // is not there: a file @mcap/core refuses.
  TempDir tmp;
  const SmallTake take = record_small_take(tmp, "take");
  const fs::path seg = segments_of(take.dir).front();
  auto bytes = read_file(seg);
  const std::string name = "omnicap.Event";
  const auto at = std::search(bytes.begin(), bytes.end(), name.begin(), name.end(),
                              [](std::byte b, char c) { return b == static_cast<std::byte>(c); });
  ASSERT_NE(at, bytes.end());
  // Schema record: opcode, u64 length, u16 id, then the name as u32 length and bytes.
  const auto id_high = static_cast<std::size_t>(at - bytes.begin()) - 5;
  ASSERT_EQ(bytes[id_high - 1], std::byte{3});
  bytes[id_high] ^= std::byte{0x40};
  write_file(seg, bytes);
  const auto r = omnicap({"take", "recover", take.dir.string(), "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json report = json::parse(r.out);
  ASSERT_EQ(report["segments"][0]["action"], "recovered") << report;
  const std::string said = report.dump();
  EXPECT_NE(said.find("schema 16387 ('omnicap.Event') is no channel's"), std::string::npos) << said;
  EXPECT_NE(said.find("schema 3 missing: omnicap's own written"), std::string::npos) << said;
  const auto after = verify(take.dir);
  EXPECT_EQ(after["frames"], take.recorded["frames_written"]) << "no frame lost: " << after;
  const auto npm = mcap_core_node_path();
  if (!npm) GTEST_SKIP() << "node or npm is not installed: @mcap/core cannot check the segment";
  const auto results = read_with_mcap_core(*npm, {seg.string()});
  ASSERT_EQ(results.size(), 1u);
  expect_read_cleanly(results[0]);
}

TEST(TakeFiles, AHundredDamagedCopiesNeverCrashAndRecoverNeverHidesALoss) {
  TempDir tmp;
  const SmallTake orig = record_small_take(tmp, "orig");
  const auto v0 = verify(orig.dir);
  ASSERT_EQ(v0["ok"], true);
  const auto sets = v0["sets"].get<std::uint64_t>();
  const auto frames = v0["frames"].get<std::uint64_t>();
  std::mutex mutex;
  std::vector<std::string> recovered;
  auto damage_and_check = [&](int i) {
    std::mt19937 rng(static_cast<unsigned>(24 + i));
    const fs::path copy = tmp.path() / ("copy-" + std::to_string(i));
    copy_take(orig.dir, copy);
    const auto segs = segments_of(copy);
    const int kind = i % 3;
    mutate(segs[rng() % segs.size()], rng, kind);
    if (i % 10 == 9) mutate(segs[rng() % segs.size()], rng, (kind + 1) % 3);  // two at once
    SCOPED_TRACE("copy " + std::to_string(i) + ", mutation " + std::to_string(kind));
    for (const std::vector<std::string>& command :
         {std::vector<std::string>{"take", "info", copy.string(), "--json"},
          {"take", "info", copy.string()},
          {"take", "verify", copy.string(), "--json"},
          {"take", "recover", copy.string(), "--json"}}) {
      const auto r = omnicap(command, SignalAfter{SIGKILL, 30000, true});
      EXPECT_TRUE(r.exit_code == 0 || r.exit_code == 1)
          << command[1] << ": " << r.exit_code << " " << r.err;
      EXPECT_EQ(r.err.find("internal error"), std::string::npos) << command[1] << ": " << r.err;
      if (command.back() == "--json") {
        EXPECT_TRUE(json::accept(r.out)) << command[1] << ": " << r.out;
      }
      if (command[1] == "recover" && r.exit_code == 0 && json::accept(r.out)) {
        // What recovery wrote, or found whole: an independent reader checks each below.
        const json report = json::parse(r.out);
        std::lock_guard<std::mutex> lock(mutex);
        for (const auto& s : report["segments"]) {
          if (s["action"] == "recovered") recovered.push_back(s["recovered"]);
          if (s["action"] == "intact") recovered.push_back(s["file"]);
        }
      }
    }
    const auto after = verify(copy);
    const auto kept = after["frames"].get<std::uint64_t>();
    EXPECT_LE(after["sets"].get<std::uint64_t>(), sets);
    EXPECT_LE(kept, frames);
    // Every frame that is gone is counted lost, and a take missing any is not whole.
    EXPECT_GE(after["lost"].get<std::uint64_t>(), frames - kept) << after;
    if (kept < frames) {
      EXPECT_EQ(after["ok"], false) << after;
    }
  };
  // Two copies at a time: the record tests run alone, and each run of omnicap is mostly its
  // start-up, on one core.
  std::vector<std::thread> workers;
  for (int w = 0; w < 2; ++w) {
    workers.emplace_back([&, w] {
      for (int i = w; i < kDamagedCopies; i += 2) damage_and_check(i);
    });
  }
  for (auto& t : workers) t.join();
  // An independent reader reads every segment that recovery wrote (or left whole) cleanly.
  const auto npm = mcap_core_node_path();
  if (!npm) GTEST_SKIP() << "node or npm is not installed: @mcap/core cannot check the segments";
  const auto results = read_with_mcap_core(*npm, recovered);
  ASSERT_EQ(results.size(), recovered.size());
  for (const auto& m : results) expect_read_cleanly(m);
}

}  // namespace
}  // namespace omnicap::test
