#include "services/brain/planner.h"

namespace behact::brain {

Status ValidatePlan(const KnowledgeBase& kb, const std::vector<std::string>& behaviors) {
  if (behaviors.empty()) return InvalidArgumentError("the plan is empty; it needs 1 to 10 behaviors");
  if (behaviors.size() > 10) {
    return InvalidArgumentError("the plan has " + std::to_string(behaviors.size()) +
                                " behaviors; at most 10 are allowed");
  }
  for (size_t i = 0; i < behaviors.size(); ++i) {
    if (!kb.HasBehavior(behaviors[i])) {
      return InvalidArgumentError("item " + std::to_string(i) + " '" + behaviors[i] +
                                  "' is not a behavior of the library; use only the listed names");
    }
  }
  return Status::Ok();
}

}  // namespace behact::brain
