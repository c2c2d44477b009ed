#include "services/actor/metrics.h"

namespace behact::actor {

ActorMetrics::ActorMetrics()
    : batch_sizes_({1, 2, 4, 8, 16, 32, 64}),
      queue_seconds_({0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5}),
      compute_seconds_({0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5}) {}

void ActorMetrics::RecordRequest() {
  std::lock_guard<std::mutex> l(mu_);
  ++requests_;
}
void ActorMetrics::RecordFailure(const std::string& code) {
  std::lock_guard<std::mutex> l(mu_);
  ++failures_[code];
}
void ActorMetrics::RecordBatch(int size, double compute_ms) {
  std::lock_guard<std::mutex> l(mu_);
  batch_sizes_.Observe(size);
  compute_seconds_.Observe(compute_ms / 1000.0);
}
void ActorMetrics::RecordQueueTime(double queue_ms) {
  std::lock_guard<std::mutex> l(mu_);
  queue_seconds_.Observe(queue_ms / 1000.0);
}
void ActorMetrics::SetQueueDepth(int64_t d) {
  std::lock_guard<std::mutex> l(mu_);
  queue_depth_ = d;
}

std::string ActorMetrics::Render() const {
  std::lock_guard<std::mutex> l(mu_);
  std::string out;
  out += "# HELP behact_actor_requests_total Prediction requests received (batch items count one each).\n"
         "# TYPE behact_actor_requests_total counter\n";
  out += "behact_actor_requests_total " + std::to_string(requests_) + "\n";
  out += "# HELP behact_actor_request_failures_total Prediction requests that failed, by status code.\n"
         "# TYPE behact_actor_request_failures_total counter\n";
  if (failures_.empty()) out += "behact_actor_request_failures_total{code=\"invalid_argument\"} 0\n";
  for (const auto& [code, n] : failures_)
    out += "behact_actor_request_failures_total{code=\"" + code + "\"} " + std::to_string(n) + "\n";
  out += "# HELP behact_actor_queue_depth Requests waiting for a batch.\n# TYPE behact_actor_queue_depth gauge\n";
  out += "behact_actor_queue_depth " + std::to_string(queue_depth_) + "\n";
  batch_sizes_.Render("behact_actor_batch_size", "Items per forward pass.", &out);
  queue_seconds_.Render("behact_actor_queue_seconds", "Time a request waited before its batch started.", &out);
  compute_seconds_.Render("behact_actor_compute_seconds", "Time per batch: voxelization, encoding and forward.", &out);
  return out;
}

}  // namespace behact::actor
