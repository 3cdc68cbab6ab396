// omnicap analyze sampling | epipolar (Huang et al.) run as real processes. The numbers are checked
// against brute force done here: the rays of rotating line cameras built explicitly (long double)
// and intersected, and against the paper's own example (W = 5000, R = 0.1 m, omega = 45 degrees).

#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <set>
#include <string>
#include <vector>

#include <fmt/core.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include "support/cli.h"
#include "support/long_geometry.h"

namespace omnicap {
namespace {

using test::json_of;
using test::omnicap;
using test::TempDir;

using ::testing::HasSubstr;
using ::testing::Not;
namespace fs = std::filesystem;
using test::kPiL;
using test::LineRay;
using Meeting = test::RayApproach;
using test::LD;
using test::M3;
using test::turn_about_y;
using test::V3;

// A rotating line camera: turn angle 2 pi x / W, optical centre at R along the turned Z axis, axis
// turned by a further omega, sensor line along Y at focal distance f (pixels). Its frame sits at
// `origin` with axes the columns of world_from_cam.
struct LineCamera {
  LD radius = 0, focal = 1, omega = 0;
  int width = 1;
  M3 world_from_cam = M3::Identity();
  V3 origin = V3::Zero();

  LineRay ray(LD x, LD y) const {
    const LD a = 2 * kPiL * x / width;
    const V3 axis = world_from_cam * turn_about_y(a + omega, V3::UnitZ());
    return {origin + world_from_cam * turn_about_y(a, V3(0, 0, radius)),
            (focal * axis + y * (world_from_cam * V3::UnitY())).normalized()};
  }
};

Meeting closest(const LineRay& a, const LineRay& b) {
  return test::closest_approach(a, b, 1e-12L);
}

// ---------------------------------------------------------------------------------------------
// analyze sampling

// Sample of layer k: right ray of column c (axis at c gamma + omega) meets the left ray of column
// c + k (axis at (c + k) gamma - omega), both at image row `row` (pixel size mu, focal f).
V3 sample(LD radius, LD omega, int width, LD focal, LD pixel, int c, int k, LD row) {
  const LineCamera right{radius, focal / pixel, omega, width};
  const LineCamera left{radius, focal / pixel, 2 * kPiL - omega, width};
  const Meeting m = closest(right.ray(c, row), left.ray(c + k, row));
  EXPECT_FALSE(m.parallel);
  EXPECT_GT(m.t1, 0);
  EXPECT_GT(m.t2, 0);
  EXPECT_LT(m.gap, 1e-12L * (1 + m.point.norm()));
  return m.point;
}

TEST(HuangCli, SamplingJsonReproducesThePaperAndBruteForce) {
  const auto j = json_of({"analyze", "sampling", "--width", "5000", "--height", "2500", "--radius",
                          "0.1", "--omega-deg", "45", "--focal", "0.035", "--pixel", "0.00001",
                          "--layers", "1,600,1248,1249,1250,1251", "--json"});
  EXPECT_EQ(j.at("case"), "outward");
  EXPECT_NEAR(j.at("gamma_deg").get<double>(), 0.072, 1e-15);
  EXPECT_EQ(j.at("k_max").get<int>(), 1250);  // "the number of depth layers is equal to 1,250"
  EXPECT_EQ(j.at("resolution").get<std::int64_t>(), std::int64_t{5000} * 2500 * 1250);
  EXPECT_EQ(j.at("resolution_finite").get<std::int64_t>(), std::int64_t{5000} * 2500 * 1249);
  EXPECT_NEAR(j.at("sample_free_radius").get<double>(), 0.1, 1e-15);
  const auto& layers = j.at("layers");
  ASSERT_EQ(layers.size(), 6u);
  const LD omega = 45 * kPiL / 180;
  for (int i = 0; i < 4; ++i) {
    const auto& layer = layers[i];
    const int k = layer.at("k").get<int>();
    ASSERT_TRUE(layer.at("valid").get<bool>()) << k;
    const V3 p = sample(0.1L, omega, 5000, 0.035L, 0.00001L, 7, k, 0);
    const LD depth = std::hypot(p.x(), p.z());
    EXPECT_NEAR(layer.at("depth").get<double>(), double(depth), 1e-10 * double(depth)) << k;
    const V3 next = sample(0.1L, omega, 5000, 0.035L, 0.00001L, 8, k, 0);
    EXPECT_NEAR(layer.at("G").get<double>(), double((next - p).norm()), 1e-10 * double(depth)) << k;
    const V3 up = sample(0.1L, omega, 5000, 0.035L, 0.00001L, 7, k, 1);
    EXPECT_NEAR(layer.at("H").get<double>(), double((up - p).norm()), 1e-10 * double(depth)) << k;
    if (k + 2 <= 1249) {
      const V3 deeper = sample(0.1L, omega, 5000, 0.035L, 0.00001L, 6, k + 2, 0);
      EXPECT_NEAR(layer.at("U").get<double>(), double((deeper - p).norm()), 1e-9 * double(depth));
    } else {
      EXPECT_TRUE(layer.at("U").is_null()) << k;  // layer k + 2 is at infinity or past k_max
    }
  }
  // Fig. 3.12: the plotted layers (up to 1248) end at D = 56.3 m, "about 60 m", where
  // G = 7.07 cm ("less than 7 cm" in the text, rounded).
  EXPECT_NEAR(layers[2].at("depth").get<double>(), 56.27, 0.01);
  EXPECT_NEAR(layers[2].at("G").get<double>(), 0.0707, 0.0001);
  for (int i = 4; i < 6; ++i) {
    EXPECT_FALSE(layers[i].at("valid").get<bool>());
    EXPECT_FALSE(layers[i].contains("depth"));
    EXPECT_FALSE(layers[i].contains("G"));
    EXPECT_FALSE(layers[i].at("reason").get<std::string>().empty());
  }

  // Without --focal and --pixel there is no H.
  const auto no_h = json_of({"analyze", "sampling", "--width", "5000", "--height", "10", "--radius",
                             "0.1", "--omega-deg", "45", "--layers", "10", "--json"});
  EXPECT_FALSE(no_h.at("layers")[0].contains("H"));
  EXPECT_TRUE(no_h.at("layers")[0].contains("G"));
}

TEST(HuangCli, SamplingInwardPairMatchesBruteForce) {
  const auto j = json_of({"analyze", "sampling", "--width", "720", "--height", "100", "--radius",
                          "2", "--omega-deg", "150.3", "--layers", "all", "--json"});
  EXPECT_EQ(j.at("case"), "inward");
  const int kmax = j.at("k_max").get<int>();
  EXPECT_EQ(kmax, int(std::floor(150.3 * 720 / 180)));
  EXPECT_NEAR(j.at("sample_free_radius").get<double>(), 2 * std::sin((180 - 150.3) * M_PI / 180),
              1e-14);
  ASSERT_EQ(j.at("layers").size(), std::size_t(kmax));
  const LD omega = 150.3L * kPiL / 180;
  for (const auto& layer : j.at("layers")) {
    const int k = layer.at("k").get<int>();
    ASSERT_TRUE(layer.at("valid").get<bool>()) << k;
    const V3 p = sample(2, omega, 720, 1, 1, 3, k, 0);
    const LD depth = std::hypot(p.x(), p.z());
    EXPECT_NEAR(layer.at("depth").get<double>(), double(depth), 1e-10 * double(depth)) << k;
    EXPECT_GE(layer.at("depth").get<double>(), j.at("sample_free_radius").get<double>());
  }
}

TEST(HuangCli, SamplingWithoutSamplesIsHonest) {
  for (const char* omega : {"0", "180"}) {
    const auto j = json_of({"analyze", "sampling", "--width", "5000", "--height", "10", "--radius",
                            "0.1", "--omega-deg", omega, "--layers", "1,2", "--json"});
    EXPECT_EQ(j.at("k_max").get<int>(), 0) << omega;
    EXPECT_EQ(j.at("resolution").get<std::int64_t>(), 0);
    EXPECT_TRUE(j.at("sample_free_radius").is_null());
    EXPECT_THAT(j.at("no_samples_reason").get<std::string>(), HasSubstr("Prop. 3.1"));
    for (const auto& layer : j.at("layers")) EXPECT_FALSE(layer.at("valid").get<bool>());
  }
  const auto single = json_of({"analyze", "sampling", "--width", "360", "--height", "10",
                               "--radius", "0", "--omega-deg", "30", "--json"});
  EXPECT_EQ(single.at("resolution_finite").get<std::int64_t>(), 0);
  EXPECT_TRUE(single.at("sample_free_radius").is_null());
  EXPECT_THAT(single.at("no_samples_reason").get<std::string>(), HasSubstr("R = 0"));
  for (const auto& layer : single.at("layers")) EXPECT_FALSE(layer.at("valid").get<bool>());

  const auto table = omnicap({"analyze", "sampling", "--width", "5000", "--height", "10",
                              "--radius", "0.1", "--omega-deg", "0"});
  EXPECT_EQ(table.exit_code, 0);
  EXPECT_THAT(table.out, HasSubstr("no samples"));
  EXPECT_THAT(table.out, Not(HasSubstr("nan")));
  EXPECT_THAT(table.out, Not(HasSubstr("inf")));
}

TEST(HuangCli, SamplingTableAndPlots) {
  const auto r = omnicap({"analyze", "sampling", "--width", "5000", "--height", "2500", "--radius",
                          "0.1", "--omega-deg", "45", "--focal", "0.035", "--pixel", "0.00001"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  for (const char* text : {"outward", "k_max = 1250", "Theorem 3.1", "0.072 deg", "D_k (m)",
                           "G_k (m)", "H_k (m)", "U_k (m)", "infinite depth"})
    EXPECT_THAT(r.out, HasSubstr(text));

  TempDir dir;
  const std::string svg = (dir.path() / "distances.svg").string();
  const std::string png = (dir.path() / "distances.png").string();
  for (const std::string& path : {svg, png}) {
    const auto p = omnicap({"analyze", "sampling", "--width", "5000", "--height", "2500",
                            "--radius", "0.1", "--omega-deg", "45", "--focal", "0.035", "--pixel",
                            "0.00001", "--plot", path, "--json"});
    ASSERT_EQ(p.exit_code, 0) << p.err;
    EXPECT_TRUE(nlohmann::json::accept(p.out));  // stdout still holds only the JSON
    ASSERT_TRUE(fs::exists(path)) << path;
    EXPECT_GT(fs::file_size(path), 1000u);
  }
  std::ifstream in(svg);
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  for (const char* label : {"<svg", "depth D_k", "(m)", "G_k", "H_k", "U_k"})
    EXPECT_THAT(text, HasSubstr(label));
  std::ifstream png_in(png, std::ios::binary);
  char magic[4] = {};
  png_in.read(magic, 4);
  EXPECT_EQ(std::string(magic + 1, 3), "PNG");

  const auto bad = omnicap({"analyze", "sampling", "--width", "500", "--height", "25", "--radius",
                            "0.1", "--omega-deg", "45", "--plot", (dir.path() / "x.txt").string()});
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_THAT(bad.err, HasSubstr("x.txt"));
}

TEST(HuangCli, SamplingRefusesBadInput) {
  const std::vector<std::string> base{"analyze",  "sampling", "--width",  "500",
                                      "--height", "25",       "--radius", "0.1"};
  auto with = [&](std::vector<std::string> more) {
    std::vector<std::string> args = base;
    args.insert(args.end(), more.begin(), more.end());
    return omnicap(args);
  };
  for (const auto& [args, message] : std::vector<std::pair<std::vector<std::string>, std::string>>{
           {{"--omega-deg", "200"}, "[0, 180]"},
           {{"--omega-deg", "45", "--focal", "35"}, "--pixel"},
           {{"--omega-deg", "45", "--layers", "1,ten"}, "--layers"},
           {{"--omega-deg", "45", "--focal", "0", "--pixel", "1"}, "--focal"},
           {{}, "--omega-deg"}}) {
    const auto r = with(args);
    EXPECT_EQ(r.exit_code, 2) << ::testing::PrintToString(args);
    EXPECT_THAT(r.err, HasSubstr(message)) << ::testing::PrintToString(args);
    EXPECT_TRUE(r.out.empty());
  }
  const auto zero_width = omnicap({"analyze", "sampling", "--width", "0", "--height", "25",
                                   "--radius", "0.1", "--omega-deg", "45"});
  EXPECT_EQ(zero_width.exit_code, 2);
  EXPECT_THAT(zero_width.err, HasSubstr("--width"));
}

// ---------------------------------------------------------------------------------------------
// analyze epipolar

Eigen::Matrix3d example_rotation() {
  return (Eigen::AngleAxisd(-1 * M_PI / 180, Eigen::Vector3d::UnitX()) *
          Eigen::AngleAxisd(-1 * M_PI / 180, Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(2 * M_PI / 180, Eigen::Vector3d::UnitZ()))
      .toRotationMatrix();
}

std::string pair_yaml(double r1, double w1, double r2, double w2, int width,
                      const Eigen::Matrix3d& rot, const Eigen::Vector3d& t) {
  std::string rows;
  for (int i = 0; i < 3; ++i)
    rows += fmt::format("{}[{:.17g}, {:.17g}, {:.17g}]", i ? ", " : "", rot(i, 0), rot(i, 1),
                        rot(i, 2));
  return fmt::format(
      "source:      {{ R: {}, f: 700, omega_deg: {}, width: {} }}\n"
      "destination: {{ R: {}, f: 700, omega_deg: {}, width: {} }}\n"
      "relative:\n  R: [{}]\n  t: [{}, {}, {}]\n",
      r1, w1, width, r2, w2, width, rows, t.x(), t.y(), t.z());
}

TEST(HuangCli, EpipolarJsonMatchesBruteForce) {
  TempDir dir;
  const Eigen::Matrix3d rot = example_rotation();
  const Eigen::Vector3d t(2000, 300, 1500);
  const int width = 5000;
  // Huang's Example 1 (R1 = 500 mm, omega1 = 45 deg, R2 = 250 mm, omega2 = 65 deg).
  const std::string path = dir.write("pair.yaml", pair_yaml(500, 45, 250, 65, width, rot, t));
  const LineCamera source{500, 700, 45 * kPiL / 180, width};
  const LineCamera dest{250, 700, 65 * kPiL / 180, width, rot.transpose().cast<LD>(), t.cast<LD>()};
  int points = 0;
  for (const auto& [x1, y1] :
       std::vector<std::pair<double, double>>{{100, 20}, {2600.5, -300}, {4000, 0}}) {
    const auto j = json_of(
        {"analyze", "epipolar", "--pair", path, "--point", fmt::format("{},{}", x1, y1), "--json"});
    EXPECT_EQ(j.at("kind"), "general");
    const auto& curve = j.at("curve");
    const auto& distances = j.at("source_distance");
    ASSERT_EQ(curve.size(), distances.size());
    const LineRay ray = source.ray(x1, y1);
    std::set<int> columns;
    for (std::size_t i = 0; i < curve.size(); ++i) {
      const int x2 = curve[i][0].get<int>();
      const double y2 = curve[i][1].get<double>();
      ASSERT_TRUE(x2 >= 0 && x2 < width);
      ASSERT_TRUE(columns.insert(x2).second);
      if (i > 0) {
        EXPECT_GT(x2, curve[i - 1][0].get<int>());
      }
      // The destination pixel's ray meets the source ray, in front of the destination camera.
      const Meeting m = closest(ray, dest.ray(x2, y2));
      ASSERT_FALSE(m.parallel);
      EXPECT_LT(m.gap, 1e-9L * (1 + std::abs(m.t1) + std::abs(m.t2))) << x2;
      EXPECT_GT(m.t2, 0) << x2;
      EXPECT_NEAR(distances[i].get<double>(), double(m.t1), 1e-9 * (1 + std::abs(double(m.t1))));
      ++points;
    }
    // Every column left out sees the ray's points only behind its line camera (or not at all).
    for (int x2 = 0; x2 < width; x2 += 7) {
      if (columns.count(x2)) continue;
      const LineRay axis_ray = dest.ray(x2, 0);
      const V3 up = dest.world_from_cam * V3::UnitY();
      const V3 normal = axis_ray.direction.cross(up);
      const LD den = ray.direction.dot(normal);
      if (std::abs(den) < 1e-12L) continue;
      const LD lambda = (axis_ray.origin - ray.origin).dot(normal) / den;
      const V3 p = ray.origin + lambda * ray.direction;
      EXPECT_LE((p - axis_ray.origin).dot(axis_ray.direction), 1e-9L * (1 + std::abs(lambda)))
          << x2;
    }
  }
  EXPECT_GT(points, 3000);
}

TEST(HuangCli, EpipolarSymmetricPairGivesRows) {
  TempDir dir;
  const std::string path = dir.write(
      "sym.yaml",
      pair_yaml(100, 30, 100, 330, 3600, Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero()));
  const auto j = json_of({"analyze", "epipolar", "--pair", path, "--point", "12.5,-40", "--json"});
  EXPECT_EQ(j.at("kind"), "symmetric");
  ASSERT_GT(j.at("curve").size(), 100u);
  for (const auto& p : j.at("curve")) EXPECT_EQ(p[1].get<double>(), -40);
  for (const auto& d : j.at("source_distance")) EXPECT_GT(d.get<double>(), 0);

  const auto table = omnicap({"analyze", "epipolar", "--pair", path, "--point", "12.5,-40"});
  ASSERT_EQ(table.exit_code, 0) << table.err;
  for (const char* text : {"Theorem 2.1", "symmetric", "Cor. 2.3", "x2 (px)", "y2 (px)"})
    EXPECT_THAT(table.out, HasSubstr(text));
}

TEST(HuangCli, EpipolarRefusesBadPairFiles) {
  TempDir dir;
  const std::string good_relative =
      "relative: { R: [[1, 0, 0], [0, 1, 0], [0, 0, 1]], t: [1, 2, 3] }\n";
  const std::string source = "source: { R: 500, f: 700, omega_deg: 45, width: 5000 }\n";
  const std::string dest = "destination: { R: 250, f: 700, omega_deg: 65, width: 5000 }\n";
  for (const auto& [text, expected] : std::vector<std::pair<std::string, std::vector<std::string>>>{
           {source + dest, {"bad.yaml:1:1", "relative", "missing"}},
           {source + "destination: { R: 250, f: -7, omega_deg: 65, width: 5000 }\n" + good_relative,
            {"bad.yaml:2:", "destination.f", "> 0"}},
           {source + "destination: { R: 250, f: 7, omega_dg: 65, width: 5000 }\n" + good_relative,
            {"bad.yaml:2:", "destination.omega_dg", "unknown field"}},
           {source + dest + "relative: { R: [[1, 0, 0], [0, 1, 0], [0, 0, -1]], t: [0, 0, 0] }\n",
            {"bad.yaml:3:", "relative.R", "not a rotation", "det = -1.00"}},
           {source + dest + "relative: { R: [[1, 0, 0], [0, 1, 0]], t: [0, 0, 0] }\n",
            {"bad.yaml:3:", "relative.R", "3 rows"}},
           {source + dest + "relative: { R: [[1, 0, 0], [0, 1, 0], [0, 0, 1]], t: [0, 0] }\n",
            {"bad.yaml:3:", "relative.t", "3 numbers"}},
           {source + dest + "relative: { R: [[1, 0, 0], [0, 1, 0], [0, 0, 1]], t: [0, zero, 0] }\n",
            {"bad.yaml:3:", "relative.t[1]", "number"}},
           {"source: { R: 500, f: 700, omega_deg: 45, width: 50.5 }\n" + dest + good_relative,
            {"bad.yaml:1:", "source.width", "whole number"}},
           {"source: { R: 500, f: 700\n", {"bad.yaml:", "not valid YAML"}}}) {
    const std::string path = dir.write("bad.yaml", text);
    const auto r = omnicap({"analyze", "epipolar", "--pair", path, "--point", "1,2"});
    EXPECT_EQ(r.exit_code, 2) << text;
    for (const std::string& e : expected) EXPECT_THAT(r.err, HasSubstr(e)) << text;
    EXPECT_TRUE(r.out.empty());
  }
  const auto missing = omnicap(
      {"analyze", "epipolar", "--pair", (dir.path() / "no.yaml").string(), "--point", "1,2"});
  EXPECT_EQ(missing.exit_code, 2);
  EXPECT_THAT(missing.err, HasSubstr("no.yaml"));
  const std::string good = dir.write("good.yaml", source + dest + good_relative);
  for (const char* point : {"1,2,3", "1,nan"}) {
    const auto r = omnicap({"analyze", "epipolar", "--pair", good, "--point", point});
    EXPECT_EQ(r.exit_code, 2) << point;
    EXPECT_THAT(r.err, HasSubstr("--point"));
  }
}

TEST(HuangCli, HelpNamesThePaper) {
  const auto sampling = omnicap({"analyze", "sampling", "--help"});
  EXPECT_EQ(sampling.exit_code, 0);
  EXPECT_THAT(sampling.out, HasSubstr("Theorem 3.1"));
  EXPECT_THAT(sampling.out, HasSubstr("--plot"));
  const auto epipolar = omnicap({"analyze", "epipolar", "--help"});
  EXPECT_EQ(epipolar.exit_code, 0);
  EXPECT_THAT(epipolar.out, HasSubstr("Theorem 2.1"));
  EXPECT_THAT(epipolar.out, HasSubstr("PAIR.yaml"));
}

}  // namespace
}  // namespace omnicap
