// behact-brain: the Brain gRPC service (plan commands into library behaviors).
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <string>

#include <grpcpp/grpcpp.h>

#include "services/brain/brain.h"
#include "services/brain/brain_service.h"
#include "services/common/process.h"
#include "services/common/config.h"
#include "services/common/log.h"

namespace {

constexpr const char* kUsage =
    "usage: behact-brain [--listen HOST:PORT] [--kb PATH] [--db PATH] [--config PATH]\n"
    "                    [--cell PATH] [--log-level debug|info|warn|error]\n"
    "  --listen     gRPC address (default 127.0.0.1:50051; port 0 = ephemeral)\n"
    "  --kb         knowledge base (default configs/knowledge_base.json)\n"
    "  --db         SQLite database, persists admin changes (default: in-memory)\n"
    "  --config     brain configuration (default: built-in defaults; see configs/brain.json)\n"
    "  --cell       accepted for uniformity with the other services (unused)\n"
    "Environment: BEHACT_LLM_BASE_URL (+ BEHACT_LLM_MODEL, key in BEHACT_LLM_API_KEY) selects the\n"
    "LLM planner on that OpenAI-compatible endpoint, overriding --config.\n";

int BadFlag(const std::string& msg) {
  std::fprintf(stderr, "behact-brain: %s\n", msg.c_str());
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  using namespace behact;
  std::string listen = "127.0.0.1:50051", log_level = "info", config_path;
  brain::BrainOptions options;
  for (int i = 1; i < argc; ++i) {
    const std::string flag = argv[i];
    if (flag == "--help" || flag == "-h") {
      std::fputs(kUsage, stdout);
      return 0;
    }
    std::string* target = nullptr;
    std::string ignored;
    if (flag == "--listen") target = &listen;
    else if (flag == "--kb") target = &options.kb_path;
    else if (flag == "--db") target = &options.db_path;
    else if (flag == "--config") target = &config_path;
    else if (flag == "--log-level") target = &log_level;
    else if (flag == "--cell") target = &ignored;
    else return BadFlag("unknown flag '" + flag + "' (see --help)");
    if (i + 1 >= argc) return BadFlag(flag + " needs a value");
    *target = argv[++i];
  }
  if (listen.find(':') == std::string::npos) return BadFlag("--listen expects HOST:PORT, got '" + listen + "'");
  if (Status s = log::Init("behact-brain", log_level); !s.ok()) return BadFlag(s.message());
  if (!config_path.empty()) {
    auto config = brain::BrainConfig::LoadFile(ResolveProjectPath(config_path));
    if (!config.ok()) return BadFlag(config.status().ToString());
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
  auto server = brain::StartBrainServer(&service, listen, &port);
  if (!server.ok()) {
    std::fprintf(stderr, "behact-brain: %s\n", server.status().ToString().c_str());
    return 1;
  }
  log::Info("brain.serving", {{"port", port}, {"planner", (*b)->config().planner},
                              {"db", options.db_path.empty() ? std::string(":memory:") : options.db_path}});
  process::AnnounceListening("127.0.0.1", port);

  const int sig = process::WaitForShutdownSignal();
  log::Info("brain.shutdown", {{"signal", sig}});
  (*server)->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(5));
  (*server)->Wait();
  return 0;
}
