#include "gateway/up_cli.h"

// Before httplib.h: glibc's <resolv.h> (pulled in by httplib) defines `_res`, which Eigen uses.
#include "services/common/config.h"
#include "services/common/path_list.h"
#include "services/common/flags.h"
#include "services/common/process.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <grpcpp/grpcpp.h>
#include <httplib.h>

#include <algorithm>
#include <atomic>
#include <csignal>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "grpc/health/v1/health.grpc.pb.h"

namespace behact::gateway {
namespace {

using Clock = std::chrono::steady_clock;

constexpr const char* kUsage = R"(usage: behact up [options]

Starts sim, bridge, actor, brain and gateway on loopback and prints
`ready http://127.0.0.1:<port>`; Ctrl-C (SIGINT) or SIGTERM stops them all.

  --http-port N               the gateway's HTTP port (default 8080; 0 = ephemeral)
  --action-source actor|expert
                              where actions come from (default actor)
  --model PATH                actor model (default models/behact_cpu.pt; when missing the
                              actor serves random weights, with a warning); PATH,PATH,... serves
                              an ensemble of runs of the same network (behact-actor --model)
  --variation ID              the sim's initial scene (passed to behact-sim)
  --seed N                    the scene seed (sim and --reset-scene-per-job)
  --reset-scene-per-job ID    reset the sim to scene ID before every job
  --dds-domain N              DDS domain shared by sim and bridge (default 0)
  --token TOKEN               API token for the gateway (or BEHACT_API_TOKEN)
  --db PATH                   the gateway's job database (default behact-gateway.db)
  --corrections-dir DIR       the gateway records expert-sourced jobs there (HG-DAgger)
  --cell PATH                 cell config passed to every service
  --log-level LEVEL           passed to every service
  --bin-dir DIR               where the service binaries are (default: next to behact)
  --startup-timeout-s N       per service (default 180)
  --no-restart                do not restart a service that dies
  --help                      this text
)";

/// One supervised child process.
struct Child {
  std::string name;           // "behact-sim"
  std::string path;
  std::vector<std::string> args;  // without --listen
  bool grpc = true;
  std::string listen = "127.0.0.1:0";
  pid_t pid = -1;
  std::string address;        // from LISTENING
  int restarts = 0;
  // LISTENING line handoff from the reader thread.
  std::shared_ptr<std::mutex> mu = std::make_shared<std::mutex>();
  std::shared_ptr<std::string> listening = std::make_shared<std::string>();
  std::thread reader;
};

std::string SelfDir() {
  std::error_code ec;
  auto p = std::filesystem::read_symlink("/proc/self/exe", ec);
  return ec ? std::string(".") : p.parent_path().string();
}

/// Forks and execs the child with stdout on a pipe read by a thread that catches the
/// LISTENING line and forwards everything else to our stderr.
bool Spawn(Child* c) {
  int fds[2];
  if (pipe2(fds, O_CLOEXEC) != 0) return false;
  std::vector<std::string> argv_s = {c->path, "--listen", c->listen};
  argv_s.insert(argv_s.end(), c->args.begin(), c->args.end());
  std::vector<char*> argv;
  for (auto& s : argv_s) argv.push_back(s.data());
  argv.push_back(nullptr);
  pid_t parent = getpid();
  pid_t pid = fork();
  if (pid < 0) return false;
  if (pid == 0) {
    setpgid(0, 0);  // a terminal's Ctrl-C reaches `up` only, which stops children in order
    prctl(PR_SET_PDEATHSIG, SIGTERM);
    if (getppid() != parent) _exit(1);
    sigset_t none;
    sigemptyset(&none);
    sigprocmask(SIG_SETMASK, &none, nullptr);
    dup2(fds[1], STDOUT_FILENO);
    execv(argv[0], argv.data());
    std::fprintf(stderr, "up: cannot exec %s: %s\n", argv[0], std::strerror(errno));
    _exit(127);
  }
  close(fds[1]);
  c->pid = pid;
  if (c->reader.joinable()) c->reader.join();
  c->listening->clear();
  c->reader = std::thread([fd = fds[0], name = c->name, mu = c->mu, listening = c->listening] {
    FILE* f = fdopen(fd, "r");
    if (!f) return;
    char line[4096];
    while (std::fgets(line, sizeof(line), f)) {
      std::string s(line);
      if (!s.empty() && s.back() == '\n') s.pop_back();
      {
        std::lock_guard<std::mutex> l(*mu);
        if (listening->empty() && s.rfind("LISTENING ", 0) == 0) {
          *listening = s.substr(10);
          continue;
        }
      }
      std::fprintf(stderr, "[%s] %s\n", name.c_str(), s.c_str());
    }
    std::fclose(f);
  });
  return true;
}

bool Exited(pid_t pid, int* status) { return waitpid(pid, status, WNOHANG) == pid; }

std::string DescribeExit(int status) {
  if (WIFEXITED(status)) return "exit code " + std::to_string(WEXITSTATUS(status));
  if (WIFSIGNALED(status)) return "signal " + std::to_string(WTERMSIG(status));
  return "unknown status";
}

bool GrpcHealthy(const std::string& address) {
  auto ch = grpc::CreateChannel(address, grpc::InsecureChannelCredentials());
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
std::string AwaitReady(Child* c, std::chrono::seconds timeout) {
  auto deadline = Clock::now() + timeout;
  int status = 0;
  while (c->address.empty()) {
    {
      std::lock_guard<std::mutex> l(*c->mu);
      if (!c->listening->empty()) c->address = *c->listening;
    }
    if (!c->address.empty()) break;
    if (Exited(c->pid, &status)) {
      c->pid = -1;
      return c->name + " exited before listening (" + DescribeExit(status) + ")";
    }
    if (Clock::now() > deadline) return c->name + " printed no LISTENING line in time";
    if (StopSignalWithin(20)) return "interrupted while waiting for " + c->name;
  }
  while (!(c->grpc ? GrpcHealthy(c->address) : HttpHealthy(c->address))) {
    if (Exited(c->pid, &status)) {
      c->pid = -1;
      return c->name + " exited before it was healthy (" + DescribeExit(status) + ")";
    }
    if (Clock::now() > deadline) return c->name + " at " + c->address + " never became healthy";
    if (StopSignalWithin(50)) return "interrupted while waiting for " + c->name;
  }
  return "";
}

void StopAll(std::vector<Child*>& order) {
  for (Child* c : order) {
    if (c->pid <= 0) continue;
    kill(c->pid, SIGTERM);
    auto deadline = Clock::now() + std::chrono::seconds(15);
    int status = 0;
    bool gone = false;
    while (Clock::now() < deadline) {
      if (Exited(c->pid, &status)) {
        gone = true;
        break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    if (!gone) {
      std::fprintf(stderr, "up: %s did not stop in 15 s; killing it\n", c->name.c_str());
      kill(c->pid, SIGKILL);
      waitpid(c->pid, &status, 0);
    }
    const double took = std::chrono::duration<double>(Clock::now() - (deadline - std::chrono::seconds(15))).count();
    if (took > 2.0) std::fprintf(stderr, "up: %s took %.1f s to stop\n", c->name.c_str(), took);
    c->pid = -1;
  }
  for (Child* c : order) {
    if (c->reader.joinable()) c->reader.join();
  }
}


}  // namespace

bool StopSignalWithin(int ms) { return process::ShutdownSignalWithin(ms); }

void BlockStopSignals() { process::BlockShutdownSignals(SIGCHLD); }

struct Stack::Impl {
  StackOptions options;
  Child sim, bridge, actor, brain, gateway;
  StackAddresses addresses;
  std::vector<Child*> stop_order() { return {&gateway, &brain, &actor, &bridge, &sim}; }
  std::vector<Child*> all() { return {&sim, &bridge, &actor, &brain, &gateway}; }
};

Stack::Stack(StackOptions options) : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  m.options = std::move(options);
  const StackOptions& o = m.options;
  const std::string bin_dir = o.bin_dir.empty() ? SelfDir() : o.bin_dir;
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
  }
  for (Child* c : m.all()) c->path = bin_dir + "/" + c->name;
}

Stack::~Stack() { Stop(); }

const StackAddresses& Stack::addresses() const { return impl_->addresses; }

Status Stack::Start() {
  Impl& m = *impl_;
  std::string missing;
  for (Child* c : m.all()) {
    if (access(c->path.c_str(), X_OK) != 0) {
      missing += (missing.empty() ? "" : ", ") + c->path;
    }
  }
  if (!missing.empty()) return NotFoundError("missing service binary " + missing + " (build it with scripts/build)");
  auto fail = [&](const std::string& why) {
    Stop();
    if (why.rfind("interrupted", 0) == 0) return CancelledError(why);
    return UnavailableError(why);
  };
  std::vector<Child*> services = {&m.sim, &m.bridge, &m.actor, &m.brain};
  for (Child* c : services) {
    if (!Spawn(c)) return fail("cannot start " + c->name);
  }
  const auto timeout = std::chrono::seconds(m.options.startup_timeout_s);
  for (Child* c : services) {
    std::string err = AwaitReady(c, timeout);
    if (!err.empty()) return fail(err);
    c->listen = c->address;  // a restart comes back on the same port
    std::fprintf(stderr, "up: started %s pid=%d address=%s\n", c->name.c_str(), c->pid, c->address.c_str());
  }
  m.gateway.args = {"--brain", m.brain.address, "--actor", m.actor.address, "--bridge", m.bridge.address,
                    "--sim", m.sim.address};
  m.gateway.args.insert(m.gateway.args.end(), m.options.gateway_args.begin(), m.options.gateway_args.end());
  if (!Spawn(&m.gateway)) return fail("cannot start behact-gateway");
  if (std::string err = AwaitReady(&m.gateway, timeout); !err.empty()) return fail(err);
  m.gateway.listen = m.gateway.address;
  std::fprintf(stderr, "up: started %s pid=%d address=%s\n", m.gateway.name.c_str(), m.gateway.pid,
               m.gateway.address.c_str());
  m.addresses = {m.sim.address, m.bridge.address, m.actor.address, m.brain.address, m.gateway.address};
  return Status::Ok();
}

bool Stack::Supervise(bool restart) {
  Impl& m = *impl_;
  for (Child* c : m.all()) {
    int status = 0;
    if (c->pid <= 0 || !Exited(c->pid, &status)) continue;
    c->pid = -1;
    std::fprintf(stderr, "up: %s exited (%s)\n", c->name.c_str(), DescribeExit(status).c_str());
    if (!restart || c->restarts >= 20) continue;
    ++c->restarts;
    c->address.clear();
    if (!Spawn(c)) continue;
    std::string err = AwaitReady(c, std::chrono::seconds(m.options.startup_timeout_s));
    if (err.rfind("interrupted", 0) == 0) {
      std::fprintf(stderr, "up: %s\n", err.c_str());
      return false;
    }
    if (!err.empty()) {
      std::fprintf(stderr, "up: restart failed: %s\n", err.c_str());
      continue;
    }
    std::fprintf(stderr, "up: restarted %s pid=%d address=%s\n", c->name.c_str(), c->pid, c->address.c_str());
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
  std::string token, db, corrections, cell, log_level, bin_dir;
  bool restart = true;
  if (const char* t = std::getenv("BEHACT_API_TOKEN")) token = t;
  for (int i = 1; i < argc; ++i) {
    std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      std::fputs(kUsage, stdout);
      return 0;
    }
    if (a == "--no-restart") {
      restart = false;
      continue;
    }
    std::string v;
    if (!flags::NameAndValue(argc, argv, &i, &a, &v)) {
      std::fprintf(stderr, "up: missing value for %s (see --help)\n", a.c_str());
      return 2;
    }
    auto to_int = [&](int* out, int lo, int hi) {
      char* end = nullptr;
      long x = std::strtol(v.c_str(), &end, 10);
      if (v.empty() || *end || x < lo || x > hi) return false;
      *out = static_cast<int>(x);
      return true;
    };
    bool ok = true;
    if (a == "--http-port") ok = to_int(&http_port, 0, 65535);
    else if (a == "--dds-domain") ok = to_int(&dds_domain, 0, 232);
    else if (a == "--startup-timeout-s") ok = to_int(&startup_timeout_s, 1, 3600);
    else if (a == "--action-source") {
      ok = v == "actor" || v == "expert";
      action_source = v;
    } else if (a == "--model") model = v;
    else if (a == "--variation") variation = v;
    else if (a == "--seed") seed = v;
    else if (a == "--reset-scene-per-job") reset_variation = v;
    else if (a == "--token") token = v;
    else if (a == "--db") db = v;
    else if (a == "--corrections-dir") corrections = v;
    else if (a == "--cell") cell = v;
    else if (a == "--log-level") log_level = v;
    else if (a == "--bin-dir") bin_dir = v;
    else {
      std::fprintf(stderr, "up: unknown option %s (see --help)\n", a.c_str());
      return 2;
    }
    if (!ok) {
      std::fprintf(stderr, "up: bad value '%s' for %s (see --help)\n", v.c_str(), a.c_str());
      return 2;
    }
  }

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
    std::fprintf(stderr, "up: --model: %s (see --help)\n", model_paths.status().message().c_str());
    return 2;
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
  if (!log_level.empty()) o.gateway_args.insert(o.gateway_args.end(), {"--log-level", log_level});

  BlockStopSignals();
  Stack stack(o);
  if (Status s = stack.Start(); !s.ok()) {
    if (s.code() == StatusCode::kNotFound) {
      std::fprintf(stderr, "up: %s\n", s.message().c_str());
    } else {
      std::fprintf(stderr, "up: %s; stopping\n", s.message().c_str());
    }
    return 1;
  }
  std::printf("ready http://%s\n", stack.addresses().gateway.c_str());
  std::fflush(stdout);

  for (;;) {
    if (StopSignalWithin(100) || !stack.Supervise(restart)) {
      std::fprintf(stderr, "up: stopping the stack\n");
      stack.Stop();
      std::fprintf(stderr, "up: stopped\n");
      return 0;
    }
  }
}

}  // namespace behact::gateway
