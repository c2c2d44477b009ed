#include "gateway/job_store_pg.h"

#include <libpq-fe.h>

#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <iterator>
#include <map>
#include <set>
#include <utility>

namespace behact::gateway {
namespace {

// The schema, as versioned migrations applied in order; each database records the versions it
// has in schema_migrations. Append new versions; never edit one that has shipped. Each script is
// constant SQL (no values), run as one transaction.
struct Migration {
  int version;
  const char* sql;
};

constexpr Migration kMigrations[] = {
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
};
static_assert(kMigrations[std::size(kMigrations) - 1].version == PgJobStore::kSchemaVersion);

// pg_advisory_xact_lock's key while migrating ("behactmg" in ASCII): the same for every gateway.
constexpr int64_t kMigrationLockKey = 0x6265686163746d67;

// Connection options the URL may override: a bounded connect, and TCP keepalives plus a TCP user
// timeout so that a peer gone silent ends a call (about 25-30 s) instead of blocking it forever.
constexpr std::pair<const char*, const char*> kConnectionDefaults[] = {
    {"connect_timeout", "5"},  {"keepalives_idle", "10"},     {"keepalives_interval", "5"},
    {"keepalives_count", "3"}, {"tcp_user_timeout", "30000"},
};

constexpr char kInFlight[] = "('queued','planning','executing')";

// The database's clock in milliseconds since the epoch: every lease is timed by it, so that the
// gateways' clocks need not agree.
constexpr char kNowMs[] = "(extract(epoch from clock_timestamp()) * 1000)::bigint";

constexpr char kCellColumns[] =
    "name, bridge, sim, job_id, gateway, lease_until_ms, arm_ok, arm_error, probed_ms, "
    "(job_id <> '' AND lease_until_ms >= (extract(epoch from clock_timestamp()) * 1000)::bigint), "
    "(extract(epoch from clock_timestamp()) * 1000)::bigint";

// Owns a PGresult.
class Result {
 public:
  explicit Result(PGresult* r) : r_(r) {}
  ~Result() { PQclear(r_); }
  Result(Result&& other) noexcept : r_(std::exchange(other.r_, nullptr)) {}
  Result& operator=(Result&&) = delete;
  Result(const Result&) = delete;
  Result& operator=(const Result&) = delete;

  const PGresult* get() const { return r_; }
  int rows() const { return PQntuples(r_); }
  int columns() const { return PQnfields(r_); }
  std::string Text(int row, int col) const {
    return std::string(PQgetvalue(r_, row, col), static_cast<size_t>(PQgetlength(r_, row, col)));
  }
  int64_t Int(int row, int col) const { return std::strtoll(PQgetvalue(r_, row, col), nullptr, 10); }
  // Rows an INSERT, UPDATE or DELETE touched.
  int Affected() const { return std::atoi(PQcmdTuples(r_)); }

 private:
  PGresult* r_;
};

// libpq's messages end in a newline and may span lines; ours are one line.
std::string OneLine(const std::string& s) {
  std::string out;
  for (char c : s) {
    if (c == '\n' || c == '\r' || c == '\t' || c == ' ') {
      if (!out.empty() && out.back() != ' ') out += ' ';
    } else {
      out += c;
    }
  }
  while (!out.empty() && out.back() == ' ') out.pop_back();
  return out;
}

// The password as `url` writes it, in the user info and in a password= option: libpq's parse
// errors quote the token they could not read, which may be it.
std::vector<std::string> RawPasswords(const std::string& url) {
  std::vector<std::string> out;
  const size_t scheme = url.find("://");
  if (scheme == std::string::npos) return out;
  const size_t begin = scheme + 3;
  const size_t query = url.find('?', begin);
  const size_t at = url.rfind('@', query);  // the last one before the options
  if (at != std::string::npos && at >= begin) {
    const std::string userinfo = url.substr(begin, at - begin);
    const size_t colon = userinfo.find(':');
    if (colon != std::string::npos) out.push_back(userinfo.substr(colon + 1));
  }
  if (query != std::string::npos) {
    size_t p = query + 1;
    while (p < url.size()) {
      size_t end = url.find('&', p);
      if (end == std::string::npos) end = url.size();
      const std::string option = url.substr(p, end - p);
      if (option.rfind("password=", 0) == 0) out.push_back(option.substr(9));
      p = end + 1;
    }
  }
  return out;
}

std::string Scrub(std::string message, const std::vector<std::string>& secrets) {
  for (const std::string& secret : secrets) {
    if (secret.empty()) continue;
    for (size_t p = message.find(secret); p != std::string::npos; p = message.find(secret, p + 3)) {
      message.replace(p, secret.size(), "***");
    }
  }
  return message;
}

// What a URL says, by libpq's reading of it; empty where it says nothing.
struct UrlParts {
  std::string host, hostaddr, port, dbname, user, password, connect_timeout;
};

StatusOr<UrlParts> ParseUrl(const std::string& url) {
  char* error = nullptr;
  PQconninfoOption* options = PQconninfoParse(url.c_str(), &error);
  if (options == nullptr) {
    const std::string message = error ? error : "out of memory";
    PQfreemem(error);
    return InvalidArgumentError("job store: invalid PostgreSQL URL: " + Scrub(OneLine(message), RawPasswords(url)));
  }
  UrlParts parts;
  const std::pair<const char*, std::string*> wanted[] = {
      {"host", &parts.host},
      {"hostaddr", &parts.hostaddr},
      {"port", &parts.port},
      {"dbname", &parts.dbname},
      {"user", &parts.user},
      {"password", &parts.password},
      {"connect_timeout", &parts.connect_timeout},
  };
  for (const PQconninfoOption* o = options; o->keyword != nullptr; ++o) {
    if (o->val == nullptr) continue;
    for (const auto& [keyword, value] : wanted) {
      if (std::strcmp(o->keyword, keyword) == 0) *value = o->val;
    }
  }
  PQconninfoFree(options);
  return parts;
}

std::string NameOf(UrlParts parts) {
  if (parts.host.empty()) parts.host = parts.hostaddr;
  if (parts.host.empty() || parts.port.empty() || parts.dbname.empty()) {
    // libpq's defaults for what the URL leaves out (PGHOST, PGPORT, ... or its built-in ones).
    PQconninfoOption* defaults = PQconndefaults();
    for (const PQconninfoOption* o = defaults; o != nullptr && o->keyword != nullptr; ++o) {
      if (o->val == nullptr || *o->val == '\0') continue;
      if (parts.host.empty() && std::strcmp(o->keyword, "host") == 0) parts.host = o->val;
      if (parts.port.empty() && std::strcmp(o->keyword, "port") == 0) parts.port = o->val;
      if (parts.dbname.empty() && std::strcmp(o->keyword, "dbname") == 0) parts.dbname = o->val;
      if (parts.user.empty() && std::strcmp(o->keyword, "user") == 0) parts.user = o->val;
    }
    PQconninfoFree(defaults);
  }
  if (parts.host.empty()) parts.host = "localhost";
  if (parts.port.empty()) parts.port = "5432";
  if (parts.dbname.empty()) parts.dbname = parts.user;  // libpq's rule
  if (parts.host.find(':') != std::string::npos && parts.host.front() != '/') parts.host = "[" + parts.host + "]";
  return "postgresql://" + parts.host + ":" + parts.port + "/" + parts.dbname;
}

// libpq would refuse these only while connecting, where its message reads like a network error.
Status CheckNumbers(const UrlParts& parts, const std::string& name) {
  size_t begin = 0;
  while (begin <= parts.port.size()) {
    size_t end = parts.port.find(',', begin);
    if (end == std::string::npos) end = parts.port.size();
    const std::string port = parts.port.substr(begin, end - begin);
    const bool digits = !port.empty() && port.size() <= 5 && port.find_first_not_of("0123456789") == std::string::npos;
    if (!port.empty() && (!digits || std::atoi(port.c_str()) < 1 || std::atoi(port.c_str()) > 65535)) {
      return InvalidArgumentError("job store " + name + ": invalid port in the URL (expected 1..65535)");
    }
    begin = end + 1;
  }
  const std::string& timeout = parts.connect_timeout;
  if (!timeout.empty() && timeout.find_first_not_of("0123456789") != std::string::npos) {
    return InvalidArgumentError("job store " + name + ": invalid connect_timeout in the URL (expected seconds)");
  }
  return Status::Ok();
}

bool HasPrefix(const char* s, const char* prefix) {
  return s != nullptr && std::strncmp(s, prefix, std::strlen(prefix)) == 0;
}

// A failed call's status: UNAVAILABLE when the connection is gone (class 08, or the server
// shutting down: 57P), else INTERNAL naming what failed.
Status Failure(PGconn* conn, const std::string& name, const std::string& what, const PGresult* result) {
  std::string message = OneLine(result != nullptr ? PQresultErrorMessage(result) : "");
  if (message.empty()) message = OneLine(PQerrorMessage(conn));
  const char* state = result != nullptr ? PQresultErrorField(result, PG_DIAG_SQLSTATE) : nullptr;
  if (PQstatus(conn) == CONNECTION_BAD || HasPrefix(state, "08") || HasPrefix(state, "57P")) {
    return UnavailableError("job store " + name + ": connection lost: " + message);
  }
  return InternalError("job store " + name + ": " + what + ": " + message);
}

// Runs one statement with `params` bound as text parameters $1, $2, ...: values never enter the SQL.
StatusOr<Result> Exec(PGconn* conn, const std::string& name, const std::string& what, const std::string& sql,
                      const std::vector<std::string>& params = {}) {
  std::vector<const char*> values;
  values.reserve(params.size());
  for (const std::string& p : params) {
    // A text parameter ends at its first NUL byte: refuse the value rather than store it cut.
    if (p.find('\0') != std::string::npos) {
      return InvalidArgumentError("job store " + name + ": " + what +
                                  ": a value contains a NUL character, which PostgreSQL text cannot hold");
    }
    values.push_back(p.c_str());
  }
  Result r(PQexecParams(conn, sql.c_str(), static_cast<int>(values.size()), nullptr, values.data(), nullptr, nullptr,
                        /*resultFormat=*/0));
  const ExecStatusType status = PQresultStatus(r.get());
  if (status == PGRES_COMMAND_OK || status == PGRES_TUPLES_OK) return r;
  return Failure(conn, name, what, r.get());
}

// Runs a constant script of several statements (a migration).
Status ExecScript(PGconn* conn, const std::string& name, const std::string& what, const char* sql) {
  Result r(PQexec(conn, sql));
  const ExecStatusType status = PQresultStatus(r.get());
  if (status == PGRES_COMMAND_OK || status == PGRES_TUPLES_OK) return Status::Ok();
  return Failure(conn, name, what, r.get());
}

// Runs `body` between `begin` and COMMIT, rolling back when anything fails.
Status InTransaction(PGconn* conn, const std::string& name, const char* begin, const std::function<Status()>& body) {
  if (auto r = Exec(conn, name, "begin", begin); !r.ok()) return r.status();
  Status s = body();
  if (s.ok()) {
    if (auto r = Exec(conn, name, "commit", "COMMIT"); !r.ok()) s = r.status();
  }
  if (!s.ok()) PQclear(PQexec(conn, "ROLLBACK"));  // fails harmlessly when the connection is gone
  return s;
}

Status Migrate(PGconn* conn, const std::string& name) {
  const std::string key = std::to_string(kMigrationLockKey);
  std::set<int> applied;
  // Takes the lock and reads the applied versions. The version table is created under the lock
  // too, so that two first starts do not both create it; looking it up first needs no CREATE
  // privilege once it exists.
  const auto lock_and_read = [&]() -> Status {
    BEHACT_RETURN_IF_ERROR(
        Exec(conn, name, "lock migrations", "SELECT pg_advisory_xact_lock($1::bigint)", {key}).status());
    BEHACT_ASSIGN_OR_RETURN(
        Result missing, Exec(conn, name, "find schema_migrations", "SELECT to_regclass('schema_migrations') IS NULL"));
    if (missing.rows() == 1 && missing.Text(0, 0) == "t") {
      BEHACT_RETURN_IF_ERROR(Exec(conn, name, "create schema_migrations",
                                  "CREATE TABLE schema_migrations (version integer PRIMARY KEY, "
                                  "applied_at timestamptz NOT NULL DEFAULT now())")
                                 .status());
    }
    BEHACT_ASSIGN_OR_RETURN(Result versions,
                            Exec(conn, name, "read schema_migrations", "SELECT version FROM schema_migrations"));
    applied.clear();
    for (int i = 0; i < versions.rows(); ++i) applied.insert(static_cast<int>(versions.Int(i, 0)));
    return Status::Ok();
  };
  BEHACT_RETURN_IF_ERROR(InTransaction(conn, name, "BEGIN", lock_and_read));
  for (const Migration& m : kMigrations) {
    if (applied.count(m.version)) continue;
    const std::string what = "migration " + std::to_string(m.version);
    BEHACT_RETURN_IF_ERROR(InTransaction(conn, name, "BEGIN", [&]() -> Status {
      BEHACT_RETURN_IF_ERROR(lock_and_read());
      if (applied.count(m.version)) return Status::Ok();  // another gateway applied it meanwhile
      BEHACT_RETURN_IF_ERROR(ExecScript(conn, name, what, m.sql));
      return Exec(conn, name, what, "INSERT INTO schema_migrations (version) VALUES ($1::integer)",
                  {std::to_string(m.version)})
          .status();
    }));
  }
  return Status::Ok();
}

// The jobs `jobs_sql` selects (job_rows::kJobColumns), each with the steps `steps_sql` selects
// (job_id, then job_rows::kStepColumns, ordered by job and idx), read in one snapshot.
// ReadJobs' body, inside a transaction the caller holds.
StatusOr<std::vector<JobRecord>> ReadJobsIn(PGconn* conn, const std::string& name, const std::string& jobs_sql,
                                            const std::string& steps_sql, const std::vector<std::string>& params) {
  std::vector<JobRecord> jobs;
  {
    BEHACT_ASSIGN_OR_RETURN(Result rows, Exec(conn, name, "read jobs", jobs_sql, params));
    std::map<std::string, size_t> index;
    for (int row = 0; row < rows.rows(); ++row) {
      std::vector<std::string> columns(static_cast<size_t>(rows.columns()));
      for (size_t c = 0; c < columns.size(); ++c) columns[c] = rows.Text(row, static_cast<int>(c));
      jobs.push_back(job_rows::JobFromColumns(std::move(columns)));
      index[jobs.back().id] = jobs.size() - 1;
    }
    if (jobs.empty()) return jobs;
    BEHACT_ASSIGN_OR_RETURN(Result steps, Exec(conn, name, "read steps", steps_sql, params));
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

StatusOr<std::vector<JobRecord>> ReadJobs(PGconn* conn, const std::string& name, const std::string& jobs_sql,
                                          const std::string& steps_sql, const std::vector<std::string>& params) {
  std::vector<JobRecord> jobs;
  BEHACT_RETURN_IF_ERROR(InTransaction(conn, name, "BEGIN ISOLATION LEVEL REPEATABLE READ READ ONLY", [&]() -> Status {
    BEHACT_ASSIGN_OR_RETURN(jobs, ReadJobsIn(conn, name, jobs_sql, steps_sql, params));
    return Status::Ok();
  }));
  return jobs;
}

StatusOr<JobRecord> LoadIn(PGconn* conn, const std::string& name, const std::string& id) {
  BEHACT_ASSIGN_OR_RETURN(
      std::vector<JobRecord> jobs,
      ReadJobsIn(conn, name, std::string("SELECT ") + job_rows::kJobColumns + " FROM jobs WHERE id = $1",
                 std::string("SELECT job_id, ") + job_rows::kStepColumns + " FROM steps WHERE job_id = $1 ORDER BY idx",
                 {id}));
  if (jobs.empty()) return NotFoundError("no command with id '" + id + "'");
  return std::move(jobs.front());
}

std::vector<CellRecord> CellsFrom(const Result& r, int64_t* now_ms) {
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
Status FailExpiredIn(PGconn* conn, const std::string& name, const CellRecord& cell, int64_t now_ms,
                     const std::string& gateway, std::vector<std::string>* failed) {
  const std::string reason = ExpiredLeaseMessage(cell, gateway, now_ms);
  BEHACT_RETURN_IF_ERROR(Exec(conn, name, "fail steps",
                              "UPDATE steps SET status = 'failed', error_code = 'aborted', error_message = $2 "
                              "WHERE job_id = $1 AND status = 'running'",
                              {cell.job_id, reason})
                             .status());
  BEHACT_RETURN_IF_ERROR(Exec(conn, name, "skip steps",
                              "UPDATE steps SET status = 'skipped' WHERE job_id = $1 AND status = 'pending'",
                              {cell.job_id})
                             .status());
  BEHACT_ASSIGN_OR_RETURN(
      Result jobs,
      Exec(conn, name, "fail job",
           std::string("UPDATE jobs SET status = 'failed', error_code = 'aborted', error_message = $2, gateway = $3, "
                       "version = version + 1, updated_ms = $4, change_seq = nextval('job_changes') "
                       "WHERE id = $1 AND status IN ") +
               kInFlight,
           {cell.job_id, reason, gateway, std::to_string(NowMs())}));
  if (jobs.Affected() > 0) failed->push_back(cell.job_id);
  return Exec(conn, name, "free cell",
              "UPDATE cells SET job_id = '', gateway = '', lease_until_ms = 0 WHERE name = $1 AND job_id = $2",
              {cell.name, cell.job_id})
      .status();
}

}  // namespace

std::string PostgresUrlName(const std::string& url) {
  auto parts = ParseUrl(url);
  return parts.ok() ? NameOf(*parts) : "postgresql://(invalid URL)";
}

StatusOr<std::unique_ptr<JobStore>> PgJobStore::Open(const std::string& url) {
  BEHACT_ASSIGN_OR_RETURN(UrlParts parts, ParseUrl(url));
  const std::string name = NameOf(parts);
  BEHACT_RETURN_IF_ERROR(CheckNumbers(parts, name));
  std::vector<std::string> secrets = RawPasswords(url);
  secrets.push_back(parts.password);

  std::vector<const char*> keywords, values;
  for (const auto& [keyword, value] : kConnectionDefaults) {
    keywords.push_back(keyword);
    values.push_back(value);
  }
  // The URL comes last and is expanded (expand_dbname): what it sets overrides the defaults.
  keywords.push_back("dbname");
  values.push_back(url.c_str());
  keywords.push_back(nullptr);
  values.push_back(nullptr);
  PGconn* conn = PQconnectdbParams(keywords.data(), values.data(), /*expand_dbname=*/1);
  if (conn == nullptr) return InternalError("job store " + name + ": out of memory");
  if (PQstatus(conn) != CONNECTION_OK) {
    const std::string message = Scrub(OneLine(PQerrorMessage(conn)), secrets);
    PQfinish(conn);
    return UnavailableError("job store " + name + ": cannot connect: " + message);
  }
  // NOTICEs (e.g. from ROLLBACK outside a transaction) would go to stderr; nothing in them is ours.
  PQsetNoticeProcessor(
      conn, [](void*, const char*) {}, nullptr);
  std::unique_ptr<PgJobStore> store(new PgJobStore(conn, name));
  {
    std::lock_guard<std::mutex> lock(store->mu_);
    BEHACT_RETURN_IF_ERROR(Migrate(store->conn_, name));
  }
  return std::unique_ptr<JobStore>(std::move(store));
}

PgJobStore::~PgJobStore() { PQfinish(conn_); }

Status PgJobStore::EnsureConnected() {
  if (PQstatus(conn_) == CONNECTION_OK) return Status::Ok();
  PQreset(conn_);
  if (PQstatus(conn_) == CONNECTION_OK) return Status::Ok();
  return UnavailableError("job store " + name_ + ": connection lost: " + OneLine(PQerrorMessage(conn_)));
}

Status PgJobStore::Save(const JobRecord& job) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(EnsureConnected());
  // The guard in the WHERE clause leaves a job another gateway took as it is (0 rows).
  static const std::string upsert_job =
      std::string("INSERT INTO jobs (") + job_rows::kJobColumns +
      ", change_seq) VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14, $15, $16, $17, $18, $19, "
      "$20, nextval('job_changes')) ON CONFLICT (id) DO UPDATE SET " +
      job_rows::UpsertAssignments() +
      ", change_seq = EXCLUDED.change_seq WHERE jobs.gateway = '' OR jobs.gateway = EXCLUDED.gateway";
  const std::string insert_step = std::string("INSERT INTO steps (job_id, idx, ") + job_rows::kStepColumns +
                                  ") VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9)";
  return InTransaction(conn_, name_, "BEGIN", [&]() -> Status {
    BEHACT_ASSIGN_OR_RETURN(Result written, Exec(conn_, name_, "write job", upsert_job, job_rows::JobColumns(job)));
    if (written.Affected() == 0) {
      BEHACT_ASSIGN_OR_RETURN(Result holder,
                              Exec(conn_, name_, "read job", "SELECT gateway FROM jobs WHERE id = $1", {job.id}));
      return FailedPreconditionError("command " + job.id + " belongs to gateway '" +
                                     (holder.rows() > 0 ? holder.Text(0, 0) : std::string("?")) + "' now");
    }
    BEHACT_RETURN_IF_ERROR(Exec(conn_, name_, "clear steps", "DELETE FROM steps WHERE job_id = $1", {job.id}).status());
    for (size_t i = 0; i < job.steps.size(); ++i) {
      std::vector<std::string> params = {job.id, std::to_string(i)};
      for (std::string& column : job_rows::StepColumns(job.steps[i])) params.push_back(std::move(column));
      BEHACT_RETURN_IF_ERROR(Exec(conn_, name_, "write step", insert_step, params).status());
    }
    return Status::Ok();
  });
}

StatusOr<JobRecord> PgJobStore::Load(const std::string& id) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(EnsureConnected());
  JobRecord job;
  BEHACT_RETURN_IF_ERROR(InTransaction(conn_, name_, "BEGIN ISOLATION LEVEL REPEATABLE READ READ ONLY", [&]() -> Status {
    BEHACT_ASSIGN_OR_RETURN(job, LoadIn(conn_, name_, id));
    return Status::Ok();
  }));
  return job;
}

StatusOr<std::vector<JobRecord>> PgJobStore::List(int limit) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(EnsureConnected());
  // A negative limit lists every job, as SQLite's LIMIT does.
  const std::string newest =
      "FROM jobs ORDER BY created_ms DESC, id DESC LIMIT CASE WHEN $1::bigint < 0 THEN NULL ELSE $1::bigint END";
  return ReadJobs(conn_, name_, std::string("SELECT ") + job_rows::kJobColumns + " " + newest,
                  std::string("SELECT s.job_id, ") + job_rows::kStepColumns + " FROM steps s JOIN (SELECT id " +
                      newest + ") newest ON newest.id = s.job_id ORDER BY s.job_id, s.idx",
                  {std::to_string(limit)});
}

StatusOr<int> PgJobStore::MarkInFlightFailed(const std::string& reason) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(EnsureConnected());
  const std::string in_flight_jobs = std::string("(SELECT id FROM jobs WHERE status IN ") + kInFlight + ")";
  int marked = 0;
  BEHACT_RETURN_IF_ERROR(InTransaction(conn_, name_, "BEGIN", [&]() -> Status {
    BEHACT_RETURN_IF_ERROR(Exec(conn_, name_, "mark steps",
                                "UPDATE steps SET status = 'failed', error_code = 'aborted', error_message = $1 "
                                "WHERE status = 'running' AND job_id IN " +
                                    in_flight_jobs,
                                {reason})
                               .status());
    // The steps that never ran end skipped, as after any failed step.
    BEHACT_RETURN_IF_ERROR(
        Exec(conn_, name_, "mark pending steps",
             "UPDATE steps SET status = 'skipped' WHERE status = 'pending' AND job_id IN " + in_flight_jobs)
            .status());
    BEHACT_ASSIGN_OR_RETURN(
        Result jobs, Exec(conn_, name_, "mark jobs",
                          std::string("UPDATE jobs SET status = 'failed', error_code = 'aborted', error_message = $1, "
                                      "updated_ms = $2 WHERE status IN ") +
                              kInFlight,
                          {reason, std::to_string(NowMs())}));
    marked = jobs.Affected();
    return Exec(conn_, name_, "free cells", "UPDATE cells SET job_id = '', gateway = '', lease_until_ms = 0").status();
  }));
  return marked;
}

Status PgJobStore::Ping() {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(EnsureConnected());
  return Exec(conn_, name_, "ping", "SELECT 1").status();
}

StatusOr<int> PgJobStore::CountQueued(const std::string& cell) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(EnsureConnected());
  BEHACT_ASSIGN_OR_RETURN(Result r, Exec(conn_, name_, "count queued",
                                         "SELECT count(*) FROM jobs WHERE status = 'queued' AND gateway = '' AND "
                                         "($1 = '' OR cell = $1)",
                                         {cell}));
  return static_cast<int>(r.Int(0, 0));
}

StatusOr<std::optional<JobRecord>> PgJobStore::Claim(const std::string& cell, const std::string& gateway,
                                                    int lease_ms) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(EnsureConnected());
  std::optional<JobRecord> claimed;
  BEHACT_RETURN_IF_ERROR(InTransaction(conn_, name_, "BEGIN", [&]() -> Status {
    // A cell another gateway is claiming right now is skipped, not waited for.
    BEHACT_ASSIGN_OR_RETURN(
        Result row, Exec(conn_, name_, "lock cell",
                         std::string("SELECT ") + kCellColumns + " FROM cells WHERE name = $1 FOR UPDATE SKIP LOCKED",
                         {cell}));
    if (row.rows() == 0) {
      BEHACT_ASSIGN_OR_RETURN(Result exists,
                              Exec(conn_, name_, "find cell", "SELECT 1 FROM cells WHERE name = $1", {cell}));
      if (exists.rows() == 0) return NotFoundError("no cell named '" + cell + "' is registered");
      return Status::Ok();
    }
    int64_t now = 0;
    const CellRecord c = CellsFrom(row, &now).front();
    if (c.busy) return Status::Ok();
    std::vector<std::string> failed;
    if (!c.job_id.empty()) BEHACT_RETURN_IF_ERROR(FailExpiredIn(conn_, name_, c, now, gateway, &failed));
    BEHACT_ASSIGN_OR_RETURN(
        Result next, Exec(conn_, name_, "read queue",
                          "SELECT id FROM jobs WHERE status = 'queued' AND gateway = '' AND (cell = '' OR cell = $1) "
                          "ORDER BY created_ms, seq LIMIT 1 FOR UPDATE SKIP LOCKED",
                          {cell}));
    if (next.rows() == 0) return Status::Ok();
    const std::string id = next.Text(0, 0);
    BEHACT_RETURN_IF_ERROR(Exec(conn_, name_, "claim job",
                                "UPDATE jobs SET cell = $2, gateway = $3, version = version + 1, updated_ms = $4, "
                                "change_seq = nextval('job_changes') WHERE id = $1",
                                {id, cell, gateway, std::to_string(NowMs())})
                               .status());
    BEHACT_RETURN_IF_ERROR(Exec(conn_, name_, "lease cell",
                                std::string("UPDATE cells SET job_id = $2, gateway = $3, lease_until_ms = ") + kNowMs +
                                    " + $4::bigint WHERE name = $1",
                                {cell, id, gateway, std::to_string(lease_ms)})
                               .status());
    BEHACT_ASSIGN_OR_RETURN(JobRecord job, LoadIn(conn_, name_, id));
    claimed = std::move(job);
    return Status::Ok();
  }));
  return claimed;
}

StatusOr<LeaseState> PgJobStore::Renew(const std::string& cell, const std::string& gateway, const std::string& job_id,
                                       int lease_ms) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(EnsureConnected());
  BEHACT_ASSIGN_OR_RETURN(
      Result r, Exec(conn_, name_, "renew lease",
                     std::string("UPDATE cells SET lease_until_ms = ") + kNowMs +
                         " + $4::bigint WHERE name = $1 AND gateway = $2 AND job_id = $3 "
                         "RETURNING (SELECT cancel_requested FROM jobs WHERE id = $3)",
                     {cell, gateway, job_id, std::to_string(lease_ms)}));
  LeaseState state;
  state.held = r.rows() == 1;
  if (state.held) {
    state.cancel_requested = r.Text(0, 0) == "t";
  } else {
    BEHACT_ASSIGN_OR_RETURN(
        Result c, Exec(conn_, name_, "read job", "SELECT cancel_requested FROM jobs WHERE id = $1", {job_id}));
    state.cancel_requested = c.rows() == 1 && c.Text(0, 0) == "t";
  }
  return state;
}

Status PgJobStore::Release(const std::string& cell, const std::string& gateway, const std::string& job_id) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(EnsureConnected());
  return Exec(conn_, name_, "release cell",
              "UPDATE cells SET job_id = '', gateway = '', lease_until_ms = 0 WHERE name = $1 AND gateway = $2 AND "
              "job_id = $3",
              {cell, gateway, job_id})
      .status();
}

StatusOr<std::vector<std::string>> PgJobStore::FailExpiredLeases(const std::string& gateway) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(EnsureConnected());
  std::vector<std::string> failed;
  BEHACT_RETURN_IF_ERROR(InTransaction(conn_, name_, "BEGIN", [&]() -> Status {
    BEHACT_ASSIGN_OR_RETURN(
        Result rows, Exec(conn_, name_, "find expired leases",
                          std::string("SELECT ") + kCellColumns + " FROM cells WHERE job_id <> '' AND lease_until_ms < " +
                              kNowMs + " FOR UPDATE SKIP LOCKED"));
    int64_t now = 0;
    for (const CellRecord& c : CellsFrom(rows, &now)) {
      BEHACT_RETURN_IF_ERROR(FailExpiredIn(conn_, name_, c, now, gateway, &failed));
    }
    return Status::Ok();
  }));
  return failed;
}

StatusOr<bool> PgJobStore::CancelIfQueued(const std::string& id, const std::string& message) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(EnsureConnected());
  BEHACT_ASSIGN_OR_RETURN(
      Result r, Exec(conn_, name_, "cancel job",
                     "UPDATE jobs SET status = 'cancelled', error_code = 'cancelled', error_message = $2, "
                     "version = version + 1, updated_ms = $3, change_seq = nextval('job_changes') "
                     "WHERE id = $1 AND status = 'queued' AND gateway = ''",
                     {id, message, std::to_string(NowMs())}));
  return r.Affected() == 1;
}

StatusOr<std::vector<std::string>> PgJobStore::CancelQueued(const std::string& message) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(EnsureConnected());
  BEHACT_ASSIGN_OR_RETURN(
      Result r, Exec(conn_, name_, "cancel queued",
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
  BEHACT_RETURN_IF_ERROR(EnsureConnected());
  return Exec(conn_, name_, "request cancel", "UPDATE jobs SET cancel_requested = true WHERE id = $1", {id}).status();
}

StatusOr<int64_t> PgJobStore::ChangeMark() {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(EnsureConnected());
  BEHACT_ASSIGN_OR_RETURN(Result r, Exec(conn_, name_, "read change mark",
                                         "SELECT coalesce(max(change_seq), 0) + count(*) FROM jobs"));
  return r.Int(0, 0);
}

Status PgJobStore::RegisterCell(const CellRecord& cell) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(EnsureConnected());
  return Exec(conn_, name_, "register cell",
              "INSERT INTO cells (name, bridge, sim) VALUES ($1, $2, $3) ON CONFLICT (name) DO UPDATE SET "
              "bridge = EXCLUDED.bridge, sim = EXCLUDED.sim",
              {cell.name, cell.bridge, cell.sim})
      .status();
}

Status PgJobStore::SetCellHealth(const std::string& name, bool ok, const std::string& error) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(EnsureConnected());
  return Exec(conn_, name_, "cell health",
              std::string("UPDATE cells SET arm_ok = $2, arm_error = $3, probed_ms = ") + kNowMs + " WHERE name = $1",
              {name, ok ? "true" : "false", error})
      .status();
}

StatusOr<std::vector<CellRecord>> PgJobStore::ListCells() {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(EnsureConnected());
  BEHACT_ASSIGN_OR_RETURN(
      Result r, Exec(conn_, name_, "read cells", std::string("SELECT ") + kCellColumns + " FROM cells ORDER BY name"));
  return CellsFrom(r, nullptr);
}

}  // namespace behact::gateway
