#pragma once
/// The SimControl gRPC service (proto/behact/v1/sim.proto) over a SimCore: scene reset,
/// variations, scene state, success checks and the scripted expert's keyframes.
/// Thread safety: handlers may run concurrently; SimCore serialises them.

#include <memory>
#include <string>

#include <grpcpp/grpcpp.h>

#include "behact/v1/sim.grpc.pb.h"
#include "sim/sim_core.h"

namespace behact::sim {

/// The proto form of a variation.
void ToProto(const TaskVariation& v, v1::Variation* out);
/// The scene state: objects, tool pose, suction, sim time.
void FillSceneState(const SimCore& core, v1::SceneState* out);

class SimControlService final : public v1::SimControl::Service {
 public:
  explicit SimControlService(SimCore* core) : core_(core) {}

  grpc::Status ResetScene(grpc::ServerContext*, const v1::ResetSceneRequest*, v1::ResetSceneResponse*) override;
  grpc::Status ListVariations(grpc::ServerContext*, const v1::ListVariationsRequest*,
                              v1::ListVariationsResponse*) override;
  grpc::Status GetSceneState(grpc::ServerContext*, const v1::GetSceneStateRequest*, v1::SceneState*) override;
  grpc::Status CheckSuccess(grpc::ServerContext*, const v1::CheckSuccessRequest*, v1::CheckSuccessResponse*) override;
  grpc::Status ExpertAction(grpc::ServerContext*, const v1::ExpertActionRequest*, v1::ExpertActionResponse*) override;

 private:
  SimCore* core_;  // not owned
};

/// Starts a server for `service` on `listen` ("HOST:PORT", port 0 = ephemeral) with health
/// checking on; `*port` receives the bound port. UNAVAILABLE when it cannot bind.
StatusOr<std::unique_ptr<grpc::Server>> StartSimServer(SimControlService* service, const std::string& listen, int* port,
                                                       std::shared_ptr<grpc::ServerCredentials> credentials = nullptr);

}  // namespace behact::sim
