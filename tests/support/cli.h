#pragma once
// Running the real omnicap binary in tests, and a scratch directory for the files it reads and
// writes.

#include <stdlib.h>

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>
#include <utility>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "support/process.h"

namespace omnicap::test {

/// Runs build/tools/omnicap (OMNICAP_CLI_PATH) with args.
inline ProcessResult omnicap(const std::vector<std::string>& args, SignalAfter send = {}) {
  return run_process(OMNICAP_CLI_PATH, args, std::move(send));
}

/// Runs omnicap, expects exit 0, and parses its stdout as one JSON object.
inline nlohmann::json json_of(const std::vector<std::string>& args) {
  const auto r = omnicap(args);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  return nlohmann::json::parse(r.out);
}

/// What a take lost, against its own `take info`: the recorder lost `sets_lost_by_recorder` whole
/// sets (every frame of them counted), no chunk was damaged, and the rest of what `verified`
/// (take verify --json's object) counts lost is what the set notes count lost before the
/// recorder (a sim camera that missed its frame's deadline on a loaded machine: not the
/// recorder's loss). `shards`: the take's folders on other disks. Returns take info's object.
inline nlohmann::json expect_losses_as_counted(const nlohmann::json& verified,
                                               const std::filesystem::path& take,
                                               std::uint64_t sets_lost_by_recorder,
                                               const std::vector<std::string>& shards = {}) {
  std::vector<std::string> args = {"take", "info", take.string(), "--json"};
  for (const std::string& s : shards) args.insert(args.end(), {"--shard", s});
  nlohmann::json info = json_of(args);
  EXPECT_EQ(info["sets_lost_by_recorder"].get<std::uint64_t>(), sets_lost_by_recorder) << info;
  EXPECT_EQ(info["lost_in_damage"], 0) << info;
  EXPECT_EQ(verified["lost"].get<std::uint64_t>(),
            sets_lost_by_recorder * verified["cameras"].get<std::uint64_t>() +
                info["lost_in_sets"].get<std::uint64_t>())
      << verified << "\n"
      << info;
  return info;
}

/// That a take lost nothing to the recorder (expect_losses_as_counted with no set lost).
inline nlohmann::json expect_nothing_lost_by_the_recorder(
    const nlohmann::json& verified, const std::filesystem::path& take,
    const std::vector<std::string>& shards = {}) {
  return expect_losses_as_counted(verified, take, 0, shards);
}

/// A JSON file's content (render.json, say); throws when it does not parse.
inline nlohmann::json read_json(const std::filesystem::path& path) {
  std::ifstream in(path);
  return nlohmann::json::parse(in);
}

/// A fresh directory under the system temp directory, removed with everything in it.
class TempDir {
 public:
  explicit TempDir(const std::string& prefix = "omnicap-test") {
    std::string pattern = (std::filesystem::temp_directory_path() / (prefix + "-XXXXXX")).string();
    path_ = ::mkdtemp(pattern.data());
  }
  ~TempDir() { std::filesystem::remove_all(path_); }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;

  /// Writes text to name inside the directory and returns its path.
  std::filesystem::path write(const std::string& name, const std::string& text) const {
    std::ofstream(path_ / name) << text;
    return path_ / name;
  }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

}  // namespace omnicap::test
