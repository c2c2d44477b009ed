#pragma once
/// The command-job orchestrator: plans a command through the brain, then runs each
/// behavior as Observe (robot bridge) -> act (actor Predict, or the simulator's scripted
/// expert) -> Execute (robot bridge). One job executes at a time (one arm); the others
/// wait in a bounded FIFO queue. Every gRPC call has a deadline; a failed call ends the
/// job with a reason that names the service ("actor: Predict failed (unavailable): ...").
///
/// Thread safety: all public methods may be called from any thread. One worker thread
/// runs the jobs. Every change is written to the JobStore before waiters are notified.

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "gateway/job.h"
#include "gateway/job_store.h"
#include "gateway/metrics.h"
#include "services/common/grpc_security.h"
#include "services/common/status.h"

namespace behact::gateway {

/// Addresses ("127.0.0.1:50051") of the services; an empty sim address means none.
struct Endpoints {
  std::string brain;
  std::string actor;
  std::string bridge;
  std::string sim;
};

struct OrchestratorOptions {
  Endpoints endpoints;
  ActionSource action_source = ActionSource::kActor;
  /// Jobs that may wait behind the running one; Submit answers RESOURCE_EXHAUSTED beyond it.
  int queue_capacity = 16;
  /// Per-call deadlines, milliseconds.
  int plan_deadline_ms = 5000;
  int observe_deadline_ms = 3000;
  int predict_deadline_ms = 20000;
  int expert_deadline_ms = 5000;
  int execute_deadline_ms = 60000;
  int reset_deadline_ms = 20000;
  int health_deadline_ms = 300;
  /// When set, SimControl.ResetScene(variation, seed) runs before every job.
  std::string reset_scene_variation;
  uint64_t seed = 0;
  /// When set, every job whose actions came from the expert is recorded here as an episode
  /// of `behact-demos/1` (HG-DAgger corrections; see gateway/README.md).
  std::string corrections_dir;
  /// When set, the bridge records every job that executes (from before its first step to its
  /// end) as `<record_dir>/<job id>.mcap` (StartRecording / StopRecording); the bridge must be
  /// allowed to write there (its own --record-dir). The job is ended only once the file is closed.
  std::string record_dir;
  int recording_deadline_ms = 10000;
  /// TLS and the shared token for the calls to the services (default: insecure, no token).
  grpc_security::Credentials grpc_credentials;
};

/// The brain's answer to a plan request.
struct PlanResult {
  /// false when the library cannot express the command; `infeasible_reason` says why and
  /// `behaviors` is empty.
  bool feasible = true;
  std::string infeasible_reason;
  std::vector<std::string> behaviors;
  std::string planner;
  nlohmann::json context = nlohmann::json::array();  ///< [{id, kind, text, score}]
  double latency_ms = 0;
  std::string fallback_reason;
  double confidence = 0;                    ///< the planner's, 0..1 (0: not estimated)
  std::vector<std::string> candidates;      ///< "did you mean ..." commands, best first
  std::vector<std::string> not_understood;  ///< words no part of the plan uses
  std::string rationale;                    ///< which example each part was aligned with
};

/// How the brain planned a command, as a job records it (JobRecord::plan) and /v1/plan answers it: confidence,
/// rationale and the fallback reason of a plan; the "did you mean" candidates of an infeasible command; the words no
/// part of the plan used.
nlohmann::json PlanDetailJson(const PlanResult& plan);

/// The latest camera image from the bridge, PNG-encoded.
struct CameraImage {
  std::string png;
  std::string camera_name;
  int64_t stamp_ns = 0;
};

/// Most steps a command-conditioned job may ask for.
inline constexpr int kMaxCommandSteps = 32;

struct Clients;  // the gRPC stubs (gateway/clients.h), kept out of this header

class Orchestrator {
 public:
  Orchestrator(OrchestratorOptions options, JobStore* store, Metrics* metrics);
  ~Orchestrator();
  Orchestrator(const Orchestrator&) = delete;
  Orchestrator& operator=(const Orchestrator&) = delete;

  /// Starts the worker thread.
  void Start();
  /// Stops accepting jobs, lets the running one finish for up to `drain`, then cancels it
  /// and every queued job ("gateway shutting down"), and joins the worker.
  void Stop(std::chrono::milliseconds drain = std::chrono::milliseconds(10000));

  /// Queues a job. `source` overrides the configured action source for this job;
  /// `command_steps` is the number of steps of a Conditioning::kCommand job.
  /// INVALID_ARGUMENT for empty text (or the expert without a sim, or command conditioning
  /// with steps outside [1, kMaxCommandSteps] or with the expert, which acts per behavior);
  /// RESOURCE_EXHAUSTED when the queue is full; UNAVAILABLE while stopping. Returns the job id.
  StatusOr<std::string> Submit(const std::string& text, bool dry_run, std::optional<ActionSource> source = std::nullopt,
                               Conditioning conditioning = Conditioning::kBehavior, int command_steps = 0);
  /// NOT_FOUND for an unknown id.
  StatusOr<JobRecord> Get(const std::string& id);
  StatusOr<std::vector<JobRecord>> List(int limit);
  /// Cancels a queued or running job (a running one stops the arm and ends `cancelled`).
  /// NOT_FOUND for unknown ids, FAILED_PRECONDITION for jobs already finished.
  Status Cancel(const std::string& id);
  /// Blocks until job `id` has a version above `after_version`, it is terminal, the
  /// orchestrator stops, or `timeout` passes; returns the current snapshot.
  StatusOr<JobRecord> WaitForUpdate(const std::string& id, int64_t after_version, std::chrono::milliseconds timeout);
  /// Blocks until any job changed after `after_seq` (a value this returned before; 0 at first), the
  /// orchestrator stops, or `timeout` passes; returns the current change sequence number. One thread
  /// can follow every job with it (the HTTP event streams' pump).
  int64_t WaitForAnyUpdate(int64_t after_seq, std::chrono::milliseconds timeout);

  /// Plans without executing. A result with `feasible` false when the library cannot
  /// express the command; INVALID_ARGUMENT for bad text; the brain's other errors name it.
  StatusOr<PlanResult> Plan(const std::string& text);
  /// The brain's behavior library as [{name, effect, restrictions}].
  StatusOr<nlohmann::json> ListBehaviors();
  /// The bridge's latest camera frame as PNG (cached for 200 ms).
  StatusOr<CameraImage> LatestCamera();
  /// Health of each configured service, and of the arm behind the bridge (its Observe answers
  /// with fresh joint states and camera frames): {"brain": true, "arm": false, ...}.
  std::map<std::string, bool> ServiceHealth();
  /// The bridge's counters of refused DDS samples (GetStats, with the health-check deadline);
  /// the bridge's error, naming it, when it does not answer.
  StatusOr<std::vector<BridgeDrop>> BridgeSampleDrops();

  /// What a job needs (the names of ServiceHealth): brain, bridge, arm, the actor (actor
  /// source) and the sim whenever one is configured (expert, scene reset, success check).
  std::vector<std::string> RequiredServices() const;

  int64_t queued() const;
  int64_t running() const;
  bool stopping() const;

 private:
  struct Live {
    JobRecord job;
    bool cancel_requested = false;
  };
  class JobRun;  // one job's named steps (job_run.cc)

  void WorkerLoop();
  /// Runs a queued job to its end: reset, plan, each step (observe, act, execute), finish.
  void RunJob(const std::string& id);
  /// Applies `fn` to the live job, bumps its version, persists it and notifies waiters.
  void Update(const std::string& id, const std::function<void(JobRecord&)>& fn);
  bool CancelRequested(const std::string& id);
  void FinishCancelled(const std::string& id, const std::string& message);
  /// Ends the job failed with `error`, also on step `step_index` when it is one.
  void Fail(const std::string& id, const ErrorInfo& error, int step_index);
  void Fail(const std::string& id, const Status& status, int step_index);
  /// Applies `terminal` (which ends the job). When the job is being recorded, the recording is
  /// stopped first, annotated with the job as it ends, and a failure to close it is the job's
  /// recording_error: a client that sees the job ended finds its recording complete.
  void Finalize(const std::string& id, const std::function<void(JobRecord&)>& terminal);
  /// StopRecording on the bridge with `job`'s JSON on /behact/job and its plan on /behact/plan.
  Status StopRecording(const JobRecord& job);
  void EvictOldLocked();
  Status ProbeSim();
  /// OK when the bridge's Observe answers within the health-check deadline.
  Status ProbeArm();
  void RememberFrame(const void* observe_response);
  void RememberFrameLocked(const void* observe_response);  // camera_mu_ held

  OrchestratorOptions options_;
  JobStore* store_;
  Metrics* metrics_;
  std::unique_ptr<Clients> clients_;

  mutable std::mutex mu_;
  std::condition_variable cv_;        // job changes and queue arrivals
  int64_t update_seq_ = 0;            // bumped by every job change (WaitForAnyUpdate)
  std::map<std::string, Live> live_;  // recent jobs by id
  std::deque<std::string> finished_order_;
  std::deque<std::string> queue_;
  std::string running_id_;
  std::string recording_id_;      // the job whose recording is open on the bridge
  void* current_call_ = nullptr;  // grpc::ClientContext* of the call in flight
  bool stopping_ = false;
  bool started_ = false;
  std::thread worker_;

  std::mutex camera_mu_;
  CameraImage camera_cache_;
  // The latest raw frame seen by a job step (encoded lazily by LatestCamera).
  std::vector<uint8_t> camera_rgb_;
  int camera_width_ = 0, camera_height_ = 0;
  std::string camera_name_;
  int64_t camera_stamp_ns_ = 0;
  bool camera_dirty_ = false;
  std::chrono::steady_clock::time_point camera_time_{};
};

}  // namespace behact::gateway
