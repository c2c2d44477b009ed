#include "services/charts/charts.h"

#include <cmath>
#include <filesystem>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

namespace behact::charts {
namespace {

// Pixels that are neither white nor grey: the series' ink.
int ColouredPixels(const std::string& path) {
  const cv::Mat img = cv::imread(path, cv::IMREAD_COLOR);
  int n = 0;
  for (int y = 0; y < img.rows; ++y) {
    for (int x = 0; x < img.cols; ++x) {
      const cv::Vec3b p = img.at<cv::Vec3b>(y, x);
      n += std::abs(int(p[0]) - int(p[2])) > 60;
    }
  }
  return n;
}

TEST(ChartsTest, LineChartDrawsEachSeries) {
  const std::string path = ::testing::TempDir() + "/charts_line.png";
  LineChart c;
  c.title = "success against steps";
  c.x_label = "step";
  c.series = {{"a", {{0, 0.1}, {500, 0.5}, {1000, 0.9}}}};
  ASSERT_TRUE(WriteLineChart(path, c).ok());
  const int one = ColouredPixels(path);
  EXPECT_GT(one, 100);
  c.series.push_back({"b", {{0, 0.9}, {1000, 0.2}}});
  ASSERT_TRUE(WriteLineChart(path, c).ok());
  EXPECT_GT(ColouredPixels(path), one + 100);
}

TEST(ChartsTest, LogAxisForLosses) {
  const std::string path = ::testing::TempDir() + "/charts_log.png";
  LineChart c;
  c.fraction = false;
  c.log_y = true;
  c.series = {{"loss", {{1, 10.0}, {2, 1.0}, {3, 0.1}}}};
  EXPECT_TRUE(WriteLineChart(path, c).ok());
  c.series[0].points.push_back({4, 0.0});
  EXPECT_EQ(WriteLineChart(path, c).code(), StatusCode::kInvalidArgument);
}

TEST(ChartsTest, BadInputIsRefused) {
  const std::string path = ::testing::TempDir() + "/charts_bad.png";
  LineChart empty;
  EXPECT_EQ(WriteLineChart(path, empty).code(), StatusCode::kInvalidArgument);
  LineChart out_of_range;
  out_of_range.series = {{"a", {{0, 1.5}}}};
  EXPECT_EQ(WriteLineChart(path, out_of_range).code(), StatusCode::kInvalidArgument);
  BarChart bars;
  EXPECT_EQ(WriteBarChart(path, bars).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(WriteLineChart("/no/such/dir/x.png", LineChart{"t", "x", {{"a", {{0, 0.5}}}}}).code(),
            StatusCode::kInternal);
}

TEST(ChartsTest, BarChartSkipsMissingBars) {
  const std::string path = ::testing::TempDir() + "/charts_bars.png";
  BarChart c;
  c.title = "Table I";
  c.series_labels = {"BehAct", "PerAct"};
  c.panels = {{"seen", {"Put in", "Average"}, {false, true}, {{0.9, 0.8}, {0.5, NAN}}}};
  ASSERT_TRUE(WriteBarChart(path, c).ok());
  EXPECT_GT(ColouredPixels(path), 500);
}

}  // namespace
}  // namespace behact::charts
