// A take's recorder options (daemon_parts.h): where it goes, how it is chunked, split and
// compressed, and the metadata records that make it self-describing (record/take_format.h:
// omnicap.rig, omnicap.config, omnicap.software). omnicap.config is a JSON text by the take
// format's definition: the one place the daemon core writes JSON, and none of it is the API's.

#include <cstdint>

#include <nlohmann/json.hpp>

#include "daemon_parts.h"
#include "omnicap/record/mcap_compression.h"
#include "omnicap/record/take_geometry.h"

namespace omnicap::daemon {

record::RecorderOptions take_recorder_options(const config::DaemonConfig& config,
                                              const config::Rig& rig,
                                              const std::filesystem::path& dir) {
  record::RecorderOptions o;
  o.take_dir = dir;
  o.shards = config.recording.shards;
  for (const auto& c : rig.cameras) o.camera_ids.push_back(c.id);
  o.chunk_ns = static_cast<std::int64_t>(config.recording.chunk_ms * 1e6);
  o.split_bytes = static_cast<std::uint64_t>(config.recording.split_mb * 1e6);
  o.split_ns = static_cast<std::int64_t>(config.recording.split_seconds * 1e9);
  // Checked when the config was read (recording.compression); none if it is not a name.
  o.compression =
      record::parse_compression(config.recording.compression).value_or(record::Compression::none);
  o.geometry = record::rig_geometry(rig);
  o.library = "omnicapd";
  o.metadata.push_back(
      {"omnicap.rig", {{"file", config.rig.string()}, {"yaml", config::rig_to_yaml(rig)}}});
  const auto& k = config.cameras;
  o.metadata.push_back({"omnicap.config",
                        {{"json", nlohmann::json{{"fps", k.fps},
                                                 {"pixel_format", k.pixel_format},
                                                 {"exposure_us", k.exposure_us},
                                                 {"gain_db", k.gain_db},
                                                 {"trigger", k.trigger},
                                                 {"width", k.width},
                                                 {"height", k.height},
                                                 {"buffers", k.buffers},
                                                 {"chunk_ms", config.recording.chunk_ms},
                                                 {"compression", config.recording.compression},
                                                 {"config", config.source}}
                                      .dump()}}});
  o.metadata.push_back({"omnicap.software", {{"tool", "omnicapd"}}});
  return o;
}

}  // namespace omnicap::daemon
