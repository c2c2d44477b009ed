#pragma once
/// The command-job orchestrator: plans a command through the brain, then runs each
/// behavior as Observe (robot bridge) -> act (actor Predict, or the simulator's scripted
/// expert) -> Execute (robot bridge). The gateway drives one or more cells (an arm with its
/// bridge, and its simulator when simulated); each cell executes one job at a time. Jobs wait in
/// the store's bounded FIFO queue; a worker per cell claims the next one the cell may run, with a
/// lease on the cell (gateway/job_store.h). With a shared store (PostgreSQL), any gateway may run
/// any job, and a job whose gateway stops renewing its lease is failed by another within the
/// lease timeout. Every gRPC call has a deadline; a failed call ends the job with a reason that
/// names the service ("actor: Predict failed (unavailable): ...").
///
/// Thread safety: all public methods may be called from any thread. One worker thread per cell
/// runs its jobs and, while idle, probes its arm; one more renews leases, fails expired ones and
/// follows other gateways' changes. Every change is written to the JobStore before waiters are notified.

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
#include "gateway/knowledge_request.h"
#include "gateway/metrics.h"
#include "services/common/grpc_security.h"
#include "services/common/status.h"

namespace behact {
struct CellConfig;  // services/common/cell_config.h
}  // namespace behact

namespace behact::gateway {

/// Addresses ("127.0.0.1:50051") of the services; an empty sim address means none. The actor's
/// may list several replicas ("HOST:PORT,HOST:PORT") or be a gRPC name ("dns:///actor:50052"):
/// calls are balanced over every address (gateway/clients.h).
struct Endpoints {
  std::string brain;
  std::string actor;
  std::string bridge;
  std::string sim;
};

/// One cell the gateway drives: its name and the addresses of its bridge and simulator.
struct CellEndpoint {
  std::string name;
  std::string bridge;
  std::string sim;  ///< "" for a real arm
};

/// The cell of a gateway started without a cell list (its --bridge and --sim).
inline constexpr char kDefaultCell[] = "default";

struct OrchestratorOptions {
  /// The brain and actor, and (without `cells`) the one cell's bridge and sim.
  Endpoints endpoints;
  /// The cells this gateway drives; empty: one cell named kDefaultCell at endpoints.bridge/sim.
  std::vector<CellEndpoint> cells;
  /// This gateway's name in leases and job records; unique within a fleet.
  std::string gateway_id = "gateway";
  /// A cell lease not renewed for this long has expired (the job is failed by another gateway).
  int lease_timeout_ms = 5000;
  /// How often the lease thread ticks (renewals, expiries, other gateways' changes), and how long
  /// an idle worker of a shared store waits before it looks at the queue again.
  int poll_interval_ms = 250;
  /// How often an idle cell's arm is probed for its state in the registry.
  int cell_probe_interval_ms = 2000;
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
  /// A supervised job's step not decided within this long fails the job, naming the step.
  int supervision_timeout_ms = 600000;
  /// The cell file (configs/cell.json): its workspace bounds and voxel grid turn an operator's
  /// pixel or point into a voxel and a proposal into a tool position. Without it supervised jobs
  /// are refused at submit. Shared, read-only.
  std::shared_ptr<const CellConfig> cell_config;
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

/// What became of an operator's decision (Orchestrator::Decide).
struct DecisionOutcome {
  /// "accepted" (the step goes on with it), "refused" (`reason` says why; the job keeps waiting)
  /// or "submitted" (stored; the gateway running the job has not judged it yet).
  std::string verdict;
  std::string reason;
  int64_t decision_id = 0;
};

struct Clients;  // the gRPC stubs (gateway/clients.h), kept out of this header

class Orchestrator {
 public:
  Orchestrator(OrchestratorOptions options, JobStore* store, Metrics* metrics);
  ~Orchestrator();
  Orchestrator(const Orchestrator&) = delete;
  Orchestrator& operator=(const Orchestrator&) = delete;

  /// Stops accepting jobs, lets the running ones finish for up to `drain`, then cancels them
  /// (and, with an unshared store, every queued job: "gateway shutting down"; with a shared one
  /// the queue stays for the other gateways), and joins the threads.
  void Stop(std::chrono::milliseconds drain = std::chrono::milliseconds(10000));

  /// Registers the cells in the store and starts the workers. The store's error when it
  /// cannot register them.
  Status Start();
  /// Queues a job. `source` overrides the configured action source for this job;
  /// `command_steps` is the number of steps of a Conditioning::kCommand job; `cell` names the
  /// cell to run on ("" for any free one).
  /// INVALID_ARGUMENT for empty text (or the expert without a sim, or command conditioning
  /// with steps outside [1, kMaxCommandSteps] or with the expert, which acts per behavior);
  /// NOT_FOUND for an unknown cell, FAILED_PRECONDITION for a busy one (running or waited for);
  /// RESOURCE_EXHAUSTED when the queue is full; UNAVAILABLE while stopping. Returns the job id.
  StatusOr<std::string> Submit(const std::string& text, bool dry_run, std::optional<ActionSource> source = std::nullopt,
                               Conditioning conditioning = Conditioning::kBehavior, int command_steps = 0,
                               const std::string& cell = "", bool supervised = false);
  /// An operator's decision (a POST .../decision body) on step `step` (1-based) of a job that
  /// awaits the operator, from any gateway: stored, then judged by the gateway running the job
  /// (at once when that is this one, else within its poll interval); waits for the verdict for a
  /// few poll intervals. NOT_FOUND for an unknown job or a step that is not the pending one,
  /// FAILED_PRECONDITION for a job not awaiting the operator, INVALID_ARGUMENT for a malformed body.
  StatusOr<DecisionOutcome> Decide(const std::string& id, int step, const std::string& body);
  /// Turns a running (or queued) unsupervised actor job into a supervised one from its next step
  /// on; the motion in progress finishes. NOT_FOUND for an unknown id, FAILED_PRECONDITION for a
  /// finished or expert-sourced job.
  Status Interrupt(const std::string& id);
  /// The first camera's image of the observation pending step `step` (1-based) of job `id` saw,
  /// as PNG; held by the gateway running the job. NOT_FOUND otherwise.
  StatusOr<std::string> PendingObservationPng(const std::string& id, int step);
  /// NOT_FOUND for an unknown id.
  StatusOr<JobRecord> Get(const std::string& id);
  StatusOr<std::vector<JobRecord>> List(int limit);
  /// Cancels a queued or running job (a running one stops the arm and ends `cancelled`; one
  /// running on another gateway is cancelled by it at its next lease renewal).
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
  /// Adds `document` to the brain's knowledge base (persisted by the brain; plans use it at
  /// once) and returns its id. The brain's refusals keep their code and message:
  /// INVALID_ARGUMENT (a malformed document, an example naming a behavior the library lacks),
  /// ALREADY_EXISTS (a behavior name the library has); its other errors name it ("brain:
  /// AddDocument ..."). Deadline: plan_deadline_ms.
  StatusOr<std::string> AddDocument(const KnowledgeDocument& document);
  /// The brain's documents of `kind` ("" for every kind), in the brain's order.
  StatusOr<std::vector<KnowledgeDocument>> ListDocuments(const std::string& kind);
  /// Removes document `id` from the brain's knowledge base; NOT_FOUND for an unknown id.
  Status RemoveDocument(const std::string& id);
  /// The latest camera frame of `cell`'s bridge ("": this gateway's first cell) as PNG (cached
  /// for 200 ms). NOT_FOUND for a cell this gateway does not drive.
  StatusOr<CameraImage> LatestCamera(const std::string& cell = "");
  /// Health of each configured service, and of the arm behind the bridge (its Observe answers
  /// with fresh joint states and camera frames): {"brain": true, "arm": false, ...}. With several
  /// cells, "bridge", "arm" and "sim" are true when any cell has them, and "<name>/bridge",
  /// "<name>/arm", "<name>/sim" tell each cell's; with a shared store, "database" too.
  std::map<std::string, bool> ServiceHealth();
  /// The bridges' counters of refused DDS samples (GetStats, with the health-check deadline);
  /// the first bridge's error, naming it, when none answers.
  StatusOr<std::vector<BridgeDrop>> BridgeSampleDrops();
  /// Every cell of the registry (this gateway's and the fleet's), by name.
  StatusOr<std::vector<CellRecord>> ListCells();

  /// What a job needs (the names of ServiceHealth): brain, bridge, arm, the actor (actor
  /// source), the sim whenever one is configured (expert, scene reset, success check), and the
  /// database when it is shared.
  std::vector<std::string> RequiredServices() const;
  const std::string& gateway_id() const { return options_.gateway_id; }

  int64_t queued() const;
  int64_t running() const;
  bool stopping() const;

 private:
  /// One arm this gateway drives, with its worker and what its running job needs.
  struct Cell {
    CellEndpoint endpoint;
    std::unique_ptr<Clients> clients;
    std::thread worker;
    // Guarded by the orchestrator's mu_:
    std::string running_id;         // the job this gateway runs on the cell
    std::string recording_id;       // the job whose recording is open on the bridge
    void* current_call = nullptr;   // grpc::ClientContext* of the call in flight
    std::chrono::steady_clock::time_point next_probe{};  // the worker's alone
    // The latest camera frame (camera_mu):
    std::mutex camera_mu;
    CameraImage camera_cache;
    std::vector<uint8_t> camera_rgb;  // the latest raw frame seen (encoded lazily by LatestCamera)
    int camera_width = 0, camera_height = 0;
    std::string camera_name;
    int64_t camera_stamp_ns = 0;
    bool camera_dirty = false;
    std::chrono::steady_clock::time_point camera_time{};
  };
  struct Live {
    JobRecord job;
    Cell* cell = nullptr;
    bool cancel_requested = false;
    std::string store_error;  // the last write of the job the store refused or could not take
    bool interrupt_requested = false;  // supervise from the next step on
    int pending_step = 0;              // 1-based step awaiting the operator; 0 for none
    std::string pending_png;           // its observation's first camera image
  };
  class JobRun;  // one job's named steps (job_run.cc)

  void WorkerLoop(Cell* cell);
  /// Renews this gateway's leases, fails other gateways' expired ones and notices other
  /// gateways' changes, every poll interval. (Each idle worker probes its own cell's arm.)
  void LeaseLoop();
  void RenewLeases();
  /// Runs a claimed job to its end: reset, plan, each step (observe, act, execute), finish.
  void RunJob(Cell* cell, const std::string& id);
  /// Applies `fn` to the live job, bumps its version, persists it and notifies waiters.
  void Update(const std::string& id, const std::function<void(JobRecord&)>& fn);
  /// Cancels the job running on `cell` here: sets the flag, aborts the call, stops the arm.
  void CancelRunning(Cell* cell, const std::string& id, bool stop_arm);
  bool CancelRequested(const std::string& id);
  /// The store's error for the job's last write, "" when it took it.
  std::string StoreError(const std::string& id);
  void FinishCancelled(const std::string& id, const std::string& message);
  /// Ends the job failed with `error`, also on step `step_index` when it is one.
  void Fail(const std::string& id, const ErrorInfo& error, int step_index);
  void Fail(const std::string& id, const Status& status, int step_index);
  /// Applies `terminal` (which ends the job). When the job is being recorded, the recording is
  /// stopped first, annotated with the job as it ends, and a failure to close it is the job's
  /// recording_error: a client that sees the job ended finds its recording complete.
  void Finalize(const std::string& id, const std::function<void(JobRecord&)>& terminal);
  /// StopRecording on the cell's bridge with `job`'s JSON on /behact/job and its plan on /behact/plan.
  Status StopRecording(Cell* cell, const JobRecord& job);
  void NotifyChangeLocked();
  void EvictOldLocked();
  Cell* FindCell(const std::string& name);
  Status ProbeSim(Cell* cell);
  /// OK when the cell's bridge's Observe answers within the health-check deadline.
  Status ProbeArm(Cell* cell);
  void RememberFrame(Cell* cell, const void* observe_response);
  void RememberFrameLocked(Cell* cell, const void* observe_response);  // cell->camera_mu held

  OrchestratorOptions options_;
  JobStore* store_;
  Metrics* metrics_;
  std::vector<std::unique_ptr<Cell>> cells_;  // fixed after construction

  mutable std::mutex mu_;
  std::condition_variable cv_;        // job changes and queue arrivals
  int64_t update_seq_ = 0;            // bumped by every job change (WaitForAnyUpdate)
  int64_t submit_seq_ = 0;            // bumped by every local submit (wakes idle workers)
  int64_t decision_seq_ = 0;          // bumped by every local decision (wakes a waiting step)
  std::map<std::string, Live> live_;  // the jobs this gateway runs and ran lately, by id
  std::deque<std::string> finished_order_;
  std::vector<JobRecord> unsaved_;    // terminal records the store could not take yet
  bool stopping_ = false;
  bool started_ = false;
  std::thread lease_thread_;
};

}  // namespace behact::gateway
