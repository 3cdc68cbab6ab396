// The control API's JSON for the daemon core's answers (status_json.h). Every field keeps the
// type it always had: a count is an integer, a rate or a time a floating-point number (0.0, not
// 0), an empty figure null.

#include "omnicap/daemon/status_json.h"

#include <algorithm>
#include <cstddef>
#include <string>

namespace omnicap::daemon {
namespace {

using json = nlohmann::json;

template <typename T>
json or_null(const std::optional<T>& value) {
  return value ? json(*value) : json(nullptr);
}

/// A camera's loss counters: every way the ring and the driver count a frame lost.
json losses_json(const pipeline::CameraStats& cs) {
  json missing = json::object();
  for (std::size_t k = 0; k < pipeline::kMemberStatusCount; ++k) {
    const auto status = static_cast<pipeline::MemberStatus>(k);
    if (status == pipeline::MemberStatus::present || status == pipeline::MemberStatus::stopped ||
        status == pipeline::MemberStatus::not_started) {
      continue;
    }
    missing[std::string(pipeline::to_string(status))] = cs.missing_by_status[k];
  }
  json driver = json::object();
  for (std::size_t k = 0; k < cs.driver_lost_by_reason.size(); ++k) {
    std::string reason(drivers::to_string(static_cast<drivers::LossReason>(k)));
    std::replace(reason.begin(), reason.end(), ' ', '_');
    driver[reason] = cs.driver_lost_by_reason[k];
  }
  return {{"missing_in_sets", missing},
          {"driver_lost", driver},
          {"id_gaps", cs.id_gaps},
          {"overflow", cs.overflow},
          {"late", cs.late},
          {"rejected", cs.rejected},
          {"duplicates", cs.duplicates},
          {"pool_exhausted", cs.pool_exhausted},
          {"buffers", cs.buffers},
          {"buffers_high_water", cs.buffers_high_water},
          {"queue_capacity", cs.queue_capacity},
          {"queue_high_water", cs.queue_high_water}};
}

json camera_json(const CameraStatus& c) {
  if (!c.open) {
    // Only what the rig file says: the figures of a camera that is not open are 0.
    return {{"id", c.id},  {"driver", c.driver}, {"state", c.state},        {"fps", 0.0},
            {"frames", 0}, {"drops", 0},         {"temperature_c", nullptr}};
  }
  return {{"id", c.id},
          {"driver", c.driver},
          {"state", c.state},
          {"fps", c.fps},
          {"frames", c.stats.frames},
          {"drops", c.drops},
          {"missing_in_sets", c.stats.missing_in_sets},
          {"losses", losses_json(c.stats)},
          {"connected", c.stats.connected},
          {"exposure_us", or_null(c.exposure_us)},
          {"temperature_c", or_null(c.temperature_c)}};
}

double ms(std::int64_t ns) {
  return static_cast<double>(ns) / 1e6;
}

json sets_json(const SetsStatus& s) {
  return {{"count", s.complete + s.incomplete},
          {"complete", s.complete},
          {"incomplete", s.incomplete},
          {"per_s", s.per_s},
          {"skew_p50_ms", ms(s.skew_p50_ns)},
          {"skew_p99_ms", ms(s.skew_p99_ns)},
          {"skew_max_ms", ms(s.skew_max_ns)},
          {"tolerance_ms", s.tolerance_ns ? json(ms(*s.tolerance_ns)) : json(nullptr)}};
}

json take_progress_json(const TakeProgress& t) {
  return {{"name", t.name},
          {"path", t.path},
          {"seconds", t.seconds},
          {"sets_written", t.counts.sets_written},
          {"frames_written", t.counts.frames_written},
          {"bytes_written", t.counts.bytes_written},
          {"segments", t.counts.segments},
          {"sets_lost", t.counts.sets_lost},
          {"failed", t.failed},
          {"error", t.error}};
}

json recorder_json(const RecorderStatus& r) {
  return {{"take", r.take ? take_progress_json(*r.take) : json(nullptr)},
          {"dir", r.dir},
          {"mb_per_s", r.mb_per_s},
          {"free_bytes", r.free_bytes},
          {"sets_dropped_by_ring", r.sets_dropped_by_ring},
          {"last_take", r.last_take ? take_summary_json(r.last_take) : json(nullptr)}};
}

json preview_json(const PreviewStatus& p) {
  return {{"enabled", p.enabled},
          {"scale", p.scale},
          {"rate_hz", p.rate_hz},
          {"ipd_mm", p.ipd_mm},
          {"quality", p.quality},
          {"renders", p.renders},
          {"sequence", p.sequence},
          {"width", p.width},
          {"height", p.height},
          {"render_ms", p.render_ms},
          {"reused_fraction", p.reused_fraction},
          {"sets_skipped", p.sets_skipped},
          {"eye_angle_deg", or_null(p.eye_angle_deg)},
          {"min_visible_depth_m", or_null(p.min_visible_depth_m)},
          {"shm", or_null(p.shm)},
          {"frames_published", p.frames_published},
          {"error", or_null(p.error)}};
}

json drift_json(const DriftCheckStatus& d) {
  json j = {{"enabled", d.enabled},
            {"interval_s", d.interval_s},
            {"threshold_px", d.threshold_px},
            {"checks", d.checks},
            {"last_check_age_s", nullptr},
            {"sequence", nullptr},
            {"seconds", nullptr},
            {"pairs", json::array()},
            {"suspects", json::array()},
            {"warnings", json::array()},
            {"error", nullptr},
            {"summary", d.summary}};
  if (!d.last) return j;
  const DriftCheckResult& last = *d.last;
  j["last_check_age_s"] = last.age_s;
  j["sequence"] = last.sequence;
  j["seconds"] = last.seconds;
  for (const PairDriftStatus& p : last.pairs) {
    j["pairs"].push_back({{"a", p.a},
                          {"b", p.b},
                          {"matches", p.matches},
                          {"vertical_residual_px", or_null(p.vertical_residual_px)},
                          {"exceeded", p.exceeded}});
  }
  j["suspects"] = last.suspects;
  j["warnings"] = last.warnings;
  j["error"] = or_null(last.error);
  return j;
}

}  // namespace

json status_json(const DaemonStatus& s) {
  json j;
  j["state"] = std::string(to_string(s.state));
  j["fault"] = or_null(s.fault);
  j["uptime_s"] = s.uptime_s;
  j["rig"] = {{"name", s.rig_name}, {"file", s.rig_file}, {"cameras", s.rig_cameras}};
  j["config"] = or_null(s.config);
  json cameras = json::array();
  for (const CameraStatus& c : s.cameras) cameras.push_back(camera_json(c));
  j["cameras"] = std::move(cameras);
  j["sets"] = sets_json(s.sets);
  j["clock"] =
      s.clock.open
          ? json{{"shared", s.clock.shared},
                 {"ptp", s.clock.ptp},
                 {"unlocked", s.clock.unlocked},
                 {"why", s.clock.why}}
          : json{{"shared", nullptr}, {"ptp", nullptr}, {"unlocked", json::array()}, {"why", ""}};
  j["recorder"] = recorder_json(s.recorder);
  j["preview"] = preview_json(s.preview);
  j["pipeline"] = {{"latency_ms", or_null(s.preview.latency_ms)}};
  j["drift"] = drift_json(s.drift);
  return j;
}

json take_summary_json(const std::optional<TakeSummary>& take) {
  if (!take) return json::object();
  json j = {{"take", take->name}, {"path", take->path}, {"seconds", take->seconds}};
  if (take->counts) {
    const TakeCounts& c = *take->counts;
    j.update({{"sets_written", c.sets_written},
              {"frames_written", c.frames_written},
              {"bytes_written", c.bytes_written},
              {"segments", c.segments},
              {"mb_per_s", take->mb_per_s},
              {"sets_lost", c.sets_lost}});
  }
  j.update({{"failed", take->failed}, {"error", take->error}});
  return j;
}

json take_started_json(const Daemon::TakeStarted& take) {
  return {{"take", take.name}, {"path", take.path}, {"state", "recording"}};
}

json feature_json(const Daemon::FeatureSet& feature) {
  return {{"camera", feature.camera}, {"name", feature.name}, {"value", feature.value}};
}

}  // namespace omnicap::daemon
