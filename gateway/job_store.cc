#include "gateway/job_store.h"

#include <sqlite3.h>

#include <cstdlib>
#include <set>
#include <utility>

#include "gateway/job_store_pg.h"
#include "services/common/config.h"
#include "services/common/sqlite_statement.h"

namespace behact::gateway {
namespace {

constexpr const char* kSchema = R"sql(
CREATE TABLE IF NOT EXISTS jobs (
  id TEXT PRIMARY KEY,
  text TEXT NOT NULL,
  dry_run INTEGER NOT NULL,
  action_source TEXT NOT NULL,
  status TEXT NOT NULL,
  planner TEXT NOT NULL,
  behaviors TEXT NOT NULL,
  error_code TEXT NOT NULL,
  error_message TEXT NOT NULL,
  check_json TEXT NOT NULL,
  created_ms INTEGER NOT NULL,
  updated_ms INTEGER NOT NULL
);
CREATE INDEX IF NOT EXISTS jobs_by_created ON jobs(created_ms);
CREATE TABLE IF NOT EXISTS steps (
  job_id TEXT NOT NULL REFERENCES jobs(id) ON DELETE CASCADE,
  idx INTEGER NOT NULL,
  behavior TEXT NOT NULL,
  status TEXT NOT NULL,
  action TEXT NOT NULL,
  timings TEXT NOT NULL,
  result TEXT NOT NULL,
  error_code TEXT NOT NULL,
  error_message TEXT NOT NULL,
  PRIMARY KEY (job_id, idx)
);
)sql";

// RAII prepared statement.
using Stmt = sqlite::Statement;

nlohmann::json ParseOrNull(const std::string& s) {
  if (s.empty()) return nullptr;
  return nlohmann::json::parse(s, nullptr, /*allow_exceptions=*/false);
}

std::string DumpOrEmpty(const nlohmann::json& j) { return j.is_null() ? std::string() : DumpJson(j); }

int64_t ParseInt(const std::string& s) { return std::strtoll(s.c_str(), nullptr, 10); }

}  // namespace

namespace job_rows {

std::vector<std::string> JobColumns(const JobRecord& job) {
  return {job.id,
          job.text,
          job.dry_run ? "1" : "0",
          std::string(ActionSourceName(job.action_source)),
          std::string(JobStatusName(job.status)),
          job.planner,
          DumpJson(nlohmann::json(job.behaviors)),
          job.error.code,
          job.error.message,
          DumpOrEmpty(job.check),
          std::to_string(job.created_ms),
          std::to_string(job.updated_ms),
          std::string(ConditioningName(job.conditioning)),
          std::to_string(job.requested_steps),
          DumpOrEmpty(job.plan),
          job.recording,
          job.recording_error};
}

JobRecord JobFromColumns(std::vector<std::string> c) {
  c.resize(kJobColumnCount);
  JobRecord job;
  job.id = c[0];
  job.text = c[1];
  job.dry_run = c[2] == "t" || ParseInt(c[2]) != 0;
  job.action_source = ParseActionSource(c[3]).value_or(ActionSource::kActor);
  job.status = ParseJobStatus(c[4]).value_or(JobStatus::kFailed);
  job.planner = c[5];
  nlohmann::json behaviors = ParseOrNull(c[6]);
  if (behaviors.is_array()) {
    for (const auto& b : behaviors) {
      if (b.is_string()) job.behaviors.push_back(b.get<std::string>());
    }
  }
  job.error = {c[7], c[8]};
  job.check = ParseOrNull(c[9]);
  job.created_ms = ParseInt(c[10]);
  job.updated_ms = ParseInt(c[11]);
  job.conditioning = ParseConditioning(c[12]).value_or(Conditioning::kBehavior);
  job.requested_steps = static_cast<int>(ParseInt(c[13]));
  job.plan = ParseOrNull(c[14]);
  job.recording = c[15];
  job.recording_error = c[16];
  return job;
}

std::vector<std::string> StepColumns(const StepRecord& step) {
  return {step.behavior,
          std::string(StepStatusName(step.status)),
          DumpOrEmpty(step.action),
          DumpJson(step.timings_ms),
          DumpOrEmpty(step.result),
          step.error.code,
          step.error.message};
}

StepRecord StepFromColumns(std::vector<std::string> c) {
  c.resize(kStepColumnCount);
  StepRecord step;
  step.behavior = c[0];
  step.status = ParseStepStatus(c[1]).value_or(StepStatus::kFailed);
  step.action = ParseOrNull(c[2]);
  step.timings_ms = ParseOrNull(c[3]);
  if (!step.timings_ms.is_object()) step.timings_ms = nlohmann::json::object();
  step.result = ParseOrNull(c[4]);
  step.error = {c[5], c[6]};
  return step;
}

}  // namespace job_rows

bool IsPostgresUrl(const std::string& location) {
  return location.rfind("postgresql://", 0) == 0 || location.rfind("postgres://", 0) == 0;
}

StatusOr<std::unique_ptr<JobStore>> OpenJobStore(const std::string& location) {
  if (IsPostgresUrl(location)) return PgJobStore::Open(location);
  return SqliteJobStore::Open(location);
}

std::string JobStoreName(const std::string& location) {
  return IsPostgresUrl(location) ? PostgresUrlName(location) : location;
}

StatusOr<std::unique_ptr<JobStore>> SqliteJobStore::Open(const std::string& path) {
  sqlite3* db = nullptr;
  int rc =
      sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX, nullptr);
  if (rc != SQLITE_OK) {
    std::string msg = db ? sqlite3_errmsg(db) : "out of memory";
    sqlite3_close(db);
    return InternalError("job store " + path + ": cannot open: " + msg);
  }
  std::unique_ptr<SqliteJobStore> store(new SqliteJobStore(db, path));
  sqlite3_busy_timeout(db, 2000);
  BEHACT_RETURN_IF_ERROR(store->Exec("PRAGMA journal_mode=WAL;"));
  BEHACT_RETURN_IF_ERROR(store->Exec("PRAGMA synchronous=NORMAL;"));
  BEHACT_RETURN_IF_ERROR(store->Exec("PRAGMA foreign_keys=ON;"));
  BEHACT_RETURN_IF_ERROR(store->Exec(kSchema));
  BEHACT_RETURN_IF_ERROR(store->AddMissingColumns());
  return std::unique_ptr<JobStore>(std::move(store));
}

SqliteJobStore::~SqliteJobStore() { sqlite3_close(db_); }

Status SqliteJobStore::Exec(const char* sql) {
  char* err = nullptr;
  if (sqlite3_exec(db_, sql, nullptr, nullptr, &err) != SQLITE_OK) {
    std::string msg = err ? err : "unknown error";
    sqlite3_free(err);
    return InternalError("job store " + path_ + ": " + msg);
  }
  return Status::Ok();
}

Status SqliteJobStore::AddMissingColumns() {
  // Columns added after the first schema; databases written before them still open.
  std::set<std::string> columns;
  {
    Stmt s(db_, "PRAGMA table_info(jobs)");
    if (!s.ok()) return InternalError("job store " + path_ + ": " + sqlite3_errmsg(db_));
    while (s.Step() == SQLITE_ROW) columns.insert(s.ColText(1));
  }
  const std::pair<const char*, const char*> added[] = {
      {"conditioning", "ALTER TABLE jobs ADD COLUMN conditioning TEXT NOT NULL DEFAULT 'behavior';"},
      {"requested_steps", "ALTER TABLE jobs ADD COLUMN requested_steps INTEGER NOT NULL DEFAULT 0;"},
      {"plan_json", "ALTER TABLE jobs ADD COLUMN plan_json TEXT NOT NULL DEFAULT '';"},
      {"recording", "ALTER TABLE jobs ADD COLUMN recording TEXT NOT NULL DEFAULT '';"},
      {"recording_error", "ALTER TABLE jobs ADD COLUMN recording_error TEXT NOT NULL DEFAULT '';"},
  };
  for (const auto& [name, sql] : added) {
    if (!columns.count(name)) BEHACT_RETURN_IF_ERROR(Exec(sql));
  }
  return Status::Ok();
}

Status SqliteJobStore::Save(const JobRecord& job) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(Exec("BEGIN IMMEDIATE;"));
  auto fail = [&](const char* what) {
    std::string msg = sqlite3_errmsg(db_);
    (void)Exec("ROLLBACK;");
    return InternalError("job store " + path_ + ": " + what + ": " + msg);
  };
  {
    // Integers go in as decimal text; the INTEGER columns' affinity stores them as integers.
    Stmt s(db_, (std::string("INSERT OR REPLACE INTO jobs (") + job_rows::kJobColumns +
                 ") VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)")
                    .c_str());
    if (!s.ok()) return fail("prepare job");
    const std::vector<std::string> columns = job_rows::JobColumns(job);
    for (size_t i = 0; i < columns.size(); ++i) s.Text(static_cast<int>(i) + 1, columns[i]);
    if (s.Step() != SQLITE_DONE) return fail("write job");
  }
  {
    Stmt d(db_, "DELETE FROM steps WHERE job_id = ?");
    if (!d.ok()) return fail("prepare steps");
    d.Text(1, job.id);
    if (d.Step() != SQLITE_DONE) return fail("clear steps");
  }
  Stmt ins(db_,
           (std::string("INSERT INTO steps (job_id, idx, ") + job_rows::kStepColumns + ") VALUES (?,?,?,?,?,?,?,?,?)")
               .c_str());
  if (!ins.ok()) return fail("prepare step");
  for (size_t i = 0; i < job.steps.size(); ++i) {
    sqlite3_reset(ins.get());
    ins.Text(1, job.id);
    ins.Int(2, static_cast<int64_t>(i));
    const std::vector<std::string> columns = job_rows::StepColumns(job.steps[i]);
    for (size_t c = 0; c < columns.size(); ++c) ins.Text(static_cast<int>(c) + 3, columns[c]);
    if (ins.Step() != SQLITE_DONE) return fail("write step");
  }
  if (sqlite3_exec(db_, "COMMIT;", nullptr, nullptr, nullptr) != SQLITE_OK) return fail("commit");
  return Status::Ok();
}

StatusOr<JobRecord> SqliteJobStore::LoadLocked(const std::string& id) {
  Stmt s(db_, (std::string("SELECT ") + job_rows::kJobColumns + " FROM jobs WHERE id = ?").c_str());
  if (!s.ok()) return InternalError("job store " + path_ + ": " + sqlite3_errmsg(db_));
  s.Text(1, id);
  int rc = s.Step();
  if (rc == SQLITE_DONE) return NotFoundError("no command with id '" + id + "'");
  if (rc != SQLITE_ROW) return InternalError("job store " + path_ + ": " + sqlite3_errmsg(db_));
  std::vector<std::string> columns(job_rows::kJobColumnCount);
  for (size_t i = 0; i < columns.size(); ++i) columns[i] = s.ColText(static_cast<int>(i));
  JobRecord job = job_rows::JobFromColumns(std::move(columns));

  Stmt st(db_, (std::string("SELECT ") + job_rows::kStepColumns + " FROM steps WHERE job_id = ? ORDER BY idx").c_str());
  if (!st.ok()) return InternalError("job store " + path_ + ": " + sqlite3_errmsg(db_));
  st.Text(1, id);
  while ((rc = st.Step()) == SQLITE_ROW) {
    std::vector<std::string> step(job_rows::kStepColumnCount);
    for (size_t i = 0; i < step.size(); ++i) step[i] = st.ColText(static_cast<int>(i));
    job.steps.push_back(job_rows::StepFromColumns(std::move(step)));
  }
  if (rc != SQLITE_DONE) return InternalError("job store " + path_ + ": " + sqlite3_errmsg(db_));
  return job;
}

StatusOr<JobRecord> SqliteJobStore::Load(const std::string& id) {
  std::lock_guard<std::mutex> lock(mu_);
  return LoadLocked(id);
}

StatusOr<std::vector<JobRecord>> SqliteJobStore::List(int limit) {
  std::lock_guard<std::mutex> lock(mu_);
  std::vector<std::string> ids;
  {
    Stmt s(db_, "SELECT id FROM jobs ORDER BY created_ms DESC, rowid DESC LIMIT ?");
    if (!s.ok()) return InternalError("job store " + path_ + ": " + sqlite3_errmsg(db_));
    s.Int(1, limit);
    while (s.Step() == SQLITE_ROW) ids.push_back(s.ColText(0));
  }
  std::vector<JobRecord> jobs;
  for (const std::string& id : ids) {
    BEHACT_ASSIGN_OR_RETURN(JobRecord job, LoadLocked(id));
    jobs.push_back(std::move(job));
  }
  return jobs;
}

StatusOr<int> SqliteJobStore::MarkInFlightFailed(const std::string& reason) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(Exec("BEGIN IMMEDIATE;"));
  auto fail = [&](const char* what) -> Status {
    std::string msg = sqlite3_errmsg(db_);
    (void)Exec("ROLLBACK;");
    return InternalError("job store " + path_ + ": " + what + ": " + msg);
  };
  const char* kInFlight = "('queued','planning','executing')";
  {
    Stmt s(db_, (std::string("UPDATE steps SET status = 'failed', error_code = 'aborted', error_message = ? "
                             "WHERE status = 'running' AND job_id IN (SELECT id FROM jobs WHERE status IN ") +
                 kInFlight + ")")
                    .c_str());
    if (!s.ok()) return fail("prepare");
    s.Text(1, reason);
    if (s.Step() != SQLITE_DONE) return fail("mark steps");
  }
  {
    // The steps that never ran end skipped, as after any failed step.
    Stmt s(db_, (std::string("UPDATE steps SET status = 'skipped' WHERE status = 'pending' AND job_id IN "
                             "(SELECT id FROM jobs WHERE status IN ") +
                 kInFlight + ")")
                    .c_str());
    if (!s.ok()) return fail("prepare");
    if (s.Step() != SQLITE_DONE) return fail("mark pending steps");
  }
  int marked = 0;
  {
    Stmt s(db_, (std::string("UPDATE jobs SET status = 'failed', error_code = 'aborted', error_message = ?, "
                             "updated_ms = ? WHERE status IN ") +
                 kInFlight)
                    .c_str());
    if (!s.ok()) return fail("prepare");
    s.Text(1, reason);
    s.Int(2, NowMs());
    if (s.Step() != SQLITE_DONE) return fail("mark jobs");
    marked = sqlite3_changes(db_);
  }
  if (sqlite3_exec(db_, "COMMIT;", nullptr, nullptr, nullptr) != SQLITE_OK) return fail("commit");
  return marked;
}

}  // namespace behact::gateway
