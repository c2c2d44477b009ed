#pragma once
/// The gRPC face of the bridge: behact.v1.RobotBridge (Observe, Execute, Stop,
/// GetCellInfo) over an ArmExecutor. Handlers convert protos with services/wire, map
/// Status to grpc::Status one to one, and pass the call's deadline and cancellation
/// down. Synchronous-API handlers: Execute holds its handler thread for the motion, so
/// Stop and Observe are served by other threads meanwhile.

#include <memory>
#include <string>

#include "behact/v1/robot_bridge.grpc.pb.h"
#include "robot_bridge/arm_executor.h"

namespace grpc {
class Server;
}

namespace behact::bridge {

class RobotBridgeService final : public v1::RobotBridge::Service {
 public:
  /// `executor` must outlive the service.
  explicit RobotBridgeService(ArmExecutor* executor) : executor_(executor) {}

  grpc::Status Observe(grpc::ServerContext* context, const v1::ObserveRequest* request,
                       v1::ObserveResponse* response) override;
  grpc::Status Execute(grpc::ServerContext* context, const v1::ExecuteRequest* request,
                       v1::ExecuteResponse* response) override;
  grpc::Status Stop(grpc::ServerContext* context, const v1::StopRequest* request, v1::StopResponse* response) override;
  grpc::Status GetCellInfo(grpc::ServerContext* context, const v1::GetCellInfoRequest* request,
                           v1::CellInfo* response) override;

 private:
  ArmExecutor* executor_;
};

/// Starts a server for `service` on `listen` ("host:port", port 0 = ephemeral) with
/// grpc.health.v1 health checking on. `*bound_port` receives the port. UNAVAILABLE when
/// the address cannot be bound.
StatusOr<std::unique_ptr<grpc::Server>> StartBridgeServer(RobotBridgeService* service, const std::string& listen,
                                                          int* bound_port);

}  // namespace behact::bridge
