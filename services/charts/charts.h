#pragma once
/// PNG charts for results and training curves: line charts (Fig. 3, training curves, success
/// against data) and grouped bar charts (Table I by task family). The one home for drawing;
/// OpenCV renders, callers pass plain numbers. Thread-compatible.

#include <string>
#include <utility>
#include <vector>

#include "services/common/status.h"

namespace behact::charts {

struct Series {
  std::string label;
  std::vector<std::pair<double, double>> points;  ///< (x, y); drawn in x order
};

struct LineChart {
  std::string title;
  std::string x_label;
  std::vector<Series> series;
  /// true: y is a fraction in [0, 1], gridlines at 0/25/50/75/100%; false: y from the data's
  /// range (log10 when log_y, for losses).
  bool fraction = true;
  bool log_y = false;
  bool label_points_x = true;  ///< write each point's x under the axis (few points); else only the last
};

/// INVALID_ARGUMENT when there is no point (or a fraction outside [0, 1], or log_y with y <= 0),
/// INTERNAL naming the path when it cannot be written.
Status WriteLineChart(const std::string& png_path, const LineChart& chart);

struct BarPanel {
  std::string title;
  std::vector<std::string> groups;          ///< x labels
  std::vector<bool> emphasised;             ///< per group: label in bold (e.g. "Average"); may be empty
  std::vector<std::vector<double>> values;  ///< [series][group] fractions in [0, 1]; NaN = no bar
};

struct BarChart {
  std::string title;
  std::vector<std::string> series_labels;  ///< the legend, one colour each
  std::vector<BarPanel> panels;            ///< stacked vertically
};

/// Errors as WriteLineChart.
Status WriteBarChart(const std::string& png_path, const BarChart& chart);

}  // namespace behact::charts
