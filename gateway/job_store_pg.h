#pragma once
/// Job records in PostgreSQL (over pg::Connection, services/common/postgres.h), for gateways
/// that share one database or keep it off the gateway's machine. Same contracts as
/// SqliteJobStore (gateway/job_store.h); the tables `jobs`, `steps` and `cells` have the SQLite
/// schema's columns. Claims lock the cell and the job with FOR UPDATE SKIP LOCKED, so gateways
/// claiming together never wait for each other, and leases are timed by the database's clock.
///
/// Schema: versioned migrations, applied at Open in order, each in one transaction holding a
/// fixed advisory lock (so gateways starting together do not race) and recorded in
/// `schema_migrations(version, applied_at)`; an up-to-date database gets none.
///
/// Thread safety: every method may be called from any thread (one connection behind a mutex).
///
/// Failure modes: a malformed URL is INVALID_ARGUMENT; a server that cannot be reached at Open
/// is UNAVAILABLE within the URL's connect_timeout (5 s unless the URL sets one). A connection
/// lost later fails that call with UNAVAILABLE ("connection lost: ..."); the next call resets the
/// connection once before failing again, so no call waits longer than one connect. TCP
/// keepalives and a TCP user timeout (unless the URL sets them) end a call on a silent network
/// within about 30 s. Messages name the database as postgresql://HOST:PORT/DATABASE and never
/// contain the password.

#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "gateway/job_store.h"

namespace behact::pg {
class Connection;
}  // namespace behact::pg

namespace behact::gateway {

class PgJobStore final : public JobStore {
 public:
  /// The schema version the migrations bring a database to (the newest row of schema_migrations).
  static constexpr int kSchemaVersion = 3;

  /// Connects to `url` (postgresql://[USER[:PASSWORD]@]HOST[:PORT]/DATABASE[?OPTION=VALUE...],
  /// libpq's URI form; postgres:// too) and applies the migrations it lacks.
  static StatusOr<std::unique_ptr<JobStore>> Open(const std::string& url);
  ~PgJobStore() override;
  PgJobStore(const PgJobStore&) = delete;
  PgJobStore& operator=(const PgJobStore&) = delete;

  bool shared() const override { return true; }
  Status Ping() override;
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
  explicit PgJobStore(std::unique_ptr<pg::Connection> conn);

  std::mutex mu_;
  std::unique_ptr<pg::Connection> conn_;  // guarded by mu_; owner "job store"
};

}  // namespace behact::gateway
