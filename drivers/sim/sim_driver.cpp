// The sim camera driver (sim_driver.h): cameras, their driver threads, and the trigger lines.

#include "omnicap/drivers/sim/sim_driver.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstring>
#include <limits>
#include <mutex>
#include <optional>
#include <random>
#include <string>
#include <thread>
#include <utility>

#include <fmt/format.h>

#include "omnicap/drivers/sim/perturb.h"
#include "omnicap/drivers/sim/raycast.h"
#include "omnicap/drivers/sim/render.h"

namespace omnicap::drivers::sim {
namespace {

using Clock = std::chrono::steady_clock;

std::int64_t now_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch())
      .count();
}

Clock::time_point at(std::int64_t ns) {
  return Clock::time_point(
      std::chrono::duration_cast<Clock::duration>(std::chrono::nanoseconds(ns)));
}

/// The id after `id` in a device's counter (camera.h, CameraCapabilities::frame_id_cycle).
std::uint64_t next_frame_id(std::uint64_t id, std::uint64_t cycle) {
  if (cycle == 65535) return id >= 65535 ? 1 : id + 1;  // GigE Vision: 1..65535, skips 0
  if (cycle == 0) return id + 1;
  return (id + 1) % cycle;
}

}  // namespace

// ---- Trigger lines --------------------------------------------------------------------------

/// What a camera in hardware trigger mode gets from its line.
class PulseSink {
 public:
  virtual ~PulseSink() = default;
  virtual void on_pulse(std::uint64_t sequence, std::int64_t edge_ns) noexcept = 0;
  [[nodiscard]] virtual TriggerEdge edge() const noexcept = 0;
};

struct SimTriggerLine::State {
  int line = 0;
  std::mutex mutex;  // sinks, running, stop
  std::condition_variable wake;
  std::vector<PulseSink*> sinks;
  bool running = false;
  bool stop = false;
  std::thread thread;
  std::atomic<std::uint64_t> pulses{0};

  void send(std::int64_t rising_ns) {
    const std::uint64_t sequence = pulses.fetch_add(1, std::memory_order_relaxed);
    for (PulseSink* sink : sinks) {
      sink->on_pulse(sequence, sink->edge() == TriggerEdge::rising
                                   ? rising_ns
                                   : rising_ns + kSimTriggerPulseNs);
    }
  }
};

SimTriggerLine::SimTriggerLine(int line) : state_(std::make_unique<State>()) {
  state_->line = line;
}

SimTriggerLine::~SimTriggerLine() {
  stop();
}

Result<void> SimTriggerLine::start(double rate_hz) {
  const std::string where = fmt::format("sim trigger Line{}", state_->line);
  if (!(rate_hz > 0) || !std::isfinite(rate_hz)) {
    return fail(where, fmt::format("rate must be positive, got {}", rate_hz));
  }
  std::lock_guard lock(state_->mutex);
  if (state_->running) return fail(where, "already pulsing; stop it first");
  state_->running = true;
  state_->stop = false;
  const auto period_ns = static_cast<std::int64_t>(std::llround(1e9 / rate_hz));
  state_->thread = std::thread([state = state_.get(), period_ns] {
    std::unique_lock guard(state->mutex);
    // Absolute times, so the rate does not drift with the wake-up latency.
    for (std::int64_t next = now_ns(); !state->stop; next += period_ns) {
      if (state->wake.wait_until(guard, at(next), [state] { return state->stop; })) break;
      const std::int64_t now = now_ns();
      // A generator held back does not catch up with a burst of pulses (no real one would): the
      // next one comes at least 3/4 of a period after this one.
      next = std::max(next, now - period_ns / 4);
      state->send(now);
    }
  });
  return {};
}

void SimTriggerLine::stop() {
  std::thread thread;
  {
    std::lock_guard lock(state_->mutex);
    state_->stop = true;
    state_->running = false;
    thread = std::move(state_->thread);
  }
  state_->wake.notify_all();
  if (thread.joinable()) thread.join();
}

Result<void> SimTriggerLine::pulse() {
  std::lock_guard lock(state_->mutex);
  if (state_->running) {
    return fail(fmt::format("sim trigger Line{}", state_->line),
                "cannot pulse by hand while the generator runs");
  }
  state_->send(now_ns());
  return {};
}

std::uint64_t SimTriggerLine::pulses() const noexcept {
  return state_->pulses.load(std::memory_order_relaxed);
}

// ---- The driver's shared state ----------------------------------------------------------------

struct SimDriver::Impl {
  config::Rig rig;
  config::Scene scene;
  config::SimSetup setup;
  std::int64_t epoch_ns = 0;
  std::vector<std::unique_ptr<SimTriggerLine>> lines;
  std::mutex images_mutex;
  std::vector<std::optional<std::vector<cv::Mat>>> images;  // per rig camera, rendered once

  Result<const std::vector<cv::Mat>*> images_of(std::size_t camera) {
    std::lock_guard lock(images_mutex);
    if (camera >= images.size()) {
      return fail("sim", fmt::format("no camera {} in rig '{}'", camera, rig.name));
    }
    if (!images[camera]) {
      std::vector<cv::Mat> rendered;
      RenderOptions options;
      options.supersample = setup.supersample;
      // The camera as mounted, then as each knock leaves it (knocks add up).
      config::Rig mounted = rig;
      const auto film = [&]() -> Result<void> {
        for (int step = 0; step < setup.cached_frames; ++step) {
          const SceneSnapshot snapshot(scene, setup.time_s + step * setup.cached_interval_s);
          auto image = render_rig_camera(snapshot, mounted, camera, options);
          if (!image) {
            return fail(fmt::format("sim:{}", rig.cameras[camera].id), image.error().message());
          }
          rendered.push_back(std::move(*image));
        }
        return {};
      };
      if (auto ok = film(); !ok) return tl::unexpected(ok.error());
      for (const config::SimFault& f : setup.camera(rig.cameras[camera].id).faults) {
        if (f.kind != config::SimFaultKind::knock) continue;
        constexpr double kDeg = M_PI / 180;
        mounted.cameras[camera].pose =
            turned_on_mount(mounted.cam_from_world(camera), f.pitch_deg * kDeg, f.yaw_deg * kDeg,
                            f.roll_deg * kDeg);
        if (auto ok = film(); !ok) return tl::unexpected(ok.error());
      }
      images[camera] = std::move(rendered);
    }
    return &*images[camera];
  }
};

// ---- A camera ---------------------------------------------------------------------------------

class SimCamera final : public Camera, public PulseSink {
 public:
  SimCamera(SimDriver::Impl& driver, std::size_t index, CameraInfo info)
      : driver_(driver),
        index_(index),
        info_(std::move(info)),
        state_("sim:" + info_.device),
        setup_(driver.setup.camera(info_.device)) {}

  ~SimCamera() override {
    if (state_.state() != CameraState::closed) (void)close();
  }

  [[nodiscard]] const CameraInfo& info() const override { return info_; }
  [[nodiscard]] CameraState state() const override { return state_.state(); }

  Result<void> open() override {
    if (auto ok = state_.check(CameraAction::open); !ok) return tl::unexpected(ok.error());
    auto images = driver_.images_of(index_);  // renders on the first open
    if (!images) return tl::unexpected(images.error());
    images_ = *images;
    return apply(CameraAction::open);
  }

  Result<void> configure(const CameraConfig& config) override {
    if (auto ok = state_.check(CameraAction::configure); !ok) return tl::unexpected(ok.error());
    if (auto ok = check_config(config, info_.capabilities); !ok) {
      return fail(state_.camera() + ": " + ok.error().where, ok.error().reason);
    }
    if (!(frames_built_ && config == config_)) {
      const config::SimNoise& noise = driver_.setup.noise;
      const int variants = noise.enabled ? noise.variants : 1;
      std::vector<std::vector<std::byte>> frames;
      for (std::size_t step = 0; step < images_->size(); ++step) {
        for (int v = 0; v < variants; ++v) {
          // A different noise draw for every camera, instant and variant.
          const std::uint64_t seed =
              noise.seed * 1'000'003 + index_ * 10'007 + step * 101 + static_cast<std::uint64_t>(v);
          frames.push_back(make_sim_frame((*images_)[step], config, noise, seed));
        }
      }
      frames_ = std::move(frames);
      variants_ = static_cast<std::size_t>(variants);
      config_ = config;
      frames_built_ = true;
    }
    return apply(CameraAction::configure);
  }

  Result<void> start(BufferSource& buffers, CameraListener& listener) override {
    if (auto ok = state_.check(CameraAction::start); !ok) return tl::unexpected(ok.error());
    const std::size_t bytes = frame_bytes(config_);
    if (buffers.buffer_bytes() < bytes) {
      return fail(state_.camera(),
                  fmt::format("cannot start: its buffers hold {} bytes, a {}x{} {} frame needs {}",
                              buffers.buffer_bytes(), config_.width, config_.height,
                              to_string(config_.pixel_format), bytes));
    }
    SimTriggerLine* line = nullptr;
    if (config_.trigger.mode == TriggerMode::hardware) {
      line = driver_.lines.at(static_cast<std::size_t>(config_.trigger.line)).get();
    }
    buffers_ = &buffers;
    listener_ = &listener;
    {
      std::lock_guard lock(mutex_);
      stop_ = false;
      triggers_head_ = triggers_size_ = 0;
      triggers_overflow_ = 0;
    }
    if (auto ok = apply(CameraAction::start); !ok) return ok;
    thread_ = std::thread([this] { run(); });
    if (line != nullptr) {
      std::lock_guard lock(line->state_->mutex);
      line->state_->sinks.push_back(this);
      line_ = line;
    }
    return {};
  }

  Result<void> trigger(std::uint64_t sequence) override {
    if (auto ok = state_.check(CameraAction::trigger); !ok) return tl::unexpected(ok.error());
    if (config_.trigger.mode != TriggerMode::software) {
      return fail(state_.camera(),
                  fmt::format("cannot trigger: the camera is in {} trigger mode; configure "
                              "trigger.mode software first",
                              to_string(config_.trigger.mode)));
    }
    push_trigger(sequence, now_ns());
    return {};
  }

  Result<void> stop() override {
    if (auto ok = state_.check(CameraAction::stop); !ok) return tl::unexpected(ok.error());
    if (line_ != nullptr) {
      std::lock_guard lock(line_->state_->mutex);
      auto& sinks = line_->state_->sinks;
      sinks.erase(std::remove(sinks.begin(), sinks.end(), this), sinks.end());
      line_ = nullptr;
    }
    {
      std::lock_guard lock(mutex_);
      stop_ = true;
    }
    wake_.notify_all();
    if (thread_.joinable()) thread_.join();
    return apply(CameraAction::stop);
  }

  Result<void> close() override {
    const CameraState s = state_.state();
    if (s == CameraState::streaming || s == CameraState::disconnected) {
      if (auto ok = stop(); !ok) return ok;
    }
    if (auto ok = apply(CameraAction::close); !ok) return ok;
    frames_.clear();
    frames_built_ = false;
    return {};
  }

  // PulseSink: the line's thread, under the line's lock.
  void on_pulse(std::uint64_t sequence, std::int64_t edge_ns) noexcept override {
    push_trigger(sequence, edge_ns);
  }
  [[nodiscard]] TriggerEdge edge() const noexcept override { return config_.trigger.edge; }

 private:
  struct Trigger {
    std::uint64_t sequence = 0;
    std::int64_t host_ns = 0;
  };
  static constexpr std::size_t kTriggerQueue = 64;

  Result<void> apply(CameraAction action) {
    auto next = state_.apply(action);
    if (!next) return tl::unexpected(next.error());
    return {};
  }

  void push_trigger(std::uint64_t sequence, std::int64_t host_ns) noexcept {
    {
      std::lock_guard lock(mutex_);
      if (triggers_size_ == kTriggerQueue) {
        ++triggers_overflow_;  // reported by the driver thread
        return;
      }
      triggers_[(triggers_head_ + triggers_size_) % kTriggerQueue] = {sequence, host_ns};
      ++triggers_size_;
    }
    wake_.notify_all();
  }

  /// Sleeps until `ns` on the steady clock; false when stop() came first.
  bool sleep_until(std::int64_t ns) {
    std::unique_lock lock(mutex_);
    return !wake_.wait_until(lock, at(ns), [this] { return stop_; });
  }

  /// The next trigger (waiting for one), or none when stop() came first. Reports overflows.
  std::optional<Trigger> next_trigger() {
    std::uint32_t overflow = 0;
    std::optional<Trigger> out;
    {
      std::unique_lock lock(mutex_);
      wake_.wait(lock, [this] { return stop_ || triggers_size_ > 0; });
      if (stop_) return std::nullopt;
      out = triggers_[triggers_head_];
      triggers_head_ = (triggers_head_ + 1) % kTriggerQueue;
      --triggers_size_;
      overflow = std::exchange(triggers_overflow_, 0);
    }
    if (overflow > 0) {
      listener_->on_error({false, fmt::format("{}: {} trigger(s) ignored: {} were already waiting",
                                              state_.camera(), overflow, kTriggerQueue)});
    }
    return out;
  }

  /// The camera's clock at host time `host_ns`.
  [[nodiscard]] std::int64_t device_time(std::int64_t host_ns) const {
    const double since_epoch = static_cast<double>(host_ns - driver_.epoch_ns);
    return host_ns + static_cast<std::int64_t>(std::llround(setup_.clock_offset_ms * 1e6 +
                                                            since_epoch * setup_.drift_ppm * 1e-6));
  }

  void run() noexcept {
    const config::SimSetup& setup = driver_.setup;
    const bool free_running = config_.trigger.mode == TriggerMode::free_running;
    // The camera's period by its own clock is 1 / fps; a fast clock makes it shorter in host time.
    const double period_ns = 1e9 / config_.frame_rate_hz / (1.0 + setup_.drift_ppm * 1e-6);
    const double phase_ns = setup_.phase_us * 1e3;
    const auto exposure_ns = static_cast<std::int64_t>(std::llround(config_.exposure_us * 1e3));
    const auto latency_ns =
        static_cast<std::int64_t>(std::llround(setup.transfer_latency_us * 1e3));
    const double jitter_limit_ns = period_ns / 4;
    std::mt19937_64 rng(setup.noise.seed * 7919 + index_);
    std::normal_distribution<double> normal;
    auto first_slot_after = [&](std::int64_t t) {
      return static_cast<std::int64_t>(
          std::ceil((static_cast<double>(t - driver_.epoch_ns) - phase_ns) / period_ns));
    };

    std::int64_t slot = first_slot_after(now_ns());
    std::uint64_t exposures = 0;  // since start: what faults count
    stage_ = 0;                   // faults, knocks too, play again from each start
    std::uint64_t frame_id = setup.first_frame_id;
    std::size_t next_fault = 0;
    std::uint32_t drop_left = 0;
    std::uint32_t corrupt_left = 0;
    std::int64_t stall_end_ns = std::numeric_limits<std::int64_t>::min();
    int held = 0;
    std::int64_t busy_until_ns = std::numeric_limits<std::int64_t>::min();

    while (true) {
      // When the next exposure starts, and for which trigger.
      std::int64_t exposure_ns_at = 0;
      std::optional<std::uint64_t> sequence;
      if (free_running) {
        double t = static_cast<double>(driver_.epoch_ns) + phase_ns +
                   static_cast<double>(slot) * period_ns;
        if (setup_.jitter_us > 0) {
          t += std::clamp(normal(rng) * setup_.jitter_us * 1e3, -jitter_limit_ns, jitter_limit_ns);
        }
        exposure_ns_at = static_cast<std::int64_t>(std::llround(t));
        ++slot;
      } else {
        const std::optional<Trigger> trigger = next_trigger();
        if (!trigger) return;
        if (trigger->host_ns < busy_until_ns) {
          listener_->on_error(
              {false, fmt::format("{}: trigger {} ignored: it came {:.3f} ms into "
                                  "the previous exposure of {:.3f} ms (overrun)",
                                  state_.camera(), trigger->sequence,
                                  (trigger->host_ns - busy_until_ns + exposure_ns) / 1e6,
                                  exposure_ns / 1e6)});
          continue;
        }
        exposure_ns_at = trigger->host_ns;
        sequence = trigger->sequence;
      }
      busy_until_ns = exposure_ns_at + exposure_ns;

      // Faults due at this exposure.
      bool disconnect = false;
      double disconnect_ms = 0;
      while (next_fault < setup_.faults.size() && setup_.faults[next_fault].at_frame <= exposures) {
        const config::SimFault& f = setup_.faults[next_fault++];
        switch (f.kind) {
          case config::SimFaultKind::drop:
            drop_left += f.frames;
            break;
          case config::SimFaultKind::corrupt:
            corrupt_left += f.frames;
            break;
          case config::SimFaultKind::stall:
            stall_end_ns = exposure_ns_at + static_cast<std::int64_t>(f.duration_ms * 1e6);
            held = 0;
            break;
          case config::SimFaultKind::disconnect:
            disconnect = true;
            disconnect_ms = f.duration_ms;
            break;
          case config::SimFaultKind::knock:
            ++stage_;  // its images as the knock left it (rendered at open)
            break;
        }
      }
      if (disconnect) {
        if (!sleep_until(exposure_ns_at)) return;
        const std::uint64_t at_exposure = exposures;
        (void)state_.apply(CameraAction::lose_connection);
        listener_->on_error(
            {true, fmt::format("{}: connection lost (injected fault at exposure {})",
                               state_.camera(), at_exposure)});
        if (!sleep_until(now_ns() + static_cast<std::int64_t>(disconnect_ms * 1e6))) return;
        (void)state_.apply(CameraAction::reconnect);
        listener_->on_back();
        frame_id = setup.first_frame_id;  // a camera that comes back counts from its start
        slot = first_slot_after(now_ns());
        busy_until_ns = std::numeric_limits<std::int64_t>::min();
        continue;
      }

      const std::uint64_t id = frame_id;
      frame_id = next_frame_id(frame_id, setup.frame_id_cycle);
      const std::uint64_t exposure_index = exposures++;
      if (drop_left > 0) {
        --drop_left;  // lost upstream: only the gap in the ids tells
        continue;
      }
      std::int64_t deliver_ns = exposure_ns_at + exposure_ns + latency_ns;
      if (deliver_ns < stall_end_ns) {
        if (held >= setup.onboard_frames) continue;  // the camera's memory is full: lost
        ++held;
        deliver_ns = stall_end_ns;
      }
      if (!sleep_until(deliver_ns)) return;
      if (corrupt_left > 0) {
        --corrupt_left;
        listener_->on_lost({1, LossReason::incomplete, id});
        continue;
      }
      deliver(id, sequence, exposure_ns_at, exposure_index);
    }
  }

  void deliver(std::uint64_t id, std::optional<std::uint64_t> sequence, std::int64_t exposure_ns,
               std::uint64_t exposure_index) noexcept {
    const std::size_t bytes = frame_bytes(config_);
    FrameBuffer buffer = buffers_->acquire(bytes);
    if (!buffer) {
      listener_->on_lost({1, LossReason::no_buffer, id});
      return;
    }
    const auto steps = static_cast<std::size_t>(driver_.setup.cached_frames);
    const std::size_t step = stage_ * steps + static_cast<std::size_t>(exposure_index % steps);
    const std::size_t variant =
        variants_ > 1 ? static_cast<std::size_t>(variant_rng_() % variants_) : 0;
    std::memcpy(buffer.data().data(), frames_[step * variants_ + variant].data(), bytes);
    FrameInfo info;
    info.frame_id = id;
    info.trigger_sequence = sequence;
    info.device_timestamp_ns = device_time(exposure_ns);
    info.host_timestamp_ns = now_ns();
    info.width = config_.width;
    info.height = config_.height;
    info.stride = config_.width * static_cast<int>(bytes_per_pixel(config_.pixel_format));
    info.pixel_format = config_.pixel_format;
    info.bytes_used = bytes;
    listener_->on_frame(std::move(buffer), info);
  }

  SimDriver::Impl& driver_;
  const std::size_t index_;
  const CameraInfo info_;
  CameraStateMachine state_;
  const config::SimCameraSetup setup_;
  const std::vector<cv::Mat>* images_ = nullptr;  // cached_frames per stage (knocks)
  std::size_t stage_ = 0;                         // knocks so far: driver thread while streaming
  // Set by configure(), read by the driver thread while streaming.
  CameraConfig config_;
  bool frames_built_ = false;
  std::vector<std::vector<std::byte>> frames_;  // [instant * variants_ + variant]
  std::size_t variants_ = 1;
  std::minstd_rand variant_rng_{12345};
  // Streaming.
  BufferSource* buffers_ = nullptr;
  CameraListener* listener_ = nullptr;
  SimTriggerLine* line_ = nullptr;
  std::thread thread_;
  std::mutex mutex_;  // stop_ and the trigger queue: control, line and driver threads
  std::condition_variable wake_;
  bool stop_ = false;
  std::array<Trigger, kTriggerQueue> triggers_{};
  std::size_t triggers_head_ = 0;
  std::size_t triggers_size_ = 0;
  std::uint32_t triggers_overflow_ = 0;
};

// ---- The driver -------------------------------------------------------------------------------

SimDriver::SimDriver(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
SimDriver::~SimDriver() = default;

Result<std::unique_ptr<SimDriver>> SimDriver::create(config::Rig rig, config::Scene scene,
                                                     config::SimSetup setup) {
  if (auto ok = config::validate_rig(rig, "rig"); !ok) return tl::unexpected(ok.error());
  if (auto ok = config::validate_scene(scene, "scene"); !ok) return tl::unexpected(ok.error());
  if (auto ok = config::check_sim_setup(setup, rig, "sim setup"); !ok) {
    return tl::unexpected(ok.error());
  }
  auto impl = std::make_unique<Impl>();
  impl->rig = std::move(rig);
  impl->scene = std::move(scene);
  impl->setup = std::move(setup);
  impl->epoch_ns = now_ns();
  for (int line = 0; line < impl->setup.trigger_lines; ++line) {
    impl->lines.push_back(std::unique_ptr<SimTriggerLine>(new SimTriggerLine(line)));
  }
  impl->images.resize(impl->rig.cameras.size());
  return std::unique_ptr<SimDriver>(new SimDriver(std::move(impl)));
}

Result<std::vector<CameraInfo>> SimDriver::discover() {
  const config::SimSetup& setup = impl_->setup;
  bool shared_clock = true;
  for (const config::SimCameraSetup& c : setup.cameras) {
    shared_clock = shared_clock && c.clock_offset_ms == 0 && c.drift_ppm == 0;
  }
  std::vector<CameraInfo> out;
  for (const config::CameraSpec& camera : impl_->rig.cameras) {
    if (camera.source.driver != config::Driver::sim) continue;
    CameraInfo info;
    info.driver = "sim";
    info.device = camera.id;
    info.vendor = "omnicap";
    info.model = "sim camera";
    info.serial = camera.id;
    CameraCapabilities& caps = info.capabilities;
    caps.max_width = camera.intrinsics.width;
    caps.max_height = camera.intrinsics.height;
    caps.pixel_formats = {PixelFormat::mono8, PixelFormat::mono16, PixelFormat::rgb8,
                          PixelFormat::bayer_rg8};
    caps.max_frame_rate_hz = kSimMaxFrameRateHz;
    caps.min_exposure_us = kSimMinExposureUs;
    caps.max_exposure_us = kSimMaxExposureUs;
    caps.min_gain_db = 0;
    caps.max_gain_db = kSimMaxGainDb;
    caps.software_trigger = true;
    caps.trigger_lines = setup.trigger_lines;
    caps.frame_id_cycle = setup.frame_id_cycle;
    caps.shared_clock = shared_clock;
    out.push_back(std::move(info));
  }
  return out;
}

Result<std::unique_ptr<Camera>> SimDriver::create(const CameraInfo& info) {
  const auto index = impl_->rig.camera_index(info.device);
  if (info.driver != "sim" || !index ||
      impl_->rig.cameras[*index].source.driver != config::Driver::sim) {
    return fail(fmt::format("{}:{}", info.driver, info.device),
                fmt::format("no such sim camera in rig '{}'", impl_->rig.name));
  }
  auto found = discover();
  if (!found) return tl::unexpected(found.error());
  for (CameraInfo& known : *found) {
    if (known.device == info.device) {
      return std::unique_ptr<Camera>(new SimCamera(*impl_, *index, std::move(known)));
    }
  }
  return fail("sim:" + info.device, "not found");
}

Result<SimTriggerLine*> SimDriver::trigger_line(int line) {
  if (line < 0 || line >= static_cast<int>(impl_->lines.size())) {
    return fail(fmt::format("sim trigger Line{}", line),
                fmt::format("the sim cameras have {} trigger line(s)", impl_->lines.size()));
  }
  return impl_->lines[static_cast<std::size_t>(line)].get();
}

const config::Rig& SimDriver::rig() const noexcept {
  return impl_->rig;
}
const config::SimSetup& SimDriver::setup() const noexcept {
  return impl_->setup;
}
std::int64_t SimDriver::epoch_ns() const noexcept {
  return impl_->epoch_ns;
}

Result<const std::vector<cv::Mat>*> SimDriver::images(std::size_t camera) {
  return impl_->images_of(camera);
}

}  // namespace omnicap::drivers::sim
