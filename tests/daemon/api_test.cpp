// The control API of the real omnicapd over raw HTTP/1.1: bad requests (malformed JSON, wrong
// fields, an unknown camera, path tricks in a take name, a body over the limit, an unknown
// endpoint, a state conflict, 50 connections at once) get clean JSON errors and the daemon goes
// on answering; /metrics is Prometheus text; remote clients need the token (and, once it is set,
// loopback ones too). The attacks of issue 27 are in abuse_test.cpp.

#include <gtest/gtest.h>

#include <atomic>
#include <cctype>
#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include "daemon_support.h"

namespace omnicap::test {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;
using namespace std::chrono_literals;

/// Expects `r` to be a JSON error of `status` whose message holds `text`.
void expect_error(const HttpReply& r, int status, const std::string& text) {
  EXPECT_EQ(r.status, status) << r.headers << "\n" << r.body;
  const json j = r.json();
  ASSERT_TRUE(j.is_object()) << r.body;
  EXPECT_EQ(j["status"], status);
  EXPECT_NE(j["error"].get<std::string>().find(text), std::string::npos) << r.body;
  EXPECT_NE(r.headers.find("Content-Type: application/json"), std::string::npos) << r.headers;
}

class DaemonApi : public ::testing::Test {
 protected:
  void start(const std::vector<std::string>& extra = {},
             const std::string& address = "127.0.0.1:0") {
    std::vector<std::string> args = {"--rig",        small_rig_file(dir_, 4, 48),
                                     "--record-dir", (dir_.path() / "takes").string(),
                                     "--api",        address,
                                     "--fps",        "10"};
    args.insert(args.end(), extra.begin(), extra.end());
    daemon_ = std::make_unique<DaemonProcess>(args);
    port_ = daemon_->port();
    ASSERT_GT(port_, 0) << daemon_->log();
    ASSERT_TRUE(eventually(
        [&] { return http(port_, "GET", "/status", "", auth_).json()["state"] == "streaming"; },
        20s))
        << daemon_->log();
  }
  void TearDown() override {
    if (daemon_) {
      daemon_->signal(SIGTERM);
      EXPECT_EQ(daemon_->wait(30s), 0) << daemon_->log();
    }
  }

  TempDir dir_;
  std::string auth_;  // headers for the fixture's own requests (a token)
  std::unique_ptr<DaemonProcess> daemon_;
  int port_ = 0;
};

// `name{label="value",...} number` of the Prometheus text format (simplified: no escapes).
bool is_prometheus_sample(const std::string& line) {
  auto name_char = [](char c, bool first) {
    return std::isalpha(static_cast<unsigned char>(c)) != 0 || c == '_' || c == ':' ||
           (!first && std::isdigit(static_cast<unsigned char>(c)) != 0);
  };
  std::size_t i = 0;
  if (i >= line.size() || !name_char(line[i], true)) return false;
  while (i < line.size() && name_char(line[i], false)) ++i;
  if (i < line.size() && line[i] == '{') {
    ++i;
    while (true) {
      const std::size_t label = i;
      while (i < line.size() && name_char(line[i], i == label) && line[i] != ':') ++i;
      if (i == label || line.compare(i, 2, "=\"") != 0) return false;
      i += 2;
      while (i < line.size() && line[i] != '"') ++i;
      if (i >= line.size()) return false;
      ++i;
      if (i < line.size() && line[i] == ',') {
        ++i;
        continue;
      }
      if (i < line.size() && line[i] == '}') {
        ++i;
        break;
      }
      return false;
    }
  }
  if (i >= line.size() || line[i] != ' ') return false;
  const std::string value = line.substr(i + 1);
  if (value == "NaN") return true;
  if (value.empty() || value.find_first_not_of("0123456789.e+-") != std::string::npos) return false;
  char* end = nullptr;
  std::strtod(value.c_str(), &end);
  return end == value.c_str() + value.size();
}

TEST_F(DaemonApi, BadRequestsGetCleanErrorsAndTheDaemonGoesOn) {
  start();
  expect_error(http(port_, "POST", "/record/start", "{\"name\": "), 400, "not valid JSON");
  expect_error(http(port_, "POST", "/record/start", "[\"t1\"]"), 400, "must be a JSON object");
  expect_error(http(port_, "POST", "/record/start", "{\"name\": 5}"), 400,
               "\"name\" must be a string");
  expect_error(http(port_, "POST", "/record/start", "{}"), 400, "has no \"name\"");
  for (const char* name : {"../x", "..", "a/b", "/tmp/x", "x y", ""}) {
    expect_error(http(port_, "POST", "/record/start", json{{"name", name}}.dump()), 400,
                 "use 1 to 128 letters, digits");
  }
  EXPECT_FALSE(fs::exists(dir_.path() / "x"));
  EXPECT_FALSE(fs::exists("/tmp/x/seg-00000.mcap"));
  const auto cli = omnicap({"record", "start", "../x", "--api", daemon_->api()});
  EXPECT_EQ(cli.exit_code, 2);
  EXPECT_NE(cli.err.find("refused (400): take name '../x'"), std::string::npos) << cli.err;

  expect_error(http(port_, "POST", "/cameras/nope/features", R"({"name":"Gain","value":"1"})"), 404,
               "no camera 'nope' in the rig");
  expect_error(http(port_, "POST", "/cameras/cam00/features", R"({"name":"Gain","value":1})"), 422,
               "is a sim camera");
  expect_error(http(port_, "POST", "/cameras/cam00/features", R"({"value":"1"})"), 400,
               "has no \"name\"");
  const auto set = omnicap({"set", "nope", "Gain", "1", "--api", daemon_->api()});
  EXPECT_EQ(set.exit_code, 2);
  EXPECT_NE(set.err.find("(404): no camera 'nope'"), std::string::npos) << set.err;

  expect_error(http(port_, "POST", "/record/stop", ""), 409, "nothing is being recorded");
  expect_error(http(port_, "GET", "/no/such/thing"), 404, "no such endpoint");
  expect_error(http(port_, "POST", "/record/start", std::string(1 << 20, 'x')), 413, "too large");

  // Fifty clients at once: every one answered.
  std::atomic<int> ok{0};
  std::vector<std::thread> clients;
  for (int i = 0; i < 50; ++i) {
    clients.emplace_back([&] {
      if (http(port_, "GET", "/status").json()["state"] == "streaming") ++ok;
    });
  }
  for (auto& t : clients) t.join();
  EXPECT_EQ(ok.load(), 50);

  // ...and it still does its work: a take starts, refuses a second one, stops.
  EXPECT_EQ(http(port_, "POST", "/record/start", R"({"name":"after"})").status, 200);
  expect_error(http(port_, "POST", "/record/start", R"({"name":"again"})"), 409,
               "recording; stop the take first (take 'after')");
  expect_error(http(port_, "POST", "/record/start", R"({"name":"after"})"), 409, "");
  const HttpReply stop = http(port_, "POST", "/record/stop", "{}");
  EXPECT_EQ(stop.status, 200) << stop.body;
  expect_error(http(port_, "POST", "/record/start", R"({"name":"after"})"), 409, "exists already");
  EXPECT_EQ(daemon_->exited(), false);
}

TEST_F(DaemonApi, MetricsArePrometheusText) {
  start();
  ASSERT_TRUE(
      eventually([&] { return http(port_, "GET", "/status").json()["sets"]["count"] > 5; }, 10s));
  const HttpReply m = http(port_, "GET", "/metrics");
  ASSERT_EQ(m.status, 200);
  EXPECT_NE(m.headers.find("Content-Type: text/plain; version=0.0.4"), std::string::npos)
      << m.headers;
  // Every line is a comment or `name{labels} value` (the text format's grammar, simplified).
  // Checked by hand, not with std::regex: GCC 12 warns inside <regex> at -O1 (the ASan build).
  std::istringstream lines(m.body);
  int samples = 0;
  for (std::string l; std::getline(lines, l);) {
    if (l.rfind("# HELP ", 0) == 0 || l.rfind("# TYPE ", 0) == 0) continue;
    EXPECT_TRUE(is_prometheus_sample(l)) << l;
    ++samples;
  }
  EXPECT_GT(samples, 20);
  EXPECT_NE(m.body.find("omnicap_daemon_state{state=\"streaming\"} 1\n"), std::string::npos);
  EXPECT_NE(m.body.find("omnicap_camera_drops_total{camera=\"cam03\"} 0\n"), std::string::npos);
  EXPECT_NE(m.body.find("# TYPE omnicap_camera_frames_total counter\n"), std::string::npos);
  const std::string frames = "omnicap_camera_frames_total{camera=\"cam00\"} ";
  const std::size_t at = m.body.find(frames);
  ASSERT_NE(at, std::string::npos);
  EXPECT_GT(std::stoi(m.body.substr(at + frames.size())), 5);
}

TEST_F(DaemonApi, RemoteClientsNeedTheToken) {
  const std::string outside = outside_address();
  if (outside.empty()) GTEST_SKIP() << "this host has no non-loopback IPv4 address";
  const std::string token = "s3cret-token-0123456789";
  const auto cfg = dir_.write("omnicapd.yaml",
                              "rig: rig.yaml\napi:\n  address: 0.0.0.0:0\n  "
                              "allow_remote: true\n  token: " +
                                  token + "\n");
  auth_ = "Authorization: Bearer " + token + "\r\n";
  start({"--config", cfg.string()}, "0.0.0.0:0");
  expect_error(http(port_, "GET", "/status", "", "", outside), 401, "Authorization: Bearer");
  expect_error(http(port_, "GET", "/status", "", "Authorization: Bearer wrong\r\n", outside), 401,
               "");
  EXPECT_EQ(
      http(port_, "GET", "/status", "", "Authorization: Bearer " + token + "\r\n", outside).status,
      200);
  EXPECT_EQ(http(port_, "GET", "/status").status, 401);  // loopback needs it too
  EXPECT_EQ(http(port_, "GET", "/status", "", auth_).status, 200);
  const std::string api = "http://" + outside + ":" + std::to_string(port_);
  EXPECT_EQ(omnicap({"status", "--api", api}).exit_code, 2);
  EXPECT_EQ(omnicap({"status", "--api", api, "--token", token}).exit_code, 0);
}

}  // namespace
}  // namespace omnicap::test
