#pragma once
// Reading camera frames from image files, writing result files atomically, and the progress
// line and bar on stderr: shared by the commands that take frames or write results (`omnicap
// render`, `omnicap ibr`, `omnicap sim render`).

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include <opencv2/core.hpp>

#include "rig_source.h"

namespace omnicap::cli {

/// The progress line on stderr, as `omnicap capture` shows it: "<command>: <text>", rewritten in
/// place on a terminal (at most every 100 ms), otherwise one line per stage and at most one a
/// second in between.
class ProgressLine {
 public:
  explicit ProgressLine(std::string command);
  ProgressLine(const ProgressLine&) = delete;
  ProgressLine& operator=(const ProgressLine&) = delete;
  ~ProgressLine() { end(); }

  void show(std::string_view stage, const std::string& text);
  /// Ends a line left open on the terminal, before other messages.
  void end();
  /// A note on stderr on a line of its own ("<command>: note: <text>").
  void note(const std::string& text);

 private:
  std::string command_;
  bool tty_;
  std::string stage_;
  std::chrono::steady_clock::time_point next_{};
  std::size_t shown_ = 0;
};

/// Progress of long work on stderr, counted in items: on a terminal a bar rewritten in place
/// ("render [#####.....] 120/400 sets  3.2 sets/s  ETA 1:27", at most 10 times a second);
/// otherwise a plain line at every 5 % (and at the end), for logs.
class ProgressBar {
 public:
  ProgressBar(std::string command, std::string unit);
  ProgressBar(const ProgressBar&) = delete;
  ProgressBar& operator=(const ProgressBar&) = delete;
  ~ProgressBar() { end(); }

  void update(std::uint64_t done, std::uint64_t total, double per_second);
  void end();

 private:
  std::string command_;
  std::string unit_;
  bool tty_;
  std::chrono::steady_clock::time_point next_{};
  std::uint64_t next_step_ = 0;  // the next 5 % step to print, when not a terminal
  bool open_ = false;
};

/// "1:27", "1:02:03".
[[nodiscard]] std::string clock_text(double seconds);

/// Writes bytes to path atomically: a temporary file beside it, then rename. Throws
/// CommandFailed (exit 1) when the disk refuses.
void write_atomically(const std::filesystem::path& path, const void* data, std::size_t size);

/// Milliseconds since t0 on the steady clock: the commands' stage timings.
[[nodiscard]] double ms_since(std::chrono::steady_clock::time_point t0);

/// "8-bit RGB", "16-bit grey", ...
[[nodiscard]] std::string type_name(int type);

/// One frame file read as an 8- or 16-bit grey or colour image. A 2- or 4-channel image loses
/// its alpha (noted on stderr): the renderers have no use for it and exports often add an opaque
/// one. Throws BadInput naming the file for a missing, unreadable or unsupported one; `whose`
/// ("the frame of camera cam03 of rig.yaml") says in the message what the file was for.
[[nodiscard]] cv::Mat read_frame(const std::filesystem::path& path, const std::string& whose,
                                 ProgressLine& progress);

/// Frames of one type, in order.
struct Frames {
  std::vector<cv::Mat> images;
  int type = -1;
  std::filesystem::path first;  ///< the first frame's file, for messages
};

/// Throws BadInput unless `image` is of `frames.type` (the first frame's, set by the first call):
/// frames from different sources are refused, not converted.
void add_frame(Frames& frames, cv::Mat image, const std::filesystem::path& path);

/// Reads DIR/<id>.png for every camera of the rig, in ring order, each of its camera's size.
[[nodiscard]] Frames read_rig_frames(const LoadedRig& loaded, const std::filesystem::path& dir,
                                     ProgressLine& progress);

}  // namespace omnicap::cli
