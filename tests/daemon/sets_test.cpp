// GET /sets/latest.tar of the real omnicapd (docs/daemon.md): one complete synchronized set at
// full resolution as a ustar archive that GNU tar unpacks (set.json and a lossless PNG per
// camera, 16-bit where the camera sends 16), ?after= giving ever newer sets, 503 naming the
// camera while no set is complete, nothing lost by a take recorded meanwhile, the token for
// remote clients; and `omnicap calibrate extrinsics --api` on it: a daemon filming a perturbed
// sim16 ring of 640 px cameras (the rig file it runs holds the TRUE poses: the sim films each
// camera with its rig file's pose), calibrated from the NOMINAL rig to within 0.1 degree of the
// truth, and its refusals (no daemon there, --sets 0, a rig file that is not the daemon's).

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "calib/extrinsics_report.h"
#include "daemon_support.h"
#include "omnicap/calib/extrinsics.h"
#include "omnicap/record/set_archive.h"
#include "support/process.h"

namespace omnicap::test {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;
using namespace std::chrono_literals;

std::string source(const std::string& path) {
  return std::string(OMNICAP_SOURCE_DIR) + "/" + path;
}

/// The set's sequence number, from the reply's header (-1 if none).
long long sequence_of(const HttpReply& r) {
  const std::string s = header(r, "X-Omnicap-Set-Sequence");
  return s.empty() ? -1 : std::stoll(s);
}

class DaemonSets : public ::testing::Test {
 protected:
  /// omnicapd on a small sim rig (`cameras` x `size` px) with `config` (YAML lines after the rig
  /// line), streaming.
  void start(const std::string& config = "", int cameras = 4, int size = 48,
             const std::string& address = "127.0.0.1:0") {
    rig_ = small_rig_file(dir_, cameras, size);
    const auto cfg =
        dir_.write("omnicapd.yaml", "rig: rig.yaml\npreview: { enabled: false }\n" + config);
    daemon_ = std::make_unique<DaemonProcess>(std::vector<std::string>{
        "--config", cfg.string(), "--record-dir", (dir_.path() / "takes").string(), "--api",
        address, "--fps", "10"});
    port_ = daemon_->port();
    ASSERT_GT(port_, 0) << daemon_->log();
    ASSERT_TRUE(eventually(
        [&] { return http(port_, "GET", "/status").json()["state"] == "streaming"; }, 20s))
        << daemon_->log();
  }
  void stop() {
    if (daemon_) {
      daemon_->signal(SIGTERM);
      EXPECT_EQ(daemon_->wait(30s), 0) << daemon_->log();
      daemon_.reset();
    }
  }
  void TearDown() override { stop(); }

  /// The set archive's members, unpacked by GNU tar into dir/name/.
  fs::path untar(const std::string& body, const std::string& name) {
    const fs::path file = dir_.path() / (name + ".tar");
    std::ofstream(file, std::ios::binary).write(body.data(), static_cast<long>(body.size()));
    const fs::path out = dir_.path() / name;
    fs::create_directories(out);
    const auto r = run_process("/usr/bin/tar", {"-xf", file.string(), "-C", out.string()});
    EXPECT_EQ(r.exit_code, 0) << r.err;
    return out;
  }

  TempDir dir_;
  std::string rig_;
  std::unique_ptr<DaemonProcess> daemon_;
  int port_ = 0;
};

TEST_F(DaemonSets, LatestIsAUstarArchiveOfEveryCamerasFrameAndAfterGivesNewerSets) {
  start();
  const HttpReply r = http(port_, "GET", "/sets/latest.tar");
  ASSERT_EQ(r.status, 200) << r.headers << "\n" << r.body.substr(0, 300);
  EXPECT_EQ(header(r, "Content-Type"), "application/x-tar");
  const long long first = sequence_of(r);
  ASSERT_GE(first, 0) << r.headers;
  // ustar: 512-byte blocks; the first header's magic "ustar\0" and version "00" at 257 (POSIX).
  ASSERT_EQ(r.body.size() % 512, 0u);
  ASSERT_GT(r.body.size(), 1024u);
  EXPECT_EQ(r.body.substr(257, 8), std::string("ustar\0"
                                               "00",
                                               8));
  EXPECT_EQ(r.body.substr(0, 9), std::string("set.json\0", 9));

  const fs::path out = untar(r.body, "first");
  const json set = read_json(out / "set.json");
  EXPECT_EQ(set["format"], "omnicap.set");
  EXPECT_EQ(set["version"], 1);
  EXPECT_EQ(set["sequence"].get<long long>(), first);
  ASSERT_EQ(set["cameras"].size(), 4u);
  for (int i = 0; i < 4; ++i) {
    const json& c = set["cameras"][i];
    const std::string id = fmt::format("cam{:02d}", i);
    EXPECT_EQ(c["id"], id);
    EXPECT_EQ(c["file"], id + ".png");
    EXPECT_EQ(c["width"], 48);
    EXPECT_EQ(c["height"], 48);
    EXPECT_EQ(c["pixel_format"], "Mono8");
    EXPECT_EQ(c["bits"], 8);
    EXPECT_GT(c["host_timestamp_ns"].get<std::int64_t>(), 0);
    // One set: every camera's frame within the ring's tolerance of the others'.
    EXPECT_LT(std::abs(c["rig_time_ns"].get<std::int64_t>() -
                       set["cameras"][0]["rig_time_ns"].get<std::int64_t>()),
              5'000'000);
    const cv::Mat image = cv::imread((out / (id + ".png")).string(), cv::IMREAD_UNCHANGED);
    ASSERT_FALSE(image.empty()) << id;
    EXPECT_EQ(image.type(), CV_8UC1) << id;
    EXPECT_EQ(image.size(), cv::Size(48, 48)) << id;
    cv::Scalar mean, sd;
    cv::meanStdDev(image, mean, sd);
    EXPECT_GT(sd[0], 1) << id << ": the sim's scene, not a blank frame";
  }
  // Our reader reads it too, and the PNGs are the pixels it holds.
  auto archive = record::read_set_archive(r.body, "the reply");
  ASSERT_TRUE(archive) << archive.error().message();
  EXPECT_EQ(static_cast<long long>(archive->sequence), first);
  ASSERT_EQ(archive->frames.size(), 4u);
  EXPECT_EQ(cv::norm(archive->frames[2].image,
                     cv::imread((out / "cam02.png").string(), cv::IMREAD_UNCHANGED), cv::NORM_INF),
            0);

  // ?after=: each newer than the one before (10 fps: a set every 0.1 s).
  long long last = first;
  for (int k = 0; k < 3; ++k) {
    const auto t0 = Clock::now();
    const HttpReply next = http(port_, "GET", fmt::format("/sets/latest.tar?after={}", last));
    ASSERT_EQ(next.status, 200) << next.body.substr(0, 300);
    EXPECT_GT(sequence_of(next), last);
    EXPECT_LT(Clock::now() - t0, 3s);
    last = sequence_of(next);
  }
  // None newer within the wait: 503, after about the wait.
  const auto t0 = Clock::now();
  const HttpReply none = http(port_, "GET", "/sets/latest.tar?after=1000000000&wait_ms=300");
  const auto waited = Clock::now() - t0;
  EXPECT_EQ(none.status, 503);
  EXPECT_EQ(header(none, "Retry-After"), "1");
  EXPECT_NE(none.json()["error"].get<std::string>().find("no set newer than 1000000000 came "
                                                         "within 300 ms"),
            std::string::npos)
      << none.body;
  EXPECT_GE(waited, 300ms);
  EXPECT_LT(waited, 3s);
  // Bad parameters.
  for (const char* q : {"after=x", "after=-1", "wait_ms=10001", "wait_ms=", "after=1e3"}) {
    const HttpReply bad = http(port_, "GET", std::string("/sets/latest.tar?") + q);
    EXPECT_EQ(bad.status, 400) << q << ": " << bad.body;
    EXPECT_EQ(bad.json()["status"], 400) << q;
  }
}

TEST_F(DaemonSets, SixteenBitColourAndBayerCamerasKeepTheirPixels) {
  struct Case {
    const char* format;
    int type;
    int bits;
  };
  for (const Case c :
       {Case{"Mono16", CV_16UC1, 16}, Case{"RGB8", CV_8UC3, 8}, Case{"BayerRG8", CV_8UC1, 8}}) {
    SCOPED_TRACE(c.format);
    start(fmt::format("cameras: {{ pixel_format: {} }}\n", c.format), 2, 32);
    const HttpReply r = http(port_, "GET", "/sets/latest.tar");
    ASSERT_EQ(r.status, 200) << r.body.substr(0, 300);
    const fs::path out = untar(r.body, c.format);
    const json set = read_json(out / "set.json");
    EXPECT_EQ(set["cameras"][1]["pixel_format"], c.format);
    EXPECT_EQ(set["cameras"][1]["bits"], c.bits);
    const cv::Mat image = cv::imread((out / "cam01.png").string(), cv::IMREAD_UNCHANGED);
    ASSERT_EQ(image.type(), c.type);
    EXPECT_EQ(image.size(), cv::Size(32, 32));
    if (c.bits == 16) {
      double lo = 0, hi = 0;
      cv::minMaxLoc(image, &lo, &hi);
      EXPECT_GT(hi, 255) << "16 bits used, not 8 bits in 16";
    }
    auto archive = record::read_set_archive(r.body, "the reply");
    ASSERT_TRUE(archive) << archive.error().message();
    // Bayer is served as its raw mosaic; the client demosaics it as a take's frames are.
    EXPECT_EQ(record::set_frame_image(archive->frames[1]).channels(),
              std::string(c.format) == "Mono16" ? 1 : 3);
    stop();
  }
}

TEST_F(DaemonSets, NoCompleteSetIs503NamingTheMissingCameraAndNoIncompleteSetIsServed) {
  // cam02 loses its connection at its first frame and stays away: every set misses it.
  dir_.write("sim.yaml",
             "cameras:\n  cam02:\n    faults:\n"
             "      - { at_frame: 0, kind: disconnect, duration_ms: 600000 }\n");
  start("sim: sim.yaml\n");
  ASSERT_TRUE(
      eventually([&] { return http(port_, "GET", "/status").json()["sets"]["count"] > 3; }, 10s));
  for (const char* path : {"/sets/latest.tar?wait_ms=0", "/sets/latest.tar?wait_ms=300"}) {
    const HttpReply r = http(port_, "GET", path);
    EXPECT_EQ(r.status, 503) << path << ": " << r.headers;
    EXPECT_EQ(header(r, "Content-Type"), "application/json") << path;
    const std::string error = r.json()["error"].get<std::string>();
    EXPECT_NE(error.find("no complete set yet"), std::string::npos) << error;
    EXPECT_NE(error.find("cam02"), std::string::npos) << error;
    EXPECT_NE(error.find("disconnected"), std::string::npos) << error;
    EXPECT_EQ(error.find("cam01"), std::string::npos) << error;
  }
  // The CLI says it with the daemon's address, exit 1 (the daemon could not serve: not bad
  // input), and writes nothing.
  const fs::path out = dir_.path() / "calibrated.yaml";
  const auto cli = omnicap({"calibrate", "extrinsics", "--rig", rig_, "--api", daemon_->api(),
                            "--sets", "1", "--out", out.string()});
  EXPECT_EQ(cli.exit_code, 1) << cli.err;
  EXPECT_NE(cli.err.find("omnicapd at " + daemon_->api() + " failed (503): no complete set yet"),
            std::string::npos)
      << cli.err;
  EXPECT_FALSE(fs::exists(out));
}

TEST_F(DaemonSets, GrabbingSetsWhileATakeIsRecordedLosesNothing) {
  start();
  ASSERT_EQ(http(port_, "POST", "/record/start", R"({"name":"t1"})").status, 200);
  long long last = -1;
  for (int k = 0; k < 10; ++k) {
    const HttpReply r = http(port_, "GET",
                             last < 0 ? std::string("/sets/latest.tar")
                                      : fmt::format("/sets/latest.tar?after={}", last));
    ASSERT_EQ(r.status, 200) << r.body.substr(0, 300);
    EXPECT_GT(sequence_of(r), last);
    last = sequence_of(r);
  }
  const HttpReply stop_reply = http(port_, "POST", "/record/stop", "{}");
  ASSERT_EQ(stop_reply.status, 200) << stop_reply.body;
  const json take = stop_reply.json();
  EXPECT_EQ(take["sets_lost"], 0) << take;
  EXPECT_GT(take["sets_written"].get<int>(), 5) << take;
  const json status = http(port_, "GET", "/status").json();
  EXPECT_EQ(status["recorder"]["sets_dropped_by_ring"], 0);
  for (const json& c : status["cameras"]) {
    EXPECT_EQ(c["losses"]["driver_lost"]["no_free_buffer"], 0) << c["id"];
  }
  const auto verify = omnicap({"take", "verify", (dir_.path() / "takes" / "t1").string()});
  EXPECT_EQ(verify.exit_code, 0) << verify.out << verify.err;
}

TEST_F(DaemonSets, RemoteClientsNeedTheTokenForSetsAndTheCliSendsIt) {
  const std::string outside = outside_address();
  if (outside.empty()) GTEST_SKIP() << "this host has no non-loopback IPv4 address";
  const std::string token = "s3cret-token-0123456789";
  // Loopback clients (the fixture's) are let in without it here: this test is about remote ones.
  start("api:\n  address: 0.0.0.0:0\n  allow_remote: true\n  token: " + token +
            "\n  loopback_without_token: true\n",
        4, 48, "0.0.0.0:0");
  const HttpReply refused = http(port_, "GET", "/sets/latest.tar", "", "", outside);
  EXPECT_EQ(refused.status, 401) << refused.body;
  const HttpReply served = http(port_, "GET", "/sets/latest.tar", "",
                                "Authorization: Bearer " + token + "\r\n", outside);
  EXPECT_EQ(served.status, 200) << served.body.substr(0, 300);
  EXPECT_EQ(header(served, "Content-Type"), "application/x-tar");

  const std::string api = "http://" + outside + ":" + std::to_string(port_);
  const fs::path out = dir_.path() / "calibrated.yaml";
  auto r = omnicap({"calibrate", "extrinsics", "--rig", rig_, "--api", api, "--sets", "1", "--out",
                    out.string()});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("omnicapd at " + api + " refused (401)"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("--token"), std::string::npos) << r.err;
  // With the token the set comes; this rig file's cameras are larger than the daemon's, which
  // is refused naming the camera (so nothing is calibrated, but the token was taken).
  TempDir other("omnicap-sets-rig");
  const std::string larger = small_rig_file(other, 4, 64);
  r = omnicap({"calibrate", "extrinsics", "--rig", larger, "--api", api, "--sets", "1", "--token",
               token, "--out", out.string()});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("camera cam00: omnicapd at " + api + " sends 48x48 frames"),
            std::string::npos)
      << r.err;
  EXPECT_FALSE(fs::exists(out));
}

TEST_F(DaemonSets, CalibrateRefusesARigFileThatIsNotTheDaemonsNamingTheCamera) {
  start();
  const fs::path out = dir_.path() / "calibrated.yaml";
  // sim16's 16 cameras of 1024 px against the daemon's 4 of 48: cam04 is not the daemon's.
  auto r = omnicap({"calibrate", "extrinsics", "--rig", source("config/rigs/sim16.yaml"), "--api",
                    daemon_->api(), "--sets", "2", "--out", out.string()});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("camera cam04 of "), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("is not in the rig of omnicapd at " + daemon_->api()), std::string::npos)
      << r.err;
  // The same ids at another size.
  TempDir other("omnicap-sets-rig");
  r = omnicap({"calibrate", "extrinsics", "--rig", small_rig_file(other, 4, 64), "--api",
               daemon_->api(), "--sets", "1", "--out", out.string()});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("camera cam00: omnicapd at " + daemon_->api() + " sends 48x48 frames, " +
                       (other.path() / "rig.yaml").string() + " says 64x64"),
            std::string::npos)
      << r.err;
  // A rig file with fewer cameras than the daemon's.
  r = omnicap({"calibrate", "extrinsics", "--rig", small_rig_file(other, 3, 48), "--api",
               daemon_->api(), "--sets", "1", "--out", out.string()});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("camera cam03 of omnicapd at " + daemon_->api() + " is not in"),
            std::string::npos)
      << r.err;
  EXPECT_FALSE(fs::exists(out));
}

TEST(CalibrateExtrinsicsApiInput, NoDaemonAndBadSetCountsAreRefusedAndNothingIsWritten) {
  TempDir dir("omnicap-calibrate-api-bad");
  const fs::path out = dir.path() / "rig.yaml";
  const std::string rig = source("config/rigs/sim16.yaml");
  // Nobody listens on port 1: exit 1 (cannot reach), the address named.
  auto r = omnicap({"calibrate", "extrinsics", "--rig", rig, "--api", "127.0.0.1:1", "--sets", "2",
                    "--out", out.string()});
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_NE(r.err.find("cannot reach omnicapd at 127.0.0.1:1: cannot connect"), std::string::npos)
      << r.err;
  // --sets: a count of 1 or more, and needed with --api (the spec's `--api ADDR --sets N`).
  for (const std::vector<std::string>& sets :
       {std::vector<std::string>{"--sets", "0"}, {"--sets", "0:2"}, {"--sets", "-1"}, {}}) {
    std::vector<std::string> args = {"calibrate", "extrinsics",  "--rig", rig,
                                     "--api",     "127.0.0.1:1", "--out", out.string()};
    args.insert(args.end(), sets.begin(), sets.end());
    r = omnicap(args);
    EXPECT_EQ(r.exit_code, 2) << r.err;
    EXPECT_NE(r.err.find("--sets"), std::string::npos) << r.err;
    EXPECT_EQ(r.err.find("cannot reach"), std::string::npos) << "checked before any request";
  }
  EXPECT_FALSE(fs::exists(out));
}

// The whole workflow: omnicapd films the perturbed rig (its rig file has the true poses), and
// the command starts from the nominal one: sim16's ring of 16 cameras of 80 degrees at 640 px
// (measured on 5 seeds of `sim perturb --rot-deg 1 --trans-mm 4`: max error 0.027-0.053 deg; at
// 512 px, half sim16's resolution, the median is 0.04 but the max 0.071-0.103, too close to the
// 0.1 held here), the textured room, two sets.
TEST(CalibrateExtrinsicsApi, CalibratesFromTwoSetsOfARunningDaemonToWithinATenthOfADegree) {
  TempDir dir("omnicap-calibrate-api");
  const std::string nominal = small_rig_file(dir, 16, 640);
  const fs::path truth = dir.path() / "truth.yaml";
  auto r = omnicap({"sim", "perturb", "--rig", nominal, "--rot-deg", "1", "--trans-mm", "4",
                    "--seed", "2", "--out", truth.string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto cfg = dir.write("omnicapd.yaml",
                             "rig: truth.yaml\nscene: " + source("config/scenes/textured.yaml") +
                                 "\npreview: { enabled: false }\n");
  const auto t0 = Clock::now();
  DaemonProcess daemon({"--config", cfg.string(), "--record-dir", (dir.path() / "takes").string(),
                        "--api", "127.0.0.1:0", "--fps", "4"});
  const int port = daemon.port();
  ASSERT_GT(port, 0) << daemon.log();
  ASSERT_TRUE(
      eventually([&] { return http(port, "GET", "/status").json()["state"] == "streaming"; }, 30s))
      << daemon.log();
  const double start_s = std::chrono::duration<double>(Clock::now() - t0).count();

  const fs::path out = dir.path() / "calibrated.yaml";
  r = omnicap({"calibrate", "extrinsics", "--rig", nominal, "--api", daemon.api(), "--sets", "2",
               "--out", out.string(), "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err << daemon.log();
  EXPECT_NE(r.err.find("set 1/2 from omnicapd at " + daemon.api()), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("set 2/2 from omnicapd at " + daemon.api() + " (one newer than set"),
            std::string::npos)
      << r.err;
  const json report = json::parse(r.out);
  EXPECT_EQ(report["sets"], 2);
  EXPECT_EQ(report["rig"], out.string());
  expect_extrinsics_report(report, 16);

  const auto calibrated = config::load_rig_file(out);
  const auto true_rig = config::load_rig_file(truth);
  const auto nominal_rig = config::load_rig_file(nominal);
  ASSERT_TRUE(calibrated && true_rig && nominal_rig);
  const auto errors = calib::rotation_differences_deg(*calibrated, *true_rig);
  const auto before = calib::rotation_differences_deg(*nominal_rig, *true_rig);
  const double worst = *std::max_element(errors.begin(), errors.end());
  std::printf(
      "daemon up in %.1f s; calibrated in %.1f s: max rotation error %.4f deg (nominal "
      "%.4f)\n",
      start_s, report["seconds"].get<double>(), worst,
      *std::max_element(before.begin(), before.end()));
  RecordProperty("max_rotation_error_deg", std::to_string(worst));
  EXPECT_LT(worst, 0.1);

  daemon.signal(SIGTERM);
  EXPECT_EQ(daemon.wait(30s), 0) << daemon.log();
}

}  // namespace
}  // namespace omnicap::test
