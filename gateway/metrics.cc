#include "gateway/metrics.h"

namespace behact::gateway {

void Metrics::CountHttp(int status_code) { http_.Increment(std::to_string(status_code)); }

void Metrics::CountJob(const std::string& terminal_status) { jobs_.Increment(terminal_status); }

void Metrics::CountServiceFailure(const std::string& service) { service_failures_.Increment(service); }

std::string Metrics::Render(int64_t queued, int64_t running) const {
  std::string out;
  http_.Render("behact_gateway_http_requests_total", "HTTP requests answered, by status code.", &out);
  jobs_.Render("behact_gateway_jobs_total", "Command jobs finished, by final status.", &out);
  service_failures_.Render("behact_gateway_service_failures_total", "Failed calls to backend services, by service.",
                           &out);
  prometheus::AppendValue("behact_gateway_jobs_queued", "Jobs waiting for the arm.", "gauge", double(queued), &out);
  prometheus::AppendValue("behact_gateway_jobs_running", "Jobs planning or executing.", "gauge", double(running), &out);
  step_seconds_.Render("behact_gateway_step_seconds", "Duration of one behavior step (observe, act, execute).", &out);
  plan_seconds_.Render("behact_gateway_plan_seconds", "Duration of planning calls to the brain.", &out);
  job_seconds_.Render("behact_gateway_job_seconds", "Duration of whole command jobs.", &out);
  return out;
}

void Metrics::RenderBridgeDrops(const std::vector<BridgeDrop>& drops, std::string* out) {
  const std::string name = "behact_bridge_samples_dropped_total";
  prometheus::AppendHeader(name,
                           "DDS samples the robot bridge refused (unsupported image encoding, sizes that disagree, "
                           "joint states without the arm's joints), by topic and reason.",
                           "counter", out);
  for (const BridgeDrop& d : drops) {
    prometheus::AppendSample(name, {{"topic", d.topic}, {"reason", d.reason}}, double(d.count), out);
  }
}

}  // namespace behact::gateway
