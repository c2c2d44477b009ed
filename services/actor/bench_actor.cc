// bench_actor: the cpu preset (random weights) served in-process over gRPC with 16 concurrent
// callers, batched (the actor's default max batch, 8) vs unbatched (max batch 1), same server
// code, same callers, same threads (--threads N, default: the CPUs it may run on;
// Policy::SetThreads), each caller sending --per-caller N requests one after another (default
// 30). Also batched with twice the default max batch, for reference.
// Also: single-caller latency, and the model's FLOP/s during batched inference (FLOPs counted
// from the layer shapes / network-forward time) over torch::mm FLOP/s measured in this run with
// every thread running its own product at once (what the cores give together).
// Last line: batched_throughput_ratio=<x> p99_latency_ratio=<y> model_gflops_fraction=<z>.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <grpcpp/grpcpp.h>

#include "behact/v1/actor.grpc.pb.h"
#include "services/actor/actor_service.h"
#include "services/actor/synthetic_scene.h"
#include "services/common/cli.h"
#include "services/common/config.h"
#include "services/common/process.h"
#include "services/wire/wire.h"

using namespace behact;
using namespace behact::actor;
using Clock = std::chrono::steady_clock;

struct RunResult {
  double throughput = 0;  // requests / s
  double p50_ms = 0, p99_ms = 0;
  double mean_batch = 0;
  double model_flops = 0;  // FLOP/s during network forward
};

double Percentile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  const size_t i = std::min(v.size() - 1, size_t(q * double(v.size() - 1) + 0.5));
  return v[i];
}

RunResult Run(const std::shared_ptr<Policy>& policy, int max_batch, int callers, int per_caller,
              const v1::PredictRequest& req) {
  BatcherOptions o;
  o.max_batch_size = max_batch;
  o.max_queue_delay_ms = 2.0;
  o.max_queue_size = 1024;
  ActorService service(policy, o, "bench");
  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
  builder.RegisterService(service.grpc_service());
  builder.SetMaxReceiveMessageSize(64 << 20);
  auto server = builder.BuildAndStart();
  auto channel = grpc::CreateChannel("127.0.0.1:" + std::to_string(port), grpc::InsecureChannelCredentials());
  auto stub = v1::Actor::NewStub(channel);
  {  // warm-up: one call through the server, and one full batch so the heap has grown already
    grpc::ClientContext ctx;
    v1::PredictResponse r;
    stub->Predict(&ctx, req, &r);
    auto obs = wire::FromProto(req.observation());
    std::vector<PredictInput> in(16, PredictInput{&*obs, req.instruction()});
    policy->Predict(in);
  }
  policy->ResetForwardStats();
  std::vector<std::vector<double>> lat(static_cast<size_t>(callers));
  std::atomic<int> failures{0};
  const auto t0 = Clock::now();
  std::vector<std::thread> threads;
  for (int c = 0; c < callers; ++c) {
    threads.emplace_back([&, c] {
      for (int i = 0; i < per_caller; ++i) {
        grpc::ClientContext ctx;
        ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(120));
        v1::PredictResponse r;
        const auto s0 = Clock::now();
        grpc::Status s = stub->Predict(&ctx, req, &r);
        lat[size_t(c)].push_back(std::chrono::duration<double, std::milli>(Clock::now() - s0).count());
        if (!s.ok()) failures++;
      }
    });
  }
  for (auto& t : threads) t.join();
  const double wall = std::chrono::duration<double>(Clock::now() - t0).count();
  const auto stats = policy->forward_stats();
  server->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(5));
  service.Shutdown(Clock::now() + std::chrono::seconds(5));
  std::vector<double> all;
  for (auto& v : lat) all.insert(all.end(), v.begin(), v.end());
  RunResult r;
  r.throughput = double(all.size()) / wall;
  r.p50_ms = Percentile(all, 0.5);
  r.p99_ms = Percentile(all, 0.99);
  r.mean_batch = stats.batches ? double(stats.items) / double(stats.batches) : 0;
  r.model_flops =
      stats.model_ms > 0 ? policy->forward_flops_per_sample() * double(stats.items) / (stats.model_ms / 1000.0) : 0;
  if (failures) std::fprintf(stderr, "warning: %d failed requests\n", failures.load());
  return r;
}

int main(int argc, char** argv) {
  // 30 requests per caller and mode (480): the p99 is then the 5th-slowest request rather than the
  // 2nd-slowest of 160, which the start, when all 16 callers send at once, decided.
  int threads = process::UsableCpus(), callers = 16, per_caller = 30;
  std::string preset = "configs/actor_cpu.json";
  CLI::App app(
      "The cpu preset (random weights) served in-process over gRPC to 16 concurrent callers, batched vs "
      "unbatched; the last line is batched_throughput_ratio=<x> p99_latency_ratio=<y> "
      "model_gflops_fraction=<z>.",
      "bench_actor");
  app.add_option("--threads", threads, "cores the actor computes on (default: the CPUs it may run on)")
      ->check(cli::Positive());
  cli::AddPositive(app, "--per-caller", &per_caller, "requests each caller sends, one after another");
  app.add_option("--preset", preset, "actor preset")->type_name("FILE")->capture_default_str();
  if (auto code = cli::Parse(app, argc, argv)) return *code;
  auto cell = LoadCellConfig(ResolveProjectPath("configs/cell.json"));
  auto cfg = LoadActorConfig(preset);
  if (!cell.ok() || !cfg.ok()) {
    std::fprintf(stderr, "bench_actor: %s %s\n", cell.status().ToString().c_str(), cfg.status().ToString().c_str());
    return 1;
  }
  Policy::SetThreads(threads);
  auto created = Policy::Create(*cfg, *cell, {"get red box", "get green box", "get blue box"}, 1);
  if (!created.ok()) {
    std::fprintf(stderr, "bench_actor: %s\n", created.status().ToString().c_str());
    return 1;
  }
  const std::shared_ptr<Policy> policy = std::move(*created);
  std::vector<Eigen::Vector3d> tops;
  const Observation obs = RenderSyntheticScene(*cell, SyntheticOptions{}, 9, &tops);
  v1::PredictRequest req;
  wire::ToProto(obs, req.mutable_observation());
  req.set_instruction("get red box");

  const double mm_flops = Policy::MeasureMatmulFlops(1024, 7);
  const double mm_alone = threads > 1 ? Policy::MeasureMatmulFlops(1024, 7, 1) : mm_flops;
  std::printf(
      "preset %s: %.3f GFLOP per forward (layer shapes), %lld parameters, torch threads %d, "
      "OpenBLAS threads 1\n",
      cfg->name.c_str(), policy->forward_flops_per_sample() / 1e9, static_cast<long long>(policy->parameter_count()),
      threads);
  std::printf(
      "torch::mm 1024^3: %.1f GFLOP/s on one thread; %d at once (one per thread): %.1f GFLOP/s together "
      "(%.2fx)\n",
      mm_alone / 1e9, threads, mm_flops / 1e9, mm_flops / mm_alone);
  // Batched: the actor's default largest batch (BatcherOptions), and for reference twice that.
  const int max_batch = BatcherOptions{}.max_batch_size;
  const RunResult single = Run(policy, max_batch, 1, 8, req);
  std::printf("single caller: p50 %.1f ms, p99 %.1f ms\n", single.p50_ms, single.p99_ms);
  const RunResult unb = Run(policy, 1, callers, per_caller, req);
  std::printf("unbatched, %d callers: %.2f req/s, p50 %.1f ms, p99 %.1f ms, mean batch %.1f, model %.1f GFLOP/s\n",
              callers, unb.throughput, unb.p50_ms, unb.p99_ms, unb.mean_batch, unb.model_flops / 1e9);
  const RunResult wide = Run(policy, 2 * max_batch, callers, per_caller, req);
  std::printf(
      "for reference, batched (max %d), %d callers: %.2f req/s (%.2fx), p50 %.1f ms, p99 %.1f ms (%.2fx), mean "
      "batch %.1f, model %.1f GFLOP/s\n",
      2 * max_batch, callers, wide.throughput, wide.throughput / unb.throughput, wide.p50_ms, wide.p99_ms,
      wide.p99_ms / unb.p99_ms, wide.mean_batch, wide.model_flops / 1e9);
  const RunResult bat = Run(policy, max_batch, callers, per_caller, req);
  std::printf(
      "batched (max %d), %d callers: %.2f req/s, p50 %.1f ms, p99 %.1f ms, mean batch %.1f, model %.1f GFLOP/s\n",
      max_batch, callers, bat.throughput, bat.p50_ms, bat.p99_ms, bat.mean_batch, bat.model_flops / 1e9);
  std::printf("batched_throughput_ratio=%.2f p99_latency_ratio=%.2f model_gflops_fraction=%.2f\n",
              bat.throughput / unb.throughput, bat.p99_ms / unb.p99_ms, bat.model_flops / mm_flops);
  return 0;
}
