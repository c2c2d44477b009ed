#pragma once
/// SQLite persistence of the knowledge base's documents (WAL journal).
///
/// Rows come from two sources: "kb" (the knowledge-base file, re-applied on every Seed so
/// edits to the file take effect) and "admin" (AddDocument; kept across restarts). Removing
/// a "kb" row leaves a tombstone so that the next Seed does not bring it back.
/// Thread-safe: every call takes the store's mutex.

#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "services/brain/knowledge_base.h"
#include "services/common/status.h"

struct sqlite3;

namespace behact::brain {

class DocumentStore {
 public:
  /// Opens (creating when needed) the database at `path`; ":memory:" for a private
  /// in-memory database. UNAVAILABLE when SQLite cannot open or migrate it.
  static StatusOr<std::unique_ptr<DocumentStore>> Open(const std::string& path);
  ~DocumentStore();
  DocumentStore(const DocumentStore&) = delete;
  DocumentStore& operator=(const DocumentStore&) = delete;

  /// Upserts every document of the knowledge-base file as source "kb" (skipping tombstoned
  /// ids) and deletes "kb" rows the file no longer has.
  Status Seed(const std::vector<Document>& documents);
  /// Inserts an admin document; ALREADY_EXISTS when the id is taken.
  Status Add(const Document& d);
  /// NOT_FOUND when absent.
  Status Remove(const std::string& id);
  /// All documents in insertion order.
  StatusOr<std::vector<Document>> LoadAll();

 private:
  explicit DocumentStore(sqlite3* db) : db_(db) {}
  Status Exec(const std::string& sql);

  std::mutex mu_;
  sqlite3* db_;
};

}  // namespace behact::brain
