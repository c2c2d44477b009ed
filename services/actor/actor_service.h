#pragma once
/// The gRPC Actor service (proto/behact/v1/actor.proto) over a Policy, with dynamic batching
/// across callers, per-item errors, deadlines and Prometheus metrics.
///
/// Predict: malformed observations fail with INVALID_ARGUMENT before queueing; a full queue with
/// RESOURCE_EXHAUSTED; an expired deadline with DEADLINE_EXCEEDED (dropped before compute).
/// PredictBatch: every item is queued on its own and fails on its own (PredictResponse.error);
/// the call itself succeeds. Handlers never block: completions run on the batcher's workers, a
/// ReloadModel's load on a thread of its own.
///
/// The served model (policy and name) is one shared value: each batch takes it once, so a batch
/// runs wholly on one model; Reload replaces it between batches and the old policy is freed when
/// the last batch holding it ends.

#include <chrono>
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
  /// Shares ownership of `policy` with the batches that run on it. `model_path` is what an empty
  /// reload path reloads (the --model list; empty for random weights, which then refuse it).
  ActorService(std::shared_ptr<Policy> policy, const BatcherOptions& options, std::string model_name,
               std::string model_path = "");
  ~ActorService();

  grpc::Service* grpc_service();
  ActorMetrics& metrics();
  DynamicBatcher& batcher();
  /// Drains queued requests until `drain_deadline`; call after the gRPC server's Shutdown.
  void Shutdown(std::chrono::steady_clock::time_point drain_deadline);

  /// Loads `path` (a checkpoint, a run directory or PATH,PATH,... for an ensemble, resolved from
  /// the project root; empty: the path served now) for the served cell, with the served
  /// translation decode, and swaps it in. Blocks for the load; reloads run one at a time; any
  /// thread. On failure the served model stays and the status names the path: NOT_FOUND,
  /// INVALID_ARGUMENT (another cell's bounds or rotation resolution, a bad preset), DATA_LOSS.
  Status Reload(const std::string& path);

  /// The served model's name (its path after a reload) and policy.
  std::string model_name() const;
  std::shared_ptr<Policy> policy() const;

 private:
  std::unique_ptr<ActorServiceImpl> impl_;
};

/// OK when the checkpoint at `path` (a file or RUN_DIR) was written for `cell`'s bounds and
/// rotation resolution, or records neither; INVALID_ARGUMENT naming the path and what differs.
/// Read errors as ReadCheckpointFile's.
Status CheckCheckpointCell(const std::string& path, const CellConfig& cell);

}  // namespace behact::actor
