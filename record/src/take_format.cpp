// The take's schemas and the CDR form of foxglove_msgs/msg/RawImage (foxglove/schemas,
// ros_foxglove_msgs/ros2/RawImage.msg; CDR as in DDS-XTypes 7.4, XCDR1: each primitive aligned
// to its size from the start of the data after the 4-byte encapsulation header).

#include "omnicap/record/take_format.h"

#include <array>

namespace omnicap::record {

std::string writer_library() {
#ifdef OMNICAP_VERSION
  return std::string("omnicap ") + OMNICAP_VERSION;
#else
  return "omnicap";  // compiled outside the project's build (the fuzz target)
#endif
}

std::string camera_topic(std::string_view camera_id) {
  return "/camera/" + std::string(camera_id) + "/image";
}

std::string calibration_topic(std::string_view camera_id) {
  return "/camera/" + std::string(camera_id) + "/calibration";
}

mcap::Schema raw_image_schema() {
  // The message definition and its dependency, delimited as the MCAP registry's ros2msg
  // encoding ("ros1msg" section) says.
  return {kRawImageSchemaId, "foxglove_msgs/msg/RawImage", "ros2msg",
          "builtin_interfaces/Time timestamp\n"
          "string frame_id\n"
          "uint32 width\n"
          "uint32 height\n"
          "string encoding\n"
          "uint32 step\n"
          "uint8[] data\n"
          "================================================================================\n"
          "MSG: builtin_interfaces/Time\n"
          "int32 sec\n"
          "uint32 nanosec\n"};
}

mcap::Schema set_schema() {
  return {kSetSchemaId, "omnicap.RigFrameSet", "jsonschema",
          R"({"type":"object","title":"omnicap.RigFrameSet","properties":{)"
          R"("sequence":{"type":"integer"},"time_ns":{"type":"integer"},)"
          R"("skew_ns":{"type":"integer"},"complete":{"type":"boolean"},)"
          R"("members":{"type":"array","items":{"type":"object","properties":{)"
          R"("camera":{"type":"string"},"status":{"type":"string"},)"
          R"("frame_id":{"type":"integer"},"device_ns":{"type":"integer"},)"
          R"("host_ns":{"type":"integer"},"rig_ns":{"type":"integer"}}}}}})"};
}

mcap::Schema event_schema() {
  return {kEventSchemaId, "omnicap.Event", "jsonschema",
          R"({"type":"object","title":"omnicap.Event","properties":{)"
          R"("kind":{"type":"string"},"message":{"type":"string"},)"
          R"("sets_lost":{"type":"integer"},"first_sequence":{"type":"integer"},)"
          R"("last_sequence":{"type":"integer"}}})"};
}

std::string_view raw_image_encoding(drivers::PixelFormat format) {
  switch (format) {
    case drivers::PixelFormat::mono8:
      return "mono8";
    case drivers::PixelFormat::mono16:
      return "mono16";
    case drivers::PixelFormat::rgb8:
      return "rgb8";
    case drivers::PixelFormat::bayer_rg8:
      return "bayer_rggb8";
  }
  return "mono8";
}

std::optional<drivers::PixelFormat> pixel_format_of_encoding(std::string_view enc) {
  for (auto f : {drivers::PixelFormat::mono8, drivers::PixelFormat::mono16,
                 drivers::PixelFormat::rgb8, drivers::PixelFormat::bayer_rg8}) {
    if (raw_image_encoding(f) == enc) return f;
  }
  return std::nullopt;
}

namespace {

void align4(mcap::ByteBuffer& out, std::size_t origin) {
  static constexpr std::array<std::uint8_t, 3> zeros{};
  const std::size_t misalign = (out.size() - origin) % 4;
  if (misalign != 0) out.append(zeros.data(), 4 - misalign);
}

void cdr_string(mcap::ByteBuffer& out, std::size_t origin, std::string_view s) {
  align4(out, origin);
  out.u32(static_cast<std::uint32_t>(s.size() + 1));  // CDR strings count their NUL
  out.append(s.data(), s.size());
  out.u8(0);
}

}  // namespace

std::size_t write_raw_image_prefix(mcap::ByteBuffer& out, std::uint64_t timestamp_ns,
                                   std::string_view frame_id, std::uint32_t width,
                                   std::uint32_t height, std::string_view encoding,
                                   std::uint32_t step, std::uint32_t data_bytes) {
  const std::size_t start = out.size();
  static constexpr std::array<std::uint8_t, 4> kCdrLe = {0x00, 0x01, 0x00, 0x00};
  out.append(kCdrLe.data(), kCdrLe.size());
  const std::size_t origin = out.size();
  out.u32(static_cast<std::uint32_t>(timestamp_ns / 1'000'000'000));  // int32 sec
  out.u32(static_cast<std::uint32_t>(timestamp_ns % 1'000'000'000));  // uint32 nanosec
  cdr_string(out, origin, frame_id);
  align4(out, origin);
  out.u32(width);
  out.u32(height);
  cdr_string(out, origin, encoding);
  align4(out, origin);
  out.u32(step);
  out.u32(data_bytes);  // sequence<uint8> length
  return out.size() - start;
}

namespace {

bool cdr_align(mcap::Cursor& c, std::size_t origin) {
  std::span<const std::byte> skip;
  const std::size_t misalign = (c.position() - origin) % 4;
  return misalign == 0 || c.take(4 - misalign, skip);
}

bool cdr_read_string(mcap::Cursor& c, std::size_t origin, std::string& s) {
  std::span<const std::byte> b;
  if (!cdr_align(c, origin) || !c.prefixed32(b) || b.empty()) return false;
  if (b.back() != std::byte{0}) return false;
  s.assign(reinterpret_cast<const char*>(b.data()), b.size() - 1);
  return true;
}

}  // namespace

bool parse_raw_image(std::span<const std::byte> message, RawImageView& out) {
  mcap::Cursor c(message);
  std::uint32_t header = 0, sec = 0, nsec = 0;
  if (!c.u32(header) || header != 0x00000100u) return false;  // bytes 00 01 00 00: CDR_LE
  const std::size_t origin = c.position();
  if (!c.u32(sec) || !c.u32(nsec)) return false;
  if (!cdr_read_string(c, origin, out.frame_id) || !cdr_align(c, origin) || !c.u32(out.width) ||
      !c.u32(out.height) || !cdr_read_string(c, origin, out.encoding) || !cdr_align(c, origin) ||
      !c.u32(out.step) || !c.prefixed32(out.data)) {
    return false;
  }
  out.timestamp_ns = std::uint64_t{sec} * 1'000'000'000 + nsec;
  return std::uint64_t{out.step} * out.height <= out.data.size();
}

}  // namespace omnicap::record
