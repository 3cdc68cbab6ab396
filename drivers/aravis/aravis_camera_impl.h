#pragma once
// Internal to the Aravis driver: one camera's state (AravisCamera::Impl), whose functions live in
// two files: aravis_camera.cpp (the driver thread and its command queue, connecting, losing and
// regaining the camera, the control calls) and aravis_stream.cpp (the stream: buffers queued
// from the pool, frames and losses handed to the listener, stalls probed). aravis_driver.h says
// how the threads share the work.

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <future>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "aravis_support.h"
#include "omnicap/drivers/aravis/aravis_driver.h"
#include "omnicap/drivers/camera.h"
#include "omnicap/drivers/camera_state.h"

namespace omnicap::drivers::aravis {

struct AravisCamera::Impl {
  Impl(AravisOptions opts, DeviceEntry dev, CameraInfo camera_info);

  const AravisOptions options;
  const DeviceEntry device;
  const CameraInfo info;
  const std::string name;
  CameraStateMachine state;

  // The command queue into the driver thread.
  std::thread thread;
  std::mutex mutex;
  std::condition_variable wake;
  std::deque<std::shared_ptr<std::packaged_task<void()>>> commands;
  bool quit = false;
  // Set by Aravis' threads; read by ours.
  std::atomic<bool> control_lost{false};
  std::atomic<std::uint64_t> buffers_done{0};

  mutable std::mutex stats_mutex;
  AravisCameraStats stats;
  std::atomic<bool> chunks{false};

  // ---- Driver thread only from here on ----
  // Freed in this order by disconnect_device() and close_stream() (the stream before its buffers
  // and both before the camera); declared so that destruction keeps the same order should a
  // camera go without close().
  GObjectPtr<ArvCamera> camera;
  GObjectPtr<ArvChunkParser> chunk_parser;
  struct Slot {
    GObjectPtr<ArvBuffer> arv;  // wraps the pool buffer's memory; ours holds one reference
    const std::byte* memory = nullptr;
    FrameBuffer lease;  // held while the buffer is queued on the stream
  };
  std::vector<Slot> slots;  // by pool index; grows only when a new index shows up
  GObjectPtr<ArvStream> stream;
  gulong lost_handler = 0;
  bool gige = false;
  CameraConfig config;
  bool has_config = false;
  std::size_t payload = 0;
  std::atomic<std::size_t> configured_payload{0};  // `payload`, for other threads
  BufferSource* buffers = nullptr;
  CameraListener* listener = nullptr;
  bool streaming = false;
  bool disconnected = false;
  std::uint32_t queued = 0;
  std::uint32_t target = 0;
  std::uint64_t popped = 0;
  std::uint64_t underruns_at_frame = 0;      // Aravis' underrun count at the last SUCCESS frame
  std::uint64_t failed_since_frame = 0;      // failed buffers since the last SUCCESS frame
  std::optional<std::uint64_t> last_id;      // the last SUCCESS frame's block or chunk frame id
  bool last_id_is_chunk = false;             // ... a chunk frame id (ChunkFrameID)
  std::uint64_t tick_hz = 0;                 // GigE: the device's timestamp tick frequency
  int skip_left = 0;                         // frames still to skip since the acquisition started
  std::optional<std::uint64_t> hw_sequence;  // hardware trigger: the last frame's pulse number
  std::int64_t hw_host_ns = 0;
  std::int64_t last_buffer_ns = 0;
  std::int64_t last_probe_ns = 0;
  std::int64_t next_reconnect_ns = 0;
  struct SentTrigger {
    std::uint64_t sequence;
    std::int64_t host_ns;
  };
  std::deque<SentTrigger> triggers;

  // ---- The driver thread (aravis_camera.cpp) ----

  /// Runs `f` on the driver thread and waits for its result (at once when called there).
  template <typename F>
  auto call(F&& f) -> decltype(f()) {
    using R = decltype(f());
    if (std::this_thread::get_id() == thread.get_id()) return f();
    std::optional<R> result;
    auto task = std::make_shared<std::packaged_task<void()>>([&] { result.emplace(f()); });
    auto done = task->get_future();
    {
      std::lock_guard lock(mutex);
      commands.push_back(task);
    }
    wake.notify_all();
    done.get();
    return std::move(*result);
  }

  void start_thread();
  void end_thread();
  void run();
  [[nodiscard]] std::chrono::milliseconds wait_time() const;

  // Callbacks from Aravis' threads: only flags and a wake-up.
  static void on_stream_event(void* user, ArvStreamCallbackType type, ArvBuffer* buffer);
  static void on_control_lost(ArvGvDevice* device, gpointer user);

  // Opening, configuring, losing and regaining the camera (driver thread).
  Result<void> connect();
  void disconnect_device();
  Result<void> apply_config(const CameraConfig& c);
  /// The connection is gone: free everything Aravis holds, report, and try again later.
  void lose(const std::string& why);
  void reconnect();

  // The control calls, run on the driver thread.
  Result<void> do_open();
  Result<void> do_configure(const CameraConfig& c);
  Result<void> do_start(BufferSource& source, CameraListener& l);
  void stop_streaming();
  Result<void> do_trigger(std::uint64_t sequence);
  Result<void> do_stop();
  Result<void> do_close();

  // ---- The stream (aravis_stream.cpp), driver thread ----

  Result<void> open_stream();
  /// Ends the stream and gives every queued buffer back: the stream's thread has ended before
  /// the pool sees them again (no write into a buffer after it went back).
  void close_stream();
  /// Queues free pool buffers until the stream holds `target`.
  void top_up();
  /// After a wake-up: reconnects when due, else takes the finished buffers, reads the stream's
  /// counters, queues buffers and probes a silent camera.
  void service();
  /// One buffer the stream gave back: a frame, a loss, or a skipped start frame.
  void handle(ArvBuffer* buffer);
  /// GigE: counts the ids missing before frame `id` (its chunk frame id when `chunk_id`, else
  /// its 16-bit block id) and reports those that no failed buffer explains; the gap (0 when
  /// none, or after a start or a wrap it cannot tell).
  std::uint32_t track_ids(std::uint64_t id, bool chunk_id);
  /// A failed buffer (or one we cannot use) goes back on the stream at once, its lease kept.
  void requeue(ArvBuffer* buffer);
  std::optional<std::uint64_t> take_trigger(std::int64_t host_ns);
  void probe_if_stalled(std::int64_t now);
};

}  // namespace omnicap::drivers::aravis
