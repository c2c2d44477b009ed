#pragma once
/// The gRPC Brain service (proto/behact/v1/brain.proto) over a Brain.
/// Deadlines: a call's deadline bounds planning (the LLM planner's HTTP calls included).
/// A command the library cannot express is an OK Plan answer with outcome
/// PLAN_OUTCOME_INFEASIBLE and its reason. Errors: INVALID_ARGUMENT for bad input.
/// Thread-safe (the Brain is).

#include <memory>
#include <string>

#include "behact/v1/brain.grpc.pb.h"
#include "services/brain/brain.h"

namespace grpc {
class Server;
class ServerCredentials;
}  // namespace grpc

namespace behact::brain {

class BrainService final : public v1::Brain::Service {
 public:
  /// `brain` must outlive the service.
  explicit BrainService(Brain* brain) : brain_(brain) {}

  grpc::Status Plan(grpc::ServerContext* ctx, const v1::PlanRequest* req, v1::PlanResponse* resp) override;
  grpc::Status ListBehaviors(grpc::ServerContext* ctx, const v1::ListBehaviorsRequest* req,
                             v1::ListBehaviorsResponse* resp) override;
  grpc::Status AddDocument(grpc::ServerContext* ctx, const v1::AddDocumentRequest* req,
                           v1::AddDocumentResponse* resp) override;
  grpc::Status ListDocuments(grpc::ServerContext* ctx, const v1::ListDocumentsRequest* req,
                             v1::ListDocumentsResponse* resp) override;
  grpc::Status RemoveDocument(grpc::ServerContext* ctx, const v1::RemoveDocumentRequest* req,
                              v1::RemoveDocumentResponse* resp) override;

 private:
  Brain* brain_;
};

/// Starts a server on `listen` ("HOST:PORT", port 0 = ephemeral) with health checking on;
/// `*port` receives the bound port. UNAVAILABLE when it cannot bind.
StatusOr<std::unique_ptr<grpc::Server>> StartBrainServer(
    BrainService* service, const std::string& listen, int* port,
    std::shared_ptr<grpc::ServerCredentials> credentials = nullptr);

/// Makes `server`'s grpc.health.v1 status, overall and for behact.v1.Brain, follow `brain`'s
/// database: NOT_SERVING while it does not answer (Brain::database_reachable), SERVING again
/// when it does. Before the server shuts down, call brain->SetDatabaseListener(nullptr).
void ReportDatabaseHealth(Brain* brain, grpc::Server* server);

/// Proto <-> Document: for "behavior" the command field carries the name and the text the
/// effect ("Restrictions: ..." after it, when present); for "object" command is the name and
/// behaviors the aliases; for "example" command and behaviors as they are.
Document FromProto(const v1::Document& d);
v1::Document ToProto(const Document& d);

}  // namespace behact::brain
