// behact-actor: the actor's gRPC inference service with dynamic batching.
#include <signal.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>

#include "services/actor/actor_service.h"
#include "services/actor/policy.h"
#include "services/common/cli.h"
#include "services/common/config.h"
#include "services/common/grpc_security.h"
#include "services/common/log.h"
#include "services/common/path_list.h"
#include "services/common/process.h"
// Last: <resolv.h>, which httplib pulls in, defines a macro `_res` that breaks Eigen.
#include <httplib.h>

namespace {

int Fail(const std::string& m) {
  std::fprintf(stderr, "behact-actor: %s\n", m.c_str());
  return 2;
}

// SIGHUP taken by a thread a library started before its mask was set (as process.h does for
// SIGINT and SIGTERM): recorded here instead of ending the process.
std::atomic<bool> hup_caught{false};
static_assert(std::atomic<bool>::is_always_lock_free);
void OnHangup(int) { hup_caught.store(true); }

// A SIGHUP pending or caught since the last call.
bool TakeHangup() {
  sigset_t s;
  sigemptyset(&s);
  sigaddset(&s, SIGHUP);
  const timespec zero{0, 0};
  const bool pending = sigtimedwait(&s, nullptr, &zero) == SIGHUP;
  return hup_caught.exchange(false) || pending;
}

}  // namespace

int main(int argc, char** argv) {
  namespace cli = behact::cli;
  std::string model = "models/behact_cpu.pt", preset = "configs/actor_cpu.json", listen = "127.0.0.1:50052";
  std::string cell_path = "configs/cell.json", log_level = "info", decode_name = "local_mean";
  bool random_weights = false;
  int threads = behact::process::UsableCpus(), metrics_port = -1;
  behact::actor::BatcherOptions bo;

  CLI::App app("The actor's gRPC inference service with dynamic batching.", "behact-actor");
  app.add_option("--model", model,
                 "checkpoint file or run directory; PATH,PATH,... serves an ensemble of runs of the same network "
                 "(e.g. other seeds), one forward per member, their log-probabilities averaged")
      ->type_name("PATH")
      ->capture_default_str();
  app.add_flag("--random-weights", random_weights, "serve an untrained model of --preset (benchmarks, smoke tests)");
  app.add_option("--preset", preset, "preset for --random-weights")->type_name("FILE")->capture_default_str();
  cli::AddListen(app, &listen, "gRPC");
  behact::grpc_security::Options grpc_options;
  behact::grpc_security::AddServerFlags(app, &grpc_options);
  cli::AddCell(app, &cell_path);
  app.add_option("--threads", threads,
                 "cores the actor computes on (default: the CPUs it may run on): a batch's rows run in chunks on N "
                 "threads, one item on N intra-op threads")
      ->check(cli::Positive());
  cli::OneOf(app.add_option("--translation-decode", decode_name,
                            "local_mean: the expected voxel centre around the best voxel; argmax: the best voxel's "
                            "centre"),
             {"local_mean", "argmax"})
      ->capture_default_str();
  cli::AddPositive(app, "--max-batch", &bo.max_batch_size, "largest dynamic batch");
  app.add_option("--max-queue-delay-ms", bo.max_queue_delay_ms, "longest wait for a batch to fill, ms")
      ->check(cli::NonNegative())
      ->capture_default_str();
  cli::AddPositive(app, "--max-queue", &bo.max_queue_size, "bounded queue; beyond it RESOURCE_EXHAUSTED");
  cli::AddPositive(app, "--workers", &bo.workers, "batch workers");
  app.add_option("--metrics-port", metrics_port,
                 "Prometheus text metrics at http://HOST:PORT/metrics, 0 = ephemeral (default off)")
      ->check(CLI::Range(0, 65535));
  cli::AddLogLevel(app, &log_level);
  if (auto code = cli::Parse(app, argc, argv)) return *code;
  auto grpc_credentials = behact::grpc_security::ServerCredentialsFor(grpc_options, listen);
  if (!grpc_credentials.ok()) return cli::BadFlag("behact-actor", grpc_credentials.status().message());
  const auto decode = behact::actor::ParseTranslationDecode(decode_name);
  if (!decode.ok()) return cli::BadFlag("behact-actor", decode.status().message());
  const std::string host = cli::SplitHostPort(listen).first;
  if (auto s = behact::log::Init("behact-actor", log_level); !s.ok()) return cli::BadFlag("behact-actor", s.message());

  auto cell = behact::LoadCellConfig(behact::ResolveProjectPath(cell_path));
  if (!cell.ok()) return Fail(cell.status().ToString());
  behact::actor::Policy::SetThreads(threads);
  std::shared_ptr<behact::actor::Policy> policy;
  std::string model_name, model_path;
  if (random_weights) {
    auto cfg = behact::actor::LoadActorConfig(preset);
    if (!cfg.ok()) return Fail(cfg.status().ToString());
    auto p = behact::actor::Policy::Create(*cfg, *cell, {"get red box", "get green box", "get blue box"}, 1);
    if (!p.ok()) return Fail(p.status().ToString());
    policy = std::move(*p);
    model_name = "random:" + preset;
  } else {
    auto paths = behact::ResolveProjectPathList(model);
    if (!paths.ok()) return Fail("--model: " + paths.status().message());
    auto p = behact::actor::Policy::LoadEnsemble(*paths, *cell);
    if (!p.ok()) {
      std::fprintf(stderr, "behact-actor: cannot load model: %s\n", p.status().ToString().c_str());
      return 1;
    }
    policy = std::move(*p);
    model_name = model_path = model;
  }

  policy->set_translation_decode(*decode);

  // Signals are taken synchronously by this thread; block them before any other thread starts.
  // SIGHUP reloads --model.
  struct sigaction hup {};
  hup.sa_handler = OnHangup;
  sigemptyset(&hup.sa_mask);
  sigaction(SIGHUP, &hup, nullptr);
  behact::process::BlockShutdownSignals(SIGHUP);

  // The service owns the served policy from here; a reload frees it once no batch holds it.
  behact::actor::ActorService service(std::move(policy), bo, model_name, model_path);
  grpc::EnableDefaultHealthCheckService(true);
  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort(listen, *grpc_credentials, &port);
  builder.RegisterService(service.grpc_service());
  builder.SetMaxReceiveMessageSize(64 << 20);
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  if (!server || port == 0) {
    std::fprintf(stderr, "behact-actor: cannot listen on %s\n", listen.c_str());
    return 1;
  }
  server->GetHealthCheckService()->SetServingStatus(true);

  httplib::Server http;
  std::thread http_thread;
  if (metrics_port >= 0) {
    http.Get("/metrics", [&](const httplib::Request&, httplib::Response& res) {
      res.set_content(service.metrics().Render(), "text/plain; version=0.0.4");
    });
    int mp = metrics_port;
    if (mp == 0)
      mp = http.bind_to_any_port(host);
    else if (!http.bind_to_port(host, mp))
      mp = -1;
    if (mp < 0) {
      std::fprintf(stderr, "behact-actor: cannot listen on metrics port %d\n", metrics_port);
      server->Shutdown();
      return 1;
    }
    http_thread = std::thread([&] { http.listen_after_bind(); });
    behact::log::Info("metrics_listening", {{"address", host + ":" + std::to_string(mp)}});
  }
  behact::log::Info("actor_serving", {{"model", model_name},
                                      {"preset", service.policy()->config().name},
                                      {"params", service.policy()->parameter_count()},
                                      {"ensemble_members", service.policy()->ensemble_extra_members() + 1},
                                      {"max_batch", bo.max_batch_size},
                                      {"max_queue_delay_ms", bo.max_queue_delay_ms},
                                      {"threads", threads},
                                      {"translation_decode", TranslationDecodeName(*decode)}});
  behact::process::AnnounceListening("127.0.0.1", port);

  while (!behact::process::ShutdownSignalWithin(100)) {
    if (!TakeHangup()) continue;
    if (random_weights) {
      behact::log::Warn("actor_reload_refused", {{"reason", "SIGHUP: the actor serves random weights, not --model"}});
      continue;
    }
    // The service logs the outcome; a failed load keeps the served model.
    (void)service.Reload(model_path);
  }
  behact::log::Info("actor_shutdown");
  server->GetHealthCheckService()->SetServingStatus(false);
  const auto deadline = std::chrono::system_clock::now() + std::chrono::seconds(5);
  service.batcher().Shutdown(std::chrono::steady_clock::now() + std::chrono::seconds(5));
  server->Shutdown(deadline);
  if (http_thread.joinable()) {
    http.stop();
    http_thread.join();
  }
  return 0;
}
