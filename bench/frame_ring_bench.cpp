// The synchronized frame ring with 16 producer threads (one per camera, as drivers run them),
// one synchronizer and a lossless consumer:
//  - BM_HandOff16: producers hand frames over as fast as the ring takes them (they wait for a
//    free buffer: back-pressure); hand-offs per second, and the latency from a producer's
//    on_frame() to the consumer holding the complete set (p50 / p99 / max).
//  - BM_Paced16x30fps: 16 cameras at 30 fps with 1 MiB buffers (1024 x 1024 Mono8) for
//    OMNICAP_BENCH_SECONDS (default 5; the soak is 60): drops anywhere (must be 0), the
//    same latencies, and the CPU the ring itself costs: the synchronizer thread's CPU time and
//    the producers' time inside on_frame(), as a share of one core. Frames are not filled: the
//    cost of rendering or receiving pixels belongs to the driver, not the ring. wake_late_p99_us
//    is how late the producers' timers fired (the machine, not the ring): a set is only as early
//    as its latest camera, so p99_us includes it and set_p99_us does not.
// Rerun: build/bench/bench_frame_ring   (OMNICAP_BENCH_SECONDS=60 build/bench/bench_frame_ring
//        --benchmark_filter=Paced for the soak). Google Benchmark prints the machine.

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <thread>
#include <vector>

#include <benchmark/benchmark.h>

#include "omnicap/pipeline/frame_ring.h"
#include "omnicap/pipeline/histogram.h"

namespace {

using namespace omnicap;
using namespace omnicap::pipeline;

constexpr std::size_t kCameras = 16;

FrameRingConfig config(std::uint32_t buffers, std::size_t bytes) {
  FrameRingConfig c;
  for (std::size_t i = 0; i < kCameras; ++i) {
    c.cameras.push_back({"cam" + std::to_string(i), buffers, bytes, FrameIdSpace::gige_vision()});
  }
  c.group_by = GroupBy::trigger_sequence;
  c.clock = ClockDomain::shared;
  c.deadline_ns = 1'000'000'000;
  c.queue_capacity = 64;
  c.window = 64;
  c.lossless = {LosslessOptions{"recorder", 64, 256}};
  return c;
}

/// Hands one frame of trigger t to camera c's port; false when no buffer is free.
bool hand_off(FrameRing& ring, std::size_t c, std::uint64_t t, std::uint64_t id) {
  drivers::FrameBuffer buffer = ring.pool(c).acquire(64);
  if (!buffer) return false;
  drivers::FrameInfo info;
  info.frame_id = id;
  info.trigger_sequence = t;
  info.device_timestamp_ns = static_cast<std::int64_t>(t) * 33'333'333;
  info.host_timestamp_ns = FrameRing::now_ns();
  info.bytes_used = 64;
  ring.port(c).on_frame(std::move(buffer), info);
  return true;
}

/// The consumer: takes every set, records each frame's producer-to-consumer latency, and the
/// latency from the set's last hand-off (what the ring adds once the set is complete; a frame's
/// own latency also includes waiting for the slowest camera of its set).
struct Consumer {
  DurationHistogram latency;
  DurationHistogram from_last;
  std::uint64_t sets = 0;
  std::uint64_t incomplete = 0;
  std::uint64_t lost = 0;

  void run(FrameRing& ring) {
    ring.lossless(0).take_until_closed([this](LosslessConsumer::Delivery& d) {
      const std::int64_t now = FrameRing::now_ns();
      ++sets;
      lost += d.lost_before;
      if (!d.set->complete()) ++incomplete;
      std::int64_t last = 0;
      for (const SetMember& m : d.set->members()) {
        if (!m.frame) continue;
        latency.record(now - m.frame.info().host_timestamp_ns);
        last = std::max(last, m.frame.info().host_timestamp_ns);
      }
      from_last.record(now - last);
    });
  }
};

void report(benchmark::State& state, const FrameRing& ring, const Consumer& consumer,
            double seconds, std::uint64_t frames) {
  const RingStats st = ring.stats();
  std::uint64_t drops = 0;
  for (const CameraStats& c : st.cameras) {
    drops += c.overflow + c.late + c.rejected + c.id_gaps + c.missing_in_sets;
  }
  for (const ConsumerStats& c : st.consumers) drops += c.overflow_sets;
  state.counters["handoffs_per_s"] = static_cast<double>(frames) / seconds;
  state.counters["sets"] = static_cast<double>(consumer.sets);
  state.counters["drops"] = static_cast<double>(drops + consumer.incomplete + consumer.lost);
  state.counters["p50_us"] = static_cast<double>(consumer.latency.quantile(0.5)) / 1e3;
  state.counters["p99_us"] = static_cast<double>(consumer.latency.quantile(0.99)) / 1e3;
  state.counters["max_us"] = static_cast<double>(consumer.latency.max()) / 1e3;
  state.counters["set_p50_us"] = static_cast<double>(consumer.from_last.quantile(0.5)) / 1e3;
  state.counters["set_p99_us"] = static_cast<double>(consumer.from_last.quantile(0.99)) / 1e3;
  state.counters["sync_cpu_pct"] =
      100.0 * static_cast<double>(st.synchronizer_cpu_ns) / (seconds * 1e9);
  state.counters["set_high_water"] = st.sets_high_water;
}

void BM_HandOff16(benchmark::State& state) {
  const auto per_camera = static_cast<std::uint64_t>(state.range(0));
  for (auto _ : state) {
    auto ring = std::move(*FrameRing::create(config(64, 64)));
    Consumer consumer;
    std::thread consumer_thread([&] { consumer.run(*ring); });
    (void)ring->start();
    const auto start = std::chrono::steady_clock::now();
    std::vector<std::thread> producers;
    for (std::size_t c = 0; c < kCameras; ++c) {
      producers.emplace_back([&ring, c, per_camera] {
        std::uint64_t id = 65400;
        for (std::uint64_t t = 0; t < per_camera; ++t) {
          while (!hand_off(*ring, c, t, id)) std::this_thread::yield();
          id = id == 65535 ? 1 : id + 1;
        }
      });
    }
    for (auto& p : producers) p.join();
    ring->stop();
    consumer_thread.join();
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    state.SetIterationTime(seconds);
    report(state, *ring, consumer, seconds, per_camera * kCameras);
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(per_camera * kCameras));
}
BENCHMARK(BM_HandOff16)->Arg(20000)->Iterations(1)->UseManualTime()->Unit(benchmark::kSecond);

void BM_Paced16x30fps(benchmark::State& state) {
  double seconds = 5;
  if (const char* s = std::getenv("OMNICAP_BENCH_SECONDS")) seconds = std::max(1.0, std::atof(s));
  const auto frames = static_cast<std::uint64_t>(seconds * 30);
  for (auto _ : state) {
    // 8 buffers of 1 MiB per camera: 128 MiB, touched once at creation.
    auto ring = std::move(*FrameRing::create(config(8, 1024 * 1024)));
    Consumer consumer;
    std::thread consumer_thread([&] { consumer.run(*ring); });
    (void)ring->start();
    std::atomic<std::int64_t> port_ns{0};
    std::atomic<std::uint64_t> no_buffer{0};
    std::vector<DurationHistogram> wake_late(kCameras);  // how late each producer woke
    const auto start = std::chrono::steady_clock::now() + std::chrono::milliseconds(50);
    std::vector<std::thread> producers;
    for (std::size_t c = 0; c < kCameras; ++c) {
      producers.emplace_back([&, c] {
        std::uint64_t id = 65400;
        std::int64_t spent = 0;
        for (std::uint64_t t = 0; t < frames; ++t) {
          const auto due = start + std::chrono::nanoseconds(t * 33'333'333);
          std::this_thread::sleep_until(due);
          const std::int64_t t0 = FrameRing::now_ns();
          wake_late[c].record(t0 - due.time_since_epoch() / std::chrono::nanoseconds(1));
          if (!hand_off(*ring, c, t, id)) no_buffer.fetch_add(1);
          spent += FrameRing::now_ns() - t0;
          id = id == 65535 ? 1 : id + 1;
        }
        port_ns.fetch_add(spent);
      });
    }
    for (auto& p : producers) p.join();
    ring->stop();
    consumer_thread.join();
    const double wall =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    state.SetIterationTime(wall);
    report(state, *ring, consumer, wall, frames * kCameras);
    state.counters["drops"] += static_cast<double>(no_buffer.load());
    state.counters["port_cpu_pct"] = 100.0 * static_cast<double>(port_ns.load()) / (wall * 1e9);
    state.counters["port_ns_per_frame"] =
        static_cast<double>(port_ns.load()) / static_cast<double>(frames * kCameras);
    std::int64_t late_p99 = 0;
    for (const DurationHistogram& h : wake_late) late_p99 = std::max(late_p99, h.quantile(0.99));
    state.counters["wake_late_p99_us"] = static_cast<double>(late_p99) / 1e3;
  }
}
BENCHMARK(BM_Paced16x30fps)->Iterations(1)->UseManualTime()->Unit(benchmark::kSecond);

}  // namespace
