#pragma once
/// The orchestrator's side of its four gRPC services: one channel and stub per service, and
/// the helpers every call uses (deadlines, errors that name the service, proto -> JSON).
/// Internal to the gateway library. Stubs and channels are thread-safe; a ClientContext is not.

#include <chrono>
#include <memory>
#include <string>

#include <grpcpp/grpcpp.h>
#include <nlohmann/json.hpp>

#include "behact/v1/actor.grpc.pb.h"
#include "behact/v1/brain.grpc.pb.h"
#include "behact/v1/robot_bridge.grpc.pb.h"
#include "behact/v1/sim.grpc.pb.h"
#include "gateway/orchestrator.h"
#include "services/common/status.h"

namespace behact::gateway {

struct Clients {
  /// One channel per service, so that one service's failure never touches another; no sim
  /// channel or stub when its address is empty.
  Clients(const Endpoints& endpoints, const grpc_security::Credentials& credentials);

  std::shared_ptr<grpc::Channel> brain_ch, actor_ch, bridge_ch, sim_ch;
  std::unique_ptr<v1::Brain::Stub> brain;
  std::unique_ptr<v1::Actor::Stub> actor;
  std::unique_ptr<v1::RobotBridge::Stub> bridge;
  std::unique_ptr<v1::SimControl::Stub> sim;
};

/// The gRPC target of a service that may run as several replicas: "HOST:PORT,HOST:PORT" becomes
/// an ipv4: (or ipv6:) URI of every address the hosts resolve to now (unresolvable ones are
/// logged and left out); one address or a gRPC name ("dns:///actor:50052", re-resolved by gRPC)
/// is kept as it is. Its channel balances calls round-robin over every address.
std::string BalancedTarget(const std::string& target);

/// Milliseconds from `t0` to now.
double MsSince(std::chrono::steady_clock::time_point t0);

/// Sets the call's deadline `ms` milliseconds from now.
void SetDeadline(grpc::ClientContext* ctx, int ms);

/// A failed call as a Status with the call's code, whose message names the service and the
/// call: "actor: Predict failed (internal): ...", "bridge: Execute timed out after 60000 ms".
Status ServiceError(const std::string& service, const char* rpc, const grpc::Status& s, int deadline_ms);

/// grpc.health.v1 Check of the channel's server; false with `*why` (when given) otherwise.
bool CheckHealth(const std::shared_ptr<grpc::Channel>& ch, int deadline_ms, std::string* why);

/// What a bridge call watches while it runs. `peer` (the actor, when later steps need it; null
/// for none): a peer that stops answering health checks cancels the call (the bridge stops the
/// motion) and is reported in `*peer_lost`. `arm` (the simulator's control channel; null for a
/// real arm): a connection that leaves READY means the simulator died (it may be restarted
/// before the bridge misses a joint state or a frame), so the call is cancelled and
/// `*arm_dropped` set. A channel is watched only when it is READY as the call starts.
struct PeerWatch {
  std::shared_ptr<grpc::Channel> peer = nullptr;
  std::string* peer_lost = nullptr;
  std::shared_ptr<grpc::Channel> arm = nullptr;
  bool* arm_dropped = nullptr;
};

/// Execute on the bridge under `watch`. Returns the call's status.
grpc::Status ExecuteWatching(v1::RobotBridge::Stub* bridge, grpc::ClientContext* ctx, const v1::ExecuteRequest& req,
                             v1::ExecuteResponse* resp, const PeerWatch& watch);
/// Observe on the bridge under `watch` (the arm only: a frame waited for must come from the
/// simulator the job reset, not from one restarted meanwhile). Returns the call's status.
grpc::Status ObserveWatching(v1::RobotBridge::Stub* bridge, grpc::ClientContext* ctx, const v1::ObserveRequest& req,
                             v1::ObserveResponse* resp, const PeerWatch& watch);

/// {"voxel": [x, y, z], "rotation": [roll, pitch, yaw], "suction_on": b}.
nlohmann::json ActionToJson(const v1::Action& a);
/// {"position_m": [x, y, z], "orientation": [x, y, z, w]}.
nlohmann::json PoseToJson(const v1::Pose& p);

/// The brain's answer. INTERNAL ("brain: ...") when it has no outcome, or is planned with no
/// behaviors.
StatusOr<PlanResult> PlanFromProto(const v1::PlanResponse& resp);

}  // namespace behact::gateway
