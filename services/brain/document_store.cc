#include "services/brain/document_store.h"

#include <set>

#include <nlohmann/json.hpp>
#include <sqlite3.h>

namespace behact::brain {
namespace {

// RAII for prepared statements.
class Stmt {
 public:
  Stmt(sqlite3* db, const char* sql) { rc_ = sqlite3_prepare_v2(db, sql, -1, &stmt_, nullptr); }
  ~Stmt() { sqlite3_finalize(stmt_); }
  bool ok() const { return rc_ == SQLITE_OK; }
  sqlite3_stmt* get() { return stmt_; }
  void Bind(int i, const std::string& s) { sqlite3_bind_text(stmt_, i, s.data(), static_cast<int>(s.size()), SQLITE_TRANSIENT); }

 private:
  sqlite3_stmt* stmt_ = nullptr;
  int rc_;
};

std::string Column(sqlite3_stmt* s, int i) {
  const unsigned char* t = sqlite3_column_text(s, i);
  return t ? reinterpret_cast<const char*>(t) : "";
}

}  // namespace

StatusOr<std::unique_ptr<DocumentStore>> DocumentStore::Open(const std::string& path) {
  sqlite3* db = nullptr;
  const int rc = sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_FULLMUTEX, nullptr);
  if (rc != SQLITE_OK) {
    std::string msg = db ? sqlite3_errmsg(db) : "out of memory";
    sqlite3_close(db);
    return UnavailableError("cannot open brain database '" + path + "': " + msg);
  }
  std::unique_ptr<DocumentStore> store(new DocumentStore(db));
  sqlite3_busy_timeout(db, 2000);
  if (path != ":memory:") BEHACT_RETURN_IF_ERROR(store->Exec("PRAGMA journal_mode=WAL"));
  BEHACT_RETURN_IF_ERROR(store->Exec(
      "CREATE TABLE IF NOT EXISTS documents (id TEXT PRIMARY KEY, kind TEXT NOT NULL, "
      "source TEXT NOT NULL, body TEXT NOT NULL);"
      "CREATE TABLE IF NOT EXISTS tombstones (id TEXT PRIMARY KEY);"));
  return store;
}

DocumentStore::~DocumentStore() { sqlite3_close(db_); }

Status DocumentStore::Exec(const std::string& sql) {
  char* err = nullptr;
  if (sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &err) != SQLITE_OK) {
    std::string msg = err ? err : "unknown error";
    sqlite3_free(err);
    return UnavailableError("sqlite: " + msg);
  }
  return Status::Ok();
}

Status DocumentStore::Seed(const std::vector<Document>& documents) {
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
    while (sqlite3_step(q.get()) == SQLITE_ROW) tomb.insert(Column(q.get(), 0));
  }
  std::set<std::string> seeded;
  for (const Document& d : documents) {
    if (tomb.count(d.id)) continue;
    seeded.insert(d.id);
    Stmt up(db_,
            "INSERT INTO documents(id, kind, source, body) VALUES(?1, ?2, 'kb', ?3) "
            "ON CONFLICT(id) DO UPDATE SET kind = excluded.kind, body = excluded.body WHERE source = 'kb'");
    if (!up.ok()) return fail("prepare upsert");
    up.Bind(1, d.id);
    up.Bind(2, d.kind);
    up.Bind(3, DocumentToJson(d).dump());
    if (sqlite3_step(up.get()) != SQLITE_DONE) return fail("upsert " + d.id);
  }
  std::vector<std::string> stale;
  {
    Stmt q(db_, "SELECT id FROM documents WHERE source = 'kb'");
    if (!q.ok()) return fail("select kb rows");
    while (sqlite3_step(q.get()) == SQLITE_ROW) {
      std::string id = Column(q.get(), 0);
      if (!seeded.count(id)) stale.push_back(id);
    }
  }
  for (const std::string& id : stale) {
    Stmt del(db_, "DELETE FROM documents WHERE id = ?1");
    del.Bind(1, id);
    if (sqlite3_step(del.get()) != SQLITE_DONE) return fail("delete " + id);
  }
  return Exec("COMMIT");
}

Status DocumentStore::Add(const Document& d) {
  std::lock_guard<std::mutex> lock(mu_);
  Stmt ins(db_, "INSERT INTO documents(id, kind, source, body) VALUES(?1, ?2, 'admin', ?3)");
  if (!ins.ok()) return UnavailableError(std::string("sqlite: ") + sqlite3_errmsg(db_));
  ins.Bind(1, d.id);
  ins.Bind(2, d.kind);
  ins.Bind(3, DocumentToJson(d).dump());
  const int rc = sqlite3_step(ins.get());
  if (rc == SQLITE_CONSTRAINT) return Status(StatusCode::kAlreadyExists, "document '" + d.id + "' already exists");
  if (rc != SQLITE_DONE) return UnavailableError(std::string("sqlite: ") + sqlite3_errmsg(db_));
  Stmt untomb(db_, "DELETE FROM tombstones WHERE id = ?1");
  untomb.Bind(1, d.id);
  sqlite3_step(untomb.get());
  return Status::Ok();
}

Status DocumentStore::Remove(const std::string& id) {
  std::lock_guard<std::mutex> lock(mu_);
  std::string source;
  {
    Stmt q(db_, "SELECT source FROM documents WHERE id = ?1");
    q.Bind(1, id);
    if (sqlite3_step(q.get()) != SQLITE_ROW) return NotFoundError("no document '" + id + "'");
    source = Column(q.get(), 0);
  }
  Stmt del(db_, "DELETE FROM documents WHERE id = ?1");
  del.Bind(1, id);
  if (sqlite3_step(del.get()) != SQLITE_DONE) return UnavailableError(std::string("sqlite: ") + sqlite3_errmsg(db_));
  if (source == "kb") {
    Stmt t(db_, "INSERT OR IGNORE INTO tombstones(id) VALUES(?1)");
    t.Bind(1, id);
    if (sqlite3_step(t.get()) != SQLITE_DONE) return UnavailableError(std::string("sqlite: ") + sqlite3_errmsg(db_));
  }
  return Status::Ok();
}

StatusOr<std::vector<Document>> DocumentStore::LoadAll() {
  std::lock_guard<std::mutex> lock(mu_);
  Stmt q(db_, "SELECT id, body FROM documents ORDER BY rowid");
  if (!q.ok()) return UnavailableError(std::string("sqlite: ") + sqlite3_errmsg(db_));
  std::vector<Document> out;
  int rc;
  while ((rc = sqlite3_step(q.get())) == SQLITE_ROW) {
    const std::string id = Column(q.get(), 0);
    nlohmann::json j = nlohmann::json::parse(Column(q.get(), 1), nullptr, /*allow_exceptions=*/false);
    if (j.is_discarded()) return DataLossError("brain database: row '" + id + "' is not valid JSON");
    BEHACT_ASSIGN_OR_RETURN(Document d, DocumentFromJson(j, "brain database row '" + id + "'"));
    out.push_back(std::move(d));
  }
  if (rc != SQLITE_DONE) return UnavailableError(std::string("sqlite: ") + sqlite3_errmsg(db_));
  return out;
}

}  // namespace behact::brain
