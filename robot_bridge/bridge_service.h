#pragma once
/// The gRPC face of the bridge: behact.v1.RobotBridge (Observe, Execute, Stop,
/// GetCellInfo, GetStats, StartRecording, StopRecording) over an ArmExecutor and a Recorder. Handlers convert protos
/// with services/wire, map Status to grpc::Status one to one, and pass the call's deadline and cancellation down.
/// Synchronous-API handlers: Execute holds its handler thread for the motion, so Stop and Observe are served by other
/// threads meanwhile.

#include <memory>
#include <string>

#include "behact/v1/robot_bridge.grpc.pb.h"
#include "robot_bridge/arm_executor.h"
#include "robot_bridge/recorder.h"

namespace grpc {
class Server;
class ServerCredentials;
}  // namespace grpc

namespace behact::bridge {

class RobotBridgeService final : public v1::RobotBridge::Service {
 public:
  /// `executor` (and `recorder`, when given) must outlive the service. Without a recorder,
  /// StartRecording and StopRecording answer FAILED_PRECONDITION.
  explicit RobotBridgeService(ArmExecutor* executor, Recorder* recorder = nullptr)
      : executor_(executor), recorder_(recorder) {}

  grpc::Status Observe(grpc::ServerContext* context, const v1::ObserveRequest* request,
                       v1::ObserveResponse* response) override;
  grpc::Status Execute(grpc::ServerContext* context, const v1::ExecuteRequest* request,
                       v1::ExecuteResponse* response) override;
  grpc::Status Stop(grpc::ServerContext* context, const v1::StopRequest* request, v1::StopResponse* response) override;
  grpc::Status GetCellInfo(grpc::ServerContext* context, const v1::GetCellInfoRequest* request,
                           v1::CellInfo* response) override;
  grpc::Status GetStats(grpc::ServerContext* context, const v1::GetStatsRequest* request,
                        v1::BridgeStats* response) override;
  grpc::Status StartRecording(grpc::ServerContext* context, const v1::StartRecordingRequest* request,
                              v1::StartRecordingResponse* response) override;
  grpc::Status StopRecording(grpc::ServerContext* context, const v1::StopRecordingRequest* request,
                             v1::StopRecordingResponse* response) override;

 private:
  ArmExecutor* executor_;
  Recorder* recorder_;
};

/// Starts a server for `service` on `listen` ("host:port", port 0 = ephemeral) with
/// grpc.health.v1 health checking on. `*bound_port` receives the port. UNAVAILABLE when
/// the address cannot be bound.
StatusOr<std::unique_ptr<grpc::Server>> StartBridgeServer(
    RobotBridgeService* service, const std::string& listen, int* bound_port,
    std::shared_ptr<grpc::ServerCredentials> credentials = nullptr);

}  // namespace behact::bridge
