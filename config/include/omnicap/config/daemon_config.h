#pragma once
// The daemon config file (omnicapd --config FILE; docs/daemon.md documents every field): which
// rig to run and how (sim setup, scene, camera settings, GenICam features), where takes go, the
// live preview, and the control API's address and access. Every field but `rig` is optional;
// `omnicapd --rig RIG` runs on DaemonConfig{} with only the rig (and what the command line gives)
// set. A bad file is refused as a rig file is: "omnicapd.yaml:7:12: preview.scale: must be in
// (0, 1], got 2".
//
// Threading: every function here is pure or reads only the file it is given; any thread. A
// DaemonConfig is a plain value.

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "omnicap/core/error.h"

namespace omnicap::config {

/// Where the control API listens (or where a client finds it): an IPv4 address or "localhost",
/// and a port (0: any free one, for tests).
struct ApiAddress {
  std::string host = "127.0.0.1";
  int port = 8741;

  /// "127.0.0.1:8741".
  [[nodiscard]] std::string text() const { return host + ":" + std::to_string(port); }
  /// Whether host is a loopback address (127.0.0.0/8 or "localhost").
  [[nodiscard]] bool loopback() const;
  bool operator==(const ApiAddress&) const = default;
};

/// The default address of the API: 127.0.0.1:8741.
inline constexpr int kDefaultApiPort = 8741;

/// Parses "HOST:PORT" or "http://HOST:PORT" (a trailing "/" allowed). `where` names the option
/// or field in the error.
[[nodiscard]] Result<ApiAddress> parse_api_address(std::string_view text, std::string_view where);

/// A GenICam feature to set on the rig's Aravis cameras at start and on every reload: on one
/// camera (`camera` = its id) or on all of them (`camera` empty).
struct FeatureSetting {
  std::string camera;
  std::string name;
  std::string value;
  bool operator==(const FeatureSetting&) const = default;
};

/// How every camera streams (drivers::CameraConfig and the capture session's settings).
struct DaemonCameraSettings {
  double fps = 30;
  std::string pixel_format = "Mono8";  ///< Mono8, Mono16, RGB8, BayerRG8
  double exposure_us = 0;              ///< 0: half a frame, at most 10 ms
  double gain_db = 0;
  std::string trigger = "free-running";  ///< free-running, software, hardware, action
  int trigger_line = 0;
  int width = 0;  ///< 0: the sensor's
  int height = 0;
  std::uint32_t buffers = 32;
  std::vector<FeatureSetting> features;
  /// Aravis cameras: PTP, and the offset from the master within which a camera counts as locked.
  bool ptp = false;
  double ptp_tolerance_us = 5;
  /// How long the start waits for every PTP camera to lock before streaming without one clock.
  double ptp_lock_timeout_s = 20;
  /// Aravis cameras without PTP: their clocks are one already (drivers/aravis: shared_clock).
  bool shared_clock = false;
  /// Aravis cameras: chunk data (each frame's timestamp and frame id from the camera).
  bool chunks = false;
  /// trigger: action: the action command's keys and how far ahead each is sent.
  struct Action {
    std::uint32_t device_key = 1;
    std::uint32_t group_key = 1;
    std::uint32_t group_mask = 1;
    int lead_ms = 30;
    bool operator==(const Action&) const = default;
  };
  Action action;
  bool operator==(const DaemonCameraSettings&) const = default;
};

struct DaemonRecording {
  std::filesystem::path dir = "takes";  ///< takes go to dir/<name>
  std::vector<std::filesystem::path> shards;
  double chunk_ms = 100;
  /// Start a new segment past this size or age (0: never). A segment's MCAP summary (its chunk
  /// index) is held in memory until the segment closes: about 0.5 KB per chunk (measured), so a
  /// long take wants segments.
  double split_mb = 0;
  double split_seconds = 0;
  std::uint32_t backlog = 64;  ///< sets the ring holds for a recorder that falls behind
  /// Chunk compression of the takes: "none", "zstd" or "lz4" (record/mcap_compression.h).
  std::string compression = "none";
  bool operator==(const DaemonRecording&) const = default;
};

struct DaemonPreview {
  bool enabled = true;
  /// The renderer's working scale, (0, 1]; none (`auto`, the default): chosen from the rig's
  /// resolution and the host's cores (pipeline::automatic_preview_pace).
  std::optional<double> scale;
  /// Panoramas rendered per second at most, (0, 60]; none (`auto`): the rig's frame rate, at
  /// most 30.
  std::optional<double> rate_hz;
  double ipd_mm = 64;
  /// The renderer's quality preset (pipeline::FlowPreset's names): balanced, whose stereo
  /// matching keeps near objects, affordable live because the preview keeps what did not change
  /// (pipeline::LivePreviewOptions::quality).
  std::string quality = "balanced";
  bool operator==(const DaemonPreview&) const = default;
};

/// The drift check on set (docs/calibration.md, "Drift on set"): the rig in use against the
/// cameras' images, every interval_s, on a thread of its own while the cameras stream.
struct DaemonDrift {
  bool enabled = true;
  double interval_s = 5;    ///< between checks, [1, 3600]
  double threshold_px = 1;  ///< a ring pair's vertical residual that warns, (0, 100]
  bool operator==(const DaemonDrift&) const = default;
};

struct DaemonApi {
  ApiAddress address;
  /// Clients from other hosts are refused unless this is set; then they need the token.
  bool allow_remote = false;
  /// The bearer token clients send (Authorization: Bearer ...): once set, every client, loopback
  /// included; at least 16 characters, none of them whitespace or control characters.
  std::string token;
  /// Lets loopback clients in without the token (an explicit opt-out; remote ones still need it).
  bool loopback_without_token = false;
  std::size_t max_body_bytes = 64 * 1024;
  bool operator==(const DaemonApi&) const = default;
};

struct DaemonConfig {
  std::filesystem::path rig;  ///< the rig file (required in a config file)
  std::filesystem::path sim;  ///< sim setup file (optional)
  std::filesystem::path scene;
  bool simulate = false;  ///< run every camera on the sim (a rehearsal)
  DaemonCameraSettings cameras;
  DaemonRecording recording;
  DaemonPreview preview;
  DaemonDrift drift;
  DaemonApi api;
  std::string source;  ///< the file it came from, for messages; empty when built in code
  bool operator==(const DaemonConfig&) const = default;
};

/// Parses and validates a daemon config's text. Relative paths are kept as written. Pure.
[[nodiscard]] Result<DaemonConfig> parse_daemon_config(std::string_view yaml_text,
                                                       std::string_view source_name);

/// Reads and parses the file at `path` (at most 16 MiB); relative paths in it (rig, sim, scene,
/// recording dir and shards) are made relative to the file's folder. Reads only.
[[nodiscard]] Result<DaemonConfig> load_daemon_config_file(const std::filesystem::path& path);

/// The values checks of a config built in code (omnicapd --rig): the same as the file's, named
/// by field path. Pure.
[[nodiscard]] Result<void> check_daemon_config(const DaemonConfig& config);

}  // namespace omnicap::config
