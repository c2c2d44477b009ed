#pragma once
/// Durable job records, the job queue and the cell registry. JobStore is the interface the
/// orchestrator writes through; two implementations: SqliteJobStore (a local file, the default,
/// for one gateway) and PgJobStore (PostgreSQL, gateway/job_store_pg.h, shared by a fleet of
/// gateways). OpenJobStore picks one by the location's form. Every call is one transaction: a job
/// and all of its steps are written together or not at all. Implementations are thread-safe.
///
/// The queue is the `queued` jobs without a gateway, oldest first. A gateway's worker for a cell
/// takes the next one with Claim, which also leases the cell to the gateway: one job per cell at a
/// time, and a job is claimed once. The holder renews the lease (Renew) while the job runs and
/// releases it at the end (Release). A lease not renewed within its timeout has expired: any
/// gateway's FailExpiredLeases (or its next Claim of that cell) fails the job with a reason naming
/// the gateway that stopped and takes it over, after which the old holder's writes are refused.
///
/// Failure modes: I/O or schema errors come back as INTERNAL / DATA_LOSS statuses, an unreachable
/// server as UNAVAILABLE; messages name the database (never a password).

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "gateway/job.h"
#include "services/common/status.h"

struct sqlite3;

namespace behact::gateway {

/// A cell as the registry keeps it: an arm with its bridge (and simulator, when simulated), and
/// who holds it now.
struct CellRecord {
  std::string name;
  std::string bridge;  ///< HOST:PORT of its robot bridge
  std::string sim;     ///< HOST:PORT of its SimControl; "" for a real arm
  std::string job_id;  ///< the job holding the cell; "" when free
  std::string gateway;  ///< the gateway holding the lease; "" when free
  int64_t lease_until_ms = 0;
  /// The job holds the cell and its lease has not expired (by the database's clock).
  bool busy = false;
  /// The last health probe of the arm, by any gateway that drives the cell.
  bool arm_ok = true;
  std::string arm_error;
  int64_t probed_ms = 0;
};

/// What a lease renewal found.
struct LeaseState {
  bool held = false;              ///< false: the lease expired and another gateway took the job
  bool cancel_requested = false;  ///< a gateway was asked to cancel the job (RequestCancel)
  bool interrupt_requested = false;  ///< a gateway was asked to supervise it (RequestInterrupt)
};

/// An operator's decision on a supervised job's pending step, as any gateway stored it for the
/// gateway running the job (table `step_decisions`).
struct StepDecision {
  int64_t id = 0;
  std::string job_id;
  int step = 0;          ///< 1-based, as the job's `pending.step`
  std::string decision;  ///< the request body, JSON text
  /// "" until the running gateway looked at it, then "accepted" or "refused".
  std::string verdict;
  std::string reason;  ///< why it was refused
};

class JobStore {
 public:
  virtual ~JobStore() = default;

  /// True when other gateways may use the same database (their changes arrive only through it).
  virtual bool shared() const = 0;
  /// OK while the database answers.
  virtual Status Ping() = 0;

  /// Inserts the job, or replaces it and all its steps, atomically. A job another gateway has
  /// taken (the stored `gateway` is set and differs from `job.gateway`) is left as it is:
  /// FAILED_PRECONDITION naming that gateway.
  virtual Status Save(const JobRecord& job) = 0;
  /// NOT_FOUND for an unknown id.
  virtual StatusOr<JobRecord> Load(const std::string& id) = 0;
  /// The most recent jobs, newest first.
  virtual StatusOr<std::vector<JobRecord>> List(int limit) = 0;
  /// Marks every job that is not terminal as failed with `reason` (code "aborted"), and
  /// its running step as failed, and frees every cell; returns how many jobs were marked. Called
  /// on start-up by the one gateway of an unshared database.
  virtual StatusOr<int> MarkInFlightFailed(const std::string& reason) = 0;

  /// Jobs waiting in the queue; `cell` non-empty: only those asking for that cell.
  virtual StatusOr<int> CountQueued(const std::string& cell) = 0;
  /// Takes the oldest queued job that `cell` may run (one asking for it or for any cell) for
  /// `gateway`, when the cell is free, and leases the cell for `lease_ms`. The job comes back
  /// with its cell, gateway and version set; nullopt when the cell is busy or no job waits. A cell
  /// whose lease expired is freed first (its job failed as by FailExpiredLeases).
  virtual StatusOr<std::optional<JobRecord>> Claim(const std::string& cell, const std::string& gateway,
                                                   int lease_ms) = 0;
  /// Extends `gateway`'s lease on `cell` for `job_id` by `lease_ms` from now.
  virtual StatusOr<LeaseState> Renew(const std::string& cell, const std::string& gateway, const std::string& job_id,
                                     int lease_ms) = 0;
  /// Frees `cell` when `gateway` still holds it for `job_id`.
  virtual Status Release(const std::string& cell, const std::string& gateway, const std::string& job_id) = 0;
  /// Fails every job whose cell lease expired (code "aborted", the message naming the gateway that
  /// stopped renewing it, the cell and `gateway`, which takes it over) and frees those cells;
  /// returns the ids of the jobs failed.
  virtual StatusOr<std::vector<std::string>> FailExpiredLeases(const std::string& gateway) = 0;
  /// Cancels the job when it is still queued and unclaimed (error "cancelled", `message`); false
  /// when it is not (claimed, finished or unknown).
  virtual StatusOr<bool> CancelIfQueued(const std::string& id, const std::string& message) = 0;
  /// Cancels every queued, unclaimed job with `message`; returns their ids.
  virtual StatusOr<std::vector<std::string>> CancelQueued(const std::string& message) = 0;
  /// Asks the gateway running the job to cancel it (it sees the request when it renews its lease).
  virtual Status RequestCancel(const std::string& id) = 0;
  /// Asks the gateway running the job to supervise it from its next step on (seen at its
  /// lease renewal, as a cancel request is).
  virtual Status RequestInterrupt(const std::string& id) = 0;
  /// Stores an operator's decision on step `step` of job `job_id`; returns its id.
  virtual StatusOr<int64_t> AddDecision(const std::string& job_id, int step, const std::string& decision) = 0;
  /// The oldest decision on that step no gateway has judged yet; nullopt when none.
  virtual StatusOr<std::optional<StepDecision>> NextDecision(const std::string& job_id, int step) = 0;
  /// Records the running gateway's verdict ("accepted" or "refused") on decision `id`.
  virtual Status SetDecisionVerdict(int64_t id, const std::string& verdict, const std::string& reason) = 0;
  /// NOT_FOUND for an unknown id.
  virtual StatusOr<StepDecision> GetDecision(int64_t id) = 0;
  /// A value that changes whenever any job changes, by any gateway.
  virtual StatusOr<int64_t> ChangeMark() = 0;

  /// Adds the cell, or updates its bridge and sim addresses; its lease is kept.
  virtual Status RegisterCell(const CellRecord& cell) = 0;
  /// Records the outcome of a health probe of the cell's arm.
  virtual Status SetCellHealth(const std::string& name, bool ok, const std::string& error) = 0;
  /// Every registered cell, by name.
  virtual StatusOr<std::vector<CellRecord>> ListCells() = 0;
};

/// Opens the store at `location`: a URL starting with `postgresql://` or `postgres://` is a
/// PostgreSQL database (PgJobStore::Open), anything else a SQLite path (SqliteJobStore::Open,
/// ":memory:" included).
StatusOr<std::unique_ptr<JobStore>> OpenJobStore(const std::string& location);

/// The error message of a job whose cell lease expired: names the gateway that stopped, the cell,
/// how long ago the lease ran out and `taker`, the gateway that failed the job.
std::string ExpiredLeaseMessage(const CellRecord& cell, const std::string& taker, int64_t now_ms);

/// True when OpenJobStore takes `location` as a PostgreSQL URL (pg::IsPostgresUrl).
bool IsPostgresUrl(const std::string& location);

/// How messages and logs name `location`: a SQLite path as given, a PostgreSQL URL as
/// postgresql://HOST:PORT/DATABASE (no user, no password).
std::string JobStoreName(const std::string& location);

/// The one text encoding of job and step rows, for JobStore implementations: both stores keep
/// these columns, written and read through these functions. JSON is kept as text, "" for null;
/// enums by name; integers in decimal; dry_run "1"/"0" (read back, "t" counts as true too, as
/// PostgreSQL's boolean prints it). Unknown enum names read as actor, failed, behavior.
namespace job_rows {

/// The `jobs` table's columns in the order of JobColumns.
inline constexpr char kJobColumns[] =
    "id, text, dry_run, action_source, status, planner, behaviors, error_code, error_message, check_json, "
    "created_ms, updated_ms, conditioning, requested_steps, plan_json, recording, recording_error, cell, gateway, "
    "version, supervised, pending_json, corrected_steps, corrections_error";
inline constexpr size_t kJobColumnCount = 24;
/// The `steps` table's columns after (job_id, idx), in the order of StepColumns.
inline constexpr char kStepColumns[] = "behavior, status, action, timings, result, error_code, error_message";
inline constexpr size_t kStepColumnCount = 7;

std::vector<std::string> JobColumns(const JobRecord& job);
/// The job a row holds, without its steps; missing trailing columns read as "".
JobRecord JobFromColumns(std::vector<std::string> columns);
std::vector<std::string> StepColumns(const StepRecord& step);
StepRecord StepFromColumns(std::vector<std::string> columns);
/// "text = EXCLUDED.text, ..." for every column of kJobColumns but id: an upsert's assignments.
std::string UpsertAssignments();
/// The VALUES list of one job row: "?,?,...", or "$1, $2, ..." when `numbered` (PostgreSQL).
std::string JobPlaceholders(bool numbered);

}  // namespace job_rows

/// Job records in SQLite (WAL journal); one connection behind a mutex.
class SqliteJobStore final : public JobStore {
 public:
  /// Opens (creating when missing) the database at `path`; ":memory:" for a private one.
  /// Columns added to the schema after a database was written are added on open.
  static StatusOr<std::unique_ptr<JobStore>> Open(const std::string& path);
  ~SqliteJobStore() override;
  SqliteJobStore(const SqliteJobStore&) = delete;
  SqliteJobStore& operator=(const SqliteJobStore&) = delete;

  bool shared() const override { return false; }
  Status Ping() override { return Status::Ok(); }
  Status Save(const JobRecord& job) override;
  StatusOr<JobRecord> Load(const std::string& id) override;
  StatusOr<std::vector<JobRecord>> List(int limit) override;
  StatusOr<int> MarkInFlightFailed(const std::string& reason) override;
  StatusOr<int> CountQueued(const std::string& cell) override;
  StatusOr<std::optional<JobRecord>> Claim(const std::string& cell, const std::string& gateway, int lease_ms) override;
  StatusOr<LeaseState> Renew(const std::string& cell, const std::string& gateway, const std::string& job_id,
                             int lease_ms) override;
  Status Release(const std::string& cell, const std::string& gateway, const std::string& job_id) override;
  StatusOr<std::vector<std::string>> FailExpiredLeases(const std::string& gateway) override;
  StatusOr<bool> CancelIfQueued(const std::string& id, const std::string& message) override;
  StatusOr<std::vector<std::string>> CancelQueued(const std::string& message) override;
  Status RequestCancel(const std::string& id) override;
  Status RequestInterrupt(const std::string& id) override;
  StatusOr<int64_t> AddDecision(const std::string& job_id, int step, const std::string& decision) override;
  StatusOr<std::optional<StepDecision>> NextDecision(const std::string& job_id, int step) override;
  Status SetDecisionVerdict(int64_t id, const std::string& verdict, const std::string& reason) override;
  StatusOr<StepDecision> GetDecision(int64_t id) override;
  StatusOr<int64_t> ChangeMark() override;
  Status RegisterCell(const CellRecord& cell) override;
  Status SetCellHealth(const std::string& name, bool ok, const std::string& error) override;
  StatusOr<std::vector<CellRecord>> ListCells() override;

 private:
  SqliteJobStore(sqlite3* db, std::string path) : db_(db), path_(std::move(path)) {}
  Status Exec(const char* sql);
  Status AddMissingColumns();
  StatusOr<JobRecord> LoadLocked(const std::string& id);
  // Runs `body` in one BEGIN IMMEDIATE transaction (rolled back when it fails). Call with mu_ held.
  Status InTransaction(const std::function<Status()>& body);
  // Fails the job (when not terminal) and frees its cell, as one lease's expiry. Call in a transaction.
  Status FailExpiredLocked(const CellRecord& cell, const std::string& gateway, std::vector<std::string>* failed);
  // Every cell, or the one named `name` (none when it is not registered).
  StatusOr<std::vector<CellRecord>> ListCellsLocked(const std::string& name);
  Status Error(const std::string& what);  // INTERNAL with SQLite's message

  std::mutex mu_;
  sqlite3* db_;  // guarded by mu_
  std::string path_;
};

}  // namespace behact::gateway
