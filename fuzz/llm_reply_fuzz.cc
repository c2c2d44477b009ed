// Fuzzes the parser of a language model's answer, ParsePlanAnswer
// (services/brain/llm_planner.h), and the check of the plan it yields against the shipped
// library, ValidatePlan: the model's text is outside input (the server, or a prompt injected
// through the command, chooses it).

#include <cstdint>
#include <string>
#include <vector>

#include "services/brain/knowledge_base.h"
#include "services/brain/llm_planner.h"
#include "services/brain/planner.h"
#include "services/common/config.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const behact::brain::KnowledgeBase kb = [] {
    auto loaded = behact::brain::KnowledgeBase::LoadFile(behact::ResolveProjectPath("configs/knowledge_base.json"));
    if (!loaded.ok()) __builtin_trap();
    return *std::move(loaded);
  }();
  const std::string content(reinterpret_cast<const char*>(data), size);
  std::vector<std::string> behaviors;
  std::string error;
  if (behact::brain::ParsePlanAnswer(content, &behaviors, &error)) {
    (void)behact::brain::ValidatePlan(kb, behaviors);
  } else if (error.empty()) {
    __builtin_trap();  // a refusal always says why, since it is sent back to the model
  }
  return 0;
}
