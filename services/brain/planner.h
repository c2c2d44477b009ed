#pragma once
/// The planner interface: a command plus retrieved context in, 1..10 library behaviors out.
///
/// A command the library cannot express is an answer, not a failure: an ok PlanOutput whose
/// outcome is kInfeasible, with the reason. Failure modes, as Status codes: INVALID_ARGUMENT
/// for bad input; DEADLINE_EXCEEDED, UNAVAILABLE, RESOURCE_EXHAUSTED, INTERNAL for a planner
/// that failed (the LLM planner's server); the Brain may then fall back to the embedded planner.

#include <chrono>
#include <string>
#include <utility>
#include <vector>

#include "services/brain/knowledge_base.h"
#include "services/common/status.h"

namespace behact::brain {

/// One retrieved knowledge-base document with its fused score.
struct ContextItem {
  std::string id;
  std::string kind;
  std::string text;
  double score = 0;
};

struct PlanInput {
  std::string command;
  std::vector<ContextItem> context;
  /// The whole planning call must end by then.
  std::chrono::steady_clock::time_point deadline = std::chrono::steady_clock::time_point::max();
};

/// Whether the library can express a command.
enum class PlanOutcome { kPlanned, kInfeasible };

struct PlanOutput {
  PlanOutcome outcome = PlanOutcome::kPlanned;
  /// 1..10 library behaviors when planned; empty when infeasible.
  std::vector<std::string> behaviors;
  /// Free-form explanation (which example was aligned, which words were corrected).
  std::string rationale;
  /// Why the library cannot express the command; set when infeasible.
  std::string infeasible_reason;
  /// How sure the planner is of the plan, 0..1 (1 for an exact example; lower for weak
  /// alignment, close alternatives, typo fixes). The embedded planner answers infeasible
  /// below its threshold. 0 when not estimated (the LLM planner) or infeasible for another
  /// reason.
  double confidence = 0;
  /// "Did you mean ..." commands the library can do, best first (at most 3); may be empty.
  std::vector<std::string> candidates;
  /// Words of the command that no part of the plan accounts for. A plan is returned with
  /// such words only when they describe the scene ("the jar is open, close it"); words in a
  /// clause that asks for something make the command infeasible.
  std::vector<std::string> not_understood;
};

class Planner {
 public:
  virtual ~Planner() = default;
  /// "embedded" or "llm:<model>".
  virtual std::string name() const = 0;
  /// Thread-safe: called concurrently by service handlers.
  virtual StatusOr<PlanOutput> Plan(const PlanInput& input) const = 0;
};

/// The answer for a command the library cannot express.
inline PlanOutput Infeasible(std::string reason, std::vector<std::string> candidates = {}) {
  PlanOutput out;
  out.outcome = PlanOutcome::kInfeasible;
  out.infeasible_reason = std::move(reason);
  out.candidates = std::move(candidates);
  return out;
}

/// Checks a plan against the library: 1..10 items, every one a library name. INVALID_ARGUMENT
/// with a message that can be fed back to a model.
Status ValidatePlan(const KnowledgeBase& kb, const std::vector<std::string>& behaviors);

}  // namespace behact::brain
