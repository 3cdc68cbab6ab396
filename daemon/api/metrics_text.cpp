// GET /metrics in the Prometheus text format (metrics_text.h). Counters for what only grows (a
// restart of the cameras or the daemon resets them, which rate() allows for); rates are left to
// rate(); skew and latency as histograms.

#include "omnicap/daemon/metrics_text.h"

#include <sys/resource.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include <fmt/format.h>

namespace omnicap::daemon {
namespace {

namespace fs = std::filesystem;

std::string metric_line(const std::string& name, const std::string& labels, double value) {
  return fmt::format("{}{}{} {}\n", name, labels.empty() ? "" : "{",
                     labels.empty() ? "" : labels + "}",
                     std::isfinite(value) ? fmt::format("{}", value) : std::string("NaN"));
}

/// A Prometheus histogram family's samples: cumulative `le` buckets, `_sum`, `_count`.
std::string histogram_lines(const std::string& name,
                            const pipeline::BoundedHistogram::Snapshot& h) {
  std::string out;
  for (std::size_t b = 0; b < h.bounds_ns.size(); ++b) {
    out += metric_line(name + "_bucket",
                       fmt::format("le=\"{}\"", static_cast<double>(h.bounds_ns[b]) / 1e9),
                       static_cast<double>(h.cumulative[b]));
  }
  out += metric_line(name + "_bucket", "le=\"+Inf\"", static_cast<double>(h.count()));
  out += metric_line(name + "_sum", "", static_cast<double>(h.sum_ns) / 1e9);
  out += metric_line(name + "_count", "", static_cast<double>(h.count()));
  return out;
}

/// The standard process metrics (the names of Prometheus' client libraries), from /proc/self.
/// A value that cannot be read is left out.
std::string process_metrics() {
  std::string out;
  auto family = [&](const std::string& name, const std::string& type, const std::string& help,
                    double value) {
    out += "# HELP " + name + " " + help + "\n# TYPE " + name + " " + type + "\n";
    out += metric_line(name, "", value);
  };
  const double tick = static_cast<double>(::sysconf(_SC_CLK_TCK));
  const double page = static_cast<double>(::sysconf(_SC_PAGESIZE));
  std::ifstream stat_file("/proc/self/stat");
  std::string stat((std::istreambuf_iterator<char>(stat_file)), std::istreambuf_iterator<char>());
  // Fields after the command name, which is in parentheses and may hold spaces or ')'.
  const std::size_t close = stat.rfind(')');
  std::vector<std::string> f;
  if (close != std::string::npos) {
    std::istringstream rest(stat.substr(close + 1));
    for (std::string w; rest >> w;) f.push_back(w);
  }
  // f[0] is field 3 (state): field N of proc(5) is f[N - 3].
  if (f.size() > 21 && tick > 0) {
    family("process_cpu_seconds_total", "counter", "User and system CPU time spent in seconds.",
           (std::stod(f[11]) + std::stod(f[12])) / tick);
    family("process_virtual_memory_bytes", "gauge", "Virtual memory size in bytes.",
           std::stod(f[20]));
    family("process_resident_memory_bytes", "gauge", "Resident memory size in bytes.",
           std::stod(f[21]) * page);
    // Field 22 counts from boot on CLOCK_BOOTTIME; /proc/stat's btime is not read because the
    // unit's ProcSubset=pid hides it.
    timespec boot{}, real{};
    if (::clock_gettime(CLOCK_BOOTTIME, &boot) == 0 &&
        ::clock_gettime(CLOCK_REALTIME, &real) == 0) {
      const double age = static_cast<double>(boot.tv_sec) +
                         1e-9 * static_cast<double>(boot.tv_nsec) - std::stod(f[19]) / tick;
      family("process_start_time_seconds", "gauge",
             "Start time of the process since unix epoch in seconds.",
             static_cast<double>(real.tv_sec) + 1e-9 * static_cast<double>(real.tv_nsec) - age);
    }
  }
  std::error_code ec;
  std::size_t fds = 0;
  for (auto it = fs::directory_iterator("/proc/self/fd", ec); !ec && it != fs::directory_iterator();
       it.increment(ec)) {
    ++fds;
  }
  // The iterator's own descriptor is counted too: it is one of ours while we look.
  if (!ec) family("process_open_fds", "gauge", "Number of open file descriptors.", fds);
  struct rlimit lim {};
  if (::getrlimit(RLIMIT_NOFILE, &lim) == 0 && lim.rlim_cur != RLIM_INFINITY) {
    family("process_max_fds", "gauge", "Maximum number of open file descriptors.",
           static_cast<double>(lim.rlim_cur));
  }
  return out;
}

/// The text of one metric family after another: HELP and TYPE, then its samples.
class Families {
 public:
  void family(const std::string& name, const std::string& type, const std::string& help) {
    out_ += "# HELP " + name + " " + help + "\n# TYPE " + name + " " + type + "\n";
  }
  void sample(const std::string& name, const std::string& labels, double value) {
    out_ += metric_line(name, labels, value);
  }
  void histogram(const std::string& name, const pipeline::BoundedHistogram::Snapshot& h) {
    out_ += histogram_lines(name, h);
  }
  std::string& text() { return out_; }

 private:
  std::string out_;
};

std::string camera_label(const std::string& id) {
  return fmt::format("camera=\"{}\"", id);
}

/// A family with one sample per camera: `value` of it, or none where it has none.
template <typename Value>
void camera_family(Families& f, const DaemonStatus& s, const std::string& name,
                   const std::string& type, const std::string& help, Value value) {
  f.family(name, type, help);
  for (const CameraStatus& c : s.cameras) {
    const std::optional<double> v = value(c);
    if (v) f.sample(name, camera_label(c.id), *v);
  }
}

void camera_families(Families& f, const DaemonStatus& s) {
  camera_family(f, s, "omnicap_camera_frames_total", "counter",
                "Frames that reached the frame ring.",
                [](const CameraStatus& c) { return static_cast<double>(c.stats.frames); });
  camera_family(f, s, "omnicap_camera_drops_total", "counter",
                "Frames lost: frame-id gaps, hand-off overflow, driver losses.",
                [](const CameraStatus& c) { return static_cast<double>(c.drops); });
  // 0 while the cameras are not open.
  camera_family(f, s, "omnicap_camera_missing_in_sets_total", "counter",
                "Published synchronized sets without this camera's frame.",
                [](const CameraStatus& c) { return static_cast<double>(c.stats.missing_in_sets); });
  // Only the cameras whose driver reports a temperature (Aravis' DeviceTemperature).
  camera_family(f, s, "omnicap_camera_temperature_celsius", "gauge",
                "Device temperature, where the camera reports one.",
                [](const CameraStatus& c) { return c.temperature_c; });
}

void recorder_families(Families& f, const DaemonMetrics& m) {
  const std::optional<TakeProgress>& take = m.status.recorder.take;
  f.family("omnicap_recorder_recording", "gauge", "1 while a take is being recorded.");
  f.sample("omnicap_recorder_recording", "", take ? 1 : 0);
  f.family("omnicap_recorder_bytes_written", "gauge", "Bytes written into the current take.");
  f.sample("omnicap_recorder_bytes_written", "",
           take ? static_cast<double>(take->counts.bytes_written) : 0);
  f.family("omnicap_recorder_written_bytes_total", "counter",
           "Bytes written into takes since omnicapd started.");
  f.sample("omnicap_recorder_written_bytes_total", "", static_cast<double>(m.written_bytes_total));
  f.family("omnicap_recorder_sets_lost", "gauge",
           "Sets of the current take that were not written.");
  f.sample("omnicap_recorder_sets_lost", "",
           take ? static_cast<double>(take->counts.sets_lost) : 0);
  f.family("omnicap_recorder_sets_lost_total", "counter",
           "Sets of any take that were not written, since omnicapd started.");
  f.sample("omnicap_recorder_sets_lost_total", "", static_cast<double>(m.sets_lost_total));
  f.family("omnicap_recorder_free_bytes", "gauge", "Free space in the recording directory.");
  f.sample("omnicap_recorder_free_bytes", "", static_cast<double>(m.status.recorder.free_bytes));
}

void drift_families(Families& f, const DaemonStatus& s) {
  f.family("omnicap_drift_checks_total", "counter",
           "Drift checks of the rig in use since the cameras started streaming.");
  f.sample("omnicap_drift_checks_total", "", static_cast<double>(s.drift.checks));
  f.family("omnicap_drift_vertical_residual_pixels", "gauge",
           "Vertical residual of a ring pair's matches under the rig in use (last check).");
  const std::vector<std::string> none;
  const std::vector<std::string>& suspects = s.drift.last ? s.drift.last->suspects : none;
  if (s.drift.last) {
    for (const PairDriftStatus& p : s.drift.last->pairs) {
      if (!p.vertical_residual_px) continue;
      f.sample("omnicap_drift_vertical_residual_pixels", fmt::format("a=\"{}\",b=\"{}\"", p.a, p.b),
               *p.vertical_residual_px);
    }
  }
  camera_family(f, s, "omnicap_drift_camera_moved", "gauge",
                "1 for a camera the last drift check found moved against the rig in use.",
                [&](const CameraStatus& c) {
                  return std::find(suspects.begin(), suspects.end(), c.id) != suspects.end() ? 1.0
                                                                                             : 0.0;
                });
}

}  // namespace

std::string metrics_text(const DaemonMetrics& m, std::string_view version) {
  const DaemonStatus& s = m.status;
  Families f;
  f.family("omnicap_build_info", "gauge", "Always 1; the version of omnicapd in a label.");
  f.sample("omnicap_build_info", fmt::format("version=\"{}\"", version), 1);
  f.family("omnicap_daemon_state", "gauge", "1 for the daemon's current lifecycle state.");
  for (DaemonState st : kAllDaemonStates) {
    f.sample("omnicap_daemon_state", fmt::format("state=\"{}\"", to_string(st)),
             s.state == st ? 1 : 0);
  }
  camera_families(f, s);
  f.family("omnicap_sets_total", "counter", "Synchronized sets published by the ring.");
  f.sample("omnicap_sets_total", "status=\"complete\"", static_cast<double>(s.sets.complete));
  f.sample("omnicap_sets_total", "status=\"incomplete\"", static_cast<double>(s.sets.incomplete));
  f.family("omnicap_set_skew_seconds", "histogram",
           "Skew of the sets of two or more cameras (largest minus smallest frame time).");
  f.histogram("omnicap_set_skew_seconds", m.skew);
  if (s.clock.open) {
    f.family("omnicap_clock_shared", "gauge",
             "1 while every camera's device clock is the rig's (PTP locked), 0 while each is "
             "mapped onto the host's clock.");
    f.sample("omnicap_clock_shared", "", s.clock.shared ? 1 : 0);
    f.family("omnicap_camera_clock_shared", "gauge",
             "1 for a camera whose device clock is the rig's, 0 for one that is not.");
    for (const CameraStatus& c : s.cameras) {
      const bool unlocked = std::find(s.clock.unlocked.begin(), s.clock.unlocked.end(), c.id) !=
                            s.clock.unlocked.end();
      f.sample("omnicap_camera_clock_shared", camera_label(c.id), unlocked ? 0 : 1);
    }
  }
  recorder_families(f, m);
  f.family("omnicap_preview_renders_total", "counter", "Preview panoramas rendered.");
  f.sample("omnicap_preview_renders_total", "", static_cast<double>(s.preview.renders));
  f.family("omnicap_pipeline_latency_seconds", "histogram",
           "From a set's exposure to its preview panorama.");
  f.histogram("omnicap_pipeline_latency_seconds", m.latency);
  drift_families(f, s);
  f.text() += process_metrics();
  return std::move(f.text());
}

}  // namespace omnicap::daemon
