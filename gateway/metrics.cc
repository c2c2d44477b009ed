#include "gateway/metrics.h"

namespace behact::gateway {
void Metrics::CountHttp(int status_code) {
  std::lock_guard<std::mutex> lock(mu_);
  ++http_[status_code];
}

void Metrics::CountJob(const std::string& terminal_status) {
  std::lock_guard<std::mutex> lock(mu_);
  ++jobs_[terminal_status];
}

void Metrics::CountServiceFailure(const std::string& service) {
  std::lock_guard<std::mutex> lock(mu_);
  ++service_failures_[service];
}

std::string Metrics::Render(int64_t queued, int64_t running) const {
  std::string out;
  {
    std::lock_guard<std::mutex> lock(mu_);
    out += "# HELP behact_gateway_http_requests_total HTTP requests answered, by status code.\n";
    out += "# TYPE behact_gateway_http_requests_total counter\n";
    for (const auto& [code, n] : http_) {
      out += "behact_gateway_http_requests_total{code=\"" + std::to_string(code) + "\"} " + std::to_string(n) + "\n";
    }
    out += "# HELP behact_gateway_jobs_total Command jobs finished, by final status.\n";
    out += "# TYPE behact_gateway_jobs_total counter\n";
    for (const char* s : {"succeeded", "failed", "cancelled"}) {
      auto it = jobs_.find(s);
      out += std::string("behact_gateway_jobs_total{status=\"") + s + "\"} " +
             std::to_string(it == jobs_.end() ? 0 : it->second) + "\n";
    }
    out += "# HELP behact_gateway_service_failures_total Failed calls to backend services, by service.\n";
    out += "# TYPE behact_gateway_service_failures_total counter\n";
    for (const auto& [svc, n] : service_failures_) {
      out += "behact_gateway_service_failures_total{service=\"" + svc + "\"} " + std::to_string(n) + "\n";
    }
  }
  out += "# HELP behact_gateway_jobs_queued Jobs waiting for the arm.\n# TYPE behact_gateway_jobs_queued gauge\n";
  out += "behact_gateway_jobs_queued " + std::to_string(queued) + "\n";
  out += "# HELP behact_gateway_jobs_running Jobs planning or executing.\n# TYPE behact_gateway_jobs_running gauge\n";
  out += "behact_gateway_jobs_running " + std::to_string(running) + "\n";
  step_seconds_.Render("behact_gateway_step_seconds", "Duration of one behavior step (observe, act, execute).", &out);
  plan_seconds_.Render("behact_gateway_plan_seconds", "Duration of planning calls to the brain.", &out);
  job_seconds_.Render("behact_gateway_job_seconds", "Duration of whole command jobs.", &out);
  return out;
}

}  // namespace behact::gateway
