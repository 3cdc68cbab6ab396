// bench_aravis: what the Aravis driver costs per camera. N real arv-fake-gv-camera-0.8 processes
// stream W x H Mono8 over loopback in a private network namespace (as tests/aravis does; needs
// root) into the driver, zero copy into pools, for a few seconds; it prints per camera the MB/s
// delivered, the CPU of this process (the driver's threads and Aravis' receive threads) and of
// the fake, and the frames lost. Not a Google Benchmark: the fakes run in real time.
//
//   build/bench/bench_aravis                       # 16 fakes at 512x512, 4 at 2048x2048
//   build/bench/bench_aravis 8 1024 1024 20 5      # cameras width height fps seconds
//   build/bench/bench_aravis 4 2048 2048 10 5 8192 # ... and the GVSP packet size (bytes)
//   build/bench/bench_aravis 16 512 512 25 5 0 262144  # ... and the receive socket buffer
//     (bytes; 0 = the driver's automatic one; a payload's is what Aravis' AUTO gave)

#include <sys/resource.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>

#include "aravis/fake_camera.h"
#include "omnicap/drivers/aravis/aravis_driver.h"
#include "omnicap/pipeline/buffer_pool.h"

namespace {

using namespace omnicap;
using namespace omnicap::drivers;
using Clock = std::chrono::steady_clock;

/// Counts frames and lets them go at once.
class Counter final : public CameraListener {
 public:
  explicit Counter(pipeline::BufferPool& pool) : pool_(pool) {}
  void on_frame(FrameBuffer buffer, const FrameInfo& info) noexcept override {
    bytes.fetch_add(info.bytes_used, std::memory_order_relaxed);
    (void)pool_.share(std::move(buffer), info);
  }
  void on_lost(const FrameLoss& loss) noexcept override {
    lost.fetch_add(loss.count, std::memory_order_relaxed);
  }
  void on_error(const CameraError&) noexcept override {}
  void on_back() noexcept override {}
  std::atomic<std::uint64_t> bytes{0};
  std::atomic<std::uint64_t> lost{0};

 private:
  pipeline::BufferPool& pool_;
};

double process_cpu_s() {
  rusage u{};
  ::getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) +
         static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec) / 1e6;
}

/// utime + stime of process `pid`, seconds (/proc/PID/stat fields 14 and 15).
double pid_cpu_s(int pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const auto close = text.rfind(')');
  if (close == std::string::npos) return 0;
  std::vector<std::string> fields;
  std::size_t at = close + 2;
  while (at < text.size()) {
    const auto next = text.find(' ', at);
    fields.push_back(text.substr(at, next - at));
    if (next == std::string::npos) break;
    at = next + 1;
  }
  if (fields.size() < 13) return 0;
  return (std::stod(fields[11]) + std::stod(fields[12])) /
         static_cast<double>(::sysconf(_SC_CLK_TCK));
}

int run(int n, int width, int height, double fps, double seconds, int packet_size = 0,
        std::size_t socket_buffer = 0) {
  std::vector<std::unique_ptr<test::FakeCamera>> fakes;
  std::vector<std::string> ids;
  for (int i = 1; i <= n; ++i) {
    fakes.push_back(
        std::make_unique<test::FakeCamera>(test::test_address(i), fmt::format("B{:02}", i)));
    ids.push_back(fakes.back()->id());
  }
  aravis::AravisOptions options;
  options.stream.packet_size = packet_size;
  options.stream.socket_buffer_bytes = socket_buffer;
  auto driver = std::move(*aravis::AravisDriver::create(options));
  if (!test::wait_for_devices(*driver, ids)) {
    std::fprintf(stderr, "bench_aravis: not all %d fakes were discovered\n", n);
    return 1;
  }
  CameraConfig c;
  c.width = width;
  c.height = height;
  c.frame_rate_hz = fps;
  c.exposure_us = std::min(10000.0, 1e6 / fps);
  std::vector<std::unique_ptr<aravis::AravisCamera>> cameras;
  std::vector<std::unique_ptr<pipeline::BufferPool>> pools;
  std::vector<std::unique_ptr<Counter>> counters;
  for (int i = 0; i < n; ++i) {
    auto info = driver->find(fakes[static_cast<std::size_t>(i)]->serial());
    auto camera = driver->create_camera(*info);
    if (!camera || !(*camera)->open() || !(*camera)->configure(c)) {
      std::fprintf(stderr, "bench_aravis: cannot open or configure %s\n", ids[i].c_str());
      return 1;
    }
    pools.push_back(std::move(*pipeline::BufferPool::create(ids[i], 32, frame_bytes(c))));
    counters.push_back(std::make_unique<Counter>(*pools.back()));
    cameras.push_back(std::move(*camera));
  }
  for (int i = 0; i < n; ++i) (void)cameras[i]->start(*pools[i], *counters[i]);
  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // past the start-up
  std::vector<std::uint64_t> bytes0(n);
  std::vector<double> fake0(n);
  for (int i = 0; i < n; ++i) {
    bytes0[i] = counters[i]->bytes.load();
    fake0[i] = pid_cpu_s(fakes[i]->pid());
  }
  const double cpu0 = process_cpu_s();
  const auto t0 = Clock::now();
  std::this_thread::sleep_for(std::chrono::duration<double>(seconds));
  const double wall = std::chrono::duration<double>(Clock::now() - t0).count();
  const double cpu = process_cpu_s() - cpu0;
  std::vector<double> fake_cpu(n);
  for (int i = 0; i < n; ++i) fake_cpu[i] = pid_cpu_s(fakes[i]->pid()) - fake0[i];
  std::vector<std::uint64_t> bytes(n);
  for (int i = 0; i < n; ++i) bytes[i] = counters[i]->bytes.load() - bytes0[i];
  for (auto& camera : cameras) (void)camera->stop();

  const aravis::AravisCameraStats first = cameras.front()->stats();
  fmt::print(
      "{} fakes, {}x{} Mono8 at {} fps, {:.1f} s, packets of {} bytes, socket buffers of {} "
      "bytes{} (net.core.rmem_max {}), {} cores\n",
      n, width, height, fps, wall,
      packet_size > 0 ? std::to_string(packet_size) : std::string("1400 (the fake's)"),
      first.socket_buffer_bytes, socket_buffer > 0 ? "" : " (automatic)", aravis::host_rmem_max(),
      std::thread::hardware_concurrency());
  fmt::print("{:<16} {:>9} {:>8} {:>7} {:>8} {:>8} {:>9}\n", "camera", "MB/s", "frames*", "failed",
             "id gaps", "no buf", "fake CPU");
  double total = 0;
  double fakes_total = 0;
  for (int i = 0; i < n; ++i) {
    const aravis::AravisCameraStats st = cameras[i]->stats();
    const double mbs = static_cast<double>(bytes[i]) / wall / 1e6;
    total += mbs;
    fakes_total += fake_cpu[i];
    fmt::print("{:<16} {:>9.2f} {:>8} {:>7} {:>8} {:>8} {:>8.1f}%\n", ids[i], mbs, st.frames,
               st.failed, st.id_gaps, st.no_buffer_frames, 100 * fake_cpu[i] / wall);
  }
  const double expected = width * height * fps / 1e6;
  fmt::print(
      "total {:.1f} MB/s ({:.1f} expected); driver + Aravis receive: {:.1f}% of a core in all, "
      "{:.2f}% per camera, {:.2f}% per MB/s; the fakes: {:.1f}% of a core in all\n",
      total, expected * n, 100 * cpu / wall, 100 * cpu / wall / n, 100 * cpu / wall / total,
      100 * fakes_total / wall);
  fmt::print("(* frames since start, the 0.5 s before the measurement included)\n");
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (!test::private_network_ready()) {
    std::fprintf(stderr, "bench_aravis: %s\n", test::private_network_problem().c_str());
    return 1;
  }
  if (argc >= 6 && argc <= 8) {
    return run(std::atoi(argv[1]), std::atoi(argv[2]), std::atoi(argv[3]), std::atof(argv[4]),
               std::atof(argv[5]), argc >= 7 ? std::atoi(argv[6]) : 0,
               argc == 8 ? std::strtoull(argv[7], nullptr, 10) : 0);
  }
  std::printf(
      "Rerun: build/bench/bench_aravis [cameras width height fps seconds [packet [socket]]]\n\n");
  if (const int rc = run(16, 512, 512, 25, 5); rc != 0) return rc;
  std::printf("\n");
  if (const int rc = run(4, 2048, 2048, 10, 5); rc != 0) return rc;
  std::printf("\n");
  return run(4, 2048, 2048, 10, 5, 8192);
}
