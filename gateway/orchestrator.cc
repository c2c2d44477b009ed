#include "gateway/orchestrator.h"

#include <algorithm>
#include <random>

#include "gateway/camera_png.h"
#include "gateway/clients.h"
#include "gateway/command_request.h"
#include "services/common/cell_config.h"
#include "services/common/config.h"
#include "services/common/log.h"

namespace behact::gateway {
namespace {

using Clock = std::chrono::steady_clock;

std::string NewJobId() {
  static std::mutex mu;
  static std::mt19937_64 rng{std::random_device{}()};
  std::lock_guard<std::mutex> lock(mu);
  char buf[32];
  std::snprintf(buf, sizeof(buf), "cmd_%016llx", static_cast<unsigned long long>(rng()));
  return buf;
}

Status ValidateText(const std::string& text) {
  if (text.find_first_not_of(" \t\r\n") == std::string::npos) return InvalidArgumentError("'text' must not be empty");
  if (text.size() > 4096) return InvalidArgumentError("'text' is longer than 4096 bytes");
  return Status::Ok();
}

}  // namespace

Orchestrator::Orchestrator(OrchestratorOptions options, JobStore* store, Metrics* metrics)
    : options_(std::move(options)), store_(store), metrics_(metrics) {
  if (options_.cells.empty()) {
    options_.cells.push_back({kDefaultCell, options_.endpoints.bridge, options_.endpoints.sim});
  }
  for (const CellEndpoint& e : options_.cells) {
    auto cell = std::make_unique<Cell>();
    cell->endpoint = e;
    Endpoints endpoints = options_.endpoints;
    endpoints.bridge = e.bridge;
    endpoints.sim = e.sim;
    cell->clients = std::make_unique<Clients>(endpoints, options_.grpc_credentials);
    cells_.push_back(std::move(cell));
  }
}

Orchestrator::~Orchestrator() { Stop(std::chrono::milliseconds(0)); }

Status Orchestrator::Start() {
  std::lock_guard<std::mutex> lock(mu_);
  if (started_) return Status::Ok();
  for (const auto& cell : cells_) {
    CellRecord record;
    record.name = cell->endpoint.name;
    record.bridge = cell->endpoint.bridge;
    record.sim = cell->endpoint.sim;
    BEHACT_RETURN_IF_ERROR(store_->RegisterCell(record));
  }
  started_ = true;
  for (const auto& cell : cells_) {
    Cell* c = cell.get();
    c->worker = std::thread([this, c] { WorkerLoop(c); });
  }
  lease_thread_ = std::thread([this] { LeaseLoop(); });
  return Status::Ok();
}

void Orchestrator::Stop(std::chrono::milliseconds drain) {
  {
    std::unique_lock<std::mutex> lock(mu_);
    if (stopping_ && !lease_thread_.joinable()) return;
    stopping_ = true;
    cv_.notify_all();
  }
  // With an unshared store no other gateway will run the queue.
  if (!store_->shared()) {
    auto cancelled = store_->CancelQueued("gateway shutting down");
    if (cancelled.ok()) {
      for (size_t i = 0; i < cancelled->size(); ++i) metrics_->CountJob("cancelled");
    }
  }
  std::vector<std::pair<Cell*, std::string>> running;
  {
    std::unique_lock<std::mutex> lock(mu_);
    NotifyChangeLocked();
    const auto idle = [&] {
      for (const auto& c : cells_) {
        if (!c->running_id.empty()) return false;
      }
      return true;
    };
    cv_.wait_for(lock, drain, idle);
    for (const auto& c : cells_) {
      if (!c->running_id.empty()) running.emplace_back(c.get(), c->running_id);
    }
  }
  for (const auto& [cell, id] : running) CancelRunning(cell, id, /*stop_arm=*/true);
  for (const auto& c : cells_) {
    if (c->worker.joinable()) c->worker.join();
  }
  if (lease_thread_.joinable()) lease_thread_.join();
}

StatusOr<std::string> Orchestrator::Submit(const std::string& text, bool dry_run, std::optional<ActionSource> source,
                                           Conditioning conditioning, int command_steps, const std::string& cell,
                                           bool supervised) {
  BEHACT_RETURN_IF_ERROR(ValidateText(text));
  JobRecord job;
  job.id = NewJobId();
  job.text = text;
  job.dry_run = dry_run;
  const ActionSource src = source.value_or(options_.action_source);
  job.action_source = src;
  if (supervised) {
    if (src == ActionSource::kExpert) {
      return InvalidArgumentError(
          "'supervised' needs the actor action source (the operator decides on the actor's proposals)");
    }
    if (!options_.cell_config) {
      return InvalidArgumentError("'supervised' needs the cell file (the gateway's --cell), which did not load");
    }
    job.supervised = true;
  }
  if (conditioning == Conditioning::kCommand) {
    if (command_steps < 1 || command_steps > kMaxCommandSteps) {
      return InvalidArgumentError("'steps' must be an integer in [1, " + std::to_string(kMaxCommandSteps) +
                                  "] for \"conditioning\": \"command\"");
    }
    if (src == ActionSource::kExpert) {
      return InvalidArgumentError(
          "\"conditioning\": \"command\" needs the actor action source (the expert acts per behavior)");
    }
    job.conditioning = Conditioning::kCommand;
    job.requested_steps = command_steps;
  }
  if (!cell.empty()) {
    BEHACT_ASSIGN_OR_RETURN(std::vector<CellRecord> cells, store_->ListCells());
    const auto it = std::find_if(cells.begin(), cells.end(), [&](const CellRecord& c) { return c.name == cell; });
    if (it == cells.end()) {
      std::string known;
      for (const CellRecord& c : cells) known += (known.empty() ? "" : ", ") + c.name;
      return NotFoundError("no cell named '" + cell + "' (cells: " + known + ")");
    }
    if (it->busy) return FailedPreconditionError("cell '" + cell + "' is busy with command " + it->job_id);
    BEHACT_ASSIGN_OR_RETURN(int waiting, store_->CountQueued(cell));
    if (waiting > 0) {
      return FailedPreconditionError("cell '" + cell + "' is busy: " + std::to_string(waiting) +
                                     " command(s) wait for it");
    }
    if (src == ActionSource::kExpert && it->sim.empty()) {
      return InvalidArgumentError("the expert action source needs a sim, and cell '" + cell + "' has none");
    }
    job.cell = cell;
  } else if (src == ActionSource::kExpert) {
    const bool any_sim =
        std::any_of(cells_.begin(), cells_.end(), [](const auto& c) { return c->clients->sim != nullptr; });
    if (!any_sim) return InvalidArgumentError("the expert action source needs a sim (start the gateway with --sim)");
  }
  job.status = JobStatus::kQueued;
  job.created_ms = job.updated_ms = NowMs();
  job.version = 1;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (stopping_) return UnavailableError("the gateway is shutting down");
  }
  BEHACT_ASSIGN_OR_RETURN(int queued, store_->CountQueued(""));
  if (queued >= options_.queue_capacity) {
    return ResourceExhaustedError("the job queue is full (" + std::to_string(options_.queue_capacity) +
                                  " jobs waiting for an arm)");
  }
  BEHACT_RETURN_IF_ERROR(store_->Save(job));
  std::lock_guard<std::mutex> lock(mu_);
  ++submit_seq_;
  NotifyChangeLocked();
  return job.id;
}

StatusOr<JobRecord> Orchestrator::Get(const std::string& id) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = live_.find(id);
    if (it != live_.end()) return it->second.job;
  }
  return store_->Load(id);
}

StatusOr<std::vector<JobRecord>> Orchestrator::List(int limit) { return store_->List(limit); }

StatusOr<std::vector<CellRecord>> Orchestrator::ListCells() { return store_->ListCells(); }

Orchestrator::Cell* Orchestrator::FindCell(const std::string& name) {
  if (name.empty()) return cells_.front().get();
  for (const auto& c : cells_) {
    if (c->endpoint.name == name) return c.get();
  }
  return nullptr;
}

void Orchestrator::CancelRunning(Cell* cell, const std::string& id, bool stop_arm) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = live_.find(id);
    if (it != live_.end()) it->second.cancel_requested = true;
    if (cell->running_id == id && cell->current_call) {
      static_cast<grpc::ClientContext*>(cell->current_call)->TryCancel();
    }
    cv_.notify_all();  // a step waiting for the operator ends at once
  }
  if (!stop_arm) return;
  // Halt the arm at once; the worker sees the flag and ends the job `cancelled`.
  grpc::ClientContext ctx;
  SetDeadline(&ctx, 500);
  v1::StopRequest req;
  v1::StopResponse resp;
  grpc::Status s = cell->clients->bridge->Stop(&ctx, req, &resp);
  if (!s.ok()) log::Warn("cancel_stop_failed", {{"id", id}, {"cell", cell->endpoint.name}, {"error", s.error_message()}});
}

Status Orchestrator::Cancel(const std::string& id) {
  Cell* running_here = nullptr;
  {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = live_.find(id);
    if (it != live_.end()) {
      if (IsTerminal(it->second.job.status)) {
        return FailedPreconditionError("command " + id + " already " +
                                       std::string(JobStatusName(it->second.job.status)));
      }
      running_here = it->second.cell;
    }
  }
  if (running_here != nullptr) {
    CancelRunning(running_here, id, /*stop_arm=*/true);
    return Status::Ok();
  }
  BEHACT_ASSIGN_OR_RETURN(bool cancelled, store_->CancelIfQueued(id, "cancelled before it started"));
  if (cancelled) {
    metrics_->CountJob("cancelled");
    std::lock_guard<std::mutex> lock(mu_);
    NotifyChangeLocked();
    return Status::Ok();
  }
  BEHACT_ASSIGN_OR_RETURN(JobRecord stored, store_->Load(id));
  if (IsTerminal(stored.status)) {
    return FailedPreconditionError("command " + id + " already " + std::string(JobStatusName(stored.status)));
  }
  // Claimed by another gateway (or by this one's worker a moment ago): its lease renewal sees it.
  return store_->RequestCancel(id);
}

StatusOr<DecisionOutcome> Orchestrator::Decide(const std::string& id, int step, const std::string& body) {
  BEHACT_ASSIGN_OR_RETURN(JobRecord job, Get(id));
  if (job.status != JobStatus::kAwaitingOperator) {
    return FailedPreconditionError("command " + id + " is not awaiting the operator (status " +
                                   std::string(JobStatusName(job.status)) + ")");
  }
  const int pending = job.pending.is_object() ? job.pending.value("step", 0) : 0;
  if (step != pending) {
    return NotFoundError("command " + id + " has no pending step " + std::to_string(step) + " (the pending step is " +
                         std::to_string(pending) + ")");
  }
  BEHACT_RETURN_IF_ERROR(ParseOperatorDecision(body).status());
  BEHACT_ASSIGN_OR_RETURN(int64_t decision_id, store_->AddDecision(id, step, body));
  {
    std::lock_guard<std::mutex> lock(mu_);
    ++decision_seq_;
    cv_.notify_all();
  }
  // The running gateway judges it: this one at once, another within its poll interval.
  const auto deadline = Clock::now() + std::chrono::milliseconds(std::max(2000, 8 * options_.poll_interval_ms));
  for (;;) {
    BEHACT_ASSIGN_OR_RETURN(StepDecision d, store_->GetDecision(decision_id));
    if (!d.verdict.empty()) return DecisionOutcome{d.verdict, d.reason, decision_id};
    if (Clock::now() >= deadline) return DecisionOutcome{"submitted", "", decision_id};
    std::unique_lock<std::mutex> lock(mu_);
    cv_.wait_for(lock, std::chrono::milliseconds(20));
  }
}

Status Orchestrator::Interrupt(const std::string& id) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = live_.find(id);
    if (it != live_.end() && it->second.cell != nullptr) {
      const JobRecord& job = it->second.job;
      if (IsTerminal(job.status)) {
        return FailedPreconditionError("command " + id + " already " + std::string(JobStatusName(job.status)));
      }
      if (job.action_source == ActionSource::kExpert) {
        return FailedPreconditionError("command " + id + " takes the expert's actions; only actor jobs are supervised");
      }
      if (!options_.cell_config) {
        return FailedPreconditionError("supervision needs the cell file (the gateway's --cell), which did not load");
      }
      if (!job.supervised) it->second.interrupt_requested = true;
      cv_.notify_all();
      return Status::Ok();
    }
  }
  BEHACT_ASSIGN_OR_RETURN(JobRecord stored, store_->Load(id));
  if (IsTerminal(stored.status)) {
    return FailedPreconditionError("command " + id + " already " + std::string(JobStatusName(stored.status)));
  }
  if (stored.action_source == ActionSource::kExpert) {
    return FailedPreconditionError("command " + id + " takes the expert's actions; only actor jobs are supervised");
  }
  // Queued, or running on another gateway: its lease renewal sees the request.
  return store_->RequestInterrupt(id);
}

StatusOr<std::string> Orchestrator::PendingObservationPng(const std::string& id, int step) {
  std::lock_guard<std::mutex> lock(mu_);
  auto it = live_.find(id);
  if (it == live_.end() || it->second.pending_step != step || it->second.pending_png.empty()) {
    return NotFoundError("no observation of a pending step " + std::to_string(step) + " of command " + id +
                         " on gateway '" + options_.gateway_id + "' (the gateway running the job serves it)");
  }
  return it->second.pending_png;
}

StatusOr<JobRecord> Orchestrator::WaitForUpdate(const std::string& id, int64_t after_version,
                                                std::chrono::milliseconds timeout) {
  const auto deadline = Clock::now() + timeout;
  for (;;) {
    std::unique_lock<std::mutex> lock(mu_);
    const int64_t seq = update_seq_;
    StatusOr<JobRecord> snap = NotFoundError("");
    auto it = live_.find(id);
    if (it != live_.end()) {
      snap = it->second.job;
    } else {
      lock.unlock();
      snap = store_->Load(id);
      lock.lock();
    }
    if (!snap.ok() || snap->version > after_version || IsTerminal(snap->status) || stopping_ ||
        Clock::now() >= deadline) {
      return snap;
    }
    // Changes by other gateways arrive through the lease thread's look at the store; a look
    // every second of its own covers one that a change mark missed.
    auto until = deadline;
    if (store_->shared()) until = std::min(until, Clock::now() + std::chrono::seconds(1));
    cv_.wait_until(lock, until, [&] { return stopping_ || update_seq_ != seq; });
  }
}

int64_t Orchestrator::WaitForAnyUpdate(int64_t after_seq, std::chrono::milliseconds timeout) {
  std::unique_lock<std::mutex> lock(mu_);
  cv_.wait_for(lock, timeout, [&] { return stopping_ || update_seq_ > after_seq; });
  return update_seq_;
}

std::vector<std::string> Orchestrator::RequiredServices() const {
  std::vector<std::string> out = {"brain", "bridge", "arm"};
  if (options_.action_source == ActionSource::kActor) out.push_back("actor");
  // A configured sim is needed by every job: the expert, the scene reset, the success check.
  if (std::any_of(cells_.begin(), cells_.end(), [](const auto& c) { return !c->endpoint.sim.empty(); })) {
    out.push_back("sim");
  }
  if (store_->shared()) out.push_back("database");
  return out;
}

int64_t Orchestrator::queued() const {
  auto n = store_->CountQueued("");
  return n.ok() ? *n : 0;
}

int64_t Orchestrator::running() const {
  std::lock_guard<std::mutex> lock(mu_);
  int64_t n = 0;
  for (const auto& c : cells_) n += c->running_id.empty() ? 0 : 1;
  return n;
}

bool Orchestrator::stopping() const {
  std::lock_guard<std::mutex> lock(mu_);
  return stopping_;
}

void Orchestrator::NotifyChangeLocked() {
  ++update_seq_;
  cv_.notify_all();
}

void Orchestrator::WorkerLoop(Cell* cell) {
  const std::string& name = cell->endpoint.name;
  auto next_error_log = Clock::now();
  for (;;) {
    int64_t seen_submits;
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (stopping_) return;
      seen_submits = submit_seq_;
    }
    StatusOr<std::optional<JobRecord>> claimed = store_->Claim(name, options_.gateway_id, options_.lease_timeout_ms);
    if (!claimed.ok() && Clock::now() >= next_error_log) {
      log::Error("job_claim_failed", {{"cell", name}, {"error", claimed.status().message()}});
      next_error_log = Clock::now() + std::chrono::seconds(10);
    }
    if (!claimed.ok() || !claimed->has_value()) {
      // An idle cell's state in the registry: whether its arm answers (here, so that a dead
      // bridge delays only its own cell).
      if (Clock::now() >= cell->next_probe) {
        cell->next_probe = Clock::now() + std::chrono::milliseconds(options_.cell_probe_interval_ms);
        const Status arm = ProbeArm(cell);
        if (Status s = store_->SetCellHealth(name, arm.ok(), arm.ok() ? "" : arm.message()); !s.ok()) {
          log::Warn("cell_health_write_failed", {{"cell", name}, {"error", s.message()}});
        }
      }
      std::unique_lock<std::mutex> lock(mu_);
      // A local submit wakes the worker at once; other gateways' submits and an expired lease
      // are seen at the next look.
      const auto wait = store_->shared() || !claimed.ok()
                            ? std::chrono::milliseconds(options_.poll_interval_ms)
                            : std::chrono::milliseconds(options_.cell_probe_interval_ms);
      cv_.wait_for(lock, wait, [&] { return stopping_ || submit_seq_ != seen_submits; });
      continue;
    }
    JobRecord job = std::move(**claimed);
    const std::string id = job.id;
    {
      std::lock_guard<std::mutex> lock(mu_);
      Live& live = live_[id];
      live = Live{job, cell, false, "", false, 0, ""};
      cell->running_id = id;
      NotifyChangeLocked();
    }
    log::Info("job_claimed", {{"id", id}, {"cell", name}, {"gateway", options_.gateway_id}});
    try {
      RunJob(cell, id);
    } catch (const std::exception& e) {
      // Nothing in a job may take the gateway down; the job ends with the reason.
      log::Error("job_exception", {{"id", id}, {"what", e.what()}});
      Fail(id, InternalError(std::string("gateway: internal error: ") + e.what()), -1);
    }
    {
      // Before the release: a renewal in flight for this job then sees that it is over (RenewLeases).
      std::lock_guard<std::mutex> lock(mu_);
      cell->running_id.clear();
    }
    if (Status released = store_->Release(name, options_.gateway_id, id); !released.ok()) {
      log::Warn("cell_release_failed", {{"cell", name}, {"id", id}, {"error", released.message()}});
    }
    {
      std::lock_guard<std::mutex> lock(mu_);
      auto it = live_.find(id);
      if (it != live_.end()) {
        it->second.cell = nullptr;
        if (!it->second.store_error.empty()) unsaved_.push_back(it->second.job);
      }
      EvictOldLocked();
      NotifyChangeLocked();
    }
  }
}

void Orchestrator::LeaseLoop() {
  int64_t mark = -1;
  auto next_error_log = Clock::now();
  const auto warn = [&](const char* event, const Status& s) {
    if (Clock::now() < next_error_log) return;
    log::Warn(event, {{"error", s.message()}});
    next_error_log = Clock::now() + std::chrono::seconds(10);
  };
  for (;;) {
    {
      std::unique_lock<std::mutex> lock(mu_);
      cv_.wait_for(lock, std::chrono::milliseconds(options_.poll_interval_ms), [&] { return stopping_; });
      if (stopping_) {
        bool busy = false;
        for (const auto& c : cells_) busy = busy || !c->running_id.empty();
        if (!busy) return;
      }
    }
    RenewLeases();
    auto failed = store_->FailExpiredLeases(options_.gateway_id);
    if (!failed.ok()) {
      warn("lease_expiry_check_failed", failed.status());
    } else if (!failed->empty()) {
      for (const std::string& id : *failed) {
        log::Warn("job_lease_expired", {{"id", id}, {"taken_over_by", options_.gateway_id}});
        metrics_->CountJob("failed");
      }
    }
    // Terminal records the store could not take when they ended.
    std::vector<JobRecord> unsaved;
    {
      std::lock_guard<std::mutex> lock(mu_);
      unsaved.swap(unsaved_);
    }
    for (JobRecord& job : unsaved) {
      Status s = store_->Save(job);
      if (s.ok() || s.code() == StatusCode::kFailedPrecondition) {
        std::lock_guard<std::mutex> lock(mu_);
        auto it = live_.find(job.id);
        // A job another gateway took is read from the store from now on: its record is that one's.
        if (it != live_.end() && s.ok()) it->second.store_error.clear();
        if (it != live_.end() && !s.ok()) live_.erase(it);
        NotifyChangeLocked();
        continue;
      }
      std::lock_guard<std::mutex> lock(mu_);
      unsaved_.push_back(std::move(job));
    }
    if (store_->shared()) {
      auto now_mark = store_->ChangeMark();
      if (now_mark.ok() && *now_mark != mark) {
        mark = *now_mark;
        std::lock_guard<std::mutex> lock(mu_);
        NotifyChangeLocked();
      }
    }
  }
}

void Orchestrator::RenewLeases() {
  std::vector<std::pair<Cell*, std::string>> held;
  {
    std::lock_guard<std::mutex> lock(mu_);
    for (const auto& c : cells_) {
      if (!c->running_id.empty()) held.emplace_back(c.get(), c->running_id);
    }
  }
  for (const auto& [cell, id] : held) {
    StatusOr<LeaseState> lease = store_->Renew(cell->endpoint.name, options_.gateway_id, id, options_.lease_timeout_ms);
    if (!lease.ok()) {
      // The database is away: the job fails at its next step with the store's reason.
      std::lock_guard<std::mutex> lock(mu_);
      auto it = live_.find(id);
      if (it != live_.end() && it->second.store_error.empty()) it->second.store_error = lease.status().message();
      continue;
    }
    {
      // The job ended while its renewal was in flight: its release, not another gateway, took the
      // lease, and the cell may already run the next job, whose arm must not be stopped.
      std::lock_guard<std::mutex> lock(mu_);
      if (cell->running_id != id) continue;
    }
    if (!lease->held) {
      log::Error("job_lease_lost", {{"id", id}, {"cell", cell->endpoint.name}});
      {
        std::lock_guard<std::mutex> lock(mu_);
        auto it = live_.find(id);
        if (it != live_.end()) {
          it->second.store_error = "gateway '" + options_.gateway_id + "' lost its lease on cell '" +
                                   cell->endpoint.name + "'; another gateway took the job";
        }
      }
      CancelRunning(cell, id, /*stop_arm=*/true);
    } else if (lease->cancel_requested) {
      CancelRunning(cell, id, /*stop_arm=*/true);
    } else if (lease->interrupt_requested) {
      std::lock_guard<std::mutex> lock(mu_);
      auto it = live_.find(id);
      if (it != live_.end() && !it->second.job.supervised) it->second.interrupt_requested = true;
    }
  }
}

void Orchestrator::EvictOldLocked() {
  constexpr size_t kKeepFinished = 256;
  while (finished_order_.size() > kKeepFinished) {
    auto it = live_.find(finished_order_.front());
    // A record the store has not taken yet stays readable here.
    if (it != live_.end() && it->second.store_error.empty()) live_.erase(it);
    finished_order_.pop_front();
  }
}

void Orchestrator::Update(const std::string& id, const std::function<void(JobRecord&)>& fn) {
  std::lock_guard<std::mutex> lock(mu_);
  auto it = live_.find(id);
  if (it == live_.end()) return;
  JobRecord& job = it->second.job;
  bool was_terminal = IsTerminal(job.status);
  fn(job);
  ++job.version;
  job.updated_ms = NowMs();
  Status saved = store_->Save(job);
  if (!saved.ok()) {
    log::Error("job_store_write_failed", {{"id", id}, {"error", saved.message()}});
    if (it->second.store_error.empty()) it->second.store_error = saved.message();
  } else if (saved.ok() && it->second.store_error.rfind("job store", 0) == 0) {
    it->second.store_error.clear();  // the database is back
  }
  if (!was_terminal && IsTerminal(job.status)) {
    finished_order_.push_back(id);
    metrics_->CountJob(std::string(JobStatusName(job.status)));
    metrics_->job_seconds().Observe((job.updated_ms - job.created_ms) / 1000.0);
    log::Info("job_finished",
              {{"id", id}, {"status", std::string(JobStatusName(job.status))}, {"error", job.error.message}});
  }
  NotifyChangeLocked();
}

bool Orchestrator::CancelRequested(const std::string& id) {
  std::lock_guard<std::mutex> lock(mu_);
  auto it = live_.find(id);
  return it != live_.end() && it->second.cancel_requested;
}

std::string Orchestrator::StoreError(const std::string& id) {
  std::lock_guard<std::mutex> lock(mu_);
  auto it = live_.find(id);
  return it == live_.end() ? std::string() : it->second.store_error;
}

void Orchestrator::FinishCancelled(const std::string& id, const std::string& message) {
  Finalize(id, [&](JobRecord& job) {
    if (IsTerminal(job.status)) return;
    job.status = JobStatus::kCancelled;
    job.error = {"cancelled", message};
    for (StepRecord& s : job.steps) {
      if (s.status == StepStatus::kPending || s.status == StepStatus::kRunning) s.status = StepStatus::kCancelled;
    }
  });
}

void Orchestrator::Fail(const std::string& id, const Status& status, int step_index) {
  Fail(id, ErrorInfo::FromStatus(status), step_index);
}

void Orchestrator::Fail(const std::string& id, const ErrorInfo& err, int step_index) {
  Finalize(id, [&](JobRecord& job) {
    job.status = JobStatus::kFailed;
    job.error = err;
    if (step_index >= 0 && step_index < static_cast<int>(job.steps.size())) {
      job.steps[step_index].status = StepStatus::kFailed;
      job.steps[step_index].error = err;
    }
    // A terminal job has no step still waiting: what never ran is skipped.
    for (StepRecord& s : job.steps) {
      if (s.status == StepStatus::kPending) s.status = StepStatus::kSkipped;
    }
  });
}

void Orchestrator::Finalize(const std::string& id, const std::function<void(JobRecord&)>& terminal) {
  JobRecord ending;
  Cell* cell = nullptr;
  {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = live_.find(id);
    if (it != live_.end() && it->second.cell != nullptr && it->second.cell->recording_id == id) {
      cell = it->second.cell;
      cell->recording_id.clear();  // taken by this call alone
      ending = it->second.job;
    }
  }
  if (cell == nullptr) return Update(id, terminal);
  terminal(ending);
  const Status closed = StopRecording(cell, ending);
  Update(id, [&](JobRecord& job) {
    terminal(job);
    if (!closed.ok()) job.recording_error = closed.message();
  });
}

Status Orchestrator::StopRecording(Cell* cell, const JobRecord& job) {
  v1::StopRecordingRequest req;
  v1::RecordingAnnotation* a = req.add_annotations();
  a->set_topic("/behact/job");
  a->set_json(DumpJson(JobToJson(job)));
  v1::RecordingAnnotation* p = req.add_annotations();
  p->set_topic("/behact/plan");
  p->set_json(DumpJson(
      nlohmann::json{{"text", job.text}, {"planner", job.planner}, {"behaviors", job.behaviors}, {"plan", job.plan}}));
  grpc::ClientContext ctx;
  SetDeadline(&ctx, options_.recording_deadline_ms);
  v1::StopRecordingResponse resp;
  const grpc::Status s = cell->clients->bridge->StopRecording(&ctx, req, &resp);
  if (!s.ok()) {
    log::Error("job_recording_failed", {{"id", job.id}, {"error", s.error_message()}});
    return ServiceError("bridge", "StopRecording", s, options_.recording_deadline_ms);
  }
  log::Info("job_recorded",
            {{"id", job.id}, {"path", resp.path()}, {"messages", resp.messages()}, {"bytes", resp.bytes()}});
  return Status::Ok();
}

Status Orchestrator::ProbeSim(Cell* cell) {
  if (!cell->clients->sim_ch) return Status::Ok();
  std::string why;
  if (CheckHealth(cell->clients->sim_ch, options_.health_deadline_ms, &why)) return Status::Ok();
  return UnavailableError("sim: not answering (" + why + ")");
}

void Orchestrator::RememberFrame(Cell* cell, const void* observe_response) {
  std::lock_guard<std::mutex> lock(cell->camera_mu);
  RememberFrameLocked(cell, observe_response);
}

void Orchestrator::RememberFrameLocked(Cell* cell, const void* observe_response) {
  const auto& resp = *static_cast<const v1::ObserveResponse*>(observe_response);
  if (resp.observation().frames_size() == 0) return;
  const v1::RgbdFrame& f = resp.observation().frames(0);
  cell->camera_rgb.assign(f.rgb().begin(), f.rgb().end());
  cell->camera_width = static_cast<int>(f.intrinsics().width());
  cell->camera_height = static_cast<int>(f.intrinsics().height());
  cell->camera_name = f.camera_name();
  cell->camera_stamp_ns = f.stamp_ns();
  cell->camera_dirty = true;
}

StatusOr<PlanResult> Orchestrator::Plan(const std::string& text) {
  BEHACT_RETURN_IF_ERROR(ValidateText(text));
  grpc::ClientContext ctx;
  SetDeadline(&ctx, options_.plan_deadline_ms);
  v1::PlanRequest req;
  req.set_command(text);
  v1::PlanResponse resp;
  auto t0 = Clock::now();
  grpc::Status s = cells_.front()->clients->brain->Plan(&ctx, req, &resp);
  metrics_->plan_seconds().Observe(MsSince(t0) / 1000.0);
  if (!s.ok()) {
    if (s.error_code() == grpc::StatusCode::INVALID_ARGUMENT) return InvalidArgumentError(s.error_message());
    metrics_->CountServiceFailure("brain");
    return ServiceError("brain", "Plan", s, options_.plan_deadline_ms);
  }
  return PlanFromProto(resp);
}

StatusOr<nlohmann::json> Orchestrator::ListBehaviors() {
  grpc::ClientContext ctx;
  SetDeadline(&ctx, options_.plan_deadline_ms);
  v1::ListBehaviorsRequest req;
  v1::ListBehaviorsResponse resp;
  grpc::Status s = cells_.front()->clients->brain->ListBehaviors(&ctx, req, &resp);
  if (!s.ok()) {
    metrics_->CountServiceFailure("brain");
    return ServiceError("brain", "ListBehaviors", s, options_.plan_deadline_ms);
  }
  nlohmann::json out = nlohmann::json::array();
  for (const auto& b : resp.behaviors()) {
    out.push_back({{"name", b.name()}, {"effect", b.effect()}, {"restrictions", b.restrictions()}});
  }
  return out;
}

namespace {

/// A failed knowledge-base call `rpc`: the brain's answers about the caller's document (a
/// malformed one, a taken name, an unknown id) keep their code and message; anything else is the
/// brain failing, counted and named as such.
Status KnowledgeCallError(const grpc::Status& s, const char* rpc, Metrics* metrics, int deadline_ms) {
  if (s.error_code() == grpc::StatusCode::INVALID_ARGUMENT || s.error_code() == grpc::StatusCode::ALREADY_EXISTS ||
      s.error_code() == grpc::StatusCode::NOT_FOUND) {
    return Status(static_cast<StatusCode>(s.error_code()), s.error_message());
  }
  metrics->CountServiceFailure("brain");
  return ServiceError("brain", rpc, s, deadline_ms);
}

}  // namespace

StatusOr<std::string> Orchestrator::AddDocument(const KnowledgeDocument& document) {
  grpc::ClientContext ctx;
  SetDeadline(&ctx, options_.plan_deadline_ms);
  v1::AddDocumentRequest req;
  v1::Document* d = req.mutable_document();
  d->set_id(document.id);
  d->set_kind(document.kind);
  d->set_text(document.text);
  d->set_command(document.command);
  for (const std::string& b : document.behaviors) d->add_behaviors(b);
  v1::AddDocumentResponse resp;
  grpc::Status s = cells_.front()->clients->brain->AddDocument(&ctx, req, &resp);
  if (!s.ok()) return KnowledgeCallError(s, "AddDocument", metrics_, options_.plan_deadline_ms);
  log::Info("knowledge_added", {{"id", resp.id()}, {"kind", document.kind}, {"command", document.command}});
  return resp.id();
}

StatusOr<std::vector<KnowledgeDocument>> Orchestrator::ListDocuments(const std::string& kind) {
  grpc::ClientContext ctx;
  SetDeadline(&ctx, options_.plan_deadline_ms);
  v1::ListDocumentsRequest req;
  req.set_kind(kind);
  v1::ListDocumentsResponse resp;
  grpc::Status s = cells_.front()->clients->brain->ListDocuments(&ctx, req, &resp);
  if (!s.ok()) return KnowledgeCallError(s, "ListDocuments", metrics_, options_.plan_deadline_ms);
  std::vector<KnowledgeDocument> out;
  out.reserve(resp.documents_size());
  for (const v1::Document& d : resp.documents()) {
    out.push_back({d.id(), d.kind(), d.text(), d.command(), {d.behaviors().begin(), d.behaviors().end()}});
  }
  return out;
}

Status Orchestrator::RemoveDocument(const std::string& id) {
  grpc::ClientContext ctx;
  SetDeadline(&ctx, options_.plan_deadline_ms);
  v1::RemoveDocumentRequest req;
  req.set_id(id);
  v1::RemoveDocumentResponse resp;
  grpc::Status s = cells_.front()->clients->brain->RemoveDocument(&ctx, req, &resp);
  if (!s.ok()) return KnowledgeCallError(s, "RemoveDocument", metrics_, options_.plan_deadline_ms);
  log::Info("knowledge_removed", {{"id", id}});
  return Status::Ok();
}

StatusOr<CameraImage> Orchestrator::LatestCamera(const std::string& cell_name) {
  Cell* cell = FindCell(cell_name);
  if (cell == nullptr) return NotFoundError("this gateway drives no cell named '" + cell_name + "'");
  std::lock_guard<std::mutex> lock(cell->camera_mu);
  const bool fresh = Clock::now() - cell->camera_time < std::chrono::milliseconds(200);
  if (!cell->camera_dirty && fresh && !cell->camera_cache.png.empty()) return cell->camera_cache;
  if (!cell->camera_dirty || !fresh) {
    // Ask the bridge for a current frame (between jobs nobody else does).
    grpc::ClientContext ctx;
    SetDeadline(&ctx, 1000);
    v1::ObserveRequest req;
    v1::ObserveResponse resp;
    grpc::Status s = cell->clients->bridge->Observe(&ctx, req, &resp);
    if (s.ok() && resp.observation().frames_size() > 0) {
      RememberFrameLocked(cell, &resp);
    } else if (cell->camera_rgb.empty()) {
      if (!s.ok()) return ServiceError("bridge", "Observe", s, 1000);
      return UnavailableError("bridge: Observe returned no camera frames");
    }
  }
  if (cell->camera_dirty) {
    BEHACT_ASSIGN_OR_RETURN(std::string png, EncodeRgbPng(cell->camera_rgb, cell->camera_width, cell->camera_height));
    cell->camera_cache = CameraImage{std::move(png), cell->camera_name, cell->camera_stamp_ns};
    cell->camera_dirty = false;
    cell->camera_time = Clock::now();
  }
  return cell->camera_cache;
}

std::map<std::string, bool> Orchestrator::ServiceHealth() {
  std::map<std::string, bool> out;
  const int ms = options_.health_deadline_ms;
  const Clients& shared = *cells_.front()->clients;
  out["brain"] = CheckHealth(shared.brain_ch, ms, nullptr);
  out["actor"] = CheckHealth(shared.actor_ch, ms, nullptr);
  const bool one = cells_.size() == 1;
  out["bridge"] = out["arm"] = false;
  for (const auto& c : cells_) {
    const bool bridge = CheckHealth(c->clients->bridge_ch, ms, nullptr);
    // The arm behind the bridge: Observe succeeds only with fresh joint states and a current
    // frame from every camera, so a stopped simulator or driver shows here, not at the first job.
    const bool arm = bridge && ProbeArm(c.get()).ok();
    out["bridge"] = out["bridge"] || bridge;
    out["arm"] = out["arm"] || arm;
    const std::string prefix = c->endpoint.name + "/";
    if (!one) {
      out[prefix + "bridge"] = bridge;
      out[prefix + "arm"] = arm;
    }
    if (c->clients->sim_ch) {
      const bool sim = CheckHealth(c->clients->sim_ch, ms, nullptr);
      out["sim"] = (out.count("sim") && out["sim"]) || sim;
      if (!one) out[prefix + "sim"] = sim;
    }
  }
  if (store_->shared()) out["database"] = store_->Ping().ok();
  return out;
}

Status Orchestrator::ProbeArm(Cell* cell) {
  grpc::ClientContext ctx;
  SetDeadline(&ctx, options_.health_deadline_ms);
  v1::ObserveResponse resp;
  const grpc::Status s = cell->clients->bridge->Observe(&ctx, v1::ObserveRequest(), &resp);
  if (!s.ok()) return ServiceError("bridge", "Observe", s, options_.health_deadline_ms);
  RememberFrame(cell, &resp);
  return Status::Ok();
}

StatusOr<std::vector<BridgeDrop>> Orchestrator::BridgeSampleDrops() {
  std::vector<BridgeDrop> drops;
  Status first_error;
  bool any = false;
  for (const auto& c : cells_) {
    grpc::ClientContext ctx;
    SetDeadline(&ctx, options_.health_deadline_ms);
    v1::BridgeStats stats;
    grpc::Status s = c->clients->bridge->GetStats(&ctx, v1::GetStatsRequest(), &stats);
    if (!s.ok()) {
      if (first_error.ok()) first_error = ServiceError("bridge", "GetStats", s, options_.health_deadline_ms);
      continue;
    }
    any = true;
    for (const v1::SampleDrop& d : stats.drops()) drops.push_back({d.topic(), d.reason(), d.count()});
  }
  if (!any) return first_error;
  return drops;
}

nlohmann::json PlanDetailJson(const PlanResult& plan) {
  nlohmann::json d = nlohmann::json::object();
  if (plan.feasible) {
    d["confidence"] = plan.confidence;
    d["rationale"] = plan.rationale;
    if (!plan.fallback_reason.empty()) d["fallback_reason"] = plan.fallback_reason;
  } else {
    d["candidates"] = plan.candidates;
  }
  if (!plan.not_understood.empty()) d["not_understood"] = plan.not_understood;
  return d;
}

}  // namespace behact::gateway
