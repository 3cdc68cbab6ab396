#pragma once
// A take on disk, read back: its layout, what is in it (info, verify), the repair of a take left
// open by a crash or damaged later (recover), and every recorded frame in order (export).
//
// Layout. A take is its folder: TAKE_DIR/seg-NNNNN.mcap (numbered in recording order, `.partial`
// while open) and TAKE_DIR/take.json, the manifest (docs/take-format.md has its fields): the take
// id, the index of the segments closed so far (each one's sets, frames and set range, rewritten at
// every split, so what a take should hold survives the loss of any segment, the last one
// included), the summary of a clean close, and the record of every recovery. A take names its
// own files only by paths relative to its folder, and every tool reads and writes the folder it
// is given and nothing else: a copy, a move or a backup is a take of its own. Segments that a
// recording moved to another disk (`record --shard DIR`) are in DIR/<take name>/, a folder with a
// take.json of its own (role "shard", the same take id) that the tools read only when they are
// given it (TakeLocation::shards). Without take.json, TAKE_DIR alone holds the take.
//
// Threading: every function here runs on its caller's thread and shares nothing.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "omnicap/core/error.h"
#include "omnicap/record/mcap_reader.h"
#include "omnicap/record/take_format.h"

namespace omnicap::record {

inline constexpr const char* kManifestFile = "take.json";
inline constexpr int kManifestVersion = 2;
/// The disk reserve the recorder keeps in each folder it writes to (recorder.h), so that a
/// segment can still be closed on a full disk: removed at a clean close, or by recover.
inline constexpr const char* kReserveFile = ".omnicap-reserve";

/// Where a take's files are: its folder, and the folders of its shards on other disks that the
/// user named too. Nothing else is read, and recovery writes nowhere else.
struct TakeLocation {
  TakeLocation(std::filesystem::path take_dir) : dir(std::move(take_dir)) {}  // NOLINT: implicit
  TakeLocation(std::filesystem::path take_dir, std::vector<std::filesystem::path> shard_dirs)
      : dir(std::move(take_dir)), shards(std::move(shard_dirs)) {}
  std::filesystem::path dir;
  std::vector<std::filesystem::path> shards;
};

/// One closed segment in the manifest's index, as the recorder counted it at its close.
struct SegmentEntry {
  std::uint64_t index = 0;  ///< the NNNNN of seg-NNNNN.mcap
  /// 0: the take folder; k > 0: the manifest's external_shards[k - 1].
  std::size_t shard = 0;
  std::uint64_t sets = 0;
  std::uint64_t frames = 0;
  std::optional<std::uint64_t> first_set;
  std::optional<std::uint64_t> last_set;
  std::uint64_t bytes = 0;
  bool closed = true;  ///< false: its close failed and it was left as .partial
  /// Its file vanished while recording (its folder removed, say): the recorder counted its sets
  /// lost, in the take's events and summary.
  bool lost_while_recording = false;
};

/// What one recovery did to one segment (take.json's recoveries[].segments[]).
struct RecoveredSegment {
  std::string file;    ///< the segment's file name as found
  std::string action;  ///< "recovered" or "unreadable"
  std::uint64_t kept_sets = 0;
  std::uint64_t kept_frames = 0;
  std::uint64_t lost_sets = 0;  ///< sets the recovery could not keep (the index's count when known)
  std::uint64_t lost_frames = 0;
  std::uint64_t dropped_bytes = 0;  ///< bytes that were not whole records (damage, a cut tail)
  std::uint64_t zero_padding = 0;
  std::uint64_t damaged_chunks = 0;  ///< chunks that failed their CRC
  std::uint64_t crc_errors = 0;      ///< CRCs that failed (the chunks', the data section's)
  std::optional<std::uint64_t> expected_sets;  ///< from the index, when it knew the segment
  std::string kept_original;                   ///< file name of the damaged original, if kept
};

/// One run of `take recover` that changed something.
struct RecoveryRecord {
  std::string when;      ///< UTC, ISO 8601
  std::string software;  ///< "omnicap 0.1.0"
  std::vector<RecoveredSegment> segments;
};

struct TakeManifest {
  std::string take_id;
  std::string role = "take";  ///< "take", or "shard": a folder of a take's segments on another disk
  /// The absolute folders of shards on other disks, as recorded: for messages only, never read.
  std::vector<std::string> external_shards;
  std::vector<SegmentEntry> segments;  ///< the index, in segment order
  /// The take's omnicap.summary keys, copied here at a clean close.
  std::optional<std::map<std::string, std::string>> summary;
  std::vector<RecoveryRecord> recoveries;
};

/// One recovery record as take.json holds it (a JSON object's text).
[[nodiscard]] std::string recovery_json(const RecoveryRecord& record);
/// Writes DIR/take.json atomically (a temporary file renamed over it). Any thread.
[[nodiscard]] Result<void> write_manifest(const std::filesystem::path& dir,
                                          const TakeManifest& manifest);
/// Reads DIR/take.json; a folder without one gives an empty manifest. Errors name the file and
/// the field; a path that leaves the folder is refused. A version 1 manifest (absolute shard
/// paths, before takes were self-contained) is read with its shards looked for inside DIR, and
/// a warning in `warnings`.
[[nodiscard]] Result<TakeManifest> read_manifest(const std::filesystem::path& dir,
                                                 std::vector<std::string>* warnings = nullptr);
/// take.json's text, as read_manifest reads it from DIR (errors name DIR/take.json). Pure.
[[nodiscard]] Result<TakeManifest> parse_manifest(std::string_view text,
                                                  const std::filesystem::path& dir,
                                                  std::vector<std::string>* warnings = nullptr);
/// A segment's own omnicap.segment record (take_format.h); nullopt for any other record or one
/// whose counts do not parse.
[[nodiscard]] std::optional<SegmentEntry> parse_segment_record(const mcap::Metadata& record);
/// SHARD/seg-NNNNN.mcap.
[[nodiscard]] std::filesystem::path segment_path(const std::filesystem::path& shard,
                                                 std::uint64_t index);
/// The NNNNN of seg-NNNNN.mcap or seg-NNNNN.mcap.partial; nullopt for any other name.
[[nodiscard]] std::optional<std::uint64_t> segment_index(const std::string& file_name);
/// Every segment file of the take (closed or .partial), in segment order. Fails when a given
/// shard folder belongs to another take.
[[nodiscard]] Result<std::vector<std::filesystem::path>> segment_files(const TakeLocation& take);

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
  /// What the manifest's index says the segment held at its close, when it knows the segment.
  std::optional<std::uint64_t> expected_sets;
  std::optional<std::uint64_t> expected_frames;
  /// Sets and frames the file should hold and does not: against the index where it knows the
  /// segment, else those in chunks that failed their CRC and those recoveries dropped.
  std::uint64_t lost_sets = 0;
  std::uint64_t lost_frames = 0;
  bool missing = false;  ///< in the index but not in the take's folders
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
  /// Camera frames the files should hold and do not (SegmentReport::lost_frames, summed): damage,
  /// a recovery's drops, a missing segment.
  std::uint64_t lost_in_damage = 0;
  /// Sets likewise: those the recording wrote that the take's files no longer hold.
  std::uint64_t sets_lost_in_files = 0;
  /// Sets the take should hold: the index's counts, and the files' own where it has none.
  std::uint64_t sets_expected = 0;
  /// CRCs that failed in the segments that recoveries rebuilt (take.json's recoveries): with
  /// crc_errors, the CRC errors the take has had.
  std::uint64_t crc_errors_recovered = 0;
  std::uint64_t incomplete_sets = 0;
  std::uint64_t bytes = 0;
  std::uint64_t first_time_ns = 0;  ///< log times, Unix clock
  std::uint64_t last_time_ns = 0;
  std::map<std::string, std::map<std::string, std::string>> metadata;  ///< by record name
  std::vector<std::string> events;  ///< the drop and fault log (JSON objects)
  /// omnicap.summary, when the take was closed cleanly (and it parses).
  std::optional<TakeSummary> summary;
  /// take.json's summary of a clean close (it survives the loss of the last segment).
  std::optional<TakeSummary> manifest_summary;
  std::vector<RecoveryRecord> recoveries;
  std::vector<std::string> problems;
  std::vector<std::string> warnings;  ///< not damage (an older take.json, say)
  /// Every segment closed and intact, every CRC holds, every message decodes, and every set the
  /// recording wrote is there.
  bool ok = false;
};

/// Reads every segment of the take in full and checks every CRC (info and verify). Fails only
/// when the take cannot be found or listed.
[[nodiscard]] Result<TakeReport> inspect_take(const TakeLocation& take);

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
  std::uint64_t crc_errors = 0;  ///< CRCs that failed in it (the chunks', the data section's)
  /// Sets and frames not kept: against the index's counts where it knows the segment, else
  /// those of the chunks that failed their CRC (from their Message Indexes).
  std::uint64_t lost_frames = 0;
  std::uint64_t lost_sets = 0;
  std::optional<std::uint64_t> expected_sets;  ///< the index's count, when it knows the segment
  std::vector<Damage> damage;
};

struct RecoverReport {
  std::vector<SegmentRecovery> segments;
  std::vector<std::filesystem::path> removed;  ///< scratch files a crash left (the reserve)
};

/// Rebuilds every segment that is not whole: keeps every message of every chunk whose CRC holds
/// (before and after damage), writes a new closed segment with a fresh index and an
/// omnicap.recovery Metadata record saying what was lost, and never writes a message it did not
/// read intact. A segment that was only cut short (no mid-file damage) replaces its .partial; a
/// damaged one keeps its original as NAME.damaged. What it did goes into the take folder's
/// take.json (recoveries[], with `software` and the time), and the reserve files a crash left
/// are removed. Writes only inside the location's folders.
[[nodiscard]] Result<RecoverReport> recover_take(const TakeLocation& take,
                                                 const std::string& software);

/// One recorded frame, as export sees it.
struct TakeFrame {
  std::size_t camera = 0;  ///< index among TakeReport::cameras' order of channels
  std::string camera_id;
  std::uint64_t set_sequence = 0;
  mcap::MessageHeader header;
  RawImageView image;
  /// Owns image.data's bytes (ScannedChunk::bytes): keep it to keep the view past the visit.
  /// Null when the bytes are the reader's to reuse (a compressed chunk): copy them then.
  std::shared_ptr<const void> bytes;
};

/// Calls `visit` for every frame of every intact chunk of every segment, in recording order;
/// `visit` returns false to stop. Fails when the take cannot be listed or a segment opened.
[[nodiscard]] Result<void> for_each_frame(const TakeLocation& take,
                                          const std::function<bool(const TakeFrame&)>& visit);

/// A set's own message on /omnicap/sets, as a walk meets it (before the set's images).
struct TakeSetNote {
  std::uint64_t sequence = 0;
  std::uint64_t log_time = 0;  ///< the set's rig time, Unix clock (ns)
  bool complete = false;       ///< every member present
};

/// A walk over the sets first_set..last_set (set sequences, inclusive), in recording order.
/// Segments that take.json's index places wholly outside the range are not read, and the walk
/// stops at the first set after it (sets are recorded in sequence order). on_set and on_frame
/// return false to stop the walk.
struct SetWalk {
  std::uint64_t first_set = 0;
  std::uint64_t last_set = UINT64_MAX;
  std::function<bool(const TakeSetNote&)> on_set;
  std::function<bool(const TakeFrame&)> on_frame;
};
[[nodiscard]] Result<void> walk_sets(const TakeLocation& take, const SetWalk& walk);

/// What a take's first segment says before its first images: its leading Metadata records (by
/// name: omnicap.take, omnicap.rig, omnicap.config, ...), its cameras (image channels, in
/// channel order) and its first set. Reads only the start of that file.
struct TakeHead {
  std::filesystem::path segment;  ///< the first segment file found
  std::map<std::string, std::map<std::string, std::string>> metadata;
  std::vector<std::string> cameras;
  std::optional<TakeSetNote> first_set;
};
/// Fails naming the take when it has no segment, or the first cannot be read as MCAP.
[[nodiscard]] Result<TakeHead> read_take_head(const TakeLocation& take);

}  // namespace omnicap::record
