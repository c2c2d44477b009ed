// Brains sharing one knowledge base in PostgreSQL: changes taught to one reach the others
// without a restart, survive restarts, brains starting together seed once, and a database that
// is away or misnamed gives clear errors (and NOT_SERVING on grpc.health.v1 while it is away).
// Skips when the server binaries (Debian: postgresql) are missing.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <functional>
#include <string>
#include <thread>
#include <vector>

#include "grpc/health/v1/health.grpc.pb.h"
#include "services/brain/brain.h"
#include "services/brain/brain_service.h"
#include "services/brain/document_store_pg.h"
#include "services/common/postgres.h"
#include "services/common/testing/postgres_server.h"
#include "services/common/testing/postgres_testing.h"

namespace behact::brain {
namespace {

using behact::testing::ClosedPort;
using behact::testing::PostgresServer;
using behact::testing::Query;
using behact::testing::Shared;
using behact::testing::SharedServer;
using Clock = std::chrono::steady_clock;

// Short, so that a change reaches the other brain well inside the waits below.
constexpr int kRefreshMs = 20;



std::string Count(const std::string& url, const std::string& sql) {
  const auto rows = Query(url, sql);
  return rows.size() == 1 && rows[0].size() == 1 ? rows[0][0] : "(no single value)";
}



StatusOr<std::unique_ptr<Brain>> Open(const std::string& url) {
  BrainOptions o;
  o.db_url = url;
  o.kb_refresh_ms = kRefreshMs;
  return Brain::Create(o);
}

// Polls `done` until it holds or 5 s have passed; whether it held.
bool Eventually(const std::function<bool()>& done) {
  const auto deadline = Clock::now() + std::chrono::seconds(5);
  while (!done()) {
    if (Clock::now() >= deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return true;
}

bool HasBehavior(const Brain& b, const std::string& name) {
  const auto all = b.ListBehaviors();
  return std::any_of(all.begin(), all.end(), [&](const Document& d) { return d.name == name; });
}

bool HasDocument(const Brain& b, const std::string& id) {
  const auto all = b.ListDocuments("");
  return std::any_of(all.begin(), all.end(), [&](const Document& d) { return d.id == id; });
}

StatusOr<PlanResult> PlanText(const Brain& b, const std::string& command) {
  PlanRequestIn r;
  r.command = command;
  return b.Plan(r);
}

Document Behavior(const std::string& name) {
  Document d;
  d.kind = "behavior";
  d.name = name;
  d.text = "Positions the tool above the deck / releases the held object onto it.";
  return d;
}

class BrainKbPgTest : public ::testing::Test {
 protected:
  void SetUp() override {
    SharedServer& shared = Shared();
    if (shared.status.code() == StatusCode::kNotFound) GTEST_SKIP() << shared.status.message();
    ASSERT_TRUE(shared.server) << shared.status.ToString();
    url_ = FreshDatabase(*shared.server, "kb_");
  }
  std::string url_;
};

TEST_F(BrainKbPgTest, ABehaviorTaughtToOneBrainReachesTheOtherWithoutARestart) {
  auto a = Open(url_);
  auto b = Open(url_);
  ASSERT_TRUE(a.ok() && b.ok()) << a.status().ToString() << b.status().ToString();
  EXPECT_EQ((*a)->database_name(), "postgresql://127.0.0.1:" + std::to_string(Shared().server->port()) + "/" +
                                       url_.substr(url_.rfind('/') + 1));
  auto before = PlanText(**b, "cover the poker");
  ASSERT_TRUE(before.ok()) << before.status().ToString();
  ASSERT_EQ(before->outcome, PlanOutcome::kInfeasible);

  std::vector<std::string> ids;
  for (const char* name : {"above poker", "drop poker"}) {
    auto id = (*a)->AddDocument(Behavior(name));
    ASSERT_TRUE(id.ok()) << id.status().ToString();
    ids.push_back(*id);
    EXPECT_TRUE(HasBehavior(**a, name)) << "a brain's own change is visible to it at once";
  }
  const auto t0 = Clock::now();
  ASSERT_TRUE(Eventually([&] { return HasBehavior(**b, "above poker") && HasBehavior(**b, "drop poker"); }));
  std::printf("change_seen_by_other_brain_ms=%.1f (refresh every %d ms)\n",
              std::chrono::duration<double, std::milli>(Clock::now() - t0).count(), kRefreshMs);
  for (const std::string& id : ids) EXPECT_TRUE(HasDocument(**b, id)) << id;
  auto after = PlanText(**b, "cover the poker");
  ASSERT_TRUE(after.ok()) << after.status().ToString();
  ASSERT_EQ(after->outcome, PlanOutcome::kPlanned) << after->infeasible_reason;
  EXPECT_EQ(after->behaviors, (std::vector<std::string>{"get bowl", "pull up", "above poker", "drop poker"}));

  // B checks against the database's library, its own snapshot included: a name taught on A is taken.
  EXPECT_EQ((*b)->AddDocument(Behavior("above poker")).status().code(), StatusCode::kAlreadyExists);
}

TEST_F(BrainKbPgTest, ARemovalOnOneBrainDisappearsFromTheOtherAndStaysRemoved) {
  auto a = Open(url_);
  auto b = Open(url_);
  ASSERT_TRUE(a.ok() && b.ok()) << a.status().ToString() << b.status().ToString();
  auto taught = (*a)->AddDocument(Behavior("above poker"));
  ASSERT_TRUE(taught.ok()) << taught.status().ToString();
  ASSERT_TRUE(Eventually([&] { return HasDocument(**b, *taught); }));
  ASSERT_TRUE(HasDocument(**a, "example/press/button"));

  ASSERT_TRUE((*b)->RemoveDocument(*taught).ok());
  ASSERT_TRUE((*b)->RemoveDocument("example/press/button").ok());  // a row of the KB file
  EXPECT_FALSE(HasDocument(**b, *taught));
  EXPECT_EQ((*b)->RemoveDocument(*taught).code(), StatusCode::kNotFound);
  ASSERT_TRUE(Eventually([&] { return !HasDocument(**a, *taught) && !HasDocument(**a, "example/press/button"); }));
  EXPECT_EQ((*a)->RemoveDocument("example/press/button").code(), StatusCode::kNotFound);

  // A brain starting later seeds the KB file again; the removed row stays removed.
  auto c = Open(url_);
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  EXPECT_FALSE(HasDocument(**c, "example/press/button"));
  auto press = PlanText(**c, "press the button");
  ASSERT_TRUE(press.ok()) << press.status().ToString();
  EXPECT_EQ(press->outcome, PlanOutcome::kInfeasible);
}

TEST_F(BrainKbPgTest, ARestartKeepsAdminDocuments) {
  std::string id;
  size_t documents = 0;
  {
    auto a = Open(url_);
    ASSERT_TRUE(a.ok()) << a.status().ToString();
    auto taught = (*a)->AddDocument(Behavior("above poker"));
    ASSERT_TRUE(taught.ok()) << taught.status().ToString();
    id = *taught;
    documents = (*a)->ListDocuments("").size();
  }
  auto restarted = Open(url_);
  ASSERT_TRUE(restarted.ok()) << restarted.status().ToString();
  EXPECT_TRUE(HasDocument(**restarted, id));
  EXPECT_TRUE(HasBehavior(**restarted, "above poker"));
  EXPECT_EQ((*restarted)->ListDocuments("").size(), documents);
  EXPECT_EQ(Count(url_, "SELECT count(*) FROM kb_documents"), std::to_string(documents));
  EXPECT_EQ(Count(url_, "SELECT source FROM kb_documents WHERE id = '" + id + "'"), "admin");
}

TEST_F(BrainKbPgTest, BrainsStartingTogetherSeedOnceAndAllStart) {
  std::vector<Status> created(3);
  std::vector<std::unique_ptr<Brain>> brains(created.size());
  std::vector<std::thread> threads;
  for (size_t i = 0; i < created.size(); ++i) {
    threads.emplace_back([&, i] {
      auto b = Open(url_);
      if (b.ok()) {
        brains[i] = std::move(*b);
      } else {
        created[i] = b.status();
      }
    });
  }
  for (std::thread& t : threads) t.join();
  for (const Status& s : created) ASSERT_TRUE(s.ok()) << s.ToString();
  const size_t documents = brains[0]->ListDocuments("").size();
  for (const auto& b : brains) EXPECT_EQ(b->ListDocuments("").size(), documents);
  EXPECT_EQ(Count(url_, "SELECT count(*) FROM kb_documents"), std::to_string(documents));
  EXPECT_EQ(Count(url_, "SELECT count(DISTINCT id) FROM kb_documents"), std::to_string(documents));
  EXPECT_EQ(Count(url_, "SELECT count(*) FROM kb_schema_migrations"), std::to_string(PgDocumentStore::kSchemaVersion));
  // Only the first seed changed anything; the others found the file's rows already there.
  EXPECT_EQ(Count(url_, "SELECT revision FROM kb_revision"), "1");
  // The gateway's tables may share the database: ours are all kb_.
  for (const auto& row : Query(url_, "SELECT tablename FROM pg_tables WHERE schemaname = 'public'")) {
    EXPECT_EQ(row[0].rfind("kb_", 0), 0u) << row[0];
  }
}

TEST(BrainKbPg, AnUnreachableDatabaseFailsCreateAtOnceWithUnavailableNamingIt) {
  ClosedPort closed;
  const std::string port = std::to_string(closed.port());
  const auto t0 = Clock::now();
  auto b = Open("postgresql://behact@127.0.0.1:" + port + "/kb");
  const double seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  std::printf("unreachable_create_s=%.3f\n", seconds);
  ASSERT_FALSE(b.ok());
  std::printf("unreachable_error=%s\n", b.status().message().c_str());
  EXPECT_EQ(b.status().code(), StatusCode::kUnavailable) << b.status().ToString();
  EXPECT_EQ(b.status().message().rfind("knowledge base postgresql://127.0.0.1:" + port + "/kb: cannot connect: ", 0),
            0u)
      << b.status().message();
  EXPECT_LT(seconds, 5.0);  // refused, not left to the 5 s connect_timeout
}

TEST(BrainKbPg, ABadUrlIsInvalidArgument) {
  for (const char* url :
       {"postgresql://127.0.0.1:notaport/kb", "postgresql://127.0.0.1:99999/kb",
        "postgresql://127.0.0.1/kb?no_such_option=1", "postgres://[::1/kb", "mysql://127.0.0.1/kb", "kb.db"}) {
    auto b = Open(url);
    ASSERT_FALSE(b.ok()) << url;
    EXPECT_EQ(b.status().code(), StatusCode::kInvalidArgument) << url << ": " << b.status().ToString();
  }
  BrainOptions both;
  both.db_path = "kb.db";
  both.db_url = "postgresql://127.0.0.1/kb";
  EXPECT_EQ(Brain::Create(both).status().code(), StatusCode::kInvalidArgument);
}

TEST(BrainKbPg, ThePasswordNeverAppearsInAMessage) {
  ClosedPort closed;
  const std::string port = std::to_string(closed.port());
  for (const std::string& url : {"postgresql://behact:s3cret-pw-7431@127.0.0.1:" + port + "/kb",
                                 "postgresql://behact@127.0.0.1:" + port + "/kb?password=s3cret-pw-7431",
                                 std::string("postgresql://behact:s3cret-pw-7431%zz@127.0.0.1/kb"),
                                 std::string("postgres://behact:s3cret-pw-7431@[::1/kb"),
                                 "postgresql://behact:s3cret-pw-7431@127.0.0.1:" + port + "/kb?bogus=1"}) {
    auto b = Open(url);
    ASSERT_FALSE(b.ok()) << url;
    EXPECT_EQ(b.status().message().find("s3cret"), std::string::npos) << b.status().message();
    EXPECT_EQ(pg::UrlName(url).find("s3cret"), std::string::npos) << pg::UrlName(url);
  }
}

TEST(BrainKbPg, ALostDatabaseKeepsPlansAndFailsAdminCallsUntilItIsBack) {
  auto server = PostgresServer::Start();
  if (server.status().code() == StatusCode::kNotFound) GTEST_SKIP() << server.status().message();
  ASSERT_TRUE(server.ok()) << server.status().ToString();
  auto a = Open((*server)->url());
  ASSERT_TRUE(a.ok()) << a.status().ToString();
  BrainService service(a->get());
  int port = 0;
  auto grpc_server = StartBrainServer(&service, "127.0.0.1:0", &port);
  ASSERT_TRUE(grpc_server.ok()) << grpc_server.status().ToString();
  ReportDatabaseHealth(a->get(), grpc_server->get());
  auto health = grpc::health::v1::Health::NewStub(
      grpc::CreateChannel("127.0.0.1:" + std::to_string(port), grpc::InsecureChannelCredentials()));
  const auto serving = [&](const std::string& name) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(2));
    grpc::health::v1::HealthCheckRequest request;
    request.set_service(name);
    grpc::health::v1::HealthCheckResponse response;
    const grpc::Status s = health->Check(&ctx, request, &response);
    EXPECT_TRUE(s.ok()) << s.error_message();
    return response.status() == grpc::health::v1::HealthCheckResponse::SERVING;
  };
  EXPECT_TRUE(serving(""));
  EXPECT_TRUE(serving("behact.v1.Brain"));

  (*server)->Stop();
  ASSERT_TRUE(Eventually([&] { return !(*a)->database_reachable(); }));
  EXPECT_FALSE(serving(""));
  EXPECT_FALSE(serving("behact.v1.Brain"));
  auto planned = PlanText(**a, "put the poker in the box");
  ASSERT_TRUE(planned.ok()) << planned.status().ToString();
  EXPECT_EQ(planned->behaviors, (std::vector<std::string>{"get poker", "pull up", "drop box"}));
  EXPECT_FALSE((*a)->ListBehaviors().empty());
  auto refused = (*a)->AddDocument(Behavior("above poker"));
  EXPECT_EQ(refused.status().code(), StatusCode::kUnavailable) << refused.status().ToString();
  std::printf("lost_database_error=%s\n", refused.status().message().c_str());
  EXPECT_EQ(refused.status().message().rfind(
                "knowledge base postgresql://127.0.0.1:" + std::to_string((*server)->port()) + "/postgres: ", 0),
            0u)
      << refused.status().message();
  EXPECT_EQ((*a)->RemoveDocument("example/press/button").code(), StatusCode::kUnavailable);

  ASSERT_TRUE((*server)->Restart().ok()) << (*server)->Log();
  ASSERT_TRUE(Eventually([&] { return (*a)->database_reachable(); }));
  EXPECT_TRUE(serving(""));
  EXPECT_TRUE(serving("behact.v1.Brain"));
  auto taught = (*a)->AddDocument(Behavior("above poker"));
  EXPECT_TRUE(taught.ok()) << taught.status().ToString();
  (*a)->SetDatabaseListener(nullptr);
  (*grpc_server)->Shutdown();
}

}  // namespace
}  // namespace behact::brain
