#include "gateway/orchestrator.h"

#include <random>

#include "gateway/camera_png.h"
#include "gateway/clients.h"
#include "services/common/config.h"
#include "services/common/log.h"

namespace behact::gateway {
namespace {

using Clock = std::chrono::steady_clock;

std::string NewJobId() {
  static std::mutex mu;
  static std::mt19937_64 rng{std::random_device{}()};
  std::lock_guard<std::mutex> lock(mu);
  char buf[32];
  std::snprintf(buf, sizeof(buf), "cmd_%016llx", static_cast<unsigned long long>(rng()));
  return buf;
}

Status ValidateText(const std::string& text) {
  if (text.find_first_not_of(" \t\r\n") == std::string::npos) return InvalidArgumentError("'text' must not be empty");
  if (text.size() > 4096) return InvalidArgumentError("'text' is longer than 4096 bytes");
  return Status::Ok();
}

}  // namespace

Orchestrator::Orchestrator(OrchestratorOptions options, JobStore* store, Metrics* metrics)
    : options_(std::move(options)),
      store_(store),
      metrics_(metrics),
      clients_(std::make_unique<Clients>(options_.endpoints, options_.grpc_credentials)) {}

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

StatusOr<std::string> Orchestrator::Submit(const std::string& text, bool dry_run, std::optional<ActionSource> source,
                                           Conditioning conditioning, int command_steps) {
  BEHACT_RETURN_IF_ERROR(ValidateText(text));
  JobRecord job;
  job.id = NewJobId();
  job.text = text;
  job.dry_run = dry_run;
  const ActionSource src = source.value_or(options_.action_source);
  if (src == ActionSource::kExpert && !clients_->sim) {
    return InvalidArgumentError("the expert action source needs a sim (start the gateway with --sim)");
  }
  job.action_source = src;
  if (conditioning == Conditioning::kCommand) {
    if (command_steps < 1 || command_steps > kMaxCommandSteps) {
      return InvalidArgumentError("'steps' must be an integer in [1, " + std::to_string(kMaxCommandSteps) +
                                  "] for \"conditioning\": \"command\"");
    }
    if (src == ActionSource::kExpert) {
      return InvalidArgumentError(
          "\"conditioning\": \"command\" needs the actor action source (the expert acts per behavior)");
    }
    job.conditioning = Conditioning::kCommand;
    job.requested_steps = command_steps;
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

int64_t Orchestrator::WaitForAnyUpdate(int64_t after_seq, std::chrono::milliseconds timeout) {
  std::unique_lock<std::mutex> lock(mu_);
  cv_.wait_for(lock, timeout, [&] { return stopping_ || update_seq_ > after_seq; });
  return update_seq_;
}

std::vector<std::string> Orchestrator::RequiredServices() const {
  std::vector<std::string> out = {"brain", "bridge", "arm"};
  if (options_.action_source == ActionSource::kActor) out.push_back("actor");
  // A configured sim is needed by every job: the expert, the scene reset, the success check.
  if (!options_.endpoints.sim.empty()) out.push_back("sim");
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
  ++update_seq_;
  if (!was_terminal && IsTerminal(job.status)) {
    finished_order_.push_back(id);
    metrics_->CountJob(std::string(JobStatusName(job.status)));
    metrics_->job_seconds().Observe((job.updated_ms - job.created_ms) / 1000.0);
    log::Info("job_finished",
              {{"id", id}, {"status", std::string(JobStatusName(job.status))}, {"error", job.error.message}});
  }
  cv_.notify_all();
}

bool Orchestrator::CancelRequested(const std::string& id) {
  std::lock_guard<std::mutex> lock(mu_);
  auto it = live_.find(id);
  return it != live_.end() && it->second.cancel_requested;
}

void Orchestrator::FinishCancelled(const std::string& id, const std::string& message) {
  Finalize(id, [&](JobRecord& job) {
    if (IsTerminal(job.status)) return;
    job.status = JobStatus::kCancelled;
    job.error = {"cancelled", message};
    for (StepRecord& s : job.steps) {
      if (s.status == StepStatus::kPending || s.status == StepStatus::kRunning) s.status = StepStatus::kCancelled;
    }
  });
}

void Orchestrator::Fail(const std::string& id, const Status& status, int step_index) {
  Fail(id, ErrorInfo::FromStatus(status), step_index);
}

void Orchestrator::Fail(const std::string& id, const ErrorInfo& err, int step_index) {
  Finalize(id, [&](JobRecord& job) {
    job.status = JobStatus::kFailed;
    job.error = err;
    if (step_index >= 0 && step_index < static_cast<int>(job.steps.size())) {
      job.steps[step_index].status = StepStatus::kFailed;
      job.steps[step_index].error = err;
    }
    // A terminal job has no step still waiting: what never ran is skipped.
    for (StepRecord& s : job.steps) {
      if (s.status == StepStatus::kPending) s.status = StepStatus::kSkipped;
    }
  });
}

void Orchestrator::Finalize(const std::string& id, const std::function<void(JobRecord&)>& terminal) {
  JobRecord ending;
  {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = live_.find(id);
    if (recording_id_ != id || it == live_.end()) {
      ending.id.clear();
    } else {
      recording_id_.clear();  // taken by this call alone
      ending = it->second.job;
    }
  }
  if (ending.id.empty()) return Update(id, terminal);
  terminal(ending);
  const Status closed = StopRecording(ending);
  Update(id, [&](JobRecord& job) {
    terminal(job);
    if (!closed.ok()) job.recording_error = closed.message();
  });
}

Status Orchestrator::StopRecording(const JobRecord& job) {
  v1::StopRecordingRequest req;
  v1::RecordingAnnotation* a = req.add_annotations();
  a->set_topic("/behact/job");
  a->set_json(DumpJson(JobToJson(job)));
  v1::RecordingAnnotation* p = req.add_annotations();
  p->set_topic("/behact/plan");
  p->set_json(DumpJson(
      nlohmann::json{{"text", job.text}, {"planner", job.planner}, {"behaviors", job.behaviors}, {"plan", job.plan}}));
  grpc::ClientContext ctx;
  SetDeadline(&ctx, options_.recording_deadline_ms);
  v1::StopRecordingResponse resp;
  const grpc::Status s = clients_->bridge->StopRecording(&ctx, req, &resp);
  if (!s.ok()) {
    log::Error("job_recording_failed", {{"id", job.id}, {"error", s.error_message()}});
    return ServiceError("bridge", "StopRecording", s, options_.recording_deadline_ms);
  }
  log::Info("job_recorded",
            {{"id", job.id}, {"path", resp.path()}, {"messages", resp.messages()}, {"bytes", resp.bytes()}});
  return Status::Ok();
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

StatusOr<PlanResult> Orchestrator::Plan(const std::string& text) {
  BEHACT_RETURN_IF_ERROR(ValidateText(text));
  grpc::ClientContext ctx;
  SetDeadline(&ctx, options_.plan_deadline_ms);
  v1::PlanRequest req;
  req.set_command(text);
  v1::PlanResponse resp;
  auto t0 = Clock::now();
  grpc::Status s = clients_->brain->Plan(&ctx, req, &resp);
  metrics_->plan_seconds().Observe(MsSince(t0) / 1000.0);
  if (!s.ok()) {
    if (s.error_code() == grpc::StatusCode::INVALID_ARGUMENT) return InvalidArgumentError(s.error_message());
    metrics_->CountServiceFailure("brain");
    return ServiceError("brain", "Plan", s, options_.plan_deadline_ms);
  }
  return PlanFromProto(resp);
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
  // The arm behind the bridge: Observe succeeds only with fresh joint states and a current
  // frame from every camera, so a stopped simulator or driver shows here, not at the first job.
  out["arm"] = out["bridge"] && ProbeArm().ok();
  if (clients_->sim_ch) out["sim"] = CheckHealth(clients_->sim_ch, ms, nullptr);
  return out;
}

Status Orchestrator::ProbeArm() {
  grpc::ClientContext ctx;
  SetDeadline(&ctx, options_.health_deadline_ms);
  v1::ObserveResponse resp;
  const grpc::Status s = clients_->bridge->Observe(&ctx, v1::ObserveRequest(), &resp);
  if (!s.ok()) return ServiceError("bridge", "Observe", s, options_.health_deadline_ms);
  RememberFrame(&resp);
  return Status::Ok();
}

StatusOr<std::vector<BridgeDrop>> Orchestrator::BridgeSampleDrops() {
  grpc::ClientContext ctx;
  SetDeadline(&ctx, options_.health_deadline_ms);
  v1::BridgeStats stats;
  grpc::Status s = clients_->bridge->GetStats(&ctx, v1::GetStatsRequest(), &stats);
  if (!s.ok()) return ServiceError("bridge", "GetStats", s, options_.health_deadline_ms);
  std::vector<BridgeDrop> drops;
  for (const v1::SampleDrop& d : stats.drops()) drops.push_back({d.topic(), d.reason(), d.count()});
  return drops;
}

nlohmann::json PlanDetailJson(const PlanResult& plan) {
  nlohmann::json d = nlohmann::json::object();
  if (plan.feasible) {
    d["confidence"] = plan.confidence;
    d["rationale"] = plan.rationale;
    if (!plan.fallback_reason.empty()) d["fallback_reason"] = plan.fallback_reason;
  } else {
    d["candidates"] = plan.candidates;
  }
  if (!plan.not_understood.empty()) d["not_understood"] = plan.not_understood;
  return d;
}

}  // namespace behact::gateway
