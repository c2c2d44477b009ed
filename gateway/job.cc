#include "gateway/job.h"

#include <chrono>
#include <initializer_list>

namespace behact::gateway {

namespace {
// The value of `all` whose name is `name`.
template <typename Enum, typename NameFn>
std::optional<Enum> ParseName(std::string_view name, std::initializer_list<Enum> all, NameFn name_of) {
  for (Enum e : all) {
    if (name_of(e) == name) return e;
  }
  return std::nullopt;
}
}  // namespace

std::string_view JobStatusName(JobStatus s) {
  switch (s) {
    case JobStatus::kQueued:
      return "queued";
    case JobStatus::kPlanning:
      return "planning";
    case JobStatus::kExecuting:
      return "executing";
    case JobStatus::kSucceeded:
      return "succeeded";
    case JobStatus::kFailed:
      return "failed";
    case JobStatus::kCancelled:
      return "cancelled";
    case JobStatus::kExecuted:
      return "executed";
    case JobStatus::kAwaitingOperator:
      return "awaiting_operator";
  }
  return "failed";
}

std::string_view StepStatusName(StepStatus s) {
  switch (s) {
    case StepStatus::kPending:
      return "pending";
    case StepStatus::kRunning:
      return "running";
    case StepStatus::kSucceeded:
      return "succeeded";
    case StepStatus::kFailed:
      return "failed";
    case StepStatus::kCancelled:
      return "cancelled";
    case StepStatus::kSkipped:
      return "skipped";
  }
  return "failed";
}

std::string_view ActionSourceName(ActionSource s) { return s == ActionSource::kExpert ? "expert" : "actor"; }

std::string_view ConditioningName(Conditioning c) { return c == Conditioning::kCommand ? "command" : "behavior"; }

std::optional<JobStatus> ParseJobStatus(std::string_view name) {
  return ParseName(name,
                   {JobStatus::kQueued, JobStatus::kPlanning, JobStatus::kExecuting, JobStatus::kSucceeded,
                    JobStatus::kFailed, JobStatus::kCancelled, JobStatus::kExecuted, JobStatus::kAwaitingOperator},
                   JobStatusName);
}

std::optional<StepStatus> ParseStepStatus(std::string_view name) {
  return ParseName(name,
                   {StepStatus::kPending, StepStatus::kRunning, StepStatus::kSucceeded, StepStatus::kFailed,
                    StepStatus::kCancelled, StepStatus::kSkipped},
                   StepStatusName);
}

std::optional<ActionSource> ParseActionSource(std::string_view name) {
  return ParseName(name, {ActionSource::kActor, ActionSource::kExpert}, ActionSourceName);
}

std::optional<Conditioning> ParseConditioning(std::string_view name) {
  return ParseName(name, {Conditioning::kBehavior, Conditioning::kCommand}, ConditioningName);
}

nlohmann::json ErrorToJson(const ErrorInfo& e) {
  if (e.empty()) return nullptr;
  return {{"code", e.code}, {"message", e.message}};
}

nlohmann::json JobToJson(const JobRecord& job) {
  nlohmann::json steps = nlohmann::json::array();
  for (const StepRecord& s : job.steps) {
    steps.push_back({{"behavior", s.behavior},
                     {"status", StepStatusName(s.status)},
                     {"action", s.action},
                     {"timings_ms", s.timings_ms},
                     {"result", s.result},
                     {"error", ErrorToJson(s.error)}});
  }
  return {{"id", job.id},
          {"text", job.text},
          {"dry_run", job.dry_run},
          {"action_source", ActionSourceName(job.action_source)},
          {"conditioning", ConditioningName(job.conditioning)},
          {"requested_steps", job.requested_steps},
          {"supervised", job.supervised},
          {"status", JobStatusName(job.status)},
          {"pending", job.status == JobStatus::kAwaitingOperator ? job.pending : nlohmann::json()},
          {"corrected_steps", job.corrected_steps},
          {"corrections_error",
           job.corrections_error.empty() ? nlohmann::json() : nlohmann::json(job.corrections_error)},
          {"planner", job.planner},
          {"plan", job.plan},
          {"behaviors", job.behaviors},
          {"steps", std::move(steps)},
          {"error", ErrorToJson(job.error)},
          {"check", job.check},
          {"recording", job.recording.empty() ? nlohmann::json() : nlohmann::json(job.recording)},
          {"recording_error", job.recording_error.empty() ? nlohmann::json() : nlohmann::json(job.recording_error)},
          {"cell", job.cell.empty() ? nlohmann::json() : nlohmann::json(job.cell)},
          {"gateway", job.gateway.empty() ? nlohmann::json() : nlohmann::json(job.gateway)},
          {"created_ms", job.created_ms},
          {"updated_ms", job.updated_ms}};
}

int64_t NowMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

}  // namespace behact::gateway
