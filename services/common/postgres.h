#pragma once
/// PostgreSQL client over libpq: the one home of the connection handling, error mapping and
/// versioned migrations that every store keeping its state in PostgreSQL shares.
///
/// URLs: postgresql://[USER[:PASSWORD]@]HOST[:PORT]/DATABASE[?OPTION=VALUE...] (libpq's URI form;
/// postgres:// too). Unless the URL sets them, a connection gets connect_timeout=5 (seconds) and
/// TCP keepalives plus a TCP user timeout, so that a call on a network gone silent ends within
/// about 30 s instead of blocking.
///
/// Messages: every message starts with the connection's owner and its name, e.g.
/// "knowledge base postgresql://HOST:PORT/DATABASE: cannot connect: ..." or "...: connection
/// lost: ..."; they are one line and never contain the password.
///
/// Failure modes: a malformed URL (unparseable, a port outside 1..65535, a non-numeric
/// connect_timeout, an unknown option) is INVALID_ARGUMENT; a server that cannot be reached is
/// UNAVAILABLE within the connect timeout; a connection lost during a call (SQLSTATE class 08,
/// the server shutting down: 57P, or libpq's CONNECTION_BAD) is UNAVAILABLE ("connection lost");
/// any other failed statement is INTERNAL naming what failed.

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "services/common/status.h"

struct pg_conn;
struct pg_result;

namespace behact::pg {

/// One statement's result rows (owns libpq's PGresult). Movable, not copyable.
class Result {
 public:
  explicit Result(pg_result* result) : result_(result) {}
  ~Result();
  Result(Result&& other) noexcept;
  Result& operator=(Result&& other) noexcept;
  Result(const Result&) = delete;
  Result& operator=(const Result&) = delete;

  int rows() const;
  int columns() const;
  /// The value at (`row`, `col`) as text ("" for NULL).
  std::string Text(int row, int col) const;
  /// The value at (`row`, `col`) read as a decimal integer (0 when it is not one).
  int64_t Int(int row, int col) const;
  /// Rows an INSERT, UPDATE or DELETE touched.
  int Affected() const;

 private:
  friend class Connection;
  pg_result* result_;
};

/// One step of a schema: constant SQL (no values), applied once, in one transaction.
struct Migration {
  int version;
  const char* sql;
};

/// True when `s` starts with postgresql:// or postgres://.
bool IsPostgresUrl(const std::string& s);

/// `url` as messages name it: postgresql://HOST:PORT/DATABASE, libpq's defaults filled in, user
/// and password left out; "postgresql://(invalid URL)" when libpq cannot parse it.
std::string UrlName(const std::string& url);

/// One libpq connection. Not thread-safe: the owner serialises every call (a mutex).
class Connection {
 public:
  /// Connects to `url`. `owner` ("job store", "knowledge base") starts every message.
  /// INVALID_ARGUMENT for a malformed URL, UNAVAILABLE ("cannot connect") when the server
  /// does not answer within the connect timeout.
  static StatusOr<std::unique_ptr<Connection>> Open(const std::string& url, std::string owner);
  ~Connection();
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;

  /// postgresql://HOST:PORT/DATABASE.
  const std::string& name() const { return name_; }

  /// OK when the connection is up; after a lost connection, resets it once (at most one
  /// connect timeout) and is UNAVAILABLE ("connection lost") when that fails too.
  Status EnsureConnected();

  /// Runs one statement with `params` bound as text parameters $1, $2, ... (values never enter
  /// the SQL). `what` names the statement in messages. INVALID_ARGUMENT, without running it,
  /// when a value contains a NUL byte (PostgreSQL text cannot hold one).
  StatusOr<Result> Exec(const std::string& what, const std::string& sql, const std::vector<std::string>& params = {});

  /// Runs a constant script of several statements (a migration).
  Status ExecScript(const std::string& what, const char* sql);

  /// Runs `body` between `begin` ("BEGIN", "BEGIN ISOLATION LEVEL ...") and COMMIT, rolling back
  /// when `body` or the COMMIT fails; returns the first failure.
  Status InTransaction(const char* begin, const std::function<Status()>& body);

  /// Applies the `migrations` (ascending versions) that the database lacks, each in one
  /// transaction holding pg_advisory_xact_lock(`lock_key`), so that processes starting together
  /// apply each once; records them in `table` (version integer PRIMARY KEY, applied_at
  /// timestamptz), created on first use. `table` is an identifier of the caller's
  /// ([a-z_][a-z0-9_]*; INVALID_ARGUMENT otherwise). An up-to-date database gets none.
  Status Migrate(const std::vector<Migration>& migrations, int64_t lock_key, const std::string& table);

 private:
  Connection(pg_conn* conn, std::string owner, std::string name)
      : conn_(conn), owner_(std::move(owner)), name_(std::move(name)) {}
  // A failed call's status (see the header comment).
  Status Failure(const std::string& what, const pg_result* result) const;

  pg_conn* conn_;
  std::string owner_;
  std::string name_;
};

}  // namespace behact::pg
