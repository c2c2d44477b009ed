#include "tools/eval_cli.h"

// Before httplib.h: glibc's <resolv.h> (pulled in by httplib) defines `_res`, which Eigen uses.
#include "services/common/config.h"
#include "services/common/path_list.h"

#include <unistd.h>

#include <grpcpp/grpcpp.h>
#include <httplib.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "behact/v1/robot_bridge.grpc.pb.h"
#include "behact/v1/sim.grpc.pb.h"
#include "services/common/cell_config.h"
#include "services/common/cli.h"
#include "services/common/rotation.h"
#include "services/common/voxel_grid.h"
#include "tools/eval_report.h"
#include "tools/up_cli.h"

namespace behact::tools {
namespace {

using Clock = std::chrono::steady_clock;
using nlohmann::json;

struct Flags {
  std::string policy = "behact";
  std::string model;
  int episodes = 10;
  std::string variations = "all";
  std::string families;
  uint64_t seed_base = 100000;
  std::string out;
  int threads = 0;
  std::string translation_decode = "local_mean";
  int episode_timeout_s = 120;
  bool failures = true;
  bool expert_actions = false;
  std::string tasks = "configs/tasks.json";
  std::string kb, teach, cell, log_level = "warn", bin_dir;
  std::string record_dir;  // every episode's job recorded there as <job id>.mcap
  int dds_domain = -1;
  int startup_timeout_s = 180;
  // --supervise expert: supervised jobs; the sim's expert judges each proposed step and replaces it
  // when it is off by more than the tolerances (HG-DAgger collection).
  std::string supervise;
  double judge_cm = 3.0;
  double judge_deg = 0;  // 0: rotation not judged
  int max_corrections = -1;
  std::string corrections_dir;
};

// Defines the flags of `behact eval` on `app`, bound to `f`.
void AddFlags(CLI::App& app, Flags* f) {
  cli::OneOf(app.add_option("--policy", f->policy,
                            "behact: the brain decomposes each command into behaviors; peract / c2farm: the "
                            "baselines, the whole command is the actor's instruction at every step (no brain)"),
             {"behact", "peract", "c2farm"})
      ->capture_default_str();
  app.add_option("--model", f->model,
                 "actor checkpoint (default models/behact_cpu.pt, models/peract_cpu.pt or models/c2farm_cpu.pt by "
                 "policy, under the project root); PATH,PATH,... serves an ensemble of runs of the same network "
                 "(behact-actor --model)")
      ->type_name("PATH")
      ->check(cli::NonEmpty());
  app.add_option("--episodes", f->episodes, "episodes per variation")
      ->check(CLI::Range(1, 100000))
      ->capture_default_str();
  app.add_option("--variations", f->variations, "seen | unseen | all | ID1,ID2,...")
      ->type_name("SEL")
      ->check(cli::NonEmpty())
      ->capture_default_str();
  app.add_option("--families", f->families, "only these task families, e.g. \"Put in,Stack\"")->type_name("LIST");
  app.add_option("--seed-base", f->seed_base,
                 "episode seed = N + 1000 * variation index + episode (demonstrations use seeds below 10000)")
      ->check(cli::NonNegative())
      ->capture_default_str();
  app.add_option("--record-dir", f->record_dir, "record every episode as an MCAP file DIR/<job id>.mcap")
      ->type_name("DIR");
  app.add_option("--out", f->out, "also write DIR/<policy>_episodes.csv, _table.md and _summary.json")
      ->type_name("DIR")
      ->check(cli::NonEmpty());
  app.add_option("--threads", f->threads, "LibTorch threads of the actor (passed to behact-actor)")
      ->check(CLI::Range(1, 256));
  cli::OneOf(app.add_option("--translation-decode", f->translation_decode,
                            "how the actor turns its translation Q map into a position (passed to behact-actor)"),
             {"local_mean", "argmax"})
      ->capture_default_str();
  app.add_option("--episode-timeout-s", f->episode_timeout_s, "bound on one episode, seconds")
      ->check(CLI::Range(1, 3600))
      ->capture_default_str();
  app.add_flag("--failures,!--no-failures", f->failures, "print the failure summary (the default)");
  app.add_flag("--expert-actions", f->expert_actions,
               "plumbing check of the harness, never a result: the sim's scripted expert acts instead of the actor "
               "(BehAct's brain still plans); reported as policy \"expert_check\"");
  app.add_option("--tasks", f->tasks, "task variations")->type_name("PATH")->capture_default_str();
  app.add_option("--kb", f->kb, "the brain's knowledge base (default: the brain's default)")->type_name("PATH");
  app.add_option("--teach", f->teach,
                 "before the episodes, POST each entry of FILE's \"behaviors\" to /v1/behaviors and of its "
                 "\"knowledge\" to /v1/knowledge (teaching through the REST API)")
      ->type_name("FILE")
      ->check(CLI::ExistingFile);
  cli::OneOf(app.add_option("--supervise", f->supervise,
                            "expert: every job is supervised and the sim's scripted expert judges each proposed step, "
                            "replacing it (decision \"expert\") when it is wrong and accepting it otherwise "
                            "(HG-DAgger collection)"),
             {"expert"});
  app.add_option("--judge-cm", f->judge_cm,
                 "with --supervise: a proposal whose voxel centre is farther than this from the expert's is wrong")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--judge-deg", f->judge_deg,
                 "with --supervise: a proposal whose rotation differs from the expert's by more than this on an "
                 "axis is wrong (0: rotation is not judged)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  app.add_option("--max-corrections", f->max_corrections,
                 "with --supervise: after N replaced steps, accept every later proposal (a correction budget)")
      ->check(cli::NonNegative());
  app.add_option("--corrections-dir", f->corrections_dir,
                 "with --supervise: the gateway records every supervised episode there (behact-demos/1; replaced "
                 "steps marked correction), for `behact train --append-corrections`")
      ->type_name("DIR");
  cli::AddCell(app, &f->cell, "cell config passed to every service");
  cli::AddDdsDomain(app, &f->dds_domain, "DDS domain of sim and bridge (default 200 + pid % 30)");
  cli::AddLogLevel(app, &f->log_level, "the services' log level");
  app.add_option("--bin-dir", f->bin_dir, "where the service binaries are (default: next to behact)")->type_name("DIR");
  app.add_option("--startup-timeout-s", f->startup_timeout_s, "per service")
      ->check(CLI::Range(1, 3600))
      ->capture_default_str();
  app.footer(
      "Unseen variations the behavior library cannot express are reported in a separate \"Not expressible\" row and "
      "left out of unseen_success (BehAct's brain refuses them; the baselines run them with as many steps as the "
      "longest breakdown of their family).\nExit 0 when the evaluation ran, 1 when it could not, 2 for bad flags.");
}

std::string DefaultModel(const std::string& policy) {
  if (policy == "peract") return "models/peract_cpu.pt";
  if (policy == "c2farm") return "models/c2farm_cpu.pt";
  return "models/behact_cpu.pt";
}

std::string UtcNow() {
  std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof(buf), "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

std::string Machine() {
  std::string cpu;
  std::ifstream in("/proc/cpuinfo");
  for (std::string line; std::getline(in, line);) {
    if (line.rfind("model name", 0) == 0) {
      size_t c = line.find(':');
      if (c != std::string::npos) cpu = line.substr(c + 2);
      break;
    }
  }
  char host[256] = {0};
  gethostname(host, sizeof(host) - 1);
  long cores = sysconf(_SC_NPROCESSORS_ONLN);
  std::string out = std::string(host) + ", " + std::to_string(cores) + " cores";
  if (!cpu.empty()) out += ", " + cpu;
  return out;
}

std::string GrpcFailure(const std::string& service, const char* rpc, const grpc::Status& s) {
  return service + ": " + rpc + " failed (" +
         std::string(StatusCodeName(static_cast<StatusCode>(static_cast<int>(s.error_code())))) +
         "): " + s.error_message();
}

void SetDeadline(grpc::ClientContext* ctx, int ms) {
  ctx->set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(ms));
}

/// Object name -> (position, held).
struct ObjectPose {
  double x = 0, y = 0, z = 0;
  bool held = false;
};
std::map<std::string, ObjectPose> Objects(const v1::SceneState& s) {
  std::map<std::string, ObjectPose> out;
  for (const v1::ObjectState& o : s.objects()) {
    out[o.name()] = {o.pose().position_m().x(), o.pose().position_m().y(), o.pose().position_m().z(), o.held()};
  }
  return out;
}

SceneChange Diff(const v1::SceneState& before, const v1::SceneState& after) {
  SceneChange c;
  c.known = true;
  auto b = Objects(before);
  for (const auto& [name, a] : Objects(after)) {
    c.objects.push_back(name);
    auto it = b.find(name);
    if (it == b.end()) continue;
    double d = std::sqrt((a.x - it->second.x) * (a.x - it->second.x) + (a.y - it->second.y) * (a.y - it->second.y) +
                         (a.z - it->second.z) * (a.z - it->second.z));
    if (d > 0.02 || a.held) c.moved.push_back(name);
  }
  return c;
}

/// `--supervise expert`: the judge's settings and its counts over the run.
struct Supervision {
  bool on = false;
  double judge_m = 0.03, judge_deg = 0;
  int max_corrections = -1;  // < 0: no budget
  std::optional<CellConfig> cell;
  int corrected = 0, accepted = 0, unjudged = 0;
};

struct Context {
  std::unique_ptr<v1::SimControl::Stub> sim;
  std::unique_ptr<v1::RobotBridge::Stub> bridge;
  std::unique_ptr<httplib::Client> http;
  const std::vector<EvalVariation>* all = nullptr;
  bool command_conditioned = false;
  int timeout_s = 120;
  Supervision supervision;
};

std::string HttpFailure(const char* what, const httplib::Result& r) {
  if (!r) return std::string("gateway: ") + what + " failed: " + httplib::to_string(r.error());
  json body = json::parse(r->body, nullptr, false);
  std::string msg = body.is_object() && body.contains("error") && body["error"].is_object()
                        ? body["error"].value("message", r->body)
                        : r->body;
  return std::string("gateway: ") + what + " answered HTTP " + std::to_string(r->status) + ": " + msg;
}

/// Why the sim's expert judges the pending proposal wrong: empty when it is right; NOT_FOUND or
/// another error when the expert cannot act for that behavior in this scene.
StatusOr<std::string> ExpertVerdict(Context& ctx, const json& pending) {
  v1::ExpertActionRequest req;
  req.set_behavior(pending.value("behavior", ""));
  v1::ExpertActionResponse resp;
  grpc::ClientContext c;
  SetDeadline(&c, 10000);
  if (grpc::Status s = ctx.sim->ExpertAction(&c, req, &resp); !s.ok()) {
    return Status(static_cast<StatusCode>(static_cast<int>(s.error_code())), s.error_message());
  }
  const json& p = pending.value("proposed", json::object());
  const json& v = p.value("voxel", json::array());
  const json& rot = p.value("rotation", json::array());
  const auto three_ints = [](const json& a) {
    return a.is_array() && a.size() == 3 &&
           std::all_of(a.begin(), a.end(), [](const json& x) { return x.is_number_integer(); });
  };
  if (!three_ints(v) || !three_ints(rot)) {
    return InvalidArgumentError("the pending step has no proposed voxel and rotation");
  }
  const VoxelGrid grid = ctx.supervision.cell->grid();
  const v1::Action& e = resp.action();
  auto proposed = grid.IndexToCenter({v[0].get<int>(), v[1].get<int>(), v[2].get<int>()});
  auto expert = grid.IndexToCenter({e.voxel().x(), e.voxel().y(), e.voxel().z()});
  if (!proposed.ok()) return proposed.status();
  if (!expert.ok()) return expert.status();
  char why[160];
  const double d = (*proposed - *expert).norm();
  if (d > ctx.supervision.judge_m) {
    std::snprintf(why, sizeof(why), "target %.1f cm from the expert's", d * 100);
    return std::string(why);
  }
  if (p.value("suction_on", false) != e.suction_on()) return std::string("suction differs from the expert's");
  if (ctx.supervision.judge_deg > 0) {
    const RotationBinner binner = ctx.supervision.cell->rotation_binner();
    const int n = binner.bins_per_axis();
    const int expert_bins[3] = {e.rotation().roll(), e.rotation().pitch(), e.rotation().yaw()};
    for (int axis = 0; axis < 3; ++axis) {
      const int diff = std::abs(rot[axis].get<int>() - expert_bins[axis]) % n;
      const double deg = std::min(diff, n - diff) * 360.0 / n;
      if (deg > ctx.supervision.judge_deg) {
        std::snprintf(why, sizeof(why), "rotation %.0f deg from the expert's on axis %d", deg, axis);
        return std::string(why);
      }
    }
  }
  return std::string();
}

/// Decides pending step `step` of job `path` the way the expert judges it; counts the decision in
/// ctx.supervision and *corrected. An error is the gateway's answer to the decision.
Status DecideWithExpert(Context& ctx, const std::string& path, const json& pending, int* corrected) {
  Supervision& sv = ctx.supervision;
  const int step = pending.value("step", 0);
  const std::string behavior = pending.value("behavior", "");
  std::string verdict;  // why the expert replaces the step; empty: the proposal stands
  bool judged = false;
  if (sv.max_corrections < 0 || sv.corrected < sv.max_corrections) {
    auto v = ExpertVerdict(ctx, pending);
    if (v.ok()) {
      judged = true;
      verdict = *v;
    } else {
      std::fprintf(stderr, "  step %d (\"%s\"): the expert cannot judge it (%s); accepted\n", step,
                   behavior.c_str(), v.status().message().c_str());
    }
  } else {
    judged = true;  // the budget is spent: every later proposal stands
  }
  const json body = verdict.empty() ? json{{"accept", true}} : json{{"expert", true}};
  const std::string url = path + "/steps/" + std::to_string(step) + "/decision";
  auto r = ctx.http->Post(url.c_str(), body.dump(), "application/json");
  if (!r || r->status / 100 != 2) return UnavailableError(HttpFailure(("POST " + url).c_str(), r));
  if (!judged) {
    ++sv.unjudged;
  } else if (verdict.empty()) {
    ++sv.accepted;
  } else {
    std::fprintf(stderr, "  step %d (\"%s\"): replaced by the expert: %s\n", step, behavior.c_str(),
                 verdict.c_str());
    ++sv.corrected;
    ++*corrected;
  }
  return Status::Ok();
}

/// One episode; sets *interrupted when SIGINT/SIGTERM arrived (the episode is then dropped).
EpisodeResult RunEpisode(Context& ctx, const EvalVariation& v, uint64_t seed, bool* interrupted) {
  const auto t0 = Clock::now();
  EpisodeResult r;
  r.variation = v.id;
  r.task_family = v.task_family;
  r.seen = v.seen;
  r.expressible = v.expressible;
  r.seed = seed;
  auto done = [&](std::string reason, std::string category) {
    r.success = false;
    r.reason = std::move(reason);
    r.category = std::move(category);
    r.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
    return r;
  };

  v1::ResetSceneResponse reset;
  {
    grpc::ClientContext c;
    SetDeadline(&c, 30000);
    v1::ResetSceneRequest req;
    req.set_variation_id(v.id);
    req.set_seed(seed);
    grpc::Status s = ctx.sim->ResetScene(&c, req, &reset);
    if (!s.ok()) return done(GrpcFailure("sim", "ResetScene", s), "service error");
  }
  {
    // The bridge must have seen the reset scene before the job's first Observe.
    const int64_t since =
        std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::system_clock::now().time_since_epoch())
            .count();
    grpc::ClientContext c;
    SetDeadline(&c, 10000);
    v1::ObserveRequest req;
    req.set_min_stamp_ns(since);
    v1::ObserveResponse resp;
    grpc::Status s = ctx.bridge->Observe(&c, req, &resp);
    if (!s.ok()) return done(GrpcFailure("bridge", "Observe (after the reset)", s), "service error");
  }

  json body = {{"text", v.command}};
  if (ctx.supervision.on) body["supervised"] = true;
  if (ctx.command_conditioned) {
    body["conditioning"] = "command";
    body["steps"] = CommandSteps(v, *ctx.all);
  }
  auto posted = ctx.http->Post("/v1/commands", body.dump(), "application/json");
  if (!posted || posted->status != 202) return done(HttpFailure("POST /v1/commands", posted), "service error");
  json accepted = json::parse(posted->body, nullptr, false);
  const std::string id = accepted.is_object() ? accepted.value("id", "") : "";
  if (id.empty()) return done("gateway: POST /v1/commands answered without an id", "service error");

  const std::string path = "/v1/commands/" + id;
  const auto deadline = t0 + std::chrono::seconds(ctx.timeout_s);
  json job;
  std::string last_status = "queued";
  int decided_step = 0;
  for (;;) {
    auto got = ctx.http->Get(path.c_str());
    if (got && got->status == 200) {
      job = json::parse(got->body, nullptr, false);
      if (job.is_object()) {
        last_status = job.value("status", "");
        if (last_status == "succeeded" || last_status == "executed" || last_status == "failed" ||
            last_status == "cancelled") {
          break;
        }
        const json pending = job.value("pending", json());
        if (ctx.supervision.on && last_status == "awaiting_operator" && pending.is_object() &&
            pending.value("step", 0) > decided_step) {
          if (Status s = DecideWithExpert(ctx, path, pending, &r.corrected_steps); !s.ok()) {
            ctx.http->Post((path + "/cancel").c_str(), "", "application/json");
            return done(s.message(), "service error");
          }
          decided_step = pending.value("step", 0);
          continue;
        }
      }
    }
    const bool stop = StopSignalWithin(50);
    if (stop || Clock::now() > deadline) {
      ctx.http->Post((path + "/cancel").c_str(), "", "application/json");
      // Bounded wait for the cancel to land, so the next episode finds the arm free.
      for (int i = 0; i < 300; ++i) {
        auto g = ctx.http->Get(path.c_str());
        json j = g && g->status == 200 ? json::parse(g->body, nullptr, false) : json();
        const std::string st = j.is_object() ? j.value("status", "") : "";
        if (!j.is_object() || st == "cancelled" || st == "failed" || st == "succeeded" || st == "executed") {
          break;
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
      }
      if (stop) {
        *interrupted = true;
        return done("interrupted", "other");
      }
      return done(
          "timeout: the job was still '" + last_status + "' after " + std::to_string(ctx.timeout_s) + " s (cancelled)",
          "service error");
    }
  }

  for (const json& s : job.value("steps", json::array())) {
    if (s.is_object() && s.value("status", "") == "succeeded") ++r.steps;
  }
  std::string reason;
  const bool success = JobSuccess(job, &reason);
  SceneChange change;
  if (!success) {
    grpc::ClientContext c;
    SetDeadline(&c, 5000);
    v1::GetSceneStateRequest req;
    v1::SceneState after;
    if (ctx.sim->GetSceneState(&c, req, &after).ok()) change = Diff(reset.state(), after);
  }
  r.success = success;
  r.reason = reason;
  r.category = success ? "" : FailureCategory(job, change, v, *ctx.all);
  r.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  return r;
}

/// Every episode of the selection, appended to run->episodes. False when interrupted.
bool RunEpisodes(Stack& stack, const std::vector<EvalVariation>& all, const std::vector<EvalVariation>& selected,
                 const Flags& f, Supervision* supervision, EvalRun* run) {
  const StackAddresses& addr = stack.addresses();
  Context ctx;
  ctx.sim = v1::SimControl::NewStub(grpc::CreateChannel(addr.sim, grpc::InsecureChannelCredentials()));
  ctx.bridge = v1::RobotBridge::NewStub(grpc::CreateChannel(addr.bridge, grpc::InsecureChannelCredentials()));
  const size_t colon = addr.gateway.rfind(':');
  ctx.http =
      std::make_unique<httplib::Client>(addr.gateway.substr(0, colon), std::atoi(addr.gateway.c_str() + colon + 1));
  ctx.http->set_connection_timeout(5, 0);
  ctx.http->set_read_timeout(30, 0);
  ctx.all = &all;
  ctx.command_conditioned = f.policy != "behact";
  ctx.timeout_s = f.episode_timeout_s;
  ctx.supervision = *supervision;
  struct CopyBack {
    Context& ctx;
    Supervision* out;
    ~CopyBack() { *out = ctx.supervision; }
  } copy_back{ctx, supervision};

  const size_t total = selected.size() * static_cast<size_t>(f.episodes);
  size_t n = 0;
  for (const EvalVariation& v : selected) {
    for (int e = 0; e < f.episodes; ++e) {
      if (!stack.Supervise(/*restart=*/true)) return false;
      const uint64_t seed = EpisodeSeed(f.seed_base, v, e);
      bool interrupted = false;
      EpisodeResult r = RunEpisode(ctx, v, seed, &interrupted);
      if (interrupted) return false;
      ++n;
      const std::string corrected =
          ctx.supervision.on ? " corrected=" + std::to_string(r.corrected_steps) : std::string();
      std::fprintf(stderr, "[%zu/%zu] %s seed=%llu %s steps=%d%s %.1f s%s%s\n", n, total, v.id.c_str(),
                   static_cast<unsigned long long>(seed), r.success ? "success" : "FAILURE", r.steps,
                   corrected.c_str(), r.seconds, r.success ? "" : (" [" + r.category + "] ").c_str(),
                   r.success ? "" : r.reason.c_str());
      run->episodes.push_back(std::move(r));
    }
  }
  return true;
}

/// `--teach FILE`: POSTs FILE's "behaviors" to /v1/behaviors and its "knowledge" to /v1/knowledge.
Status Teach(const std::string& gateway, const std::string& file) {
  BEHACT_ASSIGN_OR_RETURN(json doc, LoadJsonFile(file));
  if (!doc.is_object()) return InvalidArgumentError(file + ": expected an object with \"behaviors\" and/or \"knowledge\"");
  for (const auto& [key, value] : doc.items()) {
    if (key != "behaviors" && key != "knowledge" && key != "//") {
      return InvalidArgumentError(file + ": unknown key '" + key + "' (\"behaviors\" or \"knowledge\")");
    }
    if (key != "//" && !value.is_array()) return InvalidArgumentError(file + ": '" + key + "' must be an array");
  }
  const size_t colon = gateway.rfind(':');
  httplib::Client http(gateway.substr(0, colon), std::atoi(gateway.c_str() + colon + 1));
  http.set_read_timeout(30, 0);
  for (const char* key : {"behaviors", "knowledge"}) {
    for (const json& entry : doc.value(key, json::array())) {
      const std::string url = std::string("/v1/") + key;
      auto r = http.Post(url.c_str(), entry.dump(), "application/json");
      if (!r || r->status / 100 != 2) {
        return InvalidArgumentError(file + ": " + HttpFailure(("POST " + url).c_str(), r));
      }
      std::fprintf(stderr, "eval: taught %s %s\n", key, entry.value("name", entry.value("title", "")).c_str());
    }
  }
  return Status::Ok();
}

bool WriteFile(const std::filesystem::path& p, const std::string& text) {
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out << text;
  out.close();
  if (!out) {
    std::fprintf(stderr, "eval: cannot write %s\n", p.c_str());
    return false;
  }
  std::fprintf(stderr, "eval: wrote %s\n", p.c_str());
  return true;
}

}  // namespace

int EvalMain(int argc, char** argv) {
  Flags f;
  CLI::App app(
      "Evaluates a policy through the whole stack (sim, bridge, actor, brain, gateway on loopback, started "
      "and stopped by this command) on the variations of configs/tasks.json, and prints a Table I-shaped "
      "table (task families x seen / unseen success), a failure summary and, last, "
      "`seen_success=<fraction> unseen_success=<fraction> episodes=<count>`. Progress goes to stderr.",
      "behact eval");
  AddFlags(app, &f);
  if (auto code = cli::Parse(app, argc, argv)) return *code;

  // Variations.
  auto tasks = LoadJsonFile(ResolveProjectPath(f.tasks));
  if (!tasks.ok()) {
    std::fprintf(stderr, "eval: %s\n", tasks.status().message().c_str());
    return 1;
  }
  auto all = ParseEvalVariations(*tasks);
  if (!all.ok()) {
    std::fprintf(stderr, "eval: %s\n", all.status().message().c_str());
    return 1;
  }
  auto selected = SelectEvalVariations(*all, f.variations, f.families);
  if (!selected.ok()) return cli::BadFlag(app.get_name(), selected.status().message());

  // The model.
  if (f.expert_actions && f.policy != "behact") {
    return cli::BadFlag(app.get_name(), "--expert-actions goes with --policy behact (the expert acts per behavior)");
  }
  // --model PATH or PATH,PATH,... (an ensemble, served by one actor): each resolved and checked.
  const auto models = ResolveProjectPathList(f.model.empty() ? DefaultModel(f.policy) : f.model);
  if (!models.ok()) return cli::BadFlag(app.get_name(), "--model: " + models.status().message());
  bool have_model = true;
  for (const std::string& m : *models) {
    if (std::filesystem::exists(m)) continue;
    have_model = false;
    if (!f.expert_actions) {
      std::fprintf(stderr, "eval: model %s not found (train it with `behact train`, or pass --model PATH)\n",
                   m.c_str());
      return 1;
    }
  }
  const std::string model = JoinPathList(*models);

  Supervision supervision;
  if (!f.supervise.empty()) {
    if (f.policy != "behact" || f.expert_actions) {
      return cli::BadFlag(app.get_name(), "--supervise goes with --policy behact and the actor acting");
    }
    auto cell = LoadCellConfig(ResolveProjectPath(f.cell.empty() ? "configs/cell.json" : f.cell));
    if (!cell.ok()) {
      std::fprintf(stderr, "eval: %s\n", cell.status().message().c_str());
      return 1;
    }
    supervision.on = true;
    supervision.cell = *cell;
    supervision.judge_m = f.judge_cm / 100.0;
    supervision.judge_deg = f.judge_deg;
    supervision.max_corrections = f.max_corrections;
  } else if (!f.corrections_dir.empty() || f.max_corrections >= 0) {
    return cli::BadFlag(app.get_name(), "--corrections-dir and --max-corrections go with --supervise expert");
  }

  // The stack.
  const std::string db =
      (std::filesystem::temp_directory_path() / ("behact-eval-" + std::to_string(getpid()) + ".db")).string();
  StackOptions o = ToolStackOptions(f.bin_dir, f.dds_domain, f.startup_timeout_s, f.cell, f.log_level);
  o.sim_args = {"--tasks", ResolveProjectPath(f.tasks)};
  o.actor_args = have_model ? std::vector<std::string>{"--model", model} : std::vector<std::string>{"--random-weights"};
  if (f.threads > 0) o.actor_args.insert(o.actor_args.end(), {"--threads", std::to_string(f.threads)});
  o.actor_args.insert(o.actor_args.end(), {"--translation-decode", f.translation_decode});
  if (!f.kb.empty()) o.brain_args = {"--kb", f.kb};
  o.gateway_args = {"--action-source", f.expert_actions ? "expert" : "actor", "--db", db, "--log-level", f.log_level};
  if (!f.record_dir.empty()) {
    // One absolute folder for both: the gateway names the files, the bridge writes them.
    const std::string dir = std::filesystem::absolute(f.record_dir).lexically_normal().string();
    o.gateway_args.insert(o.gateway_args.end(), {"--record-dir", dir});
    o.bridge_args.insert(o.bridge_args.end(), {"--record-dir", dir});
  }
  if (!f.corrections_dir.empty()) {
    o.gateway_args.insert(o.gateway_args.end(),
                          {"--corrections-dir", std::filesystem::absolute(f.corrections_dir).lexically_normal().string()});
  }

  BlockStopSignals();
  const auto t_start = Clock::now();
  EvalRun run;
  run.policy = f.expert_actions ? "expert_check" : f.policy;
  run.model = f.expert_actions ? "none (the sim's scripted expert acted)" : model;
  run.episodes_per_variation = f.episodes;
  run.seed_base = f.seed_base;
  run.started_utc = UtcNow();
  run.machine = Machine();
  for (const EvalVariation& v : *all) {
    if (std::find(run.family_order.begin(), run.family_order.end(), v.task_family) == run.family_order.end()) {
      run.family_order.push_back(v.task_family);
    }
  }
  const size_t total = selected->size() * static_cast<size_t>(f.episodes);
  std::fprintf(stderr, "eval: policy=%s model=%s variations=%zu episodes=%zu; starting the stack\n", run.policy.c_str(),
               run.model.c_str(), selected->size(), total);

  bool interrupted = false;
  {
    Stack stack(o);
    Status started = stack.Start();
    if (!started.ok()) {
      std::fprintf(stderr, "eval: the stack did not start: %s\n", started.message().c_str());
      for (const char* suffix : {"", "-wal", "-shm"}) std::filesystem::remove(db + suffix);
      return 1;
    }
    const StackAddresses& addr = stack.addresses();
    std::fprintf(stderr, "eval: stack ready in %.1f s (gateway http://%s)\n",
                 std::chrono::duration<double>(Clock::now() - t_start).count(), addr.gateway.c_str());
    // The clients (inside RunEpisodes) close before the services stop: an open channel
    // slows the sim's and the bridge's graceful shutdown.
    if (!f.teach.empty()) {
      if (Status taught = Teach(addr.gateway, f.teach); !taught.ok()) {
        std::fprintf(stderr, "eval: --teach: %s\n", taught.message().c_str());
        stack.Stop();
        for (const char* suffix : {"", "-wal", "-shm"}) std::filesystem::remove(db + suffix);
        return 1;
      }
    }
    interrupted = !RunEpisodes(stack, *all, *selected, f, &supervision, &run);
    std::fprintf(stderr, "eval: stopping the stack\n");
    stack.Stop();
  }
  for (const char* suffix : {"", "-wal", "-shm"}) std::filesystem::remove(db + suffix);
  if (interrupted) {
    std::fprintf(stderr, "eval: interrupted after %zu episodes; no results written\n", run.episodes.size());
    return 1;
  }
  run.total_seconds = std::chrono::duration<double>(Clock::now() - t_start).count();

  const std::string table = RenderTable(run);
  const std::string failures = RenderFailures(run.episodes);
  std::string contract = ContractLine(run.episodes);
  if (supervision.on) {
    // After the contract line's fields, so that parsers of `seen_success=...` keep working.
    contract += " corrected_steps=" + std::to_string(supervision.corrected) +
                " accepted_steps=" + std::to_string(supervision.accepted) +
                " unjudged_steps=" + std::to_string(supervision.unjudged);
  }
  std::string cmdline = "build/bin/behact eval";
  for (int i = 1; i < argc; ++i) cmdline += std::string(" ") + argv[i];

  if (!f.out.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(f.out, ec);
    if (ec) {
      std::fprintf(stderr, "eval: cannot create %s: %s\n", f.out.c_str(), ec.message().c_str());
      return 1;
    }
    const std::filesystem::path dir(f.out);
    char timing[160];
    std::snprintf(timing, sizeof(timing), "%.1f s in all, %.2f s per episode (stack start-up included)",
                  run.total_seconds, run.episodes.empty() ? 0.0 : run.total_seconds / run.episodes.size());
    std::string md = "# Table I in simulation: " + run.policy + "\n\n";
    md += "- command: `" + cmdline + "`\n";
    md += "- model: `" + run.model + "`; translation decode: " + f.translation_decode + "\n";
    md += "- episodes per variation: " + std::to_string(f.episodes) + "; seeds " + std::to_string(f.seed_base) +
          " + 1000 x variation index + episode\n";
    md += "- started " + run.started_utc + "; " + timing + "\n";
    md += "- machine: " + run.machine + "\n\n";
    md += table + "\n```\n" + failures + "```\n\n`" + contract + "`\n";
    json summary = RenderSummary(run);
    summary["command"] = cmdline;
    summary["translation_decode"] = f.translation_decode;
    if (supervision.on) {
      summary["supervision"] = {{"judge", "expert"},
                                {"judge_cm", f.judge_cm},
                                {"judge_deg", f.judge_deg},
                                {"max_corrections", f.max_corrections},
                                {"corrected_steps", supervision.corrected},
                                {"accepted_steps", supervision.accepted},
                                {"unjudged_steps", supervision.unjudged}};
    }
    bool ok = WriteFile(dir / (run.policy + "_episodes.csv"), RenderCsv(run)) &&
              WriteFile(dir / (run.policy + "_table.md"), md) &&
              WriteFile(dir / (run.policy + "_summary.json"), summary.dump(2) + "\n");
    if (!ok) return 1;
  }

  std::printf("policy=%s model=%s episodes_per_variation=%d\n\n%s\n", run.policy.c_str(), run.model.c_str(), f.episodes,
              table.c_str());
  if (f.failures) std::printf("%s\n", failures.c_str());
  std::printf("%s\n", contract.c_str());
  std::fflush(stdout);
  return 0;
}

}  // namespace behact::tools
