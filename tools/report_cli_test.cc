// `behact report`'s line charts: several success series in one CSV, and bad CSVs refused.
#include "tools/report_cli.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>

namespace behact::tools {
namespace {

namespace fs = std::filesystem;

class ReportCurveTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("behact_report_test_" + std::to_string(getpid()));
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  fs::path Write(const std::string& name, const std::string& text) {
    const fs::path p = dir_ / name;
    std::ofstream(p) << text;
    return p;
  }

  int Run(const fs::path& csv, const fs::path& png) {
    std::vector<std::string> args = {"report",     "--dir",          dir_.string(),
                                     "--curve",    csv.string(),     "--curve-out",
                                     png.string(), "--curve-xlabel", "demonstrations per variation"};
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    return ReportMain(int(argv.size()), argv.data());
  }

  fs::path dir_;
};

TEST_F(ReportCurveTest, ChartsEverySuccessColumnAndSkipsCounts) {
  const fs::path csv = Write("data.csv",
                             "demos_per_variation,seen,unseen,seen_episodes\n"
                             "7,0.30,0.20,220\n15,0.46,0.53,220\n45,0.70,\n");
  const fs::path png = dir_ / "data.png";
  ASSERT_EQ(Run(csv, png), 0);
  const cv::Mat img = cv::imread(png.string());
  ASSERT_FALSE(img.empty());
  EXPECT_EQ(img.cols, 640);
  EXPECT_EQ(img.rows, 400);
  // Two series means two line colours (the chart's first two), so the picture is not one line.
  int first = 0, second = 0;
  for (int y = 0; y < img.rows; ++y)
    for (int x = 0; x < img.cols; ++x) {
      const cv::Vec3b p = img.at<cv::Vec3b>(y, x);
      first += p == cv::Vec3b(180, 110, 30);
      second += p == cv::Vec3b(40, 130, 230);
    }
  EXPECT_GT(first, 50);
  EXPECT_GT(second, 50);
}

TEST_F(ReportCurveTest, RefusesBadCsvs) {
  EXPECT_EQ(Run(Write("range.csv", "step,success\n1000,1.5\n"), dir_ / "a.png"), 1);
  EXPECT_EQ(Run(Write("text.csv", "step,success\n1000,high\n"), dir_ / "b.png"), 1);
  EXPECT_EQ(Run(Write("counts.csv", "step,episodes\n1000,40\n"), dir_ / "c.png"), 1);
  EXPECT_EQ(Run(Write("empty.csv", "step,success\n"), dir_ / "d.png"), 1);
  EXPECT_EQ(Run(dir_ / "missing.csv", dir_ / "e.png"), 1);
  EXPECT_FALSE(fs::exists(dir_ / "a.png"));
}

}  // namespace
}  // namespace behact::tools
