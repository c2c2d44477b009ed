// bench_gateway: the gateway's own cost, against in-process fakes that answer at once.
//  1. Per job step: jobs of 3 behaviors through the orchestrator (SQLite writes, queue
//     hand-off, Observe -> Predict -> Execute over loopback gRPC); the same three calls
//     made directly with stubs are the baseline measured in the same run.
//  2. POST /v1/plan throughput over HTTP keep-alive from 8 client threads (bounded: a
//     fixed number of requests), against direct gRPC Plan calls from the same threads.
#include <httplib.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <thread>
#include <vector>

#include "gateway/fake_services.h"
#include "gateway/http_api.h"
#include "gateway/job_store.h"
#include "gateway/orchestrator.h"
#include "services/common/cli.h"

using namespace behact;
using namespace behact::gateway;
using Clock = std::chrono::steady_clock;

namespace {

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[v.size() / 2];
}

double Ms(Clock::duration d) { return std::chrono::duration<double, std::milli>(d).count(); }

}  // namespace

int main(int argc, char** argv) {
  int jobs = 300, plan_requests = 20000, threads = 8;
  CLI::App app(
      "The gateway's own cost against in-process fakes: per job step vs direct gRPC calls, and POST /v1/plan "
      "throughput vs direct gRPC Plan calls.",
      "bench_gateway");
  cli::AddPositive(app, "--jobs", &jobs, "jobs of 3 behaviors through the orchestrator");
  cli::AddPositive(app, "--plan-requests", &plan_requests, "POST /v1/plan requests, over all client threads");
  cli::AddPositive(app, "--threads", &threads, "client threads (HTTP, then gRPC)");
  if (auto code = cli::Parse(app, argc, argv)) return *code;
  testing::FakeStack fakes;
  std::string dir =
      std::filesystem::temp_directory_path().string() + "/behact_bench_gateway_" + std::to_string(getpid());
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
  opts.queue_capacity = 4;
  Orchestrator orch(opts, store->get(), &metrics);
  if (Status started = orch.Start(); !started.ok()) {
    std::fprintf(stderr, "%s\n", started.message().c_str());
    return 1;
  }

  // Baseline: the three calls of a step made directly.
  auto actor =
      v1::Actor::NewStub(grpc::CreateChannel(fakes.actor_server.address(), grpc::InsecureChannelCredentials()));
  auto bridge =
      v1::RobotBridge::NewStub(grpc::CreateChannel(fakes.bridge_server.address(), grpc::InsecureChannelCredentials()));
  std::vector<double> direct;
  for (int i = 0; i < jobs * 3 + 50; ++i) {
    auto t0 = Clock::now();
    v1::ObserveResponse obs;
    {
      grpc::ClientContext c;
      bridge->Observe(&c, v1::ObserveRequest(), &obs);
    }
    v1::PredictResponse pred;
    {
      grpc::ClientContext c;
      v1::PredictRequest req;
      *req.mutable_observation() = obs.observation();
      req.set_instruction("get poker");
      actor->Predict(&c, req, &pred);
    }
    {
      grpc::ClientContext c;
      v1::ExecuteRequest req;
      *req.mutable_action() = pred.action().action();
      v1::ExecuteResponse resp;
      bridge->Execute(&c, req, &resp);
    }
    if (i >= 50) direct.push_back(Ms(Clock::now() - t0));
  }

  // Through the gateway: whole jobs, submit to terminal, per step.
  std::vector<double> per_step, step_timings;
  for (int i = 0; i < jobs + 10; ++i) {
    auto t0 = Clock::now();
    auto id = orch.Submit("put the poker in the box", false);
    if (!id.ok()) {
      std::fprintf(stderr, "submit: %s\n", id.status().message().c_str());
      return 1;
    }
    JobRecord job;
    for (;;) {
      auto snap = orch.WaitForUpdate(*id, 1 << 30, std::chrono::milliseconds(1000));
      if (snap.ok() && IsTerminal(snap->status)) {
        job = *snap;
        break;
      }
    }
    double ms = Ms(Clock::now() - t0);
    // Without a sim nothing verifies the task: a job that ran every step ends `executed`.
    if (job.status != JobStatus::kExecuted && job.status != JobStatus::kSucceeded) {
      std::fprintf(stderr, "job failed: %s\n", job.error.message.c_str());
      return 1;
    }
    if (i < 10) continue;
    per_step.push_back(ms / job.steps.size());
    for (const auto& s : job.steps) step_timings.push_back(s.timings_ms["total"].get<double>());
  }
  std::vector<double> saves;
  {
    auto snap = orch.Get(orch.List(1)->front().id);
    for (int i = 0; i < 500; ++i) {
      auto t = Clock::now();
      if (!(*store)->Save(*snap).ok()) return 1;
      saves.push_back(Ms(Clock::now() - t));
    }
  }
  std::printf("one SQLite job write (3 steps, one transaction): median %.3f ms\n", Median(saves));
  const double direct_ms = Median(direct), job_step_ms = Median(per_step), step_ms = Median(step_timings);
  std::printf("direct Observe+Predict+Execute (baseline): median %.3f ms\n", direct_ms);
  std::printf("gateway step (observe->act->execute as timed by the gateway): median %.3f ms\n", step_ms);
  std::printf("gateway job wall time per step (submit..terminal / steps, incl. plan + SQLite): median %.3f ms\n",
              job_step_ms);

  // POST /v1/plan throughput.
  HttpOptions http;
  http.threads = threads + 2;
  // One client address at thousands of requests a second: measure throughput, not the rate limit.
  http.server.rate_limit_per_s = 0;
  HttpApi api(&orch, &metrics, http);
  auto port = api.Bind("127.0.0.1", 0);
  if (!port.ok()) return 1;
  std::thread serve([&] { api.Serve(); });
  const int per_thread = plan_requests / threads;
  std::atomic<int> failures{0};
  auto t0 = Clock::now();
  {
    std::vector<std::thread> ts;
    for (int t = 0; t < threads; ++t) {
      ts.emplace_back([&] {
        httplib::Client c("127.0.0.1", *port);
        c.set_keep_alive(true);
        c.set_tcp_nodelay(true);
        const std::string body = R"({"text": "put the poker in the box"})";
        for (int i = 0; i < per_thread; ++i) {
          auto r = c.Post("/v1/plan", body, "application/json");
          if (!r || r->status != 200) ++failures;
        }
      });
    }
    for (auto& t : ts) t.join();
  }
  const double http_s = std::chrono::duration<double>(Clock::now() - t0).count();
  const double http_rps = per_thread * threads / http_s;
  auto brain =
      v1::Brain::NewStub(grpc::CreateChannel(fakes.brain_server.address(), grpc::InsecureChannelCredentials()));
  t0 = Clock::now();
  {
    std::vector<std::thread> ts;
    for (int t = 0; t < threads; ++t) {
      ts.emplace_back([&] {
        for (int i = 0; i < per_thread; ++i) {
          grpc::ClientContext c;
          v1::PlanRequest req;
          req.set_command("put the poker in the box");
          v1::PlanResponse resp;
          if (!brain->Plan(&c, req, &resp).ok()) ++failures;
        }
      });
    }
    for (auto& t : ts) t.join();
  }
  const double grpc_rps = per_thread * threads / std::chrono::duration<double>(Clock::now() - t0).count();
  api.Stop();
  serve.join();
  orch.Stop(std::chrono::milliseconds(1000));
  std::filesystem::remove_all(dir);

  std::printf("direct gRPC Plan from %d threads (baseline): %.0f req/s\n", threads, grpc_rps);
  std::printf("POST /v1/plan over HTTP from %d threads: %.0f req/s (%d requests, %d failures)\n", threads, http_rps,
              per_thread * threads, failures.load());
  std::printf("plan_http_vs_grpc_ratio=%.2f\n", http_rps / grpc_rps);
  std::printf(
      "gateway_step_overhead_ms_median=%.3f (job wall time per step %.3f ms minus direct calls %.3f ms; bar <= 2)\n",
      std::max(0.0, job_step_ms - direct_ms), job_step_ms, direct_ms);
  std::printf("plan_requests_per_s=%.0f (bar >= 2000)\n", http_rps);
  return failures.load() == 0 ? 0 : 1;
}
