// rig_to_yaml: the rig as block YAML with flow-style leaves, numbers in shortest round-trip form.

#include <cctype>
#include <cmath>
#include <string>

#include <fmt/format.h>

#include "omnicap/config/rig.h"
#include "rig_internal.h"

namespace omnicap::config {
namespace {

/// The shortest text that reads back as the same double, always with a '.' in the mantissa so
/// that YAML 1.1 readers (PyYAML) also see a float: 0.2, 512.0, 1.0e-07, -0.0; .inf / .nan.
std::string number(double v) {
  if (std::isnan(v)) return ".nan";
  if (std::isinf(v)) return v > 0 ? ".inf" : "-.inf";
  std::string s = fmt::format("{}", v);
  if (s.find('.') == std::string::npos) {
    const std::size_t e = s.find_first_of("eE");
    s.insert(e == std::string::npos ? s.size() : e, ".0");
  }
  return s;
}

bool plain_safe(std::string_view s) {
  if (s.empty()) return false;
  const auto first = static_cast<unsigned char>(s.front());
  if (!(std::isalnum(first) || first == '_' || first == '/')) return false;
  for (const char ch : s) {
    const auto u = static_cast<unsigned char>(ch);
    if (!(std::isalnum(u) || ch == '_' || ch == '-' || ch == '.' || ch == '/') || u >= 0x80) {
      return false;
    }
  }
  return !detail::plain_scalar_is_not_string(s);
}

/// A string scalar: plain where that reads back as the same string, else double-quoted.
std::string text(std::string_view s) {
  if (plain_safe(s)) return std::string(s);
  std::string out = "\"";
  for (const char ch : s) {
    const auto u = static_cast<unsigned char>(ch);
    switch (ch) {
      case '"':
        out += "\\\"";
        break;
      case '\\':
        out += "\\\\";
        break;
      case '\n':
        out += "\\n";
        break;
      case '\t':
        out += "\\t";
        break;
      case '\r':
        out += "\\r";
        break;
      default:
        if (u < 0x20 || u == 0x7f) {
          out += fmt::format("\\x{:02x}", u);
        } else {
          out += ch;
        }
    }
  }
  out += '"';
  return out;
}

std::string intrinsics(const Intrinsics& k) {
  return fmt::format("{{ width: {}, height: {}, fx: {}, fy: {}, cx: {}, cy: {} }}", k.width,
                     k.height, number(k.fx), number(k.fy), number(k.cx), number(k.cy));
}

}  // namespace

std::string rig_to_yaml(const Rig& rig) {
  std::string out;
  out += "# omnicap rig file (format: shared/spec/interfaces.md, \"Rig file (YAML)\")\n";
  out += "rig:\n";
  out += fmt::format("  name: {}\n", text(rig.name));
  out += fmt::format("  radius_m: {}\n", number(rig.radius_m));
  if (rig.ideal_given || rig.ideal != detail::mean_intrinsics(rig.cameras)) {
    out += fmt::format("  ideal: {}\n", intrinsics(rig.ideal));
  }
  out += rig.cameras.empty() ? "cameras: []\n" : "cameras:\n";
  for (const CameraSpec& c : rig.cameras) {
    out += fmt::format("  - id: {}\n", text(c.id));
    out += fmt::format("    alpha_deg: {}\n", number(c.alpha_deg));
    std::string features;
    for (const auto& [name, value] : c.source.features) {
      features += fmt::format("{}{}: {}", features.empty() ? "" : ", ", text(name), text(value));
    }
    out += fmt::format("    source: {{ driver: {}, device: {}{} }}\n",
                       text(to_string(c.source.driver)),
                       c.source.device.empty() ? std::string("\"\"") : text(c.source.device),
                       features.empty() ? "" : ", features: { " + features + " }");
    out += fmt::format("    intrinsics: {}\n", intrinsics(c.intrinsics));
    if (c.distortion.is_fisheye()) {
      const auto& k = c.distortion.fisheye;
      out += fmt::format("    fisheye: [{}, {}, {}, {}]\n", number(k[0]), number(k[1]),
                         number(k[2]), number(k[3]));
    } else if (c.distortion_given || !c.distortion.is_identity()) {
      const Distortion& d = c.distortion;
      out += fmt::format("    distortion: [{}, {}, {}, {}, {}]\n", number(d.k1), number(d.k2),
                         number(d.p1), number(d.p2), number(d.k3));
    }
    if (c.pose) {
      const Eigen::Matrix3d& R = c.pose->rotation;
      const Eigen::Vector3d& t = c.pose->translation;
      out += "    pose:\n";
      out += "      R: [";
      for (int i = 0; i < 3; ++i) {
        out += fmt::format("{}[{}, {}, {}]", i == 0 ? "" : ", ", number(R(i, 0)), number(R(i, 1)),
                           number(R(i, 2)));
      }
      out += "]\n";
      out += fmt::format("      t: [{}, {}, {}]\n", number(t(0)), number(t(1)), number(t(2)));
    }
  }
  return out;
}

}  // namespace omnicap::config
