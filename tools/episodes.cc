#include "tools/episodes.h"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <thread>

#include <grpcpp/grpcpp.h>
#include <CLI/CLI.hpp>

#include "behact/v1/robot_bridge.grpc.pb.h"
#include "services/common/cell_config.h"
#include "services/common/child_process.h"
#include "services/common/cli.h"
#include "services/common/config.h"
#include "services/common/log.h"
#include "services/common/process.h"
#include "services/dds/participant.h"
#include "services/demos/demo_format.h"
#include "services/wire/wire.h"
#include "sim/dds_driver.h"
#include "sim/sim_core.h"
#include "sim/tasks.h"

namespace behact::tools {
namespace {

using sim::ArmSnapshot;
using sim::ExpertKeyframe;
using sim::SimCore;
using sim::SuccessResult;
using sim::TaskVariation;

struct EpisodeOptions {
  std::string bridge_path;  // the behact-bridge binary
  std::string cell_path;    // passed to the bridge
  uint32_t dds_domain = 0;
  std::vector<std::string> variations;  // empty: every expressible variation
  bool seen_only = false;
  int seeds = 10;  // episodes per variation
  uint64_t first_seed = 0;
  int distractors = 2;
  double execute_timeout_s = 30.0;
  std::string out_dir;  // record mode: where episodes go
};

// The bridge on the cell's DDS domain, as a child process announcing its gRPC address.
StatusOr<std::string> StartBridge(const EpisodeOptions& o, process::ChildProcess* bridge) {
  process::ChildOptions co;
  co.name = "behact-bridge";
  BEHACT_RETURN_IF_ERROR(bridge->Start({o.bridge_path, "--listen", "127.0.0.1:0", "--dds-domain",
                                        std::to_string(o.dds_domain), "--cell", o.cell_path, "--log-level", "warn"},
                                       co));
  return bridge->WaitForListening(std::chrono::seconds(30));
}

using Clock = std::chrono::steady_clock;

struct Keyframe {
  std::string behavior;
  Observation observation;
  ExpertKeyframe action;
};

struct EpisodeResult {
  bool success = false;
  std::string reason;
  std::vector<Keyframe> keyframes;
};

class Driver {
 public:
  Driver(SimCore* core, const EpisodeOptions& o, std::shared_ptr<grpc::Channel> ch)
      : core_(core), options_(o), stub_(v1::RobotBridge::NewStub(ch)) {}

  // The latest observation with frames newer than `min_stamp_ns` (polled, up to 5 s).
  StatusOr<Observation> Observe(int64_t min_stamp_ns) {
    Status last = UnavailableError("no observation");
    const auto deadline = Clock::now() + std::chrono::seconds(5);
    while (Clock::now() < deadline) {
      grpc::ClientContext ctx;
      ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(2));
      v1::ObserveRequest req;
      req.set_min_stamp_ns(min_stamp_ns);
      v1::ObserveResponse resp;
      const grpc::Status s = stub_->Observe(&ctx, req, &resp);
      if (s.ok() && resp.observation().frames_size() > 0) {
        auto obs = wire::FromProto(resp.observation());
        bool fresh = obs.ok();
        for (const auto& f : obs.ok() ? obs->frames : std::vector<RgbdFrame>{})
          fresh = fresh && f.stamp_ns > min_stamp_ns;
        if (fresh) return obs;
      } else if (!s.ok()) {
        last = wire::FromGrpc(s);
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return last.WithContext("Observe");
  }

  EpisodeResult Run(const TaskVariation& v, uint64_t seed, bool record) {
    EpisodeResult r;
    auto reset = core_->ResetScene(v.id, seed, options_.distractors);
    if (!reset.ok()) {
      r.reason = reset.status().ToString();
      return r;
    }
    int64_t since = dds::NowNs();
    // The bridge must have seen the homed arm before the first motion.
    if (auto o = Observe(since); !o.ok()) {
      r.reason = "bridge never saw the reset scene: " + o.status().ToString();
      return r;
    }
    for (size_t k = 0; k < v.behaviors.size(); ++k) {
      const std::string& b = v.behaviors[k];
      Keyframe kf;
      kf.behavior = b;
      if (record) {
        auto o = Observe(since);
        if (!o.ok()) {
          r.reason = "keyframe " + std::to_string(k) + ": " + o.status().ToString();
          return r;
        }
        kf.observation = std::move(*o);
      }
      auto a = core_->ExpertAction(b);
      if (!a.ok()) {
        r.reason = "expert '" + b + "': " + a.status().ToString();
        return r;
      }
      kf.action = *a;
      grpc::ClientContext ctx;
      ctx.set_deadline(std::chrono::system_clock::now() +
                       std::chrono::milliseconds(static_cast<int64_t>(options_.execute_timeout_s * 1000)));
      v1::ExecuteRequest req;
      *req.mutable_action() = wire::ToProto(a->action);
      req.set_suction_on(a->suction_on);
      v1::ExecuteResponse resp;
      const grpc::Status s = stub_->Execute(&ctx, req, &resp);
      if (!s.ok()) {
        r.reason = "'" + b + "': Execute " + wire::FromGrpc(s).ToString();
        return r;
      }
      // The suction command follows the motion; wait until the sim applied it.
      const auto deadline = Clock::now() + std::chrono::seconds(2);
      while (Clock::now() < deadline) {
        const ArmSnapshot snap = core_->Snapshot();
        if (snap.suction_on == a->suction_on && !snap.moving) break;
        std::this_thread::sleep_for(std::chrono::milliseconds(2));
      }
      since = dds::NowNs();
      r.keyframes.push_back(std::move(kf));
    }
    const SuccessResult s = core_->CheckSuccess();
    r.success = s.success;
    r.reason = s.reason;
    return r;
  }

 private:
  SimCore* core_;
  const EpisodeOptions& options_;
  std::unique_ptr<v1::RobotBridge::Stub> stub_;
};

std::vector<const TaskVariation*> Select(const SimCore& core, const EpisodeOptions& o, Status* error) {
  std::vector<const TaskVariation*> out;
  for (const auto& v : core.variations()) {
    if (!v.expressible || (o.seen_only && !v.seen)) continue;
    if (!o.variations.empty() && std::find(o.variations.begin(), o.variations.end(), v.id) == o.variations.end())
      continue;
    out.push_back(&v);
  }
  for (const auto& id : o.variations) {
    bool found = false;
    for (const auto& v : core.variations()) found = found || v.id == id;
    if (!found) *error = InvalidArgumentError("unknown variation '" + id + "'");
  }
  return out;
}

demos::Episode ToDemoEpisode(const TaskVariation& v, uint64_t seed, const EpisodeResult& r) {
  demos::Episode e;
  e.name = demos::EpisodeName(v.id, seed);
  e.variation = v.id;
  e.task_family = v.task_family;
  e.command = v.command;
  e.seed = static_cast<int64_t>(seed);
  e.seen = v.seen;
  e.success = r.success;
  e.source = "recorder";
  for (size_t k = 0; k < r.keyframes.size(); ++k) {
    const Keyframe& kf = r.keyframes[k];
    demos::Keyframe d;
    d.index = static_cast<int>(k);
    d.behavior = kf.behavior;
    d.observation = kf.observation;
    d.action = kf.action.action;
    // The simulator's world frame is the robot base frame.
    d.target.T_base_tool = kf.action.T_world_tool;
    d.target.suction_on = kf.action.suction_on;
    e.keyframes.push_back(std::move(d));
  }
  return e;
}

Status RunExpertEvaluation(Driver& driver, const std::vector<const TaskVariation*>& selected, const EpisodeOptions& o) {
  int total = 0, ok = 0, seen_total = 0, seen_ok = 0;
  std::printf("%-28s %-7s %s\n", "variation", "split", "success");
  for (const TaskVariation* v : selected) {
    int n_ok = 0;
    std::string first_failure;
    for (int s = 0; s < o.seeds; ++s) {
      const EpisodeResult r = driver.Run(*v, o.first_seed + s, false);
      n_ok += r.success;
      if (!r.success && first_failure.empty())
        first_failure = "seed " + std::to_string(o.first_seed + s) + ": " + r.reason;
    }
    total += o.seeds;
    ok += n_ok;
    if (v->seen) {
      seen_total += o.seeds;
      seen_ok += n_ok;
    }
    std::printf("%-28s %-7s %d/%d%s%s\n", v->id.c_str(), v->seen ? "seen" : "unseen", n_ok, o.seeds,
                first_failure.empty() ? "" : "  ", first_failure.c_str());
    std::fflush(stdout);
  }
  const int unseen_total = total - seen_total, unseen_ok = ok - seen_ok;
  std::printf("seen %d/%d, unseen %d/%d\n", seen_ok, seen_total, unseen_ok, unseen_total);
  std::printf("expert_success_rate=%.4f\n", total > 0 ? static_cast<double>(ok) / total : 0.0);
  std::fflush(stdout);
  return Status::Ok();
}

Status RecordDemonstrations(Driver& driver, const std::vector<const TaskVariation*>& selected,
                            const EpisodeOptions& o) {
  std::vector<std::string> names;
  int ok = 0, total = 0;
  for (const TaskVariation* v : selected) {
    for (int s = 0; s < o.seeds; ++s) {
      const uint64_t seed = o.first_seed + s;
      const EpisodeResult r = driver.Run(*v, seed, true);
      ++total;
      if (r.keyframes.size() != v->behaviors.size()) {
        log::Warn("demo_incomplete", {{"variation", v->id}, {"seed", seed}, {"reason", r.reason}});
        continue;
      }
      const demos::Episode e = ToDemoEpisode(*v, seed, r);
      BEHACT_RETURN_IF_ERROR(demos::WriteEpisode(o.out_dir, e));
      names.push_back(e.name);
      // The index is rewritten after every episode, so an interrupted run keeps what it recorded.
      BEHACT_RETURN_IF_ERROR(demos::WriteIndex(o.out_dir, names));
      ok += r.success;
      std::printf("%s %s%s\n", e.name.c_str(), r.success ? "success" : "failure: ", r.success ? "" : r.reason.c_str());
      std::fflush(stdout);
    }
  }
  BEHACT_RETURN_IF_ERROR(demos::WriteIndex(o.out_dir, names));
  std::printf("recorded %zu episodes (%d successful of %d run) in %s\n", names.size(), ok, total, o.out_dir.c_str());
  return Status::Ok();
}

// The flags both subcommands share: the cell, the scenes and the bridge.
struct CommonFlags {
  std::string cell_path = DefaultCellConfigPath();
  std::string tasks_path = sim::DefaultTasksPath();
  std::string bridge_path;
  std::string log_level = "warn";
  std::vector<std::string> variations;
  bool seen_only = false;
  uint64_t seed = 0;
  int distractors = 2;
  int dds_domain = -1;

  void Add(CLI::App& app) {
    cli::AddCell(app, &cell_path);
    app.add_option("--tasks", tasks_path, "task variations")->capture_default_str();
    app.add_option("--bridge", bridge_path, "the bridge binary (default: behact-bridge next to this binary)");
    app.add_option("--variations", variations, "only these variation ids (comma-separated)")->delimiter(',');
    app.add_flag("--seen-only", seen_only, "only the seen variations");
    app.add_option("--seed", seed, "the first scene seed")->check(cli::NonNegative())->capture_default_str();
    app.add_option("--distractors", distractors, "distractor objects per scene")
        ->check(CLI::Range(0, 8))
        ->capture_default_str();
    cli::AddDdsDomain(app, &dds_domain, "DDS domain of the cell (default: 30 + pid % 60)");
    cli::AddLogLevel(app, &log_level);
  }
};

using EpisodeRunner = Status (*)(Driver&, const std::vector<const TaskVariation*>&, const EpisodeOptions&);

// The selected variations, the bridge as a child on the cell's domain, and `run` driving it.
Status RunThroughBridge(SimCore* core, const EpisodeOptions& o, EpisodeRunner run) {
  Status error;
  const auto selected = Select(*core, o, &error);
  BEHACT_RETURN_IF_ERROR(error);
  process::ChildProcess bridge;
  BEHACT_ASSIGN_OR_RETURN(const std::string address, StartBridge(o, &bridge));
  Driver driver(core, o, grpc::CreateChannel(address, grpc::InsecureChannelCredentials()));
  return run(driver, selected, o);
}

// Runs `run` on a simulated cell behind its DDS driver, with the bridge on the same domain.
int RunOnSimulatedCell(const char* program, const CommonFlags& f, int episodes, const std::string& out_dir,
                       EpisodeRunner run) {
  if (Status s = log::Init(program, f.log_level); !s.ok()) return cli::BadFlag(program, s.message());
  auto fail = [&](const Status& s) {
    std::fprintf(stderr, "%s: %s\n", program, s.ToString().c_str());
    return 1;
  };
  auto cell = LoadCellConfig(ResolveProjectPath(f.cell_path));
  if (!cell.ok()) return fail(cell.status());
  auto variations = sim::LoadTaskVariations(ResolveProjectPath(f.tasks_path));
  if (!variations.ok()) return fail(variations.status());
  auto core = SimCore::Create(*cell, *variations);
  if (!core.ok()) return fail(core.status());
  const uint32_t domain = static_cast<uint32_t>(f.dds_domain >= 0 ? f.dds_domain : 30 + getpid() % 60);
  sim::DdsDriverOptions dopt;
  dopt.domain_id = domain;
  dopt.noise_seed = f.seed + 1;
  auto driver = sim::DdsArmDriver::Create(core->get(), dopt);
  if (!driver.ok()) return fail(driver.status());
  (*driver)->Start();
  EpisodeOptions eo;
  eo.bridge_path = f.bridge_path.empty() ? process::SelfDir("build/bin") + "/behact-bridge" : f.bridge_path;
  eo.cell_path = ResolveProjectPath(f.cell_path);
  eo.dds_domain = domain;
  eo.variations = f.variations;
  eo.seen_only = f.seen_only;
  eo.seeds = episodes;
  eo.first_seed = f.seed;
  eo.distractors = f.distractors;
  eo.out_dir = out_dir;
  log::Info("tools.episodes", {{"program", program}, {"dds_domain", static_cast<int>(domain)}});
  const Status s = RunThroughBridge(core->get(), eo, run);
  (*driver)->Stop();
  return s.ok() ? 0 : fail(s);
}

}  // namespace

int ExpertEvalMain(int argc, char** argv) {
  CLI::App app(
      "The scripted expert on every expressible variation x seeds, through behact-bridge over DDS "
      "to the simulated cell; prints success per variation and expert_success_rate=<fraction>.",
      "behact expert-eval");
  CommonFlags f;
  f.Add(app);
  int seeds = 10;
  app.add_option("--seeds", seeds, "episodes per variation")->check(CLI::Range(1, 100000))->capture_default_str();
  if (auto code = cli::Parse(app, argc, argv)) return *code;
  return RunOnSimulatedCell("behact expert-eval", f, seeds, "", RunExpertEvaluation);
}

int RecordDemosMain(int argc, char** argv) {
  CLI::App app("Records the scripted expert's demonstrations (behact-demos/1) through behact-bridge over DDS.",
               "behact record-demos");
  CommonFlags f;
  f.Add(app);
  std::string out_dir;
  int episodes = 5;
  app.add_option("--out", out_dir, "output folder")->required();
  app.add_option("--episodes-per-variation", episodes, "demonstrations per variation")
      ->check(CLI::Range(1, 100000))
      ->capture_default_str();
  if (auto code = cli::Parse(app, argc, argv)) return *code;
  return RunOnSimulatedCell("behact record-demos", f, episodes, out_dir, RecordDemonstrations);
}

}  // namespace behact::tools
