#pragma once
/// The gateway's Prometheus metrics: HTTP requests by code, jobs by outcome, step and
/// planning latencies (histograms, seconds), service failures by service. Thread-safe.

#include <cstdint>
#include <string>
#include <vector>

#include "services/common/prometheus.h"

namespace behact::gateway {

using prometheus::CounterFamily;
using prometheus::Histogram;

/// One of the robot bridge's counters of refused DDS samples (RobotBridge.GetStats).
struct BridgeDrop {
  std::string topic;
  std::string reason;
  uint64_t count = 0;
};

class Metrics {
 public:
  void CountHttp(int status_code);
  void CountJob(const std::string& terminal_status);
  void CountServiceFailure(const std::string& service);
  Histogram& step_seconds() { return step_seconds_; }
  Histogram& plan_seconds() { return plan_seconds_; }
  Histogram& job_seconds() { return job_seconds_; }

  /// Prometheus text exposition (version 0.0.4); `queued` and `running` are gauges.
  std::string Render(int64_t queued, int64_t running) const;
  /// Appends the bridge's counters as behact_bridge_samples_dropped_total{topic, reason}
  /// (the family's header alone when there are none or the bridge did not answer).
  static void RenderBridgeDrops(const std::vector<BridgeDrop>& drops, std::string* out);

 private:
  CounterFamily http_{"code"};
  CounterFamily jobs_{"status", {"succeeded", "executed", "failed", "cancelled"}};
  CounterFamily service_failures_{"service"};
  // Seconds, from half a millisecond to five seconds.
  static std::vector<double> SecondsBounds() {
    return {0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 5.0};
  }
  Histogram step_seconds_{SecondsBounds()}, plan_seconds_{SecondsBounds()}, job_seconds_{SecondsBounds()};
};

}  // namespace behact::gateway
