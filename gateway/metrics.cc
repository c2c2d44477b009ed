#include "gateway/metrics.h"

#include <cstdio>

namespace behact::gateway {
namespace {

std::string Num(double v) {
  char buf[40];
  std::snprintf(buf, sizeof(buf), "%.9g", v);
  return buf;
}

}  // namespace

void Histogram::Observe(double seconds) {
  std::lock_guard<std::mutex> lock(mu_);
  size_t i = 0;
  while (i < kBounds.size() && seconds > kBounds[i]) ++i;
  ++counts_[i];
  sum_ += seconds;
  ++count_;
}

void Histogram::Render(const std::string& name, const std::string& help, std::string* out) const {
  std::lock_guard<std::mutex> lock(mu_);
  *out += "# HELP " + name + " " + help + "\n# TYPE " + name + " histogram\n";
  uint64_t cumulative = 0;
  for (size_t i = 0; i < kBounds.size(); ++i) {
    cumulative += counts_[i];
    *out += name + "_bucket{le=\"" + Num(kBounds[i]) + "\"} " + std::to_string(cumulative) + "\n";
  }
  cumulative += counts_[kBounds.size()];
  *out += name + "_bucket{le=\"+Inf\"} " + std::to_string(cumulative) + "\n";
  *out += name + "_sum " + Num(sum_) + "\n" + name + "_count " + std::to_string(count_) + "\n";
}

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
