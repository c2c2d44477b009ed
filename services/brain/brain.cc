#include "services/brain/brain.h"

#include <algorithm>
#include <atomic>

#include <nlohmann/json.hpp>

#include "services/brain/analyzer.h"
#include "services/brain/document_store_pg.h"
#include "services/brain/text.h"
#include "services/common/config.h"
#include "services/common/log.h"
#include "services/common/postgres.h"

namespace behact::brain {

using nlohmann::json;
using Clock = std::chrono::steady_clock;

StatusOr<BrainConfig> BrainConfig::FromJson(const json& j, const std::string& source) {
  BrainConfig c;
  if (!j.is_object()) return InvalidArgumentError(source + ": expected a JSON object");
  ConfigReader r(j, source);
  Status err;
  c.planner = r.GetStringOr("planner", c.planner, &err);
  c.fallback_to_embedded = r.GetBoolOr("fallback_to_embedded", c.fallback_to_embedded, &err);
  c.top_k = r.GetIntOr("top_k", c.top_k, &err);
  c.embedded.min_confidence = r.GetDoubleOr("embedded.min_confidence", c.embedded.min_confidence, &err);
  c.embedder = r.GetStringOr("retrieval.embedder", c.embedder, &err);
  c.dim = r.GetIntOr("retrieval.dim", c.dim, &err);
  c.retrieval.exact_max = r.GetIntOr("retrieval.exact_max", c.retrieval.exact_max, &err);
  c.retrieval.rrf_k = r.GetIntOr("retrieval.rrf_k", c.retrieval.rrf_k, &err);
  c.retrieval.candidates = r.GetIntOr("retrieval.candidates", c.retrieval.candidates, &err);
  c.retrieval.hnsw.m = r.GetIntOr("retrieval.hnsw.m", c.retrieval.hnsw.m, &err);
  c.retrieval.hnsw.ef_construction =
      r.GetIntOr("retrieval.hnsw.ef_construction", c.retrieval.hnsw.ef_construction, &err);
  c.retrieval.hnsw.ef_search = r.GetIntOr("retrieval.hnsw.ef_search", c.retrieval.hnsw.ef_search, &err);
  BEHACT_RETURN_IF_ERROR(err);
  if (c.planner != "embedded" && c.planner != "llm") return r.Error("planner", "expected \"embedded\" or \"llm\"");
  if (c.top_k < 0 || c.top_k > 50) return r.Error("top_k", "expected 0..50");
  if (!(c.embedded.min_confidence >= 0 && c.embedded.min_confidence <= 1)) {
    return r.Error("embedded.min_confidence", "expected 0..1");
  }
  if (c.embedder != "hashed" && c.embedder != "openai")
    return r.Error("retrieval.embedder", "expected \"hashed\" or \"openai\"");
  if (c.dim < 16 || c.dim > 4096) return r.Error("retrieval.dim", "expected 16..4096");
  if (const json* l = r.Find("llm")) {
    BEHACT_ASSIGN_OR_RETURN(EndpointConfig e, EndpointFromJson(*l, source + ": llm"));
    LlmPlannerOptions o;
    o.endpoint = e;
    ConfigReader lr(*l, source + ": llm");
    o.repair_retries = lr.GetIntOr("repair_retries", o.repair_retries, &err);
    o.temperature = lr.GetDoubleOr("temperature", o.temperature, &err);
    o.max_tokens = lr.GetIntOr("max_tokens", o.max_tokens, &err);
    BEHACT_RETURN_IF_ERROR(err);
    if (o.repair_retries < 0 || o.repair_retries > 5) return r.Error("llm.repair_retries", "expected 0..5");
    if (!e.base_url.empty()) c.llm = o;
  }
  if (const json* e = r.Find("embeddings")) {
    BEHACT_ASSIGN_OR_RETURN(EndpointConfig ep, EndpointFromJson(*e, source + ": embeddings"));
    ConfigReader er(*e, source + ": embeddings");
    c.embeddings_dim = er.GetIntOr("dim", 0, &err);
    BEHACT_RETURN_IF_ERROR(err);
    if (!ep.base_url.empty()) c.embeddings = ep;
  }
  if (c.planner == "llm" && !c.llm) return r.Error("llm", "planner \"llm\" needs llm.base_url");
  if (c.embedder == "openai" && !c.embeddings)
    return r.Error("embeddings", "embedder \"openai\" needs embeddings.base_url");
  return c;
}

StatusOr<BrainConfig> BrainConfig::LoadFile(const std::string& path) {
  BEHACT_ASSIGN_OR_RETURN(json j, LoadJsonFile(path));
  return FromJson(j, path);
}

// One immutable snapshot of everything derived from the documents. Member order matters:
// the retriever's featurizer points at the analyzer, the planners at the kb.
struct Brain::State {
  KnowledgeBase kb;
  std::unique_ptr<Analyzer> analyzer;
  std::vector<const Document*> indexed;  // retriever index -> document
  std::unique_ptr<Retriever> retriever;
  std::unique_ptr<EmbeddedPlanner> embedded;
  std::unique_ptr<LlmPlanner> llm;
};

Brain::~Brain() {
  {
    std::lock_guard<std::mutex> lock(refresh_mu_);
    stopping_ = true;
  }
  refresh_cv_.notify_all();
  if (refresher_.joinable()) refresher_.join();
}

Status ValidateCommand(const std::string& command) {
  if (command.size() > kMaxCommandBytes) {
    return InvalidArgumentError("command is " + std::to_string(command.size()) + " bytes; at most " +
                                std::to_string(kMaxCommandBytes) + " are accepted");
  }
  if (!IsValidUtf8(command)) return InvalidArgumentError("command is not valid UTF-8");
  bool blank = true;
  for (unsigned char c : command) {
    if (c < 0x20 && c != '\t' && c != '\n' && c != '\r')
      return InvalidArgumentError("command contains control characters");
    if (c == 0x7F) return InvalidArgumentError("command contains control characters");
    if (!std::isspace(c)) blank = false;
  }
  if (blank) return InvalidArgumentError("command is empty");
  return Status::Ok();
}

StatusOr<std::unique_ptr<Brain>> Brain::Create(const BrainOptions& options) {
  std::unique_ptr<Brain> brain(new Brain());
  brain->config_ = options.config;
  BEHACT_ASSIGN_OR_RETURN(KnowledgeBase kb, KnowledgeBase::LoadFile(ResolveProjectPath(options.kb_path)));
  brain->lexicon_ = kb.lexicon();
  if (!options.db_path.empty() && !options.db_url.empty()) {
    return InvalidArgumentError("a SQLite database (db_path) and a PostgreSQL one (db_url) exclude each other");
  }
  if (options.kb_refresh_ms < 0) return InvalidArgumentError("kb_refresh_ms must be >= 0");
  if (!options.db_url.empty()) {
    if (!pg::IsPostgresUrl(options.db_url)) {
      return InvalidArgumentError("db_url: expected a URL starting with postgresql:// or postgres://");
    }
    BEHACT_ASSIGN_OR_RETURN(brain->store_, PgDocumentStore::Open(options.db_url));
  } else {
    BEHACT_ASSIGN_OR_RETURN(brain->store_,
                            SqliteDocumentStore::Open(options.db_path.empty() ? ":memory:" : options.db_path));
  }
  BEHACT_RETURN_IF_ERROR(brain->store_->Seed(kb.documents()));
  BEHACT_RETURN_IF_ERROR(brain->Rebuild());
  const bool shared = !options.db_path.empty() || !options.db_url.empty();
  if (shared && options.kb_refresh_ms > 0) {
    Brain* b = brain.get();
    const std::chrono::milliseconds period(options.kb_refresh_ms);
    brain->refresher_ = std::thread([b, period] { b->RefreshLoop(period); });
  }
  return brain;
}

const std::string& Brain::database_name() const { return store_->name(); }

bool Brain::database_reachable() const {
  std::lock_guard<std::mutex> lock(health_mu_);
  return reachable_;
}

void Brain::SetDatabaseListener(std::function<void(bool reachable)> listener) {
  std::lock_guard<std::mutex> lock(health_mu_);
  database_listener_ = std::move(listener);
  if (database_listener_) database_listener_(reachable_);
}

const Status& Brain::Track(const Status& s) {
  // Any answer from the database, an error included, shows that it is there.
  const bool reachable = s.code() != StatusCode::kUnavailable;
  std::lock_guard<std::mutex> lock(health_mu_);
  if (reachable != reachable_) {
    reachable_ = reachable;
    if (database_listener_) database_listener_(reachable);
  }
  return s;
}

Status Brain::RefreshIfChanged() {
  StatusOr<int64_t> revision = store_->Revision();
  BEHACT_RETURN_IF_ERROR(Track(revision.status()));
  if (*revision == loaded_revision_) return Status::Ok();
  return Rebuild();
}

void Brain::RefreshLoop(std::chrono::milliseconds period) {
  // A database that stays away is reported when it goes, then every 30 s, and when it is back.
  constexpr auto kWarnEvery = std::chrono::seconds(30);
  bool failing = false;
  Clock::time_point last_warning;
  std::unique_lock<std::mutex> lock(refresh_mu_);
  while (!refresh_cv_.wait_for(lock, period, [this] { return stopping_; })) {
    lock.unlock();
    Status s;
    {
      std::lock_guard<std::mutex> admin(admin_mu_);
      s = RefreshIfChanged();
    }
    const auto now = Clock::now();
    if (!s.ok() && (!failing || now - last_warning >= kWarnEvery)) {
      log::Warn("brain.kb_refresh_failed", {{"db", store_->name()}, {"error", s.ToString()}});
      last_warning = now;
    } else if (s.ok() && failing) {
      log::Info("brain.kb_refresh_recovered", {{"db", store_->name()}});
    }
    failing = !s.ok();
    lock.lock();
  }
}

Status Brain::Rebuild() {
  StatusOr<DocumentSet> loaded = store_->LoadAll();
  BEHACT_RETURN_IF_ERROR(Track(loaded.status()));
  const int64_t revision = loaded->revision;
  auto state = std::make_shared<State>();
  state->kb = KnowledgeBase(std::move(loaded->documents), lexicon_);
  state->analyzer = std::make_unique<Analyzer>(state->kb);
  const Analyzer* analyzer = state->analyzer.get();
  Featurizer features = [analyzer](std::string_view t) { return analyzer->ExpandForRetrieval(t); };
  std::shared_ptr<const Embedder> embedder;
  if (config_.embedder == "openai" && config_.embeddings) {
    embedder = std::make_shared<OpenAiEmbedder>(*config_.embeddings, config_.embeddings_dim);
  } else {
    embedder = std::make_shared<HashedEmbedder>(config_.dim, features);
  }
  std::vector<std::string> texts;
  for (const Document& d : state->kb.documents()) {
    state->indexed.push_back(&d);
    texts.push_back(d.RetrievalText());
  }
  BEHACT_ASSIGN_OR_RETURN(state->retriever, Retriever::Build(texts, embedder, features, config_.retrieval));
  state->embedded = std::make_unique<EmbeddedPlanner>(state->kb, config_.embedded);
  if (config_.llm) state->llm = std::make_unique<LlmPlanner>(state->kb, *config_.llm);
  {
    std::lock_guard<std::mutex> lock(state_mu_);
    state_ = std::move(state);
  }
  loaded_revision_ = revision;
  return Status::Ok();
}

std::shared_ptr<const Brain::State> Brain::Snapshot() const {
  std::lock_guard<std::mutex> lock(state_mu_);
  return state_;
}

StatusOr<PlanResult> Brain::Plan(const PlanRequestIn& request) const {
  const auto start = Clock::now();
  BEHACT_RETURN_IF_ERROR(ValidateCommand(request.command));
  if (request.top_k < 0 || request.top_k > 50) return InvalidArgumentError("top_k must be 0..50");
  const std::string which = request.planner.empty() ? config_.planner : request.planner;
  if (which != "embedded" && which != "llm") return InvalidArgumentError("planner must be \"embedded\" or \"llm\"");
  const std::shared_ptr<const State> s = Snapshot();
  if (which == "llm" && !s->llm) return InvalidArgumentError("no LLM planner is configured (configs/brain.json: llm)");

  PlanResult result;
  const int k = request.top_k > 0 ? request.top_k : config_.top_k;
  PlanInput input;
  input.command = request.command;
  input.deadline = request.deadline;
  if (k > 0) {
    auto hits = s->retriever->Retrieve(request.command, k);
    if (!hits.ok()) return hits.status().WithContext("retrieval");
    for (const Hit& h : *hits) {
      const Document* d = s->indexed[h.index];
      input.context.push_back({d->id, d->kind, d->RetrievalText(), h.score});
    }
  }
  const Planner* planner = which == "llm" ? static_cast<const Planner*>(s->llm.get()) : s->embedded.get();
  StatusOr<PlanOutput> out = planner->Plan(input);
  result.planner = planner->name();
  if (!out.ok() && which == "llm" && config_.fallback_to_embedded) {
    log::Warn("brain.llm_failed", {{"error", out.status().ToString()}});
    result.fallback_reason = out.status().ToString();
    out = s->embedded->Plan(input);
    result.planner = s->embedded->name();
  }
  if (!out.ok()) return out.status();
  result.outcome = out->outcome;
  if (out->outcome == PlanOutcome::kInfeasible) {
    result.infeasible_reason = std::move(out->infeasible_reason);
  } else {
    // Whatever planner answered, nothing outside the library leaves the brain.
    BEHACT_RETURN_IF_ERROR(ValidatePlan(s->kb, out->behaviors).WithContext("planner " + result.planner));
    result.behaviors = std::move(out->behaviors);
  }
  result.rationale = std::move(out->rationale);
  result.confidence = out->confidence;
  result.candidates = std::move(out->candidates);
  result.not_understood = std::move(out->not_understood);
  result.context = std::move(input.context);
  result.latency_ms = std::chrono::duration<double, std::milli>(Clock::now() - start).count();
  return result;
}

std::vector<Document> Brain::ListBehaviors() const {
  const auto s = Snapshot();
  std::vector<Document> out;
  for (const Document* d : s->kb.Library()) out.push_back(*d);
  return out;
}

StatusOr<std::string> Brain::AddDocument(Document d) {
  std::lock_guard<std::mutex> lock(admin_mu_);
  BEHACT_RETURN_IF_ERROR(RefreshIfChanged());
  const auto s = Snapshot();
  if (d.kind == "behavior" && d.index < 0) d.index = static_cast<int>(s->kb.Library().size());
  if (d.id.empty()) {
    static std::atomic<uint64_t> counter{0};
    std::string base = d.kind + "/admin-" + std::to_string(Hash64(d.name + d.command + d.text) % 1000000);
    d.id = base;
    while (s->kb.Find(d.id)) d.id = base + "-" + std::to_string(++counter);
  }
  if (d.id.size() > 200 || !IsValidUtf8(d.id) || !IsValidUtf8(d.text) || !IsValidUtf8(d.command) ||
      !IsValidUtf8(d.name)) {
    return InvalidArgumentError("document fields must be valid UTF-8 and the id at most 200 bytes");
  }
  if (d.kind == "behavior" && s->kb.HasBehavior(d.name)) {
    return Status(StatusCode::kAlreadyExists, "behavior '" + d.name + "' is already in the library");
  }
  BEHACT_RETURN_IF_ERROR(s->kb.Validate(d));
  BEHACT_RETURN_IF_ERROR(Track(store_->Add(d)));
  BEHACT_RETURN_IF_ERROR(Rebuild());
  return d.id;
}

std::vector<Document> Brain::ListDocuments(const std::string& kind) const {
  const auto s = Snapshot();
  std::vector<Document> out;
  for (const Document* d : s->kb.OfKind(kind)) out.push_back(*d);
  return out;
}

Status Brain::RemoveDocument(const std::string& id) {
  std::lock_guard<std::mutex> lock(admin_mu_);
  BEHACT_RETURN_IF_ERROR(Track(store_->Remove(id)));
  return Rebuild();
}

}  // namespace behact::brain
