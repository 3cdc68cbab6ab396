// parse_rig: the rig file's YAML structure (fields, types, shapes), then check_rig for values.
// The generic reading (fields, scalars, locations) is yaml_reader.h's; this file knows the rig's
// fields and builds the Rig.

#include <string>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include "omnicap/config/rig.h"
#include "rig_internal.h"
#include "yaml_reader.h"

namespace omnicap::config {
namespace {

using detail::describe;
using detail::Field;
using detail::Fields;
using detail::Names;

// The fields each map of the format may hold (shared/spec/interfaces.md, "Rig file (YAML)").
const Names kTopFields = {"rig", "cameras"};
const Names kRigFields = {"name", "radius_m", "ideal"};
const Names kCameraFields = {"id",         "alpha_deg", "source", "intrinsics",
                             "distortion", "fisheye",   "pose"};
const Names kSourceFields = {"driver", "device", "features"};
const Names kIntrinsicsFields = {"width", "height", "fx", "fy", "cx", "cy"};
const Names kPoseFields = {"R", "t"};

class RigReader : public detail::Reader {
 public:
  using Reader::Reader;

  [[nodiscard]] Result<Intrinsics> intrinsics(const Field& field) {
    Fields fields;
    OMNICAP_TRY(fields, map(field, kIntrinsicsFields));
    Intrinsics k;
    for (const auto& [name, target] :
         {std::pair{"width", &k.width}, std::pair{"height", &k.height}}) {
      const Field* f = nullptr;
      OMNICAP_TRY(f, required(fields, name));
      OMNICAP_TRY(*target, any_int(*f));
    }
    for (const auto& [name, target] : {std::pair{"fx", &k.fx}, std::pair{"fy", &k.fy},
                                       std::pair{"cx", &k.cx}, std::pair{"cy", &k.cy}}) {
      const Field* f = nullptr;
      OMNICAP_TRY(f, required(fields, name));
      OMNICAP_TRY(*target, number(*f));
    }
    return k;
  }

  [[nodiscard]] Result<CamFromWorld> pose(const Field& field) {
    Fields fields;
    OMNICAP_TRY(fields, map(field, kPoseFields));
    const Field* r_field = nullptr;
    OMNICAP_TRY(r_field, required(fields, "R"));
    const Field& rf = *r_field;
    constexpr std::string_view kMatrixShape = "[[r11, r12, r13], [r21, r22, r23], [r31, r32, r33]]";
    if (!rf.value.IsSequence()) {
      return error(
          rf.pos, rf.path,
          fmt::format("expected a 3x3 matrix {}, got {}", kMatrixShape, describe(rf.value)));
    }
    if (rf.value.size() != 3) {
      return error(rf.pos, rf.path,
                   fmt::format("not 3x3: {} rows; expected {}", rf.value.size(), kMatrixShape));
    }
    CamFromWorld pose;
    for (std::size_t i = 0; i < 3; ++i) {
      const YAML::Node row = rf.value[i];
      if (!row.IsSequence() || row.size() != 3) {
        return error(
            rf.pos, rf.path,
            fmt::format("not 3x3: row {} is {}; expected {}", i,
                        row.IsSequence() ? fmt::format("{} numbers", row.size()) : describe(row),
                        kMatrixShape));
      }
      std::vector<double> values;
      OMNICAP_TRY(values, numbers(element(rf, i), 3, ""));
      for (std::size_t j = 0; j < 3; ++j) {
        pose.rotation(static_cast<int>(i), static_cast<int>(j)) = values[j];
      }
    }
    const Field* t_field = nullptr;
    OMNICAP_TRY(t_field, required(fields, "t"));
    std::vector<double> t;
    OMNICAP_TRY(t, numbers(*t_field, 3, "[tx, ty, tz]"));
    pose.translation = Eigen::Vector3d(t[0], t[1], t[2]);
    return pose;
  }

  [[nodiscard]] Result<CameraSpec> camera(const Field& field) {
    Fields fields;
    OMNICAP_TRY(fields, map(field, kCameraFields));
    CameraSpec c;

    const Field* id = nullptr;
    OMNICAP_TRY(id, required(fields, "id"));
    OMNICAP_TRY(c.id, scalar_text(*id));

    const Field* alpha = nullptr;
    OMNICAP_TRY(alpha, required(fields, "alpha_deg"));
    OMNICAP_TRY(c.alpha_deg, number(*alpha));

    const Field* source = nullptr;
    OMNICAP_TRY(source, required(fields, "source"));
    Fields source_fields;
    OMNICAP_TRY(source_fields, map(*source, kSourceFields));
    const Field* driver = nullptr;
    OMNICAP_TRY(driver, required(source_fields, "driver"));
    std::string driver_name;
    OMNICAP_TRY(driver_name, scalar_text(*driver));
    auto driver_value = parse_driver(driver_name);
    if (!driver_value) return error(driver->pos, driver->path, driver_value.error().reason);
    c.source.driver = *driver_value;
    if (const Field* device = source_fields.find("device")) {
      OMNICAP_TRY(c.source.device, string(*device));
    }
    if (const Field* features = source_fields.find("features")) {
      std::vector<std::pair<std::string, Field>> entries;
      OMNICAP_TRY(entries, named_values(*features, "GenICam features (NAME: VALUE)"));
      for (const auto& [name, value] : entries) {
        std::string text;
        OMNICAP_TRY(text, scalar_text(value));
        c.source.features.emplace_back(name, std::move(text));
      }
    }

    const Field* intrinsics_field = nullptr;
    OMNICAP_TRY(intrinsics_field, required(fields, "intrinsics"));
    OMNICAP_TRY(c.intrinsics, intrinsics(*intrinsics_field));

    const Field* fisheye = fields.find("fisheye");
    if (const Field* d = fields.find("distortion")) {
      if (fisheye) {
        return error(fisheye->pos, fisheye->path,
                     "a camera has `distortion` (OpenCV's k1 k2 p1 p2 k3 model) or `fisheye` "
                     "(OpenCV's fisheye model k1 k2 k3 k4), not both");
      }
      std::vector<double> v;
      OMNICAP_TRY(v, numbers(*d, 5, "[k1, k2, p1, p2, k3]"));
      c.distortion = Distortion{v[0], v[1], v[2], v[3], v[4]};
      c.distortion_given = true;
    }
    if (fisheye) {
      std::vector<double> v;
      OMNICAP_TRY(v, numbers(*fisheye, 4, "[k1, k2, k3, k4]"));
      c.distortion = Distortion::fisheye_lens({v[0], v[1], v[2], v[3]});
      c.distortion_given = true;
    }

    if (const Field* p = fields.find("pose")) OMNICAP_TRY(c.pose, pose(*p));
    return c;
  }

  [[nodiscard]] Result<Rig> rig(const Field& root) {
    Fields top;
    OMNICAP_TRY(top, map(root, kTopFields));
    Rig rig;

    const Field* rig_field = nullptr;
    OMNICAP_TRY(rig_field, required(top, "rig"));
    Fields rig_fields;
    OMNICAP_TRY(rig_fields, map(*rig_field, kRigFields));
    const Field* name = nullptr;
    OMNICAP_TRY(name, required(rig_fields, "name"));
    OMNICAP_TRY(rig.name, scalar_text(*name));
    const Field* radius = nullptr;
    OMNICAP_TRY(radius, required(rig_fields, "radius_m"));
    OMNICAP_TRY(rig.radius_m, number(*radius));
    if (const Field* ideal = rig_fields.find("ideal")) {
      OMNICAP_TRY(rig.ideal, intrinsics(*ideal));
      rig.ideal_given = true;
    }

    const Field* cameras = nullptr;
    OMNICAP_TRY(cameras, required(top, "cameras"));
    std::vector<Field> elements;
    OMNICAP_TRY(elements, sequence(*cameras, "cameras"));
    for (const Field& element : elements) {
      CameraSpec c;
      OMNICAP_TRY(c, camera(element));
      rig.cameras.push_back(std::move(c));
    }

    if (!rig.ideal_given) rig.ideal = detail::mean_intrinsics(rig.cameras);
    return rig;
  }
};

}  // namespace

Result<Rig> parse_rig(std::string_view yaml_text, std::string_view source_name) {
  RigReader reader(source_name);
  Field root;
  OMNICAP_TRY(root, reader.document(yaml_text, "rig", kTopFields));
  auto rig = reader.rig(root);
  if (!rig) return rig;
  if (auto valid = detail::check_rig(*rig, reader.locations, source_name); !valid) {
    return tl::unexpected(valid.error());
  }
  return rig;
}

}  // namespace omnicap::config
