// The real omnicapd on a small sim rig, driven through the omnicap CLI as an operator drives
// it: status, record start/stop, the take verified, a snapshot of the preview panorama, SIGHUP
// (reload) and SIGTERM (the open take finalized, exit 0), with the notify protocol checked on a
// unixgram socket playing systemd.

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <csignal>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "daemon_support.h"
#include "omnicap/pipeline/live_preview.h"
#include "omnicap/pipeline/omnistereo_renderer.h"
#include "support/small_disk.h"

namespace omnicap::test {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;
using namespace std::chrono_literals;

/// The preview panorama's size for the rig at `scale`, from the renderer itself: (width, left
/// height + right height).
cv::Size expected_snapshot(const std::string& rig_path, double scale) {
  const auto rig = config::load_rig_file(rig_path);
  pipeline::RenderSettings s;
  s.quality = pipeline::FlowPreset::preview;
  s.scale = scale;
  const auto r = pipeline::OmnistereoRenderer::create(*rig, s);
  EXPECT_TRUE(r) << r.error().message();
  return {(*r)->slice_size().width, 2 * (*r)->slice_size().height};
}

/// The preview's scale where the config leaves it `auto`: what the daemon chooses on this host.
double automatic_scale(const std::string& rig_path) {
  const auto rig = config::load_rig_file(rig_path);
  return pipeline::automatic_preview_pace(*rig, 30,
                                          std::max(1U, std::thread::hardware_concurrency()))
      .scale;
}

json verify(const fs::path& take) {
  const auto r = omnicap({"take", "verify", take.string(), "--json"});
  return json::parse(r.out, nullptr, false);
}

bool has_partial(const fs::path& dir) {
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    if (e.path().string().find(".partial") != std::string::npos) return true;
  }
  return false;
}

std::uint64_t sets_written(const std::string& api) {
  const json s = status_of(api);
  if (!s.is_object() || s["recorder"]["take"].is_null()) return 0;
  return s["recorder"]["take"]["sets_written"].get<std::uint64_t>();
}

TEST(DaemonCli, StreamsRecordsSnapshotsAndFinalizesTheTakeOnSigterm) {
  TempDir dir;
  const std::string rig = small_rig_file(dir);
  const fs::path takes = dir.path() / "takes";
  NotifySocket notify(dir.path() / "notify.sock");
  DaemonProcess d(
      {"--rig", rig, "--record-dir", takes.string(), "--api", "127.0.0.1:0", "--fps", "15"},
      {"NOTIFY_SOCKET=" + notify.path()});
  ASSERT_TRUE(notify.wait_for("READY=1", 30s)) << d.log();
  const std::string api = d.api();

  // Streaming: every camera at about its frame rate, nothing dropped.
  json s;
  ASSERT_TRUE(eventually(
      [&] {
        s = status_of(api);
        return s.is_object() && s["cameras"][7]["fps"].get<double>() > 10;
      },
      5s))
      << s.dump() << d.log();
  EXPECT_EQ(s["state"], "streaming");
  ASSERT_EQ(s["cameras"].size(), 8u);
  for (const json& c : s["cameras"]) {
    EXPECT_EQ(c["state"], "streaming") << c.dump();
    EXPECT_NEAR(c["fps"].get<double>(), 15, 3) << c.dump();
    EXPECT_EQ(c["drops"], 0) << c.dump();
  }
  EXPECT_GT(s["sets"]["count"].get<int>(), 0);
  EXPECT_TRUE(s["recorder"]["take"].is_null());
  EXPECT_GT(s["recorder"]["free_bytes"].get<double>(), 0);
  const auto human = omnicap({"status", "--api", api});
  EXPECT_EQ(human.exit_code, 0) << human.err;
  EXPECT_NE(human.out.find(": streaming"), std::string::npos) << human.out;
  EXPECT_NE(human.out.find("cam07"), std::string::npos) << human.out;

  // A take, started and stopped through the CLI, that verifies.
  const auto started = omnicap({"record", "start", "t1", "--api", api});
  ASSERT_EQ(started.exit_code, 0) << started.err;
  EXPECT_NE(started.out.find("recording take t1 into " + (takes / "t1").string()),
            std::string::npos)
      << started.out;
  EXPECT_EQ(status_of(api)["state"], "recording");
  ASSERT_TRUE(eventually([&] { return sets_written(api) >= 15; }, 10s)) << d.log();
  const auto stopped = omnicap({"record", "stop", "--json", "--api", api});
  ASSERT_EQ(stopped.exit_code, 0) << stopped.err;
  const json take = json::parse(stopped.out);
  EXPECT_GE(take["sets_written"].get<int>(), 15);
  EXPECT_EQ(take["sets_lost"], 0);
  EXPECT_EQ(take["failed"], false);
  const json v = verify(takes / "t1");
  EXPECT_EQ(v["ok"], true) << v.dump();
  EXPECT_EQ(v["cameras"], 8);
  expect_nothing_lost_by_the_recorder(v, takes / "t1");
  EXPECT_EQ(v["sets"], take["sets_written"]);
  EXPECT_FALSE(has_partial(takes / "t1"));
  EXPECT_EQ(status_of(api)["state"], "streaming");

  // The preview panorama: a PNG of the renderer's size at the scale `auto` chose, not blank; a
  // JPEG.
  const fs::path png = dir.path() / "snap.png";
  const auto snap = omnicap({"snapshot", png.string(), "--api", api});
  ASSERT_EQ(snap.exit_code, 0) << snap.err;
  const cv::Mat image = cv::imread(png.string(), cv::IMREAD_UNCHANGED);
  ASSERT_FALSE(image.empty());
  EXPECT_EQ(image.size(), expected_snapshot(rig, automatic_scale(rig)));
  cv::Scalar mean, stddev;
  cv::meanStdDev(image, mean, stddev);
  EXPECT_GT(stddev[0], 1.0) << "a blank panorama";
  const json ps = status_of(api)["preview"];
  EXPECT_EQ(ps["width"], image.cols);
  EXPECT_EQ(ps["height"], image.rows);
  EXPECT_EQ(ps["quality"], "balanced") << "the preview's default";
  EXPECT_FALSE(status_of(api)["pipeline"]["latency_ms"].is_null());
  const fs::path jpg = dir.path() / "snap.jpg";
  ASSERT_EQ(omnicap({"snapshot", jpg.string(), "--api", api}).exit_code, 0);
  EXPECT_EQ(cv::imread(jpg.string()).cols, image.cols);
  EXPECT_EQ(omnicap({"snapshot", (dir.path() / "snap.gif").string(), "--api", api}).exit_code, 2);

  // SIGTERM while recording: the take is finalized, exit 0, STOPPING=1 after READY=1.
  ASSERT_EQ(omnicap({"record", "start", "t2", "--api", api}).exit_code, 0);
  ASSERT_TRUE(eventually([&] { return sets_written(api) >= 5; }, 10s));
  d.signal(SIGTERM);
  EXPECT_EQ(d.wait(30s), 0) << d.log();
  ASSERT_TRUE(notify.wait_for("STOPPING=1", 1s));
  EXPECT_LT(*notify.index_of("READY=1"), *notify.index_of("STOPPING=1"));
  const json v2 = verify(takes / "t2");
  EXPECT_EQ(v2["ok"], true) << v2.dump();
  EXPECT_GE(v2["sets"].get<int>(), 5);
  expect_nothing_lost_by_the_recorder(v2, takes / "t2");
  EXPECT_FALSE(has_partial(takes / "t2"));
  EXPECT_NE(d.log().find("take 't2' closed"), std::string::npos) << d.log();
}

TEST(DaemonCli, SighupReloadsWhatItCanAndNamesWhatNeedsARestart) {
  TempDir dir;
  const std::string rig = small_rig_file(dir);
  auto write_config = [&](const std::string& extra) {
    return dir.write("omnicapd.yaml",
                     "rig: rig.yaml\ncameras:\n  fps: 10\nrecording:\n  dir: takes\n" + extra);
  };
  const fs::path cfg = write_config("preview:\n  scale: 0.25\napi:\n  address: 127.0.0.1:0\n");
  NotifySocket notify(dir.path() / "notify.sock");
  // A watchdog of 0.6 s: WATCHDOG=1 must come at least every 0.3 s.
  DaemonProcess d({"--config", cfg.string()},
                  {"NOTIFY_SOCKET=" + notify.path(), "WATCHDOG_USEC=600000"});
  ASSERT_TRUE(notify.wait_for("READY=1", 30s)) << d.log();
  const std::string api = d.api();
  const std::size_t ready = *notify.index_of("READY=1");
  const auto ready_at = Clock::now();
  // A rate, measured on purpose: pinging at half the watchdog period (0.3 s), six pings come in
  // 1.5-1.8 s. The bound, 2.7 s, leaves about a second for a loaded machine, yet a daemon that
  // pinged only once a period (0.6 s, too late for systemd) needs 3 s and fails it; the wait
  // ends at the sixth ping.
  int watchdogs = 0;
  const bool pinged = eventually(
      [&] {
        notify.wait_for("never", 10ms);  // take what came meanwhile
        watchdogs = 0;
        for (std::size_t i = ready; i < notify.messages.size(); ++i) {
          watchdogs += notify.messages[i] == "WATCHDOG=1" ? 1 : 0;
        }
        return watchdogs >= 6;
      },
      kWaitDeadline);
  const auto took = std::chrono::duration_cast<std::chrono::milliseconds>(Clock::now() - ready_at);
  ASSERT_TRUE(pinged) << watchdogs << " WATCHDOG=1 in " << kWaitDeadline.count() << " ms";
  EXPECT_LE(took, 2700ms) << "6 WATCHDOG=1 took " << took.count() << " ms with WatchdogSec=0.6";

  ASSERT_TRUE(eventually([&] { return status_of(api)["preview"]["width"].get<int>() > 0; }, 10s));
  EXPECT_EQ(status_of(api)["preview"]["width"], expected_snapshot(rig, 0.25).width);

  // The preview scale and quality reload; a new API address needs a restart (the old one goes
  // on).
  write_config("preview:\n  scale: 0.5\n  quality: preview\napi:\n  address: 127.0.0.1:1\n");
  d.signal(SIGHUP);
  ASSERT_TRUE(notify.wait_for("RELOADING=1", 5s)) << d.log();
  const std::size_t reloading = *notify.index_of("RELOADING=1");
  ASSERT_TRUE(eventually(
      [&] {
        return notify.index_of("READY=1", reloading + 1).has_value() ||
               (notify.wait_for("never", 10ms), false);
      },
      5s));
  const cv::Size bigger = expected_snapshot(rig, 0.5);
  ASSERT_TRUE(eventually([&] { return status_of(api)["preview"]["width"] == bigger.width; }, 10s))
      << d.log();
  EXPECT_EQ(status_of(api)["preview"]["scale"], 0.5);
  EXPECT_EQ(status_of(api)["preview"]["quality"], "preview");
  const std::string log = d.log();
  EXPECT_NE(log.find("SIGHUP: reloaded preview"), std::string::npos) << log;
  EXPECT_NE(log.find("SIGHUP: api.address (127.0.0.1:0 -> 127.0.0.1:1) changed: needs a restart"),
            std::string::npos)
      << log;
  const fs::path png = dir.path() / "snap.png";
  ASSERT_EQ(omnicap({"snapshot", png.string(), "--api", api}).exit_code, 0);
  EXPECT_EQ(cv::imread(png.string(), cv::IMREAD_UNCHANGED).size(), bigger);

  // A broken config on reload: said, and the running one kept.
  dir.write("omnicapd.yaml", "rig: rig.yaml\npreview:\n  scale: 7\n");
  d.signal(SIGHUP);
  ASSERT_TRUE(eventually(
      [&] { return d.log().find("keeping the running config") != std::string::npos; }, 5s));
  EXPECT_NE(d.log().find("preview.scale: must be auto or in (0, 1], got 7"), std::string::npos);
  EXPECT_EQ(status_of(api)["state"], "streaming");
  EXPECT_EQ(status_of(api)["preview"]["scale"], 0.5);

  notify.wait_for("never", 10ms);  // empty the queue, so STOPPING=1 finds room
  d.signal(SIGTERM);
  EXPECT_EQ(d.wait(30s), 0) << d.log();
  EXPECT_TRUE(notify.wait_for("STOPPING=1", 1s));
}

/// The daemon's preview channel from /status once it has published a frame ("" if not in time).
std::string published_segment(const std::string& api) {
  std::string name;
  eventually(
      [&] {
        const json s = status_of(api);
        if (!s.is_object() || !s["preview"]["shm"].is_string() ||
            s["preview"]["frames_published"].get<int>() < 1) {
          return false;
        }
        name = s["preview"]["shm"].get<std::string>();
        return true;
      },
      30s);
  return name;
}

TEST(DaemonCli, AKilledDaemonsPreviewSegmentIsRemovedAtTheNextStartAndALiveOneIsKept) {
  TempDir dir;
  const std::string rig = small_rig_file(dir);
  const auto args = [&](const std::string& takes) {
    return std::vector<std::string>{
        "--rig", rig,           "--record-dir", (dir.path() / takes).string(),
        "--api", "127.0.0.1:0", "--fps",        "10"};
  };
  // One that runs throughout, and one that is killed: both on ports of their own.
  DaemonProcess live(args("live"));
  const std::string live_api = live.api();
  const std::string live_name = published_segment(live_api);
  ASSERT_FALSE(live_name.empty()) << live.log();
  const fs::path live_path = "/dev/shm" + live_name;
  std::string killed_name;
  int killed_pid = 0;
  {
    DaemonProcess killed(args("killed"));
    killed_name = published_segment(killed.api());
    ASSERT_FALSE(killed_name.empty()) << killed.log();
    killed_pid = killed.pid();
    killed.signal(SIGKILL);
    EXPECT_EQ(killed.wait(10s), 128 + SIGKILL);
  }
  ASSERT_NE(killed_name, live_name);
  const fs::path killed_path = "/dev/shm" + killed_name;
  EXPECT_TRUE(fs::exists(killed_path)) << "SIGKILL leaves the segment behind";

  // The next daemon, on yet another port, removes it at its start and says so; the live one's
  // segment stays, and its daemon goes on publishing into it.
  DaemonProcess next(args("next"));
  const std::string next_api = next.api();
  ASSERT_TRUE(eventually([&] { return !fs::exists(killed_path); }, 20s)) << next.log();
  const std::string said = fmt::format(
      "preview: removed the stale shared-memory segment {} (writer pid {}): its writer, pid {}, "
      "is gone",
      killed_path.string(), killed_pid, killed_pid);
  EXPECT_NE(next.log().find(said), std::string::npos) << next.log();
  EXPECT_EQ(next.log().find(live_path.string()), std::string::npos) << next.log();
  EXPECT_TRUE(fs::exists(live_path));
  const int before = status_of(live_api)["preview"]["frames_published"].get<int>();
  EXPECT_TRUE(eventually(
      [&] {
        const json s = status_of(live_api);
        return s["preview"]["shm"] == live_name &&
               s["preview"]["frames_published"].get<int>() > before;
      },
      10s))
      << live.log();
  const std::string next_name = published_segment(next_api);
  EXPECT_FALSE(next_name.empty()) << next.log();
  EXPECT_TRUE(fs::exists("/dev/shm" + next_name));
  // Stopped cleanly, each unlinks its own.
  for (DaemonProcess* d : {&live, &next}) {
    d->signal(SIGTERM);
    EXPECT_EQ(d->wait(30s), 0) << d->log();
  }
  EXPECT_FALSE(fs::exists(live_path));
  EXPECT_FALSE(fs::exists("/dev/shm" + next_name));
}

TEST(DaemonCli, EveryLostFrameIsLoggedWithItsCameraAndCause) {
  TempDir dir;
  small_rig_file(dir, 8, 64);
  // cam03's driver thread held back 500 ms (its frames come late, in a burst: a starved
  // thread), cam05 losing 3 frames before the host has them (ids skipped), cam06 reporting one
  // incomplete transfer.
  dir.write("sim.yaml",
            "sim: { onboard_frames: 64 }\n"
            "cameras:\n"
            "  cam03: { faults: [{ at_frame: 40, kind: stall, duration_ms: 500 }] }\n"
            "  cam05: { faults: [{ at_frame: 40, kind: drop, frames: 3 }] }\n"
            "  cam06: { faults: [{ at_frame: 40, kind: corrupt, frames: 1 }] }\n");
  const fs::path cfg = dir.write("omnicapd.yaml",
                                 "rig: rig.yaml\nsim: sim.yaml\ncameras: {fps: 20}\n"
                                 "recording: {dir: takes}\napi: {address: \"127.0.0.1:0\"}\n");
  DaemonProcess d({"--config", cfg.string()});
  const std::string api = d.api();
  json s;
  ASSERT_TRUE(eventually(
      [&] {
        s = status_of(api);
        return s.is_object() && s["cameras"][3]["losses"]["late"].get<int>() > 0 &&
               s["cameras"][5]["missing_in_sets"].get<int>() >= 3 &&
               s["cameras"][6]["missing_in_sets"].get<int>() >= 1;
      },
      30s))
      << s.dump() << d.log();
  // The counters say why, camera by camera.
  const json& stalled = s["cameras"][3]["losses"];
  EXPECT_GT(stalled["missing_in_sets"]["timeout"].get<int>(), 0) << stalled.dump();
  const json& dropped = s["cameras"][5]["losses"];
  // Its next frame comes 4 periods on: the first set without it may be past its deadline by
  // then (timeout), the rest are known lost from the ids.
  EXPECT_GE(dropped["missing_in_sets"]["lost"].get<int>(), 2) << dropped.dump();
  EXPECT_EQ(dropped["missing_in_sets"]["lost"].get<int>() +
                dropped["missing_in_sets"]["timeout"].get<int>(),
            3)
      << dropped.dump();
  EXPECT_EQ(dropped["id_gaps"], 3) << dropped.dump();
  const json& corrupt = s["cameras"][6]["losses"];
  EXPECT_EQ(corrupt["driver_lost"]["incomplete_transfer"], 1) << corrupt.dump();
  for (int c : {0, 1, 2, 4, 7}) {
    EXPECT_EQ(s["cameras"][c]["missing_in_sets"], 0) << s["cameras"][c].dump();
  }
  // ...and so does the log, with the uptime, within a poll (a second) of the loss.
  std::string log;
  ASSERT_TRUE(eventually(
      [&] {
        log = d.log();
        return log.find("cam06: frames lost") != std::string::npos &&
               log.find("(late)") != std::string::npos;
      },
      5s))
      << log;
  EXPECT_NE(log.find("cam03: frames lost in the "), std::string::npos) << log;
  // At 20 fps the deadline is 3 frames (150 ms), at least 100 ms (CaptureSession).
  EXPECT_NE(log.find("published without it after their 150 ms deadline (timeout"),
            std::string::npos)
      << log;
  EXPECT_NE(log.find("came after their set was published (late)"), std::string::npos) << log;
  EXPECT_NE(log.find("cam05: frames lost in the "), std::string::npos) << log;
  EXPECT_NE(log.find("set(s) without it: its frame ids skipped them"), std::string::npos) << log;
  EXPECT_NE(log.find("3 frame id(s) missing"), std::string::npos) << log;
  EXPECT_NE(log.find("the driver lost 1 frame(s): incomplete"), std::string::npos) << log;
  EXPECT_EQ(log.find("cam00: frames lost"), std::string::npos) << log;
  d.signal(SIGTERM);
  EXPECT_EQ(d.wait(30s), 0) << d.log();
}

TEST(DaemonCli, AFullDiskIsAFaultThatSaysWhyAndTheTakeIsStillClosed) {
  if (::geteuid() != 0) GTEST_SKIP() << "mounting a small tmpfs needs root";
  TempDir dir;
  SmallDisk disk(dir.path() / "disk", "3m");
  ASSERT_TRUE(disk.ok());
  small_rig_file(dir, 4, 64);
  // 4 x 64x64 RGB8 at 50 fps: 2.5 MB/s, the 3 MB disk is full in about a second.
  const fs::path cfg = dir.write("omnicapd.yaml",
                                 "rig: rig.yaml\ncameras: {fps: 50, pixel_format: RGB8}\n"
                                 "recording: {dir: disk/takes}\napi: {address: \"127.0.0.1:0\"}\n");
  DaemonProcess d({"--config", cfg.string()});
  const std::string api = d.api();
  ASSERT_TRUE(eventually([&] { return status_of(api)["state"] == "streaming"; }, 20s)) << d.log();
  ASSERT_EQ(omnicap({"record", "start", "full", "--api", api}).exit_code, 0);
  json s;
  ASSERT_TRUE(eventually(
      [&] {
        s = status_of(api);
        return s.is_object() && s["state"] == "fault";
      },
      15s))
      << s.dump() << d.log();
  EXPECT_NE(s["fault"].get<std::string>().find("No space left on device"), std::string::npos)
      << s.dump();
  EXPECT_TRUE(s["recorder"]["take"].is_null());  // closed on the way into the fault
  EXPECT_EQ(s["recorder"]["last_take"]["failed"], true);
  const auto again = omnicap({"record", "start", "again", "--api", api});
  EXPECT_EQ(again.exit_code, 2);
  EXPECT_NE(again.err.find("the daemon is fault"), std::string::npos) << again.err;
  const auto human = omnicap({"status", "--api", api});
  EXPECT_NE(human.out.find(": fault (recorder: writing stopped"), std::string::npos) << human.out;
  const json v = verify(dir.path() / "disk" / "takes" / "full");
  EXPECT_EQ(v["ok"], true) << v.dump();  // every segment closed and whole, the loss counted
  EXPECT_GT(v["lost"].get<int>(), 0) << v.dump();
  d.signal(SIGTERM);
  EXPECT_EQ(d.wait(30s), 0) << d.log();
}

}  // namespace
}  // namespace omnicap::test
