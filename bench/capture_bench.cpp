// The whole capture path on the real sim driver: sim16 (16 cameras, 1024 x 1024) streaming Mono8
// at 30 fps into the frame ring through a CaptureSession, with a lossless consumer that takes
// every set, for OMNICAP_BENCH_SECONDS (default 10; the soak is 60). Prints the sets,
// every loss (must be 0: dropped, late, rejected, missing, consumer overflow), the skew, and CPU
// as a share of one core: the whole process (the 16 driver threads copying 480 MiB/s of pixels
// included), and the synchronizer thread alone (what the ring itself costs). The one-off render
// of the 16 images (at open) is timed apart.
// Rerun: build/bench/bench_capture   (OMNICAP_BENCH_SECONDS=60 build/bench/bench_capture for
//        the soak). Google Benchmark prints the machine.

#include <sys/resource.h>

#include <chrono>
#include <cstdint>
#include <cstdlib>
#include <memory>
#include <thread>
#include <vector>

#include <benchmark/benchmark.h>

#include "omnicap/config/rig.h"
#include "omnicap/config/sim_setup.h"
#include "omnicap/drivers/sim/sim_driver.h"
#include "omnicap/pipeline/capture_session.h"

namespace {

using namespace omnicap;
using Clock = std::chrono::steady_clock;

double process_cpu_s() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) +
         static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec) / 1e6;
}

void BM_Sim16Capture30fps(benchmark::State& state) {
  double seconds = 10;
  if (const char* s = std::getenv("OMNICAP_BENCH_SECONDS")) seconds = std::max(1.0, std::atof(s));
  for (auto _ : state) {
    auto driver = std::move(
        *drivers::sim::SimDriver::create(*config::default_rig(), *config::default_scene(), {}));
    const auto render_start = Clock::now();
    for (std::size_t i = 0; i < driver->rig().cameras.size(); ++i) (void)driver->images(i);
    const double render_s = std::chrono::duration<double>(Clock::now() - render_start).count();

    std::vector<std::unique_ptr<drivers::Camera>> cameras;
    const auto infos = driver->discover();
    for (const auto& info : *infos) cameras.push_back(std::move(*driver->create(info)));
    pipeline::CaptureSettings settings;
    settings.camera.frame_rate_hz = 30;
    settings.camera.exposure_us = 10000;
    settings.buffers = 8;
    settings.lossless.push_back({});
    auto session = std::move(*pipeline::CaptureSession::create(std::move(cameras), settings));

    std::uint64_t sets = 0;
    std::uint64_t incomplete = 0;
    std::uint64_t lost = 0;
    std::thread consumer([&] {
      session->ring().lossless(0).take_until_closed([&](pipeline::LosslessConsumer::Delivery& d) {
        ++sets;
        incomplete += d.set->complete() ? 0 : 1;
        lost += d.lost_before;
      });
    });
    const double cpu0 = process_cpu_s();
    const auto t0 = Clock::now();
    if (!session->start()) state.SkipWithError("capture did not start");
    std::this_thread::sleep_for(std::chrono::duration<double>(seconds));
    session->stop();
    const double wall = std::chrono::duration<double>(Clock::now() - t0).count();
    const double cpu = process_cpu_s() - cpu0;
    consumer.join();

    const pipeline::RingStats st = session->ring().stats();
    std::uint64_t losses = lost;
    for (const auto& c : st.cameras) {
      losses += c.id_gaps + c.overflow + c.late + c.rejected + c.missing_in_sets;
    }
    for (const auto& c : st.consumers) losses += c.overflow_sets;
    state.counters["seconds"] = wall;
    state.counters["sets"] = static_cast<double>(sets);
    state.counters["sets_complete"] = static_cast<double>(st.sets_complete);
    state.counters["sets_incomplete"] = static_cast<double>(st.sets_incomplete);
    state.counters["sets_cut_at_edges"] =
        static_cast<double>(st.sets_cut_at_start + st.sets_cut_at_stop);
    state.counters["losses"] = static_cast<double>(losses);
    state.counters["skew_p99_us"] = static_cast<double>(st.skew_p99_ns) / 1e3;
    state.counters["process_cpu_pct"] = 100.0 * cpu / wall;
    state.counters["ring_cpu_pct"] =
        100.0 * static_cast<double>(st.synchronizer_cpu_ns) / (wall * 1e9);
    state.counters["render_s"] = render_s;
  }
}
BENCHMARK(BM_Sim16Capture30fps)->Iterations(1)->Unit(benchmark::kSecond)->UseRealTime();

}  // namespace
