#include "gateway/job_store.h"

#include <gtest/gtest.h>

#include <filesystem>

namespace behact::gateway {
namespace {

std::string TempDb(const std::string& name) {
  std::string dir = ::testing::TempDir() + "/behact_gateway_store_" + std::to_string(::getpid());
  std::filesystem::create_directories(dir);
  std::string path = dir + "/" + name + ".db";
  std::filesystem::remove(path);
  std::filesystem::remove(path + "-wal");
  std::filesystem::remove(path + "-shm");
  return path;
}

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

TEST(JobStore, SavesAndLoadsJobsWithSteps) {
  std::string path = TempDb("roundtrip");
  {
    auto store = JobStore::Open(path);
    ASSERT_TRUE(store.ok()) << store.status().ToString();
    JobRecord j = MakeJob("cmd_1", JobStatus::kSucceeded);
    j.steps[0].status = StepStatus::kSucceeded;
    j.steps[0].action = {{"voxel", {1, 2, 3}}};
    j.steps[0].timings_ms = {{"total", 1.5}};
    j.steps[1].error = {"unavailable", "actor: down"};
    j.check = {{"success", true}};
    ASSERT_TRUE((*store)->Save(j).ok());
  }
  auto store = JobStore::Open(path);  // a restart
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

TEST(JobStore, MarksInFlightJobsFailedOnRestart) {
  std::string path = TempDb("recovery");
  {
    auto store = JobStore::Open(path);
    ASSERT_TRUE(store.ok());
    JobRecord running = MakeJob("cmd_running", JobStatus::kExecuting);
    running.steps[0].status = StepStatus::kSucceeded;
    running.steps[1].status = StepStatus::kRunning;
    ASSERT_TRUE((*store)->Save(running).ok());
    ASSERT_TRUE((*store)->Save(MakeJob("cmd_queued", JobStatus::kQueued)).ok());
    ASSERT_TRUE((*store)->Save(MakeJob("cmd_done", JobStatus::kSucceeded)).ok());
  }
  auto store = JobStore::Open(path);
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

TEST(JobStore, ReportsUnopenableDatabase) {
  auto store = JobStore::Open("/nonexistent_dir_behact/x/jobs.db");
  EXPECT_FALSE(store.ok());
}

}  // namespace
}  // namespace behact::gateway
