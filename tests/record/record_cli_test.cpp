// omnicap record and omnicap take, run as a user runs them on a small sim rig: a take that
// verifies, read independently by @mcap/core (node), exported as PNG and FFV1; kill -9 of a
// recording process and its recovery; a full disk (a small tmpfs), a removed shard directory and
// a slow disk, each counted in the take itself.

#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "omnicap/config/rig.h"
#include "record/record_support.h"
#include "support/cli.h"
#include "support/small_disk.h"
#include "support/small_rig.h"
#include "support/wait.h"

namespace omnicap::test {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

/// The file holds the blocks of its data and none of the 256 MiB the recorder allocates ahead
/// (recorder.h): at most its length in 4 KiB blocks, and some slack for the filesystem's own.
void expect_no_preallocation_left(const fs::path& p) {
  EXPECT_LE(allocated_bytes(p), data_blocks_bound(p)) << p;
}

std::string rig_file(const TempDir& dir, int cameras = 4, int size = 32) {
  const auto path = dir.path() / "rig.yaml";
  EXPECT_TRUE(config::save_rig_file(small_rig(cameras, size), path));
  return path.string();
}

json verify(const fs::path& take) {
  const auto r = omnicap({"take", "verify", take.string(), "--json"});
  return json::parse(r.out);
}

TEST(RecordCli, RecordsATakeThatVerifiesAndReportsProgress) {
  TempDir dir;
  const fs::path take = dir.path() / "take";
  const auto r = omnicap({"record", "--rig", rig_file(dir), "--seconds", "1.2", "--fps", "50",
                          "--out", take.string(), "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = json::parse(r.out);
  EXPECT_GE(j["sets_written"].get<int>(), 45);
  EXPECT_EQ(j["sets_lost_overflow"], 0);
  EXPECT_EQ(j["sets_lost_write"], 0);
  EXPECT_EQ(j["segments"], 1);
  EXPECT_NE(r.err.find("record   0.0/1.2 s  sets "), std::string::npos) << r.err;
  EXPECT_NE(r.err.find(" MB/s  free "), std::string::npos) << r.err;
  EXPECT_TRUE(fs::exists(take / "seg-00000.mcap"));
  EXPECT_FALSE(fs::exists(take / "seg-00000.mcap.partial"));
  expect_no_preallocation_left(take / "seg-00000.mcap");  // close() released it

  const auto vr = omnicap({"take", "verify", take.string(), "--json"});
  // Exactly the keys of the interface, in its order.
  EXPECT_EQ(vr.out.rfind(R"({"ok":true,"sets":)", 0), 0u) << vr.out;
  EXPECT_NE(vr.out.find(R"(,"cameras":4,"crc_errors":0,"lost":)"), std::string::npos) << vr.out;
  const auto v = json::parse(vr.out);
  EXPECT_EQ(v.size(), 6u);
  EXPECT_EQ(v["ok"], true);
  EXPECT_EQ(v["sets"], j["sets_written"]);
  EXPECT_EQ(v["frames"], j["frames_written"]);
  EXPECT_EQ(v["cameras"], 4);
  EXPECT_EQ(v["crc_errors"], 0);
  const auto info = expect_nothing_lost_by_the_recorder(v, take);
  EXPECT_EQ(info["cameras"][3], "cam03");
  EXPECT_TRUE(info["metadata"].contains("omnicap.rig"));
  EXPECT_NE(info["metadata"]["omnicap.rig"]["yaml"].get<std::string>().find("cam03"),
            std::string::npos);
  EXPECT_TRUE(info["metadata"].contains("omnicap.config"));
  EXPECT_TRUE(info["metadata"].contains("omnicap.software"));
  EXPECT_TRUE(info["metadata"]["omnicap.take"].contains("unix_minus_steady_ns"));

  // A take is never overwritten.
  const auto again =
      omnicap({"record", "--rig", rig_file(dir), "--seconds", "0.2", "--out", take.string()});
  EXPECT_EQ(again.exit_code, 2);
  EXPECT_NE(again.err.find(take.string() + ": already exists"), std::string::npos) << again.err;
}

TEST(RecordCli, TheSummaryOfACleanCloseSaysWhatTheTakeHoldsAndWhatWasLost) {
  TempDir dir;
  // cam01 drops 3 frames and cam02 loses its connection for a while: missing members.
  const auto sim =
      dir.write("sim.yaml",
                "cameras:\n"
                "  cam01:\n"
                "    faults: [{ at_frame: 10, kind: drop, frames: 3 }]\n"
                "  cam02:\n"
                "    faults: [{ at_frame: 20, kind: disconnect, duration_ms: 200 }]\n");
  const fs::path take = dir.path() / "take";
  const auto r =
      omnicap({"record", "--rig", rig_file(dir), "--seconds", "1.5", "--fps", "50", "--sim",
               sim.string(), "--out", take.string(), "--split-seconds", "0.6", "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto rec = json::parse(r.out);
  const auto info = json_of({"take", "info", take.string(), "--json"});
  ASSERT_TRUE(info["summary"].is_object()) << info;
  const auto& s = info["summary"];
  // The recorder's own counts, read back from the take...
  EXPECT_EQ(s["sets"], rec["sets_written"]);
  EXPECT_EQ(s["frames"], rec["frames_written"]);
  EXPECT_EQ(s["segments"], rec["segments"]);
  EXPECT_GE(s["segments"].get<int>(), 2);
  EXPECT_EQ(s["cameras"], 4);
  // ...agree with what reading every set message and image of the take finds.
  EXPECT_EQ(s["sets"], info["sets"]);
  EXPECT_EQ(s["frames"], info["frames"]);
  EXPECT_EQ(s["frames_lost"], info["lost"]);
  EXPECT_EQ(s["sets_lost"], 0);
  EXPECT_EQ(s["first_sequence"], info["segments"][0]["first_set"]);
  EXPECT_EQ(s["last_sequence"], info["segments"].back()["last_set"]);
  ASSERT_EQ(s["per_camera"].size(), 4u);
  std::uint64_t frames = 0, missing = 0;
  for (const auto& c : s["per_camera"]) {
    frames += c["frames"].get<std::uint64_t>();
    missing += c["missing"].get<std::uint64_t>();
    std::uint64_t sets = c["frames"].get<std::uint64_t>();
    for (const auto& [status, n] : c["by_status"].items()) sets += n.get<std::uint64_t>();
    EXPECT_EQ(sets, s["sets"].get<std::uint64_t>()) << c;  // every set counts each camera once
  }
  EXPECT_EQ(frames, s["frames"].get<std::uint64_t>());
  EXPECT_EQ(missing, s["frames_lost"].get<std::uint64_t>());
  const auto& cam1 = s["per_camera"][1];
  EXPECT_EQ(cam1["camera"], "cam01");
  EXPECT_EQ(cam1["by_status"]["lost"], 3);  // the three dropped frames
  EXPECT_EQ(cam1["missing"], 3);
  const auto& cam2 = s["per_camera"][2];
  EXPECT_GE(cam2["by_status"]["disconnected"].get<int>(), 5) << cam2;  // 200 ms at 50 fps
  EXPECT_EQ(s["per_camera"][0]["missing"], 0);
  // The sets run 20 ms apart in rig time.
  const double span = (s["last_sequence"].get<double>() - s["first_sequence"].get<double>()) / 50;
  EXPECT_NEAR(s["duration_s"].get<double>(), span, 0.005);
  EXPECT_GE(s["recording_s"].get<double>(), s["duration_s"].get<double>());
  EXPECT_EQ(info["ok"], true) << info["problems"];

  const auto text = omnicap({"take", "info", take.string()});
  ASSERT_EQ(text.exit_code, 0) << text.err;
  EXPECT_NE(text.out.find("summary: " + std::to_string(s["sets"].get<int>()) + " sets"),
            std::string::npos)
      << text.out;
  EXPECT_NE(text.out.find("  cam01: "), std::string::npos) << text.out;
  EXPECT_NE(text.out.find(", 3 lost"), std::string::npos) << text.out;
}

TEST(RecordCli, McapCoreReadsOurTakeChecksItsCrcsAndCountsTheSameMessages) {
  const auto npm = mcap_core_node_path();
  if (!npm) GTEST_SKIP() << "node or npm is not installed: @mcap/core cannot run";
  const std::vector<std::string> ids = {"cam00", "cam01", "cam02"};
  for (const std::string compression : {"none", "zstd", "lz4"}) {
    SCOPED_TRACE(compression);
    TempDir dir;
    const fs::path take = dir.path() / "take";
    const auto r = omnicap({"record", "--rig", rig_file(dir, 3, 24), "--seconds", "0.8", "--fps",
                            "40", "--out", take.string(), "--split-seconds", "0.3", "--compression",
                            compression, "--json"});
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const auto j = json::parse(r.out);
    ASSERT_GE(j["segments"].get<int>(), 2);
    std::uint64_t images = 0, sets = 0;
    std::vector<std::string> files;
    for (const auto& e : fs::directory_iterator(take)) {
      if (e.path().extension() == ".mcap") files.push_back(e.path().string());
    }
    const auto reports = read_with_mcap_core(*npm, files);
    EXPECT_EQ(reports.size(), files.size());
    for (const auto& m : reports) {
      expect_read_cleanly(m);
      EXPECT_EQ(m["stream_messages"], m["statistics_messages"]) << m;
      EXPECT_EQ(m["compression"], json::array({compression == "none" ? "" : compression})) << m;
      EXPECT_EQ(m["header"]["profile"], "omnicap");
      EXPECT_EQ(m["header"]["library"].get<std::string>().rfind("omnicap ", 0), 0u) << m;
      EXPECT_EQ(m["schemas"][0], "foxglove_msgs/msg/RawImage (ros2msg)");
      // The calibration and transforms as Foxglove's 3D and Image panels look for them: its
      // schema names, JSON; the same frame ids as the images'; in the segment's first chunk.
      EXPECT_EQ(m["channel_schemas"]["/tf"], "foxglove.FrameTransform (jsonschema) json");
      EXPECT_EQ(m["channel_schemas"]["/camera/cam01/image"],
                "foxglove_msgs/msg/RawImage (ros2msg) cdr");
      EXPECT_EQ(m["image_frames"], json(ids)) << m;
      EXPECT_EQ(m["calibration_frames"], json(ids)) << m;
      EXPECT_EQ(m["transform_child_frames"], json(ids)) << m;
      EXPECT_EQ(m["transform_parents"], json::array({"rig"}));
      EXPECT_EQ(m["by_topic"]["/tf"], 3) << m;
      EXPECT_EQ(m["first_chunk_topics"]["/tf"], 3) << m;
      for (const auto& id : ids) {
        const std::string topic = "/camera/" + id + "/calibration";
        EXPECT_EQ(m["channel_schemas"][topic], "foxglove.CameraCalibration (jsonschema) json");
        EXPECT_EQ(m["by_topic"][topic], 1) << m;
        EXPECT_EQ(m["first_chunk_topics"][topic], 1) << m;
      }
      for (const auto& [topic, n] : m["by_topic"].items()) {
        if (topic.ends_with("/image")) images += n.get<std::uint64_t>();
        if (topic == "/omnicap/sets") sets += n.get<std::uint64_t>();
      }
    }
    EXPECT_EQ(images, j["frames_written"].get<std::uint64_t>());
    EXPECT_EQ(sets, j["sets_written"].get<std::uint64_t>());
  }
}

TEST(RecordCli, RecordsACompressedTakeThatVerifiesAndExports) {
  for (const std::string compression : {"zstd", "lz4"}) {
    SCOPED_TRACE(compression);
    TempDir dir;
    const fs::path take = dir.path() / "take";
    const auto r = omnicap({"record", "--rig", rig_file(dir, 4, 32), "--seconds", "0.8", "--fps",
                            "30", "--out", take.string(), "--compression", compression, "--json"});
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const auto j = json::parse(r.out);
    EXPECT_EQ(j["compression"], compression);
    EXPECT_EQ(j["sets_lost_overflow"], 0);
    EXPECT_LT(j["bytes_written"].get<std::uint64_t>(),
              j["uncompressed_bytes"].get<std::uint64_t>());
    const auto v = verify(take);
    EXPECT_EQ(v["ok"], true) << v;
    EXPECT_EQ(v["sets"], j["sets_written"]);
    EXPECT_EQ(v["frames"], j["frames_written"]);
    EXPECT_EQ(v["cameras"], 4);  // the calibration and /tf channels are not cameras
    EXPECT_EQ(v["crc_errors"], 0);
    record::FileScan s;
    (void)messages_of_file(take / "seg-00000.mcap", &s);
    for (const auto& c : s.chunks) EXPECT_EQ(c.compression, compression);
    const fs::path out = dir.path() / "set3";
    const auto x = omnicap({"take", "export", take.string(), "--set", "3", "--out", out.string()});
    ASSERT_EQ(x.exit_code, 0) << x.err;
    for (int c = 0; c < 4; ++c)
      EXPECT_TRUE(fs::exists(out / ("cam0" + std::to_string(c) + ".png")));
    EXPECT_EQ(std::distance(fs::directory_iterator(out), fs::directory_iterator()), 4);
  }
  // A compression that is none of them: refused, naming the option.
  TempDir dir;
  const auto bad = omnicap({"record", "--rig", rig_file(dir), "--seconds", "0.2", "--out",
                            (dir.path() / "t").string(), "--compression", "gzip"});
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.err.find("--compression 'gzip': expected one of none, zstd, lz4"),
            std::string::npos)
      << bad.err;
  EXPECT_FALSE(fs::exists(dir.path() / "t"));
}

TEST(RecordCli, ExportsASetForRenderARangeAsPngAndEachCameraAsFfv1) {
  TempDir dir;
  const fs::path take = dir.path() / "take";
  ASSERT_EQ(omnicap({"record", "--rig", rig_file(dir, 4, 32), "--seconds", "0.6", "--fps", "30",
                     "--out", take.string(), "--pixel-format", "Mono16"})
                .exit_code,
            0);
  const fs::path one = dir.path() / "set5";
  const auto r = omnicap({"take", "export", take.string(), "--set", "5", "--out", one.string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  for (int c = 0; c < 4; ++c) {
    const cv::Mat img =
        cv::imread((one / ("cam0" + std::to_string(c) + ".png")).string(), cv::IMREAD_UNCHANGED);
    ASSERT_FALSE(img.empty()) << c;
    EXPECT_EQ(img.depth(), CV_16U);
    EXPECT_EQ(img.cols, 32);
  }
  const fs::path range = dir.path() / "range";
  ASSERT_EQ(omnicap({"take", "export", take.string(), "--from", "2", "--to", "4", "--out",
                     range.string()})
                .exit_code,
            0);
  EXPECT_TRUE(fs::exists(range / "cam01" / "00000003.png"));
  EXPECT_FALSE(fs::exists(range / "cam01" / "00000005.png"));
  const fs::path video = dir.path() / "video";
  const auto v =
      omnicap({"take", "export", take.string(), "--ffv1", "--out", video.string(), "--json"});
  ASSERT_EQ(v.exit_code, 0) << v.err;
  EXPECT_EQ(json::parse(v.out)["files"], 4);
  std::ifstream mkv(video / "cam02.mkv", std::ios::binary);
  unsigned char ebml[4] = {};
  mkv.read(reinterpret_cast<char*>(ebml), 4);
  EXPECT_EQ(ebml[0], 0x1a);  // the EBML magic of Matroska
  EXPECT_EQ(ebml[3], 0xa3);
  // The container's duration counts the last frame: to the last one's end (it shows as long as
  // the one before it), not to the last one's start. Every camera's file is on the take's time
  // line (pts 0 is the take's first frame), so a camera whose first frame came a set later (seen
  // on a loaded machine: cam02 from 33 ms) starts there, and its duration still counts from 0.
  const json info = json_of({"video", "info", (video / "cam02.mkv").string(), "--json", "--pts"});
  const auto pts = info["pts"].get<std::vector<std::int64_t>>();
  ASSERT_GE(pts.size(), 10u) << info.dump();
  ASSERT_EQ(info["time_base"], "1/1000");
  const double last_start_s = static_cast<double>(pts.back()) / 1000;
  const double last_interval_s = static_cast<double>(pts.back() - pts[pts.size() - 2]) / 1000;
  EXPECT_NEAR(info["duration_s"].get<double>(), last_start_s + last_interval_s, 0.0015)
      << info.dump();
  // And the refusal of a single set's "video": --set is for PNG.
  const auto both = omnicap({"take", "export", take.string(), "--set", "7", "--ffv1", "--out",
                             (dir.path() / "both").string()});
  EXPECT_EQ(both.exit_code, 2);
  EXPECT_NE(both.err.find("--set and --ffv1"), std::string::npos) << both.err;
  EXPECT_FALSE(fs::exists(dir.path() / "both"));
  const auto missing =
      omnicap({"take", "export", take.string(), "--set", "99999", "--out", one.string()});
  EXPECT_EQ(missing.exit_code, 2);
  EXPECT_NE(missing.err.find("no set 99999 (its sets run from 0 to "), std::string::npos)
      << missing.err;
}

TEST(RecordCli, BayerFramesExportDemosaicedToTheColoursTheSimFilmed) {
  // The same sim rig filmed twice: as an RGGB mosaic (the sim samples its RGB render at R, G, G,
  // B sites) and as RGB. Demosaiced, the mosaic must come back as that RGB.
  TempDir dir;
  const std::string rig = rig_file(dir, 2, 64);
  const fs::path bayer = dir.path() / "bayer";
  const fs::path rgb = dir.path() / "rgb";
  for (const auto& [take, format] : {std::pair{bayer, "BayerRG8"}, std::pair{rgb, "RGB8"}}) {
    ASSERT_EQ(omnicap({"record", "--rig", rig, "--seconds", "0.3", "--fps", "20", "--out",
                       take.string(), "--pixel-format", format})
                  .exit_code,
              0)
        << format;
  }
  const fs::path raw_dir = dir.path() / "raw";
  const fs::path colour_dir = dir.path() / "colour";
  const fs::path truth_dir = dir.path() / "truth";
  ASSERT_EQ(omnicap({"take", "export", bayer.string(), "--set", "1", "--out", raw_dir.string()})
                .exit_code,
            0);
  const auto r = omnicap(
      {"take", "export", bayer.string(), "--set", "1", "--demosaic", "--out", colour_dir.string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  ASSERT_EQ(omnicap({"take", "export", rgb.string(), "--set", "1", "--out", truth_dir.string()})
                .exit_code,
            0);
  for (const std::string cam : {"cam00", "cam01"}) {
    const cv::Mat raw = cv::imread((raw_dir / (cam + ".png")).string(), cv::IMREAD_UNCHANGED);
    const cv::Mat colour = cv::imread((colour_dir / (cam + ".png")).string(), cv::IMREAD_UNCHANGED);
    const cv::Mat truth = cv::imread((truth_dir / (cam + ".png")).string(), cv::IMREAD_UNCHANGED);
    ASSERT_EQ(raw.type(), CV_8UC1) << cam;  // without --demosaic: the mosaic as it was recorded
    ASSERT_EQ(colour.type(), CV_8UC3) << cam;
    ASSERT_EQ(truth.type(), CV_8UC3) << cam;
    ASSERT_EQ(colour.size(), truth.size());
    // The recorded mosaic is the RGB render sampled RGGB (PNGs in BGR order).
    EXPECT_EQ(raw.at<std::uint8_t>(10, 10), truth.at<cv::Vec3b>(10, 10)[2]);  // R
    EXPECT_EQ(raw.at<std::uint8_t>(10, 11), truth.at<cv::Vec3b>(10, 11)[1]);  // G
    EXPECT_EQ(raw.at<std::uint8_t>(11, 11), truth.at<cv::Vec3b>(11, 11)[0]);  // B
    // Demosaiced: close to the RGB render away from the border, and much closer than with red
    // and blue the other way round (the mistake a wrong OpenCV Bayer code makes).
    const cv::Rect inner(4, 4, truth.cols - 8, truth.rows - 8);
    cv::Mat swapped;
    cv::cvtColor(colour, swapped, cv::COLOR_BGR2RGB);
    const double error = cv::norm(colour(inner), truth(inner), cv::NORM_L1) / inner.area() / 3;
    const double error_swapped =
        cv::norm(swapped(inner), truth(inner), cv::NORM_L1) / inner.area() / 3;
    EXPECT_LT(error, 8.0) << cam;
    EXPECT_LT(error, error_swapped / 2) << cam << ": " << error << " vs " << error_swapped;
  }
  // FFV1 of the demosaiced set: a lossless colour stream, read back by OpenCV's FFmpeg reader
  // equal to the demosaiced PNG.
  const fs::path video = dir.path() / "video";
  const auto v = omnicap({"take", "export", bayer.string(), "--ffv1", "--from", "1", "--to", "1",
                          "--demosaic", "--out", video.string(), "--json"});
  ASSERT_EQ(v.exit_code, 0) << v.err;
  EXPECT_EQ(json::parse(v.out)["files"], 2);
  cv::VideoCapture in((video / "cam01.mkv").string(), cv::CAP_FFMPEG);
  ASSERT_TRUE(in.isOpened());
  cv::Mat decoded;
  ASSERT_TRUE(in.read(decoded));
  const cv::Mat colour = cv::imread((colour_dir / "cam01.png").string(), cv::IMREAD_UNCHANGED);
  ASSERT_EQ(decoded.type(), CV_8UC3);
  EXPECT_EQ(cv::norm(decoded, colour, cv::NORM_INF), 0.0);
}

TEST(RecordCli, KillNineThenRecoverKeepsEverySetUpToTheLastWrittenChunk) {
  TempDir dir;
  const fs::path take = dir.path() / "take";
  const auto r = omnicap(
      {"record", "--rig", rig_file(dir), "--seconds", "30", "--fps", "50", "--out", take.string()},
      SignalAfter{SIGKILL, 2500});
  EXPECT_EQ(r.exit_code, 128 + SIGKILL);
  ASSERT_TRUE(fs::exists(take / "seg-00000.mcap.partial"));
  // Killed, it still holds the blocks allocated ahead, past its length (which is its data and the
  // padded last block, as without preallocation): recovery writes a new file without them.
  const std::uintmax_t partial_length = fs::file_size(take / "seg-00000.mcap.partial");
  EXPECT_EQ(partial_length % 4096, 0u);
  EXPECT_GT(allocated_bytes(take / "seg-00000.mcap.partial"), partial_length);
  const auto before = verify(take);
  EXPECT_EQ(before["ok"], false);
  // The killed recorder left its disk reserve: recover removes it, and says so.
  EXPECT_TRUE(fs::exists(take / ".omnicap-reserve"));
  const auto rec = json_of({"take", "recover", take.string(), "--json"});
  EXPECT_FALSE(fs::exists(take / ".omnicap-reserve"));
  EXPECT_EQ(rec["removed"], json::array({(take / ".omnicap-reserve").string()}));
  ASSERT_EQ(rec["segments"].size(), 1u);
  const auto& seg = rec["segments"][0];
  EXPECT_EQ(seg["action"], "recovered");
  EXPECT_EQ(seg["first_set"], 0);
  EXPECT_EQ(seg["damaged_chunks"], 0);
  // O_DIRECT writes the last block padded with zeros: at most one block of them, said apart.
  EXPECT_LT(seg["zero_padding"].get<std::uint64_t>(), 4096u);
  // Up to ~2.5 s of 50 sets a second, less the render before the clock started and the one chunk
  // (100 ms) being filled: the sets kept are many and run without a gap from 0.
  const auto kept = seg["kept_sets"].get<int>();
  EXPECT_GE(kept, 25);
  EXPECT_EQ(seg["last_set"].get<int>(), kept - 1);
  EXPECT_TRUE(fs::exists(take / "seg-00000.mcap"));
  EXPECT_FALSE(fs::exists(take / "seg-00000.mcap.partial"));
  expect_no_preallocation_left(take / "seg-00000.mcap");
  const auto after = verify(take);
  EXPECT_EQ(after["ok"], true) << after;
  EXPECT_EQ(after["sets"], kept);
  EXPECT_EQ(after["crc_errors"], 0);
  // Killed, it never closed cleanly: no summary, and info says so.
  EXPECT_TRUE(json_of({"take", "info", take.string(), "--json"})["summary"].is_null());
  EXPECT_NE(omnicap({"take", "info", take.string()}).out.find("summary: none"), std::string::npos);
  // A second recover finds it whole.
  EXPECT_EQ(json_of({"take", "recover", take.string(), "--json"})["segments"][0]["action"],
            "intact");
}

TEST(RecordCli, AFullDiskStopsCleanlyAndTheTakeCountsWhatWasLost) {
  if (::geteuid() != 0) GTEST_SKIP() << "mounting a small tmpfs needs root";
  TempDir dir;
  SmallDisk disk(dir.path() / "disk", "3m");
  ASSERT_TRUE(disk.ok());
  const fs::path take = dir.path() / "disk" / "take";
  // 4 x 64x64 RGB8 at 50 fps: 2.5 MB/s, the 3 MB disk is full in about a second.
  const auto r = omnicap({"record", "--rig", rig_file(dir, 4, 64), "--seconds", "3", "--fps", "50",
                          "--pixel-format", "RGB8", "--out", take.string(), "--json"});
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_NE(r.err.find("No space left on device"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("recording stopped early"), std::string::npos) << r.err;
  const auto j = json::parse(r.out);
  EXPECT_TRUE(j["failed"].get<bool>());
  const auto lost = j["sets_lost_write"].get<std::uint64_t>();
  EXPECT_GT(lost, 0u);
  EXPECT_GT(j["sets_written"].get<int>(), 10);
  const auto v = verify(take);
  EXPECT_EQ(v["ok"], true) << v;  // every segment closed and whole
  EXPECT_EQ(v["sets"], j["sets_written"]);
  // Counted in the take itself: the sets lost to the disk, every frame of them, and the frames
  // the written sets lost on the way (a camera that dropped one on a loaded machine: issue 27's
  // soak), which their notes count. A member of the take's first sets that had not started yet
  // is the take's start, not a loss (`not-started`): the written sets may hold fewer frames
  // than 4 each without a loss.
  expect_losses_as_counted(v, take, lost);
}

TEST(RecordCli, AFullDiskMovesToTheNextShardWithNothingLost) {
  if (::geteuid() != 0) GTEST_SKIP() << "mounting a small tmpfs needs root";
  TempDir dir;
  SmallDisk disk(dir.path() / "disk", "3m");
  ASSERT_TRUE(disk.ok());
  const fs::path take = dir.path() / "disk" / "take";
  const fs::path other = dir.path() / "other";
  fs::create_directories(other);
  const auto r = omnicap({"record", "--rig", rig_file(dir, 4, 64), "--seconds", "2", "--fps", "50",
                          "--pixel-format", "RGB8", "--out", take.string(), "--shard",
                          other.string(), "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = json::parse(r.out);
  EXPECT_EQ(j["sets_lost_write"], 0);
  EXPECT_EQ(j["shard_moves"], 1);
  EXPECT_EQ(j["segments"], 2);
  EXPECT_TRUE(fs::exists(other / "take" / "seg-00001.mcap"));
  // The take is its folder and the shard folder, given with it.
  const auto v =
      json_of({"take", "verify", take.string(), "--shard", (other / "take").string(), "--json"});
  EXPECT_EQ(v["ok"], true) << v;
  EXPECT_EQ(v["sets"], j["sets_written"]);
  const auto info = expect_nothing_lost_by_the_recorder(v, take, {(other / "take").string()});
  bool told = false;
  for (const auto& e : info["events"]) told = told || e["kind"] == "write_failed";
  EXPECT_TRUE(told) << info["events"];
}

TEST(RecordCli, ARemovedShardDirectoryIsCountedAndRecordingGoesOn) {
  TempDir dir;
  const fs::path take = dir.path() / "take";
  const fs::path shard = dir.path() / "shard";
  fs::create_directories(shard);
  // The shard's folder goes once the recorder has written two segments there (about 0.5 s
  // into the 3 s take on an idle machine), so that the recording goes on after it.
  std::atomic<bool> recorded{false};
  std::atomic<bool> removed{false};
  std::thread remover([&] {
    // Segment files only (seg-NNNNN.mcap, .partial while open): the folder holds the reserve
    // file and take.json(.tmp) from the start, and removing it then fails the start itself (a
    // refusal, exit 2: nothing recorded yet), which is not this test's case.
    auto segments_there = [&] {
      std::error_code ec;
      std::size_t n = 0;
      for (fs::directory_iterator it(shard / "take", ec), end; !ec && it != end; it.increment(ec))
        n += it->path().filename().string().starts_with("seg-") ? 1 : 0;
      return n;
    };
    (void)test::wait_until([&] { return recorded.load() || segments_there() >= 2; });
    if (recorded.load()) return;
    std::error_code ec;
    fs::remove_all(shard / "take", ec);
    removed = true;
  });
  const auto r = omnicap({"record", "--rig", rig_file(dir), "--seconds", "3", "--fps", "50",
                          "--out", take.string(), "--shard", shard.string(), "--split-seconds",
                          "0.25", "--sync-ms", "100", "--json"});
  recorded = true;
  remover.join();
  ASSERT_EQ(r.exit_code, 0) << r.err;
  ASSERT_TRUE(removed.load()) << "the recording ended before it wrote two segments on the shard";
  const auto j = json::parse(r.out);
  const auto lost = j["sets_lost_write"].get<std::uint64_t>();
  // remove_all can race the recorder creating its next segment there: the folder then stays,
  // with the segments written after the removal, which are the take's.
  std::vector<std::string> args = {"take", "verify", take.string(), "--json"};
  if (fs::exists(shard / "take")) args.insert(args.end(), {"--shard", (shard / "take").string()});
  const auto v = json_of(args);
  EXPECT_EQ(v["ok"], true) << v;
  EXPECT_EQ(v["sets"], j["sets_written"]);
  EXPECT_EQ(v["lost"].get<std::uint64_t>(), lost * 4) << v << r.err;
  const auto info = json_of({"take", "info", take.string(), "--json"});
  bool told = false;
  for (const auto& e : info["events"]) {
    told = told || e["kind"] == "segment_lost" || e["kind"] == "shard_failed";
  }
  EXPECT_TRUE(told) << info["events"];
}

// 4 x 64x64 Mono8 at 50 fps for 2.5 s (0.8 MB/s) onto a disk that takes 0.2 MB/s, with a
// write queue of `queue_mib`.
ProcessResult record_onto_a_slow_disk(const TempDir& dir, const fs::path& take,
                                      const std::string& queue_mib) {
  return omnicap({"record", "--rig", rig_file(dir, 4, 64), "--seconds", "2.5", "--fps", "50",
                  "--out", take.string(), "--max-write-mbps", "0.2", "--backlog", "4",
                  "--write-queue-mib", queue_mib, "--buffers", "256", "--json"});
}

TEST(RecordCli, ASlowDiskLosesWholeSetsCountedInTheTake) {
  TempDir dir;
  const fs::path take = dir.path() / "take";
  // The write queue is the minimum (4 chunks), or its default would hold the whole take.
  const auto r = record_onto_a_slow_disk(dir, take, "0");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = json::parse(r.out);
  const auto overflow = j["sets_lost_overflow"].get<std::uint64_t>();
  EXPECT_GT(overflow, 10u);
  const auto info = json_of({"take", "info", take.string(), "--json"});
  EXPECT_EQ(info["ok"], true);
  EXPECT_EQ(info["sets_lost_by_recorder"].get<std::uint64_t>(), overflow);
  EXPECT_GE(info["lost"].get<std::uint64_t>(), overflow * 4);
}

TEST(RecordCli, ADeepWriteQueueRidesOutTheSameSlowDiskWithNothingLost) {
  TempDir dir;
  const fs::path take = dir.path() / "take";
  // As above, with 256 MiB of write queue: the backlog (about 1.5 MB) waits in memory.
  const auto r = record_onto_a_slow_disk(dir, take, "256");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = json::parse(r.out);
  EXPECT_EQ(j["sets_lost_overflow"].get<std::uint64_t>(), 0u) << j;
  EXPECT_GT(j["sets_written"].get<std::uint64_t>(), 100u) << j;
  EXPECT_GT(j["write_queue_peak_bytes"].get<std::uint64_t>(), 1'000'000u) << j;
  const auto v = json_of({"take", "verify", take.string(), "--json"});
  EXPECT_EQ(v["ok"], true) << v;
  expect_nothing_lost_by_the_recorder(v, take);
  EXPECT_EQ(v["sets"], j["sets_written"]) << v;
}

TEST(RecordCli, SyncsByBytesWrittenAsWellAsByTime) {
  TempDir dir;
  // 4 x 64x64 Mono8 at 50 fps: about 80 kB a 100 ms chunk. An hour's interval never comes due.
  auto syncs = [&](const std::string& name, const std::string& sync_mb) {
    const auto r = omnicap({"record", "--rig", rig_file(dir, 4, 64), "--seconds", "1.5", "--fps",
                            "50", "--out", (dir.path() / name).string(), "--sync-ms", "3600000",
                            "--sync-mb", sync_mb, "--json"});
    EXPECT_EQ(r.exit_code, 0) << r.err;
    return r.exit_code == 0 ? json::parse(r.out)["syncs"].get<std::uint64_t>() : 0;
  };
  EXPECT_EQ(syncs("by-time", "0"), 0u);
  // Every chunk passes 50 kB: a sync before each (skipped while one still runs).
  EXPECT_GE(syncs("by-bytes", "0.05"), 2u);
}

TEST(RecordCli, RefusesAWriteQueueOfMoreThanHalfTheMemory) {
  TempDir dir;
  const auto r = omnicap({"record", "--rig", rig_file(dir, 4, 64), "--seconds", "1", "--out",
                          (dir.path() / "take").string(), "--write-queue-mib", "9000000"});
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.err.find("write_queue_bytes: 9000000 MiB is more than half this host's memory"),
            std::string::npos)
      << r.err;
  EXPECT_FALSE(fs::exists(dir.path() / "take" / "seg-00000.mcap.partial"));
}

}  // namespace
}  // namespace omnicap::test
