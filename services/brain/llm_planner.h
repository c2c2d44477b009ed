#pragma once
/// The LLM planner: any OpenAI-compatible chat-completions endpoint.
///
/// The prompt lists the library (names, effects, restrictions) and the retrieved context;
/// the command is quoted as data. `response_format` is a JSON schema {"behaviors": [enum of
/// library names]}; since servers may ignore it, the answer is validated locally (every item
/// in the library, 1..10 items) and, when invalid, the validator's message is sent back for
/// at most `repair_retries` more answers. An empty list is the model saying "infeasible".
/// The schema uses only keywords that strict structured output accepts (no minItems or
/// maxItems); a server that still rejects it with a 400 is asked again without
/// `response_format`, and the rationale says so. Each call logs the prompt's size.
/// Model text is only parsed as JSON, never executed. Thread-safe.

#include <string>
#include <vector>

#include "services/brain/http_client.h"
#include "services/brain/knowledge_base.h"
#include "services/brain/planner.h"

namespace behact::brain {

struct LlmPlannerOptions {
  EndpointConfig endpoint;
  int repair_retries = 2;
  double temperature = 0.0;
  int max_tokens = 256;
};

/// Parses a model's answer text into the behavior names it lists (not yet checked against the
/// library: see ValidatePlan). The text is JSON {"behaviors": ["...", ...]}, possibly wrapped in
/// prose or code fences (the outermost {...} is taken). False with `*error` set to the sentence
/// sent back to the model when the text is not such an object.
bool ParsePlanAnswer(const std::string& content, std::vector<std::string>* out, std::string* error);

class LlmPlanner : public Planner {
 public:
  /// Keeps a reference to `kb`, which must outlive the planner.
  LlmPlanner(const KnowledgeBase& kb, LlmPlannerOptions options);
  std::string name() const override { return "llm:" + options_.endpoint.model; }
  /// Infeasible when the model answers an empty list. Errors: INTERNAL (answers stayed invalid
  /// after the repairs), and the HTTP client's errors (DEADLINE_EXCEEDED, UNAVAILABLE, ...).
  StatusOr<PlanOutput> Plan(const PlanInput& input) const override;

  /// The system prompt (exposed for tests and the README).
  const std::string& system_prompt() const { return system_prompt_; }

 private:
  const KnowledgeBase& kb_;
  LlmPlannerOptions options_;
  std::string system_prompt_;
  std::vector<std::string> names_;
};

}  // namespace behact::brain
