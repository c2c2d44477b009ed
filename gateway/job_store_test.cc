// The SQLite job store's own cases; the contract both stores keep is checked over both in
// job_store_pg_test.cc.
#include "gateway/job_store.h"

#include <gtest/gtest.h>

namespace behact::gateway {
namespace {

TEST(JobStore, ReportsUnopenableDatabase) {
  auto store = OpenJobStore("/nonexistent_dir_behact/x/jobs.db");
  EXPECT_FALSE(store.ok());
}

TEST(JobStore, AnythingButAPostgresUrlIsASqlitePath) {
  EXPECT_TRUE(IsPostgresUrl("postgresql://behact@127.0.0.1:5432/jobs"));
  EXPECT_TRUE(IsPostgresUrl("postgres://behact@127.0.0.1/jobs"));
  EXPECT_FALSE(IsPostgresUrl("behact-gateway.db"));
  EXPECT_FALSE(IsPostgresUrl("postgresql.db"));
  auto store = OpenJobStore(":memory:");
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  auto list = (*store)->List(10);
  ASSERT_TRUE(list.ok());
  EXPECT_TRUE(list->empty());
  EXPECT_EQ(JobStoreName("behact-gateway.db"), "behact-gateway.db");
}

}  // namespace
}  // namespace behact::gateway
