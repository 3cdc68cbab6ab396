#pragma once
// What the record tests share: files as bytes, the messages a segment holds (by channel,
// sequence and log time), the start of a test segment as the recorder writes one, and the blocks
// a file holds on disk (preallocation's tests).

#include <gtest/gtest.h>
#include <sys/stat.h>

#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <optional>
#include <span>
#include <sstream>
#include <string>
#include <tuple>
#include <vector>

#include <nlohmann/json.hpp>

#include "omnicap/record/mcap_reader.h"
#include "omnicap/record/mcap_writer.h"
#include "omnicap/record/take_format.h"
#include "support/process.h"

namespace omnicap::test {

inline std::vector<std::byte> read_file(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::vector<char> c((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::vector<std::byte> b(c.size());
  if (!c.empty()) std::memcpy(b.data(), c.data(), c.size());
  return b;
}

inline void write_file(const std::filesystem::path& p, std::span<const std::byte> bytes) {
  std::ofstream out(p, std::ios::binary);
  out.write(reinterpret_cast<const char*>(bytes.data()),
            static_cast<std::streamsize>(bytes.size()));
}

using Key = std::tuple<std::uint16_t, std::uint32_t, std::uint64_t>;  // channel, sequence, time
using Messages = std::map<Key, std::vector<std::byte>>;

/// Every message the reader yields from `src`; its scan into `scan_out` when given.
inline Messages messages_of(const record::ByteSource& src, record::FileScan* scan_out = nullptr) {
  Messages got;
  record::FileScan s =
      record::scan(src, [&](const record::ScannedChunk&, const record::mcap::MessageView& m) {
        got[{m.header.channel_id, m.header.sequence, m.header.log_time}].assign(m.data.begin(),
                                                                                m.data.end());
      });
  if (scan_out != nullptr) *scan_out = std::move(s);
  return got;
}

inline Messages messages_of_file(const std::filesystem::path& p, record::FileScan* s = nullptr) {
  auto src = record::FileSource::open(p);
  EXPECT_TRUE(src) << p;
  if (!src) return {};
  return messages_of(**src, s);
}

/// The start of a test segment: our schemas, the sets and events channels, and one camera
/// channel per id ("c0", "c1", ...), with a rig metadata record.
inline record::SegmentStart test_segment_start(int cameras) {
  using namespace omnicap::record;
  SegmentStart start;
  start.header = {"", "omnicap test"};
  start.schemas = {raw_image_schema(), set_schema(), event_schema()};
  start.channels = {{kSetsChannelId, kSetSchemaId, std::string(kSetsTopic), "json", {}},
                    {kEventsChannelId, kEventSchemaId, std::string(kEventsTopic), "json", {}}};
  for (int c = 0; c < cameras; ++c) {
    const std::string id = "c" + std::to_string(c);
    start.channels.push_back({camera_channel_id(static_cast<std::size_t>(c)),
                              kRawImageSchemaId,
                              camera_topic(id),
                              "cdr",
                              {{"camera", id}}});
  }
  start.metadata = {{"omnicap.rig", {{"yaml", "rig: {}"}}}};
  return start;
}

/// Bytes the file holds on disk (st_blocks).
inline std::uint64_t allocated_bytes(const std::filesystem::path& p) {
  struct stat st {};
  return ::stat(p.c_str(), &st) == 0 ? static_cast<std::uint64_t>(st.st_blocks) * 512 : 0;
}

/// The most a file that holds only the blocks of its data takes on disk: its length in 4 KiB
/// blocks, and some slack for the filesystem's own.
inline std::uint64_t data_blocks_bound(const std::filesystem::path& p) {
  const std::uintmax_t length = std::filesystem::file_size(p);
  return (length + 4095) / 4096 * 4096 + (64u << 10);
}

/// NODE_PATH for @mcap/core, Foxglove's own MCAP reader (installed from the npm registry into the
/// build folder, once); nullopt when node or npm is not installed.
inline std::optional<std::string> mcap_core_node_path() {
  auto have = [](const char* tool) {
    return std::system((std::string("command -v ") + tool + " >/dev/null 2>&1").c_str()) == 0;
  };
  if (!have("node") || !have("npm")) return std::nullopt;
  const std::string npm_dir = OMNICAP_NPM_DIR;
  // With Foxglove's zstd and lz4 decoders, which @mcap/core takes as decompress handlers.
  const std::vector<std::string> packages = {"@mcap/core@2.2.2", "@foxglove/wasm-zstd@1.0.1",
                                             "@foxglove/wasm-lz4@1.0.2"};
  bool installed = true;
  for (const auto& p : packages) {
    const std::string name = p.substr(0, p.rfind('@'));
    installed = installed && std::filesystem::exists(std::filesystem::path(npm_dir) /
                                                     "node_modules" / name / "package.json");
  }
  if (!installed) {
    std::string cmd = "npm install --silent --no-audit --no-fund --prefix '" + npm_dir + "'";
    for (const auto& p : packages) cmd += " " + p;
    const int rc = std::system((cmd + " >/dev/null 2>&1").c_str());
    EXPECT_EQ(rc, 0) << "npm install into " << npm_dir << " failed: " << cmd;
  }
  return npm_dir + "/node_modules";
}

/// tests/record/mcap_check.cjs's report of each file (one node process for them all), in order.
inline std::vector<nlohmann::json> read_with_mcap_core(const std::string& node_path,
                                                       const std::vector<std::string>& files) {
  setenv("NODE_PATH", node_path.c_str(), 1);
  std::vector<std::string> args = {
      "node", (std::filesystem::path(OMNICAP_SOURCE_DIR) / "tests/record/mcap_check.cjs").string()};
  args.insert(args.end(), files.begin(), files.end());
  const auto c = run_process("/usr/bin/env", args);
  EXPECT_EQ(c.exit_code, 0) << c.err;
  std::vector<nlohmann::json> out;
  std::istringstream lines(c.out);
  for (std::string line; std::getline(lines, line);) {
    if (!line.empty()) out.push_back(nlohmann::json::parse(line));
  }
  return out;
}

/// A report of read_with_mcap_core for a file that @mcap/core read cleanly: to its end, both
/// CRCs holding, the same messages as a stream and through the index.
inline void expect_read_cleanly(const nlohmann::json& m) {
  if (m.contains("error")) {
    ADD_FAILURE() << "@mcap/core threw on " << m["file"] << ": " << m["error"];
    return;
  }
  EXPECT_TRUE(m["done"].get<bool>()) << m;
  EXPECT_TRUE(m["data_crc_ok"].get<bool>()) << m;
  EXPECT_TRUE(m["summary_crc_ok"].get<bool>()) << m;
  EXPECT_EQ(m["stream_messages"], m["indexed_messages"]) << m;
  EXPECT_TRUE(m["missing_schemas"].empty()) << "a channel names a schema the file lacks: " << m;
}

}  // namespace omnicap::test
