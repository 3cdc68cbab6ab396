// omnicap analyze sampling | epipolar (Huang, Wei, Klette, "Rotating Line Cameras: Epipolar
// Geometry and Spatial Sampling", Sec. 2 and 3): the spatial sampling of a symmetric panorama
// pair, with the plot of its sample distances (Fig. 3.12-3.14), and the epipolar curve of a
// panorama pair read from PAIR.yaml. The numbers come from core/ (polycentric.h,
// spatial_sampling.h); this file parses arguments and files and formats results.

#include <algorithm>
#include <charconv>
#include <cmath>
#include <initializer_list>
#include <iostream>
#include <limits>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

#include <fmt/core.h>
#include <yaml-cpp/yaml.h>
#include <nlohmann/json.hpp>

#include "cli.h"
#include "omnicap/core/polycentric.h"
#include "omnicap/core/ring_camera.h"
#include "omnicap/core/spatial_sampling.h"
#include "plot.h"

namespace omnicap::cli {
namespace {

using nlohmann::json;

std::string trim(std::string_view s) {
  const auto first = s.find_first_not_of(" \t");
  if (first == std::string_view::npos) return {};
  const auto last = s.find_last_not_of(" \t");
  return std::string(s.substr(first, last - first + 1));
}

// A whole string as a finite number, or nullopt.
std::optional<double> parse_number(std::string_view text) {
  const std::string s = trim(text);
  double value = 0;
  const char* begin = s.data();
  const char* end = s.data() + s.size();
  if (!s.empty() && *begin == '+') ++begin;
  const auto [ptr, ec] = std::from_chars(begin, end, value);
  if (ec != std::errc() || ptr != end || !std::isfinite(value)) return std::nullopt;
  return value;
}

std::optional<long long> parse_integer(std::string_view text) {
  const std::string s = trim(text);
  long long value = 0;
  const char* begin = s.data();
  const char* end = s.data() + s.size();
  if (!s.empty() && *begin == '+') ++begin;
  const auto [ptr, ec] = std::from_chars(begin, end, value);
  if (ec != std::errc() || ptr != end) return std::nullopt;
  return value;
}

std::vector<std::string> split(const std::string& text, char separator) {
  std::vector<std::string> parts;
  std::size_t start = 0;
  while (true) {
    const std::size_t at = text.find(separator, start);
    parts.push_back(text.substr(start, at == std::string::npos ? std::string::npos : at - start));
    if (at == std::string::npos) break;
    start = at + 1;
  }
  return parts;
}

// Shortest round-trip formatting for the table ("0.1", "56.27", "1.2e-05").
std::string number(double v) {
  return fmt::format("{:.6g}", v);
}

// ---------------------------------------------------------------------------------------------
// analyze sampling

struct SamplingOptions {
  int width = 0;
  int height = 0;
  double radius = 0;
  double omega_deg = 0;
  std::optional<double> focal;
  std::optional<double> pixel;
  std::string layers;  // "1,10,100", "all", or empty for a selection
  std::string unit = "m";
  std::string plot_path;
  bool json_out = false;
};

// The layers to report: the given list, every layer, or about 1, 2, 5, 10, ... and the last few.
std::vector<int> layer_selection(const std::string& text, int k_max) {
  std::vector<int> ks;
  const std::string t = trim(text);
  if (t == "all") {
    for (int k = 1; k <= k_max; ++k) ks.push_back(k);
    return ks;
  }
  if (t.empty()) {
    std::set<int> chosen;
    for (long long decade = 1; decade <= k_max; decade *= 10) {
      for (const long long m : {1, 2, 5}) {
        if (decade * m <= k_max) chosen.insert(static_cast<int>(decade * m));
      }
    }
    for (int back = 0; back <= 2; ++back) {
      if (k_max - back >= 1) chosen.insert(k_max - back);
    }
    if (chosen.empty()) chosen.insert(1);  // k_max = 0: show why layer 1 is missing
    return {chosen.begin(), chosen.end()};
  }
  for (const std::string& part : split(t, ',')) {
    const auto k = parse_integer(part);
    if (!k || *k < 0 || *k > 100'000'000)
      throw BadInput(fmt::format(
          "--layers: '{}' is not a layer index (a whole number >= 0, or 'all')", trim(part)));
    ks.push_back(static_cast<int>(*k));
  }
  return ks;
}

json layer_json(const DepthLayer& layer) {
  json j{{"k", layer.k}, {"valid", layer.valid}};
  if (!layer.valid) {
    j["reason"] = layer.reason;
    return j;
  }
  j["depth"] = layer.depth;
  j["G"] = layer.horizontal;
  if (layer.vertical) j["H"] = *layer.vertical;
  j["U"] = layer.depth_step ? json(*layer.depth_step) : json(nullptr);
  return j;
}

// The layers to plot: all of them up to 4000, else about 4000 spread evenly in log(k) and in
// log(k_max - k), so that the deep end (where the distances grow fastest) keeps its detail.
std::vector<int> plot_layers(int k_max) {
  std::set<int> ks;
  if (k_max <= 4000) {
    for (int k = 1; k <= k_max; ++k) ks.insert(k);
  } else {
    constexpr int kHalf = 2000;
    for (int i = 0; i < kHalf; ++i) {
      const double f = double(i) / (kHalf - 1);
      const int k = static_cast<int>(std::lround(std::pow(double(k_max), f)));
      ks.insert(std::clamp(k, 1, k_max));
      ks.insert(std::clamp(k_max + 1 - k, 1, k_max));
    }
  }
  return {ks.begin(), ks.end()};
}

void write_sampling_plot(const SymmetricPair& pair, const SamplingOptions& o) {
  PlotSpec spec;
  spec.title = fmt::format(
      "Huang sample distances vs depth: W = {}, R = {} {}, omega = {} deg ({})", o.width,
      number(o.radius), o.unit, number(o.omega_deg), to_string(pair.sampling_case()));
  if (const auto why = pair.no_samples_reason()) spec.title += " - no samples: " + *why;
  spec.x_label = fmt::format("depth D_k from the centre O ({})", o.unit);
  spec.y_label = fmt::format("distance to the adjacent sample ({})", o.unit);
  spec.log_x = true;
  spec.log_y = true;
  PlotSeries g{"G_k horizontal", {}, {}}, h{"H_k vertical", {}, {}}, u{"U_k depth", {}, {}};
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (const int k : plot_layers(pair.k_max())) {
    const DepthLayer layer = pair.layer(k);
    if (!layer.valid) continue;
    g.x.push_back(layer.depth);
    g.y.push_back(layer.horizontal);
    if (layer.vertical) {
      h.x.push_back(layer.depth);
      h.y.push_back(*layer.vertical);
    }
    u.x.push_back(layer.depth);
    u.y.push_back(layer.depth_step ? *layer.depth_step : nan);
  }
  spec.series.push_back(std::move(g));
  if (pair.scale()) spec.series.push_back(std::move(h));
  spec.series.push_back(std::move(u));
  write_plot(spec, o.plot_path);
}

void run_sampling(const SamplingOptions& o) {
  if (o.focal.has_value() != o.pixel.has_value())
    throw BadInput("analyze sampling: give --focal and --pixel together (in one unit), or neither");
  if (!std::isfinite(o.omega_deg) || o.omega_deg < 0 || o.omega_deg > 180)
    throw BadInput(
        fmt::format("--omega-deg: the right camera's principal angle must be in [0, 180] degrees, "
                    "got {} (for a "
                    "larger one swap the cameras: use 360 - omega)",
                    o.omega_deg));
  std::optional<SensorScale> scale;
  if (o.focal) scale = SensorScale{*o.focal, *o.pixel};
  const auto made =
      SymmetricPair::make(o.width, o.height, o.radius, deg_to_rad(o.omega_deg), scale);
  if (!made) throw BadInput(fmt::format("--{}: {}", made.error().where, made.error().reason));
  const SymmetricPair& pair = *made;
  const std::vector<int> ks = layer_selection(o.layers, pair.k_max());
  if (!o.plot_path.empty()) write_sampling_plot(pair, o);

  json out{{"case", std::string(to_string(pair.sampling_case()))},
           {"gamma_deg", 360.0 / o.width},
           {"k_max", pair.k_max()},
           {"resolution", pair.resolution()},
           {"resolution_finite", pair.finite_resolution()}};
  const auto free_radius = pair.sample_free_radius();
  out["sample_free_radius"] = free_radius ? json(*free_radius) : json(nullptr);
  if (const auto why = pair.no_samples_reason()) out["no_samples_reason"] = *why;
  out["width"] = o.width;
  out["height"] = o.height;
  out["radius"] = o.radius;
  out["omega_deg"] = o.omega_deg;
  if (scale) {
    out["focal"] = scale->focal;
    out["pixel"] = scale->pixel;
  }
  json layers = json::array();
  std::vector<DepthLayer> rows;
  for (const int k : ks) {
    rows.push_back(pair.layer(k));
    layers.push_back(layer_json(rows.back()));
  }
  out["layers"] = std::move(layers);

  if (o.json_out) {
    std::cout << out.dump() << "\n";
    return;
  }
  const std::string& u = o.unit;
  fmt::print("Spatial sampling of a symmetric panorama pair (Huang et al. Sec. 3)\n");
  fmt::print(
      "  panoramas           {} x {} px, R = {} {}, omega = {} deg (right camera; left {} deg)\n",
      o.width, o.height, number(o.radius), u, number(o.omega_deg), number(360 - o.omega_deg));
  fmt::print("  case                {}\n",
             pair.sampling_case() == SamplingCase::outward
                 ? "outward (omega <= 90 deg: no ray enters the base cylinder)"
                 : "inward (omega > 90 deg: every ray crosses the base cylinder)");
  fmt::print("  angular unit        gamma = 360 / W = {} deg\n", number(360.0 / o.width));
  fmt::print("  depth layers        k_max = {}\n", pair.k_max());
  fmt::print("  resolution          {} samples (W x H x k_max, Theorem 3.1)", pair.resolution());
  if (pair.finite_resolution() != pair.resolution())
    fmt::print("; {} where two rays meet at a single finite point", pair.finite_resolution());
  fmt::print("\n");
  if (free_radius)
    fmt::print("  sample-free radius  {} {} ({})\n", number(*free_radius), u,
               pair.sampling_case() == SamplingCase::outward
                   ? "the base cylinder"
                   : "R sin(180 - omega): the cylinder every ray touches");
  if (const auto why = pair.no_samples_reason()) fmt::print("  no samples          {}\n", *why);
  const bool with_h = scale.has_value();
  fmt::print("\n  {:>8}  {:>14}  {:>12}  {:>12}  {:>12}\n", "k", fmt::format("D_k ({})", u),
             fmt::format("G_k ({})", u), with_h ? fmt::format("H_k ({})", u) : "H_k",
             fmt::format("U_k ({})", u));
  for (const DepthLayer& layer : rows) {
    if (!layer.valid) {
      fmt::print("  {:>8}  -  {}\n", layer.k, layer.reason);
      continue;
    }
    fmt::print("  {:>8}  {:>14}  {:>12}  {:>12}  {:>12}\n", layer.k, number(layer.depth),
               number(layer.horizontal), layer.vertical ? number(*layer.vertical) : "-",
               layer.depth_step ? number(*layer.depth_step) : "-");
  }
  if (!with_h) fmt::print("  (H_k needs --focal and --pixel)\n");
  fmt::print("  (U_k is the distance to layer k + 2: '-' where that layer has no sample)\n");
  if (!o.plot_path.empty()) fmt::print("  plot written to {}\n", o.plot_path);
}

// ---------------------------------------------------------------------------------------------
// PAIR.yaml

// Reads PAIR.yaml strictly: every field known, typed and present; errors name the file, the
// line and column, the field and the reason.
class PairReader {
 public:
  explicit PairReader(std::string path) : path_(std::move(path)) {}

  [[noreturn]] void bad(const YAML::Node& at, const std::string& field,
                        const std::string& reason) const {
    std::string where = path_;
    if (at.IsDefined() && !at.Mark().is_null())
      where += fmt::format(":{}:{}", at.Mark().line + 1, at.Mark().column + 1);
    throw BadInput(fmt::format("{}: {}: {}", where, field, reason));
  }

  std::string describe(const YAML::Node& node) const {
    switch (node.Type()) {
      case YAML::NodeType::Null:
        return "an empty value";
      case YAML::NodeType::Scalar:
        return node.Tag() == "!" ? fmt::format("the string \"{}\"", node.Scalar())
                                 : fmt::format("'{}'", node.Scalar());
      case YAML::NodeType::Sequence:
        return "a sequence";
      case YAML::NodeType::Map:
        return "a map";
      case YAML::NodeType::Undefined:
        break;
    }
    return "nothing";
  }

  // Checks that node is a map holding exactly the fields `names`.
  void expect_map(const YAML::Node& node, const std::string& field,
                  std::initializer_list<std::string_view> names) const {
    std::string list;
    for (const auto n : names) list += (list.empty() ? "" : ", ") + std::string(n);
    if (!node.IsMap())
      bad(node, field, fmt::format("expected a map with {}, got {}", list, describe(node)));
    std::set<std::string> seen;
    for (const auto& entry : node) {
      const std::string key = entry.first.IsScalar() ? entry.first.Scalar() : "?";
      const std::string name = field.empty() ? key : field + "." + key;
      if (std::find(names.begin(), names.end(), key) == names.end())
        bad(entry.first, name, fmt::format("unknown field (expected {})", list));
      if (!seen.insert(key).second) bad(entry.first, name, "given twice");
    }
    for (const auto n : names) {
      if (!seen.count(std::string(n)))
        bad(node, field.empty() ? std::string(n) : field + "." + std::string(n), "missing");
    }
  }

  double number_field(const YAML::Node& node, const std::string& field) const {
    if (!node.IsScalar() || node.Tag() == "!")
      bad(node, field, fmt::format("expected a number, got {}", describe(node)));
    const auto v = parse_number(node.Scalar());
    if (!v) bad(node, field, fmt::format("expected a finite number, got {}", describe(node)));
    return *v;
  }

  int integer_field(const YAML::Node& node, const std::string& field) const {
    if (!node.IsScalar() || node.Tag() == "!")
      bad(node, field, fmt::format("expected a whole number, got {}", describe(node)));
    const auto v = parse_integer(node.Scalar());
    if (!v || *v < 1 || *v > 10'000'000)
      bad(node, field,
          fmt::format("expected a whole number of columns in [1, 10000000], got {}",
                      describe(node)));
    return static_cast<int>(*v);
  }

  Eigen::Vector3d vector_field(const YAML::Node& node, const std::string& field) const {
    if (!node.IsSequence() || node.size() != 3)
      bad(node, field,
          fmt::format("expected 3 numbers [x, y, z], got {}{}", describe(node),
                      node.IsSequence() ? fmt::format(" of {}", node.size()) : ""));
    return {number_field(node[0], field + "[0]"), number_field(node[1], field + "[1]"),
            number_field(node[2], field + "[2]")};
  }

  PolycentricPanorama panorama(const YAML::Node& node, const std::string& field) const {
    expect_map(node, field, {"R", "f", "omega_deg", "width"});
    const double r = number_field(node["R"], field + ".R");
    const double f = number_field(node["f"], field + ".f");
    const double omega = number_field(node["omega_deg"], field + ".omega_deg");
    const int width = integer_field(node["width"], field + ".width");
    const auto p = PolycentricPanorama::make(r, f, deg_to_rad(omega), width);
    if (!p) {
      const std::string& w = p.error().where;
      const std::string key = w == "omega" ? "omega_deg" : w;
      bad(node[key], field + "." + key, p.error().reason);
    }
    return *p;
  }

  PanoramicPair pair(const YAML::Node& root) const {
    expect_map(root, "", {"source", "destination", "relative"});
    const PolycentricPanorama source = panorama(root["source"], "source");
    const PolycentricPanorama destination = panorama(root["destination"], "destination");
    const YAML::Node rel = root["relative"];
    expect_map(rel, "relative", {"R", "t"});
    const YAML::Node r = rel["R"];
    if (!r.IsSequence() || r.size() != 3)
      bad(r, "relative.R", fmt::format("expected 3 rows of 3 numbers, got {}", describe(r)));
    RelativePose pose;
    for (int i = 0; i < 3; ++i) {
      const Eigen::Vector3d row = vector_field(r[i], fmt::format("relative.R[{}]", i));
      pose.rotation.row(i) = row.transpose();
    }
    pose.translation = vector_field(rel["t"], "relative.t");
    const auto made = PanoramicPair::make(source, destination, pose);
    if (!made) {
      const std::string key = made.error().where == "relative.t" ? "t" : "R";
      bad(rel[key], made.error().where, made.error().reason);
    }
    return *made;
  }

  PanoramicPair load() const {
    YAML::Node root;
    try {
      root = YAML::LoadFile(path_);
    } catch (const YAML::BadFile&) {
      throw BadInput(fmt::format("{}: cannot read the file", path_));
    } catch (const YAML::ParserException& e) {
      throw BadInput(fmt::format("{}:{}:{}: not valid YAML: {}", path_, e.mark.line + 1,
                                 e.mark.column + 1, e.msg));
    } catch (const YAML::Exception& e) {
      throw BadInput(fmt::format("{}: cannot read the file: {}", path_, e.what()));
    }
    try {
      return pair(root);
    } catch (const YAML::Exception& e) {
      throw BadInput(fmt::format("{}: {}", path_, e.what()));
    }
  }

 private:
  std::string path_;
};

// ---------------------------------------------------------------------------------------------
// analyze epipolar

struct EpipolarOptions {
  std::string pair_path;
  std::string point;
  int step = 0;  // table rows: every step-th column; 0 = about 40 rows
  bool json_out = false;
};

std::string describe_panorama(const PolycentricPanorama& p) {
  return fmt::format("R = {}, f = {} px, omega = {} deg, W = {}", number(p.off_axis()),
                     number(p.focal()), number(rad_to_deg(p.principal_angle())), p.width());
}

std::string_view kind_note(PairKind kind) {
  switch (kind) {
    case PairKind::general:
      return "general pose: Theorem 2.1";
    case PairKind::leveled:
      return "leveled: Cor. 2.1";
    case PairKind::co_axis:
      return "co-axis: Cor. 2.2";
    case PairKind::concentric:
      return "concentric: Eq. 10";
    case PairKind::symmetric:
      return "symmetric: Cor. 2.3, the curve is the row y2 = y1";
  }
  return "";
}

void run_epipolar(const EpipolarOptions& o) {
  const std::vector<std::string> parts = split(o.point, ',');
  std::optional<double> x1, y1;
  if (parts.size() == 2) {
    x1 = parse_number(parts[0]);
    y1 = parse_number(parts[1]);
  }
  if (!x1 || !y1)
    throw BadInput(
        fmt::format("--point: expected X,Y (two finite numbers: source column and row "
                    "from the principal row, in pixels), got '{}'",
                    o.point));
  const PanoramicPair pair = PairReader(o.pair_path).load();
  const auto curve = value_or_bad_input(epipolar_curve(pair, *x1, *y1));

  json points = json::array();
  json distances = json::array();
  int defined = 0, behind_source = 0, behind_destination = 0, parallel = 0;
  for (const EpipolarPoint& p : curve) {
    switch (p.status) {
      case EpipolarStatus::defined:
        ++defined;
        points.push_back({static_cast<int>(p.x2), *p.y2});  // an integer column
        distances.push_back(*p.source_distance);
        if (*p.source_distance <= 0) ++behind_source;
        break;
      case EpipolarStatus::behind_destination:
        ++behind_destination;
        break;
      case EpipolarStatus::parallel:
        ++parallel;
        break;
    }
  }
  if (o.json_out) {
    const json out{{"curve", std::move(points)},
                   {"source_distance", std::move(distances)},
                   {"kind", std::string(to_string(pair.kind()))}};
    std::cout << out.dump() << "\n";
    return;
  }

  const int width = pair.destination().width();
  fmt::print(
      "Epipolar curve of source pixel ({}, {}) in the destination panorama (Huang et al. "
      "Theorem 2.1)\n",
      number(*x1), number(*y1));
  fmt::print("  source        {}\n", describe_panorama(pair.source()));
  fmt::print("  destination   {}\n", describe_panorama(pair.destination()));
  fmt::print("  pair          {} ({})\n", to_string(pair.kind()), kind_note(pair.kind()));
  fmt::print("  defined on    {} of {} columns", defined, width);
  if (behind_source > 0)
    fmt::print(" ({} of them with the point behind the source camera)", behind_source);
  fmt::print("\n");
  if (behind_destination > 0)
    fmt::print("  undefined     {} columns see that ray only behind the destination camera\n",
               behind_destination);
  if (parallel > 0)
    fmt::print("  undefined     {} columns whose plane is parallel to the ray\n", parallel);
  const int step = o.step > 0 ? o.step : std::max(1, (width + 39) / 40);
  fmt::print("\n  {:>13}  {:>14}  {:>18}\n", "x2 (px)", "y2 (px)", "distance on ray");
  // Runs of columns with one status: undefined runs on one line, defined ones every step-th
  // column and at both ends.
  for (int first = 0; first < width;) {
    const EpipolarStatus status = curve[static_cast<std::size_t>(first)].status;
    int last = first;
    while (last + 1 < width && curve[static_cast<std::size_t>(last + 1)].status == status) ++last;
    if (status != EpipolarStatus::defined) {
      fmt::print("  {:>13}  {:>14}  {}\n",
                 first == last ? std::to_string(first) : fmt::format("{}..{}", first, last), "-",
                 to_string(status));
    } else {
      for (int x2 = first; x2 <= last; x2 = (x2 == last || x2 + step <= last) ? x2 + step : last) {
        const EpipolarPoint& p = curve[static_cast<std::size_t>(x2)];
        fmt::print("  {:>13}  {:>14}  {:>18}{}\n", x2, number(*p.y2), number(*p.source_distance),
                   *p.source_distance <= 0 ? "  (behind the source)" : "");
      }
    }
    first = last + 1;
  }
  fmt::print(
      "  (defined columns every {}th; --json gives all {} of them; the distance is along the "
      "source ray, in the unit of R and t)\n",
      step, defined);
}

}  // namespace

void add_analyze_sampling(CLI::App& analyze) {
  auto o = std::make_shared<SamplingOptions>();
  CLI::App* cmd = analyze.add_subcommand(
      "sampling",
      "Spatial sampling of a symmetric panorama pair (Huang et al. Sec. 3): the right panorama "
      "E(R, f, omega, gamma) and the left one with 360 - omega, gamma = 360 / W degrees. Reports "
      "the outward/inward case, the number of depth layers k_max, the spatial sampling resolution "
      "W x H x k_max (Theorem 3.1), the sample-free radius, and for each layer k its depth D_k "
      "and the distances to the adjacent samples: horizontal G_k, vertical H_k (needs --focal and "
      "--pixel) and in depth U_k, all in the unit of R. A layer past k_max, or one without a "
      "single finite sample, comes back with \"valid\": false and the reason.");
  cmd->add_option("--width", o->width, "Panorama width W in columns (gamma = 360 / W degrees)")
      ->required()
      ->check(CLI::Range(1, 1'000'000));
  cmd->add_option("--height", o->height, "Panorama height H in rows")
      ->required()
      ->check(CLI::Range(1, 1'000'000));
  cmd->add_option("--radius", o->radius, "Off-axis distance R (any length unit; results use it)")
      ->required()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option(
         "--omega-deg", o->omega_deg,
         "Principal angle of the right camera in [0, 180] degrees (the left one has 360 - it)")
      ->required();
  cmd->add_option("--focal", o->focal, "Focal length f, in the unit of --pixel (for H_k)")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--pixel", o->pixel, "Pixel size mu, in the unit of --focal (for H_k)")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--layers", o->layers,
                  "Layers k to report: a list such as 1,10,100, or 'all'; default 1, 2, 5, 10, ... "
                  "and the last three");
  cmd->add_option("--unit", o->unit, "Name of R's unit, for the table and plot labels")
      ->capture_default_str();
  cmd->add_option("--plot", o->plot_path,
                  "Also plot G_k, H_k and U_k against the depth D_k of every layer (Huang Fig. "
                  "3.12-3.14, log-log) to FILE.svg or FILE.png");
  cmd->add_flag("--json", o->json_out, "Print one JSON object (shared/spec/interfaces.md)");
  cmd->callback([o] { run_sampling(*o); });
}

void add_analyze_epipolar(CLI::App& analyze) {
  auto o = std::make_shared<EpipolarOptions>();
  CLI::App* cmd = analyze.add_subcommand(
      "epipolar",
      "Epipolar curve of a source pixel in the destination panorama of a pair of polycentric "
      "panoramas (Huang et al. Theorem 2.1, in Huang's frame; the leveled, co-axis, concentric "
      "and symmetric cases of Cor. 2.1-2.3 and Eq. 10 are recognised and take their simpler "
      "formula). PAIR.yaml holds source and destination { R, f (pixels), omega_deg, width } and "
      "relative { R: 3x3 rotation R_o1o2, t: T_o1o2 } (a source point P is R (P - t) in the "
      "destination frame). The curve has one point for each integer destination column where "
      "Theorem 2.1's denominator is positive; source_distance (JSON) is the signed distance along "
      "the source ray to the 3D point seen there, negative behind the source camera.");
  cmd->add_option("--pair", o->pair_path, "The pair file (PAIR.yaml)")->required();
  cmd->add_option("--point", o->point,
                  "Source pixel X,Y: column X (alpha = 360 X / width degrees) and row Y in pixels "
                  "from the principal row")
      ->required();
  cmd->add_option("--step", o->step, "Table rows: every STEP-th column (default: about 40 rows)")
      ->check(CLI::PositiveNumber);
  cmd->add_flag("--json", o->json_out, "Print one JSON object (shared/spec/interfaces.md)");
  cmd->callback([o] { run_epipolar(*o); });
}

}  // namespace omnicap::cli
