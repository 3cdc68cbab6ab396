// PATH.csv and VIEW.yaml of `omnicap ibr`: what they hold, and every mistake refused with the
// file, line (and column or field) and the reason.

#include "omnicap/config/virtual_view.h"

#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "omnicap/core/ring_camera.h"

namespace omnicap::config {
namespace {

TEST(CameraPath, ReadsTheRowsInAnyColumnOrderWithBlankLinesAndCrlf) {
  const auto path = parse_camera_path(
      "f_px, file ,tx,tz,phi_deg\r\n300,a.png,0.5,-1,90\r\n\r\n250,sub/b.png,1e-3,2,-30\n",
      "p.csv");
  ASSERT_TRUE(path) << path.error().message();
  ASSERT_EQ(path->size(), 2U);
  EXPECT_EQ((*path)[0].file, "a.png");
  EXPECT_EQ((*path)[0].camera.pose.tx, 0.5);
  EXPECT_EQ((*path)[0].camera.pose.tz, -1);
  EXPECT_NEAR((*path)[0].camera.pose.phi, kPi / 2, 1e-15);
  EXPECT_EQ((*path)[0].camera.f, 300);
  EXPECT_EQ((*path)[0].line, 2);
  EXPECT_EQ((*path)[1].file, "sub/b.png");
  EXPECT_EQ((*path)[1].line, 4);
  EXPECT_NEAR((*path)[1].camera.pose.phi, deg_to_rad(-30), 1e-15);
}

TEST(CameraPath, RefusesMistakesNamingTheLineAndColumn) {
  const std::string header = "file,tx,tz,phi_deg,f_px\n";
  const std::pair<std::string, std::string> cases[] = {
      {"", "p.csv: empty: expected the header file,tx,tz,phi_deg,f_px"},
      {"file,tx,tz,phi,f_px\n",
       "p.csv:1: unknown column 'phi' in the header; expected file, tx, "
       "tz, phi_deg, f_px"},
      {"file,tx,tz,f_px\n",
       "p.csv:1: the header has no column 'phi_deg' (it needs file, tx, tz, "
       "phi_deg, f_px)"},
      {"file,tx,tx,tz,phi_deg,f_px\n", "p.csv:1: column 'tx' twice in the header"},
      {header + "a.png,0,0,0,300\nb.png,0,x,0,300\n", "p.csv:3: tz: 'x' is not a finite number"},
      {header + "a.png,0,0,0,300\nb.png,0,0,0\n", "p.csv:3: 4 fields, the header has 5"},
      {header + "a.png,0,0,0,300\nb.png,0,0,0,0\n", "p.csv:3: f_px: must be > 0, got 0"},
      {header + "a.png,0,0,inf,300\nb.png,0,0,0,1\n",
       "p.csv:2: phi_deg: 'inf' is not a finite number"},
      {header + ",0,0,0,300\n", "p.csv:2: file: empty"},
      {header + "a.png,0,0,0,300\n", "p.csv: has 1 frame(s); a camera path needs at least 2"},
  };
  for (const auto& [text, message] : cases) {
    const auto path = parse_camera_path(text, "p.csv");
    ASSERT_FALSE(path) << text;
    EXPECT_EQ(path.error().message(), message) << text;
  }
}

TEST(VirtualView, ReadsPoseSizeAndSurfacesAndTheProxyDefaultsToTheFocalSurface) {
  const auto view = parse_virtual_view(
      "tx: 0.1\ntz: -2\nphi_deg: 90\nf_px: 200\nwidth: 320\nheight: 240\n"
      "focal_surface: {depth_m: 5}\n",
      "v.yaml");
  ASSERT_TRUE(view) << view.error().message();
  EXPECT_EQ(view->camera.pose.tx, 0.1);
  EXPECT_NEAR(view->camera.pose.phi, kPi / 2, 1e-15);
  EXPECT_EQ(view->width, 320);
  ASSERT_TRUE(view->focal_surface.depth_m);
  EXPECT_EQ(*view->focal_surface.depth_m, 5);
  // A plane facing the view at 5 m (phi = 90: it looks along +X), wide enough for every column:
  // the outermost column's ray meets it.
  ASSERT_EQ(view->focal_surface.polyline.size(), 2U);
  for (const PlanePoint& p : view->focal_surface.polyline) EXPECT_NEAR(p.x(), 5.1, 1e-12);
  const double reach = 5 * 161.0 / 200;
  EXPECT_GT(std::abs(view->focal_surface.polyline[0].y() - (-2)), reach);
  EXPECT_EQ(view->proxy.polyline, view->focal_surface.polyline);

  const auto lines = parse_virtual_view(
      "tx: 0\ntz: 0\nphi_deg: 0\nf_px: 100\nwidth: 64\nheight: 48\n"
      "focal_surface: {polyline: [[-1, 3], [1, 3.5]]}\nproxy: {depth_m: 2}\n",
      "v.yaml");
  ASSERT_TRUE(lines) << lines.error().message();
  ASSERT_EQ(lines->focal_surface.polyline.size(), 2U);
  EXPECT_EQ(lines->focal_surface.polyline[1], PlanePoint(1, 3.5));
  EXPECT_FALSE(lines->focal_surface.depth_m);
  ASSERT_TRUE(lines->proxy.depth_m);
}

TEST(VirtualView, RefusesMistakesNamingTheFieldAndItsPlace) {
  const std::string pose = "tx: 0\ntz: 0\nphi_deg: 0\nf_px: 100\nwidth: 64\nheight: 48\n";
  const std::pair<std::string, std::string> cases[] = {
      {pose, "v.yaml:1:1: focal_surface: missing required field 'focal_surface'"},
      {pose + "focal_surface: {depth_m: 0}\n",
       "v.yaml:7:26: focal_surface.depth_m: must be a "
       "finite distance > 0"},
      {pose + "focal_surface: {depth_m: 2, polyline: [[0, 1], [1, 1]]}\n",
       "v.yaml:7:16: focal_surface: needs exactly one of depth_m (a plane facing the view) or "
       "polyline"},
      {pose + "focal_surface: {polyline: [[0, 1]]}\n",
       "v.yaml:7:27: focal_surface.polyline: needs at least 2 points [x, z], got 1"},
      {pose + "focal_surface: {polyline: [[0, 1], [1, 2, 3]]}\n",
       "v.yaml:7:36: focal_surface.polyline[1]: expected 2 numbers [x, z], got 3"},
      {"tx: 0\ntz: 0\nphi_deg: 0\nf_px: -1\nwidth: 64\nheight: 48\nfocal_surface: {depth_m: 1}\n",
       "v.yaml:4:7: f_px: must be > 0"},
      {"tx: 0\ntz: 0\nphi_deg: 0\nf_px: 1\nwidth: 0\nheight: 48\nfocal_surface: {depth_m: 1}\n",
       "v.yaml:5:8: width: must be an integer in [1, 16384], got 0"},
  };
  for (const auto& [text, message] : cases) {
    const auto view = parse_virtual_view(text, "v.yaml");
    ASSERT_FALSE(view) << text;
    EXPECT_EQ(view.error().message(), message) << text;
  }
}

// The example view of the README loads.
TEST(VirtualView, TheExampleViewLoads) {
  const auto view =
      load_virtual_view(std::string(OMNICAP_SOURCE_DIR) + "/config/views/inside_ring.yaml");
  ASSERT_TRUE(view) << view.error().message();
  EXPECT_EQ(view->width, 640);
  EXPECT_NEAR(std::hypot(view->camera.pose.tx, view->camera.pose.tz), 0.1, 1e-4);
}

}  // namespace
}  // namespace omnicap::config
