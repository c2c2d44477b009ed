#pragma once
/// Dynamic batching across callers: requests wait in a bounded queue until a worker takes up to
/// `max_batch_size` of them, or until the oldest has waited `max_queue_delay_ms`, whichever comes
/// first; the batch then goes through the policy as one forward pass.
///
/// Guarantees: a full queue rejects at Submit with RESOURCE_EXHAUSTED; a request whose deadline
/// has passed when its batch is formed is completed with DEADLINE_EXCEEDED without computing;
/// every submitted request's callback runs exactly once (on a worker thread), also at Shutdown
/// (UNAVAILABLE for the ones still queued when draining runs out of time).
/// Thread safety: Submit may be called from any thread.

#include <chrono>
#include <condition_variable>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

#include "services/actor/metrics.h"
#include "services/actor/policy.h"

namespace behact::actor {

struct BatcherOptions {
  // 8: on the 2-core development VM a batch of 16 costs 3% less per item than one of 8, but with
  // 16 callers it lets two groups of requests merge into one batch, which lowers throughput and
  // doubles the slowest requests' wait (bench_actor). More cores take larger batches.
  int max_batch_size = 8;
  double max_queue_delay_ms = 2.0;
  int max_queue_size = 256;
  int workers = 1;
};

struct RequestTiming {
  double queue_ms = 0;
  double compute_ms = 0;
  int batch_size = 0;
};

struct BatchRequest {
  using Clock = std::chrono::steady_clock;
  Observation observation;
  std::string instruction;
  Clock::time_point deadline = Clock::time_point::max();
  Clock::time_point enqueued;
  std::function<void(const StatusOr<Prediction>&, const RequestTiming&)> done;
};

class DynamicBatcher {
 public:
  using ComputeFn = std::function<std::vector<StatusOr<Prediction>>(const std::vector<PredictInput>&, PredictTiming*)>;

  /// `metrics` may be null; it must outlive the batcher.
  DynamicBatcher(const BatcherOptions& options, ComputeFn compute, ActorMetrics* metrics);
  ~DynamicBatcher();

  /// Takes ownership; RESOURCE_EXHAUSTED (callback not run) when the queue is full, UNAVAILABLE
  /// after Shutdown.
  Status Submit(std::unique_ptr<BatchRequest> request);

  /// Stops accepting, lets the workers drain the queue until `drain_deadline`, then fails the
  /// rest with UNAVAILABLE and joins the workers. Idempotent.
  void Shutdown(std::chrono::steady_clock::time_point drain_deadline);

  size_t queue_size() const;
  const BatcherOptions& options() const { return options_; }

 private:
  void WorkerLoop();

  const BatcherOptions options_;
  ComputeFn compute_;
  ActorMetrics* metrics_;
  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::deque<std::unique_ptr<BatchRequest>> queue_;  // guarded by mu_
  bool stopping_ = false;                            // guarded by mu_
  std::chrono::steady_clock::time_point drain_deadline_ = std::chrono::steady_clock::time_point::max();
  std::vector<std::thread> workers_;
};

}  // namespace behact::actor
