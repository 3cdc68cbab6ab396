#pragma once
// One synchronized set as a tar archive: what omnicapd's `GET /sets/latest.tar` answers
// (docs/daemon.md) and `omnicap calibrate extrinsics --api` reads. The archive is a plain POSIX
// ustar archive (IEEE Std 1003.1-2017, pax, "ustar Interchange Format"; any `tar -xf` unpacks
// it) holding, in this order:
//   set.json          {"format": "omnicap.set", "version": 1, "rig", "sequence", "time_ns",
//                      "skew_ns", "unix_time_s", "cameras": [{"id", "file", "width",
//                      "height", "pixel_format", "bits", "frame_id", "trigger_sequence",
//                      "device_timestamp_ns", "host_timestamp_ns", "rig_time_ns"}]}, the
//                      cameras in the rig's order (times in nanoseconds: the set's and
//                      rig_time_ns on the ring's rig clock, host_timestamp_ns CLOCK_MONOTONIC,
//                      device_timestamp_ns the camera's own clock)
//   <camera id>.png   one per camera, lossless: Mono8 and BayerRG8 (its raw RGGB mosaic) as 8-bit
//                     grey, Mono16 as 16-bit grey, RGB8 as 8-bit colour
// Every camera of the set is in it: an archive is made of a complete set only.
//
// Threading: every function is pure (works on its arguments); any thread.

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <opencv2/core.hpp>

#include "omnicap/core/error.h"
#include "omnicap/drivers/camera.h"

namespace omnicap::record {

/// One camera's frame of the set.
struct SetArchiveFrame {
  std::string camera;  ///< the rig's camera id; names its file `<camera>.png`
  drivers::PixelFormat pixel_format = drivers::PixelFormat::mono8;
  /// The pixels as OpenCV holds them: CV_8UC1 (Mono8, and BayerRG8's raw mosaic), CV_16UC1
  /// (Mono16), CV_8UC3 in BGR order (RGB8).
  cv::Mat image;
  std::uint64_t frame_id = 0;
  std::optional<std::uint64_t> trigger_sequence;
  std::int64_t device_timestamp_ns = 0;  ///< the camera's clock
  std::int64_t host_timestamp_ns = 0;    ///< CLOCK_MONOTONIC when the host had it
  std::int64_t rig_time_ns = 0;          ///< the ring's rig clock (frame_ring.h)
};

struct SetArchive {
  std::string rig;             ///< the rig's name
  std::uint64_t sequence = 0;  ///< the ring's set number (RigFrameSet::sequence)
  std::int64_t time_ns = 0;    ///< the set's mean rig time
  std::int64_t skew_ns = 0;
  /// When the set was taken out of the ring (the wall clock, seconds): the members' mtime.
  std::int64_t unix_time_s = 0;
  std::vector<SetArchiveFrame> frames;  ///< every camera, in the rig's order
};

/// The archive's bytes. Fails for a frame that is empty, whose type does not fit its pixel
/// format, or whose camera id is not a file name ([A-Za-z0-9_-], at most 96 characters).
[[nodiscard]] Result<std::string> write_set_archive(const SetArchive& set);

/// Reads an archive write_set_archive made. `where` names its source in errors ("omnicapd at
/// http://127.0.0.1:8741"). Fails naming the member for a broken archive (a header checksum, a
/// truncated member), a set.json without a field, a camera's PNG missing, undecodable, or of
/// another size or depth than set.json says.
[[nodiscard]] Result<SetArchive> read_set_archive(std::string_view bytes, const std::string& where);

/// The frame as the renderers and the calibration take frames: 8- or 16-bit grey or BGR,
/// BayerRG8 demosaiced as a take's frames are (export.h: COLOR_BayerRGGB2BGR_EA).
[[nodiscard]] cv::Mat set_frame_image(const SetArchiveFrame& frame);

/// The ustar archive format itself, for the set archive and its tests.
struct TarMember {
  std::string name;
  std::string_view data;  ///< a view into the archive's bytes
};
/// Appends one regular file (mode 0644, `mtime` seconds since the Unix epoch) to `archive`:
/// its 512-byte header and its data, padded to a multiple of 512 bytes. Fails for a name longer
/// than 100 bytes or a file of 8 GiB or more (ustar's octal size field).
[[nodiscard]] Result<void> append_tar_file(std::string& archive, std::string_view name,
                                           std::string_view data, std::int64_t mtime = 0);
/// Appends the end-of-archive marker: two 512-byte blocks of zeros.
void end_tar(std::string& archive);
/// The regular files of a ustar archive, in order (directories and other types are skipped).
/// Fails naming the member for a header whose checksum or magic is wrong or a truncated one.
[[nodiscard]] Result<std::vector<TarMember>> read_tar(std::string_view archive,
                                                      const std::string& where);

}  // namespace omnicap::record
