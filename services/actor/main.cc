// behact-actor: the actor's gRPC inference service with dynamic batching.
#include <signal.h>

#include <algorithm>
#include <atomic>
#include <iterator>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>

#include "services/actor/actor_service.h"
#include "services/actor/policy.h"
#include "services/common/process.h"
#include "services/common/config.h"
#include "services/common/log.h"
#include "services/common/path_list.h"
// Last: <resolv.h>, which httplib pulls in, defines a macro `_res` that breaks Eigen.
#include <httplib.h>

namespace {

const char kUsage[] =
    "usage: behact-actor [--model RUN_DIR/model.pt | --random-weights] [options]\n"
    "  --model PATH              checkpoint file or run directory (default models/behact_cpu.pt); PATH,PATH,...\n"
    "                            serves an ensemble of runs of the same network (e.g. other seeds), one\n"
    "                            forward per member, their log-probabilities averaged\n"
    "  --random-weights          serve an untrained model of --preset (benchmarks, smoke tests)\n"
    "  --preset FILE             preset for --random-weights (default configs/actor_cpu.json)\n"
    "  --listen HOST:PORT        gRPC address (default 127.0.0.1:50052; port 0 = ephemeral)\n"
    "  --cell FILE               cell config (default configs/cell.json)\n"
    "  --threads N               cores the actor computes on (default: the CPUs it may run on): a\n"
    "                            batch's rows run in chunks on N threads, one item on N intra-op threads\n"
    "  --translation-decode M    local_mean (default: the expected voxel centre around the best\n"
    "                            voxel) | argmax (the best voxel's centre)\n"
    "  --max-batch N             largest dynamic batch (default 8)\n"
    "  --max-queue-delay-ms MS   longest wait for a batch to fill (default 2)\n"
    "  --max-queue N             bounded queue; beyond it RESOURCE_EXHAUSTED (default 256)\n"
    "  --workers N               batch workers (default 1)\n"
    "  --metrics-port PORT       Prometheus text metrics at http://HOST:PORT/metrics (default off)\n"
    "  --log-level LEVEL         debug|info|warn|error (default info)\n";

int Fail(const std::string& m) {
  std::fprintf(stderr, "behact-actor: %s\n", m.c_str());
  return 2;
}

bool ParseNum(const char* s, double* out) {
  char* end = nullptr;
  *out = std::strtod(s, &end);
  return end && *end == '\0' && end != s;
}

}  // namespace

int main(int argc, char** argv) {
  std::string model = "models/behact_cpu.pt", preset = "configs/actor_cpu.json", listen = "127.0.0.1:50052";
  std::string cell_path = "configs/cell.json", log_level = "info";
  auto decode = behact::actor::TranslationDecode::kLocalMean;
  bool random_weights = false;
  int threads = behact::process::UsableCpus(), metrics_port = -1;
  behact::actor::BatcherOptions bo;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      std::fputs(kUsage, stdout);
      return 0;
    }
    if (a == "--random-weights") {
      random_weights = true;
      continue;
    }
    static const char* kValued[] = {"--model", "--preset", "--listen", "--cell", "--log-level", "--threads",
                                    "--max-batch", "--max-queue-delay-ms", "--max-queue", "--workers",
                                    "--metrics-port", "--translation-decode"};
    if (std::none_of(std::begin(kValued), std::end(kValued), [&](const char* f) { return a == f; })) {
      return Fail("unknown flag '" + a + "' (see --help)");
    }
    if (i + 1 >= argc) return Fail(a + " needs a value (see --help)");
    const char* v = argv[++i];
    double num = 0;
    auto need_num = [&](double lo) { return ParseNum(v, &num) && num >= lo; };
    if (a == "--model") model = v;
    else if (a == "--preset") preset = v;
    else if (a == "--listen") listen = v;
    else if (a == "--cell") cell_path = v;
    else if (a == "--log-level") log_level = v;
    else if (a == "--translation-decode") {
      auto d = behact::actor::ParseTranslationDecode(v);
      if (!d.ok()) return Fail(d.status().message());
      decode = *d;
    }
    else if (a == "--threads") { if (!need_num(1)) return Fail("--threads expects an integer >= 1"); threads = int(num); }
    else if (a == "--max-batch") { if (!need_num(1)) return Fail("--max-batch expects an integer >= 1"); bo.max_batch_size = int(num); }
    else if (a == "--max-queue-delay-ms") { if (!need_num(0)) return Fail("--max-queue-delay-ms expects a number >= 0"); bo.max_queue_delay_ms = num; }
    else if (a == "--max-queue") { if (!need_num(1)) return Fail("--max-queue expects an integer >= 1"); bo.max_queue_size = int(num); }
    else if (a == "--workers") { if (!need_num(1)) return Fail("--workers expects an integer >= 1"); bo.workers = int(num); }
    else if (a == "--metrics-port") { if (!need_num(0) || num > 65535) return Fail("--metrics-port expects 0..65535"); metrics_port = int(num); }
    else return Fail("unknown flag '" + a + "' (see --help)");
  }
  const auto colon = listen.rfind(':');
  if (colon == std::string::npos) return Fail("--listen expects HOST:PORT, got '" + listen + "'");
  const std::string host = listen.substr(0, colon);
  if (auto s = behact::log::Init("behact-actor", log_level); !s.ok()) return Fail(s.message());

  auto cell = behact::LoadCellConfig(behact::ResolveProjectPath(cell_path));
  if (!cell.ok()) return Fail(cell.status().ToString());
  behact::actor::Policy::SetThreads(threads);
  std::unique_ptr<behact::actor::Policy> policy;
  std::string model_name;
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
    model_name = model;
  }

  policy->set_translation_decode(decode);

  // Signals are taken synchronously by this thread; block them before any other thread starts.
  behact::process::BlockShutdownSignals();

  behact::actor::ActorService service(policy.get(), bo, model_name);
  grpc::EnableDefaultHealthCheckService(true);
  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort(listen, grpc::InsecureServerCredentials(), &port);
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
    if (mp == 0) mp = http.bind_to_any_port(host);
    else if (!http.bind_to_port(host, mp)) mp = -1;
    if (mp < 0) {
      std::fprintf(stderr, "behact-actor: cannot listen on metrics port %d\n", metrics_port);
      server->Shutdown();
      return 1;
    }
    http_thread = std::thread([&] { http.listen_after_bind(); });
    behact::log::Info("metrics_listening", {{"address", host + ":" + std::to_string(mp)}});
  }
  behact::log::Info("actor_serving",
                    {{"model", model_name}, {"preset", policy->config().name}, {"params", policy->parameter_count()},
                     {"ensemble_members", policy->ensemble_extra_members() + 1}, {"max_batch", bo.max_batch_size},
                     {"max_queue_delay_ms", bo.max_queue_delay_ms},
                     {"threads", threads}, {"translation_decode", TranslationDecodeName(decode)}});
  behact::process::AnnounceListening("127.0.0.1", port);

  const int sig = behact::process::WaitForShutdownSignal();
  behact::log::Info("actor_shutdown", {{"signal", sig}});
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
