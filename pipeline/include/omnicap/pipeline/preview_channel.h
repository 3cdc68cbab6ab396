#pragma once
// The live preview across processes (issue 10): omnicapd's LivePreview publishes each frame (the
// stereo pair, its support masks and coverage, the camera thumbnails, the set's number, its
// capture and ready times on CLOCK_MONOTONIC, skew, cameras present) into a POSIX shared-memory
// segment; `omnicap preview --api` maps it read-only and copies the newest complete frame out.
//
// The segment (on Linux /dev/shm/NAME), all fields 64-bit words in host byte order:
//   header   magic "OMNIPRV1", layout version, header/slot/segment bytes, eye width and height,
//            camera count, the writer's pid, when the segment was made, `closed`, `latest`,
//            the writer's process start time (/proc/PID/stat's starttime, clock ticks after
//            boot), then one (width, height) pair per camera thumbnail
//   slot 0   a seqlock word (odd while the writer fills the slot), the frame's figures, the
//   slot 1   images: left, right (BGR), left and right support (one byte a pixel), thumbnails
// Two slots: the writer fills the one `latest` does not name, then points `latest` at it, so a
// reader copying the newest frame is overwritten only if it is slower than a whole frame; it
// then sees the seqlock word change and copies again. The writer never waits for readers. Every
// word is read and written with atomic operations (acquire / release), which is what makes the
// seqlock correct in C++ (and what ThreadSanitizer models; it does not model fences).
// A frame of another geometry (new preview settings) makes the writer mark its segment closed,
// unlink it and create a new one under the same name; a reader sees `closed`, or that the name
// now names another segment (a daemon that was killed), and opens the name again.
//
// Stale segments (version 2). The writer holds a shared flock(2) on its segment from the moment
// it creates it until it unlinks it; the kernel lets go of it when the process dies, however it
// dies. remove_stale_preview_channels() (omnicapd at start-up) removes every segment of the
// name prefix that no process holds that lock on: a daemon killed with SIGKILL, whatever its
// port, leaves nothing behind past the next start of any omnicapd. A live daemon's segment is
// never touched (its lock is held), whatever its pid namespace. Words 0 (magic), 1 (version),
// 8 (pid), 10 (closed) and 12 (start time) keep their place in every version, so that a build
// can judge a segment of a version it does not read: version 1 (no lock, no start time) is
// stale when closed or its pid is gone; a later version when closed, or when its pid is gone or
// now a process that started at another time (the pid was reused).

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include <opencv2/core.hpp>

#include "omnicap/core/error.h"
#include "omnicap/pipeline/live_preview.h"

namespace omnicap::pipeline {

inline constexpr std::uint64_t kPreviewChannelMagic = 0x3156'5250'494e'4d4fULL;  // "OMNIPRV1"
/// Bumped whenever the segment's layout or protocol changes; a reader refuses any other.
/// 2: the writer's process start time (word 12) and its lock on the segment.
inline constexpr std::uint64_t kPreviewChannelVersion = 2;

/// What every omnicapd preview channel's name starts with, after the "/".
inline constexpr std::string_view kPreviewChannelPrefix = "omnicap-preview-";

/// The name omnicapd uses for the API on `port`: "/omnicap-preview-PORT". Pure; any thread.
[[nodiscard]] std::string preview_channel_name(int port);

/// A stale segment remove_stale_preview_channels() found.
struct StaleChannel {
  std::string path;    ///< /dev/shm/NAME
  int writer_pid = 0;  ///< the pid its header names (0: none yet)
  std::string why;     ///< why it is stale ("its writer, pid 123, is gone")
  std::string error;   ///< empty: removed; else why it could not be (unlink's error)
};

/// Removes every segment in /dev/shm whose name starts with `prefix` that is stale: a preview
/// channel (version 2) whose writer no longer holds its lock; one its writer marked closed; one
/// that was never set up (no magic after 10 s, no lock); one of another version whose writer is
/// gone (see above). Keeps everything else, a live writer's segment above all, and anything that
/// is not a preview channel. Returns what it found stale, removed or not. Any thread; it opens,
/// reads and locks each candidate for a moment (a writer creating its segment meanwhile retries
/// its lock).
[[nodiscard]] std::vector<StaleChannel> remove_stale_preview_channels(
    std::string_view prefix = kPreviewChannelPrefix);

/// The publishing end, in the daemon. Creates its segment at the first frame (its geometry is
/// that frame's) and again when the geometry changes; unlinks it when destroyed.
/// Threading: publish() from one thread at a time (LivePreview's render thread); name() and
/// published() from any thread.
class PreviewChannelWriter {
 public:
  /// `name`: a POSIX shared-memory name, "/" and 1 to 200 of [A-Za-z0-9._-] (the leading "/"
  /// may be left out). Opens nothing yet.
  [[nodiscard]] static Result<std::unique_ptr<PreviewChannelWriter>> create(std::string name);
  ~PreviewChannelWriter();  ///< marks the segment closed and unlinks it
  PreviewChannelWriter(const PreviewChannelWriter&) = delete;
  PreviewChannelWriter& operator=(const PreviewChannelWriter&) = delete;

  /// Copies `frame` into the segment and makes it the newest. Fails naming the segment and
  /// the reason (shm_open, ftruncate or mmap failed; a frame whose images do not have the
  /// types LivePreview makes).
  [[nodiscard]] Result<void> publish(const PreviewFrame& frame);

  [[nodiscard]] const std::string& name() const noexcept { return name_; }
  [[nodiscard]] std::uint64_t published() const noexcept { return published_.load(); }

 private:
  explicit PreviewChannelWriter(std::string name);
  struct Segment;
  Result<void> replace_segment(const PreviewFrame& frame);
  void close_segment();

  std::string name_;
  std::unique_ptr<Segment> segment_;
  std::uint64_t counter_ = 0;  // frames written, over every segment
  std::atomic<std::uint64_t> published_{0};
};

/// What a read found.
enum class ChannelRead : std::uint8_t {
  fresh,      ///< a newer frame was copied out
  unchanged,  ///< nothing newer yet (or the writer kept overwriting it: try again)
  replaced,   ///< the segment was closed or the name now names another one: open it again
};

/// The reading end, in `omnicap preview --api`. Threading: one thread at a time per reader.
class PreviewChannelReader {
 public:
  /// Maps `name` read-only. Fails saying what is wrong: no such segment (the daemon is not
  /// running, its preview is off or has not rendered yet), not a preview channel (magic), a
  /// layout version this build does not read, a header inconsistent with the segment's size.
  [[nodiscard]] static Result<std::unique_ptr<PreviewChannelReader>> open(std::string name);
  ~PreviewChannelReader();
  PreviewChannelReader(const PreviewChannelReader&) = delete;
  PreviewChannelReader& operator=(const PreviewChannelReader&) = delete;

  /// Copies the newest complete frame into `out` if it is newer than the last one this reader
  /// copied (out.version is set to the channel's frame counter; out.inputs is emptied).
  ChannelRead read(PreviewFrame& out);

  [[nodiscard]] const std::string& name() const noexcept { return name_; }
  /// Copies thrown away because the writer overwrote the slot meanwhile (torn: copied again).
  [[nodiscard]] std::uint64_t discarded() const noexcept { return discarded_; }
  [[nodiscard]] int writer_pid() const noexcept { return writer_pid_; }
  [[nodiscard]] cv::Size eye_size() const noexcept { return eye_; }

 private:
  PreviewChannelReader() = default;
  [[nodiscard]] bool name_replaced();

  std::string name_;
  int fd_ = -1;
  const std::uint64_t* words_ = nullptr;  // the mapping
  std::size_t bytes_ = 0;
  cv::Size eye_;
  std::vector<cv::Size> thumbnails_;
  std::size_t header_bytes_ = 0, slot_bytes_ = 0;
  int writer_pid_ = 0;
  PreviewFrame scratch_;  // a copy being made; swapped into the caller's when whole
  std::uint64_t discarded_ = 0;
  std::uint64_t last_ = 0;          // the counter of the last frame copied
  std::int64_t last_check_ns_ = 0;  // when the name was last checked for a new segment
};

}  // namespace omnicap::pipeline
