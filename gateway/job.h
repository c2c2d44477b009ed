#pragma once
/// A command job as the gateway records it: the text, the plan, one step per behavior,
/// and the outcome. Plain values; the orchestrator owns the live copies and the store the
/// persisted ones. Times are milliseconds since the Unix epoch.

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "services/common/status.h"

namespace behact::gateway {

/// A job's state. Terminal: kSucceeded (every step executed and the sim's success check says
/// the task is done: executed and verified; a dry run: planned), kExecuted (every step executed
/// but no check was available: no sim configured, or the check call failed; `check` says which),
/// kFailed (a step failed, the plan was refused, or the check says the task failed: error
/// code "verification_failed"), kCancelled. kAwaitingOperator (not terminal): a supervised job
/// stopped before a step's motion until the operator decides on the proposed action.
enum class JobStatus {
  kQueued,
  kPlanning,
  kExecuting,
  kSucceeded,
  kFailed,
  kCancelled,
  kExecuted,
  kAwaitingOperator
};

/// "queued", "planning", "executing", "succeeded", "failed", "cancelled", "executed",
/// "awaiting_operator".
std::string_view JobStatusName(JobStatus s);
std::optional<JobStatus> ParseJobStatus(std::string_view name);
inline bool IsTerminal(JobStatus s) {
  return s == JobStatus::kSucceeded || s == JobStatus::kFailed || s == JobStatus::kCancelled ||
         s == JobStatus::kExecuted;
}

enum class StepStatus { kPending, kRunning, kSucceeded, kFailed, kCancelled, kSkipped };

/// "pending", "running", "succeeded" (executed), "failed", "cancelled", "skipped" (not run:
/// a dry run, or a step after the one that failed or was cancelled).
std::string_view StepStatusName(StepStatus s);
std::optional<StepStatus> ParseStepStatus(std::string_view name);

/// Where a job's actions come from: the actor's policy, or the simulator's scripted expert.
enum class ActionSource { kActor, kExpert };

/// "actor", "expert".
std::string_view ActionSourceName(ActionSource s);
std::optional<ActionSource> ParseActionSource(std::string_view name);

/// How a job's text becomes actor instructions. kBehavior: the brain decomposes the text into
/// behaviors, one step each. kCommand: the brain is bypassed and each of the job's
/// `requested_steps` steps predicts with the text itself as the instruction (the PerAct-style
/// and C2FARM-style baselines).
enum class Conditioning { kBehavior, kCommand };

/// "behavior", "command".
std::string_view ConditioningName(Conditioning c);
std::optional<Conditioning> ParseConditioning(std::string_view name);

/// An error carried in a job or a step; empty code means none.
struct ErrorInfo {
  std::string code;     ///< snake_case code, e.g. "unavailable", "infeasible"
  std::string message;  ///< names the service that failed, e.g. "actor: Predict failed ..."
  bool empty() const { return code.empty(); }
  /// The status's snake_case code name and its message.
  static ErrorInfo FromStatus(const Status& s) { return {std::string(StatusCodeName(s.code())), s.message()}; }
  /// The brain's answer that the library cannot express the command: code "infeasible",
  /// message "infeasible: <reason>".
  static ErrorInfo Infeasible(const std::string& reason) { return {"infeasible", "infeasible: " + reason}; }
};

/// One behavior of the plan and what happened when it ran.
struct StepRecord {
  std::string behavior;
  StepStatus status = StepStatus::kPending;
  /// {"voxel":[x,y,z],"rotation":[r,p,y],"suction_on":b,...} once known, else null.
  nlohmann::json action;
  /// {"observe":..,"predict" or "expert":..,"execute":..,"total":..} in milliseconds.
  nlohmann::json timings_ms = nlohmann::json::object();
  /// The bridge's outcome of Execute (pose errors, holding), null until executed.
  nlohmann::json result;
  ErrorInfo error;
};

struct JobRecord {
  std::string id;
  std::string text;
  bool dry_run = false;
  ActionSource action_source = ActionSource::kActor;
  Conditioning conditioning = Conditioning::kBehavior;
  /// Steps asked for by a command-conditioned job (1..32); 0 otherwise.
  int requested_steps = 0;
  /// Every step's action waits for the operator's decision before it executes (asked for at
  /// submit, or from the next step on after an interrupt). Actor-sourced jobs only.
  bool supervised = false;
  /// While status is kAwaitingOperator: {step (1-based), behavior, proposed {voxel, rotation,
  /// suction_on, confidence, tool_position_m, pixel}, since_ms, deadline_ms, refused?}; else null.
  nlohmann::json pending;
  /// Steps whose action the operator replaced (a substitute or the expert's).
  int corrected_steps = 0;
  /// Why the job's corrections episode could not be written; "" when it was (or none was due).
  std::string corrections_error;
  JobStatus status = JobStatus::kQueued;
  std::string planner;
  /// How the brain planned it: {confidence, rationale, fallback_reason?, not_understood?} for a
  /// plan, {candidates, not_understood?} for an infeasible command ("did you mean ..."); null
  /// before planning and for command-conditioned jobs.
  nlohmann::json plan;
  std::vector<std::string> behaviors;
  std::vector<StepRecord> steps;
  ErrorInfo error;
  /// The simulator's success judgement after the last step when a sim is configured
  /// ({"success", "reason"}, or {"error"} when the check call failed), else null.
  nlohmann::json check;
  /// The MCAP recording of the job's motions (the gateway's --record-dir), as the bridge wrote it;
  /// "" when the job was not recorded.
  std::string recording;
  /// Why the recording could not be started or completed; "" when it was (or none was asked for).
  /// A recording failure does not fail the job.
  std::string recording_error;
  /// The cell the job asked for ("" for any free one), and once a gateway claimed it, the cell it
  /// runs on.
  std::string cell;
  /// The gateway that claimed the job (its --gateway-id); "" while the job is queued. Only that
  /// gateway writes the job, until another fails it for a lost lease and takes it.
  std::string gateway;
  int64_t created_ms = 0;
  int64_t updated_ms = 0;
  /// Increases with every change, whichever gateway makes it (SSE event ids); persisted.
  int64_t version = 0;
};

/// The API's JSON view of a job (GET /v1/commands/{id}).
nlohmann::json JobToJson(const JobRecord& job);
nlohmann::json ErrorToJson(const ErrorInfo& e);

/// Milliseconds since the Unix epoch.
int64_t NowMs();

}  // namespace behact::gateway
