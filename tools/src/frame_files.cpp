// Frame files and the progress line (frame_files.h).

#include "frame_files.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <system_error>
#include <utility>

#include <fmt/core.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "cli.h"

namespace omnicap::cli {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

ProgressLine::ProgressLine(std::string command)
    : command_(std::move(command)), tty_(::isatty(STDERR_FILENO) != 0) {}

void ProgressLine::show(std::string_view stage, const std::string& text) {
  const auto now = Clock::now();
  const bool new_stage = stage != stage_;
  if (!new_stage && now < next_) return;
  stage_ = std::string(stage);
  next_ = now + (tty_ ? std::chrono::milliseconds(100) : std::chrono::milliseconds(1000));
  const std::string line = fmt::format("{}: {}", command_, text);
  if (tty_) {
    // Pad over the rest of a longer previous line.
    const std::size_t pad = shown_ > line.size() ? shown_ - line.size() : 0;
    std::fprintf(stderr, "\r%s%*s", line.c_str(), static_cast<int>(pad), "");
    shown_ = line.size();
  } else {
    std::fprintf(stderr, "%s\n", line.c_str());
  }
  std::fflush(stderr);
}

void ProgressLine::end() {
  if (tty_ && shown_ > 0) std::fprintf(stderr, "\n");
  shown_ = 0;
  stage_.clear();
}

void ProgressLine::note(const std::string& text) {
  end();
  fmt::print(stderr, "{}: note: {}\n", command_, text);
}

ProgressBar::ProgressBar(std::string command, std::string unit)
    : command_(std::move(command)), unit_(std::move(unit)), tty_(::isatty(STDERR_FILENO) != 0) {}

void ProgressBar::update(std::uint64_t done, std::uint64_t total, double per_second) {
  if (total == 0) return;
  const auto now = Clock::now();
  const std::uint64_t step = done * 20 / total;  // 5 % steps
  if (tty_ ? (now < next_ && done < total) : step < next_step_) return;
  next_ = now + std::chrono::milliseconds(100);
  next_step_ = step + 1;
  const double left_s = per_second > 0 ? static_cast<double>(total - done) / per_second : 0;
  const std::string eta = per_second > 0 ? clock_text(left_s) : "?";
  if (tty_) {
    constexpr int kWidth = 30;
    const auto filled = static_cast<int>(kWidth * done / total);
    std::fprintf(stderr, "\r%s [%s%s] %llu/%llu %s  %.2f %s/s  ETA %s  ", command_.c_str(),
                 std::string(static_cast<std::size_t>(filled), '#').c_str(),
                 std::string(static_cast<std::size_t>(kWidth - filled), '.').c_str(),
                 static_cast<unsigned long long>(done), static_cast<unsigned long long>(total),
                 unit_.c_str(), per_second, unit_.c_str(), eta.c_str());
    open_ = true;
  } else {
    std::fprintf(stderr, "%s: %llu/%llu %s (%.0f%%), %.2f %s/s, ETA %s\n", command_.c_str(),
                 static_cast<unsigned long long>(done), static_cast<unsigned long long>(total),
                 unit_.c_str(), 100.0 * static_cast<double>(done) / static_cast<double>(total),
                 per_second, unit_.c_str(), eta.c_str());
  }
  std::fflush(stderr);
}

void ProgressBar::end() {
  if (open_) std::fprintf(stderr, "\n");
  open_ = false;
}

std::string clock_text(double seconds) {
  const auto s = static_cast<long long>(std::llround(std::max(0.0, seconds)));
  if (s >= 3600) return fmt::format("{}:{:02d}:{:02d}", s / 3600, (s / 60) % 60, s % 60);
  return fmt::format("{}:{:02d}", s / 60, s % 60);
}

void write_atomically(const fs::path& path, const void* data, std::size_t size) {
  const fs::path temp =
      path.parent_path() / fmt::format(".{}.tmp-{}", path.filename().string(), ::getpid());
  {
    std::ofstream out(temp, std::ios::binary | std::ios::trunc);
    out.write(static_cast<const char*>(data), static_cast<std::streamsize>(size));
    out.close();
    if (!out) {
      std::error_code ignored;
      fs::remove(temp, ignored);
      throw CommandFailed(fmt::format("cannot write '{}'", temp.string()));
    }
  }
  std::error_code ec;
  fs::rename(temp, path, ec);
  if (ec) {
    std::error_code ignored;
    fs::remove(temp, ignored);
    throw CommandFailed(
        fmt::format("cannot rename '{}' to '{}': {}", temp.string(), path.string(), ec.message()));
  }
}

double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

std::string type_name(int type) {
  const int bits = CV_MAT_DEPTH(type) == CV_16U ? 16 : 8;
  return fmt::format("{}-bit {}", bits, CV_MAT_CN(type) == 1 ? "grey" : "RGB");
}

cv::Mat read_frame(const fs::path& path, const std::string& whose, ProgressLine& progress) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw BadInput(fmt::format("{}: missing ({})", path.string(), whose));
  if (!fs::is_regular_file(path, ec))
    throw BadInput(fmt::format("{}: not a regular file", path.string()));
  cv::Mat image;
  try {
    image = cv::imread(path.string(), cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    throw BadInput(fmt::format("{}: cannot be read as an image: {}", path.string(), e.what()));
  }
  if (image.empty())
    throw BadInput(
        fmt::format("{}: cannot be read as an image (not a PNG, or damaged)", path.string()));
  if (image.depth() != CV_8U && image.depth() != CV_16U)
    throw BadInput(fmt::format("{}: {}-byte samples; only 8- and 16-bit frames can be rendered",
                               path.string(), image.elemSize1()));
  if (image.channels() == 2 || image.channels() == 4) {
    progress.note(fmt::format("{}: {} channels, alpha dropped", path.string(), image.channels()));
    cv::Mat colour;
    if (image.channels() == 2) {
      cv::extractChannel(image, colour, 0);
    } else {
      cv::cvtColor(image, colour, cv::COLOR_BGRA2BGR);
    }
    image = colour;
  }
  if (image.channels() != 1 && image.channels() != 3)
    throw BadInput(fmt::format("{}: {} channels; frames are grey (1) or RGB (3)", path.string(),
                               image.channels()));
  return image;
}

void add_frame(Frames& frames, cv::Mat image, const fs::path& path) {
  if (frames.images.empty()) {
    frames.type = image.type();
    frames.first = path;
  } else if (image.type() != frames.type) {
    throw BadInput(fmt::format("{}: {}, but {} is {}; all frames of a set must be of one type",
                               path.string(), type_name(image.type()), frames.first.string(),
                               type_name(frames.type)));
  }
  frames.images.push_back(std::move(image));
}

Frames read_rig_frames(const LoadedRig& loaded, const fs::path& dir, ProgressLine& progress) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec))
    throw BadInput(fmt::format("--frames {}: not a directory", dir.string()));
  const config::Rig& rig = loaded.rig;
  Frames frames;
  for (std::size_t i = 0; i < rig.cameras.size(); ++i) {
    const config::CameraSpec& cam = rig.cameras[i];
    const fs::path path = dir / (cam.id + ".png");
    progress.show("read", fmt::format("reading frames {}/{}", i + 1, rig.cameras.size()));
    cv::Mat image = read_frame(
        path, fmt::format("the frame of camera {} of {}", cam.id, loaded.label), progress);
    if (image.cols != cam.intrinsics.width || image.rows != cam.intrinsics.height)
      throw BadInput(fmt::format("{}: {}x{} pixels, but camera {} is {}x{} in {}", path.string(),
                                 image.cols, image.rows, cam.id, cam.intrinsics.width,
                                 cam.intrinsics.height, loaded.label));
    add_frame(frames, std::move(image), path);
  }
  return frames;
}

}  // namespace omnicap::cli
