#pragma once
/// The gRPC Actor service (proto/behact/v1/actor.proto) over a Policy, with dynamic batching
/// across callers, per-item errors, deadlines and Prometheus metrics.
///
/// Predict: malformed observations fail with INVALID_ARGUMENT before queueing; a full queue with
/// RESOURCE_EXHAUSTED; an expired deadline with DEADLINE_EXCEEDED (dropped before compute).
/// PredictBatch: every item is queued on its own and fails on its own (PredictResponse.error);
/// the call itself succeeds. Handlers never block: completions run on the batcher's workers.

#include <memory>
#include <string>

#include "services/actor/batcher.h"
#include "services/actor/metrics.h"
#include "services/actor/policy.h"

namespace grpc {
class Service;
}

namespace behact::actor {

class ActorServiceImpl;

class ActorService {
 public:
  /// `policy` must outlive the service.
  ActorService(Policy* policy, const BatcherOptions& options, std::string model_name);
  ~ActorService();

  grpc::Service* grpc_service();
  ActorMetrics& metrics();
  DynamicBatcher& batcher();
  /// Drains queued requests until `drain_deadline`; call after the gRPC server's Shutdown.
  void Shutdown(std::chrono::steady_clock::time_point drain_deadline);

 private:
  std::unique_ptr<ActorServiceImpl> impl_;
};

}  // namespace behact::actor
