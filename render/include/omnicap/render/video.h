#pragma once
// Stereo 360 video files through Debian's FFmpeg libraries (libavformat, libavcodec, libswscale):
// writing the top-bottom frames of a render (H.264 or HEVC in MP4, 8-bit 4:2:0; ProRes 422 HQ in
// MOV, 10-bit 4:2:2), reading back what a file says (probe_video), and joining parts into one
// file without re-encoding (merge_videos).
//
// What a file carries:
//  - colour: BT.709 matrix, primaries and transfer, limited ("tv") range, tagged in the stream
//    and the container (`colr`);
//  - time: a 1/90000 s time base; each frame's presentation time from its set's time on the
//    take's time line, the file starting at 0 (its own start on that line in the omnicap tags);
//  - Spherical Video V2 (Google's spatial-media RFC, docs/spherical-video-v2-rfc.md there):
//    `st3d` (stereo_mode 1, top-bottom, left eye on top; FFmpeg's AV_STEREO3D_TOPBOTTOM) and,
//    for equirectangular frames, `sv3d` with an `equi` box carrying the crop as projection
//    bounds, given to libavformat as stream side data. Its mov muxer writes both only in MP4 mode
//    and only with strict_std_compliance at "unofficial" (libavformat/movenc.c,
//    mov_write_video_tag); a MOV file (ProRes) gets neither, which VideoFileInfo shows;
//  - MP4/MOV metadata tags (`movflags use_metadata_tags`): omnicap.take_id,
//    omnicap.first_set, omnicap.sets, omnicap.start_ticks, omnicap.projection, which
//    merge_videos checks parts against.
// No B-frames: every part then starts with a key frame and decodes alone, and parts join
// packet for packet (decode order is presentation order).
//
// Threading: a VideoWriter is used from one thread at a time; probe_video and merge_videos run on
// their caller's thread.

#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <opencv2/core.hpp>

#include "omnicap/core/error.h"

namespace omnicap::render {

/// FFmpeg's own log (process-wide) down to its errors: the encoders' banners ("libx264 @ ...:
/// using cpu capabilities") would break a progress bar. For programs, at start; any thread.
void log_ffmpeg_errors_only();

enum class VideoCodec { h264, hevc, prores };
[[nodiscard]] Result<VideoCodec> parse_video_codec(std::string_view name);
[[nodiscard]] std::string_view to_string(VideoCodec codec);
/// ".mp4" for H.264 and HEVC, ".mov" for ProRes.
[[nodiscard]] std::string_view container_extension(VideoCodec codec);

/// Presentation times count in these (the MPEG 90 kHz clock).
inline constexpr int kVideoTicksPerSecond = 90000;

/// The omnicap tags of a video file (MP4/MOV metadata).
struct VideoTags {
  std::string take_id;
  std::uint64_t first_set = 0;   ///< set index of the first frame
  std::uint64_t sets = 0;        ///< frames: set indices first_set .. first_set + sets - 1
  std::int64_t start_ticks = 0;  ///< the first frame's time on the take's time line
  std::string projection;        ///< "equirect" or "cylindrical"
};

struct VideoSettings {
  VideoCodec codec = VideoCodec::h264;
  int width = 0;  ///< of the top-bottom frame (both eyes)
  int height = 0;
  /// H.264/HEVC constant rate factor; nullopt: the codec's default here (18 / 20). 0 with H.264
  /// is lossless (x264's qp 0). Ignored for ProRes (its HQ profile).
  std::optional<int> crf;
  std::string preset = "medium";  ///< x264/x265 speed preset
  double fps = 30;                ///< nominal rate (the stream's avg_frame_rate, rate control)
  bool equirect = false;          ///< write sv3d (equirectangular)
  std::uint32_t bound_top = 0;    ///< the crop, 0.32 fixed point (EquirectLayout)
  std::uint32_t bound_bottom = 0;
  VideoTags tags;
  bool faststart = false;  ///< the index (moov) at the front, for streaming players
};

/// One video file being written. Frames are 8- or 16-bit, grey or BGR, width x height; each is
/// converted (libswscale) to the codec's pixel format in BT.709 limited range.
class VideoWriter {
 public:
  /// Opens the encoder and writes the container header to `path`. Fails naming the path, or
  /// the codec when this FFmpeg has no encoder for it.
  [[nodiscard]] static Result<std::unique_ptr<VideoWriter>> create(
      const std::filesystem::path& path, const VideoSettings& settings);
  /// Without close(), the file is left incomplete (the caller removes it).
  ~VideoWriter();
  VideoWriter(const VideoWriter&) = delete;
  VideoWriter& operator=(const VideoWriter&) = delete;

  /// One frame at `pts` ticks after the file's start (increasing), lasting `duration` ticks.
  [[nodiscard]] Result<void> write(const cv::Mat& frame, std::int64_t pts, std::int64_t duration);
  /// Replaces the file's omnicap tags: they go into the index, written at close().
  void set_tags(const VideoTags& tags);
  /// Flushes the encoder and writes the trailer (the index). The file is complete after it.
  [[nodiscard]] Result<void> close();
  [[nodiscard]] std::uint64_t frames() const { return frames_; }

 private:
  struct Av;
  VideoWriter(std::filesystem::path path, std::unique_ptr<Av> av);
  /// Writes every packet the encoder has ready.
  Result<void> drain();
  std::filesystem::path path_;
  std::unique_ptr<Av> av_;
  std::uint64_t frames_ = 0;
};

/// What a video file says, as libavformat reads it back.
struct VideoFileInfo {
  std::string format;  ///< "mov,mp4,m4a,3gp,3g2,mj2"
  std::string codec;   ///< "h264", "hevc", "prores"
  std::string pixel_format;
  int width = 0;
  int height = 0;
  std::string color_range;        ///< "tv", "pc", "unknown"
  std::string color_space;        ///< "bt709", ...
  int time_base_den = 0;          ///< of the stream (num 1)
  std::uint64_t frames = 0;       ///< packets of the video stream
  std::vector<std::int64_t> pts;  ///< every packet's, in file order
  double duration_s = 0;
  std::optional<std::string> stereo;      ///< "top-bottom", "side-by-side", ...
  std::optional<std::string> projection;  ///< "equirectangular", "tiled equirectangular", ...
  std::uint32_t bound_top = 0;
  std::uint32_t bound_bottom = 0;
  std::uint32_t bound_left = 0;
  std::uint32_t bound_right = 0;
  std::map<std::string, std::string> metadata;  ///< the container's tags
  std::optional<VideoTags> tags;                ///< the omnicap tags, when all are there
  std::string extradata_hex;                    ///< codec configuration (SPS/PPS), for joins
};

/// Reads `path` through (every packet, no decoding). Fails naming the file when it is missing
/// or not a video.
[[nodiscard]] Result<VideoFileInfo> probe_video(const std::filesystem::path& path);

/// Decodes every frame of the first video stream to 8-bit BGR (tests, checks). Fails naming
/// the file.
[[nodiscard]] Result<std::vector<cv::Mat>> decode_video_bgr(const std::filesystem::path& path);

struct MergeResult {
  std::uint64_t parts = 0;
  std::uint64_t frames = 0;
  VideoTags tags;  ///< of the joined file
};

/// Joins `parts` (in order) into `out` without re-encoding: packets copied, each part placed at
/// its own start on the take's time line, the first part's stream settings, side data (st3d,
/// sv3d) and tags kept. Refuses, naming the part and why, parts that do not fit together: another
/// codec, size, pixel format, time base, codec configuration, projection or take, or a set
/// range that does not continue the previous part's (a gap or an overlap). Writes `out` through
/// a temporary file renamed into place: never a half file under its name.
[[nodiscard]] Result<MergeResult> merge_videos(const std::vector<std::filesystem::path>& parts,
                                               const std::filesystem::path& out,
                                               bool faststart = true);

}  // namespace omnicap::render
