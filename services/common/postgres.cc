#include "services/common/postgres.h"

#include <libpq-fe.h>

#include <cstdlib>
#include <cstring>
#include <set>
#include <utility>

namespace behact::pg {
namespace {

// Connection options the URL may override: a bounded connect, and TCP keepalives plus a TCP user
// timeout so that a peer gone silent ends a call (about 25-30 s) instead of blocking it forever.
constexpr std::pair<const char*, const char*> kConnectionDefaults[] = {
    {"connect_timeout", "5"},  {"keepalives_idle", "10"},     {"keepalives_interval", "5"},
    {"keepalives_count", "3"}, {"tcp_user_timeout", "30000"},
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

StatusOr<UrlParts> ParseUrl(const std::string& url, const std::string& owner) {
  char* error = nullptr;
  PQconninfoOption* options = PQconninfoParse(url.c_str(), &error);
  if (options == nullptr) {
    const std::string message = error ? error : "out of memory";
    PQfreemem(error);
    return InvalidArgumentError(owner + ": invalid PostgreSQL URL: " + Scrub(OneLine(message), RawPasswords(url)));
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
Status CheckNumbers(const UrlParts& parts, const std::string& prefix) {
  size_t begin = 0;
  while (begin <= parts.port.size()) {
    size_t end = parts.port.find(',', begin);
    if (end == std::string::npos) end = parts.port.size();
    const std::string port = parts.port.substr(begin, end - begin);
    const bool digits = !port.empty() && port.size() <= 5 && port.find_first_not_of("0123456789") == std::string::npos;
    if (!port.empty() && (!digits || std::atoi(port.c_str()) < 1 || std::atoi(port.c_str()) > 65535)) {
      return InvalidArgumentError(prefix + ": invalid port in the URL (expected 1..65535)");
    }
    begin = end + 1;
  }
  const std::string& timeout = parts.connect_timeout;
  if (!timeout.empty() && timeout.find_first_not_of("0123456789") != std::string::npos) {
    return InvalidArgumentError(prefix + ": invalid connect_timeout in the URL (expected seconds)");
  }
  return Status::Ok();
}

bool HasPrefix(const char* s, const char* prefix) {
  return s != nullptr && std::strncmp(s, prefix, std::strlen(prefix)) == 0;
}

bool IsIdentifier(const std::string& s) {
  if (s.empty() || s.size() > 63 || (s[0] >= '0' && s[0] <= '9')) return false;
  return s.find_first_not_of("abcdefghijklmnopqrstuvwxyz0123456789_") == std::string::npos;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Result

Result::~Result() { PQclear(result_); }

Result::Result(Result&& other) noexcept : result_(std::exchange(other.result_, nullptr)) {}

Result& Result::operator=(Result&& other) noexcept {
  if (this != &other) {
    PQclear(result_);
    result_ = std::exchange(other.result_, nullptr);
  }
  return *this;
}

int Result::rows() const { return PQntuples(result_); }
int Result::columns() const { return PQnfields(result_); }

std::string Result::Text(int row, int col) const {
  return std::string(PQgetvalue(result_, row, col), static_cast<size_t>(PQgetlength(result_, row, col)));
}

int64_t Result::Int(int row, int col) const { return std::strtoll(PQgetvalue(result_, row, col), nullptr, 10); }

int Result::Affected() const { return std::atoi(PQcmdTuples(result_)); }

// ---------------------------------------------------------------------------------------------
// URLs

bool IsPostgresUrl(const std::string& s) { return s.rfind("postgresql://", 0) == 0 || s.rfind("postgres://", 0) == 0; }

std::string UrlName(const std::string& url) {
  auto parts = ParseUrl(url, "");
  return parts.ok() ? NameOf(*parts) : "postgresql://(invalid URL)";
}

// ---------------------------------------------------------------------------------------------
// Connection

StatusOr<std::unique_ptr<Connection>> Connection::Open(const std::string& url, std::string owner) {
  BEHACT_ASSIGN_OR_RETURN(UrlParts parts, ParseUrl(url, owner));
  std::string name = NameOf(parts);
  BEHACT_RETURN_IF_ERROR(CheckNumbers(parts, owner + " " + name));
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
  if (conn == nullptr) return InternalError(owner + " " + name + ": out of memory");
  if (PQstatus(conn) != CONNECTION_OK) {
    const std::string message = Scrub(OneLine(PQerrorMessage(conn)), secrets);
    PQfinish(conn);
    return UnavailableError(owner + " " + name + ": cannot connect: " + message);
  }
  // NOTICEs (e.g. from ROLLBACK outside a transaction) would go to stderr; nothing in them is ours.
  PQsetNoticeProcessor(
      conn, [](void*, const char*) {}, nullptr);
  return std::unique_ptr<Connection>(new Connection(conn, std::move(owner), std::move(name)));
}

Connection::~Connection() { PQfinish(conn_); }

Status Connection::EnsureConnected() {
  if (PQstatus(conn_) == CONNECTION_OK) return Status::Ok();
  PQreset(conn_);
  if (PQstatus(conn_) == CONNECTION_OK) return Status::Ok();
  return UnavailableError(owner_ + " " + name_ + ": connection lost: " + OneLine(PQerrorMessage(conn_)));
}

Status Connection::Failure(const std::string& what, const PGresult* result) const {
  std::string message = OneLine(result != nullptr ? PQresultErrorMessage(result) : "");
  if (message.empty()) message = OneLine(PQerrorMessage(conn_));
  const char* state = result != nullptr ? PQresultErrorField(result, PG_DIAG_SQLSTATE) : nullptr;
  if (PQstatus(conn_) == CONNECTION_BAD || HasPrefix(state, "08") || HasPrefix(state, "57P")) {
    return UnavailableError(owner_ + " " + name_ + ": connection lost: " + message);
  }
  return InternalError(owner_ + " " + name_ + ": " + what + ": " + message);
}

StatusOr<Result> Connection::Exec(const std::string& what, const std::string& sql,
                                  const std::vector<std::string>& params) {
  std::vector<const char*> values;
  values.reserve(params.size());
  for (const std::string& p : params) {
    // A text parameter ends at its first NUL byte: refuse the value rather than store it cut.
    if (p.find('\0') != std::string::npos) {
      return InvalidArgumentError(owner_ + " " + name_ + ": " + what +
                                  ": a value contains a NUL character, which PostgreSQL text cannot hold");
    }
    values.push_back(p.c_str());
  }
  Result r(PQexecParams(conn_, sql.c_str(), static_cast<int>(values.size()), nullptr, values.data(), nullptr, nullptr,
                        /*resultFormat=*/0));
  const ExecStatusType status = PQresultStatus(r.result_);
  if (status == PGRES_COMMAND_OK || status == PGRES_TUPLES_OK) return r;
  return Failure(what, r.result_);
}

Status Connection::ExecScript(const std::string& what, const char* sql) {
  Result r(PQexec(conn_, sql));
  const ExecStatusType status = PQresultStatus(r.result_);
  if (status == PGRES_COMMAND_OK || status == PGRES_TUPLES_OK) return Status::Ok();
  return Failure(what, r.result_);
}

Status Connection::InTransaction(const char* begin, const std::function<Status()>& body) {
  if (auto r = Exec("begin", begin); !r.ok()) return r.status();
  Status s = body();
  if (s.ok()) {
    if (auto r = Exec("commit", "COMMIT"); !r.ok()) s = r.status();
  }
  if (!s.ok()) PQclear(PQexec(conn_, "ROLLBACK"));  // fails harmlessly when the connection is gone
  return s;
}

Status Connection::Migrate(const std::vector<Migration>& migrations, int64_t lock_key, const std::string& table) {
  if (!IsIdentifier(table)) {
    return InvalidArgumentError(owner_ + " " + name_ + ": '" + table + "' is not a plain table name");
  }
  const std::string key = std::to_string(lock_key);
  std::set<int> applied;
  // Takes the lock and reads the applied versions. The version table is created under the lock
  // too, so that two first starts do not both create it; looking it up first needs no CREATE
  // privilege once it exists.
  const auto lock_and_read = [&]() -> Status {
    BEHACT_RETURN_IF_ERROR(Exec("lock migrations", "SELECT pg_advisory_xact_lock($1::bigint)", {key}).status());
    BEHACT_ASSIGN_OR_RETURN(Result missing, Exec("find " + table, "SELECT to_regclass($1::text) IS NULL", {table}));
    if (missing.rows() == 1 && missing.Text(0, 0) == "t") {
      BEHACT_RETURN_IF_ERROR(Exec("create " + table, "CREATE TABLE " + table +
                                                         " (version integer PRIMARY KEY, "
                                                         "applied_at timestamptz NOT NULL DEFAULT now())")
                                 .status());
    }
    BEHACT_ASSIGN_OR_RETURN(Result versions, Exec("read " + table, "SELECT version FROM " + table));
    applied.clear();
    for (int i = 0; i < versions.rows(); ++i) applied.insert(static_cast<int>(versions.Int(i, 0)));
    return Status::Ok();
  };
  BEHACT_RETURN_IF_ERROR(InTransaction("BEGIN", lock_and_read));
  for (const Migration& m : migrations) {
    if (applied.count(m.version)) continue;
    const std::string what = "migration " + std::to_string(m.version);
    BEHACT_RETURN_IF_ERROR(InTransaction("BEGIN", [&]() -> Status {
      BEHACT_RETURN_IF_ERROR(lock_and_read());
      if (applied.count(m.version)) return Status::Ok();  // another process applied it meanwhile
      BEHACT_RETURN_IF_ERROR(ExecScript(what, m.sql));
      return Exec(what, "INSERT INTO " + table + " (version) VALUES ($1::integer)", {std::to_string(m.version)})
          .status();
    }));
  }
  return Status::Ok();
}

}  // namespace behact::pg
