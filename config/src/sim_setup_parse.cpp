// parse_sim_setup: the sim setup file's structure (docs/sim-format.md) through the generic
// Reader, then check_sim_values for the values, located in the text.

#include <string>
#include <utility>
#include <vector>

#include <fmt/format.h>

#include "config_file.h"
#include "omnicap/config/sim_setup.h"
#include "sim_setup_internal.h"
#include "yaml_reader.h"

namespace omnicap::config {
namespace {

using detail::Field;
using detail::Fields;
using detail::Names;
using detail::Reader;

const Names kTopFields = {"sim", "cameras"};
const Names kSimFields = {"scene",          "time_s",
                          "cached_frames",  "cached_interval_s",
                          "supersample",    "transfer_latency_us",
                          "onboard_frames", "frame_id",
                          "trigger_lines",  "noise"};
const Names kFrameIdFields = {"first", "cycle"};
const Names kNoiseFields = {"enabled", "full_well_e", "read_noise_e", "variants", "seed"};
const Names kCameraFields = {"clock_offset_ms", "drift_ppm", "phase_us", "jitter_us", "faults"};
const Names kFaultNames = {"drop", "corrupt", "stall", "disconnect", "knock"};
const Names kCountedFaultFields = {"at_frame", "kind", "frames"};
const Names kTimedFaultFields = {"at_frame", "kind", "duration_ms"};
const Names kKnockFields = {"at_frame", "kind", "pitch_deg", "yaw_deg", "roll_deg"};

class SimReader {
 public:
  explicit SimReader(std::string_view source) : reader_(source), source_(source) {}

  Result<SimSetup> read(std::string_view text) {
    Field doc;
    OMNICAP_TRY(doc, reader_.document(text, "sim setup", kTopFields));
    Fields top;
    OMNICAP_TRY(top, reader_.map(doc, kTopFields));
    SimSetup setup;
    if (const Field* sim = top.find("sim")) {
      if (auto ok = read_sim(*sim, setup); !ok) return tl::unexpected(ok.error());
    }
    if (const Field* cameras = top.find("cameras")) {
      if (auto ok = read_cameras(*cameras, setup); !ok) return tl::unexpected(ok.error());
    }
    if (auto ok = detail::check_sim_values(setup); !ok) {
      return fail(reader_.locations.where(source_, ok.error().where), ok.error().reason);
    }
    return setup;
  }

 private:
  /// Sets `out` from field `name` of `fields` when it is given.
  template <typename T, typename Read>
  Result<void> optional(const Fields& fields, std::string_view name, T& out, Read read) {
    if (const Field* f = fields.find(name)) OMNICAP_TRY(out, read(*f));
    return {};
  }
  auto number() {
    return [this](const Field& f) { return reader_.number(f); };
  }
  auto integer(long long lo, long long hi) {
    return
        [this, lo, hi](const Field& f) -> Result<long long> { return reader_.integer(f, lo, hi); };
  }
  template <typename T>
  Result<void> whole(const Fields& fields, std::string_view name, T& out, long long lo,
                     long long hi) {
    long long value = static_cast<long long>(out);
    if (auto ok = optional(fields, name, value, integer(lo, hi)); !ok) return ok;
    out = static_cast<T>(value);
    return {};
  }

  Result<void> read_sim(const Field& f, SimSetup& s) {
    Fields fields;
    OMNICAP_TRY(fields, reader_.map(f, kSimFields));
    std::string scene;
    if (auto ok =
            optional(fields, "scene", scene, [this](const Field& v) { return reader_.string(v); });
        !ok) {
      return ok;
    }
    s.scene = scene;
    for (auto [name, out] :
         {std::pair{"time_s", &s.time_s}, std::pair{"cached_interval_s", &s.cached_interval_s},
          std::pair{"transfer_latency_us", &s.transfer_latency_us}}) {
      if (auto ok = optional(fields, name, *out, number()); !ok) return ok;
    }
    if (auto ok = whole(fields, "cached_frames", s.cached_frames, 1, 1000); !ok) return ok;
    if (auto ok = whole(fields, "supersample", s.supersample, 1, 16); !ok) return ok;
    if (auto ok = whole(fields, "onboard_frames", s.onboard_frames, 0, 1024); !ok) return ok;
    if (auto ok = whole(fields, "trigger_lines", s.trigger_lines, 0, 16); !ok) return ok;
    if (const Field* ids = fields.find("frame_id")) {
      Fields id_fields;
      OMNICAP_TRY(id_fields, reader_.map(*ids, kFrameIdFields));
      if (auto ok = whole(id_fields, "first", s.first_frame_id, 0, 1LL << 62); !ok) return ok;
      if (auto ok = whole(id_fields, "cycle", s.frame_id_cycle, 0, 1LL << 62); !ok) return ok;
    }
    if (const Field* noise = fields.find("noise")) {
      Fields n;
      OMNICAP_TRY(n, reader_.map(*noise, kNoiseFields));
      s.noise.enabled = true;  // giving a noise map turns it on, unless it says otherwise
      if (auto ok = optional(n, "enabled", s.noise.enabled,
                             [this](const Field& v) { return reader_.boolean(v); });
          !ok) {
        return ok;
      }
      if (auto ok = optional(n, "full_well_e", s.noise.full_well_e, number()); !ok) return ok;
      if (auto ok = optional(n, "read_noise_e", s.noise.read_noise_e, number()); !ok) return ok;
      if (auto ok = whole(n, "variants", s.noise.variants, 1, 64); !ok) return ok;
      if (auto ok = whole(n, "seed", s.noise.seed, 0, 1LL << 62); !ok) return ok;
    }
    return {};
  }

  Result<void> read_cameras(const Field& f, SimSetup& s) {
    if (!f.value.IsMap()) {
      return reader_.error(f.pos, f.path,
                           fmt::format("expected a map from camera id to its settings, got {}",
                                       detail::describe(f.value)));
    }
    // The ids are the rig's, so any name is allowed here; check_sim_setup matches them.
    Names ids;
    std::vector<std::string> id_texts;
    for (const auto& entry : f.value) {
      if (entry.first.IsScalar()) id_texts.push_back(entry.first.Scalar());
    }
    for (const std::string& id : id_texts) ids.push_back(id);
    Fields cameras;
    OMNICAP_TRY(cameras, reader_.map(f, ids));
    for (const Field& c : cameras.fields) {
      SimCameraSetup camera;
      camera.id = std::string(c.name);
      Fields fields;
      OMNICAP_TRY(fields, reader_.map(c, kCameraFields, fmt::format("camera {}", c.name)));
      for (auto [name, out] :
           {std::pair{"clock_offset_ms", &camera.clock_offset_ms},
            std::pair{"drift_ppm", &camera.drift_ppm}, std::pair{"phase_us", &camera.phase_us},
            std::pair{"jitter_us", &camera.jitter_us}}) {
        if (auto ok = optional(fields, name, *out, number()); !ok) return ok;
      }
      if (const Field* faults = fields.find("faults")) {
        std::vector<Field> list;
        OMNICAP_TRY(list, reader_.sequence(*faults, "faults"));
        for (const Field& fault : list) {
          SimFault parsed;
          OMNICAP_TRY(parsed, read_fault(fault));
          camera.faults.push_back(parsed);
        }
      }
      s.cameras.push_back(std::move(camera));
    }
    return {};
  }

  Result<SimFault> read_fault(const Field& f) {
    SimFault fault;
    if (!f.value.IsMap()) {
      return reader_.error(
          f.pos, f.path,
          fmt::format("expected a fault {{at_frame, kind, frames | duration_ms | pitch_deg, "
                      "yaw_deg, roll_deg}}, got {}",
                      detail::describe(f.value)));
    }
    // The kind decides the other fields; read it first.
    Fields any;
    OMNICAP_TRY(any, reader_.map(f, {"at_frame", "kind", "frames", "duration_ms", "pitch_deg",
                                     "yaw_deg", "roll_deg"}));
    const Field* kind = nullptr;
    OMNICAP_TRY(kind, reader_.required(any, "kind"));
    std::size_t index = 0;
    OMNICAP_TRY(index, reader_.choice(*kind, kFaultNames, "fault"));
    fault.kind = kAllSimFaultKinds[index];
    const bool timed = fault.kind == SimFaultKind::stall || fault.kind == SimFaultKind::disconnect;
    const bool knock = fault.kind == SimFaultKind::knock;
    Fields fields;
    OMNICAP_TRY(fields, reader_.map(f,
                                    knock   ? kKnockFields
                                    : timed ? kTimedFaultFields
                                            : kCountedFaultFields,
                                    fmt::format("a {} fault", kFaultNames[index])));
    const Field* at = nullptr;
    OMNICAP_TRY(at, reader_.required(fields, "at_frame"));
    long long at_frame = 0;
    OMNICAP_TRY(at_frame, reader_.integer(*at, 0, 1LL << 62));
    fault.at_frame = static_cast<std::uint64_t>(at_frame);
    if (knock) {
      for (const auto& [name, deg] :
           {std::pair{"pitch_deg", &fault.pitch_deg}, std::pair{"yaw_deg", &fault.yaw_deg},
            std::pair{"roll_deg", &fault.roll_deg}}) {
        if (const Field* field = fields.find(name)) OMNICAP_TRY(*deg, reader_.number(*field));
      }
    } else if (timed) {
      const Field* duration = nullptr;
      OMNICAP_TRY(duration, reader_.required(fields, "duration_ms"));
      OMNICAP_TRY(fault.duration_ms, reader_.number(*duration));
    } else if (auto ok = whole(fields, "frames", fault.frames, 1, 1'000'000); !ok) {
      return tl::unexpected(ok.error());
    }
    return fault;
  }

  Reader reader_;
  std::string_view source_;
};

}  // namespace

Result<SimSetup> parse_sim_setup(std::string_view yaml_text, std::string_view source_name) {
  return SimReader(source_name).read(yaml_text);
}

Result<SimSetup> load_sim_setup_file(const std::filesystem::path& path) {
  std::string text;
  OMNICAP_TRY(text, detail::read_config_file(path, "sim setup file"));
  SimSetup setup;
  OMNICAP_TRY(setup, parse_sim_setup(text, path.string()));
  if (!setup.scene.empty() && setup.scene.is_relative()) {
    setup.scene = path.parent_path() / setup.scene;
  }
  return setup;
}

}  // namespace omnicap::config
