// Exporting frames from a take (export.h).

#include "omnicap/record/export.h"

#include <map>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/imgutils.h>
#include <libavutil/opt.h>
}

#include "omnicap/record/take.h"

namespace omnicap::record {

namespace fs = std::filesystem;

Result<cv::Mat> frame_image(const TakeFrame& f, cv::Mat& scratch, const ExportOptions& options) {
  const auto format = pixel_format_of_encoding(f.image.encoding);
  if (!format) {
    return fail(f.camera_id, "set " + std::to_string(f.set_sequence) + ": unknown encoding '" +
                                 f.image.encoding + "'");
  }
  int type = CV_8UC1;
  if (*format == drivers::PixelFormat::mono16) type = CV_16UC1;
  if (*format == drivers::PixelFormat::rgb8) type = CV_8UC3;
  cv::Mat view(static_cast<int>(f.image.height), static_cast<int>(f.image.width), type,
               const_cast<std::byte*>(f.image.data.data()), f.image.step);
  if (*format == drivers::PixelFormat::rgb8) {
    cv::cvtColor(view, scratch, cv::COLOR_RGB2BGR);
    return scratch;
  }
  if (*format == drivers::PixelFormat::bayer_rg8 && options.demosaic) {
    // OpenCV names its Bayer codes by another pair of cells: COLOR_BayerRGGB2BGR (an alias of
    // COLOR_BayerBG2BGR) is the one for R at (0, 0), as foxglove's bayer_rggb8 and PFNC's
    // BayerRG8 have it. _EA: edge-aware (less zipper at edges than bilinear).
    cv::cvtColor(view, scratch, cv::COLOR_BayerRGGB2BGR_EA);
    return scratch;
  }
  return view;
}

namespace {

Result<void> write_png(const fs::path& path, const cv::Mat& image) {
  const fs::path tmp = path.string() + ".tmp.png";
  if (!cv::imwrite(tmp.string(), image)) return fail(path.string(), "cannot write the PNG");
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) return fail(path.string(), "cannot write: " + ec.message());
  return {};
}

Result<void> make_dir(const fs::path& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) return fail(dir.string(), "cannot create: " + ec.message());
  return {};
}

std::string av_error(int err) {
  char buf[AV_ERROR_MAX_STRING_SIZE] = {};
  av_strerror(err, buf, sizeof buf);
  return buf;
}

/// One camera's Matroska file with one FFV1 stream.
class Ffv1File {
 public:
  ~Ffv1File() {
    if (frame_ != nullptr) av_frame_free(&frame_);
    if (packet_ != nullptr) av_packet_free(&packet_);
    if (held_ != nullptr) av_packet_free(&held_);
    if (codec_ != nullptr) avcodec_free_context(&codec_);
    if (format_ != nullptr) {
      if (format_->pb != nullptr) avio_closep(&format_->pb);
      avformat_free_context(format_);
    }
  }

  Result<void> open(const fs::path& path, const RawImageView& first, drivers::PixelFormat format) {
    path_ = path;
    width_ = static_cast<int>(first.width);
    height_ = static_cast<int>(first.height);
    format_kind_ = format;
    // FFV1 takes 8-bit RGB only packed as BGR0 (libavcodec's ffv1enc lists no 8-bit GBRP).
    pix_ = format == drivers::PixelFormat::mono16 ? AV_PIX_FMT_GRAY16LE
           : format == drivers::PixelFormat::rgb8 ? AV_PIX_FMT_BGR0
                                                  : AV_PIX_FMT_GRAY8;
    int err = avformat_alloc_output_context2(&format_, nullptr, "matroska", path.c_str());
    if (err < 0 || format_ == nullptr) return fail(path.string(), "matroska: " + av_error(err));
    const AVCodec* codec = avcodec_find_encoder(AV_CODEC_ID_FFV1);
    if (codec == nullptr) return fail(path.string(), "libavcodec has no FFV1 encoder");
    stream_ = avformat_new_stream(format_, nullptr);
    codec_ = avcodec_alloc_context3(codec);
    codec_->width = width_;
    codec_->height = height_;
    codec_->pix_fmt = pix_;
    codec_->time_base = {1, 1000};  // milliseconds of log time
    codec_->level = 3;
    if (format_->oformat->flags & AVFMT_GLOBALHEADER) codec_->flags |= AV_CODEC_FLAG_GLOBAL_HEADER;
    err = avcodec_open2(codec_, codec, nullptr);
    if (err < 0) return fail(path.string(), "FFV1 encoder: " + av_error(err));
    avcodec_parameters_from_context(stream_->codecpar, codec_);
    stream_->time_base = codec_->time_base;
    err = avio_open(&format_->pb, path.c_str(), AVIO_FLAG_WRITE);
    if (err < 0) return fail(path.string(), "cannot create: " + av_error(err));
    err = avformat_write_header(format_, nullptr);
    if (err < 0) return fail(path.string(), "matroska header: " + av_error(err));
    frame_ = av_frame_alloc();
    packet_ = av_packet_alloc();
    frame_->format = pix_;
    frame_->width = width_;
    frame_->height = height_;
    err = av_frame_get_buffer(frame_, 0);
    if (err < 0) return fail(path.string(), "frame: " + av_error(err));
    return {};
  }

  Result<void> add(const RawImageView& img, std::int64_t pts_ms) {
    if (static_cast<int>(img.width) != width_ || static_cast<int>(img.height) != height_) {
      return fail(path_.string(), "the image size changed within the take");
    }
    int err = av_frame_make_writable(frame_);
    if (err < 0) return fail(path_.string(), av_error(err));
    const auto* src = reinterpret_cast<const std::uint8_t*>(img.data.data());
    if (pix_ == AV_PIX_FMT_BGR0) {
      for (int y = 0; y < height_; ++y) {
        const std::uint8_t* row = src + static_cast<std::size_t>(y) * img.step;
        std::uint8_t* out = frame_->data[0] + static_cast<std::ptrdiff_t>(y) * frame_->linesize[0];
        for (int x = 0; x < width_; ++x) {
          out[4 * x] = row[3 * x + 2];      // B
          out[4 * x + 1] = row[3 * x + 1];  // G
          out[4 * x + 2] = row[3 * x];      // R
          out[4 * x + 3] = 0;
        }
      }
    } else {
      const std::size_t row_bytes =
          static_cast<std::size_t>(width_) * (pix_ == AV_PIX_FMT_GRAY16LE ? 2 : 1);
      for (int y = 0; y < height_; ++y) {
        std::memcpy(frame_->data[0] + static_cast<std::ptrdiff_t>(y) * frame_->linesize[0],
                    src + static_cast<std::size_t>(y) * img.step, row_bytes);
      }
    }
    if (pts_ms <= last_pts_) pts_ms = last_pts_ + 1;  // strictly increasing
    last_pts_ = pts_ms;
    frame_->pts = pts_ms;
    return send(frame_);
  }

  Result<void> close() {
    auto r = send(nullptr);
    if (!r) return r;
    // The last frame shows as long as the one before it (nothing says more): with it the
    // container's duration counts the last frame, as a player's does.
    if (held_) {
      auto w = write_held(last_duration_);
      if (!w) return w;
    }
    const int err = av_write_trailer(format_);
    if (err < 0) return fail(path_.string(), "matroska trailer: " + av_error(err));
    return {};
  }

 private:
  Result<void> send(AVFrame* frame) {
    int err = avcodec_send_frame(codec_, frame);
    if (err < 0) return fail(path_.string(), "FFV1 encode: " + av_error(err));
    while (true) {
      err = avcodec_receive_packet(codec_, packet_);
      if (err == AVERROR(EAGAIN) || err == AVERROR_EOF) return {};
      if (err < 0) return fail(path_.string(), "FFV1 encode: " + av_error(err));
      // Each packet waits for the next one: its duration is the time to it.
      if (held_) {
        auto w = write_held(packet_->pts - held_->pts);
        if (!w) return w;
      }
      held_ = av_packet_alloc();
      av_packet_move_ref(held_, packet_);
    }
  }

  Result<void> write_held(std::int64_t duration) {
    held_->duration = duration;
    last_duration_ = duration;
    av_packet_rescale_ts(held_, codec_->time_base, stream_->time_base);
    held_->stream_index = stream_->index;
    const int err = av_interleaved_write_frame(format_, held_);
    av_packet_free(&held_);
    if (err < 0) return fail(path_.string(), "matroska write: " + av_error(err));
    return {};
  }

  fs::path path_;
  int width_ = 0;
  int height_ = 0;
  drivers::PixelFormat format_kind_ = drivers::PixelFormat::mono8;
  AVPixelFormat pix_ = AV_PIX_FMT_GRAY8;
  AVFormatContext* format_ = nullptr;
  AVCodecContext* codec_ = nullptr;
  AVStream* stream_ = nullptr;
  AVFrame* frame_ = nullptr;
  AVPacket* packet_ = nullptr;
  std::int64_t last_pts_ = -1;
  AVPacket* held_ = nullptr;  // the newest packet, written once the next one gives its duration
  std::int64_t last_duration_ = 0;
};

}  // namespace

Result<ExportResult> export_set_png(const TakeLocation& take, std::uint64_t sequence,
                                    const fs::path& out_dir, const ExportOptions& options) {
  auto made = make_dir(out_dir);
  if (!made) return tl::unexpected(made.error());
  ExportResult r;
  std::optional<Error> error;
  std::uint64_t lowest = UINT64_MAX, highest = 0;
  cv::Mat scratch;
  auto walked = for_each_frame(take, [&](const TakeFrame& f) {
    lowest = std::min(lowest, f.set_sequence);
    highest = std::max(highest, f.set_sequence);
    if (f.set_sequence != sequence) return true;
    auto image = frame_image(f, scratch, options);
    if (!image) {
      error = image.error();
      return false;
    }
    auto w = write_png(out_dir / (f.camera_id + ".png"), *image);
    if (!w) {
      error = w.error();
      return false;
    }
    ++r.frames;
    ++r.files;
    return true;
  });
  if (!walked) return tl::unexpected(walked.error());
  if (error) return tl::unexpected(*error);
  if (r.frames == 0) {
    return fail(take.dir.string(), lowest == UINT64_MAX
                                       ? "no frames to export"
                                       : fmt::format("no set {} (its sets run from {} to {})",
                                                     sequence, lowest, highest));
  }
  r.sets = 1;
  return r;
}

Result<ExportResult> export_range_png(const TakeLocation& take, std::uint64_t first,
                                      std::uint64_t last, const fs::path& out_dir,
                                      const ExportOptions& options) {
  ExportResult r;
  std::optional<Error> error;
  std::set<std::string> dirs;
  std::set<std::uint64_t> sets;
  cv::Mat scratch;
  auto walked = for_each_frame(take, [&](const TakeFrame& f) {
    if (f.set_sequence < first || f.set_sequence > last) return true;
    const fs::path dir = out_dir / f.camera_id;
    if (dirs.insert(f.camera_id).second) {
      auto made = make_dir(dir);
      if (!made) {
        error = made.error();
        return false;
      }
    }
    auto image = frame_image(f, scratch, options);
    if (!image) {
      error = image.error();
      return false;
    }
    auto w = write_png(dir / fmt::format("{:08d}.png", f.set_sequence), *image);
    if (!w) {
      error = w.error();
      return false;
    }
    sets.insert(f.set_sequence);
    ++r.frames;
    ++r.files;
    return true;
  });
  if (!walked) return tl::unexpected(walked.error());
  if (error) return tl::unexpected(*error);
  if (r.frames == 0) {
    return fail(take.dir.string(), fmt::format("no frames in sets {}..{}", first, last));
  }
  r.sets = sets.size();
  return r;
}

Result<ExportResult> export_ffv1(const TakeLocation& take, std::uint64_t first, std::uint64_t last,
                                 const fs::path& out_dir, const ExportOptions& options) {
  auto made = make_dir(out_dir);
  if (!made) return tl::unexpected(made.error());
  ExportResult r;
  std::optional<Error> error;
  std::map<std::string, std::unique_ptr<Ffv1File>> files;
  std::set<std::uint64_t> sets;
  std::optional<std::uint64_t> t0;
  cv::Mat rgb;
  auto walked = for_each_frame(take, [&](const TakeFrame& frame) {
    if (frame.set_sequence < first || frame.set_sequence > last) return true;
    auto format = pixel_format_of_encoding(frame.image.encoding);
    if (!format) {
      error = Error{frame.camera_id, "unknown encoding '" + frame.image.encoding + "'"};
      return false;
    }
    TakeFrame demosaiced;
    if (*format == drivers::PixelFormat::bayer_rg8 && options.demosaic) {
      // Demosaiced (see frame_image) into RGB and encoded as an RGB8 frame.
      const cv::Mat mosaic(static_cast<int>(frame.image.height),
                           static_cast<int>(frame.image.width), CV_8UC1,
                           const_cast<std::byte*>(frame.image.data.data()), frame.image.step);
      cv::cvtColor(mosaic, rgb, cv::COLOR_BayerRGGB2RGB_EA);
      demosaiced = frame;
      demosaiced.image.encoding = raw_image_encoding(drivers::PixelFormat::rgb8);
      demosaiced.image.step = static_cast<std::uint32_t>(rgb.step);
      demosaiced.image.data = {reinterpret_cast<const std::byte*>(rgb.data), rgb.total() * 3};
      format = drivers::PixelFormat::rgb8;
    }
    const TakeFrame& f = demosaiced.image.encoding.empty() ? frame : demosaiced;
    if (!t0) t0 = f.header.log_time;
    auto& file = files[f.camera_id];
    if (!file) {
      file = std::make_unique<Ffv1File>();
      auto opened = file->open(out_dir / (f.camera_id + ".mkv"), f.image, *format);
      if (!opened) {
        error = opened.error();
        return false;
      }
      ++r.files;
    }
    const auto pts = static_cast<std::int64_t>(
        (f.header.log_time - std::min(*t0, f.header.log_time)) / 1'000'000);
    auto added = file->add(f.image, pts);
    if (!added) {
      error = added.error();
      return false;
    }
    sets.insert(f.set_sequence);
    ++r.frames;
    return true;
  });
  if (!walked) return tl::unexpected(walked.error());
  if (error) return tl::unexpected(*error);
  for (auto& [id, file] : files) {
    auto closed = file->close();
    if (!closed) return tl::unexpected(closed.error());
  }
  if (r.frames == 0) {
    return fail(take.dir.string(), fmt::format("no frames in sets {}..{}", first, last));
  }
  r.sets = sets.size();
  return r;
}

}  // namespace omnicap::record
