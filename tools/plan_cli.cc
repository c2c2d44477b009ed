#include "tools/plan_cli.h"

#include <iostream>
#include <string>

#include <nlohmann/json.hpp>

#include "services/brain/brain.h"
#include "services/common/cli.h"
#include "services/common/config.h"
#include "services/common/log.h"

namespace behact::tools {

using brain::Brain;
using brain::BrainConfig;
using brain::BrainOptions;
using brain::ContextItem;
using brain::PlanRequestIn;
namespace {

void PrintError(const std::string& code, const std::string& message) {
  nlohmann::json j = {{"error", {{"code", code}, {"message", message}}}};
  std::cout << DumpJson(j) << std::endl;
}

}  // namespace

int PlanMain(int argc, char** argv) {
  BrainOptions options;
  PlanRequestIn request;
  std::string config_path;
  CLI::App app(
      "Plans a command into behaviors with the default brain and prints one JSON object: the behaviors, "
      "or {\"error\": {\"code\", \"message\"}}. Exit 0, 3 when the command is infeasible or invalid, 2 "
      "for bad flags.",
      "behact plan");
  CLI::Option* command = app.add_option("command", request.command, "the command, as one argument in quotes");
  app.add_option("--kb", options.kb_path, "knowledge base")->type_name("PATH")->capture_default_str();
  app.add_option("--db", options.db_path, "SQLite database (default: in-memory, nothing written)")->type_name("PATH");
  app.add_option("--config", config_path, "brain configuration (default: built-in; e.g. configs/brain.json)")
      ->type_name("PATH");
  app.add_option("--planner", request.planner, "embedded | llm (default: the configuration's)")->type_name("NAME");
  app.add_option("--top-k", request.top_k, "retrieved context items (default: the configuration's)")->type_name("N");
  std::string error;
  if (auto code = cli::Parse(app, argc, argv, &error)) {
    if (*code != 0) PrintError("usage", error);
    return *code;
  }
  if (command->count() == 0) {
    PrintError("usage", "no command given");
    return cli::BadFlag("behact plan", "no command given");
  }
  (void)log::Init("behact-plan", "warn");
  if (!config_path.empty()) {
    auto config = BrainConfig::LoadFile(ResolveProjectPath(config_path));
    if (!config.ok())
      return PrintError(std::string(StatusCodeName(config.status().code())), config.status().message()), 1;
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
    PrintError(std::string(StatusCodeName(s.code())), s.message());
    return s.code() == StatusCode::kInvalidArgument ? 3 : 1;
  }
  if (result->outcome == brain::PlanOutcome::kInfeasible) {
    PrintError("infeasible", "infeasible: " + result->infeasible_reason);
    return 3;
  }
  nlohmann::json context = nlohmann::json::array();
  for (const ContextItem& c : result->context) {
    context.push_back({{"id", c.id}, {"kind", c.kind}, {"score", c.score}, {"text", c.text}});
  }
  nlohmann::json out = {{"behaviors", result->behaviors},
                        {"planner", result->planner},
                        {"context", context},
                        {"latency_ms", result->latency_ms},
                        {"rationale", result->rationale}};
  if (!result->fallback_reason.empty()) out["fallback_reason"] = result->fallback_reason;
  std::cout << DumpJson(out) << std::endl;
  return 0;
}

}  // namespace behact::tools
