// One Aravis camera (aravis_driver.h): its driver thread and the command queue into it,
// connecting to the camera, losing and regaining it, and the control calls of the Camera
// interface, each run on the driver thread (aravis_camera_impl.h).

#include <charconv>
#include <cstdlib>
#include <optional>
#include <utility>

#include <fmt/format.h>

#include "aravis_camera_impl.h"
#include "aravis_discovery.h"
#include "aravis_features.h"

namespace omnicap::drivers::aravis {

AravisCamera::Impl::Impl(AravisOptions opts, DeviceEntry dev, CameraInfo camera_info)
    : options(std::move(opts)),
      device(std::move(dev)),
      info(std::move(camera_info)),
      name("aravis:" + info.device),
      state(name) {}

// ---- The driver thread ------------------------------------------------------------------------

void AravisCamera::Impl::start_thread() {
  {
    std::lock_guard lock(mutex);
    quit = false;
  }
  thread = std::thread([this] { run(); });
}

void AravisCamera::Impl::end_thread() {
  {
    std::lock_guard lock(mutex);
    quit = true;
  }
  wake.notify_all();
  if (thread.joinable()) thread.join();
}

void AravisCamera::Impl::run() {
  std::unique_lock lock(mutex);
  while (true) {
    const auto timeout = wait_time();
    wake.wait_for(lock, timeout, [this] {
      return quit || !commands.empty() || control_lost.load(std::memory_order_acquire) ||
             (streaming && buffers_done.load(std::memory_order_acquire) != popped);
    });
    if (quit && commands.empty()) return;
    auto pending = std::move(commands);
    commands.clear();
    lock.unlock();
    for (auto& task : pending) (*task)();
    service();
    lock.lock();
  }
}

std::chrono::milliseconds AravisCamera::Impl::wait_time() const {
  if (disconnected) return options.reconnect_interval;
  if (streaming)
    return queued < target ? std::chrono::milliseconds(2) : std::chrono::milliseconds(50);
  return std::chrono::milliseconds(1000);
}

void AravisCamera::Impl::on_stream_event(void* user, ArvStreamCallbackType type,
                                         ArvBuffer* /*buffer*/) {
  if (type != ARV_STREAM_CALLBACK_TYPE_BUFFER_DONE) return;
  auto* self = static_cast<Impl*>(user);
  self->buffers_done.fetch_add(1, std::memory_order_acq_rel);
  { std::lock_guard lock(self->mutex); }  // no lost wake-up between the check and the wait
  self->wake.notify_all();
}

void AravisCamera::Impl::on_control_lost(ArvGvDevice* /*device*/, gpointer user) {
  auto* self = static_cast<Impl*>(user);
  self->control_lost.store(true, std::memory_order_release);
  { std::lock_guard lock(self->mutex); }
  self->wake.notify_all();
}

// ---- Opening, configuring, losing and regaining the camera (driver thread) ------------------

Result<void> AravisCamera::Impl::connect() {
  auto opened = open_arv_camera(device);
  if (!opened) return tl::unexpected(opened.error());
  camera = std::move(*opened);
  gige = arv_camera_is_gv_device(camera.get()) != 0;
  control_lost.store(false);
  ArvDevice* dev = arv_camera_get_device(camera.get());
  lost_handler = g_signal_connect(dev, "control-lost", G_CALLBACK(&Impl::on_control_lost), this);
  if (gige) {
    GErrorSlot err;
    const guint64 hz = arv_gv_device_get_timestamp_tick_frequency(ARV_GV_DEVICE(dev), err.out());
    tick_hz = err.failed() ? 0 : hz;
    std::lock_guard lock(stats_mutex);
    stats.timestamp_tick_hz = tick_hz;
  }
  return {};
}

void AravisCamera::Impl::disconnect_device() {
  if (camera == nullptr) return;
  if (lost_handler != 0) {
    g_signal_handler_disconnect(arv_camera_get_device(camera.get()), lost_handler);
  }
  lost_handler = 0;
  chunk_parser.reset();
  camera.reset();  // joins Aravis' heartbeat thread
}

Result<void> AravisCamera::Impl::apply_config(const CameraConfig& c) {
  auto applied =
      apply_camera_config(camera.get(), name, c, info.capabilities, options, chunk_parser, chunks);
  if (!applied) return tl::unexpected(applied.error());
  payload = *applied;
  configured_payload.store(payload);
  return {};
}

void AravisCamera::Impl::lose(const std::string& why) {
  close_stream();
  disconnect_device();
  disconnected = true;
  next_reconnect_ns =
      steady_ns() +
      std::chrono::duration_cast<std::chrono::nanoseconds>(options.reconnect_interval).count();
  (void)state.apply(CameraAction::lose_connection);
  {
    std::lock_guard lock(stats_mutex);
    ++stats.disconnects;
  }
  listener->on_error({true, fmt::format("{}: connection lost: {}; trying to reconnect every {} ms",
                                        name, why, options.reconnect_interval.count())});
}

void AravisCamera::Impl::reconnect() {
  next_reconnect_ns =
      steady_ns() +
      std::chrono::duration_cast<std::chrono::nanoseconds>(options.reconnect_interval).count();
  if (!connect()) return;
  auto ok = apply_config(config);
  if (ok) ok = open_stream();
  if (!ok) {
    close_stream();
    disconnect_device();
    return;
  }
  disconnected = false;
  (void)state.apply(CameraAction::reconnect);
  {
    std::lock_guard lock(stats_mutex);
    ++stats.reconnects;
  }
  listener->on_back();
}

// ---- The control calls, run on the driver thread -------------------------------------------

Result<void> AravisCamera::Impl::do_open() {
  if (auto ok = connect(); !ok) return ok;
  auto next = state.apply(CameraAction::open);
  if (!next) {
    disconnect_device();
    return tl::unexpected(next.error());
  }
  return {};
}

Result<void> AravisCamera::Impl::do_configure(const CameraConfig& c) {
  if (auto ok = state.check(CameraAction::configure); !ok) return tl::unexpected(ok.error());
  if (auto ok = check_config(c, info.capabilities); !ok) {
    return fail(name + ": " + ok.error().where, ok.error().reason);
  }
  if (camera == nullptr) {  // stopped while disconnected: open it again first
    if (auto ok = connect(); !ok) return ok;
  }
  if (auto ok = apply_config(c); !ok) return ok;
  config = c;
  has_config = true;
  auto next = state.apply(CameraAction::configure);
  if (!next) return tl::unexpected(next.error());
  return {};
}

Result<void> AravisCamera::Impl::do_start(BufferSource& source, CameraListener& l) {
  if (auto ok = state.check(CameraAction::start); !ok) return tl::unexpected(ok.error());
  if (camera == nullptr) {
    if (auto ok = connect(); !ok) return ok;
    if (auto ok = apply_config(config); !ok) return ok;
  }
  if (source.buffer_bytes() < payload) {
    return fail(name, fmt::format("cannot start: its buffers hold {} bytes, the camera's "
                                  "payload of a {}x{} {} frame is {}",
                                  source.buffer_bytes(), config.width, config.height,
                                  to_string(config.pixel_format), payload));
  }
  buffers = &source;
  listener = &l;
  hw_sequence.reset();  // a new take counts its pulses from 0
  target = stream_buffer_count(config.frame_rate_hz, options.stream_buffer_seconds);
  {
    std::lock_guard lock(stats_mutex);
    stats.stream_buffers = target;
  }
  if (auto ok = open_stream(); !ok) return ok;
  streaming = true;
  auto next = state.apply(CameraAction::start);
  if (!next) {
    stop_streaming();
    return tl::unexpected(next.error());
  }
  return {};
}

void AravisCamera::Impl::stop_streaming() {
  if (camera != nullptr && stream != nullptr) {
    GErrorSlot err;
    arv_camera_stop_acquisition(camera.get(), err.out());
  }
  close_stream();  // after the acquisition stopped
  if (failed_since_frame > 0) {
    // Failed after the last frame (the one in flight when acquisition stopped): no gap follows.
    std::lock_guard lock(stats_mutex);
    stats.failed_outside_gaps += failed_since_frame;
    failed_since_frame = 0;
  }
  streaming = false;
  disconnected = false;
  triggers.clear();
}

Result<void> AravisCamera::Impl::do_trigger(std::uint64_t sequence) {
  if (auto ok = state.check(CameraAction::trigger); !ok) return tl::unexpected(ok.error());
  if (config.trigger.mode != TriggerMode::software) {
    return fail(name, fmt::format("cannot trigger: the camera is in {} trigger mode; configure "
                                  "trigger.mode software first",
                                  to_string(config.trigger.mode)));
  }
  GErrorSlot err;
  const std::int64_t sent = steady_ns();
  arv_camera_software_trigger(camera.get(), err.out());
  if (err.failed()) return fail(name + ": feature 'TriggerSoftware'", err.take());
  triggers.push_back({sequence, sent});
  while (triggers.size() > 256) triggers.pop_front();  // a camera that answers none
  std::lock_guard lock(stats_mutex);
  ++stats.triggers;
  return {};
}

Result<void> AravisCamera::Impl::do_stop() {
  if (auto ok = state.check(CameraAction::stop); !ok) return tl::unexpected(ok.error());
  stop_streaming();
  auto next = state.apply(CameraAction::stop);
  if (!next) return tl::unexpected(next.error());
  return {};
}

Result<void> AravisCamera::Impl::do_close() {
  const CameraState s = state.state();
  if (s == CameraState::streaming || s == CameraState::disconnected) {
    if (auto ok = do_stop(); !ok) return ok;
  }
  auto next = state.apply(CameraAction::close);
  if (!next) return tl::unexpected(next.error());
  disconnect_device();
  has_config = false;
  return {};
}

// ---- AravisCamera: each call handed to the driver thread -----------------------------------

AravisCamera::AravisCamera(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

AravisCamera::~AravisCamera() {
  if (impl_->state.state() != CameraState::closed) (void)close();
  impl_->end_thread();
}

const CameraInfo& AravisCamera::info() const {
  return impl_->info;
}

CameraState AravisCamera::state() const {
  return impl_->state.state();
}

Result<void> AravisCamera::open() {
  if (auto ok = impl_->state.check(CameraAction::open); !ok) return tl::unexpected(ok.error());
  if (!impl_->thread.joinable()) impl_->start_thread();
  auto ok = impl_->call([this] { return impl_->do_open(); });
  if (!ok) impl_->end_thread();
  return ok;
}

Result<void> AravisCamera::configure(const CameraConfig& config) {
  if (!impl_->thread.joinable()) return impl_->do_configure(config);  // closed: refused
  return impl_->call([&] { return impl_->do_configure(config); });
}

Result<void> AravisCamera::start(BufferSource& buffers, CameraListener& listener) {
  if (!impl_->thread.joinable()) return impl_->state.check(CameraAction::start).map([](auto) {});
  return impl_->call([&] { return impl_->do_start(buffers, listener); });
}

Result<void> AravisCamera::trigger(std::uint64_t sequence) {
  if (auto ok = impl_->state.check(CameraAction::trigger); !ok) return tl::unexpected(ok.error());
  return impl_->call([&] { return impl_->do_trigger(sequence); });
}

Result<void> AravisCamera::stop() {
  if (auto ok = impl_->state.check(CameraAction::stop); !ok) return tl::unexpected(ok.error());
  return impl_->call([this] { return impl_->do_stop(); });
}

Result<void> AravisCamera::close() {
  if (auto ok = impl_->state.check(CameraAction::close); !ok) return tl::unexpected(ok.error());
  auto ok = impl_->call([this] { return impl_->do_close(); });
  if (ok) impl_->end_thread();
  return ok;
}

Result<void> AravisCamera::set_feature(const Feature& feature) {
  if (!impl_->thread.joinable()) return fail(impl_->name, "cannot set a feature: camera is closed");
  return impl_->call([&]() -> Result<void> {
    if (impl_->camera == nullptr) return fail(impl_->name, "not connected");
    return Features(impl_->camera.get(), impl_->name).set(feature.name, feature.value);
  });
}

Result<std::string> AravisCamera::feature(const std::string& name) {
  if (!impl_->thread.joinable())
    return fail(impl_->name, "cannot read a feature: camera is closed");
  return impl_->call([&]() -> Result<std::string> {
    if (impl_->camera == nullptr) return fail(impl_->name, "not connected");
    return Features(impl_->camera.get(), impl_->name).get(name);
  });
}

Result<void> AravisCamera::arm_action_trigger(std::uint32_t device_key, std::uint32_t group_key,
                                              std::uint32_t group_mask) {
  if (!impl_->thread.joinable()) return fail(impl_->name, "cannot arm: camera is closed");
  return impl_->call([&]() -> Result<void> {
    if (impl_->camera == nullptr) return fail(impl_->name, "not connected");
    const Features f(impl_->camera.get(), impl_->name);
    // SFNC's action control: the keys first, then the trigger that listens to Action1.
    if (auto ok = set_action_keys(f, {device_key, group_key, group_mask}); !ok) return ok;
    for (const Feature& step : std::initializer_list<Feature>{{"TriggerSelector", "FrameStart"},
                                                              {"TriggerMode", "On"},
                                                              {"TriggerSource", "Action1"}}) {
      if (auto ok = f.set(step.name, step.value); !ok) return ok;
    }
    return {};
  });
}

Result<std::string> AravisCamera::ptp_status() {
  if (!impl_->thread.joinable()) return fail(impl_->name, "camera is closed");
  return impl_->call([&]() -> Result<std::string> {
    if (impl_->camera == nullptr) return fail(impl_->name, "not connected");
    const Features f(impl_->camera.get(), impl_->name);
    // SFNC's PTP features report the data set as the last PtpDataSetLatch saw it.
    for (const char* latch : {"PtpDataSetLatch", "GevIEEE1588DataSetLatch"}) {
      if (f.has(latch)) {
        if (auto ok = f.set(latch, ""); !ok) return tl::unexpected(ok.error());
        break;
      }
    }
    for (const char* status : {"PtpStatus", "GevIEEE1588Status"}) {
      if (f.has(status)) return f.get(status);
    }
    return std::string("not available");
  });
}

namespace {

/// An Integer feature's value (the GenICam node's text), or none.
std::optional<std::int64_t> integer_of(const Result<std::string>& text) {
  if (!text) return std::nullopt;
  std::int64_t v = 0;
  const char* end = text->data() + text->size();
  const auto [p, ec] = std::from_chars(text->data(), end, v);
  if (ec != std::errc{} || p != end) return std::nullopt;
  return v;
}

}  // namespace

Result<ClockState> AravisCamera::clock_state() {
  ClockState s;
  if (!impl_->options.ptp) {
    s.kind = impl_->options.shared_clock ? ClockState::Kind::shared : ClockState::Kind::own;
    if (!impl_->options.shared_clock) s.detail = "its own clock (PTP not enabled)";
    return s;
  }
  s.asked = true;
  auto status = ptp_status();  // latches the data set first
  if (!status) return tl::unexpected(status.error());
  const std::int64_t tolerance = impl_->options.ptp_tolerance_ns;
  auto offset = impl_->call([&]() -> std::optional<std::int64_t> {
    if (impl_->camera == nullptr) return std::nullopt;
    const Features f(impl_->camera.get(), impl_->name);
    if (!f.has("PtpOffsetFromMaster")) return std::nullopt;
    return integer_of(f.get("PtpOffsetFromMaster"));
  });
  s.offset_from_master_ns = offset;
  // IEEE 1588 port states as SFNC names them: Slave and Master are on the PTP time line;
  // Initializing, Listening, PreMaster and Uncalibrated are on their way to it; Disabled,
  // Faulty and Passive are not.
  if (*status == "Slave" || *status == "Master") {
    if (offset && std::abs(*offset) > tolerance) {
      s.kind = ClockState::Kind::locking;
      s.detail = fmt::format(
          "PtpStatus {}, {:.3f} us from the master, above the tolerance of "
          "{:.3f} us",
          *status, static_cast<double>(*offset) / 1e3, static_cast<double>(tolerance) / 1e3);
    } else {
      s.kind = ClockState::Kind::shared;
    }
  } else if (*status == "Initializing" || *status == "Listening" || *status == "PreMaster" ||
             *status == "Uncalibrated") {
    s.kind = ClockState::Kind::locking;
    s.detail = "PtpStatus " + *status;
  } else {
    s.kind = ClockState::Kind::own;
    s.detail = "PtpStatus " + *status;
  }
  return s;
}

Result<AravisCamera::LatchedTime> AravisCamera::latch_time() {
  if (!impl_->thread.joinable()) return fail(impl_->name, "camera is closed");
  return impl_->call([&]() -> Result<LatchedTime> {
    if (impl_->camera == nullptr) return fail(impl_->name, "not connected");
    const Features f(impl_->camera.get(), impl_->name);
    // SFNC 2.x names first, then GigE Vision 1.x's (GevTimestampControlLatch).
    const bool sfnc = f.has("TimestampLatch");
    const char* latch = sfnc ? "TimestampLatch" : "GevTimestampControlLatch";
    const char* value = sfnc ? "TimestampLatchValue" : "GevTimestampValue";
    if (!f.has(latch) || !f.has(value)) {
      return f.error("TimestampLatch",
                     "the camera cannot latch its time (neither TimestampLatch nor "
                     "GevTimestampControlLatch)");
    }
    const std::int64_t before = steady_ns();
    if (auto ok = f.set(latch, ""); !ok) return tl::unexpected(ok.error());
    const std::int64_t after = steady_ns();
    const auto ticks = integer_of(f.get(value));
    if (!ticks || *ticks < 0) return f.error(value, "not a time in ticks");
    LatchedTime t;
    t.device_ns = ticks_to_ns(static_cast<std::uint64_t>(*ticks), impl_->tick_hz);
    t.host_ns = before + (after - before) / 2;
    return t;
  });
}

std::size_t AravisCamera::frame_buffer_bytes(const CameraConfig& config) const {
  return std::max(frame_bytes(config), impl_->configured_payload.load());
}

bool AravisCamera::chunks_active() const {
  return impl_->chunks.load();
}

AravisCameraStats AravisCamera::stats() const {
  std::lock_guard lock(impl_->stats_mutex);
  return impl_->stats;
}

const DeviceEntry& AravisCamera::device() const {
  return impl_->device;
}

}  // namespace omnicap::drivers::aravis
