#pragma once
/// Durable job records. JobStore is the interface the orchestrator writes through; two
/// implementations: SqliteJobStore (a local file, the default) and PgJobStore (PostgreSQL,
/// gateway/job_store_pg.h). OpenJobStore picks one by the location's form. Every Save is one
/// transaction: a job and all of its steps are written together or not at all. Implementations
/// are thread-safe. Failure modes: I/O or schema errors come back as INTERNAL / DATA_LOSS
/// statuses, an unreachable server as UNAVAILABLE; messages name the database (never a password).

#include <cstddef>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "gateway/job.h"
#include "services/common/status.h"

struct sqlite3;

namespace behact::gateway {

class JobStore {
 public:
  virtual ~JobStore() = default;

  /// Inserts or replaces the job and all its steps atomically.
  virtual Status Save(const JobRecord& job) = 0;
  /// NOT_FOUND for an unknown id.
  virtual StatusOr<JobRecord> Load(const std::string& id) = 0;
  /// The most recent jobs, newest first.
  virtual StatusOr<std::vector<JobRecord>> List(int limit) = 0;
  /// Marks every job that is not terminal as failed with `reason` (code "aborted"), and
  /// its running step as failed; returns how many jobs were marked. Called on start-up.
  virtual StatusOr<int> MarkInFlightFailed(const std::string& reason) = 0;
};

/// Opens the store at `location`: a URL starting with `postgresql://` or `postgres://` is a
/// PostgreSQL database (PgJobStore::Open), anything else a SQLite path (SqliteJobStore::Open,
/// ":memory:" included).
StatusOr<std::unique_ptr<JobStore>> OpenJobStore(const std::string& location);

/// True when OpenJobStore takes `location` as a PostgreSQL URL.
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
    "created_ms, updated_ms, conditioning, requested_steps, plan_json, recording, recording_error";
inline constexpr size_t kJobColumnCount = 17;
/// The `steps` table's columns after (job_id, idx), in the order of StepColumns.
inline constexpr char kStepColumns[] = "behavior, status, action, timings, result, error_code, error_message";
inline constexpr size_t kStepColumnCount = 7;

std::vector<std::string> JobColumns(const JobRecord& job);
/// The job a row holds, without its steps; missing trailing columns read as "".
JobRecord JobFromColumns(std::vector<std::string> columns);
std::vector<std::string> StepColumns(const StepRecord& step);
StepRecord StepFromColumns(std::vector<std::string> columns);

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

  Status Save(const JobRecord& job) override;
  StatusOr<JobRecord> Load(const std::string& id) override;
  StatusOr<std::vector<JobRecord>> List(int limit) override;
  StatusOr<int> MarkInFlightFailed(const std::string& reason) override;

 private:
  SqliteJobStore(sqlite3* db, std::string path) : db_(db), path_(std::move(path)) {}
  Status Exec(const char* sql);
  Status AddMissingColumns();
  StatusOr<JobRecord> LoadLocked(const std::string& id);

  std::mutex mu_;
  sqlite3* db_;  // guarded by mu_
  std::string path_;
};

}  // namespace behact::gateway
