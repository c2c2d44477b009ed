// bench_fleet: two behact-actor replicas behind the gateway's actor channel, 16 callers at once.
// Phase 1 dials both addresses with gRPC's default policy (pick_first, one connection) as the
// baseline; phase 2 with the gateway's own channel (gateway/clients.h: round_robin over every
// address, health-checked). Each replica's requests and mean batch size come from its /metrics.
// The last line is `round_robin_share=<a>/<b> pick_first_share=<a>/<b>` (percent of requests per
// replica); exits 1 when a round-robin share falls outside 40-60%.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <map>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "gateway/clients.h"
#include "services/actor/synthetic_scene.h"
#include "services/common/cli.h"
#include "services/common/child_process.h"
#include "services/common/config.h"
#include "services/common/process.h"
#include "services/wire/wire.h"

// After Eigen (through the headers above): httplib's macros break Eigen's headers.
#include <httplib.h>

namespace {

using namespace behact;
using Clock = std::chrono::steady_clock;

// A loopback port free at the time of asking (for the replicas' metrics endpoints).
int FreePort() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t n = sizeof(a);
  ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a));
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &n);
  ::close(fd);
  return ntohs(a.sin_port);
}

struct Replica {
  process::ChildProcess process;
  std::string address;
  int metrics_port = 0;
};

// {requests, batches, batched items} from a replica's /metrics.
struct Counts {
  double requests = 0, batches = 0, items = 0;
};

double Value(const std::string& text, const std::string& name) {
  const size_t at = text.find("\n" + name + " ");
  if (at == std::string::npos) return 0;
  return std::atof(text.c_str() + at + name.size() + 2);
}

Counts Scrape(const Replica& r) {
  httplib::Client c("127.0.0.1", r.metrics_port);
  auto res = c.Get("/metrics");
  Counts out;
  if (!res || res->status != 200) return out;
  const std::string text = "\n" + res->body;
  out.requests = Value(text, "behact_actor_requests_total");
  out.batches = Value(text, "behact_actor_batch_size_count");
  out.items = Value(text, "behact_actor_batch_size_sum");
  return out;
}

// `callers` threads send `per_caller` Predicts each through `stub`; returns the failures.
int Drive(v1::Actor::Stub* stub, const v1::PredictRequest& req, int callers, int per_caller, double* seconds) {
  std::atomic<int> failures{0};
  std::vector<std::thread> threads;
  const auto t0 = Clock::now();
  for (int c = 0; c < callers; ++c) {
    threads.emplace_back([&] {
      for (int i = 0; i < per_caller; ++i) {
        grpc::ClientContext ctx;
        gateway::SetDeadline(&ctx, 30000);
        v1::PredictResponse resp;
        if (!stub->Predict(&ctx, req, &resp).ok() || resp.has_error()) ++failures;
      }
    });
  }
  for (std::thread& t : threads) t.join();
  *seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  return failures.load();
}

}  // namespace

int main(int argc, char** argv) {
  int callers = 16, per_caller = 20;
  std::string model = "models/behact_cpu.pt";
  CLI::App app(
      "Two actor replicas behind the gateway's actor channel with 16 callers: each replica's share of the requests "
      "and its mean batch, pick_first (baseline) vs the gateway's round_robin.",
      "bench_fleet");
  cli::AddPositive(app, "--callers", &callers, "concurrent callers");
  cli::AddPositive(app, "--per-caller", &per_caller, "requests each caller sends per phase, one after another");
  app.add_option("--model", model, "checkpoint both replicas serve")->type_name("PATH")->capture_default_str();
  if (auto code = cli::Parse(app, argc, argv)) return *code;

  auto cell = LoadCellConfig(ResolveProjectPath("configs/cell.json"));
  if (!cell.ok()) {
    std::fprintf(stderr, "bench_fleet: %s\n", cell.status().ToString().c_str());
    return 1;
  }
  std::vector<Eigen::Vector3d> tops;
  const Observation obs = actor::RenderSyntheticScene(*cell, actor::SyntheticOptions{}, 9, &tops);
  v1::PredictRequest req;
  wire::ToProto(obs, req.mutable_observation());
  req.set_instruction("get poker");

  // One core each, as a replica per node would have.
  std::vector<std::unique_ptr<Replica>> replicas;
  for (int i = 0; i < 2; ++i) {
    auto r = std::make_unique<Replica>();
    r->metrics_port = FreePort();
    process::ChildOptions o;
    o.name = "actor-" + std::to_string(i + 1);
    o.forward_output = false;
    const std::vector<std::string> argv_actor = {process::SelfDir() + "/behact-actor",
                                                 "--listen",
                                                 "127.0.0.1:0",
                                                 "--model",
                                                 ResolveProjectPath(model),
                                                 "--cell",
                                                 ResolveProjectPath("configs/cell.json"),
                                                 "--threads",
                                                 "1",
                                                 "--metrics-port",
                                                 std::to_string(r->metrics_port),
                                                 "--log-level",
                                                 "warn"};
    if (Status s = r->process.Start(argv_actor, o); !s.ok()) {
      std::fprintf(stderr, "bench_fleet: %s\n", s.ToString().c_str());
      return 1;
    }
    auto listening = r->process.WaitForListening(std::chrono::seconds(60));
    if (!listening.ok()) {
      std::fprintf(stderr, "bench_fleet: actor-%d: %s\n", i + 1, listening.status().ToString().c_str());
      return 1;
    }
    r->address = *listening;
    replicas.push_back(std::move(r));
  }
  const std::string both = replicas[0]->address + "," + replicas[1]->address;
  std::printf("replicas: %s and %s (1 thread each); %d callers x %d requests per phase\n",
              replicas[0]->address.c_str(), replicas[1]->address.c_str(), callers, per_caller);

  std::map<std::string, std::vector<double>> shares;
  bool in_bar = true;
  for (const std::string phase : {"pick_first", "round_robin"}) {
    std::shared_ptr<grpc::Channel> channel;
    std::unique_ptr<gateway::Clients> clients;
    if (phase == "pick_first") {
      // gRPC's default policy over the same two addresses: what a channel without a service config gets.
      channel = grpc::CreateChannel(gateway::BalancedTarget(both), grpc::InsecureChannelCredentials());
    } else {
      clients = std::make_unique<gateway::Clients>(gateway::Endpoints{"127.0.0.1:1", both, "127.0.0.1:1", ""},
                                                   grpc_security::Credentials());
      channel = clients->actor_ch;
    }
    auto stub = v1::Actor::NewStub(channel);
    // Connect (and, with health checks, learn both replicas serve) before measuring.
    for (int i = 0; i < 4; ++i) {
      grpc::ClientContext ctx;
      gateway::SetDeadline(&ctx, 30000);
      ctx.set_wait_for_ready(true);
      v1::PredictResponse resp;
      (void)stub->Predict(&ctx, req, &resp);
    }
    std::vector<Counts> before;
    for (const auto& r : replicas) before.push_back(Scrape(*r));
    double seconds = 0;
    const int failures = Drive(stub.get(), req, callers, per_caller, &seconds);
    double total = 0;
    std::vector<Counts> delta;
    for (size_t i = 0; i < replicas.size(); ++i) {
      const Counts after = Scrape(*replicas[i]);
      delta.push_back({after.requests - before[i].requests, after.batches - before[i].batches,
                       after.items - before[i].items});
      total += delta.back().requests;
    }
    std::printf("%-11s %6.1f req/s, %d failed:", phase.c_str(), callers * per_caller / seconds, failures);
    for (size_t i = 0; i < delta.size(); ++i) {
      const double share = total > 0 ? 100.0 * delta[i].requests / total : 0;
      shares[phase].push_back(share);
      std::printf("  actor-%zu %4.0f requests (%5.1f%%), mean batch %.2f", i + 1, delta[i].requests, share,
                  delta[i].batches > 0 ? delta[i].items / delta[i].batches : 0.0);
      if (phase == "round_robin" && (share < 40 || share > 60)) in_bar = false;
    }
    std::printf("\n");
    if (failures > 0) in_bar = false;
  }
  for (auto& r : replicas) r->process.Stop(std::chrono::seconds(10));
  std::printf("round_robin_share=%.0f/%.0f pick_first_share=%.0f/%.0f\n", shares["round_robin"][0],
              shares["round_robin"][1], shares["pick_first"][0], shares["pick_first"][1]);
  return in_bar ? 0 : 1;
}
