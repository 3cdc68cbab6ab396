// The real omnicapd against hostile local clients (issue 27), all over loopback with raw
// sockets: chunked, oversized and endless requests, multi-range requests, slow clients and
// bursts, requests during start-up, tokens. Each attack must stay bounded: the daemon's RSS
// grows by less than kRssCeilingKb, /status (polled all along by a client of its own) answers
// within 1 s, and SIGTERM ends the daemon within 2 s.

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>

#include "daemon_support.h"

namespace omnicap::test {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;
using namespace std::chrono_literals;

constexpr long kRssCeilingKb = 100 * 1024;

/// VmRSS of `pid` in KiB (from /proc/PID/status), 0 if unreadable.
long rss_kb(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  for (std::string line; std::getline(in, line);) {
    if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
  }
  return 0;
}

double seconds_since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

/// A client of its own that asks GET /status every 100 ms while it lives: the slowest answer,
/// and how many did not come or were not 200.
class StatusProbe {
 public:
  StatusProbe(int port, std::string headers = "") : port_(port), headers_(std::move(headers)) {
    thread_ = std::thread([this] {
      while (!stop_.load()) {
        const auto t = Clock::now();
        const HttpReply r = http(port_, "GET", "/status", "", headers_);
        const double s = seconds_since(t);
        {
          std::lock_guard<std::mutex> lock(mutex_);
          slowest_ = std::max(slowest_, s);
          ++asked_;
          if (r.status != 200) ++failed_;
        }
        std::this_thread::sleep_for(100ms);
      }
    });
  }
  ~StatusProbe() { stop(); }
  void stop() {
    stop_.store(true);
    if (thread_.joinable()) thread_.join();
  }
  double slowest() {
    std::lock_guard<std::mutex> lock(mutex_);
    return slowest_;
  }
  int asked() {
    std::lock_guard<std::mutex> lock(mutex_);
    return asked_;
  }
  int failed() {
    std::lock_guard<std::mutex> lock(mutex_);
    return failed_;
  }

 private:
  int port_;
  std::string headers_;
  std::atomic<bool> stop_{false};
  std::mutex mutex_;
  double slowest_ = 0;
  int asked_ = 0;
  int failed_ = 0;
  std::thread thread_;
};

/// Sends `head`, then `filler` over and over (up to `max_bytes`) until the server answers or
/// closes; returns how much was sent and the reply.
struct Flood {
  std::size_t sent = 0;
  HttpReply reply;
  double seconds = 0;  // from the first byte to the reply
};
Flood flood(int port, const std::string& head, const std::string& filler, std::size_t max_bytes) {
  Flood f;
  const int fd = connect_to("127.0.0.1", port);
  if (fd < 0) return f;
  const auto t = Clock::now();
  ::send(fd, head.data(), head.size(), MSG_NOSIGNAL);
  while (f.sent < max_bytes && seconds_since(t) < 20) {
    pollfd p{fd, POLLIN | POLLOUT, 0};
    if (::poll(&p, 1, 1000) <= 0) continue;
    if ((p.revents & (POLLIN | POLLERR | POLLHUP)) != 0) break;  // answered or closed
    const ssize_t n = ::send(fd, filler.data(), filler.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
    if (n < 0 && errno != EAGAIN && errno != EWOULDBLOCK) break;
    if (n > 0) f.sent += static_cast<std::size_t>(n);
  }
  f.reply = read_reply(fd);
  f.seconds = seconds_since(t);
  return f;
}

/// A client that sends a request's head one line at a time, `every` apart, until the server
/// answers or closes (or `give_up`): how long after its first byte that came.
double slow_client(int port, std::chrono::milliseconds every, std::chrono::seconds give_up,
                   const std::atomic<bool>* stop = nullptr) {
  const int fd = connect_to("127.0.0.1", port);
  if (fd < 0) return -1;
  const auto t = Clock::now();
  const std::string first = "GET /status HTTP/1.1\r\n";
  ::send(fd, first.data(), first.size(), MSG_NOSIGNAL);
  double cut = -1;
  for (int i = 0; seconds_since(t) < static_cast<double>(give_up.count()); ++i) {
    if (stop != nullptr && stop->load()) break;
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, static_cast<int>(every.count())) > 0) {
      cut = seconds_since(t);
      break;
    }
    const std::string line = fmt::format("X-Slow-{}: 1\r\n", i);
    if (::send(fd, line.data(), line.size(), MSG_NOSIGNAL) < 0) {
      cut = seconds_since(t);
      break;
    }
  }
  ::close(fd);
  return cut;
}

class DaemonAbuse : public ::testing::Test {
 protected:
  /// omnicapd on a small sim rig at 10 fps with `config` (YAML after the rig line), streaming.
  void start(const std::string& config = "", int cameras = 4, int size = 48,
             bool wait_streaming = true) {
    rig_ = small_rig_file(dir_, cameras, size);
    const auto cfg = dir_.write("omnicapd.yaml", "rig: rig.yaml\n" + config);
    daemon_ = std::make_unique<DaemonProcess>(std::vector<std::string>{
        "--config", cfg.string(), "--record-dir", (dir_.path() / "takes").string(), "--api",
        "127.0.0.1:0", "--fps", "10"});
    port_ = daemon_->port();
    ASSERT_GT(port_, 0) << daemon_->log();
    if (!wait_streaming) return;
    ASSERT_TRUE(eventually(
        [&] { return http(port_, "GET", "/status", "", auth_).json()["state"] == "streaming"; },
        20s))
        << daemon_->log();
  }
  /// SIGTERM; expects exit 0 within `within`.
  void stop_within(std::chrono::milliseconds within) {
    const auto t = Clock::now();
    daemon_->signal(SIGTERM);
    const int code = daemon_->wait(within);
    std::printf("SIGTERM: exit %d after %.0f ms\n", code, seconds_since(t) * 1000);
    EXPECT_EQ(code, 0) << "after " << seconds_since(t) << " s\n" << daemon_->log();
    if (code == -1) {
      EXPECT_EQ(daemon_->wait(30s), 0) << daemon_->log();
    }
    daemon_.reset();
  }
  void TearDown() override {
    if (daemon_) stop_within(30s);
  }

  TempDir dir_;
  std::string rig_;
  std::string auth_;  // headers for the fixture's own requests (a token)
  std::unique_ptr<DaemonProcess> daemon_;
  int port_ = 0;
};

TEST_F(DaemonAbuse, ChunkedOversizedAndEndlessRequestsAreRefusedBeforeTheyAreRead) {
  start();
  const long rss0 = rss_kb(daemon_->pid());
  StatusProbe probe(port_);
  constexpr std::size_t kOffered = 400u << 20;

  // A chunked body of up to 400 MB: refused on its head (411), not read.
  const std::string chunk = fmt::format("{:x}\r\n{}\r\n", 1 << 20, std::string(1 << 20, 'x'));
  const Flood chunked = flood(port_,
                              "POST /record/start HTTP/1.1\r\nHost: x\r\nContent-Type: "
                              "application/json\r\nTransfer-Encoding: chunked\r\n\r\n",
                              chunk, kOffered);
  EXPECT_EQ(chunked.reply.status, 411) << chunked.reply.headers << chunked.reply.body;
  EXPECT_NE(chunked.reply.body.find("Content-Length"), std::string::npos) << chunked.reply.body;
  EXPECT_LT(chunked.sent, 64u << 20);
  EXPECT_LT(chunked.seconds, 3.0);

  // A Content-Length of 400 MB: 413 at once, before any of it is sent.
  const Flood declared = flood(port_,
                               "POST /record/start HTTP/1.1\r\nHost: x\r\nContent-Length: "
                               "419430400\r\n\r\n",
                               std::string(1 << 20, 'x'), kOffered);
  EXPECT_EQ(declared.reply.status, 413) << declared.reply.body;
  EXPECT_NE(declared.reply.body.find("at most 65536"), std::string::npos) << declared.reply.body;
  EXPECT_LT(declared.sent, 64u << 20);

  // A POST without Content-Length would be read until the client closes: 411 at once.
  const Flood unsized = flood(port_, "POST /record/stop HTTP/1.1\r\nHost: x\r\n\r\n", "{}", 2);
  EXPECT_EQ(unsized.reply.status, 411) << unsized.reply.body;
  EXPECT_LT(unsized.seconds, 1.0);

  // Headers without end, and one header line without end: cut at 64 KiB of head (431).
  const Flood headers = flood(port_, "GET /status HTTP/1.1\r\n",
                              "X-Pad: " + std::string(1000, 'a') + "\r\n", kOffered);
  EXPECT_EQ(headers.reply.status, 431) << headers.reply.body;
  EXPECT_LT(headers.sent, 64u << 20);
  const Flood line =
      flood(port_, "GET /status HTTP/1.1\r\nX-Long: ", std::string(1 << 16, 'a'), kOffered);
  EXPECT_EQ(line.reply.status, 431) << line.reply.body;
  EXPECT_LT(line.sent, 64u << 20);

  probe.stop();
  const long grown = rss_kb(daemon_->pid()) - rss0;
  RecordProperty("rss_growth_kb", std::to_string(grown));
  RecordProperty("status_slowest_ms", std::to_string(probe.slowest() * 1000));
  std::printf("bodies: RSS grew %ld KiB; /status slowest %.0f ms of %d\n", grown,
              probe.slowest() * 1000, probe.asked());
  EXPECT_LT(grown, kRssCeilingKb);
  EXPECT_LT(probe.slowest(), 1.0);
  EXPECT_EQ(probe.failed(), 0);
  EXPECT_GT(probe.asked(), 0);

  // A well-formed body still works, and a take started that way stops cleanly.
  EXPECT_EQ(http(port_, "POST", "/record/start", R"({"name":"t1"})").status, 200);
  const HttpReply stop = http(port_, "POST", "/record/stop", "{}");
  EXPECT_EQ(stop.status, 200) << stop.body;
  stop_within(2s);
}

TEST_F(DaemonAbuse, RangesNeverMultiplyTheResponse) {
  // Eight 256-px cameras: a panorama of tens of KB, so that 2500 copies would be gigabytes.
  // The scale is given: at the one `auto` picks for this rig (about 0.8) omnicapd built with TSan
  // grows by tens of MB a second while it previews, idle, where the normal build stays flat, so
  // the ceiling would measure TSan's memory rather than the attack's.
  start("preview: { scale: 0.25 }\n", 8, 256);
  ASSERT_TRUE(eventually([&] { return http(port_, "GET", "/snapshot.png").status == 200; }, 20s))
      << daemon_->log();
  // Warmed up first (the preview's renderer and a set's archive allocate once): what grows
  // after is the attack's.
  ASSERT_EQ(http(port_, "GET", "/sets/latest.tar?wait_ms=5000").status, 200);
  const std::size_t plain = http(port_, "GET", "/snapshot.png").body.size();
  ASSERT_GT(plain, 100u);
  std::string ranges = "Range: bytes=0-";
  for (int i = 1; i < 2500; ++i) ranges += ",0-";
  ranges += "\r\n";
  ASSERT_LT(ranges.size(), 8000u);  // one header line within httplib's limit

  const long rss0 = rss_kb(daemon_->pid());
  StatusProbe probe(port_);
  std::atomic<int> whole{0};
  std::atomic<std::size_t> largest{0};
  std::vector<std::thread> clients;
  for (int i = 0; i < 8; ++i) {
    clients.emplace_back([&] {
      for (int k = 0; k < 5; ++k) {
        const HttpReply r = http(port_, "GET", "/snapshot.png", "", ranges);
        if (r.status == 200 && header(r, "Content-Type") == "image/png" &&
            r.body.rfind("\x89PNG", 0) == 0 &&
            header(r, "Content-Length") == std::to_string(r.body.size())) {
          ++whole;
        }
        std::size_t seen = largest.load();
        while (r.body.size() > seen && !largest.compare_exchange_weak(seen, r.body.size())) {
        }
      }
    });
  }
  for (auto& t : clients) t.join();
  EXPECT_EQ(whole.load(), 40);
  EXPECT_LT(largest.load(), 2 * plain);  // the panorama once (it changes a little per render)

  // One range is served as asked.
  const HttpReply one = http(port_, "GET", "/snapshot.png", "", "Range: bytes=0-99\r\n");
  EXPECT_EQ(one.status, 206);
  EXPECT_EQ(one.body.size(), 100u);
  EXPECT_EQ(one.body.rfind("\x89PNG", 0), 0u);

  // The full-resolution set likewise: the archive once.
  const HttpReply tar = http(port_, "GET", "/sets/latest.tar?wait_ms=5000", "", ranges);
  EXPECT_EQ(tar.status, 200) << tar.body.substr(0, 200);
  EXPECT_EQ(header(tar, "Content-Type"), "application/x-tar");
  EXPECT_EQ(header(tar, "Content-Length"), std::to_string(tar.body.size()));
  const HttpReply tar_plain = http(port_, "GET", "/sets/latest.tar?wait_ms=5000");
  EXPECT_LT(tar.body.size(), 2 * tar_plain.body.size());
  std::printf("ranges: set archive %zu bytes with 2500 ranges, %zu without\n", tar.body.size(),
              tar_plain.body.size());

  probe.stop();
  const long grown = rss_kb(daemon_->pid()) - rss0;
  std::printf(
      "ranges: %zu-byte panorama, largest answer %zu; RSS grew %ld KiB; /status slowest "
      "%.0f ms\n",
      plain, largest.load(), grown, probe.slowest() * 1000);
  EXPECT_LT(grown, kRssCeilingKb);
  EXPECT_LT(probe.slowest(), 1.0);
  EXPECT_EQ(probe.failed(), 0);
  stop_within(2s);
}

TEST_F(DaemonAbuse, SlowClientsAreCutAtTheirDeadlineAndDoNotLockTheApi) {
  start();
  StatusProbe probe(port_);
  // Sixteen clients (twice the old worker count), each sending a header line every 300 ms: the
  // request deadline (5 s from the first byte) cuts each, however steadily bytes come.
  std::vector<double> cut(16, -1);
  std::vector<std::thread> slow;
  for (std::size_t i = 0; i < cut.size(); ++i) {
    slow.emplace_back([&, i] { cut[i] = slow_client(port_, 300ms, 12s); });
  }
  for (auto& t : slow) t.join();
  probe.stop();
  for (const double c : cut) {
    EXPECT_GE(c, 4.5);
    EXPECT_LE(c, 7.0);
  }
  std::printf("slow clients: cut after %.2f..%.2f s; /status slowest %.0f ms of %d\n",
              *std::min_element(cut.begin(), cut.end()), *std::max_element(cut.begin(), cut.end()),
              probe.slowest() * 1000, probe.asked());
  EXPECT_LT(probe.slowest(), 1.0);
  EXPECT_EQ(probe.failed(), 0);
  EXPECT_GT(probe.asked(), 20);

  // A burst of 200 clients at once: every one answered, none waiting for SYN retries.
  std::atomic<int> ok{0};
  std::vector<double> took(200, 0);
  std::vector<std::thread> burst;
  for (std::size_t i = 0; i < took.size(); ++i) {
    burst.emplace_back([&, i] {
      const auto t = Clock::now();
      if (http(port_, "GET", "/status").status == 200) ++ok;
      took[i] = seconds_since(t);
    });
  }
  for (auto& t : burst) t.join();
  const double slowest = *std::max_element(took.begin(), took.end());
  std::printf("burst: %d of 200 answered, slowest %.0f ms\n", ok.load(), slowest * 1000);
  EXPECT_EQ(ok.load(), 200);
  EXPECT_LT(slowest, 3.0);
}

TEST_F(DaemonAbuse, SigtermEndsTheDaemonWithin2sWhileSlowClientsHoldConnections) {
  start();
  std::atomic<bool> give_up{false};
  std::vector<std::thread> slow;
  for (int i = 0; i < 16; ++i) {
    slow.emplace_back([&] { (void)slow_client(port_, 200ms, 10s, &give_up); });
  }
  std::this_thread::sleep_for(1s);  // every one connected and trickling
  EXPECT_EQ(http(port_, "GET", "/status").status, 200);
  stop_within(2s);
  give_up.store(true);
  for (auto& t : slow) t.join();
}

TEST_F(DaemonAbuse, TheApiAnswersWhileTheCamerasStartAndSigtermDoesNotWaitForThem) {
  // Sixteen 512-px sim cameras: rendering their images takes seconds.
  start("", 16, 512, /*wait_streaming=*/false);
  const auto t = Clock::now();
  const HttpReply status = http(port_, "GET", "/status");
  const double status_s = seconds_since(t);
  ASSERT_EQ(status.status, 200) << daemon_->log();
  ASSERT_EQ(status.json()["state"], "starting") << status.body << "\n" << daemon_->log();
  EXPECT_LT(status_s, 1.0);
  const auto t2 = Clock::now();
  const HttpReply record = http(port_, "POST", "/record/start", R"({"name":"early"})");
  EXPECT_LT(seconds_since(t2), 1.0);
  EXPECT_EQ(record.status, 409) << record.body;
  EXPECT_NE(record.body.find("starting"), std::string::npos) << record.body;
  ASSERT_EQ(http(port_, "GET", "/status").json()["state"], "starting") << daemon_->log();
  std::printf("start-up: /status in %.0f ms, record/start refused in %.0f ms\n", status_s * 1000,
              seconds_since(t2) * 1000);
  stop_within(2s);
  EXPECT_FALSE(fs::exists(dir_.path() / "takes" / "early"));

  // Started again and left to start: /status answers within 1 s all along, to "streaming".
  start("", 16, 512, /*wait_streaming=*/false);
  double slowest = 0;
  int asked = 0;
  std::string state;
  const auto t3 = Clock::now();
  while (state != "streaming" && seconds_since(t3) < 20) {
    const auto t4 = Clock::now();
    state = http(port_, "GET", "/status").json().value("state", "");
    slowest = std::max(slowest, seconds_since(t4));
    ++asked;
    std::this_thread::sleep_for(50ms);
  }
  std::printf("start-up: streaming after %.1f s; /status slowest %.0f ms of %d\n",
              seconds_since(t3), slowest * 1000, asked);
  EXPECT_EQ(state, "streaming") << daemon_->log();
  EXPECT_LT(slowest, 1.0);
}

TEST_F(DaemonAbuse, OnceATokenIsSetLoopbackClientsNeedItToo) {
  const std::string token = "loopback-token-0123456789";
  auth_ = "Authorization: Bearer " + token + "\r\n";
  start("api:\n  token: " + token + "\n");
  const HttpReply none = http(port_, "GET", "/status");
  EXPECT_EQ(none.status, 401) << none.body;
  EXPECT_NE(header(none, "WWW-Authenticate"), "");
  EXPECT_EQ(http(port_, "GET", "/status", "", "Authorization: Bearer wrong\r\n").status, 401);
  EXPECT_EQ(http(port_, "POST", "/record/start", R"({"name":"t"})").status, 401);
  EXPECT_EQ(http(port_, "GET", "/status", "", auth_).status, 200);
  const std::string api = daemon_->api();
  EXPECT_EQ(omnicap({"status", "--api", api}).exit_code, 2);
  EXPECT_EQ(omnicap({"status", "--api", api, "--token", token}).exit_code, 0);
  stop_within(2s);

  // The documented opt-out lets loopback clients in without it.
  auth_.clear();
  start("api:\n  token: " + token + "\n  loopback_without_token: true\n");
  EXPECT_EQ(http(port_, "GET", "/status").status, 200);
}

TEST_F(DaemonAbuse, WrongMethodsGet405WithAllow) {
  start();
  const HttpReply get = http(port_, "GET", "/record/start");
  EXPECT_EQ(get.status, 405) << get.body;
  EXPECT_EQ(header(get, "Allow"), "POST");
  EXPECT_NE(get.json()["error"].get<std::string>().find("takes POST"), std::string::npos);
  const HttpReply post = http(port_, "POST", "/status", "{}");
  EXPECT_EQ(post.status, 405) << post.body;
  EXPECT_EQ(header(post, "Allow"), "GET, HEAD");
  EXPECT_EQ(http(port_, "DELETE", "/cameras/cam00/features", "", "Content-Length: 0\r\n").status,
            405);
  EXPECT_EQ(http(port_, "GET", "/no/such/path").status, 404);
  // A long path is refused before any pattern is matched against it.
  const HttpReply path = http(port_, "GET", "/cameras/" + std::string(4000, 'a') + "/features");
  EXPECT_EQ(path.status, 414) << path.body;
}

TEST_F(DaemonAbuse, ARecordStopRightAfterTheStartLeavesAValidTake) {
  start();
  const std::string api = daemon_->api();
  for (const std::string name : {"quick1", "quick2"}) {
    ASSERT_EQ(http(port_, "POST", "/record/start", json{{"name", name}}.dump()).status, 200);
    const HttpReply stop = http(port_, "POST", "/record/stop", "{}");
    ASSERT_EQ(stop.status, 200) << stop.body;
    const json j = stop.json();
    EXPECT_EQ(j["failed"], false) << stop.body;
    EXPECT_GE(j["sets_written"].get<int>(), 1) << stop.body;
    EXPECT_GE(j["segments"].get<int>(), 1) << stop.body;
    const auto verify = omnicap({"take", "verify", (dir_.path() / "takes" / name).string()});
    EXPECT_EQ(verify.exit_code, 0) << verify.out << verify.err;
  }
  // A snapshot to a folder that is not there names the path and why.
  const auto snap = omnicap({"snapshot", "/nonexistent/x.png", "--api", api});
  EXPECT_EQ(snap.exit_code, 2) << snap.err;
  EXPECT_NE(snap.err.find("/nonexistent/x.png"), std::string::npos) << snap.err;
  EXPECT_NE(snap.err.find("does not exist"), std::string::npos) << snap.err;
  EXPECT_EQ(snap.err.find("internal error"), std::string::npos) << snap.err;
}

TEST(DaemonCommandLine, ApiAddressErrorsAreReportedUnderApi) {
  TempDir dir;
  const std::string rig = small_rig_file(dir, 4, 48);
  const auto empty = run_process(daemon_path(), {"--rig", rig, "--api", ""});
  EXPECT_EQ(empty.exit_code, 2);
  EXPECT_NE(empty.err.find("--api: '': expected HOST:PORT"), std::string::npos) << empty.err;
  const auto any = run_process(daemon_path(), {"--rig", rig, "--api", "0.0.0.0:0"});
  EXPECT_EQ(any.exit_code, 2);
  EXPECT_NE(any.err.find("omnicapd: --api (api.address): 0.0.0.0:0 is not a loopback address"),
            std::string::npos)
      << any.err;
  EXPECT_EQ(any.err.find("--rig"), std::string::npos) << any.err;
}

}  // namespace
}  // namespace omnicap::test
