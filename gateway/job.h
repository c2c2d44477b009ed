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

namespace behact::gateway {

enum class JobStatus { kQueued, kPlanning, kExecuting, kSucceeded, kFailed, kCancelled };

/// "queued", "planning", "executing", "succeeded", "failed", "cancelled".
std::string_view JobStatusName(JobStatus s);
std::optional<JobStatus> ParseJobStatus(std::string_view name);
inline bool IsTerminal(JobStatus s) {
  return s == JobStatus::kSucceeded || s == JobStatus::kFailed || s == JobStatus::kCancelled;
}

/// An error carried in a job or a step; empty code means none.
struct ErrorInfo {
  std::string code;     ///< snake_case code, e.g. "unavailable", "infeasible"
  std::string message;  ///< names the service that failed, e.g. "actor: Predict failed ..."
  bool empty() const { return code.empty(); }
};

/// One behavior of the plan and what happened when it ran.
struct StepRecord {
  std::string behavior;
  /// "pending", "running", "succeeded", "failed", "cancelled" or "skipped" (dry runs).
  std::string status = "pending";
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
  std::string action_source;  ///< "actor" or "expert"
  /// "behavior" (the brain decomposes the text; one step per behavior) or "command" (no brain:
  /// `requested_steps` steps, each with the text itself as the actor's instruction, as the
  /// PerAct-style and C2FARM-style baselines are run).
  std::string conditioning = "behavior";
  /// Steps asked for by a "command"-conditioned job (1..32); 0 otherwise.
  int requested_steps = 0;
  JobStatus status = JobStatus::kQueued;
  std::string planner;
  std::vector<std::string> behaviors;
  std::vector<StepRecord> steps;
  ErrorInfo error;
  /// The simulator's success judgement after the last step when a sim is configured, else null.
  nlohmann::json check;
  int64_t created_ms = 0;
  int64_t updated_ms = 0;
  /// Increases with every change while the job lives in this process (SSE event ids); not persisted.
  int64_t version = 0;
};

/// The API's JSON view of a job (GET /v1/commands/{id}).
nlohmann::json JobToJson(const JobRecord& job);
nlohmann::json ErrorToJson(const ErrorInfo& e);

/// Milliseconds since the Unix epoch.
int64_t NowMs();

}  // namespace behact::gateway
