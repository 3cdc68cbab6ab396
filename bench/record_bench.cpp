// The recorder's sustained write rate (issue 8): 16 cameras of 1024 x 1024 Mono8 (16 MiB a set)
// through the frame ring into record::Recorder, beside the disk's own sequential write rate
// measured in the same run on the same directory.
//
//  - disk: our own sequential writes in 16 MiB blocks, then one fdatasync: buffered (what `dd
//    bs=16M conv=fdatasync` measures) and with O_DIRECT.
//  - the recorder's write paths (--write): segments written buffered (pwrite into the page cache)
//    and with O_DIRECT (RecorderOptions::direct_io, the default; mcap_writer.h), each preallocated
//    --preallocate MiB at a time (RecorderOptions::preallocate_bytes) with fdatasync on a thread
//    of its own (RecorderOptions::sync_in_background); --compare-preallocate and --compare-sync
//    add the same path without preallocation and with the writer thread syncing;
//    --compare-sync-ms MS (repeatable) with fdatasync every MS ms instead of every --sync-ms
//    (RecorderOptions::sync_ns, 5 s by default), --compare-queue-mib MIB (repeatable) with a
//    write queue of MIB instead of --queue-mib (RecorderOptions::write_queue_bytes, 1 GiB).
//  - 30 fps, for --seconds each, between disk tests of --disk-gib GiB before and after: a
//    producer stands in for 16 hardware-triggered cameras: every 1/30 s it takes one buffer from
//    each camera's pool and hands it to the camera's port, as a driver thread does; a camera with
//    no free buffer loses that frame (counted, as a driver's no_buffer loss).
//  - maximum: the same producer without a clock: it waits for free buffers, so it runs exactly
//    as fast as the ring and the recorder take sets (the recorder's back-pressure). Since a VM's
//    disk swings by 2x within minutes, it runs in --rounds rounds: disk, recorder, disk,
//    recorder, ..., disk (O_DIRECT disk tests and recorder runs of --round-seconds each), each
//    recorder run given as a share of the mean of the disk tests either side of it, and the
//    median over the rounds. --rounds 0: one run of --seconds between the --disk-gib tests.
//    The disk tests are what `dd if=/dev/zero of=F bs=16M oflag=direct conv=fdatasync` does
//    (strace of dd: open with O_WRONLY|O_CREAT|O_TRUNC|O_DIRECT, 16 MiB writes, one fdatasync):
//    no preallocation, one flush at the end. A recorder run's rate includes its start and its
//    finish (the write queue drained, the last segment closed and synced), so rounds longer than
//    the sync interval are what measure it sustained; shorter ones never see a sync.
//    --disk-sync-ms: the rounds' disk tests fdatasync as often as the recorder does, for its
//    rate under the same power-loss bound.
// The producer writes no pixels (a camera's DMA does: the buffers are filled once), so the CPU
// share is the ring's, the recorder's encoder and writer threads' and the kernel's writes, as a
// share of one core (getrusage of the process over wall time). Each run also prints where the
// writer's time went (RecorderStats::times).
//
// Rerun: build/bench/bench_record [--dir DIR] [--seconds 8] [--disk-gib 4] [--write both]
//          [--rounds 4] [--round-seconds 4] [--preallocate 256] [--compare-preallocate]
//          [--compare-sync] [--sync-ms 5000] [--sync-mib 0] [--queue-mib 1024]
//          [--compare-sync-ms 1000] [--compare-queue-mib 0] [--disk-sync-ms 1000]
//   (DIR: on the disk to measure, default /tmp; it needs about (rate x seconds) free, twice.)

#include <fcntl.h>
#include <sys/resource.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <fmt/core.h>
#include <CLI/CLI.hpp>

#include "omnicap/pipeline/frame_ring.h"
#include "omnicap/record/recorder.h"

namespace {

using namespace omnicap;
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

constexpr int kCameras = 16;
constexpr int kSide = 1024;
constexpr std::size_t kFrameBytes = std::size_t{kSide} * kSide;
constexpr double kMiB = 1024.0 * 1024.0;

double process_cpu_s() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) +
         static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec) / 1e6;
}

double seconds_since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

/// Sequential writes of `bytes` to DIR/file in 16 MiB blocks (or for `seconds`, when more than
/// 0), ending with fdatasync: MiB/s.
double disk_rate(const fs::path& dir, std::uint64_t bytes, bool direct, double seconds = 0,
                 std::int64_t sync_ms = 0) {
  const fs::path file = dir / (direct ? "disk-direct.bin" : "disk-buffered.bin");
  const int fd = ::open(file.c_str(),
                        O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC | (direct ? O_DIRECT : 0), 0644);
  if (fd < 0) {
    fmt::print(stderr, "{}: cannot create: {}\n", file.string(), std::strerror(errno));
    return 0;
  }
  constexpr std::size_t kBlock = 16u << 20;
  void* p = nullptr;
  if (::posix_memalign(&p, 4096, kBlock) != 0) std::abort();
  std::memset(p, 0x5a, kBlock);  // not zeros: nothing on the way may skip them
  const auto t0 = Clock::now();
  std::uint64_t done = 0;
  bool ok = true;
  auto last_sync = t0;
  while (ok && (seconds > 0 ? seconds_since(t0) < seconds : done < bytes)) {
    const ssize_t n = ::write(fd, p, kBlock);
    ok = n == static_cast<ssize_t>(kBlock);
    done += ok ? kBlock : 0;
    // The recorder's durability, for a like-for-like figure: an fdatasync every sync_ms.
    if (ok && sync_ms > 0 && seconds_since(last_sync) * 1000 >= static_cast<double>(sync_ms)) {
      ok = ::fdatasync(fd) == 0;
      last_sync = Clock::now();
    }
  }
  ok = ok && ::fdatasync(fd) == 0;
  const double s = seconds_since(t0);
  ::close(fd);
  std::free(p);
  fs::remove(file);
  if (!ok) fmt::print(stderr, "{}: write failed: {}\n", file.string(), std::strerror(errno));
  return ok ? static_cast<double>(done) / kMiB / s : 0;
}

/// How the recorder writes in a run.
struct Variant {
  bool direct = true;
  std::uint64_t preallocate = 0;             // RecorderOptions::preallocate_bytes
  bool background_sync = true;               // RecorderOptions::sync_in_background
  std::int64_t sync_ms = default_sync_ms();  // RecorderOptions::sync_ns: the power-loss bound
  std::uint64_t sync_bytes = record::RecorderOptions{}.sync_bytes;
  std::uint64_t queue_bytes = default_queue();  // RecorderOptions::write_queue_bytes
  static std::int64_t default_sync_ms() { return record::RecorderOptions{}.sync_ns / 1'000'000; }
  static std::uint64_t default_queue() { return record::RecorderOptions{}.write_queue_bytes; }
  [[nodiscard]] std::string name() const {
    return fmt::format(
        "{}{}{}{}{}{}", direct ? "direct" : "buffered",
        preallocate > 0 ? fmt::format(" prealloc {} MiB", preallocate >> 20)
                        : std::string(" no prealloc"),
        background_sync ? " bg sync" : " inline sync",
        sync_ms != default_sync_ms() ? fmt::format(" every {} ms", sync_ms) : std::string(),
        sync_bytes > 0 ? fmt::format(" or {} MiB", sync_bytes >> 20) : std::string(),
        queue_bytes != default_queue() ? fmt::format(" queue {} MiB", queue_bytes >> 20)
                                       : std::string());
  }
};

struct Run {
  double wall_s = 0;
  double cpu_share = 0;  // of one core
  double rate_mib_s = 0;
  double set_rate = 0;
  record::RecorderStats recorder;
  std::uint64_t producer_losses = 0;    // frames a camera had no buffer for (30 fps only)
  std::uint64_t ring_losses = 0;        // frames the ring dropped: queue overflow, late, rejected
  std::uint64_t consumer_overflow = 0;  // sets the ring dropped for the recorder
  std::uint64_t incomplete_sets = 0;    // written sets missing a camera (for the losses above)
};

/// 16 cameras into the ring and the recorder for `seconds`; fps 0 = as fast as it takes them.
Run record_for(const fs::path& dir, double seconds, double fps, const Variant& variant) {
  pipeline::FrameRingConfig rc;
  rc.group_by = pipeline::GroupBy::trigger_sequence;  // the sets of a triggered rig
  rc.frame_period_ns = static_cast<std::int64_t>(1e9 / (fps > 0 ? fps : 30));
  rc.tolerance_ns = 2'000'000;
  rc.deadline_ns = 1'000'000'000;
  for (int i = 0; i < kCameras; ++i) {
    rc.cameras.push_back(
        {fmt::format("cam{:02d}", i), 16, kFrameBytes, pipeline::FrameIdSpace::unbounded()});
  }
  rc.lossless.push_back({});
  auto ring = std::move(*pipeline::FrameRing::create(std::move(rc)));
  // Fill every buffer once: the recorder writes what a camera would have delivered.
  for (int c = 0; c < kCameras; ++c) {
    std::vector<drivers::FrameBuffer> all;
    while (auto b = ring->pool(c).acquire(kFrameBytes)) {
      for (std::size_t k = 0; k < kFrameBytes; ++k) {
        b.data()[k] = static_cast<std::byte>((k * 31 + static_cast<std::size_t>(c)) & 0xff);
      }
      all.push_back(std::move(b));
    }
  }
  record::RecorderOptions ro;
  ro.take_dir = dir / (fps > 0 ? "take-30fps" : "take-max");
  ro.direct_io = variant.direct;
  ro.preallocate_bytes = variant.preallocate;
  ro.sync_in_background = variant.background_sync;
  ro.sync_ns = variant.sync_ms * 1'000'000;
  ro.sync_bytes = variant.sync_bytes;
  ro.write_queue_bytes = variant.queue_bytes;
  for (int i = 0; i < kCameras; ++i) ro.camera_ids.push_back(fmt::format("cam{:02d}", i));
  auto recorder = record::Recorder::create(ring->lossless(0), ro);
  if (!recorder) {
    fmt::print(stderr, "{}\n", recorder.error().message());
    std::exit(1);
  }
  if (!ring->start()) std::exit(1);

  Run r;
  std::atomic<bool> stop{false};
  std::thread producer([&] {
    const auto t0 = Clock::now();
    for (std::uint64_t k = 0; !stop.load(std::memory_order_relaxed); ++k) {
      if (fps > 0)
        std::this_thread::sleep_until(
            t0 + std::chrono::nanoseconds(static_cast<std::int64_t>(k * 1e9 / fps)));
      const std::int64_t now = pipeline::FrameRing::now_ns();
      for (int c = 0; c < kCameras; ++c) {
        drivers::FrameBuffer b = ring->pool(c).acquire(kFrameBytes);
        while (!b && fps == 0 && !stop.load(std::memory_order_relaxed)) {
          std::this_thread::sleep_for(std::chrono::microseconds(200));  // back-pressure
          b = ring->pool(c).acquire(kFrameBytes);
        }
        if (!b) {
          if (fps > 0) {
            ring->port(c).on_lost({1, drivers::LossReason::no_buffer, k + 1});
            ++r.producer_losses;
          }
          continue;
        }
        drivers::FrameInfo info;
        info.frame_id = k + 1;
        info.trigger_sequence = k;
        info.device_timestamp_ns = info.host_timestamp_ns = now;
        info.width = info.height = kSide;
        info.stride = kSide;
        info.pixel_format = drivers::PixelFormat::mono8;
        info.bytes_used = kFrameBytes;
        ring->port(c).on_frame(std::move(b), info);
      }
    }
  });
  const double cpu0 = process_cpu_s();
  const auto t0 = Clock::now();
  (*recorder)->start();
  std::this_thread::sleep_for(std::chrono::duration<double>(seconds));
  stop.store(true);
  producer.join();
  ring->stop();
  auto finished = (*recorder)->finish();
  r.wall_s = seconds_since(t0);
  r.cpu_share = (process_cpu_s() - cpu0) / r.wall_s;
  if (!finished) {
    fmt::print(stderr, "{}\n", finished.error().message());
    std::exit(1);
  }
  r.recorder = *finished;
  r.rate_mib_s = static_cast<double>(r.recorder.bytes_written) / kMiB / r.wall_s;
  r.set_rate = static_cast<double>(r.recorder.sets_written) / r.wall_s;
  const pipeline::RingStats st = ring->stats();
  // A frame a camera had no buffer for also shows as an id gap and a missing member: counted
  // once, as the camera's loss.
  for (const auto& c : st.cameras) r.ring_losses += c.overflow + c.late + c.rejected;
  r.incomplete_sets = st.sets_incomplete;
  for (const auto& c : st.consumers) r.consumer_overflow += c.overflow_sets;
  recorder->reset();
  fs::remove_all(ro.take_dir);
  return r;
}

void print_run(const std::string& name, const Run& r, const std::string& against) {
  const std::uint64_t sets_lost =
      r.consumer_overflow + r.recorder.sets_lost_overflow + r.recorder.sets_lost_write;
  const auto& t = r.recorder.times;
  fmt::print(
      "{:<34} {:5.0f} MiB/s{} {:5.1f} sets/s {:5} sets written; drops: {} frames no buffer (the "
      "recorder behind), {} in the ring, {} sets lost, {} sets incomplete; CPU {:.0f}% of one "
      "core; {:.1f} s; writer: idle {:.2f} s, append {:.2f} s (copy {:.2f}, pwrite {:.2f}, "
      "fallocate {:.3f}; {} of {} in place); fdatasync {:.3f} s in {} (longest {:.0f} ms); close "
      "{:.2f} s; encoder "
      "waited {:.2f} s for a free block; queue peak {:.0f} MiB in {} blocks{}{}\n",
      name, r.rate_mib_s, against, r.set_rate, r.recorder.sets_written, r.producer_losses,
      r.ring_losses, sets_lost, r.incomplete_sets, 100.0 * r.cpu_share, r.wall_s, t.writer_idle_s,
      t.append_s, t.copy_s, t.pwrite_s, t.allocate_s, t.in_place, t.appends, t.sync_s, t.syncs,
      1e3 * t.sync_max_s, t.close_s, t.encoder_wait_s,
      static_cast<double>(r.recorder.queue_peak_bytes) / kMiB, r.recorder.blocks,
      r.recorder.direct_io_refused.empty()
          ? ""
          : " (O_DIRECT refused: " + r.recorder.direct_io_refused + ")",
      r.recorder.preallocation_refused.empty()
          ? ""
          : " (no preallocation: " + r.recorder.preallocation_refused + ")");
}

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 == 1 ? v[n / 2] : (v[n / 2 - 1] + v[n / 2]) / 2;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"The recorder's sustained write rate beside the disk's (issue 8)"};
  std::string dir = "/tmp";
  double seconds = 8;
  double disk_gib = 4;
  std::string write = "both";
  int rounds = 4;
  double round_seconds = 4;
  double preallocate_mib = 256;
  bool compare_preallocate = false;
  bool compare_sync = false;
  std::vector<std::int64_t> compare_sync_ms;
  std::vector<double> compare_queue_mib;
  std::int64_t disk_sync_ms = 0;
  std::int64_t sync_ms = Variant::default_sync_ms();
  double sync_mib = 0;
  double queue_mib = static_cast<double>(Variant::default_queue()) / kMiB;
  app.add_option("--dir", dir, "Directory on the disk to measure")->capture_default_str();
  app.add_option("--seconds", seconds,
                 "Seconds of each 30 fps run (and of the maximum with --rounds 0)")
      ->check(CLI::Range(1.0, 600.0))
      ->capture_default_str();
  app.add_option("--disk-gib", disk_gib,
                 "GiB of each disk write test before and after the 30 fps runs (0: none)")
      ->check(CLI::Range(0.0, 64.0))
      ->capture_default_str();
  app.add_option("--write", write, "The recorder's write path: buffered, direct or both")
      ->check(CLI::IsMember({"both", "buffered", "direct"}))
      ->capture_default_str();
  app.add_option("--rounds", rounds,
                 "Rounds of the maximum rate, each between two O_DIRECT disk tests (0: one run "
                 "of --seconds between the --disk-gib tests, as before)")
      ->check(CLI::Range(0, 100))
      ->capture_default_str();
  app.add_option("--round-seconds", round_seconds,
                 "Seconds of each round's recorder run and of each disk test between them")
      ->check(CLI::Range(1.0, 600.0))
      ->capture_default_str();
  app.add_option("--preallocate", preallocate_mib,
                 "MiB a step the recorder allocates its segments ahead (0: none)")
      ->check(CLI::Range(0.0, 65536.0))
      ->capture_default_str();
  app.add_flag("--compare-preallocate", compare_preallocate,
               "Also run each write path without preallocation, in the same rounds");
  app.add_flag("--compare-sync", compare_sync,
               "Also run each write path with its fdatasync on the writer thread, in the same "
               "rounds");
  app.add_option("--sync-ms", sync_ms,
                 "The recorder's fdatasync interval (RecorderOptions::sync_ns), every variant")
      ->check(CLI::Range(1, 600000))
      ->capture_default_str();
  app.add_option("--sync-mib", sync_mib,
                 "...and an fdatasync once this many MiB were written since the last "
                 "(RecorderOptions::sync_bytes; 0: by time only)")
      ->check(CLI::Range(0.0, 1e6))
      ->capture_default_str();
  app.add_option("--queue-mib", queue_mib,
                 "The recorder's write queue (RecorderOptions::write_queue_bytes), every variant")
      ->check(CLI::Range(0.0, 1e6))
      ->capture_default_str();
  app.add_option("--compare-sync-ms", compare_sync_ms,
                 "Also run each write path with fdatasync every MS ms instead (one variant "
                 "each; a different power-loss bound), in the same rounds")
      ->check(CLI::Range(1, 600000));
  app.add_option("--compare-queue-mib", compare_queue_mib,
                 "Also run each write path with a write queue of MIB instead (one variant each), "
                 "in the same rounds")
      ->check(CLI::Range(0.0, 1e6));
  app.add_option("--disk-sync-ms", disk_sync_ms,
                 "The rounds' disk tests fdatasync every MS ms while they write, as the recorder "
                 "does (0: once at the end, as dd conv=fdatasync)")
      ->check(CLI::Range(0, 600000))
      ->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  const fs::path work = fs::path(dir) / fmt::format("omnicap-bench-record-{}", ::getpid());
  fs::create_directories(work);
  struct statvfs v {};
  ::statvfs(work.c_str(), &v);
  fmt::print(
      "bench_record: {} cameras x {}x{} Mono8 ({:.0f} MiB a set) in {}; {} cores; {:.1f} GB free\n",
      kCameras, kSide, kSide, kCameras * kFrameBytes / kMiB, work.string(),
      std::thread::hardware_concurrency(),
      static_cast<double>(v.f_bavail) * static_cast<double>(v.f_frsize) / 1e9);
  const auto prealloc = static_cast<std::uint64_t>(preallocate_mib * kMiB);
  std::vector<Variant> variants;
  const auto mib = [](double m) { return static_cast<std::uint64_t>(m * kMiB); };
  for (const bool direct : {false, true}) {
    if ((direct && write == "buffered") || (!direct && write == "direct")) continue;
    const Variant base{direct, prealloc, true, sync_ms, mib(sync_mib), mib(queue_mib)};
    if (compare_preallocate && prealloc > 0) {
      Variant va = base;
      va.preallocate = 0;
      va.background_sync = !compare_sync;
      variants.push_back(va);
    }
    if (compare_sync) {
      Variant va = base;
      va.background_sync = false;
      variants.push_back(va);
    }
    variants.push_back(base);
    for (const std::int64_t ms : compare_sync_ms) {
      Variant va = base;
      va.sync_ms = ms;
      variants.push_back(va);
    }
    for (const double q : compare_queue_mib) {
      Variant va = base;
      va.queue_bytes = mib(q);
      variants.push_back(va);
    }
  }

  // 30 fps (and the maximum, with --rounds 0) between the --disk-gib disk tests.
  const auto gib = static_cast<std::uint64_t>(disk_gib * 1024 * kMiB);
  double buffered_before = 0;
  double direct_before = 0;
  if (gib > 0) {
    buffered_before = disk_rate(work, gib, false);
    direct_before = disk_rate(work, gib, true);
    fmt::print(
        "disk before: {:.0f} MiB/s buffered + fdatasync, {:.0f} MiB/s O_DIRECT ({} GiB each)\n",
        buffered_before, direct_before, disk_gib);
  }
  std::vector<std::pair<std::string, Run>> runs;
  for (const double fps : rounds > 0 ? std::vector<double>{30.0} : std::vector<double>{30.0, 0.0}) {
    for (const Variant& va : variants) {
      runs.emplace_back(fmt::format("{} {}", fps > 0 ? "30 fps" : "maximum", va.name()),
                        record_for(work, seconds, fps, va));
    }
  }
  if (gib > 0) {
    const double buffered_after = disk_rate(work, gib, false);
    const double direct_after = disk_rate(work, gib, true);
    fmt::print("disk after:  {:.0f} MiB/s buffered + fdatasync, {:.0f} MiB/s O_DIRECT\n",
               buffered_after, direct_after);
    const double buffered = (buffered_before + buffered_after) / 2;
    const double direct = (direct_before + direct_after) / 2;
    fmt::print(
        "recorder, against the disk's rates (means of before and after): {:.0f} MiB/s buffered, "
        "{:.0f} MiB/s O_DIRECT:\n",
        buffered, direct);
    for (const auto& [name, run] : runs) {
      print_run(name, run,
                fmt::format(" {:5.1f}% of buffered {:5.1f}% of O_DIRECT",
                            100.0 * run.rate_mib_s / buffered, 100.0 * run.rate_mib_s / direct));
    }
  } else {
    for (const auto& [name, run] : runs) print_run(name, run, "");
  }

  // The maximum in rounds: disk, recorder, disk, recorder, ..., disk (O_DIRECT disk tests of
  // --round-seconds each): each recorder run against the mean of the disk tests either side.
  if (rounds > 0) {
    fmt::print(
        "maximum rate, {} rounds of {} s: each recorder run between two {} s O_DIRECT disk "
        "tests ({}), as a share of their mean\n",
        rounds, round_seconds, round_seconds,
        disk_sync_ms > 0 ? fmt::format("fdatasync every {} ms", disk_sync_ms)
                         : std::string("one fdatasync at the end"));
    std::vector<std::vector<double>> shares(variants.size());
    std::vector<std::vector<double>> rates(variants.size());
    std::vector<double> disks;
    double disk = disk_rate(work, 0, true, round_seconds, disk_sync_ms);
    disks.push_back(disk);
    for (int k = 0; k < rounds; ++k) {
      for (std::size_t i = 0; i < variants.size(); ++i) {
        const Run run = record_for(work, round_seconds, 0, variants[i]);
        const double after = disk_rate(work, 0, true, round_seconds, disk_sync_ms);
        disks.push_back(after);
        const double mean = (disk + after) / 2;
        const double share = mean > 0 ? 100.0 * run.rate_mib_s / mean : 0;
        shares[i].push_back(share);
        rates[i].push_back(run.rate_mib_s);
        print_run(
            fmt::format("round {} maximum {}", k + 1, variants[i].name()), run,
            fmt::format(" {:5.1f}% of the disk's {:.0f} -> {:.0f} MiB/s", share, disk, after));
        disk = after;
      }
    }
    const auto [lo, hi] = std::minmax_element(disks.begin(), disks.end());
    fmt::print("disk O_DIRECT over the rounds: {:.0f}-{:.0f} MiB/s, median {:.0f}\n", *lo, *hi,
               median(disks));
    for (std::size_t i = 0; i < variants.size(); ++i) {
      std::string each;
      for (const double x : shares[i]) each += fmt::format("{}{:.0f}%", each.empty() ? "" : " ", x);
      fmt::print("maximum {}: median {:.0f} MiB/s, {:.1f}% of the disk (rounds: {})\n",
                 variants[i].name(), median(rates[i]), median(shares[i]), each);
    }
  }
  std::string more;
  for (const std::int64_t ms : compare_sync_ms) more += fmt::format(" --compare-sync-ms {}", ms);
  for (const double q : compare_queue_mib) more += fmt::format(" --compare-queue-mib {}", q);
  fmt::print(
      "30 fps needs {:.0f} MiB/s; rerun: {} --dir {} --seconds {} --disk-gib {} --write {} "
      "--rounds {} --round-seconds {} --preallocate {} --sync-ms {} --sync-mib {} --queue-mib "
      "{}{}{}{}{}\n",
      30 * kCameras * kFrameBytes / kMiB, argv[0], dir, seconds, disk_gib, write, rounds,
      round_seconds, preallocate_mib, sync_ms, sync_mib, queue_mib,
      compare_preallocate ? " --compare-preallocate" : "", compare_sync ? " --compare-sync" : "",
      more, disk_sync_ms > 0 ? fmt::format(" --disk-sync-ms {}", disk_sync_ms) : "");
  fs::remove_all(work);
  return 0;
}
