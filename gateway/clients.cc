#include "gateway/clients.h"

#include <arpa/inet.h>
#include <netdb.h>
#include <netinet/in.h>
#include <sys/socket.h>

#include <vector>

#include "grpc/health/v1/health.grpc.pb.h"
#include "services/common/log.h"

namespace behact::gateway {
namespace {

// HOST:PORT's addresses as gRPC's ipv4:/ipv6: URI entries ("10.0.0.7:50052", "[::1]:50052").
std::vector<std::string> Resolve(const std::string& host_port, bool* v6) {
  std::vector<std::string> out;
  const size_t colon = host_port.rfind(':');
  if (colon == std::string::npos) return out;
  std::string host = host_port.substr(0, colon);
  const std::string port = host_port.substr(colon + 1);
  if (host.size() > 2 && host.front() == '[' && host.back() == ']') host = host.substr(1, host.size() - 2);
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  addrinfo* found = nullptr;
  if (getaddrinfo(host.c_str(), port.c_str(), &hints, &found) != 0) return out;
  for (addrinfo* a = found; a != nullptr; a = a->ai_next) {
    char text[INET6_ADDRSTRLEN] = {};
    if (a->ai_family == AF_INET) {
      inet_ntop(AF_INET, &reinterpret_cast<sockaddr_in*>(a->ai_addr)->sin_addr, text, sizeof(text));
      out.push_back(std::string(text) + ":" + port);
    } else if (a->ai_family == AF_INET6) {
      inet_ntop(AF_INET6, &reinterpret_cast<sockaddr_in6*>(a->ai_addr)->sin6_addr, text, sizeof(text));
      out.push_back("[" + std::string(text) + "]:" + port);
      *v6 = true;
    }
  }
  freeaddrinfo(found);
  return out;
}

}  // namespace

std::string BalancedTarget(const std::string& target) {
  const bool named = target.rfind("dns:", 0) == 0 || target.rfind("ipv4:", 0) == 0 ||
                     target.rfind("ipv6:", 0) == 0 || target.rfind("unix:", 0) == 0;
  if (named || target.find(',') == std::string::npos) {
    return target;  // one address, or a gRPC name its resolver expands (dns:///, ipv4:, unix:)
  }
  std::vector<std::string> v4, v6;
  size_t begin = 0;
  while (begin <= target.size()) {
    size_t end = target.find(',', begin);
    if (end == std::string::npos) end = target.size();
    const std::string entry = target.substr(begin, end - begin);
    begin = end + 1;
    if (entry.empty()) continue;
    bool is_v6 = false;
    std::vector<std::string> addresses = Resolve(entry, &is_v6);
    if (addresses.empty()) log::Warn("actor_address_unresolved", {{"address", entry}});
    for (std::string& a : addresses) (a.front() == '[' ? v6 : v4).push_back(std::move(a));
  }
  // One URI holds one family; IPv4 when there is any.
  const std::vector<std::string>& chosen = v4.empty() ? v6 : v4;
  if (chosen.empty()) return target.substr(0, target.find(','));
  std::string uri = v4.empty() ? "ipv6:" : "ipv4:";
  for (size_t i = 0; i < chosen.size(); ++i) uri += (i ? "," : "") + chosen[i];
  return uri;
}

namespace {

std::shared_ptr<grpc::Channel> MakeChannel(const std::string& address, const grpc_security::Credentials& credentials,
                                           bool balanced = false) {
  grpc::ChannelArguments args;
  if (balanced) {
    // Every resolved address gets a connection and calls go round them; with no token, a replica
    // whose health service says NOT_SERVING is skipped too (the health-check stream gRPC opens by
    // itself carries no call metadata, so a token-checking server would refuse it).
    args.SetServiceConfigJSON(credentials.token().empty()
                                  ? R"({"loadBalancingConfig": [{"round_robin": {}}], )"
                                    R"("healthCheckConfig": {"serviceName": ""}})"
                                  : R"({"loadBalancingConfig": [{"round_robin": {}}]})");
  }
  // Reconnect quickly once a restarted service is back; calls never wait for a connection
  // (no wait_for_ready), so a dead service fails them at once.
  args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 100);
  args.SetInt(GRPC_ARG_MIN_RECONNECT_BACKOFF_MS, 100);
  args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, 500);
  args.SetInt(GRPC_ARG_MAX_RECEIVE_MESSAGE_LENGTH, 64 * 1024 * 1024);
  // Each channel gets its own connection so one service's failure never touches another.
  args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
  return credentials.Channel(balanced ? BalancedTarget(address) : address, args);
}

std::string GrpcCodeName(grpc::StatusCode code) {
  return std::string(StatusCodeName(static_cast<StatusCode>(static_cast<int>(code))));
}

}  // namespace

Clients::Clients(const Endpoints& e, const grpc_security::Credentials& credentials) {
  brain_ch = MakeChannel(e.brain, credentials, /*balanced=*/true);
  brain = v1::Brain::NewStub(brain_ch);
  actor_ch = MakeChannel(e.actor, credentials, /*balanced=*/true);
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
