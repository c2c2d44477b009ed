#include "robot_bridge/bridge_service.h"

#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>

#include "services/common/log.h"
#include "services/wire/wire.h"

namespace behact::bridge {
namespace {

CallControl ControlOf(grpc::ServerContext* context) {
  CallControl c;
  const auto deadline = context->deadline();
  if (deadline != std::chrono::system_clock::time_point::max()) {
    c.deadline = std::chrono::steady_clock::now() + (deadline - std::chrono::system_clock::now());
  }
  c.cancelled = [context] { return context->IsCancelled(); };
  return c;
}

}  // namespace

grpc::Status RobotBridgeService::Observe(grpc::ServerContext* context, const v1::ObserveRequest* request,
                                         v1::ObserveResponse* response) {
  StatusOr<ObserveResult> r = executor_->Observe(request->min_stamp_ns(), ControlOf(context));
  if (!r.ok()) return wire::ToGrpc(r.status());
  wire::ToProto(r->observation, response->mutable_observation());
  *response->mutable_tool_pose() = wire::ToProto(r->tool_pose);
  return grpc::Status::OK;
}

grpc::Status RobotBridgeService::Execute(grpc::ServerContext* context, const v1::ExecuteRequest* request,
                                         v1::ExecuteResponse* response) {
  ExecuteCommand cmd;
  cmd.speed_scale = request->speed_scale();
  cmd.planner = request->planner();
  cmd.suction_on = request->suction_on();
  switch (request->target_case()) {
    case v1::ExecuteRequest::kAction:
      cmd.action = wire::FromProto(request->action());
      break;
    case v1::ExecuteRequest::kToolPose: {
      StatusOr<Eigen::Isometry3d> pose = wire::FromProto(request->tool_pose());
      if (!pose.ok()) return wire::ToGrpc(pose.status());
      cmd.tool_pose = *pose;
      break;
    }
    default:
      return wire::ToGrpc(InvalidArgumentError("ExecuteRequest needs an action or a tool_pose"));
  }
  StatusOr<ExecuteOutcome> r = executor_->Execute(cmd, ControlOf(context));
  if (!r.ok()) {
    log::Warn("bridge.execute_failed",
              {{"code", std::string(StatusCodeName(r.status().code()))}, {"message", r.status().message()}});
    return wire::ToGrpc(r.status());
  }
  *response->mutable_target_pose() = wire::ToProto(r->target_pose);
  *response->mutable_reached_pose() = wire::ToProto(r->reached_pose);
  response->set_position_error_m(r->position_error_m);
  response->set_orientation_error_rad(r->orientation_error_rad);
  response->set_suction_on(r->suction_on);
  response->set_holding(r->holding);
  response->set_waypoints(r->waypoints);
  v1::ExecuteTimings* t = response->mutable_timings();
  t->set_ik_ms(r->ik_ms);
  t->set_planning_ms(r->planning_ms);
  t->set_motion_ms(r->motion_ms);
  t->set_total_ms(r->total_ms);
  log::Info("bridge.execute", {{"planner", r->planner},
                               {"position_error_m", r->position_error_m},
                               {"holding", r->holding},
                               {"total_ms", r->total_ms}});
  return grpc::Status::OK;
}

grpc::Status RobotBridgeService::Stop(grpc::ServerContext*, const v1::StopRequest*, v1::StopResponse* response) {
  response->set_was_moving(executor_->Stop());
  return grpc::Status::OK;
}

grpc::Status RobotBridgeService::GetCellInfo(grpc::ServerContext*, const v1::GetCellInfoRequest*,
                                             v1::CellInfo* response) {
  const CellConfig& cell = executor_->cell();
  *response->mutable_grid() = wire::ToProto(cell.grid(), cell.rotation_resolution_deg);
  for (const std::string& n : executor_->model().joint_names()) response->add_joint_names(n);
  for (const CameraConfig& c : cell.cameras) response->add_camera_names(c.name);
  return grpc::Status::OK;
}

grpc::Status RobotBridgeService::GetStats(grpc::ServerContext*, const v1::GetStatsRequest*, v1::BridgeStats* response) {
  for (const dds::SampleDropCount& d : executor_->arm().SampleDrops()) {
    v1::SampleDrop* out = response->add_drops();
    out->set_topic(d.topic);
    out->set_reason(d.reason);
    out->set_count(d.count);
    out->set_last_detail(d.last_detail);
  }
  return grpc::Status::OK;
}

grpc::Status RobotBridgeService::StartRecording(grpc::ServerContext*, const v1::StartRecordingRequest* request,
                                                v1::StartRecordingResponse* response) {
  if (!recorder_) return wire::ToGrpc(FailedPreconditionError("this bridge has no recorder"));
  StatusOr<std::string> path = recorder_->Start(request->path());
  if (!path.ok()) {
    log::Warn("bridge.recording_refused", {{"path", request->path()}, {"error", path.status().message()}});
    return wire::ToGrpc(path.status());
  }
  response->set_path(*path);
  return grpc::Status::OK;
}

grpc::Status RobotBridgeService::StopRecording(grpc::ServerContext*, const v1::StopRecordingRequest* request,
                                               v1::StopRecordingResponse* response) {
  if (!recorder_) return wire::ToGrpc(FailedPreconditionError("this bridge has no recorder"));
  std::vector<RecordingAnnotation> annotations;
  for (const v1::RecordingAnnotation& a : request->annotations()) annotations.push_back({a.topic(), a.json()});
  StatusOr<RecordingSummary> r = recorder_->Stop(annotations);
  if (!r.ok()) return wire::ToGrpc(r.status());
  response->set_path(r->path);
  response->set_messages(r->messages);
  response->set_bytes(r->bytes);
  for (const RecordedChannel& c : r->channels) {
    v1::RecordedChannel* out = response->add_channels();
    out->set_topic(c.topic);
    out->set_type(c.type);
    out->set_messages(c.messages);
  }
  return grpc::Status::OK;
}

StatusOr<std::unique_ptr<grpc::Server>> StartBridgeServer(RobotBridgeService* service, const std::string& listen,
                                                          int* bound_port,
                                                          std::shared_ptr<grpc::ServerCredentials> credentials) {
  return wire::StartGrpcServer(service, listen, bound_port, v1::RobotBridge::service_full_name(),
                               std::move(credentials));
}

}  // namespace behact::bridge
