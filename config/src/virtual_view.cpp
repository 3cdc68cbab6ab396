// PATH.csv and VIEW.yaml of `omnicap ibr` (virtual_view.h, docs/ibr-format.md).

#include "omnicap/config/virtual_view.h"

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <string>
#include <utility>
#include <vector>

#include <fmt/format.h>

#include "config_file.h"
#include "omnicap/core/ring_camera.h"
#include "yaml_reader.h"

namespace omnicap::config {
namespace {

using detail::Field;
using detail::Fields;
using detail::Names;
using detail::Reader;

constexpr std::array<std::string_view, 5> kPathColumns = {"file", "tx", "tz", "phi_deg", "f_px"};

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r'))
    s.remove_suffix(1);
  return s;
}

std::vector<std::string_view> split(std::string_view line) {
  std::vector<std::string_view> out;
  std::size_t start = 0;
  for (std::size_t i = 0; i <= line.size(); ++i) {
    if (i == line.size() || line[i] == ',') {
      out.push_back(trim(line.substr(start, i - start)));
      start = i + 1;
    }
  }
  return out;
}

std::optional<double> to_number(std::string_view text) {
  double v = 0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (ec != std::errc() || end != text.data() + text.size() || text.empty()) return std::nullopt;
  return v;
}

const Names kViewFields = {"tx",    "tz",     "phi_deg",       "f_px",
                           "width", "height", "focal_surface", "proxy"};
const Names kSurfaceFields = {"depth_m", "polyline"};

class ViewReader {
 public:
  explicit ViewReader(std::string_view source) : reader_(source) {}

  Result<VirtualViewSpec> read(std::string_view text) {
    Field doc;
    OMNICAP_TRY(doc, reader_.document(text, "view file", kViewFields));
    Fields top;
    OMNICAP_TRY(top, reader_.map(doc, kViewFields));
    VirtualViewSpec v;
    double phi_deg = 0;
    for (auto [name, out] : {std::pair{"tx", &v.camera.pose.tx}, std::pair{"tz", &v.camera.pose.tz},
                             std::pair{"phi_deg", &phi_deg}, std::pair{"f_px", &v.camera.f}}) {
      const Field* f = nullptr;
      OMNICAP_TRY(f, reader_.required(top, name));
      OMNICAP_TRY(*out, reader_.number(*f));
      if (!std::isfinite(*out)) return reader_.error(f->pos, f->path, "must be a finite number");
    }
    v.camera.pose.phi = deg_to_rad(phi_deg);
    const Field* f_px = top.find("f_px");
    if (!(v.camera.f > 0)) return reader_.error(f_px->pos, f_px->path, "must be > 0");
    for (auto [name, out] : {std::pair{"width", &v.width}, std::pair{"height", &v.height}}) {
      const Field* f = nullptr;
      OMNICAP_TRY(f, reader_.required(top, name));
      long long n = 0;
      OMNICAP_TRY(n, reader_.integer(*f, 1, 16384));
      *out = static_cast<int>(n);
    }
    const Field* focal = nullptr;
    OMNICAP_TRY(focal, reader_.required(top, "focal_surface"));
    OMNICAP_TRY(v.focal_surface, surface(*focal, v));
    if (const Field* proxy = top.find("proxy")) {
      OMNICAP_TRY(v.proxy, surface(*proxy, v));
    } else {
      v.proxy = v.focal_surface;
    }
    return v;
  }

 private:
  Result<SurfaceSpec> surface(const Field& f, const VirtualViewSpec& view) {
    Fields fields;
    OMNICAP_TRY(fields, reader_.map(f, kSurfaceFields, "a surface"));
    const Field* depth = fields.find("depth_m");
    const Field* line = fields.find("polyline");
    if ((depth == nullptr) == (line == nullptr)) {
      return reader_.error(fields.pos, fields.path,
                           "needs exactly one of depth_m (a plane facing the view) or polyline");
    }
    SurfaceSpec s;
    if (depth != nullptr) {
      double d = 0;
      OMNICAP_TRY(d, reader_.number(*depth));
      if (!(d > 0) || !std::isfinite(d)) {
        return reader_.error(depth->pos, depth->path, "must be a finite distance > 0");
      }
      s.depth_m = d;
      // Wide enough for the view's outermost column, with room to spare.
      const double half_width = 0.5 * view.width + 1;
      const double half_extent = 2 * d * half_width / view.camera.f + 1;
      auto plane = facing_plane(view.camera.pose, d, half_extent);
      if (!plane) return reader_.error(depth->pos, depth->path, plane.error().reason);
      s.polyline = std::move(*plane);
      return s;
    }
    std::vector<Field> points;
    OMNICAP_TRY(points, reader_.sequence(*line, "points [x, z]"));
    if (points.size() < 2) {
      return reader_.error(line->pos, line->path,
                           fmt::format("needs at least 2 points [x, z], got {}", points.size()));
    }
    for (const Field& p : points) {
      std::vector<double> xz;
      OMNICAP_TRY(xz, reader_.numbers(p, 2, "[x, z]"));
      if (!std::isfinite(xz[0]) || !std::isfinite(xz[1])) {
        return reader_.error(p.pos, p.path, "must be finite");
      }
      s.polyline.emplace_back(xz[0], xz[1]);
    }
    return s;
  }

  Reader reader_;
};

}  // namespace

Result<std::vector<PathFrame>> parse_camera_path(std::string_view text, std::string_view source) {
  std::vector<PathFrame> frames;
  std::array<int, kPathColumns.size()> index{};
  index.fill(-1);
  std::size_t columns = 0;
  bool header = false;
  int line_number = 0;
  auto at = [&](std::string_view column) {
    return column.empty() ? fmt::format("{}:{}", source, line_number)
                          : fmt::format("{}:{}: {}", source, line_number, column);
  };
  while (!text.empty()) {
    const std::size_t end = text.find('\n');
    const std::string_view line = trim(text.substr(0, end));
    text = end == std::string_view::npos ? std::string_view{} : text.substr(end + 1);
    ++line_number;
    if (line.empty()) continue;
    const std::vector<std::string_view> fields = split(line);
    if (!header) {
      header = true;
      columns = fields.size();
      for (std::size_t i = 0; i < fields.size(); ++i) {
        const auto* known = std::find(kPathColumns.begin(), kPathColumns.end(), fields[i]);
        if (known == kPathColumns.end()) {
          return fail(at(""), fmt::format("unknown column '{}' in the header; expected file, tx, "
                                          "tz, phi_deg, f_px",
                                          fields[i]));
        }
        auto& slot = index[static_cast<std::size_t>(known - kPathColumns.begin())];
        if (slot >= 0)
          return fail(at(""), fmt::format("column '{}' twice in the header", fields[i]));
        slot = static_cast<int>(i);
      }
      for (std::size_t c = 0; c < kPathColumns.size(); ++c) {
        if (index[c] < 0) {
          return fail(at(""), fmt::format("the header has no column '{}' (it needs file, tx, tz, "
                                          "phi_deg, f_px)",
                                          kPathColumns[c]));
        }
      }
      continue;
    }
    if (fields.size() != columns) {
      return fail(at(""), fmt::format("{} fields, the header has {}", fields.size(), columns));
    }
    PathFrame frame;
    frame.line = line_number;
    frame.file = std::string(fields[static_cast<std::size_t>(index[0])]);
    if (frame.file.empty()) return fail(at("file"), "empty");
    std::array<double, 4> values{};
    for (std::size_t c = 1; c < kPathColumns.size(); ++c) {
      const std::string_view cell = fields[static_cast<std::size_t>(index[c])];
      const auto v = to_number(cell);
      if (!v || !std::isfinite(*v)) {
        return fail(at(kPathColumns[c]), fmt::format("'{}' is not a finite number", cell));
      }
      values[c - 1] = *v;
    }
    if (!(values[3] > 0)) {
      return fail(at("f_px"), fmt::format("must be > 0, got {}", values[3]));
    }
    frame.camera = {{values[0], values[1], deg_to_rad(values[2])}, values[3]};
    frames.push_back(std::move(frame));
  }
  if (!header)
    return fail(std::string(source), "empty: expected the header file,tx,tz,phi_deg,f_px");
  if (frames.size() < 2) {
    return fail(std::string(source),
                fmt::format("has {} frame(s); a camera path needs at least 2", frames.size()));
  }
  return frames;
}

Result<std::vector<PathFrame>> load_camera_path(const std::filesystem::path& path) {
  std::string text;
  OMNICAP_TRY(text, detail::read_config_file(path, "camera path file"));
  return parse_camera_path(text, path.string());
}

Result<VirtualViewSpec> parse_virtual_view(std::string_view yaml_text, std::string_view source) {
  return ViewReader(source).read(yaml_text);
}

Result<VirtualViewSpec> load_virtual_view(const std::filesystem::path& path) {
  std::string text;
  OMNICAP_TRY(text, detail::read_config_file(path, "view file"));
  return parse_virtual_view(text, path.string());
}

}  // namespace omnicap::config
