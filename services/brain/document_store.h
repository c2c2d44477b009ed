#pragma once
/// Persistence of the knowledge base's documents, behind one interface with two
/// implementations: SqliteDocumentStore (a file, WAL journal, or a private in-memory database)
/// and PgDocumentStore (document_store_pg.h: a PostgreSQL database that several brains share).
///
/// Rows come from two sources: "kb" (the knowledge-base file, re-applied on every Seed so
/// edits to the file take effect) and "admin" (AddDocument; kept across restarts). Removing
/// a "kb" row leaves a tombstone so that the next Seed does not bring it back.
/// Thread-safe: every call takes the store's mutex.

#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "services/brain/knowledge_base.h"
#include "services/common/status.h"

struct sqlite3;

namespace behact::brain {

/// The documents as one read saw them, with the store's revision at that read.
struct DocumentSet {
  std::vector<Document> documents;  // in insertion order
  int64_t revision = 0;
};

class DocumentStore {
 public:
  virtual ~DocumentStore() = default;

  /// Where the documents live, for messages and logs (never a password): a file path,
  /// ":memory:" or postgresql://HOST:PORT/DATABASE.
  virtual const std::string& name() const = 0;
  /// Upserts every document of the knowledge-base file as source "kb" (skipping tombstoned
  /// ids) and deletes "kb" rows the file no longer has, in one transaction.
  virtual Status Seed(const std::vector<Document>& documents) = 0;
  /// Inserts an admin document; ALREADY_EXISTS when the id is taken.
  virtual Status Add(const Document& d) = 0;
  /// NOT_FOUND when absent.
  virtual Status Remove(const std::string& id) = 0;
  /// All documents in insertion order, with the revision they were read at.
  virtual StatusOr<DocumentSet> LoadAll() = 0;
  /// The store's revision now: it differs from an earlier LoadAll's when another writer (another
  /// process sharing the database) has changed the documents since. A store's own changes may
  /// leave it unchanged (SQLite) or advance it (PostgreSQL); LoadAll reports either.
  virtual StatusOr<int64_t> Revision() = 0;
};

/// A row's body (DumpJson(DocumentToJson(d))) read back; DATA_LOSS naming `store` and the
/// row's id when it is not a valid document.
StatusOr<Document> DocumentFromRow(const std::string& id, const std::string& body, const std::string& store);

/// SQLite: `documents(id, kind, source, body JSON)` plus `tombstones(id)`. The revision is
/// SQLite's data_version: other connections' commits (another process on the same file)
/// change it.
class SqliteDocumentStore final : public DocumentStore {
 public:
  /// Opens (creating when needed) the database at `path`; ":memory:" for a private
  /// in-memory database. UNAVAILABLE when SQLite cannot open or migrate it.
  static StatusOr<std::unique_ptr<DocumentStore>> Open(const std::string& path);
  ~SqliteDocumentStore() override;
  SqliteDocumentStore(const SqliteDocumentStore&) = delete;
  SqliteDocumentStore& operator=(const SqliteDocumentStore&) = delete;

  const std::string& name() const override { return path_; }
  Status Seed(const std::vector<Document>& documents) override;
  Status Add(const Document& d) override;
  Status Remove(const std::string& id) override;
  StatusOr<DocumentSet> LoadAll() override;
  StatusOr<int64_t> Revision() override;

 private:
  SqliteDocumentStore(sqlite3* db, std::string path) : db_(db), path_(std::move(path)) {}
  Status Exec(const std::string& sql);
  StatusOr<int64_t> DataVersion();  // call with mu_ held

  std::mutex mu_;
  sqlite3* db_;
  std::string path_;
};

}  // namespace behact::brain
