// behact-gateway: the HTTP API, the job orchestrator and the web client.
#include <csignal>
#include <cstdio>
#include <string>
#include <thread>

#include "gateway/http_api.h"
#include "gateway/job_store.h"
#include "gateway/orchestrator.h"
#include "services/common/cli.h"
#include "services/common/config.h"
#include "services/common/log.h"
#include "services/common/process.h"

int main(int argc, char** argv) {
  using namespace behact::gateway;
  namespace cli = behact::cli;
  std::string listen = "127.0.0.1:8080", db = "behact-gateway.db", log_level = "info";
  std::string web_dir, action_source = "actor", unused_cell;
  OrchestratorOptions opts;
  opts.endpoints = {"127.0.0.1:50051", "127.0.0.1:50052", "127.0.0.1:50054", ""};
  HttpOptions http;

  CLI::App app("The HTTP API, the job orchestrator and the web client.", "behact-gateway");
  cli::AddListen(app, &listen, "HTTP");
  app.add_option("--brain", opts.endpoints.brain, "brain service")->type_name("HOST:PORT")->capture_default_str();
  app.add_option("--actor", opts.endpoints.actor, "actor service")->type_name("HOST:PORT")->capture_default_str();
  app.add_option("--bridge", opts.endpoints.bridge, "robot bridge service")
      ->type_name("HOST:PORT")
      ->capture_default_str();
  app.add_option("--sim", opts.endpoints.sim, "simulator's SimControl (default: none)")->type_name("HOST:PORT");
  cli::OneOf(app.add_option("--action-source", action_source, "where actions come from (expert needs --sim)"),
             {"actor", "expert"})
      ->capture_default_str();
  app.add_option("--reset-scene-per-job", opts.reset_scene_variation,
                 "SimControl.ResetScene(VARIATION, --seed) before every job")
      ->type_name("VARIATION");
  app.add_option("--seed", opts.seed, "scene seed for --reset-scene-per-job")
      ->check(cli::NonNegative())
      ->capture_default_str();
  app.add_option("--corrections-dir", opts.corrections_dir,
                 "record expert-sourced jobs there as behact-demos/1 episodes")
      ->type_name("DIR");
  app.add_option("--record-dir", opts.record_dir,
                 "the bridge records every executed job as DIR/<job id>.mcap (the bridge needs the same --record-dir)")
      ->type_name("DIR");
  app.add_option("--db", db, "SQLite job database")->type_name("PATH")->capture_default_str();
  app.add_option("--token", http.token, "require 'Authorization: Bearer TOKEN' on /v1")
      ->type_name("TOKEN")
      ->envname("BEHACT_API_TOKEN");
  app.add_option("--cors-origin", http.cors_origin, "send Access-Control-Allow-Origin: ORIGIN (default: no CORS)")
      ->type_name("ORIGIN");
  cli::AddPositive(app, "--queue-capacity", &opts.queue_capacity, "jobs that may wait for the arm");
  app.add_option("--web-dir", web_dir, "web client files (default gateway/web under the project root)")
      ->type_name("DIR");
  cli::AddCell(app, &unused_cell, "cell config (accepted for uniformity; unused)");
  cli::AddLogLevel(app, &log_level);
  if (auto code = cli::Parse(app, argc, argv)) return *code;
  opts.action_source = ParseActionSource(action_source).value_or(ActionSource::kActor);
  const auto bad_flag = [](const std::string& message) { return cli::BadFlag("behact-gateway", message); };
  const auto [host, port] = cli::SplitHostPort(listen);
  if (opts.action_source == ActionSource::kExpert && opts.endpoints.sim.empty()) {
    return bad_flag("--action-source expert needs --sim");
  }
  if (auto s = behact::log::Init("gateway", log_level); !s.ok()) return bad_flag(s.message());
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
