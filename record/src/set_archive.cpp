// One synchronized set as a ustar archive of set.json and a PNG per camera (set_archive.h).

#include "omnicap/record/set_archive.h"

#include <algorithm>
#include <array>
#include <cstring>
#include <map>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace omnicap::record {
namespace {

using json = nlohmann::json;

// The ustar header block, as POSIX.1-2017 (XCU, pax, "ustar Interchange Format") lays it out:
// field offsets and lengths in bytes; numeric fields are octal text, zero-padded, ended by a
// NUL; the checksum is the unsigned sum of the block's 512 bytes with the chksum field taken as
// eight spaces, written as six octal digits, a NUL and a space (what GNU tar writes, and what
// POSIX allows: "terminated by one or more <space> or NUL characters").
constexpr std::size_t kBlock = 512;
struct Field {
  std::size_t offset, length;
};
constexpr Field kName{0, 100};
constexpr Field kMode{100, 8};
constexpr Field kUid{108, 8};
constexpr Field kGid{116, 8};
constexpr Field kSize{124, 12};
constexpr Field kMtime{136, 12};
constexpr Field kChksum{148, 8};
constexpr Field kTypeflag{156, 1};
// linkname 157/100 stays empty.
constexpr Field kMagic{257, 6};    // "ustar" and a NUL
constexpr Field kVersion{263, 2};  // "00"
constexpr Field kUname{265, 32};
constexpr Field kGname{297, 32};
// devmajor 329/8 and devminor 337/8 stay empty (regular files).
constexpr Field kPrefix{345, 155};

void put_text(std::array<char, kBlock>& block, Field f, std::string_view text) {
  std::memcpy(block.data() + f.offset, text.data(), std::min(text.size(), f.length));
}

// `length - 1` octal digits and a NUL.
void put_octal(std::array<char, kBlock>& block, Field f, std::uint64_t value) {
  const std::string digits = fmt::format("{:0{}o}", value, f.length - 1);
  std::memcpy(block.data() + f.offset, digits.data(), f.length - 1);
  block[f.offset + f.length - 1] = '\0';
}

std::string_view field(std::string_view block, Field f) {
  std::string_view v = block.substr(f.offset, f.length);
  const std::size_t nul = v.find('\0');
  return nul == std::string_view::npos ? v : v.substr(0, nul);
}

// An octal field, leading spaces and trailing spaces or NULs allowed.
std::optional<std::uint64_t> octal(std::string_view block, Field f) {
  std::string_view v = block.substr(f.offset, f.length);
  std::size_t i = 0;
  while (i < v.size() && v[i] == ' ') ++i;
  std::uint64_t value = 0;
  bool any = false;
  for (; i < v.size() && v[i] >= '0' && v[i] <= '7'; ++i) {
    value = value * 8 + static_cast<std::uint64_t>(v[i] - '0');
    any = true;
  }
  for (; i < v.size(); ++i) {
    if (v[i] != ' ' && v[i] != '\0') return std::nullopt;
  }
  if (!any) return std::nullopt;
  return value;
}

std::uint64_t checksum(std::string_view block) {
  std::uint64_t sum = 0;
  for (std::size_t i = 0; i < kBlock; ++i) {
    const bool in_chksum = i >= kChksum.offset && i < kChksum.offset + kChksum.length;
    sum += in_chksum ? static_cast<unsigned char>(' ') : static_cast<unsigned char>(block[i]);
  }
  return sum;
}

// Historical tars summed signed chars; POSIX says unsigned. Either is accepted when reading.
std::int64_t signed_checksum(std::string_view block) {
  std::int64_t sum = 0;
  for (std::size_t i = 0; i < kBlock; ++i) {
    const bool in_chksum = i >= kChksum.offset && i < kChksum.offset + kChksum.length;
    sum += in_chksum ? ' ' : static_cast<signed char>(block[i]);
  }
  return sum;
}

bool valid_camera_file_name(std::string_view id) {
  if (id.empty() || id.size() > 96) return false;
  return std::all_of(id.begin(), id.end(), [](char c) {
    return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_' ||
           c == '-';
  });
}

int cv_type_of(drivers::PixelFormat format) {
  switch (format) {
    case drivers::PixelFormat::mono16:
      return CV_16UC1;
    case drivers::PixelFormat::rgb8:
      return CV_8UC3;
    case drivers::PixelFormat::mono8:
    case drivers::PixelFormat::bayer_rg8:
      break;
  }
  return CV_8UC1;
}

int bits_of(drivers::PixelFormat format) {
  return format == drivers::PixelFormat::mono16 ? 16 : 8;
}

std::optional<drivers::PixelFormat> pixel_format_named(std::string_view name) {
  for (drivers::PixelFormat f : {drivers::PixelFormat::mono8, drivers::PixelFormat::mono16,
                                 drivers::PixelFormat::rgb8, drivers::PixelFormat::bayer_rg8}) {
    if (drivers::to_string(f) == name) return f;
  }
  return std::nullopt;
}

}  // namespace

Result<void> append_tar_file(std::string& archive, std::string_view name, std::string_view data,
                             std::int64_t mtime) {
  if (name.empty() || name.size() > kName.length) {
    return fail(std::string(name), "a tar member's name must have 1 to 100 bytes (ustar)");
  }
  // 11 octal digits: below 8 GiB.
  if (data.size() >= (std::uint64_t{1} << 33)) {
    return fail(std::string(name), "a ustar member must be smaller than 8 GiB");
  }
  std::array<char, kBlock> block{};
  put_text(block, kName, name);
  put_octal(block, kMode, 0644);
  put_octal(block, kUid, 0);
  put_octal(block, kGid, 0);
  put_octal(block, kSize, data.size());
  put_octal(block, kMtime, static_cast<std::uint64_t>(std::max<std::int64_t>(mtime, 0)));
  block[kTypeflag.offset] = '0';  // a regular file
  put_text(block, kMagic, std::string_view("ustar\0", 6));
  put_text(block, kVersion, "00");
  put_text(block, kUname, "omnicap");
  put_text(block, kGname, "omnicap");
  const std::uint64_t sum = checksum(std::string_view(block.data(), block.size()));
  const std::string digits = fmt::format("{:06o}", sum);
  std::memcpy(block.data() + kChksum.offset, digits.data(), 6);
  block[kChksum.offset + 6] = '\0';
  block[kChksum.offset + 7] = ' ';
  archive.append(block.data(), block.size());
  archive.append(data);
  archive.append((kBlock - data.size() % kBlock) % kBlock, '\0');
  return {};
}

void end_tar(std::string& archive) {
  archive.append(2 * kBlock, '\0');
}

Result<std::vector<TarMember>> read_tar(std::string_view archive, const std::string& where) {
  std::vector<TarMember> members;
  std::size_t at = 0;
  while (true) {
    if (at + kBlock > archive.size()) {
      return fail(where, fmt::format("the archive ends at byte {} without its end-of-archive "
                                     "blocks (truncated)",
                                     archive.size()));
    }
    const std::string_view block = archive.substr(at, kBlock);
    if (std::all_of(block.begin(), block.end(), [](char c) { return c == '\0'; })) break;
    const std::string name = [&] {
      const std::string_view prefix = field(block, kPrefix);
      const std::string_view n = field(block, kName);
      return prefix.empty() ? std::string(n) : std::string(prefix) + "/" + std::string(n);
    }();
    const std::string member = fmt::format("{}: tar member '{}' at byte {}", where, name, at);
    if (field(block, kMagic).substr(0, 5) != "ustar") {
      return fail(member, "not a ustar header (its magic is not 'ustar')");
    }
    const auto stored = octal(block, kChksum);
    if (!stored || (*stored != checksum(block) &&
                    static_cast<std::int64_t>(*stored) != signed_checksum(block))) {
      return fail(member, "the header's checksum is wrong");
    }
    const auto size = octal(block, kSize);
    if (!size) return fail(member, "the size field is not an octal number");
    at += kBlock;
    if (*size > archive.size() - at) {
      return fail(member, fmt::format("{} bytes of data, {} left in the archive (truncated)", *size,
                                      archive.size() - at));
    }
    const char type = block[kTypeflag.offset];
    if (type == '0' || type == '\0') members.push_back({name, archive.substr(at, *size)});
    at += (*size + kBlock - 1) / kBlock * kBlock;
  }
  return members;
}

Result<std::string> write_set_archive(const SetArchive& set) {
  nlohmann::ordered_json cameras = nlohmann::ordered_json::array();
  std::vector<std::vector<unsigned char>> pngs;
  for (const SetArchiveFrame& f : set.frames) {
    if (!valid_camera_file_name(f.camera)) {
      return fail(fmt::format("camera '{}'", f.camera.substr(0, 200)),
                  "not usable as a file name ([A-Za-z0-9_-], at most 96 characters)");
    }
    if (f.image.empty()) return fail(f.camera, "no frame");
    if (f.image.type() != cv_type_of(f.pixel_format)) {
      return fail(f.camera, fmt::format("a {} frame held as OpenCV type {}",
                                        drivers::to_string(f.pixel_format), f.image.type()));
    }
    std::vector<unsigned char> png;
    if (!cv::imencode(".png", f.image, png)) return fail(f.camera, "cannot encode the PNG");
    pngs.push_back(std::move(png));
    cameras.push_back(
        {{"id", f.camera},
         {"file", f.camera + ".png"},
         {"width", f.image.cols},
         {"height", f.image.rows},
         {"pixel_format", std::string(drivers::to_string(f.pixel_format))},
         {"bits", bits_of(f.pixel_format)},
         {"frame_id", f.frame_id},
         {"trigger_sequence", f.trigger_sequence ? nlohmann::ordered_json(*f.trigger_sequence)
                                                 : nlohmann::ordered_json(nullptr)},
         {"device_timestamp_ns", f.device_timestamp_ns},
         {"host_timestamp_ns", f.host_timestamp_ns},
         {"rig_time_ns", f.rig_time_ns}});
  }
  const nlohmann::ordered_json meta = {
      {"format", "omnicap.set"},        {"version", 1},           {"rig", set.rig},
      {"sequence", set.sequence},       {"time_ns", set.time_ns}, {"skew_ns", set.skew_ns},
      {"unix_time_s", set.unix_time_s}, {"cameras", cameras}};
  std::string out;
  std::size_t bytes = 4 * kBlock;
  for (const auto& p : pngs) bytes += p.size() + 2 * kBlock;
  out.reserve(bytes);
  if (auto ok = append_tar_file(out, "set.json", meta.dump(2) + "\n", set.unix_time_s); !ok) {
    return tl::unexpected(ok.error());
  }
  for (std::size_t i = 0; i < pngs.size(); ++i) {
    const std::string_view data(reinterpret_cast<const char*>(pngs[i].data()), pngs[i].size());
    if (auto ok = append_tar_file(out, set.frames[i].camera + ".png", data, set.unix_time_s); !ok) {
      return tl::unexpected(ok.error());
    }
  }
  end_tar(out);
  return out;
}

Result<SetArchive> read_set_archive(std::string_view bytes, const std::string& where) {
  auto members = read_tar(bytes, where);
  if (!members) return tl::unexpected(members.error());
  std::map<std::string, std::string_view> files;
  for (const TarMember& m : *members) files[m.name] = m.data;
  const auto meta_file = files.find("set.json");
  if (meta_file == files.end()) return fail(where, "the set archive has no set.json");
  const std::string meta_where = where + ": set.json";
  const json meta = json::parse(meta_file->second, nullptr, /*allow_exceptions=*/false);
  if (!meta.is_object()) return fail(meta_where, "not a JSON object");
  if (meta.value("format", std::string()) != "omnicap.set") {
    return fail(meta_where, "\"format\" is not \"omnicap.set\"");
  }
  if (!meta.contains("version") || !meta["version"].is_number_integer() || meta["version"] != 1) {
    return fail(meta_where, fmt::format("version {}, this omnicap reads version 1",
                                        meta.contains("version") ? meta["version"].dump() : "?"));
  }
  SetArchive set;
  try {
    set.rig = meta.value("rig", std::string());
    set.sequence = meta.at("sequence").get<std::uint64_t>();
    set.time_ns = meta.value("time_ns", std::int64_t{0});
    set.skew_ns = meta.value("skew_ns", std::int64_t{0});
    set.unix_time_s = meta.value("unix_time_s", std::int64_t{0});
    for (const json& c : meta.at("cameras")) {
      SetArchiveFrame f;
      f.camera = c.at("id").get<std::string>();
      const std::string format = c.at("pixel_format").get<std::string>();
      const auto pf = pixel_format_named(format);
      if (!pf) {
        return fail(meta_where,
                    fmt::format("camera {}: unknown pixel_format '{}'", f.camera, format));
      }
      f.pixel_format = *pf;
      f.frame_id = c.value("frame_id", std::uint64_t{0});
      if (c.contains("trigger_sequence") && c["trigger_sequence"].is_number_unsigned()) {
        f.trigger_sequence = c["trigger_sequence"].get<std::uint64_t>();
      }
      f.device_timestamp_ns = c.value("device_timestamp_ns", std::int64_t{0});
      f.host_timestamp_ns = c.value("host_timestamp_ns", std::int64_t{0});
      f.rig_time_ns = c.value("rig_time_ns", std::int64_t{0});
      const int width = c.at("width").get<int>();
      const int height = c.at("height").get<int>();
      const std::string file = c.value("file", f.camera + ".png");
      const auto png = files.find(file);
      if (png == files.end()) {
        return fail(where, fmt::format("camera {}: the set archive has no {}", f.camera, file));
      }
      const cv::Mat encoded(1, static_cast<int>(png->second.size()), CV_8UC1,
                            const_cast<char*>(png->second.data()));  // NOLINT: read only
      f.image = cv::imdecode(encoded, cv::IMREAD_UNCHANGED);
      if (f.image.empty()) {
        return fail(where + ": " + file, "not a PNG that can be decoded");
      }
      if (f.image.cols != width || f.image.rows != height) {
        return fail(where + ": " + file, fmt::format("{}x{} pixels, set.json says {}x{}",
                                                     f.image.cols, f.image.rows, width, height));
      }
      if (f.image.type() != cv_type_of(f.pixel_format)) {
        return fail(where + ": " + file,
                    fmt::format("OpenCV type {} for a {} frame", f.image.type(), format));
      }
      set.frames.push_back(std::move(f));
    }
  } catch (const json::exception& e) {
    return fail(meta_where, std::string("a field is missing or of the wrong type: ") + e.what());
  }
  return set;
}

cv::Mat set_frame_image(const SetArchiveFrame& frame) {
  if (frame.pixel_format == drivers::PixelFormat::bayer_rg8) {
    cv::Mat bgr;
    // As export.cpp: COLOR_BayerRGGB2BGR (OpenCV's alias of BayerBG2BGR) is the one for R at
    // (0, 0), PFNC's BayerRG8; _EA: edge-aware.
    cv::cvtColor(frame.image, bgr, cv::COLOR_BayerRGGB2BGR_EA);
    return bgr;
  }
  return frame.image;
}

}  // namespace omnicap::record
