#include "services/actor/metrics.h"

namespace behact::actor {

ActorMetrics::ActorMetrics()
    : batch_sizes_({1, 2, 4, 8, 16, 32, 64}),
      queue_seconds_({0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5}),
      compute_seconds_({0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5}) {}

void ActorMetrics::RecordRequest() { ++requests_; }

void ActorMetrics::RecordFailure(const std::string& code) { failures_.Increment(code); }

void ActorMetrics::RecordBatch(int size, double compute_ms) {
  batch_sizes_.Observe(size);
  compute_seconds_.Observe(compute_ms / 1000.0);
}

void ActorMetrics::RecordQueueTime(double queue_ms) { queue_seconds_.Observe(queue_ms / 1000.0); }

void ActorMetrics::SetQueueDepth(int64_t d) { queue_depth_ = d; }

std::string ActorMetrics::Render() const {
  std::string out;
  prometheus::AppendValue("behact_actor_requests_total", "Prediction requests received (batch items count one each).",
                          "counter", double(requests_.load()), &out);
  failures_.Render("behact_actor_request_failures_total", "Prediction requests that failed, by status code.", &out);
  prometheus::AppendValue("behact_actor_queue_depth", "Requests waiting for a batch.", "gauge",
                          double(queue_depth_.load()), &out);
  batch_sizes_.Render("behact_actor_batch_size", "Items per forward pass.", &out);
  queue_seconds_.Render("behact_actor_queue_seconds", "Time a request waited before its batch started.", &out);
  compute_seconds_.Render("behact_actor_compute_seconds", "Time per batch: voxelization, encoding and forward.", &out);
  return out;
}

}  // namespace behact::actor
