#pragma once
/// Conversions between BehAct's value types and their protobuf messages, and between
/// Status and grpc::Status. Every service speaks through these, so a frame or an action
/// means the same on both sides of a call.

#include <memory>
#include <string>
#include <string_view>

#include <grpcpp/support/status.h>

#include "behact/v1/types.pb.h"
#include "services/common/cell_config.h"
#include "services/common/status.h"
#include "services/common/types.h"

namespace grpc {
class Server;
class ServerCredentials;
class Service;
}  // namespace grpc

namespace behact::wire {

v1::Vector3 ToProto(const Eigen::Vector3d& v);
Eigen::Vector3d FromProto(const v1::Vector3& v);
v1::Quaternion ToProto(const Eigen::Quaterniond& q);
Eigen::Quaterniond FromProto(const v1::Quaternion& q);
v1::Pose ToProto(const Eigen::Isometry3d& T);
/// INVALID_ARGUMENT for non-finite values or a quaternion far from unit length.
StatusOr<Eigen::Isometry3d> FromProto(const v1::Pose& p);

v1::Action ToProto(const Action& a);
Action FromProto(const v1::Action& a);
v1::GridSpec ToProto(const VoxelGrid& grid, double rotation_resolution_deg);

void ToProto(const RgbdFrame& frame, v1::RgbdFrame* out);
/// Checks sizes: rgb must be width*height*3 bytes and depth width*height floats.
StatusOr<RgbdFrame> FromProto(const v1::RgbdFrame& frame);
void ToProto(const Observation& obs, v1::Observation* out);
StatusOr<Observation> FromProto(const v1::Observation& obs);

grpc::Status ToGrpc(const Status& s);
Status FromGrpc(const grpc::Status& s);

v1::Error ToProtoError(const Status& s);

/// Starts a gRPC server for `service` on `listen` ("HOST:PORT", port 0 = ephemeral)
/// with grpc.health.v1 health checking, reporting SERVING overall and for `service_name` when
/// given. Writes the bound port to `*port`; UNAVAILABLE when it cannot listen. `service` must
/// outlive the server. `credentials` (services/common/grpc_security.h) default to insecure.
StatusOr<std::unique_ptr<grpc::Server>> StartGrpcServer(grpc::Service* service, const std::string& listen, int* port,
                                                        std::string_view service_name = {},
                                                        std::shared_ptr<grpc::ServerCredentials> credentials = nullptr);

}  // namespace behact::wire
