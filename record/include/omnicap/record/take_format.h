#pragma once
// What a take holds, beside the MCAP structure (record/README.md has the whole layout):
//  - one channel per camera, `/camera/<id>/image`, schema foxglove_msgs/msg/RawImage (ros2msg) in
//    CDR: the frame's pixels exactly as the camera delivered them, so takes open in Foxglove; its
//    frame_id is the camera's id;
//  - per camera `/camera/<id>/calibration` (JSON, schema foxglove.CameraCalibration) and one
//    `/tf` channel (JSON, schema foxglove.FrameTransform, parent frame "rig", child frame the
//    camera's id), one message per camera each in the first chunk of every segment, so that each
//    segment is self-describing (take_geometry.h: the messages; their channel ids lie above every
//    image channel's, from kFirstAuxChannelId on);
//  - `/omnicap/sets` (JSON, schema omnicap.RigFrameSet): one message per recorded set, in the
//    same chunk as its images: the set sequence, and per camera the status, frame id, device,
//    host and rig timestamps;
//  - `/omnicap/events` (JSON, schema omnicap.Event): the drop and fault log, written inside the
//    chunks so that it survives a crash;
//  - Metadata records: omnicap.take (software version, clocks, take id, segment index),
//    omnicap.rig (the rig file), omnicap.config (the capture settings), and at a clean close, in
//    the last segment, omnicap.summary: what reached the disk, as the recorder counted it. Its
//    keys (MCAP metadata values are strings): sets, frames, cameras, frames_lost (camera frames
//    missing from written sets for a loss, plus every camera's frame of each lost set),
//    sets_lost = sets_lost_overflow (dropped by the ring: the recorder fell behind) +
//    sets_lost_write (no disk, a lost segment), first_sequence, last_sequence, duration_s (from
//    the first written set to the last, rig time), recording_s (the recorder's run, wall time),
//    segments, bytes, and per_camera: a JSON array of {"camera", "frames", "missing",
//    "by_status": {status: sets}} (statuses as pipeline::to_string names them; missing counts
//    the losses, not the take's edges). A shard removed during the take is subtracted from sets
//    and frames (its sets count as lost), not from per_camera.
// A message's log_time is the set's rig time on the Unix clock (every camera of a set shares
// it); publish_time is the frame's host arrival time on the Unix clock. Message.sequence is the
// low 32 bits of the set sequence.
//
// Threading: pure functions.

#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>

#include "omnicap/drivers/camera.h"
#include "omnicap/record/mcap.h"

namespace omnicap::record {

/// The MCAP Header's profile. Not `ros2`: that profile (the MCAP registry, website/docs/spec/
/// registry.md, "Profiles") requires every channel's message_encoding to be `cdr` and every
/// schema `ros2msg` or `ros2idl`, and the sets, events, calibration and transform channels are
/// JSON. The spec's Header allows a profile "containing a framework that is not one of those
/// recognized" (index.md, "Header (op=0x01)"): ours names this layout (docs/take-format.md).
inline constexpr std::string_view kProfile = "omnicap";
/// The MCAP Header's library: "omnicap <version>" (the project's version, CMake's).
[[nodiscard]] std::string writer_library();
inline constexpr std::string_view kSetsTopic = "/omnicap/sets";
inline constexpr std::string_view kEventsTopic = "/omnicap/events";
inline constexpr std::string_view kTakeMetadata = "omnicap.take";
inline constexpr std::string_view kSummaryMetadata = "omnicap.summary";
/// At each segment's close, in it: index, sets, frames, first_set, last_set (empty when none).
inline constexpr std::string_view kSegmentMetadata = "omnicap.segment";
inline constexpr std::uint16_t kRawImageSchemaId = 1;
inline constexpr std::uint16_t kSetSchemaId = 2;
inline constexpr std::uint16_t kEventSchemaId = 3;
inline constexpr std::uint16_t kCalibrationSchemaId = 4;
inline constexpr std::uint16_t kFrameTransformSchemaId = 5;
inline constexpr std::uint16_t kSetsChannelId = 1;
inline constexpr std::uint16_t kEventsChannelId = 2;
/// Camera i's image channel.
[[nodiscard]] constexpr std::uint16_t camera_channel_id(std::size_t camera) {
  return static_cast<std::uint16_t>(3 + camera);
}
/// Channels from this id on are not image channels (the calibration and transform channels), so
/// the image channels are 3 .. 2 + cameras, and a take holds at most kMaxCameras cameras.
inline constexpr std::uint16_t kFirstAuxChannelId = 0x1000;
inline constexpr std::size_t kMaxCameras = kFirstAuxChannelId - 3;
/// An image channel (what readers count as frames), by id alone.
[[nodiscard]] constexpr bool is_camera_channel(std::uint16_t id) {
  return id >= camera_channel_id(0) && id < kFirstAuxChannelId;
}
/// `/tf`: every camera's pose, foxglove.FrameTransform.
inline constexpr std::uint16_t kTransformsChannelId = kFirstAuxChannelId;
/// Camera i's calibration channel, foxglove.CameraCalibration.
[[nodiscard]] constexpr std::uint16_t calibration_channel_id(std::size_t camera) {
  return static_cast<std::uint16_t>(kFirstAuxChannelId + 1 + camera);
}
inline constexpr std::string_view kTransformsTopic = "/tf";
/// The parent frame of the cameras' transforms: the rig's (geometry.md's world: the ring's centre).
inline constexpr std::string_view kRigFrame = "rig";
[[nodiscard]] std::string camera_topic(std::string_view camera_id);
[[nodiscard]] std::string calibration_topic(std::string_view camera_id);

/// The schemas every take carries (ids above).
[[nodiscard]] mcap::Schema raw_image_schema();
[[nodiscard]] mcap::Schema set_schema();
[[nodiscard]] mcap::Schema event_schema();

/// foxglove RawImage `encoding` of a pixel format: mono8, mono16, rgb8, bayer_rggb8.
[[nodiscard]] std::string_view raw_image_encoding(drivers::PixelFormat format);
[[nodiscard]] std::optional<drivers::PixelFormat> pixel_format_of_encoding(std::string_view enc);

/// The CDR (XCDR1, little-endian) bytes of a RawImage up to and including the data length: the
/// caller appends `data_bytes` of pixels right after. Returns the number of bytes appended.
std::size_t write_raw_image_prefix(mcap::ByteBuffer& out, std::uint64_t timestamp_ns,
                                   std::string_view frame_id, std::uint32_t width,
                                   std::uint32_t height, std::string_view encoding,
                                   std::uint32_t step, std::uint32_t data_bytes);

struct RawImageView {
  std::uint64_t timestamp_ns = 0;
  std::string frame_id;
  std::uint32_t width = 0;
  std::uint32_t height = 0;
  std::string encoding;
  std::uint32_t step = 0;
  std::span<const std::byte> data;
};
/// Decodes a CDR RawImage; false when malformed, or when step * height exceeds the data.
[[nodiscard]] bool parse_raw_image(std::span<const std::byte> message, RawImageView& out);

}  // namespace omnicap::record
