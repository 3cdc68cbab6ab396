#pragma once
// The sim backend's renderer: supersampled ray casting of a scene (SceneSnapshot) into
//  - the image of any camera of a rig, with the rig's real pose and lens, pinhole or fisheye (every
//    sample's ray is core's back_project of its pixel), and
//  - the ground-truth slices of shared/spec/geometry.md for any omega: slice pixel (c, k) holds
//    the ray of the ideal camera at ring angle alpha = theta_c - omega (ideal pose, rig.ideal
//    intrinsics, no distortion) through pixel (u(omega), v(k)), u = cx + fx tan(omega),
//    v = cy + (k - cy) / cos(omega).
// So any panorama rendered from the camera images can be scored against the truth, and a world
// point lands where core's project_world_point (cameras) and project_to_slice (slices) say.
//
// Images are CV_32FC3 in OpenCV's BGR channel order, linear radiance (config::Color), not
// clamped; to_bgr8 makes the 8-bit image written to files. A sample whose pixel the lens model
// cannot back-project (outside the distortion's valid radius, see lens_ray) is black.
//
// Threading: each call renders on `threads` std::threads of its own (rows handed out one at a
// time) and returns when they are done; calls may run concurrently from any threads.

#include <cstddef>
#include <optional>

#include <opencv2/core.hpp>

#include "omnicap/config/rig.h"
#include "omnicap/core/camera_types.h"
#include "omnicap/core/error.h"
#include "omnicap/drivers/sim/raycast.h"

namespace omnicap::drivers::sim {

struct RenderOptions {
  /// S: each pixel averages S x S samples at the centres of an S x S grid over the pixel. 1..16.
  int supersample = 2;
  /// Worker threads; 0 = one per core (std::thread::hardware_concurrency()).
  unsigned threads = 0;
  /// Render only this rectangle of the image (pixel (0, 0) of the result is its top-left
  /// pixel); empty = the whole image. It must lie inside the image.
  cv::Rect region;
};

/// The world ray a camera sees at pixel: core's back_project, refused (nullopt) where the lens
/// model has no ray: where back_project fails (a fisheye pixel past its fold or at or beyond 90
/// degrees from the axis among them), and where a pinhole lens' inverse lands on the mirrored
/// branch of the radial polynomial (1 + k1 r^2 + k2 r^4 + k3 r^6 <= 0). Pure; any thread.
[[nodiscard]] std::optional<Ray> lens_ray(const Intrinsics& k, const Distortion& d,
                                          const CamFromWorld& cam_from_world,
                                          const Eigen::Vector2d& pixel);

/// The number of threads `options` asks for (resolving 0), at least 1.
[[nodiscard]] unsigned render_threads(const RenderOptions& options);

/// The image of a camera with intrinsics k, distortion d and pose cam_from_world.
/// Fails for bad options (supersample, region) with `where` naming the option.
[[nodiscard]] Result<cv::Mat> render_camera(const SceneSnapshot& scene, const Intrinsics& k,
                                            const Distortion& d, const CamFromWorld& cam_from_world,
                                            const RenderOptions& options = {});

/// The image of camera i of the rig: its intrinsics, distortion and rig.cam_from_world(i).
[[nodiscard]] Result<cv::Mat> render_rig_camera(const SceneSnapshot& scene, const config::Rig& rig,
                                                std::size_t camera,
                                                const RenderOptions& options = {});

/// The ground-truth slice at column angle omega of the ideal camera `ideal` on a ring of
/// `radius_m`: slice_size(ideal) = N x H pixels (options.region may pick a part). Fails when
/// |omega| >= 90 degrees or radius_m <= 0.
[[nodiscard]] Result<cv::Mat> render_truth_slice(const SceneSnapshot& scene,
                                                 const Intrinsics& ideal, double radius_m,
                                                 double omega_rad,
                                                 const RenderOptions& options = {});

/// render_truth_slice with rig.ideal and rig.radius_m.
[[nodiscard]] Result<cv::Mat> render_truth_slice(const SceneSnapshot& scene, const config::Rig& rig,
                                                 double omega_rad,
                                                 const RenderOptions& options = {});

/// What a truth slice shows, per pixel, for scoring a rendered one: `distance_m` (CV_32F) is
/// the horizontal distance from the ring centre of the surface the pixel's ray hits (infinity
/// where it escapes), and `seen` (CV_8U, 255 = yes) whether both rig cameras either side of the
/// pixel's ring angle have that surface point inside their image (the rig's real poses and
/// lenses; occlusion is not checked). Pixels not `seen` are ones no interpolation between the
/// two can know: the corners above and below the cameras' vertical field of view. One ray per
/// pixel centre, on options.threads threads (supersample and region are ignored).
struct TruthSliceGeometry {
  cv::Mat distance_m;
  cv::Mat seen;
};
[[nodiscard]] Result<TruthSliceGeometry> truth_slice_geometry(const SceneSnapshot& scene,
                                                              const config::Rig& rig,
                                                              const Intrinsics& ideal,
                                                              double omega_rad,
                                                              const RenderOptions& options = {});

/// The ray of slice pixel (column, row) (fractional) of the truth slice at omega: what
/// render_truth_slice samples. Pure; any thread.
[[nodiscard]] Ray truth_slice_ray(const Intrinsics& ideal, double radius_m, double omega_rad,
                                  double column, double row);

/// An image of render_camera / render_truth_slice as 8-bit BGR: round(255 v), clamped.
[[nodiscard]] cv::Mat to_bgr8(const cv::Mat& radiance);

}  // namespace omnicap::drivers::sim
