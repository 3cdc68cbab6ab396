// The daemon config file (daemon_config.h): its structure through the generic Reader, then the
// value checks, located in the text.

#include "omnicap/config/daemon_config.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <string>
#include <utility>

#include <fmt/format.h>

#include "config_file.h"
#include "yaml_reader.h"

namespace omnicap::config {
namespace {

using detail::Field;
using detail::Fields;
using detail::Names;
using detail::Reader;

const Names kTopFields = {"rig",       "sim",     "scene", "simulate", "cameras",
                          "recording", "preview", "drift", "api"};
const Names kDriftFields = {"enabled", "interval_s", "threshold_px"};
const Names kCameraFields = {"fps",          "pixel_format", "exposure_us", "gain_db",
                             "trigger",      "trigger_line", "width",       "height",
                             "buffers",      "features",     "ptp",         "ptp_tolerance_us",
                             "shared_clock", "chunks",       "action",      "ptp_lock_timeout_s"};
const Names kActionFields = {"device_key", "group_key", "group_mask", "lead_ms"};
const Names kFeatureFields = {"camera", "name", "value"};
const Names kRecordingFields = {"dir",           "shards",  "chunk_ms",   "split_mb",
                                "split_seconds", "backlog", "compression"};
// The names record/mcap_compression.h parses (config sits below record).
const Names kCompressions = {"none", "zstd", "lz4"};
const Names kPreviewFields = {"enabled", "scale", "rate_hz", "ipd_mm", "quality"};
// pipeline::parse_flow_preset's names (config sits below pipeline).
const Names kQualities = {"preview", "balanced", "best"};
const Names kApiFields = {"address", "allow_remote", "token", "loopback_without_token",
                          "max_body_bytes"};
const Names kPixelFormats = {"Mono8", "Mono16", "RGB8", "BayerRG8"};
const Names kTriggers = {"free-running", "software", "hardware", "action"};

std::string num(double v) {
  return fmt::format("{}", v);
}

class DaemonReader {
 public:
  explicit DaemonReader(std::string_view source) : reader_(source), source_(source) {}

  Result<DaemonConfig> read(std::string_view text) {
    Field doc;
    OMNICAP_TRY(doc, reader_.document(text, "daemon config", kTopFields));
    Fields top;
    OMNICAP_TRY(top, reader_.map(doc, kTopFields));
    DaemonConfig c;
    c.source = std::string(source_);
    const Field* rig = nullptr;
    OMNICAP_TRY(rig, reader_.required(top, "rig"));
    OMNICAP_TRY(c.rig, reader_.string(*rig));
    if (auto ok = path(top, "sim", c.sim); !ok) return tl::unexpected(ok.error());
    if (auto ok = path(top, "scene", c.scene); !ok) return tl::unexpected(ok.error());
    if (auto ok = boolean(top, "simulate", c.simulate); !ok) return tl::unexpected(ok.error());
    if (const Field* f = top.find("cameras")) {
      if (auto ok = read_cameras(*f, c.cameras); !ok) return tl::unexpected(ok.error());
    }
    if (const Field* f = top.find("recording")) {
      if (auto ok = read_recording(*f, c.recording); !ok) return tl::unexpected(ok.error());
    }
    if (const Field* f = top.find("preview")) {
      Fields p;
      OMNICAP_TRY(p, reader_.map(*f, kPreviewFields));
      if (auto ok = boolean(p, "enabled", c.preview.enabled); !ok)
        return tl::unexpected(ok.error());
      for (auto [name, out] :
           {std::pair{"scale", &c.preview.scale}, std::pair{"rate_hz", &c.preview.rate_hz}}) {
        if (auto ok = number_or_auto(p, name, *out); !ok) return tl::unexpected(ok.error());
      }
      if (auto ok = number(p, "ipd_mm", c.preview.ipd_mm); !ok) return tl::unexpected(ok.error());
      if (auto ok = choice(p, "quality", kQualities, "quality", c.preview.quality); !ok) {
        return tl::unexpected(ok.error());
      }
    }
    if (const Field* f = top.find("drift")) {
      Fields d;
      OMNICAP_TRY(d, reader_.map(*f, kDriftFields));
      if (auto ok = boolean(d, "enabled", c.drift.enabled); !ok) return tl::unexpected(ok.error());
      for (auto [name, out] : {std::pair{"interval_s", &c.drift.interval_s},
                               std::pair{"threshold_px", &c.drift.threshold_px}}) {
        if (auto ok = number(d, name, *out); !ok) return tl::unexpected(ok.error());
      }
    }
    if (const Field* f = top.find("api")) {
      if (auto ok = read_api(*f, c.api); !ok) return tl::unexpected(ok.error());
    }
    if (auto ok = check_daemon_config(c); !ok) {
      return fail(reader_.locations.where(source_, ok.error().where), ok.error().reason);
    }
    return c;
  }

 private:
  Result<void> number(const Fields& fields, std::string_view name, double& out) {
    if (const Field* f = fields.find(name)) OMNICAP_TRY(out, reader_.number(*f));
    return {};
  }
  // A number, or `auto` (none: chosen by the daemon).
  Result<void> number_or_auto(const Fields& fields, std::string_view name,
                              std::optional<double>& out) {
    const Field* f = fields.find(name);
    if (f == nullptr) return {};
    if (auto text = reader_.scalar_text(*f); text && *text == "auto") {
      out.reset();
      return {};
    }
    double value = 0;
    OMNICAP_TRY(value, reader_.number(*f));
    out = value;
    return {};
  }
  Result<void> boolean(const Fields& fields, std::string_view name, bool& out) {
    if (const Field* f = fields.find(name)) OMNICAP_TRY(out, reader_.boolean(*f));
    return {};
  }
  Result<void> string(const Fields& fields, std::string_view name, std::string& out) {
    if (const Field* f = fields.find(name)) OMNICAP_TRY(out, reader_.string(*f));
    return {};
  }
  Result<void> path(const Fields& fields, std::string_view name, std::filesystem::path& out) {
    std::string text;
    if (const Field* f = fields.find(name)) {
      OMNICAP_TRY(text, reader_.string(*f));
      out = text;
    }
    return {};
  }
  template <typename T>
  Result<void> whole(const Fields& fields, std::string_view name, T& out, long long lo,
                     long long hi) {
    if (const Field* f = fields.find(name)) {
      long long v = 0;
      OMNICAP_TRY(v, reader_.integer(*f, lo, hi));
      out = static_cast<T>(v);
    }
    return {};
  }
  Result<void> choice(const Fields& fields, std::string_view name, const Names& names,
                      std::string_view what, std::string& out) {
    if (const Field* f = fields.find(name)) {
      std::size_t i = 0;
      OMNICAP_TRY(i, reader_.choice(*f, names, what));
      out = std::string(names[i]);
    }
    return {};
  }

  Result<void> read_cameras(const Field& f, DaemonCameraSettings& c) {
    Fields fields;
    OMNICAP_TRY(fields, reader_.map(f, kCameraFields));
    for (auto [name, out] : {std::pair{"fps", &c.fps}, std::pair{"exposure_us", &c.exposure_us},
                             std::pair{"gain_db", &c.gain_db}}) {
      if (auto ok = number(fields, name, *out); !ok) return ok;
    }
    if (auto ok = choice(fields, "pixel_format", kPixelFormats, "pixel format", c.pixel_format);
        !ok) {
      return ok;
    }
    if (auto ok = choice(fields, "trigger", kTriggers, "trigger mode", c.trigger); !ok) return ok;
    if (auto ok = whole(fields, "trigger_line", c.trigger_line, 0, 15); !ok) return ok;
    if (auto ok = whole(fields, "width", c.width, 0, 1 << 16); !ok) return ok;
    if (auto ok = whole(fields, "height", c.height, 0, 1 << 16); !ok) return ok;
    if (auto ok = whole(fields, "buffers", c.buffers, 2, 4096); !ok) return ok;
    for (auto [name, out] : {std::pair{"ptp", &c.ptp}, std::pair{"shared_clock", &c.shared_clock},
                             std::pair{"chunks", &c.chunks}}) {
      if (auto ok = boolean(fields, name, *out); !ok) return ok;
    }
    if (auto ok = number(fields, "ptp_tolerance_us", c.ptp_tolerance_us); !ok) return ok;
    if (auto ok = number(fields, "ptp_lock_timeout_s", c.ptp_lock_timeout_s); !ok) return ok;
    if (const Field* action = fields.find("action")) {
      Fields af;
      OMNICAP_TRY(af, reader_.map(*action, kActionFields, "the action command settings"));
      constexpr long long kKeyMax = 0xffffffffLL;  // GVCP's keys are 32 bits
      if (auto ok = whole(af, "device_key", c.action.device_key, 0, kKeyMax); !ok) return ok;
      if (auto ok = whole(af, "group_key", c.action.group_key, 0, kKeyMax); !ok) return ok;
      if (auto ok = whole(af, "group_mask", c.action.group_mask, 1, kKeyMax); !ok) return ok;
      if (auto ok = whole(af, "lead_ms", c.action.lead_ms, 1, 10000); !ok) return ok;
    }
    if (const Field* features = fields.find("features")) {
      std::vector<Field> items;
      OMNICAP_TRY(items, reader_.sequence(*features, "features"));
      for (std::size_t i = 0; i < items.size(); ++i) {
        Fields ff;
        OMNICAP_TRY(ff, reader_.map(reader_.element(*features, i), kFeatureFields, "a feature"));
        FeatureSetting s;
        if (auto ok = string(ff, "camera", s.camera); !ok) return ok;
        const Field* name = nullptr;
        OMNICAP_TRY(name, reader_.required(ff, "name"));
        OMNICAP_TRY(s.name, reader_.string(*name));
        // A value may be written as a YAML number or bool: GenICam takes it as text anyway.
        if (const Field* value = ff.find("value"))
          OMNICAP_TRY(s.value, reader_.scalar_text(*value));
        c.features.push_back(std::move(s));
      }
    }
    return {};
  }

  Result<void> read_recording(const Field& f, DaemonRecording& r) {
    Fields fields;
    OMNICAP_TRY(fields, reader_.map(f, kRecordingFields));
    if (auto ok = path(fields, "dir", r.dir); !ok) return ok;
    if (auto ok = number(fields, "chunk_ms", r.chunk_ms); !ok) return ok;
    if (auto ok = number(fields, "split_mb", r.split_mb); !ok) return ok;
    if (auto ok = number(fields, "split_seconds", r.split_seconds); !ok) return ok;
    if (auto ok = whole(fields, "backlog", r.backlog, 1, 100000); !ok) return ok;
    if (auto ok = choice(fields, "compression", kCompressions, "compression", r.compression); !ok) {
      return ok;
    }
    if (const Field* shards = fields.find("shards")) {
      std::vector<Field> items;
      OMNICAP_TRY(items, reader_.sequence(*shards, "directories"));
      for (std::size_t i = 0; i < items.size(); ++i) {
        std::string text;
        OMNICAP_TRY(text, reader_.string(reader_.element(*shards, i)));
        r.shards.emplace_back(text);
      }
    }
    return {};
  }

  Result<void> read_api(const Field& f, DaemonApi& a) {
    Fields fields;
    OMNICAP_TRY(fields, reader_.map(f, kApiFields));
    if (const Field* address = fields.find("address")) {
      std::string text;
      OMNICAP_TRY(text, reader_.string(*address));
      auto parsed = parse_api_address(text, "");
      if (!parsed) {
        return reader_.error(address->pos, address->path, parsed.error().reason);
      }
      a.address = *parsed;
    }
    if (auto ok = boolean(fields, "allow_remote", a.allow_remote); !ok) return ok;
    if (auto ok = string(fields, "token", a.token); !ok) return ok;
    if (auto ok = boolean(fields, "loopback_without_token", a.loopback_without_token); !ok) {
      return ok;
    }
    if (auto ok = whole(fields, "max_body_bytes", a.max_body_bytes, 1024, 64LL << 20); !ok) {
      return ok;
    }
    return {};
  }

  Reader reader_;
  std::string_view source_;
};

bool all_digits(std::string_view s) {
  if (s.empty()) return false;
  for (char ch : s) {
    if (std::isdigit(static_cast<unsigned char>(ch)) == 0) return false;
  }
  return true;
}

/// Whether s is a dotted-quad IPv4 address.
bool ipv4(std::string_view s) {
  int parts = 0;
  while (true) {
    const auto dot = s.find('.');
    const std::string_view part = s.substr(0, dot);
    if (!all_digits(part) || part.size() > 3 || std::stoi(std::string(part)) > 255) return false;
    ++parts;
    if (dot == std::string_view::npos) break;
    s.remove_prefix(dot + 1);
  }
  return parts == 4;
}

}  // namespace

bool ApiAddress::loopback() const {
  return host == "localhost" || host.rfind("127.", 0) == 0;
}

Result<ApiAddress> parse_api_address(std::string_view text, std::string_view where) {
  std::string_view s = text;
  if (s.rfind("http://", 0) == 0) s.remove_prefix(7);
  if (!s.empty() && s.back() == '/') s.remove_suffix(1);
  const auto colon = s.rfind(':');
  const std::string shown(text);
  if (colon == std::string_view::npos) {
    return fail(std::string(where),
                fmt::format("'{}': expected HOST:PORT (127.0.0.1:{})", shown, kDefaultApiPort));
  }
  const std::string_view host = s.substr(0, colon);
  const std::string_view port = s.substr(colon + 1);
  if (!(host == "localhost" || ipv4(host))) {
    return fail(std::string(where),
                fmt::format("'{}': the host must be an IPv4 address or localhost", shown));
  }
  if (!all_digits(port) || port.size() > 5 || std::stoi(std::string(port)) > 65535) {
    return fail(std::string(where),
                fmt::format("'{}': the port must be a number in 0..65535", shown));
  }
  return ApiAddress{std::string(host), std::stoi(std::string(port))};
}

Result<void> check_daemon_config(const DaemonConfig& c) {
  if (c.rig.empty()) return fail("rig", "no rig file given");
  const DaemonCameraSettings& k = c.cameras;
  if (!(k.fps > 0 && k.fps <= 1000)) {
    return fail("cameras.fps", fmt::format("must be in (0, 1000], got {}", num(k.fps)));
  }
  if (!(k.exposure_us >= 0 && std::isfinite(k.exposure_us))) {
    return fail("cameras.exposure_us",
                fmt::format("must be >= 0 (0: half a frame), got {}", num(k.exposure_us)));
  }
  if (!std::isfinite(k.gain_db)) return fail("cameras.gain_db", "not finite");
  if (!(k.ptp_tolerance_us > 0 && k.ptp_tolerance_us <= 1e6)) {
    return fail("cameras.ptp_tolerance_us",
                fmt::format("must be in (0, 1000000], got {}", num(k.ptp_tolerance_us)));
  }
  if (!(k.ptp_lock_timeout_s >= 0 && k.ptp_lock_timeout_s <= 3600)) {
    return fail("cameras.ptp_lock_timeout_s",
                fmt::format("must be in [0, 3600] seconds, got {}", num(k.ptp_lock_timeout_s)));
  }
  if (k.ptp && k.shared_clock) {
    return fail("cameras.shared_clock",
                "not with cameras.ptp: PTP decides whether the clocks are one; give one");
  }
  for (std::size_t i = 0; i < k.features.size(); ++i) {
    if (k.features[i].name.empty()) {
      return fail(fmt::format("cameras.features[{}].name", i), "empty");
    }
  }
  const DaemonRecording& r = c.recording;
  if (r.dir.empty()) return fail("recording.dir", "empty");
  if (!(r.chunk_ms >= 1 && r.chunk_ms <= 10000)) {
    return fail("recording.chunk_ms",
                fmt::format("must be in [1, 10000], got {}", num(r.chunk_ms)));
  }
  if (!(r.split_mb >= 0 && std::isfinite(r.split_mb))) {
    return fail("recording.split_mb",
                fmt::format("must be >= 0 (0: never), got {}", num(r.split_mb)));
  }
  if (!(r.split_seconds >= 0 && std::isfinite(r.split_seconds))) {
    return fail("recording.split_seconds",
                fmt::format("must be >= 0 (0: never), got {}", num(r.split_seconds)));
  }
  const DaemonPreview& p = c.preview;
  if (p.scale && !(*p.scale > 0 && *p.scale <= 1)) {
    return fail("preview.scale", fmt::format("must be auto or in (0, 1], got {}", num(*p.scale)));
  }
  if (p.rate_hz && !(*p.rate_hz > 0 && *p.rate_hz <= 60)) {
    return fail("preview.rate_hz",
                fmt::format("must be auto or in (0, 60], got {}", num(*p.rate_hz)));
  }
  if (!(p.ipd_mm > 0 && p.ipd_mm <= 1000)) {
    return fail("preview.ipd_mm", fmt::format("must be in (0, 1000], got {}", num(p.ipd_mm)));
  }
  const DaemonDrift& d = c.drift;
  if (!(d.interval_s >= 1 && d.interval_s <= 3600)) {
    return fail("drift.interval_s",
                fmt::format("must be in [1, 3600] seconds, got {}", num(d.interval_s)));
  }
  if (!(d.threshold_px > 0 && d.threshold_px <= 100)) {
    return fail("drift.threshold_px",
                fmt::format("must be in (0, 100] pixels, got {}", num(d.threshold_px)));
  }
  const DaemonApi& a = c.api;
  if (!a.address.loopback() && !a.allow_remote) {
    return fail("api.address",
                fmt::format("{} is not a loopback address: other hosts could reach the API; set "
                            "api.allow_remote: true and an api.token to allow that",
                            a.address.text()));
  }
  // A header value loses its surrounding whitespace on the way, and a token of spaces guesses
  // itself: a token is 16 or more visible characters.
  const auto bad = std::find_if(a.token.begin(), a.token.end(), [](char ch) {
    const auto u = static_cast<unsigned char>(ch);
    return u <= 0x20 || u == 0x7f;
  });
  if (bad != a.token.end()) {
    return fail("api.token",
                fmt::format("has a whitespace or control character (at {} of {}): a token is "
                            "16 or more visible characters",
                            bad - a.token.begin(), a.token.size()));
  }
  if ((a.allow_remote || !a.token.empty()) && a.token.size() < 16) {
    return fail(a.token.empty() ? "api.allow_remote" : "api.token",
                fmt::format("{} a bearer token of at least 16 characters (api.token; it has {})",
                            a.allow_remote ? "remote clients need" : "needs", a.token.size()));
  }
  if (a.loopback_without_token && a.token.empty()) {
    return fail("api.loopback_without_token",
                "there is no api.token to go without: set one, or drop this field");
  }
  return {};
}

Result<DaemonConfig> parse_daemon_config(std::string_view yaml_text, std::string_view source_name) {
  return DaemonReader(source_name).read(yaml_text);
}

Result<DaemonConfig> load_daemon_config_file(const std::filesystem::path& path) {
  std::string text;
  OMNICAP_TRY(text, detail::read_config_file(path, "daemon config file"));
  DaemonConfig c;
  OMNICAP_TRY(c, parse_daemon_config(text, path.string()));
  const auto dir = path.parent_path();
  for (std::filesystem::path* p : {&c.rig, &c.sim, &c.scene, &c.recording.dir}) {
    if (!p->empty() && p->is_relative()) *p = dir / *p;
  }
  for (auto& s : c.recording.shards) {
    if (s.is_relative()) s = dir / s;
  }
  return c;
}

}  // namespace omnicap::config
