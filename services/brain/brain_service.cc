#include "services/brain/brain_service.h"

#include <chrono>
#include <cstring>

#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>

#include "services/common/log.h"
#include "services/wire/wire.h"

namespace behact::brain {

namespace {
constexpr const char* kRestrictions = " Restrictions: ";

std::chrono::steady_clock::time_point DeadlineOf(const grpc::ServerContext* ctx) {
  const auto d = ctx->deadline();
  if (d >= std::chrono::system_clock::time_point::max() - std::chrono::hours(24 * 365)) {
    return std::chrono::steady_clock::time_point::max();
  }
  return std::chrono::steady_clock::now() + (d - std::chrono::system_clock::now());
}
}  // namespace

Document FromProto(const v1::Document& p) {
  Document d;
  d.id = p.id();
  d.kind = p.kind();
  d.text = p.text();
  if (d.kind == "behavior") {
    d.name = p.command();
    const size_t r = d.text.find(kRestrictions);
    if (r != std::string::npos) {
      d.restrictions = d.text.substr(r + std::strlen(kRestrictions));
      d.text.resize(r);
    }
  } else if (d.kind == "object") {
    d.name = p.command();
    d.aliases.assign(p.behaviors().begin(), p.behaviors().end());
  } else {
    d.command = p.command();
    d.behaviors.assign(p.behaviors().begin(), p.behaviors().end());
  }
  return d;
}

v1::Document ToProto(const Document& d) {
  v1::Document p;
  p.set_id(d.id);
  p.set_kind(d.kind);
  if (d.kind == "behavior") {
    p.set_command(d.name);
    p.set_text(d.restrictions.empty() ? d.text : d.text + kRestrictions + d.restrictions);
  } else if (d.kind == "object") {
    p.set_command(d.name);
    p.set_text(d.text);
    for (const std::string& a : d.aliases) p.add_behaviors(a);
  } else {
    p.set_text(d.text);
    p.set_command(d.command);
    for (const std::string& b : d.behaviors) p.add_behaviors(b);
  }
  return p;
}

grpc::Status BrainService::Plan(grpc::ServerContext* ctx, const v1::PlanRequest* req, v1::PlanResponse* resp) {
  PlanRequestIn in;
  in.command = req->command();
  in.top_k = req->top_k();
  in.planner = req->planner();
  in.deadline = DeadlineOf(ctx);
  StatusOr<PlanResult> r = brain_->Plan(in);
  if (!r.ok()) {
    log::Info("brain.plan_refused",
              {{"code", std::string(StatusCodeName(r.status().code()))}, {"message", r.status().message()}});
    return wire::ToGrpc(r.status());
  }
  const bool infeasible = r->outcome == PlanOutcome::kInfeasible;
  resp->set_outcome(infeasible ? v1::PLAN_OUTCOME_INFEASIBLE : v1::PLAN_OUTCOME_PLANNED);
  resp->set_infeasible_reason(r->infeasible_reason);
  for (const std::string& b : r->behaviors) resp->add_behaviors(b);
  resp->set_planner(r->planner);
  for (const ContextItem& c : r->context) {
    v1::ContextItem* item = resp->add_context();
    item->set_id(c.id);
    item->set_kind(c.kind);
    item->set_text(c.text);
    item->set_score(c.score);
  }
  resp->set_latency_ms(r->latency_ms);
  resp->set_fallback_reason(r->fallback_reason);
  resp->set_confidence(r->confidence);
  for (const std::string& c : r->candidates) resp->add_candidates(c);
  for (const std::string& w : r->not_understood) resp->add_not_understood(w);
  resp->set_rationale(r->rationale);
  if (infeasible) {
    log::Info("brain.plan_infeasible", {{"planner", r->planner},
                                        {"reason", r->infeasible_reason},
                                        {"candidates", static_cast<int>(r->candidates.size())}});
  } else {
    log::Info("brain.plan", {{"planner", r->planner},
                             {"behaviors", static_cast<int>(r->behaviors.size())},
                             {"confidence", r->confidence},
                             {"latency_ms", r->latency_ms}});
  }
  return grpc::Status::OK;
}

grpc::Status BrainService::ListBehaviors(grpc::ServerContext*, const v1::ListBehaviorsRequest*,
                                         v1::ListBehaviorsResponse* resp) {
  for (const Document& d : brain_->ListBehaviors()) {
    v1::Behavior* b = resp->add_behaviors();
    b->set_name(d.name);
    b->set_effect(d.text);
    b->set_restrictions(d.restrictions);
  }
  return grpc::Status::OK;
}

grpc::Status BrainService::AddDocument(grpc::ServerContext*, const v1::AddDocumentRequest* req,
                                       v1::AddDocumentResponse* resp) {
  if (!req->has_document()) return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "document is required");
  StatusOr<std::string> id = brain_->AddDocument(FromProto(req->document()));
  if (!id.ok()) return wire::ToGrpc(id.status());
  resp->set_id(*id);
  return grpc::Status::OK;
}

grpc::Status BrainService::ListDocuments(grpc::ServerContext*, const v1::ListDocumentsRequest* req,
                                         v1::ListDocumentsResponse* resp) {
  if (!req->kind().empty() && !IsKnownKind(req->kind())) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "unknown kind '" + req->kind() + "'");
  }
  for (const Document& d : brain_->ListDocuments(req->kind())) *resp->add_documents() = ToProto(d);
  return grpc::Status::OK;
}

grpc::Status BrainService::RemoveDocument(grpc::ServerContext*, const v1::RemoveDocumentRequest* req,
                                          v1::RemoveDocumentResponse*) {
  if (req->id().empty()) return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "id is required");
  return wire::ToGrpc(brain_->RemoveDocument(req->id()));
}

StatusOr<std::unique_ptr<grpc::Server>> StartBrainServer(BrainService* service, const std::string& listen, int* port,
                                                         std::shared_ptr<grpc::ServerCredentials> credentials) {
  return wire::StartGrpcServer(service, listen, port, v1::Brain::service_full_name(), std::move(credentials));
}

void ReportDatabaseHealth(Brain* brain, grpc::Server* server) {
  grpc::HealthCheckServiceInterface* health = server->GetHealthCheckService();
  if (health == nullptr) return;
  brain->SetDatabaseListener([health](bool reachable) {
    health->SetServingStatus(reachable);
    health->SetServingStatus(v1::Brain::service_full_name(), reachable);
  });
}

}  // namespace behact::brain
