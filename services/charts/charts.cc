#include "services/charts/charts.h"

#include <algorithm>
#include <cmath>
#include <set>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace behact::charts {
namespace {

const cv::Scalar kColours[] = {cv::Scalar(180, 110, 30), cv::Scalar(40, 130, 230), cv::Scalar(60, 160, 60),
                               cv::Scalar(120, 60, 160)};
const cv::Scalar kGrid(225, 225, 225), kInk(20, 20, 20), kAxis(0, 0, 0), kWhite(255, 255, 255);

void Text(cv::Mat& img, const std::string& s, cv::Point p, double scale = 0.45, int thick = 1) {
  cv::putText(img, s, p, cv::FONT_HERSHEY_SIMPLEX, scale, kInk, thick, cv::LINE_AA);
}

std::string Number(double v) {
  char buf[32];
  if (std::fabs(v) >= 100 || v == std::floor(v)) {
    std::snprintf(buf, sizeof(buf), "%.0f", v);
  } else {
    std::snprintf(buf, sizeof(buf), "%.3g", v);
  }
  return buf;
}

Status Write(const std::string& path, const cv::Mat& img) {
  try {
    if (cv::imwrite(path, img)) return Status::Ok();
  } catch (const cv::Exception& e) {
    return InternalError("cannot write " + path + ": " + e.what());
  }
  return InternalError("cannot write " + path);
}

}  // namespace

Status WriteLineChart(const std::string& png_path, const LineChart& chart) {
  std::set<double> xs;
  double ylo = INFINITY, yhi = -INFINITY;
  for (const Series& s : chart.series) {
    for (const auto& [x, y] : s.points) {
      if (!std::isfinite(x) || !std::isfinite(y)) return InvalidArgumentError(png_path + ": a point is not finite");
      if (chart.fraction && !(y >= 0.0 && y <= 1.0)) {
        return InvalidArgumentError(png_path + ": '" + s.label + "' has " + Number(y) + ", outside [0, 1]");
      }
      if (chart.log_y && !(y > 0)) return InvalidArgumentError(png_path + ": a log axis needs y > 0");
      const double v = chart.log_y ? std::log10(y) : y;
      ylo = std::min(ylo, v);
      yhi = std::max(yhi, v);
      xs.insert(x);
    }
  }
  if (xs.empty()) return InvalidArgumentError(png_path + ": no points to draw");
  if (chart.fraction) ylo = 0, yhi = 1;
  if (yhi - ylo < 1e-9) ylo -= 0.5, yhi += 0.5;
  const double xmax = std::max(1.0, *xs.rbegin());
  const int W = 640, H = 400, l = 60, r = 20, t = 40, b = 50;
  cv::Mat img(H, W, CV_8UC3, kWhite);
  auto X = [&](double x) { return l + int((W - l - r) * x / xmax); };
  auto Y = [&](double y) {
    const double v = chart.log_y ? std::log10(y) : y;
    return H - b - int((H - t - b) * (v - ylo) / (yhi - ylo));
  };
  for (int g = 0; g <= 4; ++g) {
    const double v = ylo + (yhi - ylo) * g / 4.0;
    const int y = H - b - (H - t - b) * g / 4;
    cv::line(img, {l, y}, {W - r, y}, kGrid, 1);
    const std::string label = chart.fraction ? std::to_string(25 * g) + "%" : Number(chart.log_y ? std::pow(10, v) : v);
    Text(img, label, {6, y + 4}, 0.4);
  }
  for (size_t k = 0; k < chart.series.size(); ++k) {
    std::vector<std::pair<double, double>> pts = chart.series[k].points;
    std::sort(pts.begin(), pts.end());
    const cv::Scalar colour = kColours[k % 4];
    for (size_t i = 1; i < pts.size(); ++i) {
      cv::line(img, {X(pts[i - 1].first), Y(pts[i - 1].second)}, {X(pts[i].first), Y(pts[i].second)}, colour, 2,
               cv::LINE_AA);
    }
    if (pts.size() <= 40) {
      for (const auto& p : pts) cv::circle(img, {X(p.first), Y(p.second)}, 4, colour, cv::FILLED);
    }
    if (chart.series.size() > 1) {
      const int ly = t + 8 + 18 * int(k);
      cv::rectangle(img, {W - r - 170, ly - 9}, {W - r - 158, ly + 1}, colour, cv::FILLED);
      Text(img, chart.series[k].label, {W - r - 152, ly}, 0.4);
    }
  }
  if (chart.label_points_x) {
    for (double x : xs) Text(img, Number(x), {X(x) - 14, H - b + 18}, 0.38);
  } else {
    Text(img, Number(xmax), {X(xmax) - 40, H - b + 18}, 0.38);
  }
  cv::line(img, {l, H - b}, {W - r, H - b}, kAxis, 1);
  Text(img, chart.x_label, {W / 2 - 4 * int(chart.x_label.size()), H - 12}, 0.45);
  Text(img, chart.title, {l, 24}, 0.5);
  return Write(png_path, img);
}

Status WriteBarChart(const std::string& png_path, const BarChart& chart) {
  size_t groups = 0;
  for (const BarPanel& p : chart.panels) {
    groups = std::max(groups, p.groups.size());
    for (const auto& series : p.values) {
      for (double v : series) {
        if (!std::isnan(v) && !(v >= 0.0 && v <= 1.0)) {
          return InvalidArgumentError(png_path + ": a bar's value " + Number(v) + " is outside [0, 1]");
        }
      }
    }
  }
  if (chart.panels.empty() || groups == 0) return InvalidArgumentError(png_path + ": no bars to draw");
  const int panel_h = 300, top = 40, left = 50, group_w = 80, W = left + group_w * int(groups) + 20;
  const int H = top + int(chart.panels.size()) * (panel_h + 70) + 10;
  cv::Mat img(H, W, CV_8UC3, kWhite);
  Text(img, chart.title, {left, 22}, 0.55, 1);
  for (size_t s = 0; s < chart.series_labels.size(); ++s) {
    const int x = W - 110, y = 14 + 16 * int(s);
    cv::rectangle(img, {x, y - 9}, {x + 12, y + 1}, kColours[s % 4], cv::FILLED);
    Text(img, chart.series_labels[s], {x + 18, y});
  }
  const int bar_w = std::max(6, (group_w - 16) / int(std::max<size_t>(1, chart.series_labels.size())));
  for (size_t pi = 0; pi < chart.panels.size(); ++pi) {
    const BarPanel& panel = chart.panels[pi];
    const int y0 = top + int(pi) * (panel_h + 70) + 20, y1 = y0 + panel_h;
    Text(img, panel.title, {left, y0 - 6}, 0.5);
    for (int g = 0; g <= 4; ++g) {
      const int y = y1 - panel_h * g / 4;
      cv::line(img, {left, y}, {W - 20, y}, kGrid, 1);
      Text(img, std::to_string(25 * g) + "%", {4, y + 4}, 0.38);
    }
    for (size_t g = 0; g < panel.groups.size(); ++g) {
      const int gx = left + int(g) * group_w + 8;
      for (size_t s = 0; s < panel.values.size(); ++s) {
        const double v = g < panel.values[s].size() ? panel.values[s][g] : NAN;
        if (std::isnan(v)) continue;
        const int h = int(panel_h * v + 0.5);
        cv::rectangle(img, {gx + int(s) * bar_w, y1 - std::max(h, 1)}, {gx + int(s + 1) * bar_w - 2, y1},
                      kColours[s % 4], cv::FILLED);
      }
      const bool bold = g < panel.emphasised.size() && panel.emphasised[g];
      Text(img, panel.groups[g], {gx, y1 + 16}, 0.38, bold ? 2 : 1);
    }
    cv::line(img, {left, y1}, {W - 20, y1}, kAxis, 1);
  }
  return Write(png_path, img);
}

}  // namespace behact::charts
