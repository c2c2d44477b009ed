#pragma once
/// Durable job records in SQLite (WAL journal). Every Save is one transaction: a job
/// and all of its steps are written together or not at all. Thread-safe (one
/// connection behind a mutex). Failure modes: I/O or schema errors come back as
/// INTERNAL / DATA_LOSS statuses naming the database path.

#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "gateway/job.h"
#include "services/common/status.h"

struct sqlite3;

namespace behact::gateway {

class JobStore {
 public:
  /// Opens (creating when missing) the database at `path`; ":memory:" for a private one.
  static StatusOr<std::unique_ptr<JobStore>> Open(const std::string& path);
  ~JobStore();
  JobStore(const JobStore&) = delete;
  JobStore& operator=(const JobStore&) = delete;

  /// Inserts or replaces the job and all its steps atomically.
  Status Save(const JobRecord& job);
  /// NOT_FOUND for an unknown id.
  StatusOr<JobRecord> Load(const std::string& id);
  /// The most recent jobs, newest first.
  StatusOr<std::vector<JobRecord>> List(int limit);
  /// Marks every job that is not terminal as failed with `reason` (code "aborted"), and
  /// its running step as failed; returns how many jobs were marked. Called on start-up.
  StatusOr<int> MarkInFlightFailed(const std::string& reason);

 private:
  JobStore(sqlite3* db, std::string path) : db_(db), path_(std::move(path)) {}
  Status Exec(const char* sql);
  Status AddMissingColumns();
  StatusOr<JobRecord> LoadLocked(const std::string& id);

  std::mutex mu_;
  sqlite3* db_;  // guarded by mu_
  std::string path_;
};

}  // namespace behact::gateway
