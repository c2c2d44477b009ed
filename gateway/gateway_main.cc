// behact-gateway: the HTTP API, the job orchestrator and the web client.
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <thread>

#include "gateway/http_api.h"
#include "gateway/job_store.h"
#include "gateway/orchestrator.h"
#include "services/common/flags.h"
#include "services/common/process.h"
#include "services/common/config.h"
#include "services/common/log.h"

namespace {

constexpr const char* kUsage = R"(usage: behact-gateway [options]

  --listen HOST:PORT          HTTP address (default 127.0.0.1:8080; PORT 0 = ephemeral)
  --brain HOST:PORT           brain service (default 127.0.0.1:50051)
  --actor HOST:PORT           actor service (default 127.0.0.1:50052)
  --bridge HOST:PORT          robot bridge service (default 127.0.0.1:50054)
  --sim HOST:PORT             simulator's SimControl (default: none)
  --action-source actor|expert
                              where actions come from (default actor; expert needs --sim)
  --reset-scene-per-job VARIATION
                              SimControl.ResetScene(VARIATION, --seed) before every job
  --seed N                    scene seed for --reset-scene-per-job (default 0)
  --corrections-dir DIR       record expert-sourced jobs there as behact-demos/1 episodes
  --db PATH                   SQLite job database (default behact-gateway.db)
  --token TOKEN               require 'Authorization: Bearer TOKEN' on /v1 (or BEHACT_API_TOKEN)
  --cors-origin ORIGIN        send Access-Control-Allow-Origin: ORIGIN (default: no CORS)
  --queue-capacity N          jobs that may wait for the arm (default 16)
  --web-dir DIR               web client files (default gateway/web under the project root)
  --cell PATH                 cell config (accepted for uniformity; unused)
  --log-level LEVEL           debug, info, warn, error (default info)
  --help                      this text
)";

bool ParseHostPort(const std::string& s, std::string* host, int* port) {
  size_t colon = s.rfind(':');
  if (colon == std::string::npos || colon == 0) return false;
  *host = s.substr(0, colon);
  char* end = nullptr;
  long p = std::strtol(s.c_str() + colon + 1, &end, 10);
  if (!end || *end != '\0' || p < 0 || p > 65535 || colon + 1 == s.size()) return false;
  *port = static_cast<int>(p);
  return true;
}

int UsageError(const std::string& msg) {
  std::fprintf(stderr, "behact-gateway: %s (see --help)\n", msg.c_str());
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  using namespace behact::gateway;
  std::string listen = "127.0.0.1:8080", db = "behact-gateway.db", log_level = "info";
  std::string web_dir;
  OrchestratorOptions opts;
  opts.endpoints = {"127.0.0.1:50051", "127.0.0.1:50052", "127.0.0.1:50054", ""};
  HttpOptions http;
  if (const char* t = std::getenv("BEHACT_API_TOKEN")) http.token = t;

  for (int i = 1; i < argc; ++i) {
    std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      std::fputs(kUsage, stdout);
      return 0;
    }
    std::string v;
    if (!behact::flags::NameAndValue(argc, argv, &i, &a, &v)) {
      return UsageError("missing value for " + a);
    }
    if (a == "--listen") listen = v;
    else if (a == "--brain") opts.endpoints.brain = v;
    else if (a == "--actor") opts.endpoints.actor = v;
    else if (a == "--bridge") opts.endpoints.bridge = v;
    else if (a == "--sim") opts.endpoints.sim = v;
    else if (a == "--action-source") {
      if (v == "actor") opts.action_source = ActionSource::kActor;
      else if (v == "expert") opts.action_source = ActionSource::kExpert;
      else return UsageError("--action-source must be actor or expert, got '" + v + "'");
    } else if (a == "--reset-scene-per-job") opts.reset_scene_variation = v;
    else if (a == "--seed") {
      char* end = nullptr;
      opts.seed = std::strtoull(v.c_str(), &end, 10);
      if (v.empty() || *end) return UsageError("--seed must be a non-negative integer");
    } else if (a == "--db") db = v;
    else if (a == "--token") http.token = v;
    else if (a == "--cors-origin") http.cors_origin = v;
    else if (a == "--queue-capacity") {
      opts.queue_capacity = std::atoi(v.c_str());
      if (opts.queue_capacity < 1) return UsageError("--queue-capacity must be >= 1");
    } else if (a == "--web-dir") web_dir = v;
    else if (a == "--cell") {
    } else if (a == "--log-level") log_level = v;
    else return UsageError("unknown option " + a);
  }
  std::string host;
  int port = 0;
  if (!ParseHostPort(listen, &host, &port)) return UsageError("--listen expects HOST:PORT, got '" + listen + "'");
  if (opts.action_source == ActionSource::kExpert && opts.endpoints.sim.empty()) {
    return UsageError("--action-source expert needs --sim");
  }
  if (auto s = behact::log::Init("gateway", log_level); !s.ok()) return UsageError(s.message());
  http.web_dir = behact::ResolveProjectPath(web_dir.empty() ? "gateway/web" : web_dir);

  // Signals are taken by one thread with sigwait; block them everywhere else first.
  behact::process::BlockShutdownSignals();

  auto store = JobStore::Open(db);
  if (!store.ok()) {
    std::fprintf(stderr, "behact-gateway: %s\n", store.status().message().c_str());
    return 1;
  }
  auto marked = (*store)->MarkInFlightFailed("gateway restarted");
  if (!marked.ok()) {
    std::fprintf(stderr, "behact-gateway: %s\n", marked.status().message().c_str());
    return 1;
  }
  if (*marked > 0) behact::log::Warn("jobs_marked_failed", {{"count", *marked}, {"reason", "gateway restarted"}});

  Metrics metrics;
  Orchestrator orch(opts, store->get(), &metrics);
  HttpApi api(&orch, &metrics, http);
  auto bound = api.Bind(host, port);
  if (!bound.ok()) {
    std::fprintf(stderr, "behact-gateway: %s\n", bound.status().message().c_str());
    return 1;
  }
  orch.Start();
  std::thread signal_thread([&] {
    const int sig = behact::process::WaitForShutdownSignal();
    behact::log::Info("shutdown", {{"signal", sig}});
    orch.Stop(std::chrono::milliseconds(10000));
    api.Stop();
  });
  behact::log::Info("serving", {{"address", host + ":" + std::to_string(*bound)}, {"db", db}});
  behact::process::AnnounceListening(host, *bound);
  api.Serve();
  // Serve returned: either a signal stopped us, or the listener failed.
  if (signal_thread.joinable()) {
    pthread_kill(signal_thread.native_handle(), SIGTERM);
    signal_thread.join();
  }
  return 0;
}
