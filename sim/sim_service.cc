#include "sim/sim_service.h"

#include "services/dds/participant.h"
#include "services/wire/wire.h"

namespace behact::sim {

void ToProto(const TaskVariation& v, v1::Variation* out) {
  out->set_id(v.id);
  out->set_task_family(v.task_family);
  out->set_command(v.command);
  out->set_seen(v.seen);
  out->set_expressible(v.expressible);
  for (const auto& b : v.behaviors) out->add_behaviors(b);
}

void FillSceneState(const SimCore& core, v1::SceneState* out) {
  const World w = core.world();
  const ArmSnapshot s = core.Snapshot();
  out->set_variation_id(core.current_variation().id);
  out->set_seed(core.seed());
  for (const auto& o : w.objects()) {
    v1::ObjectState* st = out->add_objects();
    st->set_name(o.name);
    *st->mutable_pose() = wire::ToProto(o.T_world_object);
    *st->mutable_half_extents_m() = wire::ToProto(o.half_extents_m);
    st->set_held(o.held);
  }
  *out->mutable_tool_pose() = wire::ToProto(s.T_world_tool);
  out->set_suction_on(s.suction_on);
  out->set_sim_time_s(s.sim_time_s);
}

grpc::Status SimControlService::ResetScene(grpc::ServerContext*, const v1::ResetSceneRequest* req,
                                           v1::ResetSceneResponse* resp) {
  if (req->distractors() < 0 || req->distractors() > 8) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "distractors must be in 0..8");
  }
  auto v = core_->ResetScene(req->variation_id(), req->seed(), req->distractors());
  if (!v.ok()) return wire::ToGrpc(v.status());
  resp->set_stamp_ns(dds::NowNs());
  ToProto(*v, resp->mutable_variation());
  FillSceneState(*core_, resp->mutable_state());
  return grpc::Status::OK;
}

grpc::Status SimControlService::ListVariations(grpc::ServerContext*, const v1::ListVariationsRequest*,
                                               v1::ListVariationsResponse* resp) {
  for (const auto& v : core_->variations()) ToProto(v, resp->add_variations());
  return grpc::Status::OK;
}

grpc::Status SimControlService::GetSceneState(grpc::ServerContext*, const v1::GetSceneStateRequest*,
                                              v1::SceneState* resp) {
  FillSceneState(*core_, resp);
  return grpc::Status::OK;
}

grpc::Status SimControlService::CheckSuccess(grpc::ServerContext*, const v1::CheckSuccessRequest*,
                                             v1::CheckSuccessResponse* resp) {
  if (core_->current_variation().id.empty()) {
    return grpc::Status(grpc::StatusCode::FAILED_PRECONDITION, "no scene: call ResetScene first");
  }
  const SuccessResult r = core_->CheckSuccess();
  resp->set_success(r.success);
  resp->set_reason(r.reason);
  return grpc::Status::OK;
}

grpc::Status SimControlService::ExpertAction(grpc::ServerContext*, const v1::ExpertActionRequest* req,
                                             v1::ExpertActionResponse* resp) {
  auto k = core_->ExpertAction(req->behavior());
  if (!k.ok()) return wire::ToGrpc(k.status());
  *resp->mutable_tool_pose() = wire::ToProto(k->T_world_tool);
  resp->set_suction_on(k->suction_on);
  *resp->mutable_action() = wire::ToProto(k->action);
  return grpc::Status::OK;
}

StatusOr<std::unique_ptr<grpc::Server>> StartSimServer(SimControlService* service, const std::string& listen, int* port,
                                                       std::shared_ptr<grpc::ServerCredentials> credentials) {
  return wire::StartGrpcServer(service, listen, port, v1::SimControl::service_full_name(), std::move(credentials));
}

}  // namespace behact::sim
