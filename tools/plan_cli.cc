#include "tools/plan_cli.h"

#include <cstdio>
#include <cstring>
#include <iostream>
#include <string>

#include <nlohmann/json.hpp>

#include "services/brain/brain.h"
#include "services/common/config.h"
#include "services/common/log.h"

namespace behact::tools {
namespace {

constexpr const char* kUsage =
    "usage: behact plan [options] \"<command>\"\n"
    "  --kb PATH        knowledge base (default configs/knowledge_base.json)\n"
    "  --db PATH        SQLite database (default: in-memory, nothing written)\n"
    "  --config PATH    brain configuration (default: built-in; e.g. configs/brain.json)\n"
    "  --planner NAME   embedded | llm (default: the configuration's)\n"
    "  --top-k N        retrieved context items (default 8)\n";

void PrintError(const std::string& code, const std::string& message) {
  nlohmann::json j = {{"error", {{"code", code}, {"message", message}}}};
  std::cout << j.dump() << std::endl;
}

}  // namespace

int PlanMain(int argc, char** argv) {
  BrainOptions options;
  PlanRequestIn request;
  std::string config_path;
  bool have_command = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&](std::string* out) {
      if (i + 1 >= argc) return false;
      *out = argv[++i];
      return true;
    };
    std::string v;
    if (a == "--help" || a == "-h") {
      std::fputs(kUsage, stdout);
      return 0;
    } else if (a == "--kb") {
      if (!value(&options.kb_path)) return PrintError("usage", "--kb needs a value"), 2;
    } else if (a == "--db") {
      if (!value(&options.db_path)) return PrintError("usage", "--db needs a value"), 2;
    } else if (a == "--config") {
      if (!value(&config_path)) return PrintError("usage", "--config needs a value"), 2;
    } else if (a == "--planner") {
      if (!value(&request.planner)) return PrintError("usage", "--planner needs a value"), 2;
    } else if (a == "--top-k") {
      if (!value(&v)) return PrintError("usage", "--top-k needs a value"), 2;
      char* end = nullptr;
      request.top_k = static_cast<int>(std::strtol(v.c_str(), &end, 10));
      if (!end || *end) return PrintError("usage", "--top-k needs an integer"), 2;
    } else if (a.rfind("--", 0) == 0 && a.size() > 2) {
      std::fprintf(stderr, "behact plan: unknown option '%s'\n%s", a.c_str(), kUsage);
      PrintError("usage", "unknown option '" + a + "'");
      return 2;
    } else if (have_command) {
      PrintError("usage", "give the command as one argument, in quotes");
      return 2;
    } else {
      request.command = a;
      have_command = true;
    }
  }
  if (!have_command) {
    std::fputs(kUsage, stderr);
    PrintError("usage", "no command given");
    return 2;
  }
  (void)log::Init("behact-plan", "warn");
  if (!config_path.empty()) {
    auto config = BrainConfig::LoadFile(ResolveProjectPath(config_path));
    if (!config.ok()) return PrintError(std::string(StatusCodeName(config.status().code())), config.status().message()), 1;
    options.config = *config;
  }
  auto brain = Brain::Create(options);
  if (!brain.ok()) {
    PrintError(std::string(StatusCodeName(brain.status().code())), brain.status().message());
    return 1;
  }
  auto result = (*brain)->Plan(request);
  if (!result.ok()) {
    const Status& s = result.status();
    const bool infeasible = s.code() == StatusCode::kFailedPrecondition && s.message().rfind("infeasible: ", 0) == 0;
    PrintError(infeasible ? "infeasible" : std::string(StatusCodeName(s.code())), s.message());
    return infeasible || s.code() == StatusCode::kInvalidArgument ? 3 : 1;
  }
  nlohmann::json context = nlohmann::json::array();
  for (const ContextItem& c : result->context) {
    context.push_back({{"id", c.id}, {"kind", c.kind}, {"score", c.score}, {"text", c.text}});
  }
  nlohmann::json out = {{"behaviors", result->behaviors}, {"planner", result->planner}, {"context", context},
                        {"latency_ms", result->latency_ms}, {"rationale", result->rationale}};
  if (!result->fallback_reason.empty()) out["fallback_reason"] = result->fallback_reason;
  std::cout << out.dump() << std::endl;
  return 0;
}

}  // namespace behact::tools
