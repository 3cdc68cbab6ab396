#pragma once
// Internal to the Aravis driver: owning GLib's and GObject's resources, so that every path out of
// a function frees them, and the small helpers all of its files share. No public header includes
// this (Aravis and GLib stay private to drivers/aravis/).
//
// Threading: as the objects they hold (Aravis objects belong to one thread at a time).

#include <arv.h>

#include <chrono>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>

#include "omnicap/drivers/camera.h"

namespace omnicap::drivers::aravis {

/// Drops one reference of a GObject (ArvCamera, ArvStream, ArvBuffer, ArvChunkParser, ...).
struct GObjectUnref {
  void operator()(gpointer object) const noexcept { g_object_unref(object); }
};

/// A GObject reference we hold: unreferenced when it goes or is reset. Where the order of
/// teardown matters (a stream before its buffers, the buffers before the camera), the code
/// resets them explicitly in that order.
template <typename T>
using GObjectPtr = std::unique_ptr<T, GObjectUnref>;

/// The strings Aravis' arv_camera_dup_available_*() return: the array is ours (g_free), its
/// strings are the camera's.
struct GFree {
  void operator()(const void* memory) const noexcept { g_free(const_cast<void*>(memory)); }
};
using DupStrings = std::unique_ptr<const char*[], GFree>;

/// A GError out-parameter that frees what it holds. Pass out() to a call (it frees an earlier
/// error first: GLib must be given an empty one), then ask failed() or take() the message.
class GErrorSlot {
 public:
  GErrorSlot() = default;
  ~GErrorSlot() { g_clear_error(&error_); }
  GErrorSlot(const GErrorSlot&) = delete;
  GErrorSlot& operator=(const GErrorSlot&) = delete;

  [[nodiscard]] GError** out() {
    g_clear_error(&error_);
    return &error_;
  }
  [[nodiscard]] bool failed() const { return error_ != nullptr; }

  /// The message of the error held (freed), or `fallback` when there is none.
  [[nodiscard]] std::string take(std::string_view fallback = "failed") {
    if (error_ == nullptr) return std::string(fallback);
    std::string text = error_->message != nullptr ? error_->message : std::string(fallback);
    g_clear_error(&error_);
    return text;
  }

 private:
  GError* error_ = nullptr;
};

inline std::string text_or_empty(const char* s) {
  return s != nullptr ? std::string(s) : std::string();
}

inline std::int64_t steady_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

/// Aravis' device list and interfaces are process-wide and unguarded: discovery and opening a
/// device take this lock.
inline std::mutex& library_mutex() {
  static std::mutex mutex;
  return mutex;
}

/// The PixelFormat of a GenICam PixelFormat entry name ("Mono8") or an ArvPixelFormat value;
/// none for the formats we do not handle.
[[nodiscard]] inline std::optional<PixelFormat> pixel_format_of(std::string_view pfnc) {
  auto parsed = parse_pixel_format(pfnc);
  if (!parsed) return std::nullopt;
  return *parsed;
}

[[nodiscard]] inline std::optional<PixelFormat> pixel_format_of(ArvPixelFormat format) {
  switch (format) {
    case ARV_PIXEL_FORMAT_MONO_8:
      return PixelFormat::mono8;
    case ARV_PIXEL_FORMAT_MONO_16:
      return PixelFormat::mono16;
    case ARV_PIXEL_FORMAT_RGB_8_PACKED:
      return PixelFormat::rgb8;
    case ARV_PIXEL_FORMAT_BAYER_RG_8:
      return PixelFormat::bayer_rg8;
    default:
      return std::nullopt;
  }
}

}  // namespace omnicap::drivers::aravis
