#pragma once
/// The brain: knowledge base (SQLite or PostgreSQL) + hybrid retrieval + planners, behind one facade that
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
///
/// Shared databases (a SQLite file, or PostgreSQL through db_url): a background thread checks
/// the database's revision every kb_refresh_ms and, when another brain changed the documents,
/// reloads them and swaps in a rebuilt snapshot. While the database is unreachable, Plan and
/// the List calls answer from the last snapshot, AddDocument and RemoveDocument fail UNAVAILABLE
/// naming the database, and the thread logs `brain.kb_refresh_failed` (at most every 30 s) and
/// keeps trying.

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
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
  /// SQLite file; empty (and no db_url): a private in-memory database (nothing persists).
  std::string db_path;
  /// PostgreSQL database (postgresql://... or postgres://...), shared by every brain given it;
  /// excludes db_path.
  std::string db_url;
  /// How often a brain on a shared database (db_path or db_url) checks it for other brains'
  /// changes, in ms; 0: never (they are seen after a restart).
  int kb_refresh_ms = 1000;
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
  /// Loads the KB file, seeds the database, builds indices and planners, and starts the
  /// refresh thread for a shared database. INVALID_ARGUMENT for db_path with db_url, a db_url
  /// that is not a PostgreSQL URL or is malformed, or a negative kb_refresh_ms; UNAVAILABLE,
  /// within the connect timeout, when the database cannot be reached.
  static StatusOr<std::unique_ptr<Brain>> Create(const BrainOptions& options);
  /// Stops the refresh thread (waiting for a refresh in progress).
  ~Brain();
  Brain(const Brain&) = delete;
  Brain& operator=(const Brain&) = delete;

  /// A result with outcome kInfeasible when the library cannot express the command.
  /// INVALID_ARGUMENT for bad input (empty, > 4 KB, not UTF-8, control characters, bad
  /// top_k or planner); other codes when the chosen planner failed and no fallback answered.
  StatusOr<PlanResult> Plan(const PlanRequestIn& request) const;

  /// The library in order (40 entries for the paper's cell).
  std::vector<Document> ListBehaviors() const;
  /// Validates, persists and indexes a document; returns its id (generated when empty). On a
  /// shared database, other brains' changes are loaded first, so that it is checked against
  /// the database's library.
  StatusOr<std::string> AddDocument(Document d);
  /// Documents of `kind` ("" for all).
  std::vector<Document> ListDocuments(const std::string& kind) const;
  Status RemoveDocument(const std::string& id);

  const BrainConfig& config() const { return config_; }

  /// The database as messages name it: the SQLite path, ":memory:" or
  /// postgresql://HOST:PORT/DATABASE (never a password).
  const std::string& database_name() const;
  /// False while the database does not answer: the last refresh or admin call that reached for
  /// it failed UNAVAILABLE.
  bool database_reachable() const;
  /// `listener` is called at once with database_reachable() and then on every change of it,
  /// from the thread that noticed (the refresh thread or an admin caller), one call at a time.
  /// It must not call back into the Brain. nullptr removes the listener; it returns once any
  /// call in progress has ended.
  void SetDatabaseListener(std::function<void(bool reachable)> listener);

 private:
  struct State;
  Brain() = default;
  // These three need admin_mu_ held (or no other thread yet, in Create).
  Status Rebuild();
  Status RefreshIfChanged();
  // Records whether the database answered the call that returned `s`.
  const Status& Track(const Status& s);
  void RefreshLoop(std::chrono::milliseconds period);
  std::shared_ptr<const State> Snapshot() const;

  BrainConfig config_;
  Lexicon lexicon_;
  std::unique_ptr<DocumentStore> store_;
  std::mutex admin_mu_;          // serialises admin calls and refreshes (store + rebuild)
  int64_t loaded_revision_ = 0;  // guarded by admin_mu_: the store's revision of state_
  mutable std::mutex state_mu_;
  std::shared_ptr<const State> state_;  // guarded by state_mu_

  mutable std::mutex health_mu_;
  bool reachable_ = true;                        // guarded by health_mu_
  std::function<void(bool)> database_listener_;  // guarded by health_mu_

  std::mutex refresh_mu_;
  std::condition_variable refresh_cv_;
  bool stopping_ = false;  // guarded by refresh_mu_
  std::thread refresher_;
};

/// Checks a command: non-empty, <= 4 KB, valid UTF-8, no control characters.
Status ValidateCommand(const std::string& command);

}  // namespace behact::brain
