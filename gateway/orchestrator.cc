#include "gateway/orchestrator.h"

#include <grpcpp/grpcpp.h>

#include <random>

#include "behact/v1/actor.grpc.pb.h"
#include "behact/v1/brain.grpc.pb.h"
#include "behact/v1/robot_bridge.grpc.pb.h"
#include "behact/v1/sim.grpc.pb.h"
#include "gateway/camera_png.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "services/common/log.h"
#include "services/demos/demo_format.h"
#include "services/wire/wire.h"

namespace behact::gateway {

struct Clients {
  std::shared_ptr<grpc::Channel> brain_ch, actor_ch, bridge_ch, sim_ch;
  std::unique_ptr<v1::Brain::Stub> brain;
  std::unique_ptr<v1::Actor::Stub> actor;
  std::unique_ptr<v1::RobotBridge::Stub> bridge;
  std::unique_ptr<v1::SimControl::Stub> sim;
};

namespace {

using Clock = std::chrono::steady_clock;

std::shared_ptr<grpc::Channel> MakeChannel(const std::string& address) {
  grpc::ChannelArguments args;
  // Reconnect quickly once a restarted service is back; calls never wait for a connection
  // (no wait_for_ready), so a dead service fails them at once.
  args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 100);
  args.SetInt(GRPC_ARG_MIN_RECONNECT_BACKOFF_MS, 100);
  args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, 500);
  args.SetInt(GRPC_ARG_MAX_RECEIVE_MESSAGE_LENGTH, 64 * 1024 * 1024);
  // Each channel gets its own connection so one service's failure never touches another.
  args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
  return grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(), args);
}

void SetDeadline(grpc::ClientContext* ctx, int ms) {
  ctx->set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(ms));
}

std::string GrpcCodeName(grpc::StatusCode code) {
  return std::string(StatusCodeName(static_cast<StatusCode>(static_cast<int>(code))));
}

/// A failed call as a Status whose message names the service and the call.
Status ServiceError(const std::string& service, const char* rpc, const grpc::Status& s, int deadline_ms) {
  StatusCode code = static_cast<StatusCode>(static_cast<int>(s.error_code()));
  std::string msg;
  switch (s.error_code()) {
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      msg = service + ": " + rpc + " timed out after " + std::to_string(deadline_ms) + " ms";
      break;
    case grpc::StatusCode::UNAVAILABLE:
      msg = service + ": " + rpc + " failed (unavailable: service not reachable): " + s.error_message();
      break;
    default:
      msg = service + ": " + rpc + " failed (" + GrpcCodeName(s.error_code()) + "): " + s.error_message();
  }
  return Status(code, msg);
}

std::string ErrorCodeOf(const Status& s) {
  if (s.message().rfind("infeasible", 0) == 0) return "infeasible";
  return std::string(StatusCodeName(s.code()));
}

nlohmann::json ActionToJson(const v1::Action& a) {
  return {{"voxel", {a.voxel().x(), a.voxel().y(), a.voxel().z()}},
          {"rotation", {a.rotation().roll(), a.rotation().pitch(), a.rotation().yaw()}},
          {"suction_on", a.suction_on()}};
}

nlohmann::json PoseToJson(const v1::Pose& p) {
  return {{"position_m", {p.position_m().x(), p.position_m().y(), p.position_m().z()}},
          {"orientation", {p.orientation().x(), p.orientation().y(), p.orientation().z(), p.orientation().w()}}};
}

double MsSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

std::string NewJobId() {
  static std::mutex mu;
  static std::mt19937_64 rng{std::random_device{}()};
  std::lock_guard<std::mutex> lock(mu);
  char buf[32];
  std::snprintf(buf, sizeof(buf), "cmd_%016llx", static_cast<unsigned long long>(rng()));
  return buf;
}

bool CheckHealth(const std::shared_ptr<grpc::Channel>& ch, int deadline_ms, std::string* why) {
  auto stub = grpc::health::v1::Health::NewStub(ch);
  grpc::ClientContext ctx;
  SetDeadline(&ctx, deadline_ms);
  grpc::health::v1::HealthCheckRequest req;
  grpc::health::v1::HealthCheckResponse resp;
  grpc::Status s = stub->Check(&ctx, req, &resp);
  if (!s.ok()) {
    if (why) *why = GrpcCodeName(s.error_code()) + ": " + s.error_message();
    return false;
  }
  if (resp.status() != grpc::health::v1::HealthCheckResponse::SERVING) {
    if (why) *why = "not serving";
    return false;
  }
  return true;
}

/// Execute on the bridge while watching `peer` (the actor, when later steps need it): the
/// actor dying during a motion then fails the job now, not at the next step's Predict after
/// the motion. The call runs asynchronously; every kWatchTickMs the peer's channel is looked
/// at, and when it has left READY a health probe decides. A dead peer cancels the call (the
/// bridge stops the motion) and is reported in `peer_lost`.
grpc::Status ExecuteWatchingPeer(v1::RobotBridge::Stub* bridge, grpc::ClientContext* ctx,
                                 const v1::ExecuteRequest& req, v1::ExecuteResponse* resp,
                                 const std::shared_ptr<grpc::Channel>& peer, std::string* peer_lost) {
  constexpr int kWatchTickMs = 50, kProbeMs = 300;
  grpc::CompletionQueue cq;
  grpc::Status status;
  auto rpc = bridge->AsyncExecute(ctx, req, &cq);
  rpc->Finish(resp, &status, reinterpret_cast<void*>(1));
  bool watching = peer != nullptr && peer->GetState(false) == GRPC_CHANNEL_READY;
  for (;;) {
    void* tag = nullptr;
    bool ok = false;
    const auto next = cq.AsyncNext(&tag, &ok, std::chrono::system_clock::now() + std::chrono::milliseconds(kWatchTickMs));
    if (next != grpc::CompletionQueue::TIMEOUT) break;  // the call finished (or the queue is gone)
    if (!watching || peer->GetState(false) == GRPC_CHANNEL_READY) continue;
    std::string why;
    if (CheckHealth(peer, kProbeMs, &why)) continue;
    *peer_lost = why;
    watching = false;
    ctx->TryCancel();  // Finish still completes, with CANCELLED
  }
  cq.Shutdown();
  void* tag = nullptr;
  bool ok = false;
  while (cq.Next(&tag, &ok)) {
  }
  return status;
}

}  // namespace

Orchestrator::Orchestrator(OrchestratorOptions options, JobStore* store, Metrics* metrics)
    : options_(std::move(options)), store_(store), metrics_(metrics), clients_(std::make_unique<Clients>()) {
  const Endpoints& e = options_.endpoints;
  clients_->brain_ch = MakeChannel(e.brain);
  clients_->brain = v1::Brain::NewStub(clients_->brain_ch);
  clients_->actor_ch = MakeChannel(e.actor);
  clients_->actor = v1::Actor::NewStub(clients_->actor_ch);
  clients_->bridge_ch = MakeChannel(e.bridge);
  clients_->bridge = v1::RobotBridge::NewStub(clients_->bridge_ch);
  if (!e.sim.empty()) {
    clients_->sim_ch = MakeChannel(e.sim);
    clients_->sim = v1::SimControl::NewStub(clients_->sim_ch);
  }
}

Orchestrator::~Orchestrator() { Stop(std::chrono::milliseconds(0)); }

void Orchestrator::Start() {
  std::lock_guard<std::mutex> lock(mu_);
  if (started_) return;
  started_ = true;
  worker_ = std::thread([this] { WorkerLoop(); });
}

void Orchestrator::Stop(std::chrono::milliseconds drain) {
  std::vector<std::string> queued;
  {
    std::unique_lock<std::mutex> lock(mu_);
    if (stopping_ && !worker_.joinable()) return;
    stopping_ = true;
    queued.assign(queue_.begin(), queue_.end());
    queue_.clear();
  }
  for (const std::string& id : queued) FinishCancelled(id, "gateway shutting down");
  std::string running;
  {
    std::unique_lock<std::mutex> lock(mu_);
    cv_.notify_all();
    cv_.wait_for(lock, drain, [&] { return running_id_.empty(); });
    running = running_id_;
  }
  if (!running.empty()) (void)Cancel(running);
  if (worker_.joinable()) worker_.join();
}

StatusOr<std::string> Orchestrator::Submit(const std::string& text, bool dry_run,
                                           std::optional<ActionSource> source, Conditioning conditioning) {
  if (text.find_first_not_of(" \t\r\n") == std::string::npos) {
    return InvalidArgumentError("'text' must not be empty");
  }
  if (text.size() > 4096) return InvalidArgumentError("'text' is longer than 4096 bytes");
  JobRecord job;
  job.id = NewJobId();
  job.text = text;
  job.dry_run = dry_run;
  const ActionSource src = source.value_or(options_.action_source);
  if (src == ActionSource::kExpert && !clients_->sim) {
    return InvalidArgumentError("the expert action source needs a sim (start the gateway with --sim)");
  }
  job.action_source = src == ActionSource::kExpert ? "expert" : "actor";
  if (conditioning.command) {
    if (conditioning.steps < 1 || conditioning.steps > kMaxCommandSteps) {
      return InvalidArgumentError("'steps' must be an integer in [1, " + std::to_string(kMaxCommandSteps) +
                                  "] for \"conditioning\": \"command\"");
    }
    if (src == ActionSource::kExpert) {
      return InvalidArgumentError(
          "\"conditioning\": \"command\" needs the actor action source (the expert acts per behavior)");
    }
    job.conditioning = "command";
    job.requested_steps = conditioning.steps;
  }
  job.status = JobStatus::kQueued;
  job.created_ms = job.updated_ms = NowMs();
  job.version = 1;
  std::unique_lock<std::mutex> lock(mu_);
  if (stopping_) return UnavailableError("the gateway is shutting down");
  if (static_cast<int>(queue_.size()) >= options_.queue_capacity) {
    return ResourceExhaustedError("the job queue is full (" + std::to_string(options_.queue_capacity) +
                                  " jobs waiting for the arm)");
  }
  BEHACT_RETURN_IF_ERROR(store_->Save(job));
  live_[job.id] = Live{job, false};
  queue_.push_back(job.id);
  cv_.notify_all();
  return job.id;
}

StatusOr<JobRecord> Orchestrator::Get(const std::string& id) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = live_.find(id);
    if (it != live_.end()) return it->second.job;
  }
  return store_->Load(id);
}

StatusOr<std::vector<JobRecord>> Orchestrator::List(int limit) { return store_->List(limit); }

Status Orchestrator::Cancel(const std::string& id) {
  bool was_queued = false;
  {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = live_.find(id);
    if (it == live_.end()) {
      auto stored = store_->Load(id);
      if (!stored.ok()) return stored.status();
      return FailedPreconditionError("command " + id + " already " + std::string(JobStatusName(stored->status)));
    }
    if (IsTerminal(it->second.job.status)) {
      return FailedPreconditionError("command " + id + " already " + std::string(JobStatusName(it->second.job.status)));
    }
    it->second.cancel_requested = true;
    for (auto q = queue_.begin(); q != queue_.end(); ++q) {
      if (*q == id) {
        queue_.erase(q);
        was_queued = true;
        break;
      }
    }
    if (!was_queued && running_id_ == id && current_call_) {
      static_cast<grpc::ClientContext*>(current_call_)->TryCancel();
    }
  }
  if (was_queued) {
    FinishCancelled(id, "cancelled before it started");
    return Status::Ok();
  }
  // Halt the arm at once; the worker sees the flag and ends the job `cancelled`.
  grpc::ClientContext ctx;
  SetDeadline(&ctx, 500);
  v1::StopRequest req;
  v1::StopResponse resp;
  grpc::Status s = clients_->bridge->Stop(&ctx, req, &resp);
  if (!s.ok()) log::Warn("cancel_stop_failed", {{"id", id}, {"error", s.error_message()}});
  return Status::Ok();
}

StatusOr<JobRecord> Orchestrator::WaitForUpdate(const std::string& id, int64_t after_version,
                                                std::chrono::milliseconds timeout) {
  std::unique_lock<std::mutex> lock(mu_);
  auto it = live_.find(id);
  if (it == live_.end()) {
    lock.unlock();
    return store_->Load(id);
  }
  cv_.wait_for(lock, timeout, [&] {
    auto j = live_.find(id);
    return stopping_ || j == live_.end() || j->second.job.version > after_version || IsTerminal(j->second.job.status);
  });
  auto j = live_.find(id);
  if (j != live_.end()) return j->second.job;
  lock.unlock();
  return store_->Load(id);
}

std::vector<std::string> Orchestrator::RequiredServices() const {
  std::vector<std::string> out = {"brain", "bridge"};
  out.push_back(options_.action_source == ActionSource::kExpert ? "sim" : "actor");
  if (!options_.reset_scene_variation.empty() && out.back() != "sim") out.push_back("sim");
  return out;
}

int64_t Orchestrator::queued() const {
  std::lock_guard<std::mutex> lock(mu_);
  return static_cast<int64_t>(queue_.size());
}

int64_t Orchestrator::running() const {
  std::lock_guard<std::mutex> lock(mu_);
  return running_id_.empty() ? 0 : 1;
}

bool Orchestrator::stopping() const {
  std::lock_guard<std::mutex> lock(mu_);
  return stopping_;
}

void Orchestrator::WorkerLoop() {
  for (;;) {
    std::string id;
    {
      std::unique_lock<std::mutex> lock(mu_);
      cv_.wait(lock, [&] { return stopping_ || !queue_.empty(); });
      if (queue_.empty()) return;  // stopping
      id = queue_.front();
      queue_.pop_front();
      running_id_ = id;
    }
    try {
      RunJob(id);
    } catch (const std::exception& e) {
      // Nothing in a job may take the gateway down; the job ends with the reason.
      log::Error("job_exception", {{"id", id}, {"what", e.what()}});
      Fail(id, InternalError(std::string("gateway: internal error: ") + e.what()), -1);
    }
    {
      std::lock_guard<std::mutex> lock(mu_);
      running_id_.clear();
      EvictOldLocked();
    }
    cv_.notify_all();
  }
}

void Orchestrator::EvictOldLocked() {
  constexpr size_t kKeepFinished = 256;
  while (finished_order_.size() > kKeepFinished) {
    live_.erase(finished_order_.front());
    finished_order_.pop_front();
  }
}

void Orchestrator::Update(const std::string& id, const std::function<void(JobRecord&)>& fn) {
  std::lock_guard<std::mutex> lock(mu_);
  auto it = live_.find(id);
  if (it == live_.end()) return;
  JobRecord& job = it->second.job;
  bool was_terminal = IsTerminal(job.status);
  fn(job);
  ++job.version;
  job.updated_ms = NowMs();
  Status saved = store_->Save(job);
  if (!saved.ok()) log::Error("job_store_write_failed", {{"id", id}, {"error", saved.message()}});
  if (!was_terminal && IsTerminal(job.status)) {
    finished_order_.push_back(id);
    metrics_->CountJob(std::string(JobStatusName(job.status)));
    metrics_->job_seconds().Observe((job.updated_ms - job.created_ms) / 1000.0);
    log::Info("job_finished", {{"id", id},
                               {"status", std::string(JobStatusName(job.status))},
                               {"error", job.error.message}});
  }
  cv_.notify_all();
}

bool Orchestrator::CancelRequested(const std::string& id) {
  std::lock_guard<std::mutex> lock(mu_);
  auto it = live_.find(id);
  return it != live_.end() && it->second.cancel_requested;
}

void Orchestrator::FinishCancelled(const std::string& id, const std::string& message) {
  Update(id, [&](JobRecord& job) {
    if (IsTerminal(job.status)) return;
    job.status = JobStatus::kCancelled;
    job.error = {"cancelled", message};
    for (StepRecord& s : job.steps) {
      if (s.status == "pending" || s.status == "running") s.status = "cancelled";
    }
  });
}

void Orchestrator::Fail(const std::string& id, const Status& status, int step_index) {
  ErrorInfo err{ErrorCodeOf(status), status.message()};
  Update(id, [&](JobRecord& job) {
    job.status = JobStatus::kFailed;
    job.error = err;
    if (step_index >= 0 && step_index < static_cast<int>(job.steps.size())) {
      job.steps[step_index].status = "failed";
      job.steps[step_index].error = err;
    }
  });
}

Status Orchestrator::ProbeSim() {
  if (!clients_->sim_ch) return Status::Ok();
  std::string why;
  if (CheckHealth(clients_->sim_ch, options_.health_deadline_ms, &why)) return Status::Ok();
  return UnavailableError("sim: not answering (" + why + ")");
}

void Orchestrator::RememberFrame(const void* observe_response) {
  std::lock_guard<std::mutex> lock(camera_mu_);
  RememberFrameLocked(observe_response);
}

void Orchestrator::RememberFrameLocked(const void* observe_response) {
  const auto& resp = *static_cast<const v1::ObserveResponse*>(observe_response);
  if (resp.observation().frames_size() == 0) return;
  const v1::RgbdFrame& f = resp.observation().frames(0);
  camera_rgb_.assign(f.rgb().begin(), f.rgb().end());
  camera_width_ = static_cast<int>(f.intrinsics().width());
  camera_height_ = static_cast<int>(f.intrinsics().height());
  camera_name_ = f.camera_name();
  camera_stamp_ns_ = f.stamp_ns();
  camera_dirty_ = true;
}

void Orchestrator::RunJob(const std::string& id) {
  std::string text;
  bool dry_run = false;
  bool expert = false;
  int command_steps = 0;  // > 0: command conditioning, no brain
  {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = live_.find(id);
    if (it == live_.end()) return;
    if (it->second.cancel_requested || IsTerminal(it->second.job.status)) return;
    text = it->second.job.text;
    dry_run = it->second.job.dry_run;
    expert = it->second.job.action_source == "expert";
    if (it->second.job.conditioning == "command") command_steps = it->second.job.requested_steps;
  }
  Update(id, [](JobRecord& j) { j.status = JobStatus::kPlanning; });

  // One call of the job: registered so that Cancel can abort it.
  auto call = [&](const std::string& service, const char* rpc, int deadline_ms,
                  const std::function<grpc::Status(grpc::ClientContext*)>& fn) -> Status {
    grpc::ClientContext ctx;
    SetDeadline(&ctx, deadline_ms);
    {
      std::lock_guard<std::mutex> lock(mu_);
      current_call_ = &ctx;
    }
    grpc::Status s = fn(&ctx);
    {
      std::lock_guard<std::mutex> lock(mu_);
      current_call_ = nullptr;
    }
    if (s.ok()) return Status::Ok();
    if (s.error_code() == grpc::StatusCode::FAILED_PRECONDITION && s.error_message().rfind("infeasible", 0) == 0) {
      return FailedPreconditionError(s.error_message());
    }
    // A cancelled call was cancelled here (by a user's cancel or a watch), not failed by the service.
    if (s.error_code() != grpc::StatusCode::CANCELLED) metrics_->CountServiceFailure(service);
    return ServiceError(service, rpc, s, deadline_ms);
  };
  auto stop_if_cancelled = [&]() {
    if (!CancelRequested(id)) return false;
    FinishCancelled(id, "cancelled by request");
    return true;
  };

  if (!options_.reset_scene_variation.empty()) {
    if (!clients_->sim) {
      Fail(id, FailedPreconditionError("sim: --reset-scene-per-job needs a sim address"), -1);
      return;
    }
    v1::ResetSceneRequest req;
    req.set_variation_id(options_.reset_scene_variation);
    req.set_seed(options_.seed);
    v1::ResetSceneResponse resp;
    Status st = call("sim", "ResetScene", options_.reset_deadline_ms,
                     [&](grpc::ClientContext* c) { return clients_->sim->ResetScene(c, req, &resp); });
    if (!st.ok()) {
      if (!stop_if_cancelled()) Fail(id, st, -1);
      return;
    }
  }

  std::vector<std::string> behaviors;  // one actor instruction (or expert behavior) per step
  std::string planner;
  Status st;
  if (command_steps > 0) {
    // Command conditioning: the brain is bypassed; every step's instruction is the command.
    behaviors.assign(command_steps, text);
    planner = "none";
  } else {
    v1::PlanRequest plan_req;
    plan_req.set_command(text);
    v1::PlanResponse plan;
    auto t_plan = Clock::now();
    st = call("brain", "Plan", options_.plan_deadline_ms,
              [&](grpc::ClientContext* c) { return clients_->brain->Plan(c, plan_req, &plan); });
    metrics_->plan_seconds().Observe(MsSince(t_plan) / 1000.0);
    if (!st.ok()) {
      if (!stop_if_cancelled()) Fail(id, st, -1);
      return;
    }
    if (plan.behaviors_size() == 0) {
      Fail(id, InternalError("brain: Plan returned no behaviors"), -1);
      return;
    }
    behaviors.assign(plan.behaviors().begin(), plan.behaviors().end());
    planner = plan.planner();
  }
  Update(id, [&](JobRecord& j) {
    j.planner = planner;
    j.behaviors = behaviors;
    j.steps.clear();
    for (const std::string& b : j.behaviors) {
      StepRecord s;
      s.behavior = b;
      if (dry_run) s.status = "skipped";
      j.steps.push_back(std::move(s));
    }
    j.status = dry_run ? JobStatus::kSucceeded : JobStatus::kExecuting;
  });
  if (dry_run) return;

  demos::Episode corrections;
  corrections.name = "corr-" + id;
  corrections.command = text;
  corrections.variation = options_.reset_scene_variation;
  corrections.seed = static_cast<int64_t>(options_.seed);
  corrections.source = "gateway-corrections";
  const bool record = expert && !options_.corrections_dir.empty();
  // Writes the steps executed so far (also when a later step fails).
  auto write_corrections = [&](bool success) {
    if (!record || corrections.keyframes.empty()) return;
    corrections.success = success;
    Status w = demos::WriteEpisode(options_.corrections_dir, corrections);
    if (w.ok()) w = demos::AddToIndex(options_.corrections_dir, corrections.name);
    if (!w.ok()) log::Error("corrections_write_failed", {{"id", id}, {"error", w.message()}});
  };
  for (int i = 0; i < static_cast<int>(behaviors.size()); ++i) {
    if (stop_if_cancelled()) {
      write_corrections(false);
      return;
    }
    const std::string& behavior = behaviors[i];
    Update(id, [&](JobRecord& j) { j.steps[i].status = "running"; });
    auto t_step = Clock::now();
    nlohmann::json timings = nlohmann::json::object();

    v1::ObserveRequest obs_req;
    v1::ObserveResponse obs;
    auto t0 = Clock::now();
    st = call("bridge", "Observe", options_.observe_deadline_ms,
              [&](grpc::ClientContext* c) { return clients_->bridge->Observe(c, obs_req, &obs); });
    timings["observe"] = MsSince(t0);
    if (st.ok()) RememberFrame(&obs);

    v1::Action action;
    nlohmann::json action_json;
    v1::Pose expert_pose;
    bool has_expert_pose = false;
    if (st.ok() && expert) {
      v1::ExpertActionRequest req;
      req.set_behavior(behavior);
      v1::ExpertActionResponse resp;
      t0 = Clock::now();
      if (!clients_->sim) {
        st = FailedPreconditionError("sim: the expert action source needs a sim address");
      } else {
        st = call("sim", "ExpertAction", options_.expert_deadline_ms,
                  [&](grpc::ClientContext* c) { return clients_->sim->ExpertAction(c, req, &resp); });
      }
      timings["expert"] = MsSince(t0);
      if (st.ok()) {
        action = resp.action();
        action.set_suction_on(resp.suction_on());
        action_json = ActionToJson(action);
        action_json["source"] = "expert";
        action_json["tool_pose"] = PoseToJson(resp.tool_pose());
        expert_pose = resp.tool_pose();
        const auto& q = expert_pose.orientation();
        has_expert_pose = q.x() * q.x() + q.y() * q.y() + q.z() * q.z() + q.w() * q.w() > 0.5;
      }
    } else if (st.ok()) {
      v1::PredictRequest req;
      *req.mutable_observation() = obs.observation();
      req.set_instruction(behavior);
      v1::PredictResponse resp;
      t0 = Clock::now();
      st = call("actor", "Predict", options_.predict_deadline_ms,
                [&](grpc::ClientContext* c) { return clients_->actor->Predict(c, req, &resp); });
      timings["predict"] = MsSince(t0);
      if (st.ok() && resp.has_error() && !resp.error().code().empty()) {
        st = Status(StatusCode::kInternal, "actor: Predict failed (" + resp.error().code() + "): " + resp.error().message());
      }
      if (st.ok()) {
        action = resp.action().action();
        action_json = ActionToJson(action);
        action_json["source"] = "actor";
        action_json["confidence"] = {{"translation", resp.action().translation_confidence()},
                                     {"rotation", resp.action().rotation_confidence()},
                                     {"suction", resp.action().suction_confidence()}};
        timings["actor_queue"] = resp.queue_ms();
        timings["actor_compute"] = resp.compute_ms();
      }
    }

    nlohmann::json result;
    if (st.ok()) {
      Update(id, [&](JobRecord& j) {
        j.steps[i].action = action_json;
        j.steps[i].timings_ms = timings;
      });
      v1::ExecuteRequest req;
      // The expert's metric pose is its exact keyframe; the actor's is the discrete action.
      if (has_expert_pose) {
        *req.mutable_tool_pose() = expert_pose;
      } else {
        *req.mutable_action() = action;
      }
      req.set_suction_on(action.suction_on());
      v1::ExecuteResponse resp;
      // With actor steps still to come, a dead actor is noticed during this motion.
      const bool watch_actor = !expert && i + 1 < static_cast<int>(behaviors.size());
      std::string actor_lost;
      t0 = Clock::now();
      st = call("bridge", "Execute", options_.execute_deadline_ms, [&](grpc::ClientContext* c) {
        return ExecuteWatchingPeer(clients_->bridge.get(), c, req, &resp, watch_actor ? clients_->actor_ch : nullptr,
                                   &actor_lost);
      });
      timings["execute"] = MsSince(t0);
      if (!actor_lost.empty()) {
        metrics_->CountServiceFailure("actor");
        st = UnavailableError("actor: went away while the bridge executed step " + std::to_string(i + 1) +
                              " (health check: " + actor_lost + "); " +
                              (st.ok() ? "the motion completed" : "the motion was stopped") +
                              " and the job cannot go on");
      }
      if (st.ok()) {
        result = {{"position_error_m", resp.position_error_m()},
                  {"orientation_error_rad", resp.orientation_error_rad()},
                  {"suction_on", resp.suction_on()},
                  {"holding", resp.holding()},
                  {"waypoints", resp.waypoints()},
                  {"reached_pose", PoseToJson(resp.reached_pose())},
                  {"bridge_timings_ms",
                   {{"ik", resp.timings().ik_ms()},
                    {"planning", resp.timings().planning_ms()},
                    {"motion", resp.timings().motion_ms()},
                    {"total", resp.timings().total_ms()}}}};
      }
    }
    timings["total"] = MsSince(t_step);

    if (!st.ok()) {
      if (stop_if_cancelled()) return;
      // The bridge reports a dead arm as its own failure; say when the sim behind it is gone.
      if (st.message().rfind("bridge:", 0) == 0 &&
          (st.code() == StatusCode::kUnavailable || st.code() == StatusCode::kDeadlineExceeded ||
           st.code() == StatusCode::kAborted)) {
        Status sim = ProbeSim();
        if (!sim.ok()) st = Status(StatusCode::kUnavailable, sim.message() + "; " + st.message());
      }
      Update(id, [&](JobRecord& j) { j.steps[i].timings_ms = timings; });
      Fail(id, st, i);
      write_corrections(false);
      return;
    }
    if (record) {
      auto observation = wire::FromProto(obs.observation());
      auto pose = wire::FromProto(expert_pose);
      if (!observation.ok()) {
        log::Warn("correction_step_dropped", {{"id", id}, {"step", i}, {"error", observation.status().message()}});
      } else {
        demos::Keyframe c;
        c.index = static_cast<int>(corrections.keyframes.size());
        c.behavior = behavior;
        c.observation = std::move(*observation);
        c.action = wire::FromProto(action);
        c.target.suction_on = c.action.suction_on;
        if (pose.ok()) c.target.T_base_tool = *pose;
        corrections.keyframes.push_back(std::move(c));
      }
    }
    metrics_->step_seconds().Observe(timings["total"].get<double>() / 1000.0);
    Update(id, [&](JobRecord& j) {
      j.steps[i].status = "succeeded";
      j.steps[i].timings_ms = timings;
      j.steps[i].result = result;
    });
  }

  nlohmann::json check;
  if (clients_->sim) {
    v1::CheckSuccessRequest req;
    v1::CheckSuccessResponse resp;
    Status cs = call("sim", "CheckSuccess", options_.expert_deadline_ms,
                     [&](grpc::ClientContext* c) { return clients_->sim->CheckSuccess(c, req, &resp); });
    check = cs.ok() ? nlohmann::json{{"success", resp.success()}, {"reason", resp.reason()}}
                    : nlohmann::json{{"error", cs.message()}};
  }
  write_corrections(check.is_object() && check.value("success", false));
  Update(id, [&](JobRecord& j) {
    j.status = JobStatus::kSucceeded;
    j.check = check;
  });
}

StatusOr<PlanResult> Orchestrator::Plan(const std::string& text) {
  if (text.find_first_not_of(" \t\r\n") == std::string::npos) return InvalidArgumentError("'text' must not be empty");
  if (text.size() > 4096) return InvalidArgumentError("'text' is longer than 4096 bytes");
  grpc::ClientContext ctx;
  SetDeadline(&ctx, options_.plan_deadline_ms);
  v1::PlanRequest req;
  req.set_command(text);
  v1::PlanResponse resp;
  auto t0 = Clock::now();
  grpc::Status s = clients_->brain->Plan(&ctx, req, &resp);
  metrics_->plan_seconds().Observe(MsSince(t0) / 1000.0);
  if (!s.ok()) {
    if (s.error_code() == grpc::StatusCode::FAILED_PRECONDITION && s.error_message().rfind("infeasible", 0) == 0) {
      return FailedPreconditionError(s.error_message());
    }
    if (s.error_code() == grpc::StatusCode::INVALID_ARGUMENT) return InvalidArgumentError(s.error_message());
    metrics_->CountServiceFailure("brain");
    return ServiceError("brain", "Plan", s, options_.plan_deadline_ms);
  }
  PlanResult r;
  r.behaviors.assign(resp.behaviors().begin(), resp.behaviors().end());
  r.planner = resp.planner();
  for (const auto& c : resp.context()) {
    r.context.push_back({{"id", c.id()}, {"kind", c.kind()}, {"text", c.text()}, {"score", c.score()}});
  }
  r.latency_ms = resp.latency_ms();
  r.fallback_reason = resp.fallback_reason();
  return r;
}

StatusOr<nlohmann::json> Orchestrator::ListBehaviors() {
  grpc::ClientContext ctx;
  SetDeadline(&ctx, options_.plan_deadline_ms);
  v1::ListBehaviorsRequest req;
  v1::ListBehaviorsResponse resp;
  grpc::Status s = clients_->brain->ListBehaviors(&ctx, req, &resp);
  if (!s.ok()) {
    metrics_->CountServiceFailure("brain");
    return ServiceError("brain", "ListBehaviors", s, options_.plan_deadline_ms);
  }
  nlohmann::json out = nlohmann::json::array();
  for (const auto& b : resp.behaviors()) {
    out.push_back({{"name", b.name()}, {"effect", b.effect()}, {"restrictions", b.restrictions()}});
  }
  return out;
}

StatusOr<CameraImage> Orchestrator::LatestCamera() {
  std::lock_guard<std::mutex> lock(camera_mu_);
  const bool fresh = Clock::now() - camera_time_ < std::chrono::milliseconds(200);
  if (!camera_dirty_ && fresh && !camera_cache_.png.empty()) return camera_cache_;
  if (!camera_dirty_ || !fresh) {
    // Ask the bridge for a current frame (between jobs nobody else does).
    grpc::ClientContext ctx;
    SetDeadline(&ctx, 1000);
    v1::ObserveRequest req;
    v1::ObserveResponse resp;
    grpc::Status s = clients_->bridge->Observe(&ctx, req, &resp);
    if (s.ok() && resp.observation().frames_size() > 0) {
      RememberFrameLocked(&resp);
    } else if (camera_rgb_.empty()) {
      if (!s.ok()) return ServiceError("bridge", "Observe", s, 1000);
      return UnavailableError("bridge: Observe returned no camera frames");
    }
  }
  if (camera_dirty_) {
    BEHACT_ASSIGN_OR_RETURN(std::string png, EncodeRgbPng(camera_rgb_, camera_width_, camera_height_));
    camera_cache_ = CameraImage{std::move(png), camera_name_, camera_stamp_ns_};
    camera_dirty_ = false;
    camera_time_ = Clock::now();
  }
  return camera_cache_;
}

std::map<std::string, bool> Orchestrator::ServiceHealth() {
  std::map<std::string, bool> out;
  int ms = options_.health_deadline_ms;
  out["brain"] = CheckHealth(clients_->brain_ch, ms, nullptr);
  out["actor"] = CheckHealth(clients_->actor_ch, ms, nullptr);
  out["bridge"] = CheckHealth(clients_->bridge_ch, ms, nullptr);
  if (clients_->sim_ch) out["sim"] = CheckHealth(clients_->sim_ch, ms, nullptr);
  return out;
}

}  // namespace behact::gateway
