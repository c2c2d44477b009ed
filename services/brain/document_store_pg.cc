#include "services/brain/document_store_pg.h"

#include <cstdint>
#include <iterator>
#include <set>
#include <utility>

#include <nlohmann/json.hpp>

#include "services/common/config.h"
#include "services/common/postgres.h"

namespace behact::brain {
namespace {

// The schema, as versioned migrations applied in order. Append new versions; never edit one
// that has shipped.
constexpr pg::Migration kMigrations[] = {
    {1, R"sql(
CREATE TABLE kb_documents (
  seq bigserial NOT NULL,
  id text PRIMARY KEY,
  kind text NOT NULL,
  source text NOT NULL CHECK (source IN ('kb', 'admin')),
  body text NOT NULL
);
CREATE INDEX kb_documents_by_seq ON kb_documents (seq);
CREATE TABLE kb_tombstones (
  id text PRIMARY KEY
);
CREATE TABLE kb_revision (
  singleton boolean PRIMARY KEY DEFAULT true CHECK (singleton),
  revision bigint NOT NULL
);
INSERT INTO kb_revision (revision) VALUES (0);
)sql"},
};
static_assert(kMigrations[std::size(kMigrations) - 1].version == PgDocumentStore::kSchemaVersion);

// pg_advisory_xact_lock keys, the same for every brain and distinct from the gateway's
// ("behactmg"): "behactkm" while migrating, "behactks" while seeding.
constexpr int64_t kMigrationLockKey = 0x6265686163746b6d;
constexpr int64_t kSeedLockKey = 0x6265686163746b73;

constexpr char kBump[] = "UPDATE kb_revision SET revision = revision + 1";

}  // namespace

PgDocumentStore::PgDocumentStore(std::unique_ptr<pg::Connection> conn) : conn_(std::move(conn)), name_(conn_->name()) {}

PgDocumentStore::~PgDocumentStore() = default;

StatusOr<std::unique_ptr<DocumentStore>> PgDocumentStore::Open(const std::string& url) {
  BEHACT_ASSIGN_OR_RETURN(std::unique_ptr<pg::Connection> conn, pg::Connection::Open(url, "knowledge base"));
  BEHACT_RETURN_IF_ERROR(
      conn->Migrate({std::begin(kMigrations), std::end(kMigrations)}, kMigrationLockKey, "kb_schema_migrations"));
  return std::unique_ptr<DocumentStore>(new PgDocumentStore(std::move(conn)));
}

Status PgDocumentStore::Seed(const std::vector<Document>& documents) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(conn_->EnsureConnected());
  return conn_->InTransaction("BEGIN", [&]() -> Status {
    BEHACT_RETURN_IF_ERROR(
        conn_->Exec("lock seed", "SELECT pg_advisory_xact_lock($1::bigint)", {std::to_string(kSeedLockKey)}).status());
    std::set<std::string> tombstones;
    {
      BEHACT_ASSIGN_OR_RETURN(pg::Result rows, conn_->Exec("read tombstones", "SELECT id FROM kb_tombstones"));
      for (int i = 0; i < rows.rows(); ++i) tombstones.insert(rows.Text(i, 0));
    }
    // Rows that already say what the file says are left alone (and not counted), so that a
    // brain restarting on an unchanged file does not make every other brain reload.
    int changed = 0;
    std::set<std::string> seeded;
    for (const Document& d : documents) {
      if (tombstones.count(d.id)) continue;
      seeded.insert(d.id);
      BEHACT_ASSIGN_OR_RETURN(
          pg::Result r,
          conn_->Exec("seed " + d.id,
                      "INSERT INTO kb_documents (id, kind, source, body) VALUES ($1, $2, 'kb', $3) "
                      "ON CONFLICT (id) DO UPDATE SET kind = EXCLUDED.kind, body = EXCLUDED.body "
                      "WHERE kb_documents.source = 'kb' AND "
                      "(kb_documents.kind, kb_documents.body) IS DISTINCT FROM (EXCLUDED.kind, EXCLUDED.body)",
                      {d.id, d.kind, DumpJson(DocumentToJson(d))}));
      changed += r.Affected();
    }
    BEHACT_ASSIGN_OR_RETURN(pg::Result kb_rows,
                            conn_->Exec("read kb rows", "SELECT id FROM kb_documents WHERE source = 'kb'"));
    for (int i = 0; i < kb_rows.rows(); ++i) {
      const std::string id = kb_rows.Text(i, 0);
      if (seeded.count(id)) continue;
      BEHACT_ASSIGN_OR_RETURN(pg::Result r,
                              conn_->Exec("delete " + id, "DELETE FROM kb_documents WHERE id = $1", {id}));
      changed += r.Affected();
    }
    if (changed == 0) return Status::Ok();
    return conn_->Exec("bump revision", kBump).status();
  });
}

Status PgDocumentStore::Add(const Document& d) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(conn_->EnsureConnected());
  return conn_->InTransaction("BEGIN", [&]() -> Status {
    BEHACT_ASSIGN_OR_RETURN(pg::Result r, conn_->Exec("add " + d.id,
                                                      "INSERT INTO kb_documents (id, kind, source, body) "
                                                      "VALUES ($1, $2, 'admin', $3) ON CONFLICT (id) DO NOTHING",
                                                      {d.id, d.kind, DumpJson(DocumentToJson(d))}));
    if (r.Affected() == 0) return Status(StatusCode::kAlreadyExists, "document '" + d.id + "' already exists");
    BEHACT_RETURN_IF_ERROR(
        conn_->Exec("clear tombstone " + d.id, "DELETE FROM kb_tombstones WHERE id = $1", {d.id}).status());
    return conn_->Exec("bump revision", kBump).status();
  });
}

Status PgDocumentStore::Remove(const std::string& id) {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(conn_->EnsureConnected());
  return conn_->InTransaction("BEGIN", [&]() -> Status {
    BEHACT_ASSIGN_OR_RETURN(
        pg::Result r, conn_->Exec("remove " + id, "DELETE FROM kb_documents WHERE id = $1 RETURNING source", {id}));
    if (r.rows() == 0) return NotFoundError("no document '" + id + "'");
    if (r.Text(0, 0) == "kb") {
      BEHACT_RETURN_IF_ERROR(
          conn_->Exec("tombstone " + id, "INSERT INTO kb_tombstones (id) VALUES ($1) ON CONFLICT (id) DO NOTHING", {id})
              .status());
    }
    return conn_->Exec("bump revision", kBump).status();
  });
}

StatusOr<DocumentSet> PgDocumentStore::LoadAll() {
  std::vector<std::pair<std::string, std::string>> rows;  // id, body
  DocumentSet out;
  {
    std::lock_guard<std::mutex> lock(mu_);
    BEHACT_RETURN_IF_ERROR(conn_->EnsureConnected());
    // One snapshot: the revision is exactly the one of the rows read.
    BEHACT_RETURN_IF_ERROR(conn_->InTransaction("BEGIN ISOLATION LEVEL REPEATABLE READ READ ONLY", [&]() -> Status {
      BEHACT_ASSIGN_OR_RETURN(pg::Result revision, conn_->Exec("read revision", "SELECT revision FROM kb_revision"));
      if (revision.rows() != 1) return DataLossError("knowledge base " + name_ + ": kb_revision has no row");
      out.revision = revision.Int(0, 0);
      BEHACT_ASSIGN_OR_RETURN(pg::Result documents,
                              conn_->Exec("read documents", "SELECT id, body FROM kb_documents ORDER BY seq"));
      rows.reserve(static_cast<size_t>(documents.rows()));
      for (int i = 0; i < documents.rows(); ++i) rows.emplace_back(documents.Text(i, 0), documents.Text(i, 1));
      return Status::Ok();
    }));
  }
  out.documents.reserve(rows.size());
  for (const auto& [id, body] : rows) {
    BEHACT_ASSIGN_OR_RETURN(Document d, DocumentFromRow(id, body, "knowledge base " + name_));
    out.documents.push_back(std::move(d));
  }
  return out;
}

StatusOr<int64_t> PgDocumentStore::Revision() {
  std::lock_guard<std::mutex> lock(mu_);
  BEHACT_RETURN_IF_ERROR(conn_->EnsureConnected());
  BEHACT_ASSIGN_OR_RETURN(pg::Result r, conn_->Exec("read revision", "SELECT revision FROM kb_revision"));
  if (r.rows() != 1) return DataLossError("knowledge base " + name_ + ": kb_revision has no row");
  return r.Int(0, 0);
}

}  // namespace behact::brain
