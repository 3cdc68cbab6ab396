#pragma once
// Line plots for `--plot FILE.svg|FILE.png`: axes with units, ticks, grid and a legend, written as
// SVG (text) or PNG (drawn with OpenCV). Formatting only: the numbers come from core/.

#include <string>
#include <vector>

namespace omnicap::cli {

struct PlotSeries {
  std::string label;      // legend entry, e.g. "ipd 64 mm"
  std::vector<double> x;  // same length as y; non-finite points break the line
  std::vector<double> y;
};

struct PlotSpec {
  std::string title;
  std::string x_label;  // with the unit: "depth from the rig centre (m)"
  std::string y_label;
  bool log_x = false;  // logarithmic axes need positive values; others are skipped
  bool log_y = false;
  std::vector<PlotSeries> series;
};

/// Writes the plot to path; the format follows the extension (.svg or .png). Throws BadInput
/// naming the file when the extension is neither or the file cannot be written; the file is
/// written to a temporary name and renamed, so a failed write leaves no partial plot.
void write_plot(const PlotSpec& spec, const std::string& path);

}  // namespace omnicap::cli
