#include "services/actor/actor_service.h"

#include <atomic>

#include <grpcpp/grpcpp.h>

#include "behact/v1/actor.grpc.pb.h"
#include "services/wire/wire.h"

namespace behact::actor {
namespace {

using Clock = std::chrono::steady_clock;

Clock::time_point SteadyDeadline(const grpc::CallbackServerContext* ctx) {
  const auto d = ctx->deadline();
  if (d >= std::chrono::system_clock::time_point::max() - std::chrono::hours(24 * 365)) return Clock::time_point::max();
  return Clock::now() + std::chrono::duration_cast<Clock::duration>(d - std::chrono::system_clock::now());
}

void FillResponse(const StatusOr<Prediction>& p, const RequestTiming& t, v1::PredictResponse* out) {
  out->set_queue_ms(t.queue_ms);
  out->set_compute_ms(t.compute_ms);
  out->set_batch_size(t.batch_size);
  if (!p.ok()) {
    *out->mutable_error() = wire::ToProtoError(p.status());
    return;
  }
  auto* a = out->mutable_action();
  *a->mutable_action() = wire::ToProto(p->action);
  a->set_translation_confidence(p->translation_confidence);
  a->set_rotation_confidence(p->rotation_confidence);
  a->set_suction_confidence(p->suction_confidence);
}

}  // namespace

class ActorServiceImpl final : public v1::Actor::CallbackService {
 public:
  ActorServiceImpl(Policy* policy, const BatcherOptions& o, std::string name)
      : policy_(policy),
        name_(std::move(name)),
        batcher_(
            o, [policy](const std::vector<PredictInput>& in, PredictTiming* t) { return policy->Predict(in, t); },
            &metrics_) {}

  grpc::ServerUnaryReactor* Predict(grpc::CallbackServerContext* ctx, const v1::PredictRequest* req,
                                    v1::PredictResponse* resp) override {
    auto* reactor = ctx->DefaultReactor();
    metrics_.RecordRequest();
    auto r = MakeRequest(ctx, *req);
    if (!r.ok()) {
      metrics_.RecordFailure(std::string(StatusCodeName(r.status().code())));
      reactor->Finish(wire::ToGrpc(r.status()));
      return reactor;
    }
    (*r)->done = [reactor, resp](const StatusOr<Prediction>& p, const RequestTiming& t) {
      if (!p.ok()) {
        reactor->Finish(wire::ToGrpc(p.status()));
        return;
      }
      FillResponse(p, t, resp);
      reactor->Finish(grpc::Status::OK);
    };
    Status s = batcher_.Submit(std::move(*r));
    if (!s.ok()) {
      metrics_.RecordFailure(std::string(StatusCodeName(s.code())));
      reactor->Finish(wire::ToGrpc(s));
    }
    return reactor;
  }

  grpc::ServerUnaryReactor* PredictBatch(grpc::CallbackServerContext* ctx, const v1::PredictBatchRequest* req,
                                         v1::PredictBatchResponse* resp) override {
    auto* reactor = ctx->DefaultReactor();
    const int n = req->requests_size();
    if (n == 0) {
      reactor->Finish(grpc::Status::OK);
      return reactor;
    }
    for (int i = 0; i < n; ++i) resp->add_responses();
    auto remaining = std::make_shared<std::atomic<int>>(n);
    auto finish_one = [reactor, remaining] {
      if (remaining->fetch_sub(1) == 1) reactor->Finish(grpc::Status::OK);
    };
    for (int i = 0; i < n; ++i) {
      metrics_.RecordRequest();
      v1::PredictResponse* item = resp->mutable_responses(i);
      auto r = MakeRequest(ctx, req->requests(i));
      if (!r.ok()) {
        metrics_.RecordFailure(std::string(StatusCodeName(r.status().code())));
        *item->mutable_error() = wire::ToProtoError(r.status());
        finish_one();
        continue;
      }
      (*r)->done = [item, finish_one](const StatusOr<Prediction>& p, const RequestTiming& t) {
        FillResponse(p, t, item);
        finish_one();
      };
      Status s = batcher_.Submit(std::move(*r));
      if (!s.ok()) {
        metrics_.RecordFailure(std::string(StatusCodeName(s.code())));
        *item->mutable_error() = wire::ToProtoError(s);
        finish_one();
      }
    }
    return reactor;
  }

  grpc::ServerUnaryReactor* GetModelInfo(grpc::CallbackServerContext* ctx, const v1::GetModelInfoRequest*,
                                         v1::ModelInfo* info) override {
    info->set_name(name_);
    info->set_preset(policy_->config().name);
    // Actions leave the actor on the cell grid.
    const CellConfig& cell = policy_->cell();
    *info->mutable_grid() = wire::ToProto(cell.grid(), cell.rotation_resolution_deg);
    info->set_text_encoder(policy_->text_encoder_name());
    info->set_parameters(policy_->parameter_count());
    info->set_training_steps(policy_->training_steps());
    auto* reactor = ctx->DefaultReactor();
    reactor->Finish(grpc::Status::OK);
    return reactor;
  }

  StatusOr<std::unique_ptr<BatchRequest>> MakeRequest(grpc::CallbackServerContext* ctx, const v1::PredictRequest& req) {
    if (!req.has_observation()) return InvalidArgumentError("missing observation");
    BEHACT_ASSIGN_OR_RETURN(Observation obs, wire::FromProto(req.observation()));
    if (req.instruction().empty()) return InvalidArgumentError("missing instruction");
    auto r = std::make_unique<BatchRequest>();
    r->observation = std::move(obs);
    r->instruction = req.instruction();
    r->deadline = SteadyDeadline(ctx);
    return r;
  }

  Policy* policy_;
  std::string name_;
  ActorMetrics metrics_;
  DynamicBatcher batcher_;
};

ActorService::ActorService(Policy* policy, const BatcherOptions& options, std::string model_name)
    : impl_(std::make_unique<ActorServiceImpl>(policy, options, std::move(model_name))) {}
ActorService::~ActorService() = default;
grpc::Service* ActorService::grpc_service() { return impl_.get(); }
ActorMetrics& ActorService::metrics() { return impl_->metrics_; }
DynamicBatcher& ActorService::batcher() { return impl_->batcher_; }
void ActorService::Shutdown(Clock::time_point drain_deadline) { impl_->batcher_.Shutdown(drain_deadline); }

}  // namespace behact::actor
