// Stream servicing (aravis_camera_impl.h): GigE stream tuning, pool buffers wrapped as ArvBuffers
// and queued on the stream (zero copy), finished buffers turned into frames or counted losses,
// block-id gaps, trigger numbers, and the probe of a camera that went silent. Driver thread.

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>

#include <fmt/format.h>

#include "aravis_camera_impl.h"
#include "aravis_features.h"

namespace omnicap::drivers::aravis {
namespace {

/// ArvBufferStatus -> its place in AravisCameraStats::failed_by_status.
std::size_t status_slot(ArvBufferStatus status) {
  switch (status) {
    case ARV_BUFFER_STATUS_CLEARED:
      return 0;
    case ARV_BUFFER_STATUS_TIMEOUT:
      return 1;
    case ARV_BUFFER_STATUS_MISSING_PACKETS:
      return 2;
    case ARV_BUFFER_STATUS_WRONG_PACKET_ID:
      return 3;
    case ARV_BUFFER_STATUS_SIZE_MISMATCH:
      return 4;
    case ARV_BUFFER_STATUS_FILLING:
      return 5;
    case ARV_BUFFER_STATUS_ABORTED:
      return 6;
    default:
      return 7;
  }
}

LossReason loss_reason(ArvBufferStatus status) {
  switch (status) {
    case ARV_BUFFER_STATUS_MISSING_PACKETS:
    case ARV_BUFFER_STATUS_WRONG_PACKET_ID:
    case ARV_BUFFER_STATUS_SIZE_MISMATCH:
      return LossReason::incomplete;
    case ARV_BUFFER_STATUS_TIMEOUT:
      return LossReason::timeout;
    default:
      return LossReason::other;
  }
}

/// When the buffer's first packet came, on the steady clock: its system timestamp is that
/// moment on the wall clock (`host_now` where it has none, or one in the future).
std::int64_t arrival_ns(ArvBuffer* buffer, std::int64_t host_now) {
  const auto system_ns = static_cast<std::int64_t>(arv_buffer_get_system_timestamp(buffer));
  const std::int64_t wall_now = g_get_real_time() * 1000;
  return system_ns > 0 && system_ns <= wall_now ? host_now - (wall_now - system_ns) : host_now;
}

/// What a buffer's chunk data says, where it has it.
struct ChunkValues {
  std::optional<std::uint64_t> frame_id;  ///< ChunkFrameID
  std::optional<std::int64_t> device_ns;  ///< ChunkTimestamp, in ns
};

/// The chunk data's timestamp (ticks of `tick_hz`, SFNC's ChunkTimestamp) and frame id.
ChunkValues read_chunks(ArvChunkParser* parser, ArvBuffer* buffer, std::uint64_t tick_hz) {
  ChunkValues v;
  if (parser == nullptr || arv_buffer_has_chunks(buffer) == 0) return v;
  GErrorSlot err;
  const gint64 chunk_ts =
      arv_chunk_parser_get_integer_value(parser, buffer, "ChunkTimestamp", err.out());
  if (!err.failed()) v.device_ns = ticks_to_ns(static_cast<std::uint64_t>(chunk_ts), tick_hz);
  GErrorSlot id_err;
  const gint64 chunk_id =
      arv_chunk_parser_get_integer_value(parser, buffer, "ChunkFrameID", id_err.out());
  if (!id_err.failed()) v.frame_id = static_cast<std::uint64_t>(chunk_id);
  return v;
}

/// The GigE stream's tuning (AravisOptions::stream) on the camera, before the stream exists.
Result<void> tune_gige_camera(ArvCamera* camera, const std::string& name, const StreamTuning& t) {
  // As root Aravis would receive through a packet socket, which sees nothing on loopback.
  arv_camera_gv_set_stream_options(camera, ARV_GV_STREAM_OPTION_PACKET_SOCKET_DISABLED);
  GErrorSlot err;
  if (t.packet_size > 0) {
    arv_camera_gv_set_packet_size(camera, t.packet_size, err.out());
    if (err.failed()) {
      return Features(camera, name)
          .error("GevSCPSPacketSize",
                 fmt::format("cannot set {} bytes: {}", t.packet_size, err.take()));
    }
  }
  if (t.packet_delay_ns > 0) {
    arv_camera_gv_set_packet_delay(camera, t.packet_delay_ns, err.out());
    if (err.failed()) {
      return Features(camera, name)
          .error("GevSCPD", fmt::format("cannot set {} ns: {}", t.packet_delay_ns, err.take()));
    }
  }
  return {};
}

/// ... and on the stream, once it exists, with a receive buffer of `socket_buffer` bytes.
void tune_gige_stream(ArvStream* stream, const StreamTuning& t, std::size_t socket_buffer) {
  // FIXED at our size rather than AUTO (Aravis sizes that to one payload): the buffer is all
  // that holds the packets that come while the receive thread waits for a core, so a host busy
  // for a frame's time lost the next frame (issue 27's soak: 4 frames of 33 at 50 fps).
  const auto size =
      static_cast<gint>(std::min<std::size_t>(socket_buffer, std::numeric_limits<gint>::max()));
  g_object_set(stream, "socket-buffer", ARV_GV_STREAM_SOCKET_BUFFER_FIXED, "socket-buffer-size",
               size, nullptr);
  g_object_set(
      stream, "packet-resend",
      t.packet_resend ? ARV_GV_STREAM_PACKET_RESEND_ALWAYS : ARV_GV_STREAM_PACKET_RESEND_NEVER,
      nullptr);
  if (t.packet_timeout_us > 0) {
    g_object_set(stream, "packet-timeout", static_cast<guint>(t.packet_timeout_us), nullptr);
  }
  if (t.frame_retention_us > 0) {
    g_object_set(stream, "frame-retention", static_cast<guint>(t.frame_retention_us), nullptr);
  }
}

}  // namespace

std::size_t automatic_socket_buffer_bytes(std::size_t payload, double fps, double seconds) {
  constexpr std::size_t kAtLeast = std::size_t{1} << 20;
  const double rate = fps > 0 && std::isfinite(fps) ? fps : 30;
  // Less a hair: 30 fps for a tenth of a second is 3 frames, whatever 30 * 0.1 rounds to.
  const double frames = std::max(2.0, std::ceil(rate * std::max(0.0, seconds) - 1e-9));
  const double bytes = frames * static_cast<double>(payload);
  // A receive buffer beyond 1 GiB is no longer a buffer but a configuration error upstream.
  return std::max(kAtLeast, static_cast<std::size_t>(
                                std::min(bytes, static_cast<double>(std::size_t{1} << 30))));
}

std::size_t host_rmem_max() {
  std::ifstream in("/proc/sys/net/core/rmem_max");
  std::size_t v = 0;
  if (!(in >> v)) return 0;
  return v;
}

std::string socket_buffer_shortfall(std::string_view camera, const AravisCameraStats& stats) {
  if (stats.socket_buffer_bytes >= stats.socket_buffer_wanted) return "";
  const auto mib = [](std::size_t bytes) { return static_cast<double>(bytes) / (1 << 20); };
  return fmt::format(
      "{}: the GigE receive buffer is {:.2f} MiB, the host's net.core.rmem_max, of the {:.2f} "
      "MiB it wants: frames that come while a busy host holds the receive thread back may be "
      "lost; raise it (sysctl -w net.core.rmem_max={}; docs/aravis.md, \"The host\")",
      camera, mib(stats.socket_buffer_bytes), mib(stats.socket_buffer_wanted),
      stats.socket_buffer_wanted);
}

std::string socket_buffer_shortfall(std::string_view camera, const Camera& device) {
  const auto* aravis = dynamic_cast<const AravisCamera*>(&device);
  return aravis != nullptr ? socket_buffer_shortfall(camera, aravis->stats()) : "";
}

std::uint32_t stream_buffer_count(double fps, double seconds) {
  if (!(fps > 0) || !(seconds > 0)) return 4;
  const double n = std::ceil(fps * seconds);
  return static_cast<std::uint32_t>(std::clamp(n, 4.0, 64.0));
}

std::uint64_t hardware_trigger_sequence(std::optional<std::uint64_t> previous, bool ids_continuous,
                                        std::uint32_t gap, std::int64_t elapsed_ns,
                                        double rate_hz) {
  if (!previous) return 0;
  if (ids_continuous) return *previous + 1 + gap;
  const double pulses = static_cast<double>(elapsed_ns) * rate_hz / 1e9;
  return *previous + static_cast<std::uint64_t>(std::max(1.0, std::round(pulses)));
}

// ---- Opening and closing the stream ---------------------------------------------------------

Result<void> AravisCamera::Impl::open_stream() {
  if (gige) {
    if (auto ok = tune_gige_camera(camera.get(), name, options.stream); !ok) return ok;
  }
  GErrorSlot err;
  stream.reset(arv_camera_create_stream(camera.get(), &Impl::on_stream_event, this, err.out()));
  if (stream == nullptr) return fail(name, "cannot create the stream: " + err.take());
  if (gige && ARV_IS_GV_STREAM(stream.get())) {
    const std::size_t wanted = options.stream.socket_buffer_bytes > 0
                                   ? options.stream.socket_buffer_bytes
                                   : automatic_socket_buffer_bytes(payload, config.frame_rate_hz);
    // Asked within the host's cap: Aravis checks what it got and, short of what it asked,
    // asks again at every frame and warns each time (Aravis issue 994).
    const std::size_t rmem_max = host_rmem_max();
    const std::size_t granted = rmem_max > 0 ? std::min(wanted, rmem_max) : wanted;
    tune_gige_stream(stream.get(), options.stream, granted);
    std::lock_guard lock(stats_mutex);
    stats.socket_buffer_wanted = wanted;
    stats.socket_buffer_bytes = granted;
  }
  buffers_done.store(0);
  popped = 0;
  underruns_at_frame = 0;
  failed_since_frame = 0;
  queued = 0;
  last_id.reset();
  skip_left = config.trigger.mode == TriggerMode::free_running ? options.skip_first_frames : 0;
  triggers.clear();
  top_up();
  arv_camera_start_acquisition(camera.get(), err.out());
  if (err.failed()) {
    std::string why = err.take();
    close_stream();
    return fail(name, "cannot start the acquisition: " + why);
  }
  last_buffer_ns = last_probe_ns = steady_ns();
  return {};
}

void AravisCamera::Impl::close_stream() {
  stream.reset();  // stops and joins the receive thread, drops its buffer refs
  for (Slot& slot : slots) {
    slot.lease.reset();
    slot.arv.reset();
    slot.memory = nullptr;
  }
  queued = 0;
}

void AravisCamera::Impl::top_up() {
  while (stream != nullptr && queued < target) {
    FrameBuffer lease = buffers->acquire(payload);
    if (!lease) {
      std::lock_guard lock(stats_mutex);
      ++stats.no_pool_buffer;
      return;
    }
    const std::uint32_t index = lease.index();
    if (index >= slots.size()) slots.resize(index + 1);  // once per pool buffer, ever
    Slot& slot = slots[index];
    if (slot.arv == nullptr || slot.memory != lease.data().data()) {
      slot.arv.reset();  // the old wrapper goes before the new one is made
      slot.arv.reset(
          arv_buffer_new_full(payload, lease.data().data(), GUINT_TO_POINTER(index + 1), nullptr));
      slot.memory = lease.data().data();
    }
    slot.lease = std::move(lease);
    g_object_ref(slot.arv.get());  // the stream's reference (push takes it over)
    arv_stream_push_buffer(stream.get(), slot.arv.get());
    ++queued;
  }
}

// ---- Servicing it ----------------------------------------------------------------------------

void AravisCamera::Impl::service() {
  const std::int64_t now = steady_ns();
  if (disconnected) {
    if (now >= next_reconnect_ns) reconnect();
    return;
  }
  if (!streaming) return;
  if (control_lost.load(std::memory_order_acquire)) {
    lose("the camera stopped answering its heartbeat (Aravis control-lost)");
    return;
  }
  while (popped < buffers_done.load(std::memory_order_acquire)) {
    // The reference pop hands us, dropped after handle(); the slot keeps its own.
    const GObjectPtr<ArvBuffer> buffer(arv_stream_timeout_pop_buffer(stream.get(), 20000));
    if (buffer == nullptr) break;
    ++popped;
    handle(buffer.get());
  }
  guint64 completed = 0;
  guint64 failures = 0;
  guint64 underruns = 0;
  arv_stream_get_statistics(stream.get(), &completed, &failures, &underruns);
  {
    std::lock_guard lock(stats_mutex);
    stats.underrun_packets = underruns;
  }
  if (gige && ARV_IS_GV_STREAM(stream.get())) {
    guint64 resent = 0;
    guint64 missing = 0;
    arv_gv_stream_get_statistics(ARV_GV_STREAM(stream.get()), &resent, &missing);
    std::lock_guard lock(stats_mutex);
    stats.resent_packets = resent;
    stats.missing_packets = missing;
  }
  top_up();
  probe_if_stalled(steady_ns());
}

void AravisCamera::Impl::requeue(ArvBuffer* buffer) {
  g_object_ref(buffer);
  arv_stream_push_buffer(stream.get(), buffer);
}

void AravisCamera::Impl::handle(ArvBuffer* buffer) {
  const auto index = static_cast<std::uint32_t>(GPOINTER_TO_UINT(arv_buffer_get_user_data(buffer)));
  if (index == 0 || index > slots.size() || slots[index - 1].arv.get() != buffer)
    return;  // not ours
  Slot& slot = slots[index - 1];
  const std::int64_t host_now = steady_ns();
  last_buffer_ns = host_now;
  const ArvBufferStatus status = arv_buffer_get_status(buffer);
  // A frame answers a trigger by when it came, not by when this thread got to it: a trigger
  // sent while the buffer waited in the queue is not the one it answers.
  const std::int64_t arrived =
      status == ARV_BUFFER_STATUS_SUCCESS ? arrival_ns(buffer, host_now) : host_now;
  const std::optional<std::uint64_t> sequence = take_trigger(arrived);
  if (status != ARV_BUFFER_STATUS_SUCCESS) {
    // Its id and timestamp are those of the buffer's previous use: report the loss only.
    {
      std::lock_guard lock(stats_mutex);
      ++stats.failed_by_status[status_slot(status)];
      ++stats.failed;
    }
    ++failed_since_frame;
    listener->on_lost({1, loss_reason(status), 0});
    requeue(buffer);  // back on the stream at once, lease kept
    return;
  }
  if (skip_left > 0) {
    // Before any id is tracked: the ids the ring and the counts start from are the first
    // delivered frame's, as the ring's own id tracking does.
    --skip_left;
    {
      std::lock_guard lock(stats_mutex);
      ++stats.skipped_at_start;
    }
    requeue(buffer);
    return;
  }
  FrameInfo frame;
  std::uint64_t id = arv_buffer_get_frame_id(buffer);
  std::int64_t device_ns = static_cast<std::int64_t>(arv_buffer_get_timestamp(buffer));
  // Chunk data, where the camera sends it, is the camera's own word on the frame: its frame
  // counter counts a frame it took and never sent, which no block id shows.
  const ChunkValues chunk = read_chunks(chunk_parser.get(), buffer, tick_hz);
  if (chunk.device_ns) device_ns = *chunk.device_ns;
  if (chunk.frame_id) id = *chunk.frame_id;
  const bool ids_continuous = last_id.has_value();
  const std::uint32_t id_gap =
      gige && (chunk.frame_id || id <= 0xffff) ? track_ids(id, chunk.frame_id.has_value()) : 0;
  frame.frame_id = id;
  frame.trigger_sequence = sequence;
  if (config.trigger.mode == TriggerMode::hardware) {
    hw_sequence = hardware_trigger_sequence(hw_sequence, ids_continuous, id_gap,
                                            host_now - hw_host_ns, config.frame_rate_hz);
    hw_host_ns = host_now;
    frame.trigger_sequence = hw_sequence;
  }
  frame.device_timestamp_ns = device_ns;
  frame.host_timestamp_ns = arrived;
  frame.width = arv_buffer_get_image_width(buffer);
  frame.height = arv_buffer_get_image_height(buffer);
  const auto format = pixel_format_of(arv_buffer_get_image_pixel_format(buffer));
  frame.pixel_format = format.value_or(config.pixel_format);
  frame.stride = frame.width * static_cast<int>(bytes_per_pixel(frame.pixel_format));
  size_t size = 0;
  const void* data = arv_buffer_get_image_data(buffer, &size);
  frame.bytes_used = size;
  if (data != slot.memory || frame.width != config.width || frame.height != config.height ||
      !format) {
    {
      std::lock_guard lock(stats_mutex);
      ++stats.failed_by_status[status_slot(ARV_BUFFER_STATUS_SIZE_MISMATCH)];
      ++stats.failed;
    }
    listener->on_lost({1, LossReason::other, id});
    requeue(buffer);
    return;
  }
  {
    std::lock_guard lock(stats_mutex);
    ++stats.frames;
  }
  --queued;
  listener->on_frame(std::move(slot.lease), frame);  // the pixels are already in the pool
}

std::int64_t ticks_to_ns(std::uint64_t ticks, std::uint64_t tick_hz) {
  if (tick_hz == 0 || tick_hz == 1'000'000'000) return static_cast<std::int64_t>(ticks);
  __extension__ using Wide = unsigned __int128;  // ticks * 1e9 overflows 64 bits
  return static_cast<std::int64_t>(static_cast<Wide>(ticks) * 1'000'000'000U / tick_hz);
}

std::uint32_t AravisCamera::Impl::track_ids(std::uint64_t id, bool chunk_id) {
  std::uint32_t id_gap = 0;
  guint64 completed = 0;
  guint64 failures = 0;
  guint64 underruns = 0;
  arv_stream_get_statistics(stream.get(), &completed, &failures, &underruns);
  if (last_id && last_id_is_chunk != chunk_id) last_id.reset();  // chunks switched on or off
  if (last_id) {
    const std::uint64_t gap = chunk_id ? chunk_frame_id_gap(*last_id, id)
                                       : frame_id_gap(static_cast<std::uint16_t>(*last_id),
                                                      static_cast<std::uint16_t>(id));
    if (gap < 65534) id_gap = static_cast<std::uint32_t>(gap);
    if (failed_since_frame > id_gap) {
      // More failed buffers than missing ids: the extra ones carried no frame of this gap.
      std::lock_guard lock(stats_mutex);
      stats.failed_outside_gaps += failed_since_frame - id_gap;
    }
    if (gap > 0 && gap < 65534) {
      // Ids the failed buffers do not explain, lost while Aravis had no buffer to fill.
      const std::uint64_t unexplained = gap - std::min<std::uint64_t>(gap, failed_since_frame);
      const bool starved = underruns > underruns_at_frame;
      {
        std::lock_guard lock(stats_mutex);
        stats.id_gaps += gap;
        if (starved) stats.no_buffer_frames += unexplained;
      }
      if (starved && unexplained > 0) {
        const std::uint64_t first = !chunk_id && *last_id == 65535 ? 1 : *last_id + 1u;
        listener->on_lost({static_cast<std::uint32_t>(unexplained), LossReason::no_buffer, first});
      }
    }
  } else if (failed_since_frame > 0) {
    // Before the first frame of this start: no id gap to belong to.
    std::lock_guard lock(stats_mutex);
    stats.failed_outside_gaps += failed_since_frame;
  }
  last_id = id;
  last_id_is_chunk = chunk_id;
  underruns_at_frame = underruns;
  failed_since_frame = 0;
  return id_gap;
}

/// Software trigger mode: the trigger a frame that came at `host_ns` answers. Frames answer
/// triggers in order and come later than theirs (and sooner than the next trigger period): the
/// newest trigger sent before the frame; older ones still waiting got no frame.
std::optional<std::uint64_t> AravisCamera::Impl::take_trigger(std::int64_t host_ns) {
  if (config.trigger.mode != TriggerMode::software) return std::nullopt;
  std::optional<std::uint64_t> out;
  std::uint64_t unanswered = 0;
  while (!triggers.empty() && triggers.front().host_ns <= host_ns) {
    if (out) ++unanswered;
    out = triggers.front().sequence;
    triggers.pop_front();
  }
  if (unanswered > 0) {
    std::lock_guard lock(stats_mutex);
    stats.triggers_without_frame += unanswered;
  }
  return out;
}

void AravisCamera::Impl::probe_if_stalled(std::int64_t now) {
  if (!gige || config.trigger.mode != TriggerMode::free_running) return;
  const auto after = std::max<std::int64_t>(
      std::chrono::duration_cast<std::chrono::nanoseconds>(options.stall_probe_after).count(),
      static_cast<std::int64_t>(4e9 / config.frame_rate_hz));
  if (now - last_buffer_ns < after || now - last_probe_ns < after) return;
  last_probe_ns = now;
  guint32 value = 0;
  GErrorSlot err;
  // The control channel privilege register (GigE Vision bootstrap 0x0A00): a camera that
  // does not answer is gone; one that answers without our control bits (exclusive 0x1,
  // control 0x2) has restarted and forgotten us, and will send nothing until we connect again.
  const bool answered =
      arv_device_read_register(arv_camera_get_device(camera.get()), 0x0A00, &value, err.out()) != 0;
  const std::string why = err.take("no answer");
  const double silent_s = static_cast<double>(now - last_buffer_ns) / 1e9;
  if (!answered) {
    lose(fmt::format("no frame for {:.1f} s and no answer to a register read ({})", silent_s, why));
  } else if ((value & 0x3u) == 0) {
    lose(
        fmt::format("no frame for {:.1f} s and the camera no longer has us as its controller "
                    "(it restarted)",
                    silent_s));
  }
}

}  // namespace omnicap::drivers::aravis
