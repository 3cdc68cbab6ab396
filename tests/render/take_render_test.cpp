// omnicap render --take and omnicap video, run as a user runs them on short takes that `omnicap
// record` films of a small sim rig (issue 25): the video decoded back with libavcodec (every
// frame, its time, its stereo and spherical metadata, and the same image as the render of its
// own set), 16-bit image sequences, colour takes, a lost set, a render killed and resumed, one
// stopped with SIGINT, shards joined, and bad input refused with nothing under the final name.
// With temporal reuse (issue 31): a still take through sensor noise flickers less than its
// noise, and image shards that start between key sets are each image of one run, byte for byte.

#include <algorithm>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "omnicap/config/rig.h"
#include "omnicap/pipeline/equirect.h"
#include "omnicap/record/mcap_reader.h"
#include "omnicap/record/take.h"
#include "omnicap/render/take_render.h"
#include "omnicap/render/video.h"
#include "support/cli.h"
#include "support/image_quality.h"
#include "support/small_rig.h"

namespace omnicap::test {
namespace {

using ::testing::HasSubstr;
namespace fs = std::filesystem;
using json = nlohmann::json;

constexpr int kCameras = 8;
constexpr int kSize = 128;

std::vector<char> bytes_of(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

/// PSNR of two 8-bit images of one size (any channels), in dB; 99 when equal.
double psnr(const cv::Mat& a, const cv::Mat& b) {
  const double mse = cv::norm(a, b, cv::NORM_L2SQR) / static_cast<double>(a.total() * a.channels());
  return mse == 0 ? 99 : 10 * std::log10(255.0 * 255.0 / mse);
}

/// The recorded sets of a take: (sequence, rig time) in order.
std::vector<std::pair<std::uint64_t, std::uint64_t>> recorded_sets(const fs::path& take) {
  std::vector<std::pair<std::uint64_t, std::uint64_t>> sets;
  record::SetWalk walk;
  walk.on_set = [&](const record::TakeSetNote& n) {
    sets.emplace_back(n.sequence, n.log_time);
    return true;
  };
  EXPECT_TRUE(record::walk_sets(take, walk));
  return sets;
}

/// Files of a render's finished video parts, in its state folder.
std::size_t finished_parts(const fs::path& out) {
  std::size_t n = 0;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(out / ".render-state", ec)) {
    const std::string name = e.path().filename().string();
    if (name.rfind("part-", 0) == 0 && name.find(".short") == std::string::npos) ++n;
  }
  return n;
}

/// One rig and a few takes, filmed once for the suite (recording runs in real time).
class TakeRender : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = std::make_unique<TempDir>("omnicap-take-render");
    // 110 degrees: the ring has stereo coverage (as in tools/render_cli_test.cpp).
    ASSERT_TRUE(config::save_rig_file(small_rig(kCameras, kSize, 110), rig_path()));
    record("grey", {"--pixel-format", "Mono8"});
  }
  static void TearDownTestSuite() { dir_.reset(); }

  static fs::path rig_path() { return dir_->path() / "rig.yaml"; }
  /// A sim setup of a still (the scene's first instant) through the sensor's noise.
  static fs::path noisy_sim() {
    fs::path p = dir_->path() / "noisy-sim.yaml";
    if (!fs::exists(p)) std::ofstream(p) << "sim:\n  noise: { variants: 8, seed: 3 }\n";
    return p;
  }
  static fs::path take(const std::string& name) { return dir_->path() / ("take-" + name); }

  /// `omnicap record` of 1.2 s at 10 fps into take(name), once.
  static void record(const std::string& name, const std::vector<std::string>& extra) {
    if (fs::exists(take(name))) return;
    std::vector<std::string> args = {"record", "--rig", rig_path().string(),
                                     "--fps",  "10",    "--seconds",
                                     "1.2",    "--out", take(name).string()};
    args.insert(args.end(), extra.begin(), extra.end());
    const auto r = omnicap(args);
    ASSERT_EQ(r.exit_code, 0) << r.err;
  }

  /// omnicap render --take of `take_dir` into `out` with `extra` (preview quality unless it
  /// names another).
  static ProcessResult render(const fs::path& take_dir, const fs::path& out,
                              const std::vector<std::string>& extra = {}, SignalAfter send = {}) {
    std::vector<std::string> args = {"render", "--take", take_dir.string(), "--out", out.string()};
    if (std::find(extra.begin(), extra.end(), "--quality") == extra.end())
      args.insert(args.end(), {"--quality", "preview"});
    args.insert(args.end(), extra.begin(), extra.end());
    return omnicap(args, std::move(send));
  }

  static inline std::unique_ptr<TempDir> dir_;
};

TEST_F(TakeRender, VideoHoldsEveryFrameAtItsSetTimeWithTheMetadataAndEachSetsOwnImage) {
  TempDir dir("omnicap-take-video");
  const fs::path video = dir.path() / "take.mp4";
  const auto r = render(take("grey"), dir.path() / "out",
                        {"--video", video.string(), "--crf", "0", "--crop", "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json info = json::parse(r.out);
  EXPECT_EQ(info, read_json(dir.path() / "out" / "render.json"));
  const auto sets = recorded_sets(take("grey"));
  ASSERT_GE(sets.size(), 8u);
  const std::uint64_t n = sets.back().first - sets.front().first + 1;
  EXPECT_EQ(info["sets"]["take_sets"], n);
  EXPECT_EQ(info["sets_rendered"], sets.size());
  EXPECT_EQ(info["sets_repeated"], n - sets.size());
  EXPECT_EQ(info["complete"], true);
  EXPECT_EQ(info["projection"], "equirect");

  // The layout render.json states is geometry.md's for the renderer's ideal camera.
  const config::Rig rig = small_rig(kCameras, kSize, 110);
  const SliceSize slice = slice_size(rig.ideal);
  const auto equirect = pipeline::EquirectProjection::create(rig.ideal, slice, 0, true);
  ASSERT_TRUE(equirect);
  const pipeline::EquirectLayout& layout = equirect->layout();
  EXPECT_EQ(info["width"], layout.width);
  EXPECT_EQ(info["height"], layout.output.count);
  EXPECT_EQ(info["equirect"]["rows_with_content"]["first"], layout.content.first);
  EXPECT_EQ(info["equirect"]["rows_with_content"]["count"], layout.content.count);
  EXPECT_TRUE(layout.cropped());

  // Read back by libavformat: size, colour tags, one frame per set index at its set's time.
  const auto v = render::probe_video(video);
  ASSERT_TRUE(v) << v.error().message();
  EXPECT_EQ(v->codec, "h264");
  EXPECT_EQ(v->pixel_format, "yuv420p");
  EXPECT_EQ(v->width, layout.width);
  EXPECT_EQ(v->height, 2 * layout.output.count);
  EXPECT_EQ(v->color_range, "tv");
  EXPECT_EQ(v->color_space, "bt709");
  EXPECT_EQ(v->time_base_den, render::kVideoTicksPerSecond);
  ASSERT_EQ(v->frames, n);
  for (const auto& [sequence, time] : sets) {
    const std::size_t i = sequence - sets.front().first;
    const double seconds = static_cast<double>(time - sets.front().second) / 1e9;
    EXPECT_EQ(v->pts[i], std::llround(seconds * render::kVideoTicksPerSecond)) << "set " << i;
  }
  ASSERT_TRUE(v->stereo);
  EXPECT_EQ(*v->stereo, "top-bottom");
  ASSERT_TRUE(v->projection);
  EXPECT_EQ(*v->projection, "tiled equirectangular") << "equirectangular with bounds";
  EXPECT_EQ(v->bound_top, layout.bound_top());
  EXPECT_EQ(v->bound_bottom, layout.bound_bottom());
  EXPECT_GT(v->bound_top, 0u);
  ASSERT_TRUE(v->tags);
  EXPECT_EQ(v->tags->first_set, 0u);
  EXPECT_EQ(v->tags->sets, n);

  // Frame i is the render of set i on its own (render --frames of the exported set).
  const auto frames = render::decode_video_bgr(video);
  ASSERT_TRUE(frames) << frames.error().message();
  ASSERT_EQ(frames->size(), n);
  for (const std::size_t i : {std::size_t{0}, sets.size() / 2, sets.size() - 1}) {
    const std::uint64_t sequence = sets[i].first;
    const std::size_t index = sequence - sets.front().first;
    const fs::path set_dir = dir.path() / fmt::format("set{}", i);
    ASSERT_EQ(omnicap({"take", "export", take("grey").string(), "--set", std::to_string(sequence),
                       "--out", set_dir.string()})
                  .exit_code,
              0);
    const fs::path one = dir.path() / fmt::format("one{}", i);
    const auto single =
        omnicap({"render", "--frames", set_dir.string(), "--rig", rig_path().string(), "--out",
                 one.string(), "--quality", "preview", "--projection", "equirect", "--crop"});
    ASSERT_EQ(single.exit_code, 0) << single.err;
    const cv::Mat expected = cv::imread((one / "stereo_tb.png").string(), cv::IMREAD_GRAYSCALE);
    cv::Mat decoded;
    cv::cvtColor((*frames)[index], decoded, cv::COLOR_BGR2GRAY);
    ASSERT_EQ(decoded.size(), expected.size());
    EXPECT_GE(psnr(decoded, expected), 40.0) << "set index " << index;
  }
}

TEST_F(TakeRender, TheVideoMayGoIntoTheOutputFolderThatTheRenderCreates) {
  TempDir dir("omnicap-take-into-out");
  const fs::path out = dir.path() / "new" / "out";
  const auto r =
      render(take("grey"), out, {"--video", (out / "take.mp4").string(), "--sets", "0:2"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto v = render::probe_video(out / "take.mp4");
  ASSERT_TRUE(v) << v.error().message();
  EXPECT_EQ(v->frames, 2u);
}

TEST_F(TakeRender, ATakeWithSegmentsOnAnotherDiskRendersWholeOnlyWithItsShardFolder) {
  TempDir dir("omnicap-take-sharded");
  const fs::path disk2 = dir.path() / "disk2";
  fs::create_directories(disk2);
  const fs::path sharded = dir.path() / "take";
  const auto recorded =
      omnicap({"record", "--rig", rig_path().string(), "--fps", "10", "--seconds", "1.2",
               "--split-seconds", "0.3", "--out", sharded.string(), "--shard", disk2.string()});
  ASSERT_EQ(recorded.exit_code, 0) << recorded.err;
  const fs::path shard = disk2 / "take";
  ASSERT_TRUE(fs::exists(shard / "take.json")) << "the recorder wrote no segment to the shard";
  // With the shard folder, every recorded set renders from its own frames.
  const auto whole =
      render(sharded, dir.path() / "whole", {"--take-shard", shard.string(), "--json"});
  ASSERT_EQ(whole.exit_code, 0) << whole.err;
  const json info = json::parse(whole.out);
  EXPECT_EQ(info["sets_repeated"], 0) << info;
  // Without it, the sets on the other disk are missing: repeated and counted, never invented.
  const auto alone = render(sharded, dir.path() / "alone", {"--json"});
  ASSERT_EQ(alone.exit_code, 0) << alone.err;
  const json without = json::parse(alone.out);
  EXPECT_GT(without["sets_repeated"].get<int>(), 0) << without;
  EXPECT_THAT(alone.err, HasSubstr("recorded on another disk (" + shard.string() +
                                   "): give that folder with --take-shard"));
  EXPECT_EQ(without["sets_rendered"].get<int>() + without["sets_repeated"].get<int>(),
            info["sets_rendered"].get<int>());
}

TEST_F(TakeRender, SixteenBitTakesGiveASixteenBitImageSequenceNamedBySetIndex) {
  record("mono16", {"--pixel-format", "Mono16"});
  TempDir dir("omnicap-take-png");
  const fs::path out = dir.path() / "out";
  const auto r = render(take("mono16"), out, {"--projection", "cylindrical", "--sets", "2:5"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  for (int i = 2; i < 5; ++i) {
    const cv::Mat image =
        cv::imread((out / fmt::format("stereo_tb_{:06d}.png", i)).string(), cv::IMREAD_UNCHANGED);
    ASSERT_FALSE(image.empty()) << i;
    EXPECT_EQ(image.depth(), CV_16U);
    const SliceSize slice = slice_size(small_rig(kCameras, kSize, 110).ideal);
    EXPECT_EQ(image.cols, slice.width);
    EXPECT_EQ(image.rows, 2 * slice.height);
  }
  EXPECT_FALSE(fs::exists(out / "stereo_tb_000001.png"));
  EXPECT_FALSE(fs::exists(out / "stereo_tb_000005.png"));
  const json info = read_json(out / "render.json");
  EXPECT_EQ(info["output"]["bits"], 16);
  EXPECT_EQ(info["sets"]["first"], 2);
  EXPECT_EQ(info["sets"]["end"], 5);
}

TEST_F(TakeRender, RgbAndBayerTakesRenderToColourVideo) {
  record("rgb", {"--pixel-format", "RGB8"});
  record("bayer", {"--pixel-format", "BayerRG8"});
  for (const std::string name : {"rgb", "bayer"}) {
    TempDir dir("omnicap-take-colour");
    const fs::path video = dir.path() / "colour.mp4";
    const auto r =
        render(take(name), dir.path() / "out", {"--video", video.string(), "--sets", "0:2"});
    ASSERT_EQ(r.exit_code, 0) << name << ": " << r.err;
    const auto frames = render::decode_video_bgr(video);
    ASSERT_TRUE(frames) << frames.error().message();
    ASSERT_EQ(frames->size(), 2u);
    // The indoor scene's red and yellow checker, blue stripes: far from grey where there is image.
    std::vector<cv::Mat> bgr;
    cv::split((*frames)[0], bgr);
    cv::Mat rb;
    cv::absdiff(bgr[2], bgr[0], rb);
    EXPECT_GT(cv::mean(rb)[0], 4.0) << name << ": the video is colour";
  }
}

TEST_F(TakeRender, EveryCodecWritesAFileThatDecodesWithItsPixelFormatAndMetadata) {
  struct Case {
    std::string file, codec, pixel_format;
    bool spherical;  // libavformat writes st3d/sv3d in MP4 only
  };
  for (const Case& c :
       {Case{"h.mp4", "h264", "yuv420p", true}, Case{"x.mp4", "hevc", "yuv420p", true},
        Case{"p.mov", "prores", "yuv422p10le", false}}) {
    TempDir dir("omnicap-take-codec");
    const fs::path video = dir.path() / c.file;
    std::vector<std::string> args = {"--video", video.string(), "--sets", "0:2", "--scale", "0.5"};
    if (c.codec == "hevc") args.insert(args.end(), {"--codec", "hevc"});
    const auto r = render(take("grey"), dir.path() / "out", args);
    ASSERT_EQ(r.exit_code, 0) << c.codec << ": " << r.err;
    const auto v = render::probe_video(video);
    ASSERT_TRUE(v) << c.codec;
    EXPECT_EQ(v->codec, c.codec);
    EXPECT_EQ(v->pixel_format, c.pixel_format);
    EXPECT_EQ(v->frames, 2u);
    EXPECT_EQ(v->color_space, "bt709") << c.codec;
    EXPECT_EQ(v->stereo.has_value(), c.spherical) << c.codec;
    EXPECT_EQ(v->projection.has_value(), c.spherical) << c.codec;
    if (c.spherical) {
      EXPECT_EQ(*v->projection, "equirectangular") << "uncropped: no bounds";
    }
    EXPECT_TRUE(v->tags) << c.codec << ": the omnicap tags in either container";
    const auto frames = render::decode_video_bgr(video);
    ASSERT_TRUE(frames) << c.codec;
    EXPECT_EQ(frames->size(), 2u) << c.codec;
    const json info = read_json(dir.path() / "out" / "render.json");
    EXPECT_EQ(info["output"]["spherical_metadata"], c.spherical);
  }
}

TEST_F(TakeRender, ASetLostInTheTakeRepeatsTheFrameBeforeItAndKeepsTheTimeLine) {
  // A copy of the take with one chunk in the middle damaged: its sets are gone from the files.
  TempDir dir("omnicap-take-lost");
  const fs::path damaged = dir.path() / "take";
  fs::copy(take("grey"), damaged, fs::copy_options::recursive);
  const fs::path segment = damaged / "seg-00000.mcap";
  {
    auto src = record::FileSource::open(segment);
    ASSERT_TRUE(src);
    const record::FileScan scan = record::scan(**src);
    ASSERT_GE(scan.chunks.size(), 4u);
    const record::ScannedChunk& chunk = scan.chunks[scan.chunks.size() / 2];
    std::fstream f(segment, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(static_cast<std::streamoff>(chunk.offset + chunk.length / 2));
    f.put('\x5a');
  }
  const auto all = recorded_sets(take("grey"));
  const auto left = recorded_sets(damaged);
  ASSERT_LT(left.size(), all.size()) << "the damage took sets away";
  const fs::path video = dir.path() / "lost.mp4";
  const auto r =
      render(damaged, dir.path() / "out", {"--video", video.string(), "--json", "--crf", "0"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json info = json::parse(r.out);
  const std::uint64_t n = all.back().first - all.front().first + 1;
  EXPECT_EQ(info["sets_repeated"], all.size() - left.size());
  EXPECT_EQ(info["sets_rendered"], left.size());
  std::vector<std::uint64_t> lost;
  for (const auto& set : all) {
    const std::uint64_t sequence = set.first;  // a copy: clang captures no structured binding
    if (std::none_of(left.begin(), left.end(), [&](const auto& s) { return s.first == sequence; }))
      lost.push_back(sequence - all.front().first);
  }
  ASSERT_EQ(info["repeats"].size(), lost.size());
  for (std::size_t k = 0; k < lost.size(); ++k) {
    EXPECT_EQ(info["repeats"][k]["set"], lost[k]);
    EXPECT_EQ(info["repeats"][k]["reason"], "lost in the take");
  }
  const auto v = render::probe_video(video);
  ASSERT_TRUE(v);
  ASSERT_EQ(v->frames, n) << "one frame per set index: the time line does not shift";
  const auto frames = render::decode_video_bgr(video);
  ASSERT_TRUE(frames);
  for (const std::uint64_t i : lost) {
    ASSERT_GT(i, 0u);
    EXPECT_EQ(cv::norm((*frames)[i], (*frames)[i - 1], cv::NORM_INF), 0)
        << "set " << i << " repeats";
    // Its time: the set before it plus the nominal period (10 fps: 9000 ticks).
    EXPECT_EQ(v->pts[i] - v->pts[i - 1], 9000) << "set " << i;
  }
}

TEST_F(TakeRender, AKilledRenderStartedAgainEndsWithTheSameVideoAsOneRun) {
  TempDir dir("omnicap-take-resume");
  const std::vector<std::string> opts = {"--segment-sets", "3",       "--quality",
                                         "balanced",       "--scale", "1"};
  const fs::path whole = dir.path() / "whole.mp4";
  auto args = opts;
  args.insert(args.end(), {"--video", whole.string()});
  ASSERT_EQ(render(take("grey"), dir.path() / "one", args).exit_code, 0);

  const fs::path out = dir.path() / "killed";
  const fs::path resumed = dir.path() / "resumed.mp4";
  args = opts;
  args.insert(args.end(), {"--video", resumed.string()});
  const auto killed =
      render(take("grey"), out, args,
             SignalAfter{SIGKILL, 120000, false, [&] { return finished_parts(out) >= 1; }});
  ASSERT_EQ(killed.exit_code, 128 + SIGKILL) << "killed mid-render: " << killed.err;
  EXPECT_FALSE(fs::exists(resumed)) << "nothing under the final name";
  const auto again = render(take("grey"), out, args);
  ASSERT_EQ(again.exit_code, 0) << again.err;
  const json info = read_json(out / "render.json");
  EXPECT_GE(info["sets_done_before"].get<int>(), 3) << "the finished part was not redone";
  EXPECT_EQ(info["complete"], true);
  const auto a = render::decode_video_bgr(whole);
  const auto b = render::decode_video_bgr(resumed);
  ASSERT_TRUE(a && b);
  ASSERT_EQ(a->size(), b->size());
  for (std::size_t i = 0; i < a->size(); ++i)
    EXPECT_EQ(cv::norm((*a)[i], (*b)[i], cv::NORM_INF), 0) << "frame " << i;
  EXPECT_EQ(bytes_of(whole), bytes_of(resumed)) << "the same file, byte for byte";

  // Once complete, the same command has nothing to do.
  const auto done = render(take("grey"), out, args);
  ASSERT_EQ(done.exit_code, 0) << done.err;
  EXPECT_THAT(done.err, HasSubstr("nothing to do"));
}

TEST_F(TakeRender, SigintStopsCleanlyWithAPlayableFileAndTheSameCommandFinishesIt) {
  TempDir dir("omnicap-take-sigint");
  const fs::path out = dir.path() / "out";
  const fs::path video = dir.path() / "take.mp4";
  const std::vector<std::string> args = {"--segment-sets", "3",       "--quality",
                                         "balanced",       "--video", video.string()};
  const auto stopped =
      render(take("grey"), out, args,
             SignalAfter{SIGINT, 120000, false, [&] { return finished_parts(out) >= 1; }});
  ASSERT_EQ(stopped.exit_code, 128 + SIGINT) << stopped.err;
  EXPECT_THAT(stopped.err, HasSubstr("the same command continues"));
  const json info = read_json(out / "render.json");
  EXPECT_EQ(info["interrupted"], true);
  EXPECT_EQ(info["complete"], false);
  const auto partial = render::probe_video(video);
  ASSERT_TRUE(partial) << "playable: " << partial.error().message();
  EXPECT_GE(partial->frames, 3u);
  EXPECT_EQ(partial->frames, info["frames"].get<std::uint64_t>());
  const auto sets = recorded_sets(take("grey"));
  const std::uint64_t n = sets.back().first - sets.front().first + 1;
  EXPECT_LT(partial->frames, n);
  const auto decoded = render::decode_video_bgr(video);
  ASSERT_TRUE(decoded);
  EXPECT_EQ(decoded->size(), partial->frames);

  const auto finished = render(take("grey"), out, args);
  ASSERT_EQ(finished.exit_code, 0) << finished.err;
  const auto v = render::probe_video(video);
  ASSERT_TRUE(v);
  EXPECT_EQ(v->frames, n);
}

TEST_F(TakeRender, TwoShardsJoinedAreOneRunAndPartsThatDoNotFitAreRefused) {
  TempDir dir("omnicap-take-shards");
  const auto video_of = [&](const std::string& name, const std::vector<std::string>& extra) {
    std::vector<std::string> args = {"--segment-sets", "3"};
    if (std::find(extra.begin(), extra.end(), "--crf") == extra.end())
      args.insert(args.end(), {"--crf", "0"});
    fs::path file = dir.path() / (name + ".mp4");
    args.insert(args.end(), {"--video", file.string()});
    args.insert(args.end(), extra.begin(), extra.end());
    const auto r = render(take("grey"), dir.path() / name, args);
    EXPECT_EQ(r.exit_code, 0) << name << ": " << r.err;
    return file;
  };
  const fs::path whole = video_of("whole", {});
  const fs::path s0 = video_of("s0", {"--shard", "0/2"});
  const fs::path s1 = video_of("s1", {"--shard", "1/2"});
  const fs::path joined = dir.path() / "joined.mp4";
  const auto merged =
      omnicap({"video", "merge", "--out", joined.string(), s0.string(), s1.string()});
  ASSERT_EQ(merged.exit_code, 0) << merged.err;
  const auto a = render::decode_video_bgr(whole);
  const auto b = render::decode_video_bgr(joined);
  ASSERT_TRUE(a && b);
  ASSERT_EQ(a->size(), b->size());
  for (std::size_t i = 0; i < a->size(); ++i)
    EXPECT_EQ(cv::norm((*a)[i], (*b)[i], cv::NORM_INF), 0) << "frame " << i;
  const auto vw = render::probe_video(whole);
  const auto vj = render::probe_video(joined);
  ASSERT_TRUE(vw && vj);
  EXPECT_EQ(vw->pts, vj->pts) << "the same time line";
  ASSERT_TRUE(vj->stereo && vj->projection);
  EXPECT_EQ(*vj->stereo, "top-bottom") << "metadata kept";
  EXPECT_EQ(*vj->projection, *vw->projection);

  // Out of order, a gap, or another encoding: refused, naming the part; no file written.
  const fs::path refused = dir.path() / "refused.mp4";
  auto r = omnicap({"video", "merge", "--out", refused.string(), s1.string(), s0.string()});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.err, HasSubstr(s0.string()));
  EXPECT_THAT(r.err, HasSubstr("overlap"));
  const fs::path t0 = video_of("t0", {"--shard", "0/4"});
  const fs::path t2 = video_of("t2", {"--shard", "2/4"});
  r = omnicap({"video", "merge", "--out", refused.string(), t0.string(), t2.string()});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.err, HasSubstr(t2.string()));
  EXPECT_THAT(r.err, HasSubstr("missing"));
  const fs::path other = video_of("other", {"--shard", "1/2", "--crf", "30"});
  r = omnicap({"video", "merge", "--out", refused.string(), s0.string(), other.string()});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.err, HasSubstr(other.string()));
  EXPECT_FALSE(fs::exists(refused));
}

// A task of an array job names no part: `--shard auto/N` takes it from the environment the
// runner sets (here Slurm's variables, as sbatch --array sets them), and renders what
// `--shard I/N` would.
TEST_F(TakeRender, AnAutoShardRendersThePartItsArrayTaskIs) {
  TempDir dir("omnicap-take-auto-shard");
  const auto args = [&](const std::string& name, const std::string& shard) {
    return std::vector<std::string>{"render",
                                    "--take",
                                    take("grey").string(),
                                    "--out",
                                    (dir.path() / name).string(),
                                    "--quality",
                                    "preview",
                                    "--segment-sets",
                                    "3",
                                    "--crf",
                                    "0",
                                    "--video",
                                    (dir.path() / (name + ".mp4")).string(),
                                    "--shard",
                                    shard};
  };
  const auto given = omnicap(args("given", "1/2"));
  ASSERT_EQ(given.exit_code, 0) << given.err;
  std::vector<std::string> in_array = {"SLURM_ARRAY_TASK_ID=1", "SLURM_ARRAY_TASK_COUNT=2",
                                       OMNICAP_CLI_PATH};
  for (const std::string& arg : args("auto", "auto/2")) in_array.push_back(arg);
  const auto automatic = run_process("/usr/bin/env", in_array);
  ASSERT_EQ(automatic.exit_code, 0) << automatic.err;
  EXPECT_EQ(read_json(dir.path() / "auto" / "render.json").at("sets").at("shard"), "1/2");
  const auto a = render::decode_video_bgr(dir.path() / "given.mp4");
  const auto b = render::decode_video_bgr(dir.path() / "auto.mp4");
  ASSERT_TRUE(a && b);
  ASSERT_EQ(a->size(), b->size());
  for (std::size_t i = 0; i < a->size(); ++i)
    EXPECT_EQ(cv::norm((*a)[i], (*b)[i], cv::NORM_INF), 0) << "frame " << i;
  // Outside an array job it says where it looked, and writes nothing.
  std::vector<std::string> outside;
  for (const char* name : render::kShardIndexVariables) outside.insert(outside.end(), {"-u", name});
  outside.insert(outside.end(), {OMNICAP_CLI_PATH, "render", "--take", take("grey").string(),
                                 "--out", (dir.path() / "alone").string(), "--shard", "auto/2"});
  const auto alone = run_process("/usr/bin/env", outside);
  EXPECT_EQ(alone.exit_code, 2) << alone.err;
  EXPECT_THAT(alone.err, HasSubstr("none is set"));
  EXPECT_FALSE(fs::exists(dir.path() / "alone"));
}

// A still take through the sim's sensor noise: with temporal reuse (the default) most of the
// strips are kept, and consecutive frames differ less than the noise makes consecutive sets of
// the cameras differ, and less than frames rendered each on their own (--reuse-sets 1) do.
TEST_F(TakeRender, AStillNoisyTakeWithReuseFlickersLessThanItsNoise) {
  record("noisy", {"--pixel-format", "Mono8", "--sim", noisy_sim().string()});
  TempDir dir("omnicap-take-flicker");
  const auto flicker = [&](const fs::path& out, double& reused) {
    const json info = read_json(out / "render.json");
    reused = info["reuse"]["reused_fraction"].get<double>();
    const auto first = info["sets"]["first"].get<std::uint64_t>();
    const auto end = info["sets"]["end"].get<std::uint64_t>();
    double sum = 0;
    int pairs = 0;
    for (std::uint64_t i = first; i + 1 < end; ++i) {
      const cv::Mat a =
          cv::imread((out / render::sequence_file_name(i)).string(), cv::IMREAD_UNCHANGED);
      const cv::Mat b =
          cv::imread((out / render::sequence_file_name(i + 1)).string(), cv::IMREAD_UNCHANGED);
      if (a.empty() || b.empty()) continue;
      sum += test::mean_abs_difference(a, b, (a > 0) & (b > 0)).value_or(0);  // what they see
      ++pairs;
    }
    EXPECT_GT(pairs, 5);
    return sum / std::max(1, pairs);
  };
  ASSERT_EQ(render(take("noisy"), dir.path() / "kept").exit_code, 0);
  ASSERT_EQ(render(take("noisy"), dir.path() / "fresh", {"--reuse-sets", "1"}).exit_code, 0);
  double reused = 0;
  double none = 0;
  const double kept = flicker(dir.path() / "kept", reused);
  const double fresh = flicker(dir.path() / "fresh", none);
  // The noise's own: three pairs of consecutive complete sets of the take, camera by camera (a
  // set whose frame a sim camera missed on a loaded host lacks that camera: seen in a run).
  std::vector<std::uint64_t> complete;
  record::SetWalk walk;
  walk.on_set = [&](const record::TakeSetNote& n) {
    if (n.complete) complete.push_back(n.sequence);
    return true;
  };
  ASSERT_TRUE(record::walk_sets(take("noisy"), walk));
  double input = 0;
  int pairs = 0;
  int set_pairs = 0;
  for (std::size_t k = 0; k + 1 < complete.size() && set_pairs < 3; ++k) {
    if (complete[k + 1] != complete[k] + 1) continue;
    ++set_pairs;
    std::vector<fs::path> exported;
    for (const std::uint64_t sequence : {complete[k], complete[k + 1]}) {
      exported.push_back(dir.path() / fmt::format("set{}", sequence));
      if (fs::exists(exported.back())) continue;
      ASSERT_EQ(omnicap({"take", "export", take("noisy").string(), "--set",
                         std::to_string(sequence), "--out", exported.back().string()})
                    .exit_code,
                0);
    }
    for (int c = 0; c < kCameras; ++c) {
      const std::string name = fmt::format("cam{:02d}.png", c);
      const cv::Mat a = cv::imread((exported[0] / name).string(), cv::IMREAD_UNCHANGED);
      const cv::Mat b = cv::imread((exported[1] / name).string(), cv::IMREAD_UNCHANGED);
      ASSERT_FALSE(a.empty() || b.empty()) << exported[0] / name;
      input += *test::mean_abs_difference(a, b);
      ++pairs;
    }
  }
  ASSERT_EQ(set_pairs, 3) << complete.size() << " complete sets";
  input /= pairs;
  std::printf(
      "[ figures  ] still take through noise: %.1f %% of the strips kept; consecutive frames "
      "differ by %.3f grey levels with reuse, %.3f each on its own; the cameras' sets by %.3f\n",
      100 * reused, kept, fresh, input);
  EXPECT_GT(reused, 0.5);
  EXPECT_EQ(none, 0);
  EXPECT_LE(kept, input);
  EXPECT_LE(kept, fresh);
}

// Image sequences are sharded set by set, so shards start between key sets: each first renders
// the sets since the key set before its start (not output, counted), and every image is the one
// of a single run, byte for byte.
TEST_F(TakeRender, ImageShardsStartedBetweenKeySetsGiveTheImagesOfOneRun) {
  record("noisy", {"--pixel-format", "Mono8", "--sim", noisy_sim().string()});
  TempDir dir("omnicap-take-key-sets");
  const std::vector<std::string> reuse = {"--reuse-sets", "4"};
  ASSERT_EQ(render(take("noisy"), dir.path() / "whole", reuse).exit_code, 0);
  std::vector<fs::path> shards;
  for (const char* shard : {"0/2", "1/2"}) {
    auto args = reuse;
    args.insert(args.end(), {"--shard", shard});
    shards.push_back(dir.path() / fmt::format("shard{}", shards.size()));
    const auto r = render(take("noisy"), shards.back(), args);
    ASSERT_EQ(r.exit_code, 0) << r.err;
  }
  const json second = read_json(shards[1] / "render.json");
  const auto first = second["sets"]["first"].get<std::uint64_t>();
  ASSERT_NE(first % 4, 0u) << "the second shard starts between key sets";
  EXPECT_GT(second["reuse"]["sets_warmed"].get<std::uint64_t>(), 0u);
  EXPECT_LE(second["reuse"]["sets_warmed"].get<std::uint64_t>(), first % 4);
  int compared = 0;
  for (const auto& e : fs::directory_iterator(dir.path() / "whole")) {
    const std::string name = e.path().filename().string();
    if (name.rfind("stereo_tb_", 0) != 0) continue;
    const fs::path in0 = shards[0] / name;
    const fs::path in1 = shards[1] / name;
    ASSERT_TRUE(fs::exists(in0) != fs::exists(in1)) << name << " in exactly one shard";
    EXPECT_EQ(bytes_of(e.path()), bytes_of(fs::exists(in0) ? in0 : in1)) << name;
    ++compared;
  }
  EXPECT_GE(compared, 10);
}

TEST_F(TakeRender, BadInputIsRefusedWithExitTwoAndNothingUnderTheFinalName) {
  TempDir dir("omnicap-take-bad");
  const fs::path video = dir.path() / "v.mp4";
  const fs::path unclosed = dir.path() / "unclosed";
  fs::copy(take("grey"), unclosed, fs::copy_options::recursive);
  fs::rename(unclosed / "seg-00000.mcap", unclosed / "seg-00000.mcap.partial");
  fs::create_directories(dir.path() / "plain");
  std::ofstream(dir.path() / "file") << "x";
  struct Case {
    fs::path take;
    std::vector<std::string> args;
    std::string says;
  };
  const std::vector<Case> cases = {
      {dir.path() / "nonexistent", {"--video", video.string()}, "no such take folder"},
      {dir.path() / "plain", {"--video", video.string()}, "no segments"},
      {unclosed, {"--video", video.string()}, "take recover"},
      {take("grey"), {"--video", video.string(), "--sets", "5:3"}, "--sets 5:3"},
      {take("grey"), {"--video", video.string(), "--sets", "0:999"}, "outside the take"},
      {take("grey"), {"--video", video.string(), "--shard", "3/2"}, "--shard 3/2"},
      {take("grey"), {"--video", video.string(), "--codec", "vp9"}, "unknown codec 'vp9'"},
      {take("grey"), {"--video", (dir.path() / "no" / "v.mp4").string()}, "does not exist"},
      {take("grey"), {"--video", (dir.path() / "v.avi").string()}, ".mp4"},
      {take("grey"), {"--video", video.string(), "--codec", "prores"}, "ProRes goes in a .mov"},
      {take("grey"),
       {"--video", video.string(), "--crop", "--projection", "cylindrical"},
       "--crop"},
      {take("grey"),
       {"--video", video.string(), "--slices", "3", "--max-omega-deg", "10"},
       "--slices"},
      {take("grey"), {"--video", video.string(), "--reuse-sets", "0"}, "--reuse-sets 0"},
  };
  for (const Case& c : cases) {
    const auto r = render(c.take, dir.path() / "out", c.args);
    EXPECT_EQ(r.exit_code, 2) << c.says << ": " << r.err;
    EXPECT_THAT(r.err, HasSubstr(c.says));
    EXPECT_FALSE(fs::exists(video)) << c.says;
  }
  // An output folder that cannot be made.
  const auto r = render(take("grey"), dir.path() / "file" / "out", {"--video", video.string()});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_THAT(r.err, HasSubstr("file"));
  EXPECT_FALSE(fs::exists(video));
}

}  // namespace
}  // namespace omnicap::test
