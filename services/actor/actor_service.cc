#include "services/actor/actor_service.h"

#include <atomic>
#include <cmath>
#include <filesystem>
#include <mutex>
#include <thread>

#include <grpcpp/grpcpp.h>

#include "behact/v1/actor.grpc.pb.h"
#include "services/actor/checkpoint.h"
#include "services/common/log.h"
#include "services/common/path_list.h"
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

// What a batch runs on and GetModelInfo reports, replaced whole by a reload.
struct ServedModel {
  std::shared_ptr<Policy> policy;
  std::string name;
  std::string path;  // what an empty reload path reloads; empty for random weights
};

void FillInfo(const ServedModel& m, v1::ModelInfo* info) {
  info->set_name(m.name);
  info->set_preset(m.policy->config().name);
  // Actions leave the actor on the cell grid.
  const CellConfig& cell = m.policy->cell();
  *info->mutable_grid() = wire::ToProto(cell.grid(), cell.rotation_resolution_deg);
  info->set_text_encoder(m.policy->text_encoder_name());
  info->set_parameters(m.policy->parameter_count());
  info->set_training_steps(m.policy->training_steps());
}

}  // namespace

Status CheckCheckpointCell(const std::string& path_in, const CellConfig& cell) {
  std::string path = path_in;
  if (std::filesystem::is_directory(path)) path = (std::filesystem::path(path) / "model.pt").string();
  BEHACT_ASSIGN_OR_RETURN(CheckpointContents ck, ReadCheckpointFile(path));
  try {
    const auto differs = [](double a, double b) { return std::abs(a - b) > 1e-9; };
    for (const auto& [key, want] :
         {std::pair{"cell_bounds_min_m", &cell.bounds.min_m}, std::pair{"cell_bounds_max_m", &cell.bounds.max_m}}) {
      if (!ck.meta.contains(key)) continue;
      const auto v = ck.meta.at(key).get<std::vector<double>>();
      if (v.size() != 3 || differs(v[0], want->x()) || differs(v[1], want->y()) || differs(v[2], want->z())) {
        return InvalidArgumentError(path + ": trained for another cell: " + key + " " + ck.meta.at(key).dump() +
                                    ", the actor's cell has [" + std::to_string(want->x()) + "," +
                                    std::to_string(want->y()) + "," + std::to_string(want->z()) + "]");
      }
    }
    if (ck.meta.contains("rotation_resolution_deg")) {
      const double r = ck.meta.at("rotation_resolution_deg").get<double>();
      if (differs(r, cell.rotation_resolution_deg)) {
        return InvalidArgumentError(path + ": trained for another cell: rotation_resolution_deg " + std::to_string(r) +
                                    ", the actor's cell has " + std::to_string(cell.rotation_resolution_deg));
      }
    }
  } catch (const std::exception& e) {
    return DataLossError(path + ": bad cell metadata: " + e.what());
  }
  return Status::Ok();
}

class ActorServiceImpl final : public v1::Actor::CallbackService {
 public:
  ActorServiceImpl(std::shared_ptr<Policy> policy, const BatcherOptions& o, std::string name, std::string path)
      : model_(std::make_shared<const ServedModel>(ServedModel{std::move(policy), std::move(name), std::move(path)})),
        batcher_(
            o,
            [this](const std::vector<PredictInput>& in, PredictTiming* t) {
              // One model per batch: a reload during this call swaps the next batch's.
              const std::shared_ptr<const ServedModel> m = Current();
              return m->policy->Predict(in, t);
            },
            &metrics_) {}

  ~ActorServiceImpl() {
    std::thread t;
    {
      std::lock_guard<std::mutex> l(reload_thread_mu_);
      t = std::move(reload_thread_);
    }
    // Unlocked: the thread takes reload_thread_mu_ once more before it answers.
    if (t.joinable()) t.join();
  }

  std::shared_ptr<const ServedModel> Current() const {
    std::lock_guard<std::mutex> l(model_mu_);
    return model_;
  }

  Status Reload(const std::string& requested) {
    std::lock_guard<std::mutex> serial(load_mu_);
    const std::shared_ptr<const ServedModel> old = Current();
    const std::string path = requested.empty() ? old->path : requested;
    Status s = LoadAndSwap(path, *old);
    if (!s.ok()) {
      log::Warn("actor_reload_failed", {{"model", path}, {"error", s.ToString()}, {"serving", old->name}});
      return s;
    }
    const std::shared_ptr<const ServedModel> m = Current();
    log::Info("actor_reloaded", {{"model", m->name},
                                 {"preset", m->policy->config().name},
                                 {"params", m->policy->parameter_count()},
                                 {"training_steps", m->policy->training_steps()},
                                 {"previous", old->name}});
    return s;
  }

  Status LoadAndSwap(const std::string& path, const ServedModel& old) {
    if (path.empty()) return InvalidArgumentError("reload: no path given and the actor serves no checkpoint");
    const CellConfig& cell = old.policy->cell();
    auto paths = ResolveProjectPathList(path);
    if (!paths.ok()) return paths.status().WithContext("reload");
    std::shared_ptr<Policy> loaded;
    try {
      for (const std::string& p : *paths) BEHACT_RETURN_IF_ERROR(CheckCheckpointCell(p, cell));
      auto p = Policy::LoadEnsemble(*paths, cell);
      if (!p.ok()) return p.status();
      loaded = std::move(*p);
    } catch (const std::exception& e) {
      return InternalError("reload " + path + ": " + e.what());
    }
    loaded->set_translation_decode(old.policy->translation_decode());
    auto next = std::make_shared<const ServedModel>(ServedModel{std::move(loaded), path, path});
    std::lock_guard<std::mutex> l(model_mu_);
    model_ = std::move(next);
    return Status::Ok();
  }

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
    FillInfo(*Current(), info);
    auto* reactor = ctx->DefaultReactor();
    reactor->Finish(grpc::Status::OK);
    return reactor;
  }

  grpc::ServerUnaryReactor* ReloadModel(grpc::CallbackServerContext* ctx, const v1::ReloadModelRequest* req,
                                        v1::ModelInfo* info) override {
    auto* reactor = ctx->DefaultReactor();
    std::lock_guard<std::mutex> l(reload_thread_mu_);
    if (reload_running_) {
      reactor->Finish(grpc::Status(grpc::StatusCode::ABORTED, "another reload is running; retry when it answers"));
      return reactor;
    }
    // The previous reload's thread has answered already; joining it only collects it.
    if (reload_thread_.joinable()) reload_thread_.join();
    reload_running_ = true;
    // The load takes seconds: off the handler, on a thread of its own.
    reload_thread_ = std::thread([this, reactor, info, path = req->path()] {
      const Status s = Reload(path);
      if (s.ok()) FillInfo(*Current(), info);
      {
        std::lock_guard<std::mutex> done(reload_thread_mu_);
        reload_running_ = false;
      }
      reactor->Finish(wire::ToGrpc(s));
    });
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

  mutable std::mutex model_mu_;
  std::shared_ptr<const ServedModel> model_;  // guarded by model_mu_; never null
  std::mutex load_mu_;                        // one Reload at a time
  std::mutex reload_thread_mu_;
  std::thread reload_thread_;    // guarded by reload_thread_mu_: the ReloadModel RPC's load
  bool reload_running_ = false;  // guarded by reload_thread_mu_
  ActorMetrics metrics_;
  // Last: its workers call Current() and stop before the members above are destroyed.
  DynamicBatcher batcher_;
};

ActorService::ActorService(std::shared_ptr<Policy> policy, const BatcherOptions& options, std::string model_name,
                           std::string model_path)
    : impl_(std::make_unique<ActorServiceImpl>(std::move(policy), options, std::move(model_name),
                                               std::move(model_path))) {}
ActorService::~ActorService() = default;
grpc::Service* ActorService::grpc_service() { return impl_.get(); }
ActorMetrics& ActorService::metrics() { return impl_->metrics_; }
DynamicBatcher& ActorService::batcher() { return impl_->batcher_; }
void ActorService::Shutdown(Clock::time_point drain_deadline) { impl_->batcher_.Shutdown(drain_deadline); }
Status ActorService::Reload(const std::string& path) { return impl_->Reload(path); }
std::string ActorService::model_name() const { return impl_->Current()->name; }
std::shared_ptr<Policy> ActorService::policy() const { return impl_->Current()->policy; }

}  // namespace behact::actor
