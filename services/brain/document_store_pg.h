#pragma once
/// The knowledge base's documents in PostgreSQL, for brains that share one database (replicas
/// behind one service) and keep it off the brain's machine. Same contracts as
/// SqliteDocumentStore (document_store.h).
///
/// Tables, all prefixed `kb_` so that they live beside the gateway's in one database:
/// `kb_documents(seq, id, kind, source, body)` (seq: insertion order), `kb_tombstones(id)`, and
/// `kb_revision(revision)`, one row that every transaction changing documents (Seed, Add,
/// Remove) advances, so that other brains see that something changed. The schema is applied as
/// versioned migrations recorded in `kb_schema_migrations`, under an advisory lock of its own;
/// Seed holds another advisory lock, so brains starting together seed one after the other.
///
/// Thread safety: every method may be called from any thread (one connection behind a mutex).
///
/// Failure modes (services/common/postgres.h): a malformed URL is INVALID_ARGUMENT; a server that
/// cannot be reached at Open is UNAVAILABLE within the connect timeout (5 s unless the URL sets
/// one); a connection lost later fails that call with UNAVAILABLE ("knowledge base
/// postgresql://HOST:PORT/DB: connection lost: ..."), and the next call resets it once first.

#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "services/brain/document_store.h"

namespace behact::pg {
class Connection;
}  // namespace behact::pg

namespace behact::brain {

class PgDocumentStore final : public DocumentStore {
 public:
  /// The schema version the migrations bring a database to.
  static constexpr int kSchemaVersion = 1;

  /// Connects to `url` (postgresql://[USER[:PASSWORD]@]HOST[:PORT]/DATABASE[?OPTION=VALUE...])
  /// and applies the migrations the database lacks.
  static StatusOr<std::unique_ptr<DocumentStore>> Open(const std::string& url);
  ~PgDocumentStore() override;
  PgDocumentStore(const PgDocumentStore&) = delete;
  PgDocumentStore& operator=(const PgDocumentStore&) = delete;

  /// postgresql://HOST:PORT/DATABASE (no user, no password).
  const std::string& name() const override { return name_; }
  Status Seed(const std::vector<Document>& documents) override;
  Status Add(const Document& d) override;
  Status Remove(const std::string& id) override;
  StatusOr<DocumentSet> LoadAll() override;
  StatusOr<int64_t> Revision() override;

 private:
  explicit PgDocumentStore(std::unique_ptr<pg::Connection> conn);

  std::mutex mu_;
  std::unique_ptr<pg::Connection> conn_;  // guarded by mu_
  std::string name_;
};

}  // namespace behact::brain
