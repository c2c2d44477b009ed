// bench_http_starvation: the gateway's REST API (HttpApi over in-process fake services)
// under a starvation load held at once: idle keep-alive connections, slow clients sending
// one header byte every 500 ms, and open /v1/commands/{id}/events streams. Measured under
// that load:
//  1. /healthz latency over fresh connections (p50, p99, max; failures);
//  2. cancel of a running job: from sending POST /v1/commands/{id}/cancel to the job's
//     terminal state in the orchestrator;
//  3. two pipelined requests in one write: the answers received;
//  4. one request with 1,000,000 headers (~18 MB): the status (or a close) and the
//     process's VmRSS before and after.
// One `key=value` line per figure. Clients come from 127.0.0.2..127.0.0.120 so that the
// per-address connection cap and rate limit see distinct clients, as they would in use.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include "gateway/fake_services.h"
#include "gateway/http_api.h"
#include "gateway/job_store.h"
#include "gateway/orchestrator.h"
#include "gateway/raw_http_client.h"
#include "services/common/cli.h"

using namespace behact;
using namespace behact::gateway;
using namespace behact::gateway::testing;
using Clock = std::chrono::steady_clock;

namespace {

double Ms(Clock::duration d) { return std::chrono::duration<double, std::milli>(d).count(); }

double Percentile(std::vector<double> v, double p) {
  if (v.empty()) return -1;
  std::sort(v.begin(), v.end());
  const size_t i = std::min(v.size() - 1, static_cast<size_t>(p * (v.size() - 1) + 0.5));
  return v[i];
}

std::string Req(const std::string& method, const std::string& path, const std::string& body = "") {
  std::string r = method + " " + path + " HTTP/1.1\r\nHost: 127.0.0.1\r\n";
  if (method == "POST")
    r += "Content-Type: application/json\r\nContent-Length: " + std::to_string(body.size()) + "\r\n";
  return r + "\r\n" + body;
}

std::string JobId(const std::string& body) {
  const size_t k = body.find("\"id\":\"");
  if (k == std::string::npos) return "";
  const size_t e = body.find('"', k + 6);
  return body.substr(k + 6, e - k - 6);
}

}  // namespace

int main(int argc, char** argv) {
  int idle = 1000, slow = 200, sse = 100, healthz = 500, cancels = 5;
  CLI::App app(
      "The gateway's REST API under idle, slow and streaming connections held at once: /healthz latency, cancel "
      "of a running job, pipelining, a million-header request.",
      "bench_http_starvation");
  cli::AddPositive(app, "--idle", &idle, "idle keep-alive connections held");
  cli::AddPositive(app, "--slow", &slow, "slow clients (one header byte every 500 ms)");
  cli::AddPositive(app, "--sse", &sse, "open event streams");
  cli::AddPositive(app, "--healthz", &healthz, "/healthz requests measured");
  cli::AddPositive(app, "--cancels", &cancels, "running jobs cancelled");
  if (auto code = cli::Parse(app, argc, argv)) return *code;
  RaiseFdLimit();

  FakeStack fakes;
  const std::string dir =
      std::filesystem::temp_directory_path().string() + "/behact_bench_http_" + std::to_string(getpid());
  std::filesystem::create_directories(dir);
  auto store = OpenJobStore(dir + "/jobs.db");
  if (!store.ok()) {
    std::fprintf(stderr, "%s\n", store.status().message().c_str());
    return 1;
  }
  Metrics metrics;
  OrchestratorOptions opts;
  opts.endpoints = {fakes.brain_server.address(), fakes.actor_server.address(), fakes.bridge_server.address(), ""};
  opts.action_source = ActionSource::kActor;
  opts.queue_capacity = cancels + 4;
  opts.predict_deadline_ms = 600000;  // the held jobs wait in Predict until cancelled
  Orchestrator orch(opts, store->get(), &metrics);
  if (Status started = orch.Start(); !started.ok()) {
    std::fprintf(stderr, "%s\n", started.message().c_str());
    return 1;
  }
  HttpOptions http;
  HttpApi api(&orch, &metrics, http);
  auto port_or = api.Bind("127.0.0.1", 0);
  if (!port_or.ok()) {
    std::fprintf(stderr, "%s\n", port_or.status().message().c_str());
    return 1;
  }
  const int port = *port_or;
  std::thread serve([&] { api.Serve(); });

  // Jobs: `cancels` jobs held in Predict by the actor's gate, one after the other, and
  // behind them the job the event streams follow (queued, so its streams stay open).
  fakes.actor.gate.Close();
  std::vector<std::string> to_cancel;
  for (int i = 0; i < cancels + 1; ++i) {
    Reply r = Exchange(port, Req("POST", "/v1/commands", R"({"text": "put the poker in the box"})"), 2);
    if (r.status != 202) {
      std::fprintf(stderr, "submit: %d %s\n", r.status, r.body.c_str());
      return 1;
    }
    to_cancel.push_back(JobId(r.body));
  }
  const std::string followed = to_cancel.back();
  to_cancel.pop_back();

  // The load.
  std::vector<int> idle_fds, slow_fds, sse_fds;
  int connect_failures = 0;
  for (int i = 0; i < idle; ++i) {
    const int fd = Connect(port, 10 + i % 40);
    fd >= 0 ? idle_fds.push_back(fd) : void(++connect_failures);
  }
  for (int i = 0; i < sse; ++i) {
    const int fd = Connect(port, 60 + i % 10);
    if (fd < 0 || !SendAll(fd, Req("GET", "/v1/commands/" + followed + "/events"))) {
      ++connect_failures;
      continue;
    }
    sse_fds.push_back(fd);
  }
  for (int i = 0; i < slow; ++i) {
    const int fd = Connect(port, 80 + i % 20);
    fd >= 0 ? slow_fds.push_back(fd) : void(++connect_failures);
  }
  std::atomic<bool> stop{false};
  std::thread dripper([&] {
    const std::string request = "GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: ";
    size_t at = 0;
    while (!stop) {
      for (int fd : slow_fds) SendAll(fd, std::string(1, at < request.size() ? request[at] : 'a'));
      ++at;
      for (int i = 0; i < 50 && !stop; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  });
  // Every stream has its first event before measuring.
  int streams_open = 0;
  for (int fd : sse_fds) {
    const std::string got = ReadUntil(
        fd, [](const std::string& b) { return b.find("event: job") != std::string::npos; }, 5000ms);
    if (got.find("event: job") != std::string::npos) ++streams_open;
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(1000));

  // 1. /healthz, one fresh connection each.
  std::vector<double> healthz_ms;
  int healthz_failures = 0;
  for (int i = 0; i < healthz && healthz_failures < 5; ++i) {
    const auto t0 = Clock::now();
    Reply r = Exchange(port, Req("GET", "/healthz"), 2, 10000ms);
    if (r.status != 200) {
      ++healthz_failures;
      continue;
    }
    healthz_ms.push_back(Ms(Clock::now() - t0));
  }

  // 2. Cancel each held job while it runs.
  std::vector<double> cancel_ms;
  int cancel_failures = 0;
  for (const std::string& id : to_cancel) {
    bool running = false;
    const auto wait_until = Clock::now() + std::chrono::seconds(10);
    while (!running && Clock::now() < wait_until) {
      auto job = orch.Get(id);
      running = job.ok() && job->status == JobStatus::kExecuting && fakes.actor.gate.WaitForWaiting(1, 10ms);
      if (!running) std::this_thread::sleep_for(1ms);
    }
    if (!running) {
      auto job = orch.Get(id);
      std::fprintf(stderr, "job %s never ran (status %s)\n", id.c_str(),
                   job.ok() ? std::string(JobStatusName(job->status)).c_str() : job.status().message().c_str());
      ++cancel_failures;
      continue;
    }
    const auto t0 = Clock::now();
    Reply r = Exchange(port, Req("POST", "/v1/commands/" + id + "/cancel", ""), 3, 10000ms);
    bool done = false;
    while (r.status == 202 && !done && Clock::now() - t0 < std::chrono::seconds(10)) {
      auto snap = orch.WaitForUpdate(id, 1 << 30, std::chrono::milliseconds(50));
      done = snap.ok() && snap->status == JobStatus::kCancelled;
    }
    if (!done) {
      auto job = orch.Get(id);
      std::fprintf(stderr, "cancel of %s: HTTP %d %s; job %s\n", id.c_str(), r.status, r.body.c_str(),
                   job.ok() ? std::string(JobStatusName(job->status)).c_str() : "unknown");
      ++cancel_failures;
      continue;
    }
    cancel_ms.push_back(Ms(Clock::now() - t0));
  }

  // 3. Pipelining: two requests in one write.
  int pipelined_answers = 0;
  {
    const int fd = Connect(port, 4);
    if (fd >= 0 && SendAll(fd, Req("GET", "/healthz") + Req("GET", "/v1/commands?limit=1"))) {
      pipelined_answers = static_cast<int>(CountReplies(ReadUntil(
          fd, [](const std::string& b) { return CountReplies(b) >= 2; }, 5000ms)));
    }
    if (fd >= 0) ::close(fd);
  }

  // 4. One request with a million headers.
  const long rss_before_kb = RssKb();
  int flood_status = 0;
  long flood_sent_bytes = 0;
  {
    const int fd = Connect(port, 5);
    std::string block;
    for (int i = 0; i < 1000; ++i) block += "X-Flood-" + std::to_string(i) + ": v\r\n";
    bool writable = fd >= 0 && SendAll(fd, "GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n");
    for (int i = 0; i < 1000 && writable; ++i) {
      writable = SendAll(fd, block);
      if (writable) flood_sent_bytes += static_cast<long>(block.size());
    }
    if (writable) SendAll(fd, "\r\n");
    if (fd >= 0) {
      auto replies = ParseReplies(ReadUntil(
          fd, [](const std::string& b) { return CountReplies(b) >= 1; }, 10000ms));
      flood_status = replies.empty() ? -1 : replies[0].status;  // -1: closed without an answer
      ::close(fd);
    }
  }
  const long rss_after_kb = RssKb();
  Reply after_flood = Exchange(port, Req("GET", "/healthz"), 2, 10000ms);

  stop = true;
  dripper.join();
  for (int fd : idle_fds) ::close(fd);
  for (int fd : slow_fds) ::close(fd);
  for (int fd : sse_fds) ::close(fd);
  fakes.actor.gate.Open();
  orch.Stop(std::chrono::milliseconds(2000));
  api.Stop();
  serve.join();
  std::filesystem::remove_all(dir);

  std::printf("load_idle_connections=%zu\n", idle_fds.size());
  std::printf("load_slow_clients=%zu\n", slow_fds.size());
  std::printf("load_event_streams_open=%d\n", streams_open);
  std::printf("load_connect_failures=%d\n", connect_failures);
  std::printf("healthz_requests=%zu\n", healthz_ms.size());
  std::printf("healthz_failures=%d\n", healthz_failures);
  std::printf("healthz_p50_ms=%.3f\n", Percentile(healthz_ms, 0.5));
  std::printf("healthz_p99_ms=%.3f (bar <= 50)\n", Percentile(healthz_ms, 0.99));
  std::printf("healthz_max_ms=%.3f\n", Percentile(healthz_ms, 1.0));
  std::printf("cancels=%zu\n", cancel_ms.size());
  std::printf("cancel_failures=%d\n", cancel_failures);
  std::printf("cancel_to_terminal_median_ms=%.3f\n", Percentile(cancel_ms, 0.5));
  std::printf("cancel_to_terminal_max_ms=%.3f (bar <= 1000)\n", Percentile(cancel_ms, 1.0));
  std::printf("pipelined_answers=%d (of 2)\n", pipelined_answers);
  std::printf("header_flood_status=%d (431, or -1 for a close)\n", flood_status);
  std::printf("header_flood_bytes_sent=%ld\n", flood_sent_bytes);
  std::printf("header_flood_rss_before_kb=%ld\n", rss_before_kb);
  std::printf("header_flood_rss_after_kb=%ld\n", rss_after_kb);
  std::printf("header_flood_rss_growth_pct=%.2f (bar <= 10)\n",
              100.0 * static_cast<double>(rss_after_kb - rss_before_kb) / static_cast<double>(rss_before_kb));
  std::printf("healthz_after_flood_status=%d\n", after_flood.status);
  const bool ok = healthz_failures == 0 && cancel_failures == 0 && pipelined_answers == 2 &&
                  (flood_status == 431 || flood_status == -1) && after_flood.status == 200;
  return ok ? 0 : 1;
}
