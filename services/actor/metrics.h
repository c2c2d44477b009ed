#pragma once
/// The actor service's Prometheus metrics (text exposition format 0.0.4). Thread-safe.

#include <cstdint>
#include <map>
#include <mutex>
#include <string>
#include <vector>

#include "services/common/prometheus.h"

namespace behact::actor {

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
  mutable std::mutex mu_;
  uint64_t requests_ = 0;
  std::map<std::string, uint64_t> failures_;
  int64_t queue_depth_ = 0;
  Histogram batch_sizes_, queue_seconds_, compute_seconds_;
};

}  // namespace behact::actor
