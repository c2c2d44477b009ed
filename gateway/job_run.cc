// One job from the queue to its end, as named steps: reset the scene, plan, then for each
// step observe, act (the actor's Predict or the sim's expert) and execute; finish with the
// sim's success check, which decides between succeeded (verified), executed (no check to be
// had) and failed (verification_failed). Every step that fails ends the job itself and says
// whether to go on.
// With a record dir, the bridge records the job's motions from before the first step to its end.
#include <cmath>
#include <filesystem>
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "gateway/camera_png.h"
#include "gateway/clients.h"
#include "gateway/command_request.h"
#include "services/common/cell_config.h"
#include "services/common/config.h"
#include "services/common/log.h"
#include "services/demos/demo_format.h"
#include "services/wire/wire.h"

namespace behact::gateway {
namespace {
using Clock = std::chrono::steady_clock;
}  // namespace

class Orchestrator::JobRun {
 public:
  JobRun(Orchestrator* orch, Cell* cell, const JobRecord& job);
  void Run();

 private:
  /// What one step of the plan has produced so far.
  struct Step {
    int index = 0;
    std::string behavior;  // the actor's instruction, or the expert's behavior
    nlohmann::json timings = nlohmann::json::object();
    v1::ObserveResponse observed;
    v1::Action action;
    nlohmann::json action_json;
    v1::Pose expert_pose;
    bool has_expert_pose = false;
    nlohmann::json result;     // the bridge's outcome of Execute
    bool sim_dropped = false;  // the sim's connection broke during Observe or Execute
    bool correction = false;   // the operator replaced the actor's action
    std::optional<v1::Action> proposed;  // the actor's action the operator replaced
  };

  bool Reset();
  bool Plan();
  /// Asks the bridge to record the job; a refusal is the job's recording_error, not its failure.
  void StartRecording();
  bool RunStep(int index);
  Status Observe(Step& step);
  Status Act(Step& step);
  Status ExpertAction(Step& step);
  Status Predict(Step& step);
  Status Execute(Step& step);
  /// A supervised step: shows the proposal, waits for an accepted decision (or a cancel, or the
  /// supervision timeout) and leaves the action to execute in `step`.
  Status AwaitOperator(Step& step);
  /// The proposal of `step` as `pending.proposed` shows it.
  nlohmann::json Proposal(const Step& step) const;
  /// Applies an operator's decision to `step`; an error (the reason) refuses it.
  Status Judge(Step& step, const std::string& body);
  /// True when the job is supervised from this step on (an interrupt turns it on).
  bool Supervised();
  void FailStep(const Step& step, Status st);
  void Finish();

  /// One call of the job, registered so that Cancel can abort it.
  Status Call(const std::string& service, const char* rpc, int deadline_ms,
              const std::function<grpc::Status(grpc::ClientContext*)>& fn);
  /// Ends the job cancelled when a cancel was requested.
  bool StopIfCancelled();
  void FailUnlessCancelled(const ErrorInfo& error);
  void AddCorrection(const Step& step);
  /// Writes the steps executed so far (also when a later step fails).
  void WriteCorrections(bool success);

  Orchestrator& orch_;
  Cell& cell_;
  const OrchestratorOptions& options_;
  Clients& clients_;
  const std::string id_;
  const std::string text_;
  const bool dry_run_;
  const bool expert_;
  const int command_steps_;             // > 0: command conditioning, no brain
  std::vector<std::string> behaviors_;  // one actor instruction (or expert behavior) per step
  int64_t reset_stamp_ns_ = 0;          // the sim's clock after the reset: the first frame is newer
  const bool collect_;                  // steps are kept for a corrections episode
  bool supervised_;                     // the operator decides each step's action
  demos::Episode corrections_;
};

Orchestrator::JobRun::JobRun(Orchestrator* orch, Cell* cell, const JobRecord& job)
    : orch_(*orch),
      cell_(*cell),
      options_(orch->options_),
      clients_(*cell->clients),
      id_(job.id),
      text_(job.text),
      dry_run_(job.dry_run),
      expert_(job.action_source == ActionSource::kExpert),
      command_steps_(job.conditioning == Conditioning::kCommand ? job.requested_steps : 0),
      collect_(!options_.corrections_dir.empty()),
      supervised_(job.supervised && !expert_) {
  corrections_.name = "corr-" + id_;
  corrections_.command = text_;
  corrections_.variation = options_.reset_scene_variation;
  corrections_.seed = static_cast<int64_t>(options_.seed);
  corrections_.source = "gateway-corrections";
}

void Orchestrator::RunJob(Cell* cell, const std::string& id) {
  JobRecord job;
  {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = live_.find(id);
    if (it == live_.end()) return;
    if (IsTerminal(it->second.job.status)) return;
    job = it->second.job;
  }
  JobRun(this, cell, job).Run();
  // Every way a job ends closes its recording (Finalize); this catches a run that returned
  // without ending the job.
  bool recording = false;
  {
    std::lock_guard<std::mutex> lock(mu_);
    recording = cell->recording_id == id;
  }
  if (recording) Finalize(id, [](JobRecord&) {});
}

void Orchestrator::JobRun::Run() {
  // A cancel asked for (through the store) between the claim and now ends the job here.
  if (StopIfCancelled()) return;
  orch_.Update(id_, [](JobRecord& j) { j.status = JobStatus::kPlanning; });
  if (!Reset() || !Plan() || dry_run_) return;
  StartRecording();
  for (int i = 0; i < static_cast<int>(behaviors_.size()); ++i) {
    if (!RunStep(i)) return;
  }
  Finish();
}

Status Orchestrator::JobRun::Call(const std::string& service, const char* rpc, int deadline_ms,
                                  const std::function<grpc::Status(grpc::ClientContext*)>& fn) {
  grpc::ClientContext ctx;
  SetDeadline(&ctx, deadline_ms);
  {
    std::lock_guard<std::mutex> lock(orch_.mu_);
    cell_.current_call = &ctx;
    // A cancel that came between two calls found none to abort: this one ends at once.
    auto it = orch_.live_.find(id_);
    if (it != orch_.live_.end() && it->second.cancel_requested) ctx.TryCancel();
  }
  grpc::Status s = fn(&ctx);
  {
    std::lock_guard<std::mutex> lock(orch_.mu_);
    cell_.current_call = nullptr;
  }
  if (s.ok()) return Status::Ok();
  // A cancelled call was cancelled here (by a user's cancel or a watch), not failed by the service.
  if (s.error_code() != grpc::StatusCode::CANCELLED) orch_.metrics_->CountServiceFailure(service);
  return ServiceError(service, rpc, s, deadline_ms);
}

bool Orchestrator::JobRun::StopIfCancelled() {
  // The store could not take the job's last change (the database is away), or another gateway
  // took the job after this one's lease expired: the job cannot go on.
  if (const std::string store_error = orch_.StoreError(id_); !store_error.empty()) {
    const bool unavailable = store_error.rfind("job store", 0) == 0;
    orch_.Fail(id_, Status(unavailable ? StatusCode::kUnavailable : StatusCode::kAborted, store_error), -1);
    return true;
  }
  if (!orch_.CancelRequested(id_)) return false;
  orch_.FinishCancelled(id_, "cancelled by request");
  return true;
}

void Orchestrator::JobRun::FailUnlessCancelled(const ErrorInfo& error) {
  if (!StopIfCancelled()) orch_.Fail(id_, error, -1);
}

bool Orchestrator::JobRun::Reset() {
  if (options_.reset_scene_variation.empty()) return true;
  if (!clients_.sim) {
    orch_.Fail(id_, FailedPreconditionError("sim: --reset-scene-per-job needs a sim address"), -1);
    return false;
  }
  v1::ResetSceneRequest req;
  req.set_variation_id(options_.reset_scene_variation);
  req.set_seed(options_.seed);
  v1::ResetSceneResponse resp;
  const Status st = Call("sim", "ResetScene", options_.reset_deadline_ms,
                         [&](grpc::ClientContext* c) { return clients_.sim->ResetScene(c, req, &resp); });
  if (st.ok()) {
    reset_stamp_ns_ = resp.stamp_ns();
    return true;
  }
  FailUnlessCancelled(ErrorInfo::FromStatus(st));
  return false;
}

bool Orchestrator::JobRun::Plan() {
  std::string planner;
  nlohmann::json plan_detail;
  if (command_steps_ > 0) {
    // Command conditioning: the brain is bypassed; every step's instruction is the command.
    behaviors_.assign(command_steps_, text_);
    planner = "none";
  } else {
    v1::PlanRequest req;
    req.set_command(text_);
    v1::PlanResponse resp;
    const auto t0 = Clock::now();
    const Status st = Call("brain", "Plan", options_.plan_deadline_ms,
                           [&](grpc::ClientContext* c) { return clients_.brain->Plan(c, req, &resp); });
    orch_.metrics_->plan_seconds().Observe(MsSince(t0) / 1000.0);
    if (!st.ok()) {
      FailUnlessCancelled(ErrorInfo::FromStatus(st));
      return false;
    }
    StatusOr<PlanResult> plan = PlanFromProto(resp);
    if (!plan.ok()) {
      orch_.Fail(id_, plan.status(), -1);
      return false;
    }
    plan_detail = PlanDetailJson(*plan);
    if (!plan->feasible) {
      orch_.Update(id_, [&](JobRecord& j) { j.plan = plan_detail; });
      FailUnlessCancelled(ErrorInfo::Infeasible(plan->infeasible_reason));
      return false;
    }
    behaviors_ = std::move(plan->behaviors);
    planner = plan->planner;
  }
  orch_.Update(id_, [&](JobRecord& j) {
    j.planner = planner;
    j.plan = plan_detail;
    j.behaviors = behaviors_;
    j.steps.clear();
    for (const std::string& b : j.behaviors) {
      StepRecord s;
      s.behavior = b;
      if (dry_run_) s.status = StepStatus::kSkipped;
      j.steps.push_back(std::move(s));
    }
    j.status = dry_run_ ? JobStatus::kSucceeded : JobStatus::kExecuting;
  });
  return true;
}

void Orchestrator::JobRun::StartRecording() {
  if (options_.record_dir.empty()) return;
  v1::StartRecordingRequest req;
  req.set_path((std::filesystem::absolute(options_.record_dir) / (id_ + ".mcap")).string());
  v1::StartRecordingResponse resp;
  grpc::ClientContext ctx;
  SetDeadline(&ctx, options_.recording_deadline_ms);
  const grpc::Status s = clients_.bridge->StartRecording(&ctx, req, &resp);
  if (!s.ok()) {
    const Status st = ServiceError("bridge", "StartRecording", s, options_.recording_deadline_ms);
    log::Error("job_recording_refused", {{"id", id_}, {"path", req.path()}, {"error", st.message()}});
    orch_.Update(id_, [&](JobRecord& j) { j.recording_error = st.message(); });
    return;
  }
  {
    std::lock_guard<std::mutex> lock(orch_.mu_);
    cell_.recording_id = id_;
  }
  orch_.Update(id_, [&](JobRecord& j) { j.recording = resp.path(); });
}

bool Orchestrator::JobRun::RunStep(int index) {
  if (StopIfCancelled()) {
    WriteCorrections(false);
    return false;
  }
  Step step;
  step.index = index;
  step.behavior = behaviors_[index];
  orch_.Update(id_, [&](JobRecord& j) { j.steps[index].status = StepStatus::kRunning; });
  const auto t_step = Clock::now();
  Status st = Observe(step);
  if (st.ok()) st = Act(step);
  if (st.ok() && !expert_ && Supervised()) st = AwaitOperator(step);
  if (st.ok()) st = Execute(step);
  step.timings["total"] = MsSince(t_step);
  if (!st.ok()) {
    FailStep(step, std::move(st));
    return false;
  }
  if (collect_) AddCorrection(step);
  orch_.metrics_->step_seconds().Observe(step.timings["total"].get<double>() / 1000.0);
  orch_.Update(id_, [&](JobRecord& j) {
    j.steps[index].status = StepStatus::kSucceeded;
    j.steps[index].timings_ms = step.timings;
    j.steps[index].result = step.result;
  });
  return true;
}

Status Orchestrator::JobRun::Observe(Step& step) {
  v1::ObserveRequest req;
  // After a reset, a frame from before it shows the previous job's scene.
  if (step.index == 0) req.set_min_stamp_ns(reset_stamp_ns_);
  const auto t0 = Clock::now();
  Status st = Call("bridge", "Observe", options_.observe_deadline_ms, [&](grpc::ClientContext* c) {
    return ObserveWatching(clients_.bridge.get(), c, req, &step.observed,
                           {.arm = clients_.sim_ch, .arm_dropped = &step.sim_dropped});
  });
  step.timings["observe"] = MsSince(t0);
  if (step.sim_dropped) {
    orch_.metrics_->CountServiceFailure("sim");
    return UnavailableError("sim: its connection broke while the bridge waited for step " +
                            std::to_string(step.index + 1) + "'s observation; the job cannot go on");
  }
  if (st.ok()) orch_.RememberFrame(&cell_, &step.observed);
  return st;
}

Status Orchestrator::JobRun::Act(Step& step) { return expert_ ? ExpertAction(step) : Predict(step); }

Status Orchestrator::JobRun::ExpertAction(Step& step) {
  v1::ExpertActionRequest req;
  req.set_behavior(step.behavior);
  v1::ExpertActionResponse resp;
  const auto t0 = Clock::now();
  Status st;
  if (!clients_.sim) {
    st = FailedPreconditionError("sim: the expert action source needs a sim address");
  } else {
    st = Call("sim", "ExpertAction", options_.expert_deadline_ms,
              [&](grpc::ClientContext* c) { return clients_.sim->ExpertAction(c, req, &resp); });
  }
  step.timings["expert"] = MsSince(t0);
  if (!st.ok()) return st;
  step.action = resp.action();
  step.action.set_suction_on(resp.suction_on());
  step.action_json = ActionToJson(step.action);
  step.action_json["source"] = ActionSourceName(ActionSource::kExpert);
  step.action_json["tool_pose"] = PoseToJson(resp.tool_pose());
  step.expert_pose = resp.tool_pose();
  const auto& q = step.expert_pose.orientation();
  step.has_expert_pose = q.x() * q.x() + q.y() * q.y() + q.z() * q.z() + q.w() * q.w() > 0.5;
  return st;
}

Status Orchestrator::JobRun::Predict(Step& step) {
  v1::PredictRequest req;
  *req.mutable_observation() = step.observed.observation();
  req.set_instruction(step.behavior);
  v1::PredictResponse resp;
  const auto t0 = Clock::now();
  Status st = Call("actor", "Predict", options_.predict_deadline_ms,
                   [&](grpc::ClientContext* c) { return clients_.actor->Predict(c, req, &resp); });
  step.timings["predict"] = MsSince(t0);
  if (st.ok() && resp.has_error() && !resp.error().code().empty()) {
    st =
        Status(StatusCode::kInternal, "actor: Predict failed (" + resp.error().code() + "): " + resp.error().message());
  }
  if (!st.ok()) return st;
  step.action = resp.action().action();
  step.action_json = ActionToJson(step.action);
  step.action_json["source"] = ActionSourceName(ActionSource::kActor);
  step.action_json["confidence"] = {{"translation", resp.action().translation_confidence()},
                                    {"rotation", resp.action().rotation_confidence()},
                                    {"suction", resp.action().suction_confidence()}};
  step.timings["actor_queue"] = resp.queue_ms();
  step.timings["actor_compute"] = resp.compute_ms();
  return st;
}

Status Orchestrator::JobRun::Execute(Step& step) {
  orch_.Update(id_, [&](JobRecord& j) {
    j.steps[step.index].action = step.action_json;
    j.steps[step.index].timings_ms = step.timings;
  });
  v1::ExecuteRequest req;
  // The expert's metric pose is its exact keyframe; the actor's is the discrete action.
  if (step.has_expert_pose) {
    *req.mutable_tool_pose() = step.expert_pose;
  } else {
    *req.mutable_action() = step.action;
  }
  req.set_suction_on(step.action.suction_on());
  v1::ExecuteResponse resp;
  // With actor steps still to come, a dead actor is noticed during this motion.
  const bool watch_actor = !expert_ && step.index + 1 < static_cast<int>(behaviors_.size());
  std::string actor_lost;
  const auto t0 = Clock::now();
  Status st = Call("bridge", "Execute", options_.execute_deadline_ms, [&](grpc::ClientContext* c) {
    return ExecuteWatching(clients_.bridge.get(), c, req, &resp,
                           {.peer = watch_actor ? clients_.actor_ch : nullptr,
                            .peer_lost = &actor_lost,
                            .arm = clients_.sim_ch,
                            .arm_dropped = &step.sim_dropped});
  });
  step.timings["execute"] = MsSince(t0);
  if (!actor_lost.empty()) {
    orch_.metrics_->CountServiceFailure("actor");
    st = UnavailableError("actor: went away while the bridge executed step " + std::to_string(step.index + 1) +
                          " (health check: " + actor_lost + "); " +
                          (st.ok() ? "the motion completed" : "the motion was stopped") + " and the job cannot go on");
  } else if (step.sim_dropped) {
    orch_.metrics_->CountServiceFailure("sim");
    st = UnavailableError("sim: its connection broke while the bridge executed step " + std::to_string(step.index + 1) +
                          "; the motion was stopped and the job cannot go on");
  }
  if (!st.ok()) return st;
  step.result = {{"position_error_m", resp.position_error_m()},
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
  return st;
}

void Orchestrator::JobRun::FailStep(const Step& step, Status st) {
  if (StopIfCancelled()) return;
  // The bridge reports a dead arm as its own failure; say when the sim behind it is gone.
  if (st.message().rfind("bridge:", 0) == 0 &&
      (st.code() == StatusCode::kUnavailable || st.code() == StatusCode::kDeadlineExceeded ||
       st.code() == StatusCode::kAborted)) {
    const Status sim = orch_.ProbeSim(&cell_);
    if (!sim.ok()) st = Status(StatusCode::kUnavailable, sim.message() + "; " + st.message());
  }
  orch_.Update(id_, [&](JobRecord& j) { j.steps[step.index].timings_ms = step.timings; });
  orch_.Fail(id_, st, step.index);
  WriteCorrections(false);
}

void Orchestrator::JobRun::AddCorrection(const Step& step) {
  auto observation = wire::FromProto(step.observed.observation());
  if (!observation.ok()) {
    log::Warn("correction_step_dropped",
              {{"id", id_}, {"step", step.index}, {"error", observation.status().message()}});
    return;
  }
  demos::Keyframe k;
  k.index = static_cast<int>(corrections_.keyframes.size());
  k.behavior = step.behavior;
  k.observation = std::move(*observation);
  k.action = wire::FromProto(step.action);
  k.target.suction_on = k.action.suction_on;
  k.correction = step.correction;
  if (step.proposed) k.proposed = wire::FromProto(*step.proposed);
  if (step.has_expert_pose) {
    if (auto pose = wire::FromProto(step.expert_pose); pose.ok()) k.target.T_base_tool = *pose;
  } else if (options_.cell_config) {
    // The actor's discrete keyframe as a metric one: the voxel's centre, the bins' rotation.
    const CellConfig& cell = *options_.cell_config;
    if (auto centre = cell.grid().IndexToCenter(k.action.voxel); centre.ok()) {
      k.target.T_base_tool.translation() = *centre;
    }
    if (auto q = cell.rotation_binner().BinsToQuaternion(k.action.rotation_bins); q.ok()) {
      k.target.T_base_tool.linear() = q->toRotationMatrix();
    }
  }
  corrections_.keyframes.push_back(std::move(k));
}

void Orchestrator::JobRun::WriteCorrections(bool success) {
  // Expert jobs and supervised runs are corrections; an unsupervised actor job is not.
  if (!collect_ || corrections_.keyframes.empty() || !(expert_ || supervised_)) return;
  corrections_.success = success;
  Status w = demos::WriteEpisode(options_.corrections_dir, corrections_);
  if (w.ok()) w = demos::AddToIndex(options_.corrections_dir, corrections_.name);
  if (!w.ok()) {
    log::Error("corrections_write_failed", {{"id", id_}, {"error", w.message()}});
    orch_.Update(id_, [&](JobRecord& j) { j.corrections_error = w.message(); });
  }
}

bool Orchestrator::JobRun::Supervised() {
  if (supervised_) return true;
  {
    std::lock_guard<std::mutex> lock(orch_.mu_);
    auto it = orch_.live_.find(id_);
    if (it == orch_.live_.end() || !it->second.interrupt_requested) return false;
    it->second.interrupt_requested = false;
  }
  supervised_ = true;
  log::Info("job_interrupted", {{"id", id_}});
  orch_.Update(id_, [](JobRecord& j) { j.supervised = true; });
  return true;
}

nlohmann::json Orchestrator::JobRun::Proposal(const Step& step) const {
  nlohmann::json p = ActionToJson(step.action);
  p["confidence"] = step.action_json.value("confidence", nlohmann::json::object());
  p["tool_position_m"] = nullptr;
  p["pixel"] = nullptr;
  if (!options_.cell_config) return p;
  const Action a = wire::FromProto(step.action);
  auto centre = options_.cell_config->grid().IndexToCenter(a.voxel);
  if (!centre.ok()) return p;
  p["tool_position_m"] = {centre->x(), centre->y(), centre->z()};
  if (step.observed.observation().frames_size() == 0) return p;
  auto frame = wire::FromProto(step.observed.observation().frames(0));
  if (!frame.ok()) return p;
  // The voxel centre in the camera's optical frame, through the pinhole.
  const Eigen::Vector3d c = frame->T_base_camera.inverse() * *centre;
  if (c.z() <= 0) return p;
  const CameraIntrinsics& in = frame->intrinsics;
  p["pixel"] = {std::lround(in.fx * c.x() / c.z() + in.cx), std::lround(in.fy * c.y() / c.z() + in.cy)};
  return p;
}

Status Orchestrator::JobRun::AwaitOperator(Step& step) {
  const int number = step.index + 1;
  const std::string name = "step " + std::to_string(number) + " (\"" + step.behavior + "\")";
  const int64_t since = NowMs();
  const nlohmann::json proposed = Proposal(step);
  nlohmann::json pending = {{"step", number},
                            {"behavior", step.behavior},
                            {"proposed", proposed},
                            {"since_ms", since},
                            {"deadline_ms", since + options_.supervision_timeout_ms}};
  std::string png;
  if (step.observed.observation().frames_size() > 0) {
    const v1::RgbdFrame& f = step.observed.observation().frames(0);
    auto encoded = EncodeRgbPng(std::vector<uint8_t>(f.rgb().begin(), f.rgb().end()),
                                static_cast<int>(f.intrinsics().width()), static_cast<int>(f.intrinsics().height()));
    if (encoded.ok()) png = std::move(*encoded);
  }
  {
    std::lock_guard<std::mutex> lock(orch_.mu_);
    auto it = orch_.live_.find(id_);
    if (it != orch_.live_.end()) {
      it->second.pending_step = number;
      it->second.pending_png = std::move(png);
    }
  }
  const auto clear_pending = [&] {
    std::lock_guard<std::mutex> lock(orch_.mu_);
    auto it = orch_.live_.find(id_);
    if (it != orch_.live_.end()) {
      it->second.pending_step = 0;
      it->second.pending_png.clear();
    }
  };
  orch_.Update(id_, [&](JobRecord& j) {
    j.status = JobStatus::kAwaitingOperator;
    j.pending = pending;
    j.steps[step.index].action = step.action_json;
    j.steps[step.index].timings_ms = step.timings;
  });
  log::Info("job_awaiting_operator", {{"id", id_}, {"step", number}});
  const auto t0 = Clock::now();
  const auto deadline = t0 + std::chrono::milliseconds(options_.supervision_timeout_ms);
  for (;;) {
    if (orch_.CancelRequested(id_) || !orch_.StoreError(id_).empty()) {
      clear_pending();
      return Status(StatusCode::kCancelled, "operator: " + name + " was waiting when the job stopped");
    }
    StatusOr<std::optional<StepDecision>> next = orch_.store_->NextDecision(id_, number);
    if (!next.ok()) log::Warn("decision_read_failed", {{"id", id_}, {"error", next.status().message()}});
    if (next.ok() && next->has_value()) {
      const StepDecision& d = **next;
      Status verdict = Judge(step, d.decision);
      Status saved = orch_.store_->SetDecisionVerdict(d.id, verdict.ok() ? "accepted" : "refused",
                                                      verdict.ok() ? "" : verdict.message());
      if (!saved.ok()) log::Warn("decision_verdict_failed", {{"id", id_}, {"error", saved.message()}});
      if (verdict.ok()) {
        clear_pending();
        step.timings["operator"] = MsSince(t0);
        orch_.Update(id_, [&](JobRecord& j) {
          j.status = JobStatus::kExecuting;
          j.pending = nullptr;
          if (step.correction) ++j.corrected_steps;
        });
        return Status::Ok();
      }
      log::Info("decision_refused", {{"id", id_}, {"step", number}, {"reason", verdict.message()}});
      orch_.Update(id_, [&](JobRecord& j) {
        j.pending["refused"] = {{"decision", d.id}, {"reason", verdict.message()}};
      });
      continue;  // another decision may be waiting already
    }
    if (Clock::now() >= deadline) {
      clear_pending();
      return DeadlineExceededError("operator: no decision on " + name + " within " +
                                   std::to_string(options_.supervision_timeout_ms) + " ms (--supervision-timeout-ms)");
    }
    // A local decision or cancel wakes this at once; another gateway's is read at the next look.
    std::unique_lock<std::mutex> lock(orch_.mu_);
    const int64_t seen = orch_.decision_seq_;
    const auto until = std::min(deadline, Clock::now() + std::chrono::milliseconds(options_.poll_interval_ms));
    orch_.cv_.wait_until(lock, until, [&] {
      auto it = orch_.live_.find(id_);
      return orch_.decision_seq_ != seen || (it != orch_.live_.end() && it->second.cancel_requested);
    });
  }
}

Status Orchestrator::JobRun::Judge(Step& step, const std::string& body) {
  StatusOr<OperatorDecision> parsed = ParseOperatorDecision(body);
  if (!parsed.ok()) return parsed.status();
  const OperatorDecision& d = *parsed;
  const v1::Action proposal = step.action;
  const nlohmann::json proposal_json = step.action_json;
  if (d.kind == OperatorDecision::Kind::kAccept) {
    step.action_json["decision"] = "accept";
    return Status::Ok();
  }
  if (d.kind == OperatorDecision::Kind::kExpert) {
    Status st = ExpertAction(step);
    if (!st.ok()) {
      step.action = proposal;
      step.action_json = proposal_json;
      step.has_expert_pose = false;
      return st;
    }
  } else {
    const CellConfig& cell = *options_.cell_config;
    const VoxelGrid grid = cell.grid();
    Eigen::Vector3i voxel;
    if (d.target == OperatorDecision::Target::kVoxel) {
      voxel = Eigen::Vector3i(static_cast<int>(d.value[0]), static_cast<int>(d.value[1]), static_cast<int>(d.value[2]));
      if (!grid.IsValidIndex(voxel)) {
        return OutOfRangeError("voxel (" + std::to_string(voxel.x()) + ", " + std::to_string(voxel.y()) + ", " +
                               std::to_string(voxel.z()) + ") is outside the workspace grid (" +
                               std::to_string(grid.dims().x()) + "x" + std::to_string(grid.dims().y()) + "x" +
                               std::to_string(grid.dims().z()) + ")");
      }
    } else {
      Eigen::Vector3d point(d.value[0], d.value[1], d.value[2]);
      std::string what;
      if (d.target == OperatorDecision::Target::kPixel) {
        if (step.observed.observation().frames_size() == 0) {
          return FailedPreconditionError("the pending observation has no camera frame to pick a pixel in");
        }
        BEHACT_ASSIGN_OR_RETURN(RgbdFrame frame, wire::FromProto(step.observed.observation().frames(0)));
        const CameraIntrinsics& in = frame.intrinsics;
        const long u = std::lround(d.value[0]), v = std::lround(d.value[1]);
        const std::string px = "pixel (" + std::to_string(u) + ", " + std::to_string(v) + ")";
        if (u < 0 || v < 0 || u >= in.width || v >= in.height) {
          return OutOfRangeError(px + " is outside the " + std::to_string(in.width) + "x" +
                                 std::to_string(in.height) + " image of camera '" + frame.camera_name + "'");
        }
        const float depth = frame.depth_m[static_cast<size_t>(v) * in.width + u];
        if (!(depth > 0.f) || !std::isfinite(depth)) {
          return OutOfRangeError(px + " of camera '" + frame.camera_name + "' has no depth");
        }
        // Back-projection through the pinhole, as the actor's voxelizer does for every pixel.
        const Eigen::Vector3d c((u - in.cx) / in.fx * depth, (v - in.cy) / in.fy * depth, depth);
        point = frame.T_base_camera * c;
        what = px + " at depth " + std::to_string(depth) + " m is ";
      }
      StatusOr<Eigen::Vector3i> index = grid.PointToIndex(point);
      if (!index.ok()) {
        char buf[160];
        std::snprintf(buf, sizeof(buf), "target (%.3f, %.3f, %.3f) m is outside the workspace bounds [%.3f, %.3f] x "
                                        "[%.3f, %.3f] x [%.3f, %.3f] m",
                      point.x(), point.y(), point.z(), grid.bounds().min_m.x(), grid.bounds().max_m.x(),
                      grid.bounds().min_m.y(), grid.bounds().max_m.y(), grid.bounds().min_m.z(),
                      grid.bounds().max_m.z());
        return OutOfRangeError(what + buf);
      }
      voxel = *index;
    }
    if (d.rotation) {
      const Eigen::Vector3i bins((*d.rotation)[0], (*d.rotation)[1], (*d.rotation)[2]);
      if (!cell.rotation_binner().AreValidBins(bins)) {
        return OutOfRangeError("rotation bins must be in [0, " + std::to_string(cell.rotation_binner().bins_per_axis()) +
                               ")");
      }
      step.action.mutable_rotation()->set_roll(bins.x());
      step.action.mutable_rotation()->set_pitch(bins.y());
      step.action.mutable_rotation()->set_yaw(bins.z());
    }
    step.action.mutable_voxel()->set_x(voxel.x());
    step.action.mutable_voxel()->set_y(voxel.y());
    step.action.mutable_voxel()->set_z(voxel.z());
    if (d.suction_on) step.action.set_suction_on(*d.suction_on);
    step.action_json = ActionToJson(step.action);
    step.action_json["source"] = "operator";
    if (auto centre = grid.IndexToCenter(voxel); centre.ok()) {
      step.action_json["tool_position_m"] = {centre->x(), centre->y(), centre->z()};
    }
  }
  step.action_json["decision"] = d.kind == OperatorDecision::Kind::kExpert ? "expert" : "substitute";
  step.action_json["proposed"] = proposal_json;
  step.correction = true;
  step.proposed = proposal;
  return Status::Ok();
}

void Orchestrator::JobRun::Finish() {
  nlohmann::json check;
  if (clients_.sim) {
    v1::CheckSuccessRequest req;
    v1::CheckSuccessResponse resp;
    const Status cs = Call("sim", "CheckSuccess", options_.expert_deadline_ms,
                           [&](grpc::ClientContext* c) { return clients_.sim->CheckSuccess(c, req, &resp); });
    check = cs.ok() ? nlohmann::json{{"success", resp.success()}, {"reason", resp.reason()}}
                    : nlohmann::json{{"error", cs.message()}};
  }
  const bool verified = check.is_object() && check.contains("success");
  const bool success = verified && check.value("success", false);
  WriteCorrections(success);
  // succeeded = executed and verified; executed = no verdict to be had; a verdict that the task
  // is not done fails the job, since every step ran but the command was not carried out.
  orch_.Finalize(id_, [&](JobRecord& j) {
    j.check = check;
    if (success) {
      j.status = JobStatus::kSucceeded;
    } else if (!verified) {
      j.status = JobStatus::kExecuted;
    } else {
      j.status = JobStatus::kFailed;
      j.error = {"verification_failed", "sim: the task is not done: " + check.value("reason", std::string())};
    }
  });
}

}  // namespace behact::gateway
