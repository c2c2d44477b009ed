// Teaching the brain over the gateway's REST API, against the real brain (build/bin/behact-brain
// on a SQLite file) with fakes for the actor, bridge and sim: a taught behavior is planned with
// at once and is still in the library after the brain restarts on the same database.
// The cell file's Eigen types before httplib, whose resolv.h defines `_res`, a name Eigen uses.
#include "services/common/cell_config.h"

#include <gtest/gtest.h>
#include <httplib.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "gateway/fake_services.h"
#include "gateway/http_api.h"
#include "gateway/job_store.h"
#include "gateway/orchestrator.h"
#include "services/common/child_process.h"
#include "services/common/testing/service_process.h"

namespace behact::gateway {
namespace {

using nlohmann::json;

using behact::testing::BinDir;

std::string Root() { return behact::testing::ProjectRoot(); }

std::string TempDir() {
  std::string dir = ::testing::TempDir() + "/behact_knowledge_test_" + std::to_string(::getpid());
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

/// behact-brain on 127.0.0.1:0 with the shipped knowledge base and `db`.
struct BrainProcess {
  behact::testing::ServiceProcess service{"brain"};
  std::string address;

  bool Start(const std::string& db, std::string* why) {
    if (!service.Start("behact-brain", {"--db", db, "--kb", Root() + "/configs/knowledge_base.json"}, why,
                       std::chrono::seconds(20))) {
      return false;
    }
    address = service.address;
    return true;
  }
};

/// A gateway (store, orchestrator, HTTP API on port 0) whose brain is at `brain`.
class Gateway {
 public:
  Gateway(testing::FakeStack* fakes, const std::string& brain, const std::string& db) {
    auto s = OpenJobStore(db);
    EXPECT_TRUE(s.ok()) << s.status().ToString();
    store_ = std::move(*s);
    OrchestratorOptions opts;
    opts.endpoints = {brain, fakes->actor_server.address(), fakes->bridge_server.address(),
                      fakes->sim_server.address()};
    opts.action_source = ActionSource::kExpert;
    orch_ = std::make_unique<Orchestrator>(opts, store_.get(), &metrics_);
    EXPECT_TRUE(orch_->Start().ok());
    api_ = std::make_unique<HttpApi>(orch_.get(), &metrics_, HttpOptions{});
    auto port = api_->Bind("127.0.0.1", 0);
    EXPECT_TRUE(port.ok());
    serve_ = std::thread([this] { api_->Serve(); });
    client = std::make_unique<httplib::Client>("127.0.0.1", *port);
    client->set_read_timeout(10, 0);
  }
  ~Gateway() {
    orch_->Stop(std::chrono::milliseconds(2000));
    api_->Stop();
    serve_.join();
  }
  /// POST `path` with `body`; the status and the parsed answer (null when not JSON).
  std::pair<int, json> Post(const std::string& path, const json& body) {
    auto r = client->Post(path.c_str(), body.dump(), "application/json");
    if (!r) return {0, json()};
    return {r->status, json::parse(r->body, nullptr, false)};
  }
  std::pair<int, json> Get(const std::string& path) {
    auto r = client->Get(path.c_str());
    if (!r) return {0, json()};
    return {r->status, json::parse(r->body, nullptr, false)};
  }
  int Delete(const std::string& path) {
    auto r = client->Delete(path.c_str());
    return r ? r->status : 0;
  }

  std::unique_ptr<httplib::Client> client;

 private:
  Metrics metrics_;
  std::unique_ptr<JobStore> store_;
  std::unique_ptr<Orchestrator> orch_;
  std::unique_ptr<HttpApi> api_;
  std::thread serve_;
};

bool HasBehavior(const json& list, const std::string& name) {
  for (const json& b : list) {
    if (b.value("name", "") == name) return true;
  }
  return false;
}

const json kGetPinkBlock = {
    {"name", "get pink block"},
    {"description", "Lowers the suction cup onto the pink toy block and switches suction on, so the block is held."},
    {"restrictions", "The pink block must be free on top."}};

// "put the pink block in the box" needs `get pink block`, which the shipped library lacks: the
// embedded planner aligns it with "put the poker in the box" and names the missing behavior.
// Taught over REST, the same command is planned at once. "get the pink block" has no example of
// its shape ("pick up the oil" exists only after "uncover the bowl"), so an example document
// teaches it; both survive a restart of the brain on the same database.
TEST(GatewayKnowledge, ATaughtBehaviorIsPlannedAtOnceAndSurvivesABrainRestart) {
  if (access((BinDir() + "/behact-brain").c_str(), X_OK) != 0) {
    GTEST_SKIP() << BinDir() << "/behact-brain is not built";
  }
  const std::string dir = TempDir();
  const std::string brain_db = dir + "/brain.db";
  testing::FakeStack fakes;
  std::string why;
  std::string behavior_id, example_id;
  {
    BrainProcess brain;
    ASSERT_TRUE(brain.Start(brain_db, &why)) << why;
    Gateway gw(&fakes, brain.address, dir + "/jobs1.db");

    auto [status, body] = gw.Post("/v1/plan", {{"text", "put the pink block in the box"}});
    ASSERT_EQ(status, 422) << body;
    EXPECT_NE(body["error"]["message"].get<std::string>().find("'get pink block'"), std::string::npos) << body;

    std::tie(status, body) = gw.Post("/v1/behaviors", kGetPinkBlock);
    ASSERT_EQ(status, 201) << body;
    behavior_id = body["id"];

    std::tie(status, body) = gw.Post("/v1/plan", {{"text", "put the pink block in the box"}});
    ASSERT_EQ(status, 200) << body;
    EXPECT_EQ(body["behaviors"], json({"get pink block", "pull up", "drop box"})) << body;

    std::tie(status, body) = gw.Post("/v1/plan", {{"text", "get the pink block"}});
    EXPECT_EQ(status, 422) << body;
    std::tie(status, body) =
        gw.Post("/v1/knowledge", {{"kind", "example"},
                                  {"command", "pick up the pink block"},
                                  {"behaviors", {"get pink block", "pull up"}}});
    ASSERT_EQ(status, 201) << body;
    example_id = body["id"];
    std::tie(status, body) = gw.Post("/v1/plan", {{"text", "get the pink block"}});
    ASSERT_EQ(status, 200) << body;
    EXPECT_EQ(body["behaviors"], json({"get pink block", "pull up"})) << body;

    // The brain's own refusals: a taken name, an example naming a behavior the library lacks.
    std::tie(status, body) = gw.Post("/v1/behaviors", kGetPinkBlock);
    EXPECT_EQ(status, 400) << body;
    EXPECT_EQ(body["error"]["code"], "already_exists");
    EXPECT_EQ(body["error"]["field"], "name");
    EXPECT_NE(body["error"]["message"].get<std::string>().find("'get pink block'"), std::string::npos) << body;
    std::tie(status, body) =
        gw.Post("/v1/knowledge", {{"kind", "example"}, {"command", "fly"}, {"behaviors", {"take off"}}});
    EXPECT_EQ(status, 400) << body;
    EXPECT_NE(body["error"]["message"].get<std::string>().find("'take off'"), std::string::npos) << body;
    brain.service.process.Stop(std::chrono::seconds(10));
  }
  {
    BrainProcess brain;
    ASSERT_TRUE(brain.Start(brain_db, &why)) << why;
    Gateway gw(&fakes, brain.address, dir + "/jobs2.db");
    auto [status, body] = gw.Get("/v1/behaviors");
    ASSERT_EQ(status, 200) << body;
    EXPECT_TRUE(HasBehavior(body["behaviors"], "get pink block")) << body;
    std::tie(status, body) = gw.Get("/v1/knowledge?kind=example");
    ASSERT_EQ(status, 200) << body;
    bool found = false;
    for (const json& d : body["documents"]) found = found || d["id"] == example_id;
    EXPECT_TRUE(found) << body;
    std::tie(status, body) = gw.Post("/v1/plan", {{"text", "get the pink block"}});
    EXPECT_EQ(status, 200) << body;

    // Removed (the example first: it names the behavior), once.
    EXPECT_EQ(gw.Delete("/v1/knowledge/" + example_id), 204);
    EXPECT_EQ(gw.Delete("/v1/knowledge/" + behavior_id), 204);
    EXPECT_EQ(gw.Delete("/v1/knowledge/" + behavior_id), 404);
    std::tie(status, body) = gw.Get("/v1/behaviors");
    EXPECT_FALSE(HasBehavior(body["behaviors"], "get pink block")) << body;
    std::tie(status, body) = gw.Post("/v1/plan", {{"text", "put the pink block in the box"}});
    EXPECT_EQ(status, 422) << body;
  }
}

}  // namespace
}  // namespace behact::gateway
