#include "gateway/job_store.h"

#include <sqlite3.h>

#include <set>
#include <utility>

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

}  // namespace

StatusOr<std::unique_ptr<JobStore>> JobStore::Open(const std::string& path) {
  sqlite3* db = nullptr;
  int rc =
      sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX, nullptr);
  if (rc != SQLITE_OK) {
    std::string msg = db ? sqlite3_errmsg(db) : "out of memory";
    sqlite3_close(db);
    return InternalError("job store " + path + ": cannot open: " + msg);
  }
  std::unique_ptr<JobStore> store(new JobStore(db, path));
  sqlite3_busy_timeout(db, 2000);
  BEHACT_RETURN_IF_ERROR(store->Exec("PRAGMA journal_mode=WAL;"));
  BEHACT_RETURN_IF_ERROR(store->Exec("PRAGMA synchronous=NORMAL;"));
  BEHACT_RETURN_IF_ERROR(store->Exec("PRAGMA foreign_keys=ON;"));
  BEHACT_RETURN_IF_ERROR(store->Exec(kSchema));
  BEHACT_RETURN_IF_ERROR(store->AddMissingColumns());
  return store;
}

JobStore::~JobStore() { sqlite3_close(db_); }

Status JobStore::Exec(const char* sql) {
  char* err = nullptr;
  if (sqlite3_exec(db_, sql, nullptr, nullptr, &err) != SQLITE_OK) {
    std::string msg = err ? err : "unknown error";
    sqlite3_free(err);
    return InternalError("job store " + path_ + ": " + msg);
  }
  return Status::Ok();
}

Status JobStore::AddMissingColumns() {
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

Status JobStore::Save(const JobRecord& job) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(Exec("BEGIN IMMEDIATE;"));
  auto fail = [&](const char* what) {
    std::string msg = sqlite3_errmsg(db_);
    (void)Exec("ROLLBACK;");
    return InternalError("job store " + path_ + ": " + what + ": " + msg);
  };
  {
    Stmt s(db_,
           "INSERT OR REPLACE INTO jobs (id, text, dry_run, action_source, status, planner, behaviors, error_code, "
           "error_message, check_json, created_ms, updated_ms, conditioning, requested_steps, plan_json, recording, "
           "recording_error) "
           "VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)");
    if (!s.ok()) return fail("prepare job");
    s.Text(1, job.id);
    s.Text(2, job.text);
    s.Int(3, job.dry_run ? 1 : 0);
    s.Text(4, std::string(ActionSourceName(job.action_source)));
    s.Text(5, std::string(JobStatusName(job.status)));
    s.Text(6, job.planner);
    s.Text(7, nlohmann::json(job.behaviors).dump());
    s.Text(8, job.error.code);
    s.Text(9, job.error.message);
    s.Text(10, job.check.is_null() ? std::string() : job.check.dump());
    s.Int(11, job.created_ms);
    s.Int(12, job.updated_ms);
    s.Text(13, std::string(ConditioningName(job.conditioning)));
    s.Int(14, job.requested_steps);
    s.Text(15, job.plan.is_null() ? std::string() : job.plan.dump());
    s.Text(16, job.recording);
    s.Text(17, job.recording_error);
    if (s.Step() != SQLITE_DONE) return fail("write job");
  }
  {
    Stmt d(db_, "DELETE FROM steps WHERE job_id = ?");
    if (!d.ok()) return fail("prepare steps");
    d.Text(1, job.id);
    if (d.Step() != SQLITE_DONE) return fail("clear steps");
  }
  Stmt ins(db_,
           "INSERT INTO steps (job_id, idx, behavior, status, action, timings, result, error_code, error_message) "
           "VALUES (?,?,?,?,?,?,?,?,?)");
  if (!ins.ok()) return fail("prepare step");
  for (size_t i = 0; i < job.steps.size(); ++i) {
    const StepRecord& st = job.steps[i];
    sqlite3_reset(ins.get());
    ins.Text(1, job.id);
    ins.Int(2, static_cast<int64_t>(i));
    ins.Text(3, st.behavior);
    ins.Text(4, std::string(StepStatusName(st.status)));
    ins.Text(5, st.action.is_null() ? std::string() : st.action.dump());
    ins.Text(6, st.timings_ms.dump());
    ins.Text(7, st.result.is_null() ? std::string() : st.result.dump());
    ins.Text(8, st.error.code);
    ins.Text(9, st.error.message);
    if (ins.Step() != SQLITE_DONE) return fail("write step");
  }
  if (sqlite3_exec(db_, "COMMIT;", nullptr, nullptr, nullptr) != SQLITE_OK) return fail("commit");
  return Status::Ok();
}

StatusOr<JobRecord> JobStore::LoadLocked(const std::string& id) {
  Stmt s(db_,
         "SELECT id, text, dry_run, action_source, status, planner, behaviors, error_code, error_message, check_json, "
         "created_ms, updated_ms, conditioning, requested_steps, plan_json, recording, recording_error FROM jobs "
         "WHERE id = ?");
  if (!s.ok()) return InternalError("job store " + path_ + ": " + sqlite3_errmsg(db_));
  s.Text(1, id);
  int rc = s.Step();
  if (rc == SQLITE_DONE) return NotFoundError("no command with id '" + id + "'");
  if (rc != SQLITE_ROW) return InternalError("job store " + path_ + ": " + sqlite3_errmsg(db_));
  JobRecord job;
  job.id = s.ColText(0);
  job.text = s.ColText(1);
  job.dry_run = s.ColInt(2) != 0;
  job.action_source = ParseActionSource(s.ColText(3)).value_or(ActionSource::kActor);
  job.status = ParseJobStatus(s.ColText(4)).value_or(JobStatus::kFailed);
  job.planner = s.ColText(5);
  nlohmann::json behaviors = ParseOrNull(s.ColText(6));
  if (behaviors.is_array()) {
    for (const auto& b : behaviors) {
      if (b.is_string()) job.behaviors.push_back(b.get<std::string>());
    }
  }
  job.error = {s.ColText(7), s.ColText(8)};
  job.check = ParseOrNull(s.ColText(9));
  job.created_ms = s.ColInt(10);
  job.updated_ms = s.ColInt(11);
  job.conditioning = ParseConditioning(s.ColText(12)).value_or(Conditioning::kBehavior);
  job.requested_steps = static_cast<int>(s.ColInt(13));
  job.plan = ParseOrNull(s.ColText(14));
  job.recording = s.ColText(15);
  job.recording_error = s.ColText(16);

  Stmt st(db_,
          "SELECT behavior, status, action, timings, result, error_code, error_message FROM steps WHERE job_id = ? "
          "ORDER BY idx");
  if (!st.ok()) return InternalError("job store " + path_ + ": " + sqlite3_errmsg(db_));
  st.Text(1, id);
  while ((rc = st.Step()) == SQLITE_ROW) {
    StepRecord step;
    step.behavior = st.ColText(0);
    step.status = ParseStepStatus(st.ColText(1)).value_or(StepStatus::kFailed);
    step.action = ParseOrNull(st.ColText(2));
    step.timings_ms = ParseOrNull(st.ColText(3));
    if (!step.timings_ms.is_object()) step.timings_ms = nlohmann::json::object();
    step.result = ParseOrNull(st.ColText(4));
    step.error = {st.ColText(5), st.ColText(6)};
    job.steps.push_back(std::move(step));
  }
  if (rc != SQLITE_DONE) return InternalError("job store " + path_ + ": " + sqlite3_errmsg(db_));
  return job;
}

StatusOr<JobRecord> JobStore::Load(const std::string& id) {
  std::lock_guard<std::mutex> lock(mu_);
  return LoadLocked(id);
}

StatusOr<std::vector<JobRecord>> JobStore::List(int limit) {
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

StatusOr<int> JobStore::MarkInFlightFailed(const std::string& reason) {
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
