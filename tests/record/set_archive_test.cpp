// The set archive (record/set_archive.h): a ustar archive of set.json and a PNG per camera that
// omnicapd serves as GET /sets/latest.tar. Every pixel format comes back bit for bit, GNU tar
// lists and unpacks it, and broken archives are refused naming the member and the reason.

#include "omnicap/record/set_archive.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "support/cli.h"
#include "support/process.h"

namespace omnicap::test {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

record::SetArchive sample_set() {
  record::SetArchive set;
  set.rig = "small";
  set.sequence = 41;
  set.time_ns = 123456789;
  set.skew_ns = 1000;
  set.unix_time_s = 1700000000;
  cv::RNG rng(7);
  const auto frame = [&](const char* id, drivers::PixelFormat f, int type) {
    record::SetArchiveFrame fr;
    fr.camera = id;
    fr.pixel_format = f;
    fr.image = cv::Mat(24, 40, type);
    rng.fill(fr.image, cv::RNG::UNIFORM, 0, type == CV_16UC1 ? 65536 : 256);
    fr.frame_id = 7;
    fr.trigger_sequence = 3;
    fr.device_timestamp_ns = 11;
    fr.host_timestamp_ns = 22;
    fr.rig_time_ns = 33;
    return fr;
  };
  set.frames = {frame("cam00", drivers::PixelFormat::mono8, CV_8UC1),
                frame("cam01", drivers::PixelFormat::mono16, CV_16UC1),
                frame("cam02", drivers::PixelFormat::rgb8, CV_8UC3),
                frame("cam_03-b", drivers::PixelFormat::bayer_rg8, CV_8UC1)};
  return set;
}

TEST(SetArchive, EveryPixelFormatComesBackBitForBitAndGnuTarUnpacksIt) {
  const record::SetArchive set = sample_set();
  auto bytes = record::write_set_archive(set);
  ASSERT_TRUE(bytes) << bytes.error().message();
  EXPECT_EQ(bytes->size() % 512, 0u);
  auto back = record::read_set_archive(*bytes, "the archive");
  ASSERT_TRUE(back) << back.error().message();
  EXPECT_EQ(back->rig, "small");
  EXPECT_EQ(back->sequence, 41u);
  EXPECT_EQ(back->time_ns, 123456789);
  EXPECT_EQ(back->skew_ns, 1000);
  ASSERT_EQ(back->frames.size(), set.frames.size());
  for (std::size_t i = 0; i < set.frames.size(); ++i) {
    const auto& a = set.frames[i];
    const auto& b = back->frames[i];
    EXPECT_EQ(b.camera, a.camera);
    EXPECT_EQ(b.pixel_format, a.pixel_format);
    ASSERT_EQ(b.image.type(), a.image.type()) << a.camera;
    EXPECT_EQ(cv::norm(a.image, b.image, cv::NORM_INF), 0) << a.camera;
    EXPECT_EQ(b.frame_id, 7u);
    EXPECT_EQ(b.trigger_sequence, std::optional<std::uint64_t>(3));
    EXPECT_EQ(b.rig_time_ns, 33);
  }
  EXPECT_EQ(record::set_frame_image(back->frames[3]).type(), CV_8UC3);  // demosaiced

  // GNU tar: the members in order, and the PNGs are what was written (RGB8 as RGB in the file,
  // which OpenCV reads back as BGR).
  TempDir dir("omnicap-set-archive");
  const fs::path file = dir.path() / "set.tar";
  std::ofstream(file, std::ios::binary).write(bytes->data(), static_cast<long>(bytes->size()));
  auto r = run_process("/usr/bin/tar", {"-tf", file.string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.out, "set.json\ncam00.png\ncam01.png\ncam02.png\ncam_03-b.png\n");
  r = run_process("/usr/bin/tar", {"-xf", file.string(), "-C", dir.path().string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const cv::Mat rgb = cv::imread((dir.path() / "cam02.png").string(), cv::IMREAD_UNCHANGED);
  EXPECT_EQ(cv::norm(rgb, set.frames[2].image, cv::NORM_INF), 0);
  const cv::Mat sixteen = cv::imread((dir.path() / "cam01.png").string(), cv::IMREAD_UNCHANGED);
  EXPECT_EQ(sixteen.type(), CV_16UC1);
  EXPECT_EQ(cv::norm(sixteen, set.frames[1].image, cv::NORM_INF), 0);
}

TEST(SetArchive, BrokenArchivesAndBadFramesAreRefusedNamingWhatAndWhy) {
  const std::string good = *record::write_set_archive(sample_set());
  // A header byte changed: its checksum no longer fits.
  std::string bad = good;
  bad[0] = 'S';
  auto r = record::read_set_archive(bad, "omnicapd at x");
  ASSERT_FALSE(r);
  EXPECT_THAT(r.error().message(), HasSubstr("omnicapd at x: tar member 'Set.json' at byte 0"));
  EXPECT_THAT(r.error().message(), HasSubstr("checksum"));
  // Cut short.
  r = record::read_set_archive(std::string_view(good).substr(0, good.size() / 2), "a");
  ASSERT_FALSE(r);
  EXPECT_THAT(r.error().message(), HasSubstr("truncated"));
  // Not a tar at all.
  r = record::read_set_archive(std::string(2048, 'x'), "a");
  ASSERT_FALSE(r);
  EXPECT_THAT(r.error().message(), HasSubstr("not a ustar header"));
  // A camera's PNG missing from the archive.
  std::string without;
  auto members = record::read_tar(good, "a");
  ASSERT_TRUE(members);
  for (const auto& m : *members) {
    if (m.name != "cam01.png") {
      ASSERT_TRUE(record::append_tar_file(without, m.name, m.data));
    }
  }
  record::end_tar(without);
  r = record::read_set_archive(without, "a");
  ASSERT_FALSE(r);
  EXPECT_THAT(r.error().message(), HasSubstr("camera cam01: the set archive has no cam01.png"));

  // Writing: an empty frame, a type that is not its format's, an id that is not a file name.
  record::SetArchive set = sample_set();
  set.frames[1].image = cv::Mat();
  EXPECT_THAT(record::write_set_archive(set).error().message(), HasSubstr("cam01: no frame"));
  set = sample_set();
  set.frames[0].image.convertTo(set.frames[0].image, CV_16UC1);
  EXPECT_THAT(record::write_set_archive(set).error().message(), HasSubstr("a Mono8 frame"));
  set = sample_set();
  set.frames[0].camera = "../x";
  EXPECT_THAT(record::write_set_archive(set).error().message(), HasSubstr("not usable"));
  std::string archive;
  EXPECT_FALSE(record::append_tar_file(archive, std::string(101, 'a'), "x"));
}

}  // namespace
}  // namespace omnicap::test
