// The value checks shared by parse_rig and validate_rig.

#include <algorithm>
#include <array>
#include <cmath>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <Eigen/Dense>

#include "rig_internal.h"

namespace omnicap::config::detail {
namespace {

class Checker : public LocatedChecker {
 public:
  using LocatedChecker::LocatedChecker;

  [[nodiscard]] Result<void> intrinsics(const Intrinsics& k, const std::string& prefix) const {
    for (const auto& [name, side] : {std::pair{"width", k.width}, std::pair{"height", k.height}}) {
      if (side < 1 || side > kMaxImageSide) {
        return error(prefix + "." + name, fmt::format("{} must be in [1, {}] pixels, got {}", name,
                                                      kMaxImageSide, side));
      }
    }
    for (const auto& [name, f] : {std::pair{"fx", k.fx}, std::pair{"fy", k.fy}}) {
      if (auto r = finite(prefix + "." + name, f); !r) return r;
      if (!(f > 0 && f < kMaxFocalPx)) {
        return error(prefix + "." + name, fmt::format("{} must be > 0 and < {} pixels, got {}",
                                                      name, kMaxFocalPxText, f));
      }
    }
    const struct {
      const char* name;
      double value;
      int side;
    } centre[] = {{"cx", k.cx, k.width}, {"cy", k.cy, k.height}};
    for (const auto& c : centre) {
      if (auto r = finite(prefix + "." + c.name, c.value); !r) return r;
      const double hi = c.side - 0.5;
      if (!(c.value >= -0.5 && c.value <= hi)) {
        return error(
            prefix + "." + c.name,
            fmt::format("principal point outside the image: {} must be in [-0.5, {}], got {}",
                        c.name, hi, c.value));
      }
    }
    return {};
  }

  [[nodiscard]] Result<void> camera(const CameraSpec& c, const std::string& p) const {
    if (c.id.empty()) return error(p + ".id", "empty id; use [A-Za-z0-9_-]+");
    for (const char ch : c.id) {
      const auto u = static_cast<unsigned char>(ch);
      if (!(std::isalnum(u) || ch == '_' || ch == '-') || u >= 0x80) {
        return error(p + ".id", fmt::format("malformed id '{}': use only [A-Za-z0-9_-]", c.id));
      }
    }
    if (c.id.size() > kMaxIdLength) {
      return error(p + ".id", fmt::format("id longer than {} characters", kMaxIdLength));
    }
    if (auto r = finite(p + ".alpha_deg", c.alpha_deg); !r) return r;
    if (!(c.alpha_deg >= 0 && c.alpha_deg < 360)) {
      return error(p + ".alpha_deg", fmt::format("must be in [0, 360), got {}", c.alpha_deg));
    }
    if (to_string(c.source.driver) == "?") {
      return error(p + ".source.driver",
                   fmt::format("unknown driver (value {}); expected one of sim, aravis, v4l2",
                               static_cast<int>(c.source.driver)));
    }
    if (!c.source.features.empty() && c.source.driver != Driver::aravis) {
      return error(p + ".source.features",
                   fmt::format("only aravis cameras take GenICam features; this one's driver is "
                               "{}",
                               to_string(c.source.driver)));
    }
    for (const auto& [name, value] : c.source.features) {
      // GenICam names (SFNC): a letter, then letters, digits and underscores.
      const bool ok = !name.empty() && std::isalpha(static_cast<unsigned char>(name[0])) &&
                      std::all_of(name.begin(), name.end(), [](char ch) {
                        const auto u = static_cast<unsigned char>(ch);
                        return u < 0x80 && (std::isalnum(u) || ch == '_');
                      });
      if (!ok) {
        return error(
            p + ".source.features." + name,
            fmt::format("'{}' is not a GenICam feature name ([A-Za-z][A-Za-z0-9_]*)", name));
      }
      if (value.empty()) {
        return error(p + ".source.features." + name, "needs a value");
      }
    }
    if (auto r = intrinsics(c.intrinsics, p + ".intrinsics"); !r) return r;
    const bool fisheye = c.distortion.is_fisheye();
    if (c.distortion.model != LensModel::pinhole && !fisheye) {
      return error(p + ".distortion", "unknown lens model (neither pinhole nor fisheye)");
    }
    // A rig built in code can set both; the file cannot say it, so neither may the rig.
    if (fisheye && c.distortion.as_array() != std::array<double, 5>{}) {
      return error(p + ".fisheye",
                   "a fisheye lens with OpenCV's k1 k2 p1 p2 k3 set as well: a camera has "
                   "`distortion` or `fisheye`, not both");
    }
    const auto pinhole = c.distortion.as_array();
    const std::vector<double> coefficients =
        fisheye ? std::vector<double>(c.distortion.fisheye.begin(), c.distortion.fisheye.end())
                : std::vector<double>(pinhole.begin(), pinhole.end());
    for (std::size_t k = 0; k < coefficients.size(); ++k) {
      const std::string path = fmt::format("{}.{}[{}]", p, fisheye ? "fisheye" : "distortion", k);
      if (auto r = finite(path, coefficients[k]); !r) return r;
      if (std::abs(coefficients[k]) > kMaxDistortionCoefficient) {
        return error(path, fmt::format("absurd distortion coefficient {} (|k| <= {:g})",
                                       coefficients[k], kMaxDistortionCoefficient));
      }
    }
    if (c.pose) return pose(*c.pose, p + ".pose");
    return {};
  }

  [[nodiscard]] Result<void> pose(const CamFromWorld& pose, const std::string& p) const {
    const Eigen::Matrix3d& R = pose.rotation;
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) {
        if (auto r = finite(fmt::format("{}.R[{}][{}]", p, i, j), R(i, j)); !r) return r;
      }
    }
    const double orthogonality = (R.transpose() * R - Eigen::Matrix3d::Identity()).norm();
    const double det = R.determinant();
    if (orthogonality > kRotationTolerance) {
      return error(p + ".R", fmt::format("not a rotation (det = {:.2f}, |R^T R - I| = {:.1e})", det,
                                         orthogonality));
    }
    if (!(std::abs(det - 1.0) <= kRotationTolerance)) {
      return error(p + ".R", fmt::format("not a rotation (det = {:.2f})", det));
    }
    for (int i = 0; i < 3; ++i) {
      if (auto r = finite(fmt::format("{}.t[{}]", p, i), pose.translation(i)); !r) return r;
    }
    if (const double norm = pose.translation.norm(); norm > kMaxTranslationM) {
      return error(p + ".t", fmt::format("absurd translation |t| = {} m (at most {:g} m)", norm,
                                         kMaxTranslationM));
    }
    return {};
  }
};

}  // namespace

std::optional<std::string> name_problem(std::string_view name, std::string_view what) {
  if (name.empty()) return fmt::format("empty {} name", what);
  for (const char ch : name) {
    if (static_cast<unsigned char>(ch) < 0x20 || ch == 0x7f)
      return fmt::format("the {} name holds a control character", what);
  }
  return std::nullopt;
}

Result<void> check_rig(const Rig& rig, const Locations& locations, std::string_view source) {
  const Checker check(locations, source);

  if (auto why = name_problem(rig.name, "rig")) return check.error("rig.name", std::move(*why));
  if (auto r = check.finite("rig.radius_m", rig.radius_m); !r) return r;
  if (!(rig.radius_m > 0)) {
    return check.error("rig.radius_m", fmt::format("must be positive, got {}", rig.radius_m));
  }
  if (rig.radius_m > kMaxRadiusM) {
    return check.error("rig.radius_m", fmt::format("absurd ring radius {} m (at most {:g} m)",
                                                   rig.radius_m, kMaxRadiusM));
  }
  if (rig.ideal_given) {
    if (auto r = check.intrinsics(rig.ideal, "rig.ideal"); !r) return r;
  }

  if (rig.cameras.empty()) return check.error("cameras", "no cameras; a rig needs at least one");
  std::unordered_map<std::string_view, std::size_t> first_with_id;
  for (std::size_t i = 0; i < rig.cameras.size(); ++i) {
    const CameraSpec& c = rig.cameras[i];
    const std::string p = fmt::format("cameras[{}]", i);
    if (auto r = check.camera(c, p); !r) return r;
    if (const auto [it, inserted] = first_with_id.emplace(c.id, i); !inserted) {
      return check.error(p + ".id",
                         fmt::format("duplicate id '{}' (also cameras[{}].id)", c.id, it->second));
    }
    if (i > 0 && !(c.alpha_deg > rig.cameras[i - 1].alpha_deg)) {
      return check.error(
          p + ".alpha_deg",
          fmt::format("{} is not greater than cameras[{}].alpha_deg = {}: alpha_deg must be "
                      "strictly increasing (ring order)",
                      c.alpha_deg, i - 1, rig.cameras[i - 1].alpha_deg));
    }
  }

  if (!rig.ideal_given) {
    const Intrinsics& first = rig.cameras.front().intrinsics;
    for (std::size_t i = 1; i < rig.cameras.size(); ++i) {
      const Intrinsics& k = rig.cameras[i].intrinsics;
      if (k.width != first.width || k.height != first.height) {
        return check.error(
            fmt::format("cameras[{}].intrinsics", i),
            fmt::format("size {}x{} differs from cameras[0] ({}x{}); give rig.ideal when the "
                        "cameras differ in size",
                        k.width, k.height, first.width, first.height));
      }
    }
    if (auto r = check.intrinsics(rig.ideal, "rig.ideal"); !r) return r;
  }
  return {};
}

}  // namespace omnicap::config::detail
