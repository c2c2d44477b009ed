#include "gateway/job_store_pg.h"

#include <cstdint>
#include <iterator>
#include <map>
#include <utility>

#include "services/common/postgres.h"

namespace behact::gateway {
namespace {

// The schema, as versioned migrations applied in order; each database records the versions it
// has in schema_migrations. Append new versions; never edit one that has shipped. Each script is
// constant SQL (no values), run as one transaction.
constexpr pg::Migration kMigrations[] = {
    {1, R"sql(
CREATE TABLE jobs (
  id text PRIMARY KEY,
  text text NOT NULL,
  dry_run boolean NOT NULL,
  action_source text NOT NULL,
  status text NOT NULL,
  planner text NOT NULL,
  behaviors text NOT NULL,
  error_code text NOT NULL,
  error_message text NOT NULL,
  check_json text NOT NULL,
  created_ms bigint NOT NULL,
  updated_ms bigint NOT NULL,
  conditioning text NOT NULL DEFAULT 'behavior',
  requested_steps integer NOT NULL DEFAULT 0,
  plan_json text NOT NULL DEFAULT '',
  recording text NOT NULL DEFAULT '',
  recording_error text NOT NULL DEFAULT ''
);
CREATE INDEX jobs_by_created ON jobs (created_ms DESC, id DESC);
CREATE TABLE steps (
  job_id text NOT NULL REFERENCES jobs (id) ON DELETE CASCADE,
  idx integer NOT NULL,
  behavior text NOT NULL,
  status text NOT NULL,
  action text NOT NULL,
  timings text NOT NULL,
  result text NOT NULL,
  error_code text NOT NULL,
  error_message text NOT NULL,
  PRIMARY KEY (job_id, idx)
);
)sql"},
    {2, R"sql(
ALTER TABLE jobs ADD COLUMN cell text NOT NULL DEFAULT '';
ALTER TABLE jobs ADD COLUMN gateway text NOT NULL DEFAULT '';
ALTER TABLE jobs ADD COLUMN version bigint NOT NULL DEFAULT 0;
ALTER TABLE jobs ADD COLUMN cancel_requested boolean NOT NULL DEFAULT false;
ALTER TABLE jobs ADD COLUMN seq bigint GENERATED ALWAYS AS IDENTITY;
ALTER TABLE jobs ADD COLUMN change_seq bigint NOT NULL DEFAULT 0;
CREATE SEQUENCE job_changes;
CREATE INDEX jobs_queue ON jobs (status, gateway, seq);
CREATE INDEX jobs_by_change ON jobs (change_seq);
CREATE TABLE cells (
  name text PRIMARY KEY,
  bridge text NOT NULL,
  sim text NOT NULL DEFAULT '',
  job_id text NOT NULL DEFAULT '',
  gateway text NOT NULL DEFAULT '',
  lease_until_ms bigint NOT NULL DEFAULT 0,
  arm_ok boolean NOT NULL DEFAULT true,
  arm_error text NOT NULL DEFAULT '',
  probed_ms bigint NOT NULL DEFAULT 0
);
)sql"},
    {3, R"sql(
ALTER TABLE jobs ADD COLUMN supervised boolean NOT NULL DEFAULT false;
ALTER TABLE jobs ADD COLUMN pending_json text NOT NULL DEFAULT '';
ALTER TABLE jobs ADD COLUMN corrected_steps integer NOT NULL DEFAULT 0;
ALTER TABLE jobs ADD COLUMN corrections_error text NOT NULL DEFAULT '';
ALTER TABLE jobs ADD COLUMN interrupt_requested boolean NOT NULL DEFAULT false;
CREATE TABLE step_decisions (
  id bigint GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
  job_id text NOT NULL,
  step integer NOT NULL,
  decision text NOT NULL,
  verdict text NOT NULL DEFAULT '',
  reason text NOT NULL DEFAULT '',
  created_ms bigint NOT NULL
);
CREATE INDEX step_decisions_by_step ON step_decisions (job_id, step, id);
)sql"},
};
static_assert(kMigrations[std::size(kMigrations) - 1].version == PgJobStore::kSchemaVersion);

// pg_advisory_xact_lock's key while migrating ("behactmg" in ASCII): the same for every gateway.
constexpr int64_t kMigrationLockKey = 0x6265686163746d67;

constexpr char kInFlight[] = "('queued','planning','executing','awaiting_operator')";

// The database's clock in milliseconds since the epoch: every lease is timed by it, so that the
// gateways' clocks need not agree.
constexpr char kNowMs[] = "(extract(epoch from clock_timestamp()) * 1000)::bigint";

constexpr char kCellColumns[] =
    "name, bridge, sim, job_id, gateway, lease_until_ms, arm_ok, arm_error, probed_ms, "
    "(job_id <> '' AND lease_until_ms >= (extract(epoch from clock_timestamp()) * 1000)::bigint), "
    "(extract(epoch from clock_timestamp()) * 1000)::bigint";

// The jobs `jobs_sql` selects (job_rows::kJobColumns), each with the steps `steps_sql` selects
// (job_id, then job_rows::kStepColumns, ordered by job and idx), read in one snapshot.
// ReadJobs' body, inside a transaction the caller holds.
StatusOr<std::vector<JobRecord>> ReadJobsIn(pg::Connection& conn, const std::string& jobs_sql,
                                            const std::string& steps_sql, const std::vector<std::string>& params) {
  std::vector<JobRecord> jobs;
  {
    BEHACT_ASSIGN_OR_RETURN(pg::Result rows, conn.Exec("read jobs", jobs_sql, params));
    std::map<std::string, size_t> index;
    for (int row = 0; row < rows.rows(); ++row) {
      std::vector<std::string> columns(static_cast<size_t>(rows.columns()));
      for (size_t c = 0; c < columns.size(); ++c) columns[c] = rows.Text(row, static_cast<int>(c));
      jobs.push_back(job_rows::JobFromColumns(std::move(columns)));
      index[jobs.back().id] = jobs.size() - 1;
    }
    if (jobs.empty()) return jobs;
    BEHACT_ASSIGN_OR_RETURN(pg::Result steps, conn.Exec("read steps", steps_sql, params));
    for (int row = 0; row < steps.rows(); ++row) {
      auto it = index.find(steps.Text(row, 0));
      if (it == index.end()) continue;
      std::vector<std::string> columns(static_cast<size_t>(steps.columns()) - 1);
      for (size_t c = 0; c < columns.size(); ++c) columns[c] = steps.Text(row, static_cast<int>(c) + 1);
      jobs[it->second].steps.push_back(job_rows::StepFromColumns(std::move(columns)));
    }
  }
  return jobs;
}

StatusOr<std::vector<JobRecord>> ReadJobs(pg::Connection& conn, const std::string& jobs_sql,
                                          const std::string& steps_sql, const std::vector<std::string>& params) {
  std::vector<JobRecord> jobs;
  BEHACT_RETURN_IF_ERROR(conn.InTransaction("BEGIN ISOLATION LEVEL REPEATABLE READ READ ONLY", [&]() -> Status {
    BEHACT_ASSIGN_OR_RETURN(jobs, ReadJobsIn(conn, jobs_sql, steps_sql, params));
    return Status::Ok();
  }));
  return jobs;
}

StatusOr<JobRecord> LoadIn(pg::Connection& conn, const std::string& id) {
  BEHACT_ASSIGN_OR_RETURN(
      std::vector<JobRecord> jobs,
      ReadJobsIn(conn, std::string("SELECT ") + job_rows::kJobColumns + " FROM jobs WHERE id = $1",
                 std::string("SELECT job_id, ") + job_rows::kStepColumns + " FROM steps WHERE job_id = $1 ORDER BY idx",
                 {id}));
  if (jobs.empty()) return NotFoundError("no command with id '" + id + "'");
  return std::move(jobs.front());
}

std::vector<CellRecord> CellsFrom(const pg::Result& r, int64_t* now_ms) {
  std::vector<CellRecord> out;
  for (int row = 0; row < r.rows(); ++row) {
    CellRecord c;
    c.name = r.Text(row, 0);
    c.bridge = r.Text(row, 1);
    c.sim = r.Text(row, 2);
    c.job_id = r.Text(row, 3);
    c.gateway = r.Text(row, 4);
    c.lease_until_ms = r.Int(row, 5);
    c.arm_ok = r.Text(row, 6) == "t";
    c.arm_error = r.Text(row, 7);
    c.probed_ms = r.Int(row, 8);
    c.busy = r.Text(row, 9) == "t";
    if (now_ms != nullptr) *now_ms = r.Int(row, 10);
    out.push_back(std::move(c));
  }
  return out;
}

// Fails the job of `cell`, whose lease expired, and frees the cell; inside a transaction.
Status FailExpiredIn(pg::Connection& conn, const CellRecord& cell, int64_t now_ms, const std::string& gateway,
                     std::vector<std::string>* failed) {
  const std::string reason = ExpiredLeaseMessage(cell, gateway, now_ms);
  BEHACT_RETURN_IF_ERROR(conn.Exec("fail steps",
                                   "UPDATE steps SET status = 'failed', error_code = 'aborted', error_message = $2 "
                                   "WHERE job_id = $1 AND status = 'running'",
                                   {cell.job_id, reason})
                             .status());
  BEHACT_RETURN_IF_ERROR(conn.Exec("skip steps",
                                   "UPDATE steps SET status = 'skipped' WHERE job_id = $1 AND status = 'pending'",
                                   {cell.job_id})
                             .status());
  BEHACT_ASSIGN_OR_RETURN(
      pg::Result jobs,
      conn.Exec(
          "fail job",
          std::string("UPDATE jobs SET status = 'failed', error_code = 'aborted', error_message = $2, gateway = $3, "
                      "version = version + 1, updated_ms = $4, change_seq = nextval('job_changes') "
                      "WHERE id = $1 AND status IN ") +
              kInFlight,
          {cell.job_id, reason, gateway, std::to_string(NowMs())}));
  if (jobs.Affected() > 0) failed->push_back(cell.job_id);
  return conn
      .Exec("free cell",
            "UPDATE cells SET job_id = '', gateway = '', lease_until_ms = 0 WHERE name = $1 AND job_id = $2",
            {cell.name, cell.job_id})
      .status();
}

}  // namespace

PgJobStore::PgJobStore(std::unique_ptr<pg::Connection> conn) : conn_(std::move(conn)) {}

PgJobStore::~PgJobStore() = default;

StatusOr<std::unique_ptr<JobStore>> PgJobStore::Open(const std::string& url) {
  BEHACT_ASSIGN_OR_RETURN(std::unique_ptr<pg::Connection> conn, pg::Connection::Open(url, "job store"));
  std::unique_ptr<PgJobStore> store(new PgJobStore(std::move(conn)));
  {
    std::lock_guard<std::mutex> lock(store->mu_);
    BEHACT_RETURN_IF_ERROR(store->conn_->Migrate({std::begin(kMigrations), std::end(kMigrations)}, kMigrationLockKey,
                                                 "schema_migrations"));
  }
  return std::unique_ptr<JobStore>(std::move(store));
}

Status PgJobStore::Save(const JobRecord& job) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(conn_->EnsureConnected());
  // The guard in the WHERE clause leaves a job another gateway took as it is (0 rows).
  static const std::string upsert_job =
      std::string("INSERT INTO jobs (") + job_rows::kJobColumns +
      ", change_seq) VALUES (" + job_rows::JobPlaceholders(true) + ", nextval('job_changes')) ON CONFLICT (id) DO UPDATE SET " +
      job_rows::UpsertAssignments() +
      ", change_seq = EXCLUDED.change_seq WHERE jobs.gateway = '' OR jobs.gateway = EXCLUDED.gateway";
  const std::string insert_step = std::string("INSERT INTO steps (job_id, idx, ") + job_rows::kStepColumns +
                                  ") VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9)";
  return conn_->InTransaction("BEGIN", [&]() -> Status {
    BEHACT_ASSIGN_OR_RETURN(pg::Result written, conn_->Exec("write job", upsert_job, job_rows::JobColumns(job)));
    if (written.Affected() == 0) {
      BEHACT_ASSIGN_OR_RETURN(pg::Result holder,
                              conn_->Exec("read job", "SELECT gateway FROM jobs WHERE id = $1", {job.id}));
      return FailedPreconditionError("command " + job.id + " belongs to gateway '" +
                                     (holder.rows() > 0 ? holder.Text(0, 0) : std::string("?")) + "' now");
    }
    BEHACT_RETURN_IF_ERROR(conn_->Exec("clear steps", "DELETE FROM steps WHERE job_id = $1", {job.id}).status());
    for (size_t i = 0; i < job.steps.size(); ++i) {
      std::vector<std::string> params = {job.id, std::to_string(i)};
      for (std::string& column : job_rows::StepColumns(job.steps[i])) params.push_back(std::move(column));
      BEHACT_RETURN_IF_ERROR(conn_->Exec("write step", insert_step, params).status());
    }
    return Status::Ok();
  });
}

StatusOr<JobRecord> PgJobStore::Load(const std::string& id) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(conn_->EnsureConnected());
  JobRecord job;
  BEHACT_RETURN_IF_ERROR(conn_->InTransaction("BEGIN ISOLATION LEVEL REPEATABLE READ READ ONLY", [&]() -> Status {
    BEHACT_ASSIGN_OR_RETURN(job, LoadIn(*conn_, id));
    return Status::Ok();
  }));
  return job;
}

StatusOr<std::vector<JobRecord>> PgJobStore::List(int limit) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(conn_->EnsureConnected());
  // A negative limit lists every job, as SQLite's LIMIT does.
  const std::string newest =
      "FROM jobs ORDER BY created_ms DESC, id DESC LIMIT CASE WHEN $1::bigint < 0 THEN NULL ELSE $1::bigint END";
  return ReadJobs(*conn_, std::string("SELECT ") + job_rows::kJobColumns + " " + newest,
                  std::string("SELECT s.job_id, ") + job_rows::kStepColumns + " FROM steps s JOIN (SELECT id " +
                      newest + ") newest ON newest.id = s.job_id ORDER BY s.job_id, s.idx",
                  {std::to_string(limit)});
}

StatusOr<int> PgJobStore::MarkInFlightFailed(const std::string& reason) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(conn_->EnsureConnected());
  const std::string in_flight_jobs = std::string("(SELECT id FROM jobs WHERE status IN ") + kInFlight + ")";
  int marked = 0;
  BEHACT_RETURN_IF_ERROR(conn_->InTransaction("BEGIN", [&]() -> Status {
    BEHACT_RETURN_IF_ERROR(conn_
                               ->Exec("mark steps",
                                      "UPDATE steps SET status = 'failed', error_code = 'aborted', error_message = $1 "
                                      "WHERE status = 'running' AND job_id IN " +
                                          in_flight_jobs,
                                      {reason})
                               .status());
    // The steps that never ran end skipped, as after any failed step.
    BEHACT_RETURN_IF_ERROR(
        conn_
            ->Exec("mark pending steps",
                   "UPDATE steps SET status = 'skipped' WHERE status = 'pending' AND job_id IN " + in_flight_jobs)
            .status());
    BEHACT_ASSIGN_OR_RETURN(
        pg::Result jobs,
        conn_->Exec("mark jobs",
                    std::string("UPDATE jobs SET status = 'failed', error_code = 'aborted', error_message = $1, "
                                "updated_ms = $2 WHERE status IN ") +
                        kInFlight,
                    {reason, std::to_string(NowMs())}));
    marked = jobs.Affected();
    return conn_->Exec("free cells", "UPDATE cells SET job_id = '', gateway = '', lease_until_ms = 0").status();
  }));
  return marked;
}

Status PgJobStore::Ping() {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(conn_->EnsureConnected());
  return conn_->Exec("ping", "SELECT 1").status();
}

StatusOr<int> PgJobStore::CountQueued(const std::string& cell) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(conn_->EnsureConnected());
  BEHACT_ASSIGN_OR_RETURN(pg::Result r,
                          conn_->Exec("count queued",
                                      "SELECT count(*) FROM jobs WHERE status = 'queued' AND gateway = '' AND "
                                      "($1 = '' OR cell = $1)",
                                      {cell}));
  return static_cast<int>(r.Int(0, 0));
}

StatusOr<std::optional<JobRecord>> PgJobStore::Claim(const std::string& cell, const std::string& gateway,
                                                    int lease_ms) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(conn_->EnsureConnected());
  std::optional<JobRecord> claimed;
  BEHACT_RETURN_IF_ERROR(conn_->InTransaction("BEGIN", [&]() -> Status {
    // A cell another gateway is claiming right now is skipped, not waited for.
    BEHACT_ASSIGN_OR_RETURN(pg::Result row, conn_->Exec("lock cell",
                                                        std::string("SELECT ") + kCellColumns +
                                                            " FROM cells WHERE name = $1 FOR UPDATE SKIP LOCKED",
                                                        {cell}));
    if (row.rows() == 0) {
      BEHACT_ASSIGN_OR_RETURN(pg::Result exists,
                              conn_->Exec("find cell", "SELECT 1 FROM cells WHERE name = $1", {cell}));
      if (exists.rows() == 0) return NotFoundError("no cell named '" + cell + "' is registered");
      return Status::Ok();
    }
    int64_t now = 0;
    const CellRecord c = CellsFrom(row, &now).front();
    if (c.busy) return Status::Ok();
    std::vector<std::string> failed;
    if (!c.job_id.empty()) BEHACT_RETURN_IF_ERROR(FailExpiredIn(*conn_, c, now, gateway, &failed));
    BEHACT_ASSIGN_OR_RETURN(
        pg::Result next,
        conn_->Exec("read queue",
                    "SELECT id FROM jobs WHERE status = 'queued' AND gateway = '' AND (cell = '' OR cell = $1) "
                    "ORDER BY created_ms, seq LIMIT 1 FOR UPDATE SKIP LOCKED",
                    {cell}));
    if (next.rows() == 0) return Status::Ok();
    const std::string id = next.Text(0, 0);
    BEHACT_RETURN_IF_ERROR(
        conn_
            ->Exec("claim job",
                   "UPDATE jobs SET cell = $2, gateway = $3, version = version + 1, updated_ms = $4, "
                   "change_seq = nextval('job_changes') WHERE id = $1",
                   {id, cell, gateway, std::to_string(NowMs())})
            .status());
    BEHACT_RETURN_IF_ERROR(conn_
                               ->Exec("lease cell",
                                      std::string("UPDATE cells SET job_id = $2, gateway = $3, lease_until_ms = ") +
                                          kNowMs + " + $4::bigint WHERE name = $1",
                                      {cell, id, gateway, std::to_string(lease_ms)})
                               .status());
    BEHACT_ASSIGN_OR_RETURN(JobRecord job, LoadIn(*conn_, id));
    claimed = std::move(job);
    return Status::Ok();
  }));
  return claimed;
}

StatusOr<LeaseState> PgJobStore::Renew(const std::string& cell, const std::string& gateway, const std::string& job_id,
                                       int lease_ms) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(conn_->EnsureConnected());
  BEHACT_ASSIGN_OR_RETURN(pg::Result r,
                          conn_->Exec("renew lease",
                                      std::string("UPDATE cells SET lease_until_ms = ") + kNowMs +
                                          " + $4::bigint WHERE name = $1 AND gateway = $2 AND job_id = $3 "
                                          "RETURNING (SELECT cancel_requested FROM jobs WHERE id = $3), "
                                          "(SELECT interrupt_requested FROM jobs WHERE id = $3)",
                                      {cell, gateway, job_id, std::to_string(lease_ms)}));
  LeaseState state;
  state.held = r.rows() == 1;
  if (state.held) {
    state.cancel_requested = r.Text(0, 0) == "t";
    state.interrupt_requested = r.Text(0, 1) == "t";
  } else {
    BEHACT_ASSIGN_OR_RETURN(pg::Result c,
                            conn_->Exec("read job", "SELECT cancel_requested FROM jobs WHERE id = $1", {job_id}));
    state.cancel_requested = c.rows() == 1 && c.Text(0, 0) == "t";
  }
  return state;
}

Status PgJobStore::Release(const std::string& cell, const std::string& gateway, const std::string& job_id) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(conn_->EnsureConnected());
  return conn_
      ->Exec("release cell",
             "UPDATE cells SET job_id = '', gateway = '', lease_until_ms = 0 WHERE name = $1 AND gateway = $2 AND "
             "job_id = $3",
             {cell, gateway, job_id})
      .status();
}

StatusOr<std::vector<std::string>> PgJobStore::FailExpiredLeases(const std::string& gateway) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(conn_->EnsureConnected());
  std::vector<std::string> failed;
  BEHACT_RETURN_IF_ERROR(conn_->InTransaction("BEGIN", [&]() -> Status {
    BEHACT_ASSIGN_OR_RETURN(
        pg::Result rows, conn_->Exec("find expired leases", std::string("SELECT ") + kCellColumns +
                                                                " FROM cells WHERE job_id <> '' AND lease_until_ms < " +
                                                                kNowMs + " FOR UPDATE SKIP LOCKED"));
    int64_t now = 0;
    for (const CellRecord& c : CellsFrom(rows, &now)) {
      BEHACT_RETURN_IF_ERROR(FailExpiredIn(*conn_, c, now, gateway, &failed));
    }
    return Status::Ok();
  }));
  return failed;
}

StatusOr<bool> PgJobStore::CancelIfQueued(const std::string& id, const std::string& message) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(conn_->EnsureConnected());
  BEHACT_ASSIGN_OR_RETURN(
      pg::Result r, conn_->Exec("cancel job",
                                "UPDATE jobs SET status = 'cancelled', error_code = 'cancelled', error_message = $2, "
                                "version = version + 1, updated_ms = $3, change_seq = nextval('job_changes') "
                                "WHERE id = $1 AND status = 'queued' AND gateway = ''",
                                {id, message, std::to_string(NowMs())}));
  return r.Affected() == 1;
}

StatusOr<std::vector<std::string>> PgJobStore::CancelQueued(const std::string& message) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(conn_->EnsureConnected());
  BEHACT_ASSIGN_OR_RETURN(
      pg::Result r, conn_->Exec("cancel queued",
                                "UPDATE jobs SET status = 'cancelled', error_code = 'cancelled', error_message = $1, "
                                "version = version + 1, updated_ms = $2, change_seq = nextval('job_changes') "
                                "WHERE status = 'queued' AND gateway = '' RETURNING id",
                                {message, std::to_string(NowMs())}));
  std::vector<std::string> ids;
  for (int i = 0; i < r.rows(); ++i) ids.push_back(r.Text(i, 0));
  return ids;
}

Status PgJobStore::RequestCancel(const std::string& id) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(conn_->EnsureConnected());
  return conn_->Exec("request cancel", "UPDATE jobs SET cancel_requested = true WHERE id = $1", {id}).status();
}

Status PgJobStore::RequestInterrupt(const std::string& id) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(conn_->EnsureConnected());
  return conn_->Exec("request interrupt", "UPDATE jobs SET interrupt_requested = true WHERE id = $1", {id}).status();
}

StatusOr<int64_t> PgJobStore::AddDecision(const std::string& job_id, int step, const std::string& decision) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(conn_->EnsureConnected());
  BEHACT_ASSIGN_OR_RETURN(pg::Result r,
                          conn_->Exec("store decision",
                                      std::string("INSERT INTO step_decisions (job_id, step, decision, created_ms) "
                                                  "VALUES ($1, $2, $3, ") +
                                          kNowMs + ") RETURNING id",
                                      {job_id, std::to_string(step), decision}));
  return r.Int(0, 0);
}

StatusOr<std::optional<StepDecision>> PgJobStore::NextDecision(const std::string& job_id, int step) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(conn_->EnsureConnected());
  BEHACT_ASSIGN_OR_RETURN(pg::Result r, conn_->Exec("read decision",
                                                    "SELECT id, decision FROM step_decisions WHERE job_id = $1 AND "
                                                    "step = $2 AND verdict = '' ORDER BY id LIMIT 1",
                                                    {job_id, std::to_string(step)}));
  if (r.rows() == 0) return std::optional<StepDecision>();
  StepDecision d;
  d.id = r.Int(0, 0);
  d.job_id = job_id;
  d.step = step;
  d.decision = r.Text(0, 1);
  return std::optional<StepDecision>(std::move(d));
}

Status PgJobStore::SetDecisionVerdict(int64_t id, const std::string& verdict, const std::string& reason) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(conn_->EnsureConnected());
  return conn_
      ->Exec("judge decision", "UPDATE step_decisions SET verdict = $2, reason = $3 WHERE id = $1",
             {std::to_string(id), verdict, reason})
      .status();
}

StatusOr<StepDecision> PgJobStore::GetDecision(int64_t id) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(conn_->EnsureConnected());
  BEHACT_ASSIGN_OR_RETURN(
      pg::Result r, conn_->Exec("read decision",
                                "SELECT job_id, step, decision, verdict, reason FROM step_decisions WHERE id = $1",
                                {std::to_string(id)}));
  if (r.rows() == 0) return NotFoundError("no decision " + std::to_string(id));
  StepDecision d;
  d.id = id;
  d.job_id = r.Text(0, 0);
  d.step = static_cast<int>(r.Int(0, 1));
  d.decision = r.Text(0, 2);
  d.verdict = r.Text(0, 3);
  d.reason = r.Text(0, 4);
  return d;
}

StatusOr<int64_t> PgJobStore::ChangeMark() {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(conn_->EnsureConnected());
  BEHACT_ASSIGN_OR_RETURN(pg::Result r,
                          conn_->Exec("read change mark", "SELECT coalesce(max(change_seq), 0) FROM jobs"));
  return r.Int(0, 0);
}

Status PgJobStore::RegisterCell(const CellRecord& cell) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(conn_->EnsureConnected());
  return conn_
      ->Exec("register cell",
             "INSERT INTO cells (name, bridge, sim) VALUES ($1, $2, $3) ON CONFLICT (name) DO UPDATE SET "
             "bridge = EXCLUDED.bridge, sim = EXCLUDED.sim",
             {cell.name, cell.bridge, cell.sim})
      .status();
}

Status PgJobStore::SetCellHealth(const std::string& name, bool ok, const std::string& error) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(conn_->EnsureConnected());
  return conn_
      ->Exec("cell health",
             std::string("UPDATE cells SET arm_ok = $2, arm_error = $3, probed_ms = ") + kNowMs + " WHERE name = $1",
             {name, ok ? "true" : "false", error})
      .status();
}

StatusOr<std::vector<CellRecord>> PgJobStore::ListCells() {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(conn_->EnsureConnected());
  BEHACT_ASSIGN_OR_RETURN(
      pg::Result r, conn_->Exec("read cells", std::string("SELECT ") + kCellColumns + " FROM cells ORDER BY name"));
  return CellsFrom(r, nullptr);
}

}  // namespace behact::gateway
