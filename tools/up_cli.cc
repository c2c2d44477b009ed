#include "tools/up_cli.h"

// Eigen (through config.h) before httplib: <resolv.h>, which httplib includes, defines `_res`,
// a name Eigen's headers use.
#include "services/common/config.h"

#include <unistd.h>

#include <grpcpp/grpcpp.h>
#include <httplib.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include "grpc/health/v1/health.grpc.pb.h"
#include "services/common/child_process.h"
#include "services/common/cli.h"
#include "services/common/grpc_security.h"
#include "services/common/path_list.h"
#include "services/common/process.h"
#include "services/common/secrets.h"

namespace behact::tools {
namespace {

using Clock = std::chrono::steady_clock;

/// One supervised child process.
struct Child {
  std::string name;  // "behact-sim"
  std::string path;
  std::vector<std::string> args;  // without --listen
  bool grpc = true;
  std::string listen = "127.0.0.1:0";
  std::string address;  // from LISTENING
  int restarts = 0;
  process::ChildProcess process;
};

// Each child gets its own process group (a terminal's Ctrl-C reaches `up` only, which stops the
// children in order) and SIGTERM when `up` dies.
Status Spawn(Child* c) {
  std::vector<std::string> argv = {c->path, "--listen", c->listen};
  argv.insert(argv.end(), c->args.begin(), c->args.end());
  process::ChildOptions o;
  o.name = c->name;
  o.own_process_group = true;
  c->address.clear();
  return c->process.Start(argv, o);
}

bool GrpcHealthy(const std::string& address, const grpc_security::Credentials& credentials) {
  auto ch = credentials.Channel(address);
  auto stub = grpc::health::v1::Health::NewStub(ch);
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(500));
  ctx.set_wait_for_ready(true);
  grpc::health::v1::HealthCheckRequest req;
  grpc::health::v1::HealthCheckResponse resp;
  return stub->Check(&ctx, req, &resp).ok() && resp.status() == grpc::health::v1::HealthCheckResponse::SERVING;
}

bool HttpHealthy(const std::string& address) {
  size_t colon = address.rfind(':');
  httplib::Client cli(address.substr(0, colon), std::atoi(address.c_str() + colon + 1));
  cli.set_connection_timeout(0, 500000);
  cli.set_read_timeout(1, 0);
  auto r = cli.Get("/healthz");
  return r && r->status == 200;
}

/// Waits for the LISTENING line and for health. Returns "" or the reason it failed.
std::string AwaitReady(Child* c, std::chrono::seconds timeout, const grpc_security::Credentials& credentials) {
  const auto deadline = Clock::now() + timeout;
  auto address = c->process.WaitForListening(timeout, [] { return StopSignalWithin(0); });
  if (!address.ok()) return address.status().message();
  c->address = *address;
  while (!(c->grpc ? GrpcHealthy(c->address, credentials) : HttpHealthy(c->address))) {
    std::string how;
    if (!c->process.Running(&how)) return c->name + " exited before it was healthy (" + how + ")";
    if (Clock::now() > deadline) return c->name + " at " + c->address + " never became healthy";
    if (StopSignalWithin(50)) return "interrupted while waiting for " + c->name;
  }
  return "";
}

void StopAll(const std::vector<Child*>& order) {
  for (Child* c : order) {
    if (!c->process.Running()) continue;
    const double took = c->process.Stop(std::chrono::seconds(15));
    if (took > 2.0) std::fprintf(stderr, "up: %s took %.1f s to stop\n", c->name.c_str(), took);
  }
}

}  // namespace

bool StopSignalWithin(int ms) { return process::ShutdownSignalWithin(ms); }

void BlockStopSignals() { process::BlockShutdownSignals(SIGCHLD); }

struct Stack::Impl {
  StackOptions options;
  Child sim, bridge, actor, brain, gateway;
  StackAddresses addresses;
  grpc_security::Credentials credentials;  // for the health checks
  std::vector<Child*> stop_order() { return {&gateway, &brain, &actor, &bridge, &sim}; }
  std::vector<Child*> all() { return {&sim, &bridge, &actor, &brain, &gateway}; }
};

StackOptions ToolStackOptions(const std::string& bin_dir, int dds_domain, int startup_timeout_s,
                              const std::string& cell, const std::string& log_level) {
  StackOptions o;
  o.bin_dir = bin_dir;
  o.http_port = 0;
  o.dds_domain = dds_domain >= 0 ? dds_domain : 200 + getpid() % 30;
  o.startup_timeout_s = startup_timeout_s;
  if (!cell.empty()) o.common_args.insert(o.common_args.end(), {"--cell", cell});
  o.common_args.insert(o.common_args.end(), {"--log-level", log_level});
  return o;
}

Stack::Stack(StackOptions options) : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  m.options = std::move(options);
  const StackOptions& o = m.options;
  const std::string bin_dir = o.bin_dir.empty() ? process::SelfDir() : o.bin_dir;
  const std::string domain = std::to_string(o.dds_domain);
  m.sim.name = "behact-sim";
  m.sim.args = {"--dds-domain", domain};
  m.sim.args.insert(m.sim.args.end(), o.sim_args.begin(), o.sim_args.end());
  m.bridge.name = "behact-bridge";
  m.bridge.args = {"--dds-domain", domain};
  m.bridge.args.insert(m.bridge.args.end(), o.bridge_args.begin(), o.bridge_args.end());
  m.actor.name = "behact-actor";
  m.actor.args = o.actor_args;
  m.brain.name = "behact-brain";
  m.brain.args = o.brain_args;
  m.gateway.name = "behact-gateway";
  m.gateway.grpc = false;
  m.gateway.listen = "127.0.0.1:" + std::to_string(o.http_port);
  for (Child* c : {&m.sim, &m.bridge, &m.actor, &m.brain}) {
    c->args.insert(c->args.end(), o.common_args.begin(), o.common_args.end());
    if (!o.grpc_token_file.empty()) c->args.insert(c->args.end(), {"--grpc-token-file", o.grpc_token_file});
  }
  for (Child* c : m.all()) c->path = bin_dir + "/" + c->name;
}

Stack::~Stack() { Stop(); }

const StackAddresses& Stack::addresses() const { return impl_->addresses; }

int Stack::Pid(const std::string& name) const {
  for (Child* c : impl_->all()) {
    if (c->name == name && !c->address.empty()) return c->process.pid();
  }
  return 0;
}

bool Stack::Kill(const std::string& name, int signal) {
  for (Child* c : impl_->all()) {
    if (c->name == name && !c->address.empty()) return c->process.Signal(signal);
  }
  return false;
}

Status Stack::Start() {
  Impl& m = *impl_;
  std::string missing;
  for (Child* c : m.all()) {
    if (access(c->path.c_str(), X_OK) != 0) {
      missing += (missing.empty() ? "" : ", ") + c->path;
    }
  }
  if (!missing.empty()) return NotFoundError("missing service binary " + missing + " (build it with scripts/build)");
  auto credentials = grpc_security::Credentials::Load({.token_file = m.options.grpc_token_file});
  if (!credentials.ok()) return credentials.status();
  m.credentials = *credentials;
  auto fail = [&](const std::string& why) {
    Stop();
    if (why.rfind("interrupted", 0) == 0) return CancelledError(why);
    return UnavailableError(why);
  };
  std::vector<Child*> services = {&m.sim, &m.bridge, &m.actor, &m.brain};
  for (Child* c : services) {
    if (Status s = Spawn(c); !s.ok()) return fail("cannot start " + c->name + ": " + s.message());
  }
  const auto timeout = std::chrono::seconds(m.options.startup_timeout_s);
  for (Child* c : services) {
    std::string err = AwaitReady(c, timeout, m.credentials);
    if (!err.empty()) return fail(err);
    c->listen = c->address;  // a restart comes back on the same port
    std::fprintf(stderr, "up: started %s pid=%d address=%s\n", c->name.c_str(), c->process.pid(), c->address.c_str());
  }
  m.gateway.args = {"--brain",  m.brain.address,  "--actor", m.actor.address,
                    "--bridge", m.bridge.address, "--sim",   m.sim.address};
  if (!m.options.grpc_token_file.empty()) {
    m.gateway.args.insert(m.gateway.args.end(), {"--grpc-token-file", m.options.grpc_token_file});
  }
  m.gateway.args.insert(m.gateway.args.end(), m.options.gateway_args.begin(), m.options.gateway_args.end());
  if (Status s = Spawn(&m.gateway); !s.ok()) return fail("cannot start behact-gateway: " + s.message());
  if (std::string err = AwaitReady(&m.gateway, timeout, m.credentials); !err.empty()) return fail(err);
  m.gateway.listen = m.gateway.address;
  std::fprintf(stderr, "up: started %s pid=%d address=%s\n", m.gateway.name.c_str(), m.gateway.process.pid(),
               m.gateway.address.c_str());
  m.addresses = {m.sim.address, m.bridge.address, m.actor.address, m.brain.address, m.gateway.address};
  return Status::Ok();
}

bool Stack::Supervise(bool restart) {
  Impl& m = *impl_;
  for (Child* c : m.all()) {
    std::string how;
    if (c->address.empty() || c->process.Running(&how)) continue;
    c->address.clear();
    c->process.Stop(std::chrono::seconds(0));  // joins the output reader
    std::fprintf(stderr, "up: %s exited (%s)\n", c->name.c_str(), how.c_str());
    if (!restart || c->restarts >= 20) continue;
    ++c->restarts;
    if (Status s = Spawn(c); !s.ok()) {
      std::fprintf(stderr, "up: restart failed: %s\n", s.message().c_str());
      continue;
    }
    std::string err = AwaitReady(c, std::chrono::seconds(m.options.startup_timeout_s), m.credentials);
    if (err.rfind("interrupted", 0) == 0) {
      std::fprintf(stderr, "up: %s\n", err.c_str());
      return false;
    }
    if (!err.empty()) {
      std::fprintf(stderr, "up: restart failed: %s\n", err.c_str());
      continue;
    }
    std::fprintf(stderr, "up: restarted %s pid=%d address=%s\n", c->name.c_str(), c->process.pid(), c->address.c_str());
  }
  return true;
}

void Stack::Stop() {
  auto order = impl_->stop_order();
  StopAll(order);
}

int UpMain(int argc, char** argv) {
  int http_port = 8080, dds_domain = 0, startup_timeout_s = 180;
  std::string action_source = "actor", model = "models/behact_cpu.pt", variation, seed, reset_variation;
  std::string token, db, corrections, record_dir, cell, log_level, bin_dir, grpc_token_file, run_dir;
  bool no_restart = false;
  if (const char* t = std::getenv("BEHACT_API_TOKEN")) token = t;

  CLI::App app(
      "Starts sim, bridge, actor, brain and gateway on loopback and prints `ready http://127.0.0.1:<port>`; "
      "Ctrl-C (SIGINT) or SIGTERM stops them all.",
      "behact up");
  app.add_option("--http-port", http_port, "the gateway's HTTP port (0 = ephemeral)")
      ->check(CLI::Range(0, 65535))
      ->capture_default_str();
  app.add_option("--action-source", action_source, "where actions come from")
      ->check(CLI::IsMember({"actor", "expert"}))
      ->capture_default_str();
  app.add_option("--model", model,
                 "actor model (when missing the actor serves random weights, with a warning); PATH,PATH,... "
                 "serves an ensemble of runs of the same network")
      ->capture_default_str();
  app.add_option("--variation", variation, "the sim's initial scene (passed to behact-sim)");
  app.add_option("--seed", seed, "the scene seed (sim and --reset-scene-per-job)");
  app.add_option("--reset-scene-per-job", reset_variation, "reset the sim to scene ID before every job");
  cli::AddDdsDomain(app, &dds_domain, "DDS domain shared by sim and bridge");
  app.add_option("--token", token, "API token for the gateway (or BEHACT_API_TOKEN)");
  app.add_option("--db", db, "the gateway's job database (default behact-gateway.db)");
  app.add_option("--corrections-dir", corrections, "the gateway records expert-sourced jobs and supervised runs there (HG-DAgger)");
  app.add_option("--record-dir", record_dir, "record every executed job as an MCAP file DIR/<job id>.mcap");
  cli::AddCell(app, &cell, "cell config passed to every service");
  cli::AddLogLevel(app, &log_level, "passed to every service");
  app.add_option("--bin-dir", bin_dir, "where the service binaries are (default: next to behact)");
  app.add_option("--startup-timeout-s", startup_timeout_s, "per service")
      ->check(CLI::Range(1, 3600))
      ->capture_default_str();
  app.add_flag("--no-restart", no_restart, "do not restart a service that dies");
  app.add_option("--grpc-token-file", grpc_token_file,
                 "the token every gRPC call in the stack carries (default: a new random one in the run folder)")
      ->type_name("PATH");
  app.add_option("--run-dir", run_dir, "where the generated token file goes (default: a new private folder in TMPDIR)")
      ->type_name("DIR");
  if (auto code = cli::Parse(app, argc, argv)) return *code;
  const bool restart = !no_restart;

  StackOptions o;
  o.bin_dir = bin_dir;
  o.http_port = http_port;
  o.dds_domain = dds_domain;
  o.startup_timeout_s = startup_timeout_s;
  if (!cell.empty()) o.common_args.insert(o.common_args.end(), {"--cell", cell});
  if (!log_level.empty()) o.common_args.insert(o.common_args.end(), {"--log-level", log_level});
  if (!variation.empty()) o.sim_args.insert(o.sim_args.end(), {"--variation", variation});
  if (!seed.empty()) o.sim_args.insert(o.sim_args.end(), {"--seed", seed});
  const auto model_paths = ResolveProjectPathList(model);
  if (!model_paths.ok()) {
    return cli::BadFlag("behact up", "--model: " + model_paths.status().message());
  }
  const std::string model_path = JoinPathList(*model_paths);
  const auto missing = std::find_if(model_paths->begin(), model_paths->end(),
                                    [](const std::string& p) { return !std::filesystem::exists(p); });
  if (missing == model_paths->end()) {
    o.actor_args = {"--model", model_path};
  } else if (model_paths->size() > 1) {
    std::fprintf(stderr, "up: %s, a model of the ensemble, not found\n", missing->c_str());
    return 1;
  } else {
    // No trained model yet: serve an untrained one so the stack still runs end to end.
    std::fprintf(stderr,
                 "up: warning: actor model %s not found (train one with `behact train`); the actor serves random "
                 "weights\n",
                 model_path.c_str());
    o.actor_args = {"--random-weights"};
  }
  o.gateway_args = {"--action-source", action_source};
  if (!reset_variation.empty()) o.gateway_args.insert(o.gateway_args.end(), {"--reset-scene-per-job", reset_variation});
  if (!seed.empty()) o.gateway_args.insert(o.gateway_args.end(), {"--seed", seed});
  if (!token.empty()) o.gateway_args.insert(o.gateway_args.end(), {"--token", token});
  if (!db.empty()) o.gateway_args.insert(o.gateway_args.end(), {"--db", db});
  if (!corrections.empty()) o.gateway_args.insert(o.gateway_args.end(), {"--corrections-dir", corrections});
  if (!record_dir.empty()) {
    // One absolute folder for both: the gateway names the files, the bridge writes them.
    const std::string dir = std::filesystem::absolute(record_dir).lexically_normal().string();
    o.gateway_args.insert(o.gateway_args.end(), {"--record-dir", dir});
    o.bridge_args.insert(o.bridge_args.end(), {"--record-dir", dir});
  }
  if (!log_level.empty()) o.gateway_args.insert(o.gateway_args.end(), {"--log-level", log_level});

  // The generated token lives as long as the stack: removed at exit, with a folder made for it.
  std::string generated_token, generated_dir;
  if (grpc_token_file.empty()) {
    if (run_dir.empty()) {
      const char* tmp = std::getenv("TMPDIR");
      std::string pattern = std::string(tmp && *tmp ? tmp : "/tmp") + "/behact-up-XXXXXX";
      if (::mkdtemp(pattern.data()) == nullptr) {
        std::fprintf(stderr, "up: cannot create a run folder in %s\n", pattern.c_str());
        return 1;
      }
      run_dir = generated_dir = pattern;
    } else {
      std::error_code ec;
      std::filesystem::create_directories(run_dir, ec);
    }
    generated_token = grpc_token_file = run_dir + "/grpc-token";
    if (auto made = WriteRandomSecretFile(grpc_token_file); !made.ok()) {
      std::fprintf(stderr, "up: %s\n", made.status().message().c_str());
      return 1;
    }
  }
  o.grpc_token_file = grpc_token_file;
  const auto remove_generated = [&] {
    std::error_code ec;
    if (!generated_token.empty()) std::filesystem::remove(generated_token, ec);
    if (!generated_dir.empty()) std::filesystem::remove(generated_dir, ec);
  };
  std::fprintf(stderr, "up: gRPC token file %s (pass it as --grpc-token-file to clients of the services)\n",
               grpc_token_file.c_str());

  BlockStopSignals();
  Stack stack(o);
  if (Status s = stack.Start(); !s.ok()) {
    if (s.code() == StatusCode::kNotFound) {
      std::fprintf(stderr, "up: %s\n", s.message().c_str());
    } else {
      std::fprintf(stderr, "up: %s; stopping\n", s.message().c_str());
    }
    remove_generated();
    return 1;
  }
  std::printf("ready http://%s\n", stack.addresses().gateway.c_str());
  std::fflush(stdout);

  for (;;) {
    if (StopSignalWithin(100) || !stack.Supervise(restart)) {
      std::fprintf(stderr, "up: stopping the stack\n");
      stack.Stop();
      std::fprintf(stderr, "up: stopped\n");
      remove_generated();
      return 0;
    }
  }
}

}  // namespace behact::tools
