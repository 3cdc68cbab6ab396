// The real omnicapd's /metrics, after a take, checked by Prometheus' own linter (`promtool check
// metrics`, Debian's prometheus package) and for what the families mean: counters that grow,
// histograms whose buckets add up, the build and process metrics, no temperature for a camera
// that reports none.

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "daemon_support.h"

namespace omnicap::test {
namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;

/// The samples of a text exposition: "name{labels}" -> value (the test's own metrics only
/// carry simple labels, so the line splits at its last space).
std::map<std::string, double> samples_of(const std::string& text) {
  std::map<std::string, double> out;
  std::istringstream lines(text);
  for (std::string l; std::getline(lines, l);) {
    if (l.empty() || l[0] == '#') continue;
    const std::size_t space = l.rfind(' ');
    out[l.substr(0, space)] = std::stod(l.substr(space + 1));
  }
  return out;
}

TEST(DaemonMetrics, PassPromtoolAndMeanWhatTheySay) {
  ASSERT_TRUE(fs::exists(OMNICAP_PROMTOOL))
      << "promtool not found (scripts/install-deps installs Debian's prometheus package)";
  TempDir dir;
  DaemonProcess daemon({"--rig", small_rig_file(dir, 4, 48), "--record-dir",
                        (dir.path() / "takes").string(), "--api", "127.0.0.1:0", "--fps", "20"});
  const int port = daemon.port();
  ASSERT_GT(port, 0) << daemon.log();
  ASSERT_TRUE(eventually(
      [&] { return http(port, "GET", "/status").json()["preview"]["renders"] >= 2; }, 20s))
      << daemon.log();
  // Four cameras are 90 degrees apart, too far for balanced's stereo matching: the preview
  // renders at quality preview instead of nothing, and the status and the log say so.
  EXPECT_EQ(http(port, "GET", "/status").json()["preview"]["quality"], "preview");
  EXPECT_NE(daemon.log().find("quality balanced needs neighbouring cameras less than 90 degrees "
                              "apart, and this rig's widest gap is 90"),
            std::string::npos)
      << daemon.log();
  ASSERT_EQ(http(port, "POST", "/record/start", R"({"name":"m1"})").status, 200);
  ASSERT_TRUE(eventually(
      [&] { return http(port, "GET", "/status").json()["recorder"]["take"]["sets_written"] > 5; },
      10s));
  ASSERT_EQ(http(port, "POST", "/record/stop", "{}").status, 200);

  const HttpReply first = http(port, "GET", "/metrics");
  ASSERT_EQ(first.status, 200);
  const fs::path file = dir.write("metrics.txt", first.body);
  // promtool reads the exposition on stdin; it prints each problem and exits non-zero on any.
  const auto lint = run_process("/bin/sh", {"-c", std::string(OMNICAP_PROMTOOL) +
                                                      " check metrics < '" + file.string() + "'"});
  EXPECT_EQ(lint.exit_code, 0) << lint.out << lint.err << "\n" << first.body;
  EXPECT_EQ(lint.out + lint.err, "") << first.body;
  EXPECT_EQ(first.body.find("quantile="), std::string::npos) << first.body;

  std::this_thread::sleep_for(300ms);
  const auto a = samples_of(first.body);
  const auto b = samples_of(http(port, "GET", "/metrics").body);
  auto at = [](const std::map<std::string, double>& m, const std::string& key) {
    const auto it = m.find(key);
    EXPECT_NE(it, m.end()) << key;
    return it == m.end() ? -1.0 : it->second;
  };
  EXPECT_EQ(at(a, "omnicap_build_info{version=\"" OMNICAP_VERSION "\"}"), 1);
  EXPECT_GT(at(b, "omnicap_camera_frames_total{camera=\"cam00\"}"),
            at(a, "omnicap_camera_frames_total{camera=\"cam00\"}"));
  EXPECT_GT(at(a, "omnicap_recorder_written_bytes_total"), 0);
  EXPECT_EQ(at(a, "omnicap_recorder_bytes_written"), 0);  // no take open now
  // Histograms: cumulative, +Inf = _count; every set of the 4 cameras has a skew.
  for (const std::string h : {"omnicap_set_skew_seconds", "omnicap_pipeline_latency_seconds"}) {
    std::vector<std::pair<double, double>> buckets;  // le, count; in the order of le
    const std::string prefix = h + "_bucket{le=\"";
    for (const auto& [key, value] : a) {
      if (key.rfind(prefix, 0) != 0) continue;
      const std::string le = key.substr(prefix.size(), key.size() - prefix.size() - 2);
      buckets.emplace_back(le == "+Inf" ? HUGE_VAL : std::stod(le), value);
    }
    std::sort(buckets.begin(), buckets.end());
    EXPECT_EQ(buckets.size(), 11u) << h;
    for (std::size_t k = 1; k < buckets.size(); ++k) {
      EXPECT_GE(buckets[k].second, buckets[k - 1].second) << h << " le=" << buckets[k].first;
    }
    EXPECT_EQ(at(a, h + "_bucket{le=\"+Inf\"}"), at(a, h + "_count")) << h;
    EXPECT_GT(at(a, h + "_count"), 0) << h;
    EXPECT_GE(at(a, h + "_sum"), 0) << h;  // the sim's cameras can be in perfect sync
  }
  EXPECT_GT(at(a, "omnicap_pipeline_latency_seconds_sum"), 0);
  // Each panorama of this small rig within 10 s of its exposure, and the mean what /status says
  // (its mean is of the last 32, here all of them).
  EXPECT_EQ(at(a, "omnicap_pipeline_latency_seconds_bucket{le=\"10\"}"),
            at(a, "omnicap_pipeline_latency_seconds_count"));
  // Compared on the same samples: /status and /metrics read with no panorama between them (one
  // between the two requests adds a sample to the second only; a loaded machine was seen to).
  bool compared = false;
  bool past_32 = false;  // /status's mean is of the last 32 panoramas only
  for (int attempt = 0; attempt < 20 && !compared && !past_32; ++attempt) {
    const nlohmann::json st = http(port, "GET", "/status").json();
    const auto now = samples_of(http(port, "GET", "/metrics").body);
    const double count = at(now, "omnicap_pipeline_latency_seconds_count");
    const double renders = st["preview"]["renders"].get<double>();
    past_32 = renders > 32;
    if (past_32 || count != renders) continue;
    const double mean_s = at(now, "omnicap_pipeline_latency_seconds_sum") / count;
    EXPECT_NEAR(mean_s, st["pipeline"]["latency_ms"].get<double>() / 1e3, 0.01 * mean_s);
    compared = true;
  }
  EXPECT_TRUE(compared || past_32) << "no /status and /metrics of the same panoramas in 20 tries";
  EXPECT_GT(at(a, "omnicap_set_skew_seconds_count"),
            0.5 * at(a, "omnicap_sets_total{status=\"complete\"}"));
  EXPECT_GT(at(a, "omnicap_pipeline_latency_seconds_count"), 1);
  // The sim cameras know no temperature: the family has no samples.
  EXPECT_EQ(first.body.find("omnicap_camera_temperature_celsius{"), std::string::npos);
  // The process, from /proc.
  EXPECT_GT(at(a, "process_resident_memory_bytes"), 1e6);
  EXPECT_GT(at(a, "process_virtual_memory_bytes"), at(a, "process_resident_memory_bytes"));
  EXPECT_GT(at(a, "process_open_fds"), 3);
  EXPECT_GE(at(a, "process_max_fds"), at(a, "process_open_fds"));
  EXPECT_GT(at(a, "process_cpu_seconds_total"), 0);
  const double now = static_cast<double>(std::time(nullptr));
  EXPECT_GT(at(a, "process_start_time_seconds"), now - 120);
  EXPECT_LE(at(a, "process_start_time_seconds"), now + 2);

  daemon.signal(SIGTERM);
  EXPECT_EQ(daemon.wait(30s), 0) << daemon.log();
}

}  // namespace
}  // namespace omnicap::test
