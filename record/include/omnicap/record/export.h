#pragma once
// Exporting a take's frames: one set as DIR/<camera id>.png (the input `omnicap render --frames`
// reads), a range of sets as DIR/<camera id>/<set sequence>.png, and each camera as lossless FFV1
// in Matroska (DIR/<camera id>.mkv, through libavformat/libavcodec). Pixels are written as they
// were recorded: Mono8/Mono16 as 8/16-bit grey, RGB8 as colour, Bayer as its raw 8-bit mosaic,
// or, with ExportOptions::demosaic, as colour demosaiced by OpenCV (cv::cvtColor with
// COLOR_BayerRGGB2BGR_EA, edge-aware; the RawImage encoding bayer_rggb8 says the pattern).
//
// Threading: each function runs on its caller's thread.

#include <cstdint>
#include <filesystem>
#include <optional>

#include <opencv2/core.hpp>

#include "omnicap/core/error.h"
#include "omnicap/record/take.h"

namespace omnicap::record {

struct ExportResult {
  std::uint64_t sets = 0;    ///< distinct sets exported
  std::uint64_t frames = 0;  ///< images (or video frames) written
  std::uint64_t files = 0;
};

struct ExportOptions {
  /// Bayer frames as demosaiced colour instead of the raw mosaic.
  bool demosaic = false;
};

/// One recorded frame as a cv::Mat: a view of the message's bytes (no copy, valid while the frame
/// is) for grey and an undemosaiced mosaic, else `scratch` holding BGR colour (RGB8 reordered,
/// Bayer demosaiced when options.demosaic). Fails naming the camera for an unknown encoding.
[[nodiscard]] Result<cv::Mat> frame_image(const TakeFrame& f, cv::Mat& scratch,
                                          const ExportOptions& options);

/// Set `sequence` as out_dir/<id>.png per camera present in it. Fails when the take has no such
/// set (the error says which sets it has).
[[nodiscard]] Result<ExportResult> export_set_png(const TakeLocation& take, std::uint64_t sequence,
                                                  const std::filesystem::path& out_dir,
                                                  const ExportOptions& options = {});
/// Sets first..last (inclusive) as out_dir/<id>/<sequence, 8 digits>.png.
[[nodiscard]] Result<ExportResult> export_range_png(const TakeLocation& take, std::uint64_t first,
                                                    std::uint64_t last,
                                                    const std::filesystem::path& out_dir,
                                                    const ExportOptions& options = {});
/// Sets first..last of every camera as out_dir/<id>.mkv (FFV1, timestamps from the log times).
[[nodiscard]] Result<ExportResult> export_ffv1(const TakeLocation& take, std::uint64_t first,
                                               std::uint64_t last,
                                               const std::filesystem::path& out_dir,
                                               const ExportOptions& options = {});

}  // namespace omnicap::record
