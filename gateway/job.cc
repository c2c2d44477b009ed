#include "gateway/job.h"

#include <chrono>

namespace behact::gateway {

std::string_view JobStatusName(JobStatus s) {
  switch (s) {
    case JobStatus::kQueued: return "queued";
    case JobStatus::kPlanning: return "planning";
    case JobStatus::kExecuting: return "executing";
    case JobStatus::kSucceeded: return "succeeded";
    case JobStatus::kFailed: return "failed";
    case JobStatus::kCancelled: return "cancelled";
  }
  return "failed";
}

std::optional<JobStatus> ParseJobStatus(std::string_view name) {
  for (JobStatus s : {JobStatus::kQueued, JobStatus::kPlanning, JobStatus::kExecuting, JobStatus::kSucceeded,
                      JobStatus::kFailed, JobStatus::kCancelled}) {
    if (JobStatusName(s) == name) return s;
  }
  return std::nullopt;
}

nlohmann::json ErrorToJson(const ErrorInfo& e) {
  if (e.empty()) return nullptr;
  return {{"code", e.code}, {"message", e.message}};
}

nlohmann::json JobToJson(const JobRecord& job) {
  nlohmann::json steps = nlohmann::json::array();
  for (const StepRecord& s : job.steps) {
    steps.push_back({{"behavior", s.behavior},
                     {"status", s.status},
                     {"action", s.action},
                     {"timings_ms", s.timings_ms},
                     {"result", s.result},
                     {"error", ErrorToJson(s.error)}});
  }
  return {{"id", job.id},
          {"text", job.text},
          {"dry_run", job.dry_run},
          {"action_source", job.action_source},
          {"conditioning", job.conditioning},
          {"requested_steps", job.requested_steps},
          {"status", JobStatusName(job.status)},
          {"planner", job.planner},
          {"behaviors", job.behaviors},
          {"steps", std::move(steps)},
          {"error", ErrorToJson(job.error)},
          {"check", job.check},
          {"created_ms", job.created_ms},
          {"updated_ms", job.updated_ms}};
}

int64_t NowMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

}  // namespace behact::gateway
