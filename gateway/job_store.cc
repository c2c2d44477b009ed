#include "gateway/job_store.h"

#include <sqlite3.h>

#include <algorithm>
#include <cstdlib>
#include <set>
#include <utility>

#include "gateway/job_store_pg.h"
#include "services/common/config.h"
#include "services/common/postgres.h"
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
CREATE TABLE IF NOT EXISTS cells (
  name TEXT PRIMARY KEY,
  bridge TEXT NOT NULL,
  sim TEXT NOT NULL DEFAULT '',
  job_id TEXT NOT NULL DEFAULT '',
  gateway TEXT NOT NULL DEFAULT '',
  lease_until_ms INTEGER NOT NULL DEFAULT 0,
  arm_ok INTEGER NOT NULL DEFAULT 1,
  arm_error TEXT NOT NULL DEFAULT '',
  probed_ms INTEGER NOT NULL DEFAULT 0
);
CREATE TABLE IF NOT EXISTS step_decisions (
  id INTEGER PRIMARY KEY AUTOINCREMENT,
  job_id TEXT NOT NULL,
  step INTEGER NOT NULL,
  decision TEXT NOT NULL,
  verdict TEXT NOT NULL DEFAULT '',
  reason TEXT NOT NULL DEFAULT '',
  created_ms INTEGER NOT NULL
);
CREATE INDEX IF NOT EXISTS step_decisions_by_step ON step_decisions(job_id, step, id);
)sql";

constexpr const char* kInFlight = "('queued','planning','executing','awaiting_operator')";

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
          job.recording_error,
          job.cell,
          job.gateway,
          std::to_string(job.version),
          job.supervised ? "1" : "0",
          DumpOrEmpty(job.pending),
          std::to_string(job.corrected_steps),
          job.corrections_error};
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
  job.cell = c[17];
  job.gateway = c[18];
  job.version = ParseInt(c[19]);
  job.supervised = c[20] == "t" || ParseInt(c[20]) != 0;
  job.pending = ParseOrNull(c[21]);
  job.corrected_steps = static_cast<int>(ParseInt(c[22]));
  job.corrections_error = c[23];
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

std::string UpsertAssignments() {
  std::string out;
  std::string columns = kJobColumns;
  size_t begin = 0;
  while (begin < columns.size()) {
    size_t end = columns.find(',', begin);
    if (end == std::string::npos) end = columns.size();
    std::string name = columns.substr(begin, end - begin);
    name.erase(0, name.find_first_not_of(' '));
    if (name != "id") out += (out.empty() ? "" : ", ") + name + " = EXCLUDED." + name;
    begin = end + 1;
  }
  return out;
}

std::string JobPlaceholders(bool numbered) {
  std::string out;
  for (size_t i = 1; i <= kJobColumnCount; ++i) {
    if (i > 1) out += numbered ? ", " : ",";
    out += numbered ? "$" + std::to_string(i) : std::string("?");
  }
  return out;
}

}  // namespace job_rows

bool IsPostgresUrl(const std::string& location) { return pg::IsPostgresUrl(location); }

StatusOr<std::unique_ptr<JobStore>> OpenJobStore(const std::string& location) {
  if (IsPostgresUrl(location)) return PgJobStore::Open(location);
  return SqliteJobStore::Open(location);
}

std::string JobStoreName(const std::string& location) {
  return IsPostgresUrl(location) ? pg::UrlName(location) : location;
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
      {"cell", "ALTER TABLE jobs ADD COLUMN cell TEXT NOT NULL DEFAULT '';"},
      {"gateway", "ALTER TABLE jobs ADD COLUMN gateway TEXT NOT NULL DEFAULT '';"},
      {"version", "ALTER TABLE jobs ADD COLUMN version INTEGER NOT NULL DEFAULT 0;"},
      {"cancel_requested", "ALTER TABLE jobs ADD COLUMN cancel_requested INTEGER NOT NULL DEFAULT 0;"},
      {"supervised", "ALTER TABLE jobs ADD COLUMN supervised INTEGER NOT NULL DEFAULT 0;"},
      {"pending_json", "ALTER TABLE jobs ADD COLUMN pending_json TEXT NOT NULL DEFAULT '';"},
      {"corrected_steps", "ALTER TABLE jobs ADD COLUMN corrected_steps INTEGER NOT NULL DEFAULT 0;"},
      {"corrections_error", "ALTER TABLE jobs ADD COLUMN corrections_error TEXT NOT NULL DEFAULT '';"},
      {"interrupt_requested", "ALTER TABLE jobs ADD COLUMN interrupt_requested INTEGER NOT NULL DEFAULT 0;"},
  };
  for (const auto& [name, sql] : added) {
    if (!columns.count(name)) BEHACT_RETURN_IF_ERROR(Exec(sql));
  }
  return Exec("CREATE INDEX IF NOT EXISTS jobs_queue ON jobs(status, gateway, created_ms);");
}

Status SqliteJobStore::Save(const JobRecord& job) {
  std::lock_guard<std::mutex> lock(mu_);
  static const std::string upsert = std::string("INSERT INTO jobs (") + job_rows::kJobColumns +
                                    ") VALUES (" + job_rows::JobPlaceholders(false) + ") ON CONFLICT(id) DO UPDATE SET " +
                                    job_rows::UpsertAssignments() +
                                    " WHERE jobs.gateway = '' OR jobs.gateway = EXCLUDED.gateway";
  return InTransaction([&]() -> Status {
    {
      // Integers go in as decimal text; the INTEGER columns' affinity stores them as integers.
      Stmt s(db_, upsert.c_str());
      if (!s.ok()) return Error("prepare job");
      const std::vector<std::string> columns = job_rows::JobColumns(job);
      for (size_t i = 0; i < columns.size(); ++i) s.Text(static_cast<int>(i) + 1, columns[i]);
      if (s.Step() != SQLITE_DONE) return Error("write job");
    }
    if (sqlite3_changes(db_) == 0) {
      Stmt q(db_, "SELECT gateway FROM jobs WHERE id = ?");
      q.Text(1, job.id);
      const std::string holder = q.ok() && q.Step() == SQLITE_ROW ? q.ColText(0) : std::string("?");
      return FailedPreconditionError("command " + job.id + " belongs to gateway '" + holder + "' now");
    }
    {
      Stmt d(db_, "DELETE FROM steps WHERE job_id = ?");
      if (!d.ok()) return Error("prepare steps");
      d.Text(1, job.id);
      if (d.Step() != SQLITE_DONE) return Error("clear steps");
    }
    Stmt ins(db_, (std::string("INSERT INTO steps (job_id, idx, ") + job_rows::kStepColumns +
                   ") VALUES (?,?,?,?,?,?,?,?,?)")
                      .c_str());
    if (!ins.ok()) return Error("prepare step");
    for (size_t i = 0; i < job.steps.size(); ++i) {
      sqlite3_reset(ins.get());
      ins.Text(1, job.id);
      ins.Int(2, static_cast<int64_t>(i));
      const std::vector<std::string> columns = job_rows::StepColumns(job.steps[i]);
      for (size_t c = 0; c < columns.size(); ++c) ins.Text(static_cast<int>(c) + 3, columns[c]);
      if (ins.Step() != SQLITE_DONE) return Error("write step");
    }
    return Status::Ok();
  });
}

Status SqliteJobStore::Error(const std::string& what) {
  return InternalError("job store " + path_ + ": " + what + ": " + sqlite3_errmsg(db_));
}

Status SqliteJobStore::InTransaction(const std::function<Status()>& body) {
  BEHACT_RETURN_IF_ERROR(Exec("BEGIN IMMEDIATE;"));
  Status s = body();
  if (s.ok() && sqlite3_exec(db_, "COMMIT;", nullptr, nullptr, nullptr) != SQLITE_OK) s = Error("commit");
  if (!s.ok()) (void)sqlite3_exec(db_, "ROLLBACK;", nullptr, nullptr, nullptr);
  return s;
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
  if (!Exec("UPDATE cells SET job_id = '', gateway = '', lease_until_ms = 0;").ok()) {
    return fail("free cells");
  }
  if (sqlite3_exec(db_, "COMMIT;", nullptr, nullptr, nullptr) != SQLITE_OK) return fail("commit");
  return marked;
}

StatusOr<int> SqliteJobStore::CountQueued(const std::string& cell) {
  std::lock_guard<std::mutex> lock(mu_);
  Stmt s(db_, cell.empty() ? "SELECT count(*) FROM jobs WHERE status = 'queued' AND gateway = ''"
                           : "SELECT count(*) FROM jobs WHERE status = 'queued' AND gateway = '' AND cell = ?");
  if (!s.ok()) return Error("count queued");
  if (!cell.empty()) s.Text(1, cell);
  if (s.Step() != SQLITE_ROW) return Error("count queued");
  return static_cast<int>(s.ColInt(0));
}

StatusOr<std::vector<CellRecord>> SqliteJobStore::ListCellsLocked(const std::string& name) {
  Stmt s(db_, name.empty() ? "SELECT name, bridge, sim, job_id, gateway, lease_until_ms, arm_ok, arm_error, probed_ms "
                             "FROM cells ORDER BY name"
                           : "SELECT name, bridge, sim, job_id, gateway, lease_until_ms, arm_ok, arm_error, probed_ms "
                             "FROM cells WHERE name = ?");
  if (!s.ok()) return Error("read cells");
  if (!name.empty()) s.Text(1, name);
  std::vector<CellRecord> out;
  const int64_t now = NowMs();
  int rc;
  while ((rc = s.Step()) == SQLITE_ROW) {
    CellRecord c;
    c.name = s.ColText(0);
    c.bridge = s.ColText(1);
    c.sim = s.ColText(2);
    c.job_id = s.ColText(3);
    c.gateway = s.ColText(4);
    c.lease_until_ms = s.ColInt(5);
    c.arm_ok = s.ColInt(6) != 0;
    c.arm_error = s.ColText(7);
    c.probed_ms = s.ColInt(8);
    c.busy = !c.job_id.empty() && c.lease_until_ms >= now;
    out.push_back(std::move(c));
  }
  if (rc != SQLITE_DONE) return Error("read cells");
  return out;
}

Status SqliteJobStore::FailExpiredLocked(const CellRecord& cell, const std::string& gateway,
                                         std::vector<std::string>* failed) {
  const int64_t now = NowMs();
  const std::string reason = ExpiredLeaseMessage(cell, gateway, now);
  {
    Stmt s(db_, "UPDATE steps SET status = 'failed', error_code = 'aborted', error_message = ? "
                "WHERE job_id = ? AND status = 'running'");
    if (!s.ok()) return Error("prepare");
    s.Text(1, reason);
    s.Text(2, cell.job_id);
    if (s.Step() != SQLITE_DONE) return Error("fail steps");
  }
  {
    Stmt s(db_, "UPDATE steps SET status = 'skipped' WHERE job_id = ? AND status = 'pending'");
    if (!s.ok()) return Error("prepare");
    s.Text(1, cell.job_id);
    if (s.Step() != SQLITE_DONE) return Error("skip steps");
  }
  {
    Stmt s(db_, (std::string("UPDATE jobs SET status = 'failed', error_code = 'aborted', error_message = ?, "
                             "gateway = ?, version = version + 1, updated_ms = ? WHERE id = ? AND status IN ") +
                 kInFlight)
                    .c_str());
    if (!s.ok()) return Error("prepare");
    s.Text(1, reason);
    s.Text(2, gateway);
    s.Int(3, now);
    s.Text(4, cell.job_id);
    if (s.Step() != SQLITE_DONE) return Error("fail job");
    if (sqlite3_changes(db_) > 0) failed->push_back(cell.job_id);
  }
  Stmt s(db_, "UPDATE cells SET job_id = '', gateway = '', lease_until_ms = 0 WHERE name = ? AND job_id = ?");
  if (!s.ok()) return Error("prepare");
  s.Text(1, cell.name);
  s.Text(2, cell.job_id);
  if (s.Step() != SQLITE_DONE) return Error("free cell");
  return Status::Ok();
}

StatusOr<std::optional<JobRecord>> SqliteJobStore::Claim(const std::string& cell, const std::string& gateway,
                                                        int lease_ms) {
  std::lock_guard<std::mutex> lock(mu_);
  std::optional<JobRecord> claimed;
  BEHACT_RETURN_IF_ERROR(InTransaction([&]() -> Status {
    BEHACT_ASSIGN_OR_RETURN(std::vector<CellRecord> rows, ListCellsLocked(cell));
    if (rows.empty()) return NotFoundError("no cell named '" + cell + "' is registered");
    const CellRecord& c = rows.front();
    if (c.busy) return Status::Ok();
    std::vector<std::string> failed;
    if (!c.job_id.empty()) BEHACT_RETURN_IF_ERROR(FailExpiredLocked(c, gateway, &failed));
    std::string id;
    {
      Stmt q(db_, "SELECT id FROM jobs WHERE status = 'queued' AND gateway = '' AND (cell = '' OR cell = ?) "
                  "ORDER BY created_ms, rowid LIMIT 1");
      if (!q.ok()) return Error("read queue");
      q.Text(1, cell);
      const int rc = q.Step();
      if (rc == SQLITE_DONE) return Status::Ok();
      if (rc != SQLITE_ROW) return Error("read queue");
      id = q.ColText(0);
    }
    const int64_t now = NowMs();
    {
      Stmt u(db_, "UPDATE jobs SET cell = ?, gateway = ?, version = version + 1, updated_ms = ? WHERE id = ?");
      if (!u.ok()) return Error("prepare");
      u.Text(1, cell);
      u.Text(2, gateway);
      u.Int(3, now);
      u.Text(4, id);
      if (u.Step() != SQLITE_DONE) return Error("claim job");
    }
    {
      Stmt u(db_, "UPDATE cells SET job_id = ?, gateway = ?, lease_until_ms = ? WHERE name = ?");
      if (!u.ok()) return Error("prepare");
      u.Text(1, id);
      u.Text(2, gateway);
      u.Int(3, now + lease_ms);
      u.Text(4, cell);
      if (u.Step() != SQLITE_DONE) return Error("lease cell");
    }
    BEHACT_ASSIGN_OR_RETURN(JobRecord job, LoadLocked(id));
    claimed = std::move(job);
    return Status::Ok();
  }));
  return claimed;
}

StatusOr<LeaseState> SqliteJobStore::Renew(const std::string& cell, const std::string& gateway,
                                           const std::string& job_id, int lease_ms) {
  std::lock_guard<std::mutex> lock(mu_);
  LeaseState state;
  Stmt u(db_, "UPDATE cells SET lease_until_ms = ? WHERE name = ? AND gateway = ? AND job_id = ?");
  if (!u.ok()) return Error("prepare");
  u.Int(1, NowMs() + lease_ms);
  u.Text(2, cell);
  u.Text(3, gateway);
  u.Text(4, job_id);
  if (u.Step() != SQLITE_DONE) return Error("renew lease");
  state.held = sqlite3_changes(db_) == 1;
  Stmt q(db_, "SELECT cancel_requested, interrupt_requested FROM jobs WHERE id = ?");
  if (!q.ok()) return Error("prepare");
  q.Text(1, job_id);
  if (q.Step() == SQLITE_ROW) {
    state.cancel_requested = q.ColInt(0) != 0;
    state.interrupt_requested = q.ColInt(1) != 0;
  }
  return state;
}

Status SqliteJobStore::Release(const std::string& cell, const std::string& gateway, const std::string& job_id) {
  std::lock_guard<std::mutex> lock(mu_);
  Stmt u(db_, "UPDATE cells SET job_id = '', gateway = '', lease_until_ms = 0 WHERE name = ? AND gateway = ? AND "
              "job_id = ?");
  if (!u.ok()) return Error("prepare");
  u.Text(1, cell);
  u.Text(2, gateway);
  u.Text(3, job_id);
  if (u.Step() != SQLITE_DONE) return Error("release cell");
  return Status::Ok();
}

StatusOr<std::vector<std::string>> SqliteJobStore::FailExpiredLeases(const std::string& gateway) {
  std::lock_guard<std::mutex> lock(mu_);
  std::vector<std::string> failed;
  BEHACT_RETURN_IF_ERROR(InTransaction([&]() -> Status {
    BEHACT_ASSIGN_OR_RETURN(std::vector<CellRecord> cells, ListCellsLocked(""));
    for (const CellRecord& c : cells) {
      if (!c.job_id.empty() && !c.busy) BEHACT_RETURN_IF_ERROR(FailExpiredLocked(c, gateway, &failed));
    }
    return Status::Ok();
  }));
  return failed;
}

StatusOr<bool> SqliteJobStore::CancelIfQueued(const std::string& id, const std::string& message) {
  std::lock_guard<std::mutex> lock(mu_);
  Stmt u(db_, "UPDATE jobs SET status = 'cancelled', error_code = 'cancelled', error_message = ?, "
              "version = version + 1, updated_ms = ? WHERE id = ? AND status = 'queued' AND gateway = ''");
  if (!u.ok()) return Error("prepare");
  u.Text(1, message);
  u.Int(2, NowMs());
  u.Text(3, id);
  if (u.Step() != SQLITE_DONE) return Error("cancel job");
  return sqlite3_changes(db_) == 1;
}

StatusOr<std::vector<std::string>> SqliteJobStore::CancelQueued(const std::string& message) {
  std::lock_guard<std::mutex> lock(mu_);
  std::vector<std::string> ids;
  BEHACT_RETURN_IF_ERROR(InTransaction([&]() -> Status {
    {
      Stmt q(db_, "SELECT id FROM jobs WHERE status = 'queued' AND gateway = ''");
      if (!q.ok()) return Error("read queue");
      while (q.Step() == SQLITE_ROW) ids.push_back(q.ColText(0));
    }
    Stmt u(db_, "UPDATE jobs SET status = 'cancelled', error_code = 'cancelled', error_message = ?, "
                "version = version + 1, updated_ms = ? WHERE status = 'queued' AND gateway = ''");
    if (!u.ok()) return Error("prepare");
    u.Text(1, message);
    u.Int(2, NowMs());
    if (u.Step() != SQLITE_DONE) return Error("cancel queued");
    return Status::Ok();
  }));
  return ids;
}

Status SqliteJobStore::RequestCancel(const std::string& id) {
  std::lock_guard<std::mutex> lock(mu_);
  Stmt u(db_, "UPDATE jobs SET cancel_requested = 1 WHERE id = ?");
  if (!u.ok()) return Error("prepare");
  u.Text(1, id);
  if (u.Step() != SQLITE_DONE) return Error("request cancel");
  return Status::Ok();
}

Status SqliteJobStore::RequestInterrupt(const std::string& id) {
  std::lock_guard<std::mutex> lock(mu_);
  Stmt u(db_, "UPDATE jobs SET interrupt_requested = 1 WHERE id = ?");
  if (!u.ok()) return Error("prepare");
  u.Text(1, id);
  if (u.Step() != SQLITE_DONE) return Error("request interrupt");
  return Status::Ok();
}

StatusOr<int64_t> SqliteJobStore::AddDecision(const std::string& job_id, int step, const std::string& decision) {
  std::lock_guard<std::mutex> lock(mu_);
  Stmt u(db_, "INSERT INTO step_decisions (job_id, step, decision, created_ms) VALUES (?, ?, ?, ?)");
  if (!u.ok()) return Error("prepare");
  u.Text(1, job_id);
  u.Int(2, step);
  u.Text(3, decision);
  u.Int(4, NowMs());
  if (u.Step() != SQLITE_DONE) return Error("store decision");
  return static_cast<int64_t>(sqlite3_last_insert_rowid(db_));
}

StatusOr<std::optional<StepDecision>> SqliteJobStore::NextDecision(const std::string& job_id, int step) {
  std::lock_guard<std::mutex> lock(mu_);
  Stmt q(db_, "SELECT id, decision FROM step_decisions WHERE job_id = ? AND step = ? AND verdict = '' "
              "ORDER BY id LIMIT 1");
  if (!q.ok()) return Error("prepare");
  q.Text(1, job_id);
  q.Int(2, step);
  const int rc = q.Step();
  if (rc == SQLITE_DONE) return std::optional<StepDecision>();
  if (rc != SQLITE_ROW) return Error("read decision");
  StepDecision d;
  d.id = q.ColInt(0);
  d.job_id = job_id;
  d.step = step;
  d.decision = q.ColText(1);
  return std::optional<StepDecision>(std::move(d));
}

Status SqliteJobStore::SetDecisionVerdict(int64_t id, const std::string& verdict, const std::string& reason) {
  std::lock_guard<std::mutex> lock(mu_);
  Stmt u(db_, "UPDATE step_decisions SET verdict = ?, reason = ? WHERE id = ?");
  if (!u.ok()) return Error("prepare");
  u.Text(1, verdict);
  u.Text(2, reason);
  u.Int(3, id);
  if (u.Step() != SQLITE_DONE) return Error("judge decision");
  return Status::Ok();
}

StatusOr<StepDecision> SqliteJobStore::GetDecision(int64_t id) {
  std::lock_guard<std::mutex> lock(mu_);
  Stmt q(db_, "SELECT job_id, step, decision, verdict, reason FROM step_decisions WHERE id = ?");
  if (!q.ok()) return Error("prepare");
  q.Int(1, id);
  const int rc = q.Step();
  if (rc == SQLITE_DONE) return NotFoundError("no decision " + std::to_string(id));
  if (rc != SQLITE_ROW) return Error("read decision");
  StepDecision d;
  d.id = id;
  d.job_id = q.ColText(0);
  d.step = static_cast<int>(q.ColInt(1));
  d.decision = q.ColText(2);
  d.verdict = q.ColText(3);
  d.reason = q.ColText(4);
  return d;
}

StatusOr<int64_t> SqliteJobStore::ChangeMark() {
  std::lock_guard<std::mutex> lock(mu_);
  Stmt q(db_, "SELECT coalesce(sum(version), 0) + count(*) FROM jobs");
  if (!q.ok() || q.Step() != SQLITE_ROW) return Error("read change mark");
  return q.ColInt(0);
}

Status SqliteJobStore::RegisterCell(const CellRecord& cell) {
  std::lock_guard<std::mutex> lock(mu_);
  Stmt u(db_, "INSERT INTO cells (name, bridge, sim) VALUES (?, ?, ?) ON CONFLICT(name) DO UPDATE SET "
              "bridge = EXCLUDED.bridge, sim = EXCLUDED.sim");
  if (!u.ok()) return Error("prepare");
  u.Text(1, cell.name);
  u.Text(2, cell.bridge);
  u.Text(3, cell.sim);
  if (u.Step() != SQLITE_DONE) return Error("register cell");
  return Status::Ok();
}

Status SqliteJobStore::SetCellHealth(const std::string& name, bool ok, const std::string& error) {
  std::lock_guard<std::mutex> lock(mu_);
  Stmt u(db_, "UPDATE cells SET arm_ok = ?, arm_error = ?, probed_ms = ? WHERE name = ?");
  if (!u.ok()) return Error("prepare");
  u.Int(1, ok ? 1 : 0);
  u.Text(2, error);
  u.Int(3, NowMs());
  u.Text(4, name);
  if (u.Step() != SQLITE_DONE) return Error("cell health");
  return Status::Ok();
}

StatusOr<std::vector<CellRecord>> SqliteJobStore::ListCells() {
  std::lock_guard<std::mutex> lock(mu_);
  return ListCellsLocked("");
}

std::string ExpiredLeaseMessage(const CellRecord& cell, const std::string& taker, int64_t now_ms) {
  return "gateway '" + cell.gateway + "' stopped renewing its lease on cell '" + cell.name + "' (expired " +
         std::to_string(std::max<int64_t>(0, now_ms - cell.lease_until_ms)) + " ms ago); gateway '" + taker +
         "' failed the job";
}

}  // namespace behact::gateway
