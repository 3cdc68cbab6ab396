// The daemon config file (config/daemon_config.h): every field read, and a bad file refused
// with its location, field and reason, in process and by the real omnicapd (exit 2).

#include <gtest/gtest.h>

#include <string>

#include "daemon_support.h"
#include "omnicap/config/daemon_config.h"

namespace omnicap::test {
namespace {

using config::parse_daemon_config;

TEST(DaemonConfig, ReadsEveryField) {
  const auto c = parse_daemon_config(R"(rig: rigs/r.yaml
sim: sim.yaml
scene: s.yaml
simulate: true
cameras:
  fps: 12.5
  pixel_format: RGB8
  exposure_us: 5000
  gain_db: 2
  trigger: software
  trigger_line: 1
  width: 320
  height: 240
  buffers: 8
  ptp: true
  ptp_tolerance_us: 2.5
  ptp_lock_timeout_s: 7
  chunks: true
  action: { device_key: 7, group_key: 3, group_mask: 6, lead_ms: 50 }
  features:
    - { name: ExposureAuto, value: "Off" }
    - { camera: cam01, name: Gain, value: 3 }
recording:
  dir: /data/takes
  shards: [/data2, /data3]
  chunk_ms: 50
  split_mb: 1000
  split_seconds: 60
  backlog: 128
  compression: zstd
preview: { enabled: false, scale: 0.5, rate_hz: 4, ipd_mm: 60, quality: preview }
drift: { enabled: false, interval_s: 10, threshold_px: 0.75 }
api: { address: "0.0.0.0:9000", allow_remote: true, token: "0123456789abcdef", max_body_bytes: 4096 }
)",
                                     "d.yaml");
  ASSERT_TRUE(c) << c.error().message();
  EXPECT_EQ(c->rig, "rigs/r.yaml");
  EXPECT_TRUE(c->simulate);
  EXPECT_EQ(c->cameras.fps, 12.5);
  EXPECT_EQ(c->cameras.pixel_format, "RGB8");
  EXPECT_EQ(c->cameras.trigger, "software");
  EXPECT_EQ(c->cameras.buffers, 8u);
  EXPECT_TRUE(c->cameras.ptp);
  EXPECT_EQ(c->cameras.ptp_tolerance_us, 2.5);
  EXPECT_EQ(c->cameras.ptp_lock_timeout_s, 7);
  EXPECT_TRUE(c->cameras.chunks);
  EXPECT_FALSE(c->cameras.shared_clock);
  EXPECT_EQ(c->cameras.action, (config::DaemonCameraSettings::Action{7, 3, 6, 50}));
  ASSERT_EQ(c->cameras.features.size(), 2u);
  EXPECT_EQ(c->cameras.features[1], (config::FeatureSetting{"cam01", "Gain", "3"}));
  EXPECT_EQ(c->recording.dir, "/data/takes");
  EXPECT_EQ(c->recording.shards.size(), 2u);
  EXPECT_EQ(c->recording.backlog, 128u);
  EXPECT_EQ(c->recording.split_mb, 1000);
  EXPECT_EQ(c->recording.split_seconds, 60);
  EXPECT_EQ(c->recording.compression, "zstd");
  EXPECT_FALSE(c->preview.enabled);
  EXPECT_EQ(c->preview.scale, 0.5);
  EXPECT_EQ(c->preview.quality, "preview");
  EXPECT_EQ(c->drift, (config::DaemonDrift{false, 10, 0.75}));
  EXPECT_EQ(c->api.address, (config::ApiAddress{"0.0.0.0", 9000}));
  EXPECT_TRUE(c->api.allow_remote);
  EXPECT_EQ(c->api.max_body_bytes, 4096u);
}

TEST(DaemonConfig, DefaultsForWhatIsNotGiven) {
  const auto c = parse_daemon_config("rig: r.yaml\n", "d.yaml");
  ASSERT_TRUE(c) << c.error().message();
  EXPECT_EQ(c->api.address.text(), "127.0.0.1:8741");
  EXPECT_FALSE(c->api.allow_remote);
  EXPECT_TRUE(c->preview.enabled);
  EXPECT_FALSE(c->preview.scale) << "auto";
  EXPECT_FALSE(c->preview.rate_hz) << "auto";
  EXPECT_EQ(c->preview.quality, "balanced");
  EXPECT_EQ(c->drift, (config::DaemonDrift{true, 5, 1}));
  EXPECT_EQ(c->recording.dir, "takes");
  EXPECT_EQ(c->recording.compression, "none");
  EXPECT_EQ(c->cameras.fps, 30);
}

// The preview's scale and rate are `auto` (the daemon chooses: pipeline::automatic_preview_pace)
// unless given, and may be said so.
TEST(DaemonConfig, PreviewScaleAndRateAreAutoUnlessGiven) {
  const auto c =
      parse_daemon_config("rig: r.yaml\npreview: { scale: auto, rate_hz: 12 }\n", "d.yaml");
  ASSERT_TRUE(c) << c.error().message();
  EXPECT_FALSE(c->preview.scale);
  EXPECT_EQ(c->preview.rate_hz, 12);
  const auto bad = parse_daemon_config("rig: r.yaml\npreview: { scale: fast }\n", "d.yaml");
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message().find("d.yaml:2:19: preview.scale"), std::string::npos)
      << bad.error().message();
}

TEST(DaemonConfig, BadFilesAreRefusedWithFileLineFieldAndReason) {
  const std::pair<const char*, const char*> cases[] = {
      {"cameras: {}\n", "d.yaml:1:1: rig: missing required field 'rig'"},
      {"rig: r.yaml\npreview:\n  scale: 2\n",
       "d.yaml:3:10: preview.scale: must be auto or in (0, 1], got 2"},
      {"rig: r.yaml\ncameras:\n  fps: 0\n", "d.yaml:3:8: cameras.fps: must be in (0, 1000], got 0"},
      {"rig: r.yaml\ncameras:\n  pixel_format: Mono9\n",
       "d.yaml:3:17: cameras.pixel_format: unknown pixel format 'Mono9'"},
      {"rig: r.yaml\napi:\n  address: 127.0.0.1:99999\n",
       "d.yaml:3:12: api.address: '127.0.0.1:99999': the port must be a number in 0..65535"},
      {"rig: r.yaml\napi:\n  address: 0.0.0.0:8741\n",
       "d.yaml:3:12: api.address: 0.0.0.0:8741 is not a loopback address"},
      {"rig: r.yaml\napi:\n  address: 0.0.0.0:8741\n  allow_remote: true\n",
       "d.yaml:4:17: api.allow_remote: remote clients need a bearer token of at least 16"},
      {"rig: r.yaml\napi:\n  token: \"                \"\n",
       "d.yaml:3:10: api.token: has a whitespace or control character (at 0 of 16)"},
      {"rig: r.yaml\napi:\n  token: \"0123456789 abcdef\"\n",
       "d.yaml:3:10: api.token: has a whitespace or control character (at 10 of 17)"},
      {"rig: r.yaml\napi:\n  token: short\n",
       "d.yaml:3:10: api.token: needs a bearer token of at least 16 characters (api.token; it "
       "has 5)"},
      {"rig: r.yaml\napi:\n  loopback_without_token: true\n",
       "d.yaml:3:27: api.loopback_without_token: there is no api.token to go without"},
      {"rig: r.yaml\nrecordin:\n  dir: x\n",
       "d.yaml:2:1: recordin: unknown field 'recordin'; expected one of rig, sim, scene, simulate, "
       "cameras, recording, preview, drift, api (did you mean 'recording'?)"},
      {"rig: r.yaml\ndrift:\n  interval_s: 0.1\n",
       "d.yaml:3:15: drift.interval_s: must be in [1, 3600] seconds, got 0.1"},
      {"rig: r.yaml\ndrift: { threshold_px: 0 }\n",
       "d.yaml:2:24: drift.threshold_px: must be in (0, 100] pixels, got 0"},
      {"rig: r.yaml\ncameras:\n  buffers: 1\n",
       "d.yaml:3:12: cameras.buffers: must be an integer in [2, 4096], got 1"},
      {"rig: r.yaml\ncameras:\n  trigger: actions\n",
       "d.yaml:3:12: cameras.trigger: unknown trigger mode 'actions'"},
      {"rig: r.yaml\ncameras:\n  ptp_tolerance_us: 0\n",
       "d.yaml:3:21: cameras.ptp_tolerance_us: must be in (0, 1000000], got 0"},
      {"rig: r.yaml\ncameras:\n  ptp: true\n  shared_clock: true\n",
       "d.yaml:4:17: cameras.shared_clock: not with cameras.ptp"},
      {"rig: r.yaml\ncameras:\n  action: { group_mask: 0 }\n",
       "d.yaml:3:25: cameras.action.group_mask: must be an integer in [1, 4294967295], got 0"},
      {"rig: r.yaml\npreview:\n  quality: fast\n",
       "d.yaml:3:12: preview.quality: unknown quality 'fast'"},
      {"rig: r.yaml\nrecording:\n  compression: gzip\n",
       "d.yaml:3:16: recording.compression: unknown compression 'gzip'"},
  };
  for (const auto& [text, expected] : cases) {
    const auto c = parse_daemon_config(text, "d.yaml");
    ASSERT_FALSE(c) << text;
    EXPECT_EQ(c.error().message().rfind(expected, 0), 0u)
        << "got: " << c.error().message() << "\nexpected: " << expected;
  }
}

TEST(DaemonConfig, ApiAddresses) {
  EXPECT_EQ(config::parse_api_address("http://127.0.0.1:8741/", "--api")->port, 8741);
  EXPECT_EQ(config::parse_api_address("localhost:0", "--api")->host, "localhost");
  EXPECT_FALSE(config::parse_api_address("127.0.0.1", "--api"));
  EXPECT_FALSE(config::parse_api_address("example.com:80", "--api"));
  EXPECT_FALSE(config::parse_api_address("1.2.3.256:80", "--api"));
  EXPECT_TRUE(config::ApiAddress({"127.0.0.2", 1}).loopback());
  EXPECT_FALSE(config::ApiAddress({"192.0.2.1", 1}).loopback());
}

TEST(DaemonConfig, OmnicapdRefusesABadConfigWithItsLocationAndExit2) {
  TempDir dir;
  const auto path = dir.write("omnicapd.yaml", "rig: rig.yaml\npreview:\n  rate_hz: -1\n");
  const auto r = run_process(daemon_path(), {"--config", path.string()});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(
      r.err.find(path.string() + ":3:12: preview.rate_hz: must be auto or in (0, 60], got -1"),
      std::string::npos)
      << r.err;
  // A rig file that does not exist: named, exit 2, before anything starts.
  const auto missing = dir.write("m.yaml", "rig: nowhere.yaml\n");
  const auto m = run_process(daemon_path(), {"--config", missing.string()});
  EXPECT_EQ(m.exit_code, 2);
  EXPECT_NE(m.err.find("nowhere.yaml"), std::string::npos) << m.err;
  // Neither --config nor --rig.
  EXPECT_EQ(run_process(daemon_path(), {}).exit_code, 2);
}

}  // namespace
}  // namespace omnicap::test
