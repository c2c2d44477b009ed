// behact-brain: the Brain gRPC service (plan commands into library behaviors).
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <string>

#include <grpcpp/grpcpp.h>

#include "services/brain/brain.h"
#include "services/brain/brain_service.h"
#include "services/common/cli.h"
#include "services/common/config.h"
#include "services/common/grpc_security.h"
#include "services/common/log.h"
#include "services/common/postgres.h"
#include "services/common/process.h"

int main(int argc, char** argv) {
  using namespace behact;
  std::string listen = "127.0.0.1:50051", log_level = "info", config_path, unused_cell;
  brain::BrainOptions options;

  CLI::App app("Serves the Brain over gRPC: plans commands into library behaviors.", "behact-brain");
  cli::AddListen(app, &listen, "gRPC");
  grpc_security::Options grpc_options;
  grpc_security::AddServerFlags(app, &grpc_options);
  app.add_option("--kb", options.kb_path, "knowledge base")->type_name("PATH")->capture_default_str();
  auto* db_option =
      app.add_option("--db", options.db_path, "SQLite database, persists admin changes (default: in-memory)")
          ->type_name("PATH");
  auto* db_url_option = app.add_option("--db-url", options.db_url,
                                       "PostgreSQL database instead of --db, shared by every brain given it "
                                       "(postgresql://USER@HOST:PORT/DB)")
                            ->type_name("URL")
                            ->envname("BEHACT_DB_URL");
  app.add_option("--kb-refresh-ms", options.kb_refresh_ms,
                 "how often to check the database (--db-url, --db) for other brains' changes; 0: never")
      ->type_name("MS")
      ->check(cli::NonNegative())
      ->capture_default_str();
  app.add_option("--config", config_path, "brain configuration (default: built-in defaults; see configs/brain.json)")
      ->type_name("PATH");
  cli::AddCell(app, &unused_cell, "accepted for uniformity with the other services (unused)");
  cli::AddLogLevel(app, &log_level);
  app.footer(
      "Environment: BEHACT_LLM_BASE_URL (+ BEHACT_LLM_MODEL, key in BEHACT_LLM_API_KEY) selects the LLM planner on "
      "that OpenAI-compatible endpoint, overriding --config. BEHACT_DB_URL: --db-url.");
  if (auto code = cli::Parse(app, argc, argv)) return *code;
  auto grpc_credentials = grpc_security::ServerCredentialsFor(grpc_options, listen);
  if (!grpc_credentials.ok()) return cli::BadFlag("behact-brain", grpc_credentials.status().message());
  const auto bad_flag = [](const std::string& message) { return cli::BadFlag("behact-brain", message); };
  if (db_option->count() > 0 && db_url_option->count() > 0) {
    return bad_flag("--db and --db-url (or BEHACT_DB_URL) exclude each other");
  }
  if (db_url_option->count() > 0 && !pg::IsPostgresUrl(options.db_url)) {
    return bad_flag("--db-url: expected a URL starting with postgresql:// or postgres://");
  }
  if (Status s = log::Init("behact-brain", log_level); !s.ok()) return bad_flag(s.message());
  if (!config_path.empty()) {
    auto config = brain::BrainConfig::LoadFile(ResolveProjectPath(config_path));
    if (!config.ok()) return bad_flag(config.status().ToString());
    options.config = *config;
  }
  // Containers point the LLM planner at an endpoint through the environment
  // (docker/.env.example): BEHACT_LLM_BASE_URL, BEHACT_LLM_MODEL, key in BEHACT_LLM_API_KEY.
  if (const char* url = std::getenv("BEHACT_LLM_BASE_URL"); url && *url) {
    brain::LlmPlannerOptions llm = options.config.llm.value_or(brain::LlmPlannerOptions{});
    llm.endpoint.base_url = url;
    if (const char* model = std::getenv("BEHACT_LLM_MODEL"); model && *model) llm.endpoint.model = model;
    llm.endpoint.api_key_env = "BEHACT_LLM_API_KEY";
    options.config.llm = llm;
    options.config.planner = "llm";
  }

  // Signals are taken by sigwait below; block them before any thread starts.
  process::BlockShutdownSignals();

  auto b = brain::Brain::Create(options);
  if (!b.ok()) {
    std::fprintf(stderr, "behact-brain: %s\n", b.status().ToString().c_str());
    return 1;
  }
  brain::BrainService service(b->get());
  int port = 0;
  auto server = brain::StartBrainServer(&service, listen, &port, *grpc_credentials);
  if (!server.ok()) {
    std::fprintf(stderr, "behact-brain: %s\n", server.status().ToString().c_str());
    return 1;
  }
  brain::ReportDatabaseHealth(b->get(), server->get());
  log::Info("brain.serving", {{"port", port}, {"planner", (*b)->config().planner}, {"db", (*b)->database_name()}});
  process::AnnounceListening("127.0.0.1", port);

  const int sig = process::WaitForShutdownSignal();
  log::Info("brain.shutdown", {{"signal", sig}});
  (*b)->SetDatabaseListener(nullptr);
  (*server)->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(5));
  (*server)->Wait();
  return 0;
}
