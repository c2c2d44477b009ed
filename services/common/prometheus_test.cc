#include "services/common/prometheus.h"

#include <gtest/gtest.h>

namespace behact::prometheus {
namespace {

TEST(PrometheusTest, CounterFamilyRendersEveryLabelValue) {
  CounterFamily jobs("status", {"succeeded", "failed"});
  jobs.Increment("failed");
  jobs.Increment("odd \"name\"\\", 2);
  EXPECT_EQ(jobs.Get("failed"), 1u);
  EXPECT_EQ(jobs.Get("never"), 0u);
  std::string out;
  jobs.Render("jobs_total", "Jobs.", &out);
  EXPECT_EQ(out,
            "# HELP jobs_total Jobs.\n# TYPE jobs_total counter\n"
            "jobs_total{status=\"failed\"} 1\n"
            "jobs_total{status=\"odd \\\"name\\\"\\\\\"} 2\n"
            "jobs_total{status=\"succeeded\"} 0\n");
}

TEST(PrometheusTest, SamplesWithSeveralLabelsAreEscaped) {
  std::string out;
  AppendHeader("drops_total", "Drops.", "counter", &out);
  AppendSample("drops_total", {{"topic", "rt/a"}, {"reason", "odd \"r\"\\\n"}}, 3, &out);
  AppendSample("drops_total", {}, 0.5, &out);
  EXPECT_EQ(out,
            "# HELP drops_total Drops.\n# TYPE drops_total counter\n"
            "drops_total{topic=\"rt/a\",reason=\"odd \\\"r\\\"\\\\\\n\"} 3\n"
            "drops_total 0.5\n");
}

TEST(PrometheusTest, HistogramIsCumulative) {
  Histogram h({0.1, 1.0});
  h.Observe(0.05);
  h.Observe(0.5);
  h.Observe(5);
  std::string out;
  h.Render("t_seconds", "Time.", &out);
  EXPECT_NE(out.find("t_seconds_bucket{le=\"0.1\"} 1\n"), std::string::npos) << out;
  EXPECT_NE(out.find("t_seconds_bucket{le=\"1\"} 2\n"), std::string::npos) << out;
  EXPECT_NE(out.find("t_seconds_bucket{le=\"+Inf\"} 3\n"), std::string::npos) << out;
  EXPECT_NE(out.find("t_seconds_count 3\n"), std::string::npos) << out;
}

TEST(PrometheusTest, ValueHasItsHeader) {
  std::string out;
  AppendValue("queue_depth", "Waiting.", "gauge", 3, &out);
  EXPECT_EQ(out, "# HELP queue_depth Waiting.\n# TYPE queue_depth gauge\nqueue_depth 3\n");
}

}  // namespace
}  // namespace behact::prometheus
