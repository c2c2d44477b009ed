#pragma once
/// The brain: knowledge base (SQLite) + hybrid retrieval + planners, behind one facade that
/// the gRPC service and `behact plan` share.
///
/// Configuration (configs/brain.json, every key optional):
///   planner "embedded" | "llm", fallback_to_embedded (bool), top_k (int),
///   embedded {min_confidence (0..1: plans less sure are answered infeasible with candidates)},
///   retrieval {embedder "hashed" | "openai", dim, exact_max, rrf_k, candidates,
///              hnsw {m, ef_construction, ef_search}},
///   llm {base_url, model, api_key_env, timeout_ms, max_retries, backoff_ms, repair_retries,
///        temperature, max_tokens}, embeddings {base_url, model, api_key_env, timeout_ms, dim}.
/// Thread-safe: Plan runs on an immutable snapshot; admin calls rebuild and swap it.

#include <chrono>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "services/brain/document_store.h"
#include "services/brain/embedded_planner.h"
#include "services/brain/knowledge_base.h"
#include "services/brain/llm_planner.h"
#include "services/brain/planner.h"
#include "services/brain/retriever.h"

namespace behact::brain {

/// Longest command accepted, in bytes.
inline constexpr size_t kMaxCommandBytes = 4096;

struct BrainConfig {
  std::string planner = "embedded";
  bool fallback_to_embedded = true;
  int top_k = 8;
  std::string embedder = "hashed";
  int dim = 256;
  RetrieverOptions retrieval;
  EmbeddedPlannerOptions embedded;
  std::optional<LlmPlannerOptions> llm;
  std::optional<EndpointConfig> embeddings;
  int embeddings_dim = 0;

  /// INVALID_ARGUMENT naming `source` and the key.
  static StatusOr<BrainConfig> FromJson(const nlohmann::json& j, const std::string& source);
  static StatusOr<BrainConfig> LoadFile(const std::string& path);
};

struct BrainOptions {
  std::string kb_path = "configs/knowledge_base.json";
  /// SQLite file; empty: a private in-memory database (nothing persists).
  std::string db_path;
  BrainConfig config;
};

struct PlanRequestIn {
  std::string command;
  int top_k = 0;        // 0: the configured default
  std::string planner;  // "", "embedded" or "llm"
  std::chrono::steady_clock::time_point deadline = std::chrono::steady_clock::time_point::max();
};

struct PlanResult {
  /// kInfeasible: the library cannot express the command; `infeasible_reason` says why and
  /// `behaviors` is empty.
  PlanOutcome outcome = PlanOutcome::kPlanned;
  std::string infeasible_reason;
  std::vector<std::string> behaviors;
  std::string planner;  // "embedded" or "llm:<model>"
  std::vector<ContextItem> context;
  double latency_ms = 0;
  std::string fallback_reason;
  std::string rationale;
  /// The planner's confidence in the plan, 0..1 (see PlanOutput::confidence).
  double confidence = 0;
  /// "Did you mean ..." commands, best first; set mostly when infeasible.
  std::vector<std::string> candidates;
  /// Words of the command no part of the plan accounts for.
  std::vector<std::string> not_understood;
};

class Brain {
 public:
  /// Loads the KB file, seeds the database, builds indices and planners.
  static StatusOr<std::unique_ptr<Brain>> Create(const BrainOptions& options);
  ~Brain();

  /// A result with outcome kInfeasible when the library cannot express the command.
  /// INVALID_ARGUMENT for bad input (empty, > 4 KB, not UTF-8, control characters, bad
  /// top_k or planner); other codes when the chosen planner failed and no fallback answered.
  StatusOr<PlanResult> Plan(const PlanRequestIn& request) const;

  /// The library in order (40 entries for the paper's cell).
  std::vector<Document> ListBehaviors() const;
  /// Validates, persists and indexes a document; returns its id (generated when empty).
  StatusOr<std::string> AddDocument(Document d);
  /// Documents of `kind` ("" for all).
  std::vector<Document> ListDocuments(const std::string& kind) const;
  Status RemoveDocument(const std::string& id);

  const BrainConfig& config() const { return config_; }

 private:
  struct State;
  Brain() = default;
  Status Rebuild();
  std::shared_ptr<const State> Snapshot() const;

  BrainConfig config_;
  Lexicon lexicon_;
  std::unique_ptr<DocumentStore> store_;
  std::mutex admin_mu_;  // serialises admin calls (store + rebuild)
  mutable std::mutex state_mu_;
  std::shared_ptr<const State> state_;  // guarded by state_mu_
};

/// Checks a command: non-empty, <= 4 KB, valid UTF-8, no control characters.
Status ValidateCommand(const std::string& command);

}  // namespace behact::brain
