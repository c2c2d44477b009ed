#include "tools/reload_cli.h"

#include <chrono>
#include <cstdio>
#include <string>

#include <grpcpp/grpcpp.h>

#include "behact/v1/actor.grpc.pb.h"
#include "services/common/cli.h"
#include "services/common/grpc_security.h"

namespace behact::tools {

int ReloadActorMain(int argc, char** argv) {
  std::string actor, model;
  int timeout_ms = 120000;
  CLI::App app(
      "Loads a checkpoint into a running behact-actor and swaps it in between batches; on failure the actor keeps "
      "its model.",
      "behact reload-actor");
  app.add_option("--actor", actor, "the actor's gRPC address")->type_name("HOST:PORT")->required();
  app.add_option("--model", model,
                 "checkpoint, run directory or PATH,PATH,... (an ensemble), as the actor's --model; empty: reload "
                 "the path it serves")
      ->type_name("PATH")
      ->required();
  cli::AddPositive(app, "--timeout-ms", &timeout_ms, "how long the load may take, ms");
  grpc_security::Options security;
  grpc_security::AddClientFlags(app, &security);
  if (auto code = cli::Parse(app, argc, argv)) return *code;
  auto credentials = grpc_security::Credentials::Load(security);
  if (!credentials.ok()) return cli::BadFlag(app.get_name(), credentials.status().message());

  auto stub = v1::Actor::NewStub(credentials->Channel(actor));
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(timeout_ms));
  v1::ReloadModelRequest req;
  req.set_path(model);
  v1::ModelInfo info;
  const grpc::Status s = stub->ReloadModel(&ctx, req, &info);
  if (!s.ok()) {
    std::fprintf(stderr, "behact reload-actor: %s: %s\n", actor.c_str(), s.error_message().c_str());
    return 1;
  }
  std::printf("reloaded name=%s preset=%s text_encoder=%s parameters=%lld training_steps=%lld\n", info.name().c_str(),
              info.preset().c_str(), info.text_encoder().c_str(), static_cast<long long>(info.parameters()),
              static_cast<long long>(info.training_steps()));
  return 0;
}

}  // namespace behact::tools
