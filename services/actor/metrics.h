#pragma once
/// The actor service's Prometheus metrics (text exposition format 0.0.4). Thread-safe.

#include <atomic>
#include <cstdint>
#include <string>

#include "services/common/prometheus.h"

namespace behact::actor {

using prometheus::CounterFamily;
using prometheus::Histogram;

class ActorMetrics {
 public:
  ActorMetrics();
  void RecordRequest();
  /// `code` is a snake_case status code name, e.g. "invalid_argument".
  void RecordFailure(const std::string& code);
  void RecordBatch(int size, double compute_ms);
  void RecordQueueTime(double queue_ms);
  void SetQueueDepth(int64_t depth);
  std::string Render() const;

 private:
  std::atomic<uint64_t> requests_{0};
  CounterFamily failures_{"code", {"invalid_argument"}};
  std::atomic<int64_t> queue_depth_{0};
  Histogram batch_sizes_, queue_seconds_, compute_seconds_;
};

}  // namespace behact::actor
