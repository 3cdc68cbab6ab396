#pragma once
// The depth-based baseline the renderer is compared with (Schroers Sec. 6, "Comparison to a depth
// based pipeline"): the correspondence between two neighbouring rectified ring images from
// two-view stereo, OpenCV's semi-global matching (Hirschmüller 2008), in NeighbourFlow's format
// (flow.h). The pair is stereo-rectified from the ideal poses of shared/spec/geometry.md
// (cv::stereoRectify's rotations, a rectified camera of our own: see the .cpp), matched along
// rows by cv::StereoSGBM (MODE_SGBM_3WAY), each disparity turned into a point in `from`
// (reprojectImageTo3D's triangulation) and projected into `to`. Unlike the flow, a match can only
// lie on the epipolar line of the ideal geometry (the paper's argument against this pipeline).
//
// Threading: an SgbmCorrespondence keeps its solver, the rectification of its last pair and its
// buffers: one thread uses it at a time; run one per worker for pairs in parallel.

#include <array>
#include <cstddef>
#include <memory>
#include <vector>

#include <opencv2/core.hpp>

#include "omnicap/core/camera_types.h"
#include "omnicap/core/error.h"

namespace cv {
class StereoSGBM;  // opencv2/calib3d.hpp, a private dependency of the pipeline
}  // namespace cv

namespace omnicap::pipeline {

struct SgbmOptions {
  /// The nearest depth (metres, along the rectified optical axis) the disparity search covers;
  /// it reaches to infinity. Nearer content finds no match and gets the homography's guess.
  double min_depth_m = 0.35;
  /// SGBM's matched block size (odd, 1..11); 0 picks about width / 110 (3 at 256 px wide, 5 at
  /// 512, 9 at 1024).
  int block_size = 0;
  /// Match images this many times smaller (1 to 8, clamped) and take the correspondence back
  /// to full size (interpolated where the coarse matches agree, the nearest one across a depth
  /// edge). Twice smaller: a quarter of the pixels and half the disparities.
  int downscale = 1;
};

class SgbmCorrespondence {
 public:
  explicit SgbmCorrespondence(SgbmOptions options = {});

  /// For every pixel p of `from`, where the same scene point is in `to`, as absolute pixel
  /// coordinates of `to` (`out`: CV_32FC2, from's size), like NeighbourFlow::compute. `from` and
  /// `to` are images (8-bit, grey or BGR, one size and type) of the ideal ring cameras (intrinsics
  /// `ideal`, no distortion, ideal poses on a ring of `radius_m`) at ring angles alpha_from and
  /// alpha_to. Where the stereo finds no valid depth (occluded, textureless, outside `to`, nearer
  /// than min_depth_m) the result is the plane at infinity's match,
  /// ring_homography(ideal, alpha_to, alpha_from) p, and valid() is 0 there.
  /// Fails, naming the reason, for images of different sizes or types, not 8-bit, not of ideal's
  /// size, a ring radius <= 0, the same ring angle twice (no baseline) or cameras whose axes are
  /// 90 degrees or more apart. Reuses its buffers, and keeps the rectification of the last two
  /// angles apart (a ring's forward and backward pairs: all of them are alike). With `columns`
  /// and `rows`, only that part of `out` and valid() is computed, the rest holding nothing
  /// meaningful: the stereo then matches only the rectified rows the part lies in (the columns
  /// are all matched, as a match can lie anywhere along its row). A range outside the image
  /// fails.
  [[nodiscard]] Result<void> compute(const cv::Mat& from, const cv::Mat& to,
                                     const Intrinsics& ideal, double radius_m,
                                     double alpha_from_rad, double alpha_to_rad, cv::Mat& out,
                                     cv::Range columns = cv::Range::all(),
                                     cv::Range rows = cv::Range::all());

  /// CV_8U, from's size: 255 where the last compute() found a valid depth, 0 where it used the
  /// homography.
  [[nodiscard]] const cv::Mat& valid() const noexcept { return valid_; }
  /// The disparity search of the last compute(): SGBM's numDisparities (a multiple of 16), at
  /// the size it matched.
  [[nodiscard]] int num_disparities() const noexcept {
    return coarse_ ? coarse_->num_disparities() : geometries_[current_].num_disparities;
  }
  [[nodiscard]] const SgbmOptions& options() const noexcept { return options_; }

 private:
  /// Everything that depends on the pair's geometry only, kept for the next pair of the same.
  struct Geometry {
    Intrinsics ideal;
    double radius_m = 0;
    double apart = 0;  ///< alpha_to - alpha_from, wrapped into [-pi, pi)
    bool ready = false;
    bool flip = false;  ///< `to` lies left of `from`: match the mirrored pair
    int min_disparity = 0, num_disparities = 16;
    cv::Size rect_size;                                          ///< of the rectified images
    cv::Mat map_from_xy, map_from_frac, map_to_xy, map_to_frac;  ///< initUndistortRectifyMap
    cv::Mat rectified_of;  ///< CV_32FC2: each `from` pixel in rectified `from`
    cv::Mat in_to;         ///< CV_32FC4: H_inf p and the rectified ray's z (see the .cpp)
    cv::Vec3f kt;          ///< K T / (fx |Tx|): how a disparity moves the match
    /// The rectified images, mirrored copies and disparities, at the rectified size (the rows
    /// matched are a view of them): one set per geometry, as the two directions' sizes differ
    /// and a worker takes them in any order.
    cv::Mat rect_from, rect_to, left, right, mirrored, disparity;
    cv::Ptr<cv::StereoSGBM> matcher;  ///< its own too: SGBM keeps buffers of the last size
  };

  /// Makes geometries_[current_] the geometry of cameras `apart` radians apart.
  [[nodiscard]] Result<void> prepare(const Intrinsics& ideal, double radius_m, double apart);

  /// Fills `columns` x `rows` of out and valid_ from coarse_'s result at 1 / downscale of
  /// their size.
  void upsample(cv::Size size, cv::Range columns, cv::Range rows, cv::Mat& out);

  /// Where a full-size column (or row) falls among the coarse ones.
  struct Tap {
    int lower = 0, upper = 0;  ///< the coarse neighbours
    float fraction = 0;        ///< of the way from lower to upper
    float at = 0;              ///< the coarse coordinate
  };

  SgbmOptions options_;
  std::array<Geometry, 2> geometries_;  ///< a ring's two directions (see prepare)
  std::size_t current_ = 0;
  cv::Mat valid_;
  std::unique_ptr<SgbmCorrespondence> coarse_;  ///< with downscale > 1: the matcher at that size
  cv::Mat small_from_, small_to_, small_out_;
  std::vector<Tap> column_taps_, row_taps_;
};

}  // namespace omnicap::pipeline
