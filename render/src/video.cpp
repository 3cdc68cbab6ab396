// Stereo 360 video files through libavformat/libavcodec/libswscale (video.h).
//
// Followed: FFmpeg 5.1's doc/examples/encode_video.c and remux.c for the encode and the packet
// copy, libavformat/movenc.c (mov_write_video_tag, mov_write_st3d_tag, mov_write_sv3d_tag) for
// when the spherical boxes are written, and Google's Spherical Video V2 RFC for their meaning.

#include "omnicap/render/video.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <stdexcept>
#include <system_error>
#include <utility>

#include <fmt/format.h>

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/imgutils.h>
#include <libavutil/log.h>
#include <libavutil/opt.h>
#include <libavutil/pixdesc.h>
#include <libavutil/spherical.h>
#include <libavutil/stereo3d.h>
#include <libswscale/swscale.h>
}

namespace omnicap::render {

namespace fs = std::filesystem;

namespace {

constexpr AVRational kTimeBase{1, kVideoTicksPerSecond};

std::string av_error(int err) {
  char buf[AV_ERROR_MAX_STRING_SIZE] = {};
  av_strerror(err, buf, sizeof buf);
  return buf;
}

const char* encoder_name(VideoCodec c) {
  switch (c) {
    case VideoCodec::h264:
      return "libx264";
    case VideoCodec::hevc:
      return "libx265";
    case VideoCodec::prores:
      return "prores_ks";
  }
  return "";
}

AVPixelFormat source_format(int type) {
  switch (type) {
    case CV_8UC1:
      return AV_PIX_FMT_GRAY8;
    case CV_16UC1:
      return AV_PIX_FMT_GRAY16LE;
    case CV_8UC3:
      return AV_PIX_FMT_BGR24;
    case CV_16UC3:
      return AV_PIX_FMT_BGR48LE;
    default:
      return AV_PIX_FMT_NONE;
  }
}

std::string hex(const std::uint8_t* data, int size) {
  std::string s;
  for (int i = 0; i < size; ++i) s += fmt::format("{:02x}", data[i]);
  return s;
}

void set_tags_of(AVDictionary** dict, const VideoTags& t) {
  av_dict_set(dict, "omnicap.take_id", t.take_id.c_str(), 0);
  av_dict_set(dict, "omnicap.first_set", std::to_string(t.first_set).c_str(), 0);
  av_dict_set(dict, "omnicap.sets", std::to_string(t.sets).c_str(), 0);
  av_dict_set(dict, "omnicap.start_ticks", std::to_string(t.start_ticks).c_str(), 0);
  av_dict_set(dict, "omnicap.projection", t.projection.c_str(), 0);
}

std::optional<VideoTags> tags_of(const std::map<std::string, std::string>& m) {
  const auto get = [&](const char* k) -> const std::string* {
    const auto it = m.find(k);
    return it == m.end() ? nullptr : &it->second;
  };
  const auto* id = get("omnicap.take_id");
  const auto* first = get("omnicap.first_set");
  const auto* sets = get("omnicap.sets");
  const auto* start = get("omnicap.start_ticks");
  const auto* projection = get("omnicap.projection");
  if (!id || !first || !sets || !start || !projection) return std::nullopt;
  VideoTags t;
  try {
    t.take_id = *id;
    t.first_set = std::stoull(*first);
    t.sets = std::stoull(*sets);
    t.start_ticks = std::stoll(*start);
    t.projection = *projection;
  } catch (const std::exception&) {
    return std::nullopt;
  }
  return t;
}

/// The output format for a file name: mp4 or mov by its extension.
Result<const char*> muxer_for(const fs::path& path, VideoCodec codec) {
  const std::string ext = path.extension().string();
  if (ext == ".mov") return "mov";
  if (ext == ".mp4") {
    if (codec == VideoCodec::prores)
      return fail(path.string(), "ProRes goes in a .mov file (MP4 has no ProRes)");
    return "mp4";
  }
  return fail(path.string(), "a video file name ends in .mp4 (H.264, HEVC) or .mov (ProRes)");
}

/// An input file opened with its stream information read.
struct Input {
  AVFormatContext* fmt = nullptr;
  int stream = -1;
  ~Input() {
    if (fmt) avformat_close_input(&fmt);
  }
};

Result<void> open_input(const fs::path& path, Input& in) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) return fail(path.string(), "no such file");
  int err = avformat_open_input(&in.fmt, path.c_str(), nullptr, nullptr);
  if (err < 0) return fail(path.string(), "cannot be read as a video: " + av_error(err));
  err = avformat_find_stream_info(in.fmt, nullptr);
  if (err < 0) return fail(path.string(), "cannot be read as a video: " + av_error(err));
  in.stream = av_find_best_stream(in.fmt, AVMEDIA_TYPE_VIDEO, -1, -1, nullptr, 0);
  if (in.stream < 0) return fail(path.string(), "has no video stream");
  return {};
}

}  // namespace

void log_ffmpeg_errors_only() {
  av_log_set_level(AV_LOG_ERROR);
}

Result<VideoCodec> parse_video_codec(std::string_view name) {
  if (name == "h264") return VideoCodec::h264;
  if (name == "hevc") return VideoCodec::hevc;
  if (name == "prores") return VideoCodec::prores;
  return fail("--codec", fmt::format("unknown codec '{}' (h264, hevc or prores)", name));
}

std::string_view to_string(VideoCodec codec) {
  switch (codec) {
    case VideoCodec::h264:
      return "h264";
    case VideoCodec::hevc:
      return "hevc";
    case VideoCodec::prores:
      return "prores";
  }
  return "";
}

std::string_view container_extension(VideoCodec codec) {
  return codec == VideoCodec::prores ? ".mov" : ".mp4";
}

struct VideoWriter::Av {
  AVFormatContext* fmt = nullptr;
  AVCodecContext* enc = nullptr;
  AVStream* stream = nullptr;
  AVFrame* frame = nullptr;
  AVPacket* packet = nullptr;
  SwsContext* sws = nullptr;
  int sws_type = -1;
  bool closed = false;
  std::map<std::int64_t, std::int64_t> durations;  // by pts: the encoder delays its packets
  ~Av() {
    if (sws) sws_freeContext(sws);
    if (packet) av_packet_free(&packet);
    if (frame) av_frame_free(&frame);
    if (enc) avcodec_free_context(&enc);
    if (fmt) {
      if (fmt->pb) avio_closep(&fmt->pb);
      avformat_free_context(fmt);
    }
  }
};

VideoWriter::VideoWriter(fs::path path, std::unique_ptr<Av> av)
    : path_(std::move(path)), av_(std::move(av)) {}

VideoWriter::~VideoWriter() = default;

Result<std::unique_ptr<VideoWriter>> VideoWriter::create(const fs::path& path,
                                                         const VideoSettings& s) {
  auto muxer = muxer_for(path, s.codec);
  if (!muxer) return tl::unexpected(muxer.error());
  const AVCodec* codec = avcodec_find_encoder_by_name(encoder_name(s.codec));
  if (!codec) {
    return fail("--codec", fmt::format("{}: this FFmpeg has no {} encoder", to_string(s.codec),
                                       encoder_name(s.codec)));
  }
  if (s.width <= 0 || s.height <= 0 || s.width % 2 != 0 || s.height % 2 != 0) {
    return fail(path.string(), fmt::format("frames of {} x {}: a video's frame size must be even",
                                           s.width, s.height));
  }
  auto av = std::make_unique<Av>();
  int err = avformat_alloc_output_context2(&av->fmt, nullptr, *muxer, path.c_str());
  if (err < 0 || !av->fmt) return fail(path.string(), "cannot start the file: " + av_error(err));
  // movenc writes st3d and sv3d only at "unofficial" compliance (mov_write_video_tag).
  av->fmt->strict_std_compliance = FF_COMPLIANCE_UNOFFICIAL;
  av->stream = avformat_new_stream(av->fmt, nullptr);
  av->enc = avcodec_alloc_context3(codec);
  if (!av->stream || !av->enc) return fail(path.string(), "out of memory");
  AVCodecContext* enc = av->enc;
  enc->width = s.width;
  enc->height = s.height;
  enc->time_base = kTimeBase;
  enc->framerate = av_d2q(s.fps, 1'000'000);
  enc->pix_fmt = s.codec == VideoCodec::prores ? AV_PIX_FMT_YUV422P10LE : AV_PIX_FMT_YUV420P;
  enc->color_range = AVCOL_RANGE_MPEG;
  enc->colorspace = AVCOL_SPC_BT709;
  enc->color_primaries = AVCOL_PRI_BT709;
  enc->color_trc = AVCOL_TRC_BT709;
  enc->max_b_frames = 0;
  // A key frame every two seconds: seeking in a player, and the parts' joins.
  enc->gop_size = std::max(1, static_cast<int>(std::lround(2 * s.fps)));
  if (av->fmt->oformat->flags & AVFMT_GLOBALHEADER) enc->flags |= AV_CODEC_FLAG_GLOBAL_HEADER;
  AVDictionary* options = nullptr;
  if (s.codec == VideoCodec::prores) {
    av_dict_set(&options, "profile", "hq", 0);
    av_dict_set(&options, "vendor", "apl0", 0);
  } else {
    const int crf = s.crf.value_or(s.codec == VideoCodec::h264 ? 18 : 20);
    av_dict_set(&options, "preset", s.preset.c_str(), 0);
    av_dict_set(&options, "crf", std::to_string(crf).c_str(), 0);
    if (s.codec == VideoCodec::hevc)
      av_dict_set(&options, "x265-params", "log-level=error:bframes=0", 0);
  }
  err = avcodec_open2(enc, codec, &options);
  av_dict_free(&options);
  if (err < 0) {
    return fail("--codec", fmt::format("{}: the encoder does not open for {} x {}: {}",
                                       to_string(s.codec), s.width, s.height, av_error(err)));
  }
  err = avcodec_parameters_from_context(av->stream->codecpar, enc);
  if (err < 0) return fail(path.string(), av_error(err));
  av->stream->time_base = kTimeBase;
  av->stream->avg_frame_rate = enc->framerate;
  // HEVC as `hvc1` (parameter sets in the sample description only): what Apple's players and
  // most headsets ask for; FFmpeg's default `hev1` allows them in-band too.
  if (s.codec == VideoCodec::hevc) av->stream->codecpar->codec_tag = MKTAG('h', 'v', 'c', '1');

  AVStereo3D* stereo = av_stereo3d_alloc();
  if (!stereo) return fail(path.string(), "out of memory");
  stereo->type = AV_STEREO3D_TOPBOTTOM;  // left eye on top: no AV_STEREO3D_FLAG_INVERT
  if (av_stream_add_side_data(av->stream, AV_PKT_DATA_STEREO3D, reinterpret_cast<uint8_t*>(stereo),
                              sizeof(*stereo)) < 0) {
    av_free(stereo);
    return fail(path.string(), "cannot attach the stereo metadata");
  }
  if (s.equirect) {
    std::size_t size = 0;
    AVSphericalMapping* sphere = av_spherical_alloc(&size);
    if (!sphere) return fail(path.string(), "out of memory");
    sphere->projection = AV_SPHERICAL_EQUIRECTANGULAR;
    sphere->bound_top = s.bound_top;
    sphere->bound_bottom = s.bound_bottom;
    if (av_stream_add_side_data(av->stream, AV_PKT_DATA_SPHERICAL,
                                reinterpret_cast<uint8_t*>(sphere), size) < 0) {
      av_free(sphere);
      return fail(path.string(), "cannot attach the spherical metadata");
    }
  }
  set_tags_of(&av->fmt->metadata, s.tags);

  err = avio_open(&av->fmt->pb, path.c_str(), AVIO_FLAG_WRITE);
  if (err < 0) return fail(path.string(), "cannot write: " + av_error(err));
  AVDictionary* mux = nullptr;
  av_dict_set(&mux, "movflags", s.faststart ? "use_metadata_tags+faststart" : "use_metadata_tags",
              0);
  err = avformat_write_header(av->fmt, &mux);
  av_dict_free(&mux);
  if (err < 0) return fail(path.string(), "cannot write the header: " + av_error(err));

  av->frame = av_frame_alloc();
  av->packet = av_packet_alloc();
  if (!av->frame || !av->packet) return fail(path.string(), "out of memory");
  av->frame->format = enc->pix_fmt;
  av->frame->width = enc->width;
  av->frame->height = enc->height;
  av->frame->color_range = enc->color_range;
  av->frame->colorspace = enc->colorspace;
  av->frame->color_primaries = enc->color_primaries;
  av->frame->color_trc = enc->color_trc;
  err = av_frame_get_buffer(av->frame, 0);
  if (err < 0) return fail(path.string(), "out of memory: " + av_error(err));
  return std::unique_ptr<VideoWriter>(new VideoWriter(path, std::move(av)));
}

Result<void> VideoWriter::write(const cv::Mat& image, std::int64_t pts, std::int64_t duration) {
  Av& av = *av_;
  if (av.closed) return fail(path_.string(), "written after its close");
  if (image.cols != av.enc->width || image.rows != av.enc->height) {
    return fail(path_.string(), fmt::format("a frame of {} x {} in a video of {} x {}", image.cols,
                                            image.rows, av.enc->width, av.enc->height));
  }
  const AVPixelFormat src = source_format(image.type());
  if (src == AV_PIX_FMT_NONE)
    return fail(path_.string(), "frames must be 8- or 16-bit, grey or BGR");
  if (!av.sws || av.sws_type != image.type()) {
    if (av.sws) sws_freeContext(av.sws);
    av.sws = sws_getContext(image.cols, image.rows, src, av.enc->width, av.enc->height,
                            av.enc->pix_fmt, SWS_BICUBIC | SWS_ACCURATE_RND | SWS_FULL_CHR_H_INT,
                            nullptr, nullptr, nullptr);
    if (!av.sws) return fail(path_.string(), "no conversion to the codec's pixel format");
    // Full-range source (RGB, or grey as full-range luma) into BT.709 limited range.
    const int* bt709 = sws_getCoefficients(SWS_CS_ITU709);
    sws_setColorspaceDetails(av.sws, bt709, 1, bt709, 0, 0, 1 << 16, 1 << 16);
    av.sws_type = image.type();
  }
  int err = av_frame_make_writable(av.frame);
  if (err < 0) return fail(path_.string(), av_error(err));
  const cv::Mat packed = image.isContinuous() ? image : image.clone();
  const std::uint8_t* planes[1] = {packed.data};
  const int strides[1] = {static_cast<int>(packed.step[0])};
  sws_scale(av.sws, planes, strides, 0, packed.rows, av.frame->data, av.frame->linesize);
  av.frame->pts = pts;
  av.durations[pts] = duration;
  err = avcodec_send_frame(av.enc, av.frame);
  if (err < 0) return fail(path_.string(), "the encoder refused a frame: " + av_error(err));
  ++frames_;
  return drain();
}

Result<void> VideoWriter::drain() {
  Av& av = *av_;
  for (;;) {
    const int err = avcodec_receive_packet(av.enc, av.packet);
    if (err == AVERROR(EAGAIN) || err == AVERROR_EOF) return {};
    if (err < 0) return fail(path_.string(), "the encoder failed: " + av_error(err));
    const auto d = av.durations.find(av.packet->pts);
    if (d != av.durations.end()) {
      av.packet->duration = d->second;
      av.durations.erase(av.durations.begin(), std::next(d));
    }
    av.packet->stream_index = av.stream->index;
    av_packet_rescale_ts(av.packet, av.enc->time_base, av.stream->time_base);
    const int w = av_interleaved_write_frame(av.fmt, av.packet);
    if (w < 0) return fail(path_.string(), "cannot write: " + av_error(w));
  }
}

void VideoWriter::set_tags(const VideoTags& tags) {
  set_tags_of(&av_->fmt->metadata, tags);
}

Result<void> VideoWriter::close() {
  Av& av = *av_;
  if (av.closed) return {};
  av.closed = true;
  int err = avcodec_send_frame(av.enc, nullptr);
  if (err < 0) return fail(path_.string(), "the encoder failed: " + av_error(err));
  auto drained = drain();
  if (!drained) return drained;
  err = av_write_trailer(av.fmt);
  if (err < 0) return fail(path_.string(), "cannot write the index: " + av_error(err));
  err = avio_closep(&av.fmt->pb);
  if (err < 0) return fail(path_.string(), "cannot close: " + av_error(err));
  return {};
}

Result<VideoFileInfo> probe_video(const fs::path& path) {
  Input in;
  if (auto opened = open_input(path, in); !opened) return tl::unexpected(opened.error());
  const AVStream* st = in.fmt->streams[in.stream];
  const AVCodecParameters* par = st->codecpar;
  VideoFileInfo info;
  info.format = in.fmt->iformat->name;
  info.codec = avcodec_get_name(par->codec_id);
  const char* pix = av_get_pix_fmt_name(static_cast<AVPixelFormat>(par->format));
  info.pixel_format = pix ? pix : "unknown";
  info.width = par->width;
  info.height = par->height;
  const char* range = av_color_range_name(par->color_range);
  info.color_range = range ? range : "unknown";
  const char* space = av_color_space_name(par->color_space);
  info.color_space = space ? space : "unknown";
  info.time_base_den = st->time_base.num == 1 ? st->time_base.den : 0;
  info.extradata_hex = hex(par->extradata, par->extradata_size);
  std::size_t size = 0;
  if (const auto* sd = av_stream_get_side_data(st, AV_PKT_DATA_STEREO3D, &size);
      sd && size >= sizeof(AVStereo3D)) {
    const auto* stereo = reinterpret_cast<const AVStereo3D*>(sd);
    info.stereo = stereo->type == AV_STEREO3D_TOPBOTTOM
                      ? std::string("top-bottom")
                      : std::string(av_stereo3d_type_name(stereo->type));
  }
  if (const auto* sd = av_stream_get_side_data(st, AV_PKT_DATA_SPHERICAL, &size);
      sd && size >= sizeof(AVSphericalMapping)) {
    const auto* sphere = reinterpret_cast<const AVSphericalMapping*>(sd);
    info.projection = av_spherical_projection_name(sphere->projection);
    info.bound_top = sphere->bound_top;
    info.bound_bottom = sphere->bound_bottom;
    info.bound_left = sphere->bound_left;
    info.bound_right = sphere->bound_right;
  }
  const AVDictionaryEntry* e = nullptr;
  while ((e = av_dict_get(in.fmt->metadata, "", e, AV_DICT_IGNORE_SUFFIX)) != nullptr)
    info.metadata[e->key] = e->value;
  info.tags = tags_of(info.metadata);
  AVPacket* packet = av_packet_alloc();
  while (av_read_frame(in.fmt, packet) >= 0) {
    if (packet->stream_index == in.stream) {
      ++info.frames;
      info.pts.push_back(packet->pts);
    }
    av_packet_unref(packet);
  }
  av_packet_free(&packet);
  if (in.fmt->duration != AV_NOPTS_VALUE)
    info.duration_s = static_cast<double>(in.fmt->duration) / AV_TIME_BASE;
  return info;
}

Result<std::vector<cv::Mat>> decode_video_bgr(const fs::path& path) {
  Input in;
  if (auto opened = open_input(path, in); !opened) return tl::unexpected(opened.error());
  const AVCodecParameters* par = in.fmt->streams[in.stream]->codecpar;
  const AVCodec* codec = avcodec_find_decoder(par->codec_id);
  if (!codec) return fail(path.string(), "this FFmpeg has no decoder for it");
  AVCodecContext* dec = avcodec_alloc_context3(codec);
  AVFrame* frame = av_frame_alloc();
  AVPacket* packet = av_packet_alloc();
  SwsContext* sws = nullptr;
  std::vector<cv::Mat> frames;
  std::optional<Error> error;
  const auto receive = [&] {
    while (avcodec_receive_frame(dec, frame) >= 0) {
      sws = sws_getCachedContext(
          sws, frame->width, frame->height, static_cast<AVPixelFormat>(frame->format), frame->width,
          frame->height, AV_PIX_FMT_BGR24, SWS_BICUBIC | SWS_ACCURATE_RND | SWS_FULL_CHR_H_INT,
          nullptr, nullptr, nullptr);
      const int* bt709 = sws_getCoefficients(SWS_CS_ITU709);
      sws_setColorspaceDetails(sws, bt709, frame->color_range == AVCOL_RANGE_JPEG ? 1 : 0, bt709, 1,
                               0, 1 << 16, 1 << 16);
      cv::Mat bgr(frame->height, frame->width, CV_8UC3);
      std::uint8_t* planes[1] = {bgr.data};
      const int strides[1] = {static_cast<int>(bgr.step[0])};
      sws_scale(sws, frame->data, frame->linesize, 0, frame->height, planes, strides);
      frames.push_back(bgr);
    }
  };
  if (avcodec_parameters_to_context(dec, par) < 0 || avcodec_open2(dec, codec, nullptr) < 0) {
    error = Error{path.string(), "the decoder does not open"};
  } else {
    while (av_read_frame(in.fmt, packet) >= 0) {
      if (packet->stream_index == in.stream && avcodec_send_packet(dec, packet) >= 0) receive();
      av_packet_unref(packet);
    }
    avcodec_send_packet(dec, nullptr);
    receive();
  }
  if (sws) sws_freeContext(sws);
  av_packet_free(&packet);
  av_frame_free(&frame);
  avcodec_free_context(&dec);
  if (error) return tl::unexpected(*error);
  return frames;
}

Result<MergeResult> merge_videos(const std::vector<fs::path>& parts, const fs::path& out,
                                 bool faststart) {
  if (parts.empty()) return fail("video merge", "no parts to join");
  std::vector<VideoFileInfo> infos;
  for (const fs::path& p : parts) {
    auto info = probe_video(p);
    if (!info) return tl::unexpected(info.error());
    if (!info->tags) {
      return fail(p.string(),
                  "has no omnicap tags (omnicap.take_id, .first_set, ...): not a "
                  "part of an omnicap render");
    }
    if (info->frames != info->tags->sets) {
      return fail(p.string(), fmt::format("holds {} frames where its tags say {} sets: an "
                                          "incomplete part",
                                          info->frames, info->tags->sets));
    }
    if (!infos.empty()) {
      const VideoFileInfo& a = infos.front();
      const VideoFileInfo& prev = infos.back();
      const VideoFileInfo& b = *info;
      const auto refuse = [&](const std::string& what, const std::string& mine,
                              const std::string& theirs) {
        return fail(p.string(), fmt::format("{} {} does not fit {}'s {}", what, mine,
                                            parts.front().string(), theirs));
      };
      if (b.codec != a.codec) return refuse("codec", b.codec, a.codec);
      if (b.width != a.width || b.height != a.height) {
        return refuse("frame size", fmt::format("{}x{}", b.width, b.height),
                      fmt::format("{}x{}", a.width, a.height));
      }
      if (b.pixel_format != a.pixel_format)
        return refuse("pixel format", b.pixel_format, a.pixel_format);
      if (b.time_base_den != a.time_base_den) {
        return refuse("time base", fmt::format("1/{}", b.time_base_den),
                      fmt::format("1/{}", a.time_base_den));
      }
      if (b.extradata_hex != a.extradata_hex)
        return fail(p.string(), fmt::format("was encoded with other codec settings than {} (its "
                                            "codec configuration differs)",
                                            parts.front().string()));
      if (b.tags->projection != a.tags->projection)
        return refuse("projection", b.tags->projection, a.tags->projection);
      if (b.bound_top != a.bound_top || b.bound_bottom != a.bound_bottom)
        return fail(p.string(), "is cropped otherwise than " + parts.front().string());
      if (b.tags->take_id != a.tags->take_id)
        return refuse("take", b.tags->take_id, a.tags->take_id);
      const std::uint64_t next = prev.tags->first_set + prev.tags->sets;
      if (b.tags->first_set != next) {
        const std::string why =
            b.tags->first_set > next
                ? fmt::format("sets {}..{} are missing between them", next, b.tags->first_set - 1)
                : fmt::format("they overlap from set {}", b.tags->first_set);
        return fail(
            p.string(),
            fmt::format("starts at set {}, but the part before it ({}) ends at set {}: {}",
                        b.tags->first_set, parts[infos.size() - 1].string(), next - 1, why));
      }
    }
    infos.push_back(std::move(*info));
  }
  const VideoFileInfo& first = infos.front();
  const VideoCodec codec = first.codec == "prores" ? VideoCodec::prores : VideoCodec::h264;
  auto muxer = muxer_for(out, codec);
  if (!muxer) return tl::unexpected(muxer.error());
  const fs::path temp = out.parent_path() / fmt::format(".{}.{}.partial{}", out.filename().string(),
                                                        ::getpid(), out.extension().string());
  MergeResult result;
  result.parts = parts.size();
  result.tags = *first.tags;
  result.tags.sets = 0;
  for (const auto& i : infos) result.tags.sets += i.tags->sets;

  AVFormatContext* o = nullptr;
  const auto cleanup = [&] {
    if (o) {
      if (o->pb) avio_closep(&o->pb);
      avformat_free_context(o);
      o = nullptr;
    }
  };
  const auto failed = [&](const std::string& where, const std::string& why) -> Result<MergeResult> {
    cleanup();
    std::error_code ignored;
    fs::remove(temp, ignored);
    return fail(where, why);
  };
  int err = avformat_alloc_output_context2(&o, nullptr, *muxer, temp.c_str());
  if (err < 0 || !o) return failed(out.string(), "cannot start the file: " + av_error(err));
  o->strict_std_compliance = FF_COMPLIANCE_UNOFFICIAL;
  AVStream* os = avformat_new_stream(o, nullptr);
  std::int64_t last_dts = AV_NOPTS_VALUE;
  for (std::size_t k = 0; k < parts.size(); ++k) {
    Input in;
    if (auto opened = open_input(parts[k], in); !opened)
      return failed(opened.error().where, opened.error().reason);
    AVStream* is = in.fmt->streams[in.stream];
    if (k == 0) {
      // The tag too (hvc1, apch): the parts are MP4/MOV like the joined file.
      avcodec_parameters_copy(os->codecpar, is->codecpar);
      os->time_base = is->time_base;
      os->avg_frame_rate = is->avg_frame_rate;
      for (const auto type : {AV_PKT_DATA_STEREO3D, AV_PKT_DATA_SPHERICAL}) {
        std::size_t size = 0;
        const std::uint8_t* sd = av_stream_get_side_data(is, type, &size);
        if (!sd) continue;
        std::uint8_t* copy = av_stream_new_side_data(os, type, size);
        if (!copy) return failed(out.string(), "out of memory");
        std::memcpy(copy, sd, size);
      }
      set_tags_of(&o->metadata, result.tags);
      err = avio_open(&o->pb, temp.c_str(), AVIO_FLAG_WRITE);
      if (err < 0) return failed(out.string(), "cannot write: " + av_error(err));
      AVDictionary* mux = nullptr;
      av_dict_set(&mux, "movflags", faststart ? "use_metadata_tags+faststart" : "use_metadata_tags",
                  0);
      err = avformat_write_header(o, &mux);
      av_dict_free(&mux);
      if (err < 0) return failed(out.string(), "cannot write the header: " + av_error(err));
    }
    // Each part starts at 0 in its file; on the take's time line it starts at start_ticks.
    const std::int64_t offset = av_rescale_q(infos[k].tags->start_ticks - first.tags->start_ticks,
                                             kTimeBase, is->time_base);
    AVPacket* packet = av_packet_alloc();
    std::optional<Error> error;
    while (!error && av_read_frame(in.fmt, packet) >= 0) {
      if (packet->stream_index == in.stream) {
        if (packet->pts != AV_NOPTS_VALUE) packet->pts += offset;
        if (packet->dts != AV_NOPTS_VALUE) packet->dts += offset;
        av_packet_rescale_ts(packet, is->time_base, os->time_base);
        if (last_dts != AV_NOPTS_VALUE && packet->dts <= last_dts) {
          error = Error{parts[k].string(),
                        "its frames start before the part before it ends (its "
                        "start_ticks tag is wrong)"};
        } else {
          last_dts = packet->dts;
          packet->stream_index = 0;
          packet->pos = -1;
          ++result.frames;
          if (const int w = av_interleaved_write_frame(o, packet); w < 0)
            error = Error{out.string(), "cannot write: " + av_error(w)};
        }
      }
      av_packet_unref(packet);
    }
    av_packet_free(&packet);
    if (error) return failed(error->where, error->reason);
  }
  err = av_write_trailer(o);
  if (err < 0) return failed(out.string(), "cannot write the index: " + av_error(err));
  err = avio_closep(&o->pb);
  if (err < 0) return failed(out.string(), "cannot close: " + av_error(err));
  cleanup();
  std::error_code ec;
  fs::rename(temp, out, ec);
  if (ec) return failed(out.string(), "cannot rename the joined file into place: " + ec.message());
  return result;
}

}  // namespace omnicap::render
