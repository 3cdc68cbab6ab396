#pragma once
// A take on disk, read back: its layout, what is in it (info, verify), the repair of a take left
// open by a crash or damaged later (recover), and every recorded frame in order (export).
//
// Layout. TAKE_DIR/take.json names the shard directories (TAKE_DIR first); the segments are
// SHARD/seg-NNNNN.mcap, numbered across the shards in recording order, `.partial` while open.
// Without take.json, TAKE_DIR alone is the shard.
//
// Threading: every function here runs on its caller's thread and shares nothing.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "omnicap/core/error.h"
#include "omnicap/record/mcap_reader.h"
#include "omnicap/record/take_format.h"

namespace omnicap::record {

inline constexpr const char* kManifestFile = "take.json";

struct TakeManifest {
  std::string take_id;
  std::vector<std::filesystem::path> shards;  ///< TAKE_DIR first
};

/// Writes TAKE_DIR/take.json atomically. Control thread.
[[nodiscard]] Result<void> write_manifest(const std::filesystem::path& take_dir,
                                          const TakeManifest& manifest);
/// Reads take.json; a directory without one is its own single shard. Errors name the file.
[[nodiscard]] Result<TakeManifest> read_manifest(const std::filesystem::path& take_dir);
/// SHARD/seg-NNNNN.mcap.
[[nodiscard]] std::filesystem::path segment_path(const std::filesystem::path& shard,
                                                 std::uint64_t index);
/// Every segment file of the take (closed or .partial), in segment order.
[[nodiscard]] Result<std::vector<std::filesystem::path>> segment_files(
    const std::filesystem::path& take_dir);

/// Camera frames a set's member status counts as lost (every status but present and the take's
/// edges, stopped and not-started).
[[nodiscard]] bool is_loss(std::string_view member_status);

struct SegmentReport {
  std::filesystem::path file;
  bool partial = false;  ///< still named .partial: not closed
  bool complete = false;
  std::uint64_t bytes = 0;
  std::uint64_t chunks = 0;
  std::uint64_t sets = 0;
  std::uint64_t frames = 0;
  std::optional<std::uint64_t> first_set;
  std::optional<std::uint64_t> last_set;
  std::uint64_t crc_errors = 0;
  /// Frames and sets in chunks that failed their CRC (from their Message Indexes).
  std::uint64_t damaged_frames = 0;
  std::uint64_t damaged_sets = 0;
  std::uint64_t bytes_after_damage = 0;  ///< bytes not read as records
  std::vector<Damage> damage;
  std::vector<std::string> problems;
};

/// One camera in a take's omnicap.summary record.
struct CameraSummary {
  std::string camera;
  std::uint64_t frames = 0;                        ///< present in written sets
  std::uint64_t missing = 0;                       ///< members missing for a loss
  std::map<std::string, std::uint64_t> by_status;  ///< sets by its member status, but present
};

/// The omnicap.summary record a clean close writes (take_format.h has the keys).
struct TakeSummary {
  std::uint64_t sets = 0;
  std::uint64_t frames = 0;
  std::uint64_t cameras = 0;
  std::uint64_t frames_lost = 0;
  std::uint64_t sets_lost = 0;
  std::uint64_t sets_lost_overflow = 0;
  std::uint64_t sets_lost_write = 0;
  std::uint64_t first_sequence = 0;
  std::uint64_t last_sequence = 0;
  double duration_s = 0;
  double recording_s = 0;
  std::uint64_t segments = 0;
  std::uint64_t bytes = 0;
  std::vector<CameraSummary> per_camera;
};

/// A summary record's keys parsed; an error names the key that is missing or malformed.
[[nodiscard]] Result<TakeSummary> parse_summary(const std::map<std::string, std::string>& record);

struct TakeReport {
  std::filesystem::path dir;
  std::vector<SegmentReport> segments;
  std::vector<std::string> cameras;  ///< from the image channels, in channel order
  std::uint64_t sets = 0;
  std::uint64_t frames = 0;
  std::uint64_t crc_errors = 0;
  /// Camera frames lost: members of recorded sets missing for a loss, sets the recorder lost
  /// (events) times the cameras, and frames in chunks that failed their CRC.
  std::uint64_t lost = 0;
  std::uint64_t lost_in_sets = 0;
  std::uint64_t sets_lost_by_recorder = 0;
  std::uint64_t lost_in_damage = 0;
  std::uint64_t incomplete_sets = 0;
  std::uint64_t bytes = 0;
  std::uint64_t first_time_ns = 0;  ///< log times, Unix clock
  std::uint64_t last_time_ns = 0;
  std::map<std::string, std::map<std::string, std::string>> metadata;  ///< by record name
  std::vector<std::string> events;  ///< the drop and fault log (JSON objects)
  /// omnicap.summary, when the take was closed cleanly (and it parses).
  std::optional<TakeSummary> summary;
  std::vector<std::string> problems;
  /// Every segment closed and intact, every CRC holds, every message decodes.
  bool ok = false;
};

/// Reads every segment of the take in full and checks every CRC (info and verify). Fails only
/// when the take cannot be found or listed.
[[nodiscard]] Result<TakeReport> inspect_take(const std::filesystem::path& take_dir);

struct SegmentRecovery {
  std::filesystem::path file;           ///< as found
  std::filesystem::path recovered;      ///< the rebuilt, closed segment (empty when intact)
  std::filesystem::path kept_original;  ///< the damaged original, kept when it had mid-file damage
  std::string action;                   ///< "intact", "recovered", "unreadable"
  std::uint64_t kept_sets = 0;
  std::uint64_t kept_frames = 0;
  std::optional<std::uint64_t> first_set;
  std::optional<std::uint64_t> last_set;
  std::uint64_t lost_bytes = 0;  ///< bytes that were not whole records (a cut tail, damage)
  /// Zero bytes after the last record (a direct write's padded last block): dropped, not data.
  std::uint64_t zero_padding = 0;
  std::uint64_t damaged_chunks = 0;
  std::uint64_t lost_frames = 0;  ///< in damaged chunks, from their Message Indexes
  std::uint64_t lost_sets = 0;
  std::vector<Damage> damage;
};

struct RecoverReport {
  std::vector<SegmentRecovery> segments;
};

/// Rebuilds every segment that is not whole: keeps every message of every chunk whose CRC holds
/// (before and after damage), writes a new closed segment with a fresh index and an
/// omnicap.recovery Metadata record saying what was lost, and never writes a message it did not
/// read intact. A segment that was only cut short (no mid-file damage) replaces its .partial; a
/// damaged one keeps its original as NAME.damaged.
[[nodiscard]] Result<RecoverReport> recover_take(const std::filesystem::path& take_dir);

/// One recorded frame, as export sees it.
struct TakeFrame {
  std::size_t camera = 0;  ///< index among TakeReport::cameras' order of channels
  std::string camera_id;
  std::uint64_t set_sequence = 0;
  mcap::MessageHeader header;
  RawImageView image;
};

/// Calls `visit` for every frame of every intact chunk of every segment, in recording order;
/// `visit` returns false to stop. Fails when the take cannot be listed or a segment opened.
[[nodiscard]] Result<void> for_each_frame(const std::filesystem::path& take_dir,
                                          const std::function<bool(const TakeFrame&)>& visit);

}  // namespace omnicap::record
