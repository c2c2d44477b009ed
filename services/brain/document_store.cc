#include "services/brain/document_store.h"

#include <set>

#include <sqlite3.h>
#include <nlohmann/json.hpp>

#include "services/common/config.h"
#include "services/common/sqlite_statement.h"

namespace behact::brain {
namespace {

using Stmt = sqlite::Statement;

}  // namespace

StatusOr<Document> DocumentFromRow(const std::string& id, const std::string& body, const std::string& store) {
  nlohmann::json j = nlohmann::json::parse(body, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) return DataLossError(store + ": row '" + id + "' is not valid JSON");
  return DocumentFromJson(j, store + " row '" + id + "'");
}

StatusOr<std::unique_ptr<DocumentStore>> SqliteDocumentStore::Open(const std::string& path) {
  sqlite3* db = nullptr;
  const int rc =
      sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_FULLMUTEX, nullptr);
  if (rc != SQLITE_OK) {
    std::string msg = db ? sqlite3_errmsg(db) : "out of memory";
    sqlite3_close(db);
    return UnavailableError("cannot open brain database '" + path + "': " + msg);
  }
  std::unique_ptr<SqliteDocumentStore> store(new SqliteDocumentStore(db, path));
  sqlite3_busy_timeout(db, 2000);
  if (path != ":memory:") BEHACT_RETURN_IF_ERROR(store->Exec("PRAGMA journal_mode=WAL"));
  BEHACT_RETURN_IF_ERROR(
      store->Exec("CREATE TABLE IF NOT EXISTS documents (id TEXT PRIMARY KEY, kind TEXT NOT NULL, "
                  "source TEXT NOT NULL, body TEXT NOT NULL);"
                  "CREATE TABLE IF NOT EXISTS tombstones (id TEXT PRIMARY KEY);"));
  return std::unique_ptr<DocumentStore>(std::move(store));
}

SqliteDocumentStore::~SqliteDocumentStore() { sqlite3_close(db_); }

Status SqliteDocumentStore::Exec(const std::string& sql) {
  char* err = nullptr;
  if (sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &err) != SQLITE_OK) {
    std::string msg = err ? err : "unknown error";
    sqlite3_free(err);
    return UnavailableError("sqlite: " + msg);
  }
  return Status::Ok();
}

Status SqliteDocumentStore::Seed(const std::vector<Document>& documents) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(Exec("BEGIN IMMEDIATE"));
  auto fail = [&](const std::string& what) {
    Status s = UnavailableError("sqlite: " + what + ": " + sqlite3_errmsg(db_));
    (void)Exec("ROLLBACK");
    return s;
  };
  std::set<std::string> tomb;
  {
    Stmt q(db_, "SELECT id FROM tombstones");
    if (!q.ok()) return fail("select tombstones");
    while (q.Step() == SQLITE_ROW) tomb.insert(q.ColText(0));
  }
  std::set<std::string> seeded;
  for (const Document& d : documents) {
    if (tomb.count(d.id)) continue;
    seeded.insert(d.id);
    Stmt up(db_,
            "INSERT INTO documents(id, kind, source, body) VALUES(?1, ?2, 'kb', ?3) "
            "ON CONFLICT(id) DO UPDATE SET kind = excluded.kind, body = excluded.body WHERE source = 'kb'");
    if (!up.ok()) return fail("prepare upsert");
    up.Text(1, d.id);
    up.Text(2, d.kind);
    up.Text(3, DumpJson(DocumentToJson(d)));
    if (up.Step() != SQLITE_DONE) return fail("upsert " + d.id);
  }
  std::vector<std::string> stale;
  {
    Stmt q(db_, "SELECT id FROM documents WHERE source = 'kb'");
    if (!q.ok()) return fail("select kb rows");
    while (q.Step() == SQLITE_ROW) {
      std::string id = q.ColText(0);
      if (!seeded.count(id)) stale.push_back(id);
    }
  }
  for (const std::string& id : stale) {
    Stmt del(db_, "DELETE FROM documents WHERE id = ?1");
    del.Text(1, id);
    if (del.Step() != SQLITE_DONE) return fail("delete " + id);
  }
  return Exec("COMMIT");
}

Status SqliteDocumentStore::Add(const Document& d) {
  std::lock_guard<std::mutex> lock(mu_);
  Stmt ins(db_, "INSERT INTO documents(id, kind, source, body) VALUES(?1, ?2, 'admin', ?3)");
  if (!ins.ok()) return UnavailableError(std::string("sqlite: ") + sqlite3_errmsg(db_));
  ins.Text(1, d.id);
  ins.Text(2, d.kind);
  ins.Text(3, DumpJson(DocumentToJson(d)));
  const int rc = ins.Step();
  if (rc == SQLITE_CONSTRAINT) return Status(StatusCode::kAlreadyExists, "document '" + d.id + "' already exists");
  if (rc != SQLITE_DONE) return UnavailableError(std::string("sqlite: ") + sqlite3_errmsg(db_));
  Stmt untomb(db_, "DELETE FROM tombstones WHERE id = ?1");
  untomb.Text(1, d.id);
  untomb.Step();
  return Status::Ok();
}

Status SqliteDocumentStore::Remove(const std::string& id) {
  std::lock_guard<std::mutex> lock(mu_);
  std::string source;
  {
    Stmt q(db_, "SELECT source FROM documents WHERE id = ?1");
    q.Text(1, id);
    if (q.Step() != SQLITE_ROW) return NotFoundError("no document '" + id + "'");
    source = q.ColText(0);
  }
  Stmt del(db_, "DELETE FROM documents WHERE id = ?1");
  del.Text(1, id);
  if (del.Step() != SQLITE_DONE) return UnavailableError(std::string("sqlite: ") + sqlite3_errmsg(db_));
  if (source == "kb") {
    Stmt t(db_, "INSERT OR IGNORE INTO tombstones(id) VALUES(?1)");
    t.Text(1, id);
    if (t.Step() != SQLITE_DONE) return UnavailableError(std::string("sqlite: ") + sqlite3_errmsg(db_));
  }
  return Status::Ok();
}

StatusOr<int64_t> SqliteDocumentStore::DataVersion() {
  Stmt q(db_, "PRAGMA data_version");
  if (!q.ok() || q.Step() != SQLITE_ROW) return UnavailableError(std::string("sqlite: ") + sqlite3_errmsg(db_));
  return q.ColInt(0);
}

StatusOr<int64_t> SqliteDocumentStore::Revision() {
  std::lock_guard<std::mutex> lock(mu_);
  return DataVersion();
}

StatusOr<DocumentSet> SqliteDocumentStore::LoadAll() {
  std::lock_guard<std::mutex> lock(mu_);
  DocumentSet out;
  // Read before the rows: a commit landing in between makes the revision older than the rows,
  // which costs one extra reload, never a missed change.
  BEHACT_ASSIGN_OR_RETURN(out.revision, DataVersion());
  Stmt q(db_, "SELECT id, body FROM documents ORDER BY rowid");
  if (!q.ok()) return UnavailableError(std::string("sqlite: ") + sqlite3_errmsg(db_));
  int rc;
  while ((rc = q.Step()) == SQLITE_ROW) {
    BEHACT_ASSIGN_OR_RETURN(Document d, DocumentFromRow(q.ColText(0), q.ColText(1), "brain database"));
    out.documents.push_back(std::move(d));
  }
  if (rc != SQLITE_DONE) return UnavailableError(std::string("sqlite: ") + sqlite3_errmsg(db_));
  return out;
}

}  // namespace behact::brain
