// Fuzzes what the brain does with a user's command text (from POST /v1/commands or
// /v1/plan): ValidateCommand (services/brain/brain.h), then, for a command it accepts, the
// embedded planner over the shipped knowledge base (clause splitting, analysis, template
// matching, "did you mean" candidates).

#include <cstdint>
#include <string>

#include "services/brain/brain.h"
#include "services/brain/embedded_planner.h"
#include "services/common/config.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const behact::brain::KnowledgeBase kb = [] {
    auto loaded = behact::brain::KnowledgeBase::LoadFile(behact::ResolveProjectPath("configs/knowledge_base.json"));
    if (!loaded.ok()) __builtin_trap();
    return *std::move(loaded);
  }();
  static const behact::brain::EmbeddedPlanner planner(kb);
  behact::brain::PlanInput input;
  input.command.assign(reinterpret_cast<const char*>(data), size);
  if (!behact::brain::ValidateCommand(input.command).ok()) return 0;
  auto plan = planner.Plan(input);
  if (plan.ok() && plan->outcome == behact::brain::PlanOutcome::kPlanned) {
    if (plan->behaviors.empty() || plan->behaviors.size() > 10) __builtin_trap();
    for (const std::string& b : plan->behaviors) {
      if (!kb.HasBehavior(b)) __builtin_trap();  // a plan only ever names library behaviors
    }
  }
  return 0;
}
