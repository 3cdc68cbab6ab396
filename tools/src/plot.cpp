#include "plot.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <memory>
#include <sstream>

#include <fmt/core.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "cli.h"

namespace omnicap::cli {
namespace {

constexpr int kWidth = 1040, kHeight = 600;
constexpr int kLeft = 90, kRight = 300, kTop = 56, kBottom = 72;  // plot area margins

struct Rgb {
  int r, g, b;
};
// A palette that stays distinct for colour-blind readers (Okabe and Ito).
constexpr Rgb kPalette[] = {{0, 114, 178}, {213, 94, 0},   {0, 158, 115}, {204, 121, 167},
                            {230, 159, 0}, {86, 180, 233}, {0, 0, 0},     {240, 228, 66}};
constexpr Rgb kGrid{220, 220, 220}, kAxis{60, 60, 60};

enum class Anchor { start, middle, end };

// The two back ends draw the same layout.
class Canvas {
 public:
  virtual ~Canvas() = default;
  virtual void line(double x1, double y1, double x2, double y2, Rgb c, double width) = 0;
  virtual void polyline(const std::vector<std::pair<double, double>>& points, Rgb c,
                        double width) = 0;
  virtual void text(double x, double y, const std::string& s, double size, Anchor anchor,
                    bool vertical = false) = 0;
};

std::string escape_xml(const std::string& s) {
  std::string out;
  for (char ch : s) {
    switch (ch) {
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '&':
        out += "&amp;";
        break;
      case '"':
        out += "&quot;";
        break;
      default:
        out += ch;
    }
  }
  return out;
}

class SvgCanvas final : public Canvas {
 public:
  SvgCanvas() {
    svg_ << fmt::format(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{}\" height=\"{}\" viewBox=\"0 0 {} "
        "{}\" "
        "font-family=\"DejaVu Sans, Arial, sans-serif\">\n<rect width=\"100%\" height=\"100%\" "
        "fill=\"white\"/>\n",
        kWidth, kHeight, kWidth, kHeight);
  }
  void line(double x1, double y1, double x2, double y2, Rgb c, double width) override {
    svg_ << fmt::format(
        "<line x1=\"{:.2f}\" y1=\"{:.2f}\" x2=\"{:.2f}\" y2=\"{:.2f}\" stroke=\"rgb({},{},{})\" "
        "stroke-width=\"{}\"/>\n",
        x1, y1, x2, y2, c.r, c.g, c.b, width);
  }
  void polyline(const std::vector<std::pair<double, double>>& points, Rgb c,
                double width) override {
    svg_ << "<polyline fill=\"none\" stroke-linejoin=\"round\" points=\"";
    for (const auto& [x, y] : points) svg_ << fmt::format("{:.2f},{:.2f} ", x, y);
    svg_ << fmt::format("\" stroke=\"rgb({},{},{})\" stroke-width=\"{}\"/>\n", c.r, c.g, c.b,
                        width);
  }
  void text(double x, double y, const std::string& s, double size, Anchor anchor,
            bool vertical) override {
    const char* a = anchor == Anchor::start ? "start" : anchor == Anchor::middle ? "middle" : "end";
    svg_ << fmt::format(
        "<text x=\"{:.2f}\" y=\"{:.2f}\" font-size=\"{}\" text-anchor=\"{}\"{}>{}</text>\n", x, y,
        size, a, vertical ? fmt::format(" transform=\"rotate(-90 {:.2f} {:.2f})\"", x, y) : "",
        escape_xml(s));
  }
  std::string finish() { return svg_.str() + "</svg>\n"; }

 private:
  std::ostringstream svg_;
};

class PngCanvas final : public Canvas {
 public:
  PngCanvas() : image_(kHeight * kScale, kWidth * kScale, CV_8UC3, cv::Scalar(255, 255, 255)) {}
  void line(double x1, double y1, double x2, double y2, Rgb c, double width) override {
    cv::line(image_, p(x1, y1), p(x2, y2), bgr(c), std::max(1, int(std::lround(width * kScale))),
             cv::LINE_AA);
  }
  void polyline(const std::vector<std::pair<double, double>>& points, Rgb c,
                double width) override {
    std::vector<cv::Point> pts;
    for (const auto& [x, y] : points) pts.push_back(p(x, y));
    cv::polylines(image_, pts, false, bgr(c), std::max(1, int(std::lround(width * kScale))),
                  cv::LINE_AA);
  }
  void text(double x, double y, const std::string& s, double size, Anchor anchor,
            bool vertical) override {
    const double scale = size * kScale / 30.0;
    const int thickness = std::max(1, int(std::lround(scale * 1.6)));
    int baseline = 0;
    const cv::Size extent =
        cv::getTextSize(s, cv::FONT_HERSHEY_SIMPLEX, scale, thickness, &baseline);
    const double shift = anchor == Anchor::start    ? 0
                         : anchor == Anchor::middle ? extent.width / 2.0
                                                    : extent.width;
    if (!vertical) {
      cv::putText(image_, s, cv::Point(int(x * kScale - shift), int(y * kScale)),
                  cv::FONT_HERSHEY_SIMPLEX, scale, cv::Scalar(40, 40, 40), thickness, cv::LINE_AA);
      return;
    }
    // Vertical text: draw it level on its own image, rotate, and paste it (white is transparent).
    cv::Mat level(extent.height + baseline + 4, extent.width + 4, CV_8UC3,
                  cv::Scalar(255, 255, 255));
    cv::putText(level, s, cv::Point(2, extent.height + 2), cv::FONT_HERSHEY_SIMPLEX, scale,
                cv::Scalar(40, 40, 40), thickness, cv::LINE_AA);
    cv::Mat turned;
    cv::rotate(level, turned, cv::ROTATE_90_COUNTERCLOCKWISE);
    const int left = std::clamp(int(x * kScale) - turned.cols, 0, image_.cols - turned.cols);
    const int top = std::clamp(int(y * kScale - turned.rows + shift), 0, image_.rows - turned.rows);
    cv::Mat target = image_(cv::Rect(left, top, turned.cols, turned.rows));
    cv::min(target, turned, target);
  }
  cv::Mat finish() const {
    cv::Mat out;
    cv::resize(image_, out, cv::Size(kWidth, kHeight), 0, 0, cv::INTER_AREA);
    return out;
  }

 private:
  static constexpr int kScale = 2;  // drawn at twice the size and shrunk, for smooth lines
  static cv::Point p(double x, double y) {
    return {int(std::lround(x * kScale)), int(std::lround(y * kScale))};
  }
  static cv::Scalar bgr(Rgb c) { return {double(c.b), double(c.g), double(c.r)}; }
  cv::Mat image_;
};

// One axis: the data range, ticks and the mapping to canvas coordinates.
struct Axis {
  bool log = false;
  double lo = 0, hi = 1;  // in data units (log: positive)
  std::vector<double> ticks;

  [[nodiscard]] double t(double v) const {  // 0..1 along the axis
    return log ? (std::log10(v) - std::log10(lo)) / (std::log10(hi) - std::log10(lo))
               : (v - lo) / (hi - lo);
  }
};

double nice_step(double range, int target_ticks) {
  const double raw = range / target_ticks;
  const double magnitude = std::pow(10.0, std::floor(std::log10(raw)));
  for (const double m : {1.0, 2.0, 2.5, 5.0, 10.0})
    if (raw <= m * magnitude) return m * magnitude;
  return 10 * magnitude;
}

Axis make_axis(std::vector<double> values, bool log) {
  Axis a;
  a.log = log;
  std::erase_if(values, [&](double v) { return !std::isfinite(v) || (log && v <= 0); });
  if (values.empty()) values = log ? std::vector<double>{1, 10} : std::vector<double>{0, 1};
  auto [mn, mx] = std::minmax_element(values.begin(), values.end());
  double lo = *mn, hi = *mx;
  if (log) {
    lo = std::pow(10.0, std::floor(std::log10(lo)));
    hi = std::pow(10.0, std::ceil(std::log10(hi)));
    if (hi <= lo) hi = lo * 10;
    for (double v = lo; v <= hi * 1.0001; v *= 10) a.ticks.push_back(v);
  } else {
    if (hi - lo < 1e-12 * std::max(1.0, std::abs(hi))) {
      lo -= 0.5 * std::max(1.0, std::abs(lo));
      hi += 0.5 * std::max(1.0, std::abs(hi));
    }
    const double step = nice_step(hi - lo, 6);
    lo = std::floor(lo / step) * step;
    hi = std::ceil(hi / step) * step;
    for (double v = lo; v <= hi + step * 1e-9; v += step)
      a.ticks.push_back(std::abs(v) < step * 1e-9 ? 0.0 : v);
  }
  a.lo = lo;
  a.hi = hi;
  return a;
}

std::string tick_label(double v) {
  if (v == 0) return "0";
  const double a = std::abs(v);
  if (a >= 1e5 || a < 1e-3) return fmt::format("{:.0e}", v);
  return fmt::format("{:g}", v);
}

void draw(const PlotSpec& spec, Canvas& c) {
  std::vector<double> xs, ys;
  for (const auto& s : spec.series) {
    xs.insert(xs.end(), s.x.begin(), s.x.end());
    ys.insert(ys.end(), s.y.begin(), s.y.end());
  }
  const Axis ax = make_axis(xs, spec.log_x), ay = make_axis(ys, spec.log_y);
  const double x0 = kLeft, x1 = kWidth - kRight, y0 = kHeight - kBottom, y1 = kTop;
  auto px = [&](double v) { return x0 + ax.t(v) * (x1 - x0); };
  auto py = [&](double v) { return y0 + ay.t(v) * (y1 - y0); };

  for (double t : ax.ticks) {
    c.line(px(t), y0, px(t), y1, kGrid, 1);
    c.line(px(t), y0, px(t), y0 + 5, kAxis, 1);
    c.text(px(t), y0 + 22, tick_label(t), 13, Anchor::middle);
  }
  for (double t : ay.ticks) {
    c.line(x0, py(t), x1, py(t), kGrid, 1);
    c.line(x0 - 5, py(t), x0, py(t), kAxis, 1);
    c.text(x0 - 9, py(t) + 4, tick_label(t), 13, Anchor::end);
  }
  c.line(x0, y0, x1, y0, kAxis, 1.5);
  c.line(x0, y0, x0, y1, kAxis, 1.5);
  c.text((x0 + x1) / 2, kHeight - 24, spec.x_label, 15, Anchor::middle);
  c.text(26, (y0 + y1) / 2, spec.y_label, 15, Anchor::middle, true);
  c.text(kWidth / 2.0, 32, spec.title, 18, Anchor::middle);

  for (std::size_t i = 0; i < spec.series.size(); ++i) {
    const auto& s = spec.series[i];
    const Rgb colour = kPalette[i % std::size(kPalette)];
    std::vector<std::pair<double, double>> run;
    auto flush = [&] {
      if (run.size() >= 2) c.polyline(run, colour, 2.2);
      run.clear();
    };
    for (std::size_t j = 0; j < std::min(s.x.size(), s.y.size()); ++j) {
      const double x = s.x[j], y = s.y[j];
      const bool ok = std::isfinite(x) && std::isfinite(y) && (!spec.log_x || x > 0) &&
                      (!spec.log_y || y > 0) && x >= ax.lo && x <= ax.hi && y >= ay.lo &&
                      y <= ay.hi;
      if (ok) {
        run.emplace_back(px(x), py(y));
      } else {
        flush();
      }
    }
    flush();
    const double ly = kTop + 14 + 24.0 * i;
    c.line(x1 + 18, ly, x1 + 48, ly, colour, 3);
    c.text(x1 + 56, ly + 5, s.label, 13, Anchor::start);
  }
}

}  // namespace

void write_plot(const PlotSpec& spec, const std::string& path) {
  namespace fs = std::filesystem;
  const std::string ext = fs::path(path).extension().string();
  if (ext != ".svg" && ext != ".png")
    throw BadInput(
        fmt::format("{}: --plot: unknown format '{}'; use a .svg or .png file name", path, ext));
  const fs::path target(path);
  const fs::path temp = target.parent_path() / ("." + target.filename().string() + ".partial");
  bool written = false;
  if (ext == ".svg") {
    SvgCanvas canvas;
    draw(spec, canvas);
    std::ofstream out(temp, std::ios::binary | std::ios::trunc);
    out << canvas.finish();
    out.close();
    written = static_cast<bool>(out);
  } else {
    PngCanvas canvas;
    draw(spec, canvas);
    try {
      written = cv::imwrite(temp.string() + ".png", canvas.finish());
      if (written) fs::rename(temp.string() + ".png", temp);
    } catch (const std::exception&) {
      written = false;
    }
  }
  std::error_code ec;
  if (written) fs::rename(temp, target, ec);
  if (!written || ec) {
    fs::remove(temp, ec);
    fs::remove(temp.string() + ".png", ec);
    throw BadInput(
        fmt::format("{}: cannot write the plot (is the directory there and writable?)", path));
  }
}

}  // namespace omnicap::cli
