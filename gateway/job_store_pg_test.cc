// The job store's contract, checked over both backends (SQLite files and a private PostgreSQL
// server), and what only PostgreSQL has: migrations, stores sharing a database, connection
// errors. The PostgreSQL cases skip when the server binaries (Debian: postgresql) are missing.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "gateway/job_store.h"
#include "gateway/job_store_pg.h"
#include "services/common/testing/postgres_server.h"
#include "services/common/testing/postgres_testing.h"

namespace behact::gateway {
namespace {

using behact::testing::ClosedPort;
using behact::testing::PostgresServer;
using behact::testing::Query;
using behact::testing::Shared;
using behact::testing::SharedServer;
using Clock = std::chrono::steady_clock;

JobRecord MakeJob(const std::string& id, JobStatus status) {
  JobRecord j;
  j.id = id;
  j.text = "put the poker in the box";
  j.action_source = ActionSource::kExpert;
  j.status = status;
  j.planner = "embedded";
  j.behaviors = {"get poker", "pull up", "drop box"};
  for (const auto& b : j.behaviors) {
    StepRecord s;
    s.behavior = b;
    j.steps.push_back(s);
  }
  j.created_ms = j.updated_ms = 1000;
  return j;
}

// A fresh SQLite path for this process.
std::string TempDb(const std::string& name) {
  std::string dir = ::testing::TempDir() + "/behact_job_store_pg_test_" + std::to_string(::getpid());
  std::filesystem::create_directories(dir);
  std::string path = dir + "/" + name + ".db";
  std::filesystem::remove(path);
  std::filesystem::remove(path + "-wal");
  std::filesystem::remove(path + "-shm");
  return path;
}





// ---------------------------------------------------------------------------------------------
// The contract, over both backends.

enum class Backend { kSqlite, kPostgres };

class JobStoreContract : public ::testing::TestWithParam<Backend> {
 protected:
  void SetUp() override {
    static int count = 0;
    if (GetParam() == Backend::kSqlite) {
      location_ = TempDb("contract_" + std::to_string(++count));
      return;
    }
    SharedServer& shared = Shared();
    if (shared.status.code() == StatusCode::kNotFound) GTEST_SKIP() << shared.status.message();
    ASSERT_TRUE(shared.server) << shared.status.ToString();
    location_ = FreshDatabase(*shared.server, "jobs_");
  }

  // The store at this case's location; a second call is a restart on the same data.
  StatusOr<std::unique_ptr<JobStore>> Open() { return OpenJobStore(location_); }

  std::string location_;
};

INSTANTIATE_TEST_SUITE_P(Backends, JobStoreContract, ::testing::Values(Backend::kSqlite, Backend::kPostgres),
                         [](const ::testing::TestParamInfo<Backend>& info) {
                           return info.param == Backend::kSqlite ? "sqlite" : "postgresql";
                         });

TEST_P(JobStoreContract, SavesAndLoadsJobsWithSteps) {
  {
    auto store = Open();
    ASSERT_TRUE(store.ok()) << store.status().ToString();
    JobRecord j = MakeJob("cmd_1", JobStatus::kSucceeded);
    j.steps[0].status = StepStatus::kSucceeded;
    j.steps[0].action = {{"voxel", {1, 2, 3}}};
    j.steps[0].timings_ms = {{"total", 1.5}};
    j.steps[1].error = {"unavailable", "actor: down"};
    j.check = {{"success", true}};
    ASSERT_TRUE((*store)->Save(j).ok());
  }
  auto store = Open();  // a restart
  ASSERT_TRUE(store.ok());
  auto j = (*store)->Load("cmd_1");
  ASSERT_TRUE(j.ok()) << j.status().ToString();
  EXPECT_EQ(j->status, JobStatus::kSucceeded);
  EXPECT_EQ(j->text, "put the poker in the box");
  EXPECT_EQ(j->action_source, ActionSource::kExpert);
  EXPECT_EQ(j->conditioning, Conditioning::kBehavior);
  ASSERT_EQ(j->steps.size(), 3u);
  EXPECT_EQ(j->steps[0].status, StepStatus::kSucceeded);
  EXPECT_EQ(j->steps[1].status, StepStatus::kPending);
  EXPECT_EQ(j->steps[0].action["voxel"][2], 3);
  EXPECT_EQ(j->steps[0].timings_ms["total"], 1.5);
  EXPECT_EQ(j->steps[1].error.message, "actor: down");
  EXPECT_EQ(j->check["success"], true);
  EXPECT_EQ((*store)->Load("cmd_unknown").status().code(), StatusCode::kNotFound);
}

TEST_P(JobStoreContract, KeepsEveryField) {
  auto store = Open();
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  JobRecord j = MakeJob("cmd_fields", JobStatus::kFailed);
  j.dry_run = true;
  j.conditioning = Conditioning::kCommand;
  j.requested_steps = 4;
  j.plan = {{"confidence", 0.75}, {"rationale", "it's a box"}};
  j.error = {"verification_failed", "sim: the poker is not in the box"};
  j.recording = "/data/recordings/cmd_fields.mcap";
  j.recording_error = "bridge: StopRecording failed";
  j.created_ms = 1766340000123;  // past 2^32: the columns hold 64 bits
  j.updated_ms = 1766340000456;
  j.steps[2].result = {{"holding", true}};
  ASSERT_TRUE((*store)->Save(j).ok());
  auto loaded = (*store)->Load("cmd_fields");
  ASSERT_TRUE(loaded.ok()) << loaded.status().ToString();
  EXPECT_TRUE(loaded->dry_run);
  EXPECT_EQ(loaded->status, JobStatus::kFailed);
  EXPECT_EQ(loaded->planner, "embedded");
  EXPECT_EQ(loaded->behaviors, j.behaviors);
  EXPECT_EQ(loaded->conditioning, Conditioning::kCommand);
  EXPECT_EQ(loaded->requested_steps, 4);
  EXPECT_EQ(loaded->plan, j.plan);
  EXPECT_TRUE(loaded->check.is_null());
  EXPECT_EQ(loaded->error.code, "verification_failed");
  EXPECT_EQ(loaded->error.message, j.error.message);
  EXPECT_EQ(loaded->recording, j.recording);
  EXPECT_EQ(loaded->recording_error, j.recording_error);
  EXPECT_EQ(loaded->created_ms, 1766340000123);
  EXPECT_EQ(loaded->updated_ms, 1766340000456);
  ASSERT_EQ(loaded->steps.size(), 3u);
  EXPECT_EQ(loaded->steps[2].result["holding"], true);
  EXPECT_TRUE(loaded->steps[0].action.is_null());
  EXPECT_TRUE(loaded->steps[0].timings_ms.is_object());
}

TEST_P(JobStoreContract, SaveReplacesTheJobAndAllItsSteps) {
  auto store = Open();
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  ASSERT_TRUE((*store)->Save(MakeJob("cmd_1", JobStatus::kExecuting)).ok());
  JobRecord again = MakeJob("cmd_1", JobStatus::kCancelled);
  again.steps.resize(1);
  again.steps[0].status = StepStatus::kCancelled;
  again.updated_ms = 2000;
  ASSERT_TRUE((*store)->Save(again).ok());
  auto loaded = (*store)->Load("cmd_1");
  ASSERT_TRUE(loaded.ok()) << loaded.status().ToString();
  EXPECT_EQ(loaded->status, JobStatus::kCancelled);
  EXPECT_EQ(loaded->updated_ms, 2000);
  ASSERT_EQ(loaded->steps.size(), 1u);
  EXPECT_EQ(loaded->steps[0].status, StepStatus::kCancelled);
  auto list = (*store)->List(10);
  ASSERT_TRUE(list.ok());
  EXPECT_EQ(list->size(), 1u);
}

TEST_P(JobStoreContract, ListsTheNewestFirstUpToTheLimit) {
  auto store = Open();
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  const std::pair<std::string, int64_t> created[] = {{"cmd_old", 1000}, {"cmd_new", 3000}, {"cmd_mid", 2000}};
  for (const auto& [id, created_ms] : created) {
    JobRecord j = MakeJob(id, JobStatus::kSucceeded);
    j.created_ms = created_ms;
    ASSERT_TRUE((*store)->Save(j).ok());
  }
  auto two = (*store)->List(2);
  ASSERT_TRUE(two.ok()) << two.status().ToString();
  ASSERT_EQ(two->size(), 2u);
  EXPECT_EQ((*two)[0].id, "cmd_new");
  EXPECT_EQ((*two)[1].id, "cmd_mid");
  EXPECT_EQ((*two)[1].steps.size(), 3u);
  auto all = (*store)->List(10);
  ASSERT_TRUE(all.ok());
  ASSERT_EQ(all->size(), 3u);
  EXPECT_EQ((*all)[2].id, "cmd_old");
}

TEST_P(JobStoreContract, MarksInFlightJobsFailedOnRestart) {
  {
    auto store = Open();
    ASSERT_TRUE(store.ok()) << store.status().ToString();
    JobRecord running = MakeJob("cmd_running", JobStatus::kExecuting);
    running.steps[0].status = StepStatus::kSucceeded;
    running.steps[1].status = StepStatus::kRunning;
    ASSERT_TRUE((*store)->Save(running).ok());
    ASSERT_TRUE((*store)->Save(MakeJob("cmd_queued", JobStatus::kQueued)).ok());
    ASSERT_TRUE((*store)->Save(MakeJob("cmd_done", JobStatus::kSucceeded)).ok());
  }
  auto store = Open();
  ASSERT_TRUE(store.ok());
  auto marked = (*store)->MarkInFlightFailed("gateway restarted");
  ASSERT_TRUE(marked.ok());
  EXPECT_EQ(*marked, 2);
  auto r = (*store)->Load("cmd_running");
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->status, JobStatus::kFailed);
  EXPECT_EQ(r->error.message, "gateway restarted");
  EXPECT_EQ(r->steps[0].status, StepStatus::kSucceeded);
  EXPECT_EQ(r->steps[1].status, StepStatus::kFailed);
  auto queued = (*store)->Load("cmd_queued");
  ASSERT_TRUE(queued.ok());
  EXPECT_EQ(queued->status, JobStatus::kFailed);
  ASSERT_FALSE(queued->steps.empty());
  for (const StepRecord& step : queued->steps) EXPECT_EQ(step.status, StepStatus::kSkipped);  // never ran
  EXPECT_EQ((*store)->Load("cmd_done")->status, JobStatus::kSucceeded);
  auto list = (*store)->List(10);
  ASSERT_TRUE(list.ok());
  EXPECT_EQ(list->size(), 3u);
}

// The queue, the cell registry and leases.

JobRecord Queued(const std::string& id, int64_t created_ms, const std::string& cell = "") {
  JobRecord j = MakeJob(id, JobStatus::kQueued);
  j.steps.clear();
  j.behaviors.clear();
  j.created_ms = j.updated_ms = created_ms;
  j.cell = cell;
  j.version = 1;
  return j;
}

Status Register(JobStore& store, const std::string& name) {
  CellRecord c;
  c.name = name;
  c.bridge = "127.0.0.1:1";
  return store.RegisterCell(c);
}

TEST_P(JobStoreContract, ClaimTakesTheOldestJobAndHoldsTheCellUntilReleased) {
  auto store = Open();
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  JobStore& s = **store;
  ASSERT_TRUE(Register(s, "a").ok());
  ASSERT_TRUE(s.Save(Queued("cmd_2", 2000)).ok());
  ASSERT_TRUE(s.Save(Queued("cmd_1", 1000)).ok());
  EXPECT_EQ(*s.CountQueued(""), 2);

  auto first = s.Claim("a", "gw1", 60000);
  ASSERT_TRUE(first.ok()) << first.status().ToString();
  ASSERT_TRUE(first->has_value());
  EXPECT_EQ((*first)->id, "cmd_1");
  EXPECT_EQ((*first)->cell, "a");
  EXPECT_EQ((*first)->gateway, "gw1");
  EXPECT_EQ((*first)->version, 2);
  EXPECT_EQ(*s.CountQueued(""), 1);

  // One job per cell: nobody claims it while the lease holds.
  auto busy = s.Claim("a", "gw2", 60000);
  ASSERT_TRUE(busy.ok());
  EXPECT_FALSE(busy->has_value());
  auto cells = s.ListCells();
  ASSERT_TRUE(cells.ok());
  ASSERT_EQ(cells->size(), 1u);
  EXPECT_TRUE(cells->front().busy);
  EXPECT_EQ(cells->front().job_id, "cmd_1");
  EXPECT_EQ(cells->front().gateway, "gw1");

  auto renewed = s.Renew("a", "gw1", "cmd_1", 60000);
  ASSERT_TRUE(renewed.ok());
  EXPECT_TRUE(renewed->held);
  EXPECT_FALSE(s.Renew("a", "gw2", "cmd_1", 60000)->held) << "only the holder renews";

  ASSERT_TRUE(s.Release("a", "gw1", "cmd_1").ok());
  auto second = s.Claim("a", "gw2", 60000);
  ASSERT_TRUE(second.ok());
  ASSERT_TRUE(second->has_value());
  EXPECT_EQ((*second)->id, "cmd_2");
  EXPECT_EQ(s.Claim("b", "gw1", 60000).status().code(), StatusCode::kNotFound) << "b is not registered";
}

TEST_P(JobStoreContract, AJobForACellIsClaimedOnlyThere) {
  auto store = Open();
  ASSERT_TRUE(store.ok());
  JobStore& s = **store;
  ASSERT_TRUE(Register(s, "a").ok());
  ASSERT_TRUE(Register(s, "b").ok());
  ASSERT_TRUE(s.Save(Queued("cmd_b", 1000, "b")).ok());
  EXPECT_EQ(*s.CountQueued("b"), 1);
  EXPECT_EQ(*s.CountQueued("a"), 0);
  EXPECT_FALSE(s.Claim("a", "gw1", 60000)->has_value());
  auto on_b = s.Claim("b", "gw1", 60000);
  ASSERT_TRUE(on_b.ok() && on_b->has_value());
  EXPECT_EQ((*on_b)->id, "cmd_b");
}

TEST_P(JobStoreContract, AnExpiredLeaseFailsTheJobNamingBothGatewaysAndLocksTheOldHolderOut) {
  auto store = Open();
  ASSERT_TRUE(store.ok());
  JobStore& s = **store;
  ASSERT_TRUE(Register(s, "a").ok());
  ASSERT_TRUE(s.Save(Queued("cmd_1", 1000)).ok());
  auto claimed = s.Claim("a", "gw1", 1);
  ASSERT_TRUE(claimed.ok() && claimed->has_value());
  JobRecord running = **claimed;
  running.status = JobStatus::kExecuting;
  running.behaviors = {"get poker"};
  running.steps.resize(2);
  running.steps[0].status = StepStatus::kRunning;
  ASSERT_TRUE(s.Save(running).ok());
  std::this_thread::sleep_for(std::chrono::milliseconds(20));

  auto failed = s.FailExpiredLeases("gw2");
  ASSERT_TRUE(failed.ok()) << failed.status().ToString();
  ASSERT_EQ(*failed, std::vector<std::string>{"cmd_1"});
  auto job = s.Load("cmd_1");
  ASSERT_TRUE(job.ok());
  EXPECT_EQ(job->status, JobStatus::kFailed);
  EXPECT_EQ(job->error.code, "aborted");
  EXPECT_NE(job->error.message.find("gateway 'gw1' stopped renewing its lease on cell 'a'"), std::string::npos)
      << job->error.message;
  EXPECT_NE(job->error.message.find("'gw2'"), std::string::npos) << job->error.message;
  EXPECT_EQ(job->gateway, "gw2");
  EXPECT_EQ(job->steps[0].status, StepStatus::kFailed);
  EXPECT_EQ(job->steps[1].status, StepStatus::kSkipped);
  EXPECT_FALSE(s.ListCells()->front().busy);

  // The old holder's lease is gone, and so is its right to write the job.
  EXPECT_FALSE(s.Renew("a", "gw1", "cmd_1", 60000)->held);
  running.status = JobStatus::kSucceeded;
  const Status late = s.Save(running);
  EXPECT_EQ(late.code(), StatusCode::kFailedPrecondition) << late.ToString();
  EXPECT_NE(late.message().find("gw2"), std::string::npos) << late.message();
  EXPECT_EQ(s.Load("cmd_1")->status, JobStatus::kFailed);
  EXPECT_TRUE(s.FailExpiredLeases("gw2")->empty()) << "an expiry is handled once";
}

TEST_P(JobStoreContract, CancelTakesAQueuedJobOnceAndAsksTheHolderForAClaimedOne) {
  auto store = Open();
  ASSERT_TRUE(store.ok());
  JobStore& s = **store;
  ASSERT_TRUE(Register(s, "a").ok());
  ASSERT_TRUE(s.Save(Queued("cmd_1", 1000)).ok());
  ASSERT_TRUE(s.Save(Queued("cmd_2", 2000)).ok());
  EXPECT_TRUE(*s.CancelIfQueued("cmd_2", "cancelled before it started"));
  EXPECT_FALSE(*s.CancelIfQueued("cmd_2", "again"));
  EXPECT_EQ(s.Load("cmd_2")->status, JobStatus::kCancelled);
  EXPECT_EQ(s.Load("cmd_2")->error.message, "cancelled before it started");

  ASSERT_TRUE(s.Claim("a", "gw1", 60000)->has_value());
  EXPECT_FALSE(*s.CancelIfQueued("cmd_1", "too late")) << "a claimed job is its gateway's to cancel";
  EXPECT_FALSE(s.Renew("a", "gw1", "cmd_1", 60000)->cancel_requested);
  ASSERT_TRUE(s.RequestCancel("cmd_1").ok());
  EXPECT_TRUE(s.Renew("a", "gw1", "cmd_1", 60000)->cancel_requested);

  ASSERT_TRUE(s.Save(Queued("cmd_3", 3000)).ok());
  auto cancelled = s.CancelQueued("gateway shutting down");
  ASSERT_TRUE(cancelled.ok());
  EXPECT_EQ(*cancelled, std::vector<std::string>{"cmd_3"});
}

TEST_P(JobStoreContract, KeepsSupervisionFieldsDecisionsAndInterrupts) {
  auto store = Open();
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  JobStore& s = **store;
  ASSERT_TRUE(Register(s, "a").ok());
  JobRecord j = Queued("cmd_sup", 1000);
  ASSERT_TRUE(s.Save(j).ok());
  ASSERT_TRUE(s.Claim("a", "gw1", 60000)->has_value());
  EXPECT_FALSE(s.Renew("a", "gw1", "cmd_sup", 60000)->interrupt_requested);
  ASSERT_TRUE(s.RequestInterrupt("cmd_sup").ok());
  EXPECT_TRUE(s.Renew("a", "gw1", "cmd_sup", 60000)->interrupt_requested);

  j = *s.Load("cmd_sup");
  j.status = JobStatus::kAwaitingOperator;
  j.supervised = true;
  j.pending = {{"step", 2}, {"behavior", "pull up"}};
  j.corrected_steps = 1;
  j.corrections_error = "cannot create DIR";
  ASSERT_TRUE(s.Save(j).ok());
  auto loaded = s.Load("cmd_sup");
  ASSERT_TRUE(loaded.ok()) << loaded.status().ToString();
  EXPECT_EQ(loaded->status, JobStatus::kAwaitingOperator);
  EXPECT_TRUE(loaded->supervised);
  EXPECT_EQ(loaded->pending, j.pending);
  EXPECT_EQ(loaded->corrected_steps, 1);
  EXPECT_EQ(loaded->corrections_error, "cannot create DIR");

  EXPECT_FALSE(s.NextDecision("cmd_sup", 2)->has_value());
  auto first = s.AddDecision("cmd_sup", 2, "{\"accept\":true}");
  auto second = s.AddDecision("cmd_sup", 2, "{\"expert\":true}");
  ASSERT_TRUE(first.ok() && second.ok()) << first.status().ToString();
  EXPECT_FALSE(s.NextDecision("cmd_sup", 1)->has_value()) << "a decision names its step";
  auto next = s.NextDecision("cmd_sup", 2);
  ASSERT_TRUE(next.ok() && next->has_value());
  EXPECT_EQ((*next)->id, *first);
  EXPECT_EQ((*next)->decision, "{\"accept\":true}");
  ASSERT_TRUE(s.SetDecisionVerdict(*first, "refused", "no depth").ok());
  EXPECT_EQ((*s.NextDecision("cmd_sup", 2))->id, *second) << "the oldest decision not judged yet";
  auto judged = s.GetDecision(*first);
  ASSERT_TRUE(judged.ok());
  EXPECT_EQ(judged->verdict, "refused");
  EXPECT_EQ(judged->reason, "no depth");
  EXPECT_EQ(judged->step, 2);
  EXPECT_EQ(s.GetDecision(*second + 100).status().code(), StatusCode::kNotFound);
  // A job waiting for the operator is in flight: a restart fails it.
  EXPECT_EQ(*s.MarkInFlightFailed("gateway restarted"), 1);
}

TEST_P(JobStoreContract, ConcurrentClaimsTakeEveryJobExactlyOnce) {
  // Two gateways' stores on one database, each with a worker per cell, race for 24 jobs.
  auto a = Open();
  auto b = Open();
  ASSERT_TRUE(a.ok() && b.ok());
  for (const char* cell : {"c1", "c2", "c3"}) ASSERT_TRUE(Register(**a, cell).ok());
  constexpr int kJobs = 24;
  for (int i = 0; i < kJobs; ++i) ASSERT_TRUE((*a)->Save(Queued("cmd_" + std::to_string(i), 1000 + i)).ok());
  std::mutex mu;
  std::vector<std::string> taken;
  std::vector<std::thread> workers;
  for (JobStore* store : {a->get(), b->get()}) {
    for (const char* cell : {"c1", "c2", "c3"}) {
      workers.emplace_back([&, store, cell] {
        const std::string gateway = store == a->get() ? "gwA" : "gwB";
        const auto deadline = Clock::now() + std::chrono::seconds(20);
        while (Clock::now() < deadline) {
          auto claimed = store->Claim(cell, gateway, 60000);
          if (!claimed.ok()) continue;  // SQLite: the other connection held the write lock
          if (!claimed->has_value()) {
            if (*store->CountQueued("") == 0) return;
            continue;
          }
          {
            std::lock_guard<std::mutex> lock(mu);
            taken.push_back((*claimed)->id);
          }
          EXPECT_TRUE(store->Release(cell, gateway, (*claimed)->id).ok());
        }
      });
    }
  }
  for (std::thread& t : workers) t.join();
  std::set<std::string> unique(taken.begin(), taken.end());
  EXPECT_EQ(taken.size(), static_cast<size_t>(kJobs)) << "a job was claimed twice or not at all";
  EXPECT_EQ(unique.size(), static_cast<size_t>(kJobs));
}

// ---------------------------------------------------------------------------------------------
// PostgreSQL only.

class PgJobStoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    SharedServer& shared = Shared();
    if (shared.status.code() == StatusCode::kNotFound) GTEST_SKIP() << shared.status.message();
    ASSERT_TRUE(shared.server) << shared.status.ToString();
    url_ = FreshDatabase(*shared.server, "jobs_");
  }
  std::string url_;
};

TEST_F(PgJobStoreTest, MigrationsRunOnceAndReopeningAppliesNothing) {
  auto first = OpenJobStore(url_);
  ASSERT_TRUE(first.ok()) << first.status().ToString();
  const std::string versions = "SELECT version, applied_at FROM schema_migrations ORDER BY version";
  const auto applied = Query(url_, versions);
  ASSERT_EQ(applied.size(), static_cast<size_t>(PgJobStore::kSchemaVersion));
  for (size_t i = 0; i < applied.size(); ++i) EXPECT_EQ(applied[i][0], std::to_string(i + 1));
  auto second = OpenJobStore(url_);
  ASSERT_TRUE(second.ok()) << second.status().ToString();
  EXPECT_EQ(Query(url_, versions), applied);  // same rows, same applied_at
  std::set<std::string> columns;
  for (const auto& row : Query(url_, "SELECT column_name FROM information_schema.columns WHERE table_name = 'jobs'")) {
    columns.insert(row[0]);
  }
  for (const char* later : {"conditioning", "requested_steps", "plan_json", "recording", "recording_error"}) {
    EXPECT_TRUE(columns.count(later)) << later;
  }
}

TEST_F(PgJobStoreTest, GatewaysStartingTogetherMigrateOnce) {
  std::vector<Status> opened(4);
  std::vector<std::unique_ptr<JobStore>> stores(opened.size());
  std::vector<std::thread> threads;
  for (size_t i = 0; i < opened.size(); ++i) {
    threads.emplace_back([&, i] {
      auto store = OpenJobStore(url_);
      if (store.ok()) {
        stores[i] = std::move(*store);
      } else {
        opened[i] = store.status();
      }
    });
  }
  for (std::thread& t : threads) t.join();
  for (const Status& s : opened) EXPECT_TRUE(s.ok()) << s.ToString();
  EXPECT_EQ(Query(url_, "SELECT version FROM schema_migrations").size(),
            static_cast<size_t>(PgJobStore::kSchemaVersion));
}

TEST_F(PgJobStoreTest, TwoStoresOnOneDatabaseSeeEachOthersWrites) {
  auto a = OpenJobStore(url_);
  auto b = OpenJobStore(url_);
  ASSERT_TRUE(a.ok() && b.ok()) << a.status().ToString() << b.status().ToString();
  ASSERT_TRUE((*a)->Save(MakeJob("cmd_from_a", JobStatus::kQueued)).ok());
  auto seen = (*b)->Load("cmd_from_a");
  ASSERT_TRUE(seen.ok()) << seen.status().ToString();
  EXPECT_EQ(seen->steps.size(), 3u);
  JobRecord from_b = MakeJob("cmd_from_b", JobStatus::kSucceeded);
  from_b.created_ms = 2000;
  ASSERT_TRUE((*b)->Save(from_b).ok());
  auto list = (*a)->List(10);
  ASSERT_TRUE(list.ok()) << list.status().ToString();
  ASSERT_EQ(list->size(), 2u);
  EXPECT_EQ((*list)[0].id, "cmd_from_b");
}

TEST_F(PgJobStoreTest, AValueWithANulCharacterIsRefused) {
  auto store = OpenJobStore(url_);
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  JobRecord j = MakeJob("cmd_nul", JobStatus::kQueued);
  j.text = std::string("put the poker\0 in the box", 25);
  EXPECT_EQ((*store)->Save(j).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ((*store)->Load("cmd_nul").status().code(), StatusCode::kNotFound);  // nothing half-written
}

TEST(PgJobStore, AnUnreachableServerFailsAtOnceWithUnavailableNamingIt) {
  ClosedPort closed;
  const std::string port = std::to_string(closed.port());
  const auto t0 = Clock::now();
  auto store = OpenJobStore("postgresql://behact@127.0.0.1:" + port + "/jobs");
  const double seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  std::printf("unreachable_open_s=%.3f\n", seconds);
  ASSERT_FALSE(store.ok());
  std::printf("unreachable_error=%s\n", store.status().message().c_str());
  EXPECT_EQ(store.status().code(), StatusCode::kUnavailable) << store.status().ToString();
  EXPECT_NE(store.status().message().find("postgresql://127.0.0.1:" + port + "/jobs"), std::string::npos)
      << store.status().message();
  EXPECT_EQ(store.status().message().find('\n'), std::string::npos) << store.status().message();
  EXPECT_LT(seconds, 5.0);  // refused, not left to the 5 s connect_timeout
}

TEST(PgJobStore, AMalformedUrlIsInvalidArgument) {
  for (const char* url : {"postgresql://127.0.0.1:notaport/jobs", "postgresql://127.0.0.1:99999/jobs",
                          "postgresql://127.0.0.1/jobs?no_such_option=1", "postgres://[::1/jobs",
                          "postgresql://127.0.0.1/jobs?connect_timeout=soon"}) {
    auto store = OpenJobStore(url);
    ASSERT_FALSE(store.ok()) << url;
    EXPECT_EQ(store.status().code(), StatusCode::kInvalidArgument) << url << ": " << store.status().ToString();
  }
}

TEST(PgJobStore, ThePasswordNeverAppearsInAnError) {
  ClosedPort closed;
  const std::string port = std::to_string(closed.port());
  for (const std::string& url : {"postgresql://behact:s3cret-pw-7431@127.0.0.1:" + port + "/jobs",
                                 "postgresql://behact@127.0.0.1:" + port + "/jobs?password=s3cret-pw-7431",
                                 std::string("postgresql://behact:s3cret-pw-7431%zz@127.0.0.1/jobs"),
                                 std::string("postgres://behact:s3cret-pw-7431@[::1/jobs"),
                                 "postgresql://behact:s3cret-pw-7431@127.0.0.1:" + port + "/jobs?bogus=1"}) {
    auto store = OpenJobStore(url);
    ASSERT_FALSE(store.ok()) << url;
    EXPECT_EQ(store.status().message().find("s3cret"), std::string::npos) << store.status().message();
    EXPECT_EQ(JobStoreName(url).find("s3cret"), std::string::npos) << JobStoreName(url);
  }
  auto refused = OpenJobStore("postgresql://behact:s3cret-pw-7431@127.0.0.1:" + port + "/jobs");
  EXPECT_EQ(refused.status().code(), StatusCode::kUnavailable);
  EXPECT_NE(refused.status().message().find("127.0.0.1"), std::string::npos) << refused.status().message();
}

TEST(PgJobStore, ALostConnectionIsUnavailableAndTheNextCallReconnects) {
  auto server = PostgresServer::Start();
  if (server.status().code() == StatusCode::kNotFound) GTEST_SKIP() << server.status().message();
  ASSERT_TRUE(server.ok()) << server.status().ToString();
  auto store = OpenJobStore((*server)->url());
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  ASSERT_TRUE((*store)->Save(MakeJob("cmd_1", JobStatus::kSucceeded)).ok());

  (*server)->Stop();
  auto t0 = Clock::now();
  const Status lost = (*store)->Save(MakeJob("cmd_2", JobStatus::kQueued));
  std::printf("lost_connection_save_s=%.3f\n", std::chrono::duration<double>(Clock::now() - t0).count());
  std::printf("lost_connection_error=%s\n", lost.message().c_str());
  EXPECT_EQ(lost.code(), StatusCode::kUnavailable) << lost.ToString();
  EXPECT_NE(lost.message().find("job store postgresql://127.0.0.1:" + std::to_string((*server)->port()) +
                                "/postgres: connection lost: "),
            std::string::npos)
      << lost.message();
  t0 = Clock::now();
  auto still_down = (*store)->Load("cmd_1");  // resets once, is refused again
  std::printf("reset_refused_s=%.3f\n", std::chrono::duration<double>(Clock::now() - t0).count());
  EXPECT_EQ(still_down.status().code(), StatusCode::kUnavailable) << still_down.status().ToString();

  ASSERT_TRUE((*server)->Restart().ok()) << (*server)->Log();
  auto back = (*store)->Load("cmd_1");
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(back->status, JobStatus::kSucceeded);
  EXPECT_EQ((*store)->Load("cmd_2").status().code(), StatusCode::kNotFound);  // the failed save left nothing
}

}  // namespace
}  // namespace behact::gateway
