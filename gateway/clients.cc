#include "gateway/clients.h"

#include "grpc/health/v1/health.grpc.pb.h"

namespace behact::gateway {
namespace {

std::shared_ptr<grpc::Channel> MakeChannel(const std::string& address, const grpc_security::Credentials& credentials) {
  grpc::ChannelArguments args;
  // Reconnect quickly once a restarted service is back; calls never wait for a connection
  // (no wait_for_ready), so a dead service fails them at once.
  args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 100);
  args.SetInt(GRPC_ARG_MIN_RECONNECT_BACKOFF_MS, 100);
  args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, 500);
  args.SetInt(GRPC_ARG_MAX_RECEIVE_MESSAGE_LENGTH, 64 * 1024 * 1024);
  // Each channel gets its own connection so one service's failure never touches another.
  args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
  return credentials.Channel(address, args);
}

std::string GrpcCodeName(grpc::StatusCode code) {
  return std::string(StatusCodeName(static_cast<StatusCode>(static_cast<int>(code))));
}

}  // namespace

Clients::Clients(const Endpoints& e, const grpc_security::Credentials& credentials) {
  brain_ch = MakeChannel(e.brain, credentials);
  brain = v1::Brain::NewStub(brain_ch);
  actor_ch = MakeChannel(e.actor, credentials);
  actor = v1::Actor::NewStub(actor_ch);
  bridge_ch = MakeChannel(e.bridge, credentials);
  bridge = v1::RobotBridge::NewStub(bridge_ch);
  if (!e.sim.empty()) {
    sim_ch = MakeChannel(e.sim, credentials);
    sim = v1::SimControl::NewStub(sim_ch);
  }
}

double MsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

void SetDeadline(grpc::ClientContext* ctx, int ms) {
  ctx->set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(ms));
}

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

namespace {

// Waits for the unary call started on `cq` (tag 1) while watching the channels in `watch`;
// cancels the call when one of them is lost. The call's status is in `*status` afterwards.
void FinishWatching(grpc::ClientContext* ctx, grpc::CompletionQueue* cq, const PeerWatch& watch) {
  constexpr int kWatchTickMs = 50, kProbeMs = 300;
  bool watching = watch.peer != nullptr && watch.peer->GetState(false) == GRPC_CHANNEL_READY;
  const bool watching_arm =
      watch.arm != nullptr && watch.arm_dropped != nullptr && watch.arm->GetState(false) == GRPC_CHANNEL_READY;
  for (;;) {
    void* tag = nullptr;
    bool ok = false;
    const auto next =
        cq->AsyncNext(&tag, &ok, std::chrono::system_clock::now() + std::chrono::milliseconds(kWatchTickMs));
    if (watching_arm && !*watch.arm_dropped && watch.arm->GetState(false) != GRPC_CHANNEL_READY) {
      *watch.arm_dropped = true;
      ctx->TryCancel();  // the arm's scene is gone with it; Finish completes with CANCELLED
    }
    if (next != grpc::CompletionQueue::TIMEOUT) break;  // the call finished (or the queue is gone)
    if (!watching || watch.peer->GetState(false) == GRPC_CHANNEL_READY) continue;
    std::string why;
    if (CheckHealth(watch.peer, kProbeMs, &why)) continue;
    if (watch.peer_lost != nullptr) *watch.peer_lost = why;
    watching = false;
    ctx->TryCancel();  // Finish still completes, with CANCELLED
  }
  cq->Shutdown();
  void* tag = nullptr;
  bool ok = false;
  while (cq->Next(&tag, &ok)) {
  }
}

}  // namespace

// The actor dying during a motion then fails the job now, not at the next step's Predict
// after the motion. The call runs asynchronously; every 50 ms the peer's channel is looked
// at, and when it has left READY a health probe decides.
grpc::Status ExecuteWatching(v1::RobotBridge::Stub* bridge, grpc::ClientContext* ctx, const v1::ExecuteRequest& req,
                             v1::ExecuteResponse* resp, const PeerWatch& watch) {
  grpc::CompletionQueue cq;
  grpc::Status status;
  auto rpc = bridge->AsyncExecute(ctx, req, &cq);
  rpc->Finish(resp, &status, reinterpret_cast<void*>(1));
  FinishWatching(ctx, &cq, watch);
  return status;
}

grpc::Status ObserveWatching(v1::RobotBridge::Stub* bridge, grpc::ClientContext* ctx, const v1::ObserveRequest& req,
                             v1::ObserveResponse* resp, const PeerWatch& watch) {
  grpc::CompletionQueue cq;
  grpc::Status status;
  auto rpc = bridge->AsyncObserve(ctx, req, &cq);
  rpc->Finish(resp, &status, reinterpret_cast<void*>(1));
  FinishWatching(ctx, &cq, watch);
  return status;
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

StatusOr<PlanResult> PlanFromProto(const v1::PlanResponse& resp) {
  PlanResult r;
  switch (resp.outcome()) {
    case v1::PLAN_OUTCOME_PLANNED:
      if (resp.behaviors_size() == 0) return InternalError("brain: Plan returned no behaviors");
      r.behaviors.assign(resp.behaviors().begin(), resp.behaviors().end());
      break;
    case v1::PLAN_OUTCOME_INFEASIBLE:
      r.feasible = false;
      r.infeasible_reason = resp.infeasible_reason();
      break;
    default:
      return InternalError("brain: Plan answered without an outcome");
  }
  r.planner = resp.planner();
  for (const auto& c : resp.context()) {
    r.context.push_back({{"id", c.id()}, {"kind", c.kind()}, {"text", c.text()}, {"score", c.score()}});
  }
  r.latency_ms = resp.latency_ms();
  r.fallback_reason = resp.fallback_reason();
  r.confidence = resp.confidence();
  r.candidates.assign(resp.candidates().begin(), resp.candidates().end());
  r.not_understood.assign(resp.not_understood().begin(), resp.not_understood().end());
  r.rationale = resp.rationale();
  return r;
}

}  // namespace behact::gateway
