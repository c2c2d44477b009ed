// A fleet on one machine: a private PostgreSQL server, one brain, two actor replicas, two
// simulated cells (each a behact-sim and its behact-bridge on a DDS domain of their own) and two
// gateways sharing the database and both cells. Jobs go in through both gateways and run on both
// cells; one gateway is killed in the middle of a job, whose lease the other lets expire and then
// fails with the reason; one actor replica is killed, and the next jobs are served by the other.
// Skips (with the reason) while a binary is not built or PostgreSQL's server is not installed.
#include <gtest/gtest.h>
#include <httplib.h>
#include <signal.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "services/common/child_process.h"
#include "services/common/testing/postgres_server.h"
#include "services/common/testing/service_process.h"

namespace {

using nlohmann::json;
using Clock = std::chrono::steady_clock;
using behact::testing::PostgresServer;

constexpr int kLeaseTimeoutMs = 3000;

using behact::testing::BinDir;
using Service = behact::testing::ServiceProcess;

std::string Root() { return behact::testing::ProjectRoot(); }

class Fleet : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    for (const char* b : {"behact-sim", "behact-bridge", "behact-actor", "behact-brain", "behact-gateway"}) {
      if (access((BinDir() + "/" + b).c_str(), X_OK) != 0) {
        skip_ = std::string("the fleet is not complete: ") + BinDir() + "/" + b + " is not built yet";
        return;
      }
    }
    auto pg = PostgresServer::Start();
    if (pg.status().code() == behact::StatusCode::kNotFound) {
      skip_ = pg.status().message();
      return;
    }
    if (!pg.ok()) {
      error_ = "PostgreSQL: " + pg.status().ToString();
      return;
    }
    pg_ = std::move(*pg);
    services_ = new std::map<std::string, std::unique_ptr<Service>>();
    std::string why;
    const auto start = [&](const std::string& name, const std::string& binary, std::vector<std::string> args) {
      auto s = std::make_unique<Service>();
      s->name = name;
      const bool ok = s->Start(binary, std::move(args), &why);
      (*services_)[name] = std::move(s);
      return ok;
    };
    const int domain = 40 + getpid() % 80;  // two domains of their own, away from other tests' ranges
    const std::string model = Root() + "/models/behact_cpu.pt";
    const std::string cell = Root() + "/configs/cell.json";
    const std::string tasks = Root() + "/configs/tasks.json";
    const std::string kb = Root() + "/configs/knowledge_base.json";
    const bool started =
        start("sim-a", "behact-sim", {"--dds-domain", std::to_string(domain), "--cell", cell, "--tasks", tasks}) &&
        start("sim-b", "behact-sim", {"--dds-domain", std::to_string(domain + 1), "--cell", cell, "--tasks", tasks}) &&
        start("bridge-a", "behact-bridge", {"--dds-domain", std::to_string(domain), "--cell", cell}) &&
        start("bridge-b", "behact-bridge", {"--dds-domain", std::to_string(domain + 1), "--cell", cell}) &&
        start("actor-1", "behact-actor", {"--model", model, "--cell", cell, "--threads", "1"}) &&
        start("actor-2", "behact-actor", {"--model", model, "--cell", cell, "--threads", "1"}) &&
        start("brain", "behact-brain", {"--db-url", pg_->url(), "--kb", kb});
    if (!started) {
      error_ = why;
      return;
    }
    for (const char* gw : {"gw1", "gw2"}) {
      if (!start(gw, "behact-gateway", GatewayArgs(gw))) {
        error_ = why;
        return;
      }
    }
  }

  static std::vector<std::string> GatewayArgs(const std::string& id) {
    auto& s = *services_;
    return {"--db-url",
            pg_->url(),
            "--gateway-id",
            id,
            "--lease-timeout-ms",
            std::to_string(kLeaseTimeoutMs),
            "--brain",
            s["brain"]->address,
            "--actor",
            s["actor-1"]->address + "," + s["actor-2"]->address,
            "--cell-endpoint",
            "a=" + s["bridge-a"]->address + "," + s["sim-a"]->address,
            "--cell-endpoint",
            "b=" + s["bridge-b"]->address + "," + s["sim-b"]->address,
            "--reset-scene-per-job",
            "put_in/poker_box",
            "--seed",
            "1",
            "--web-dir",
            Root() + "/gateway/web"};
  }

  static void TearDownTestSuite() {
    if (services_ != nullptr) {
      // Gateways first, so that no job is left waiting for a service that is gone.
      for (const char* name : {"gw1", "gw2", "brain", "actor-1", "actor-2", "bridge-a", "bridge-b", "sim-a", "sim-b"}) {
        auto it = services_->find(name);
        if (it != services_->end()) it->second->process.Stop(std::chrono::seconds(10));
      }
      delete services_;
      services_ = nullptr;
    }
    pg_.reset();
  }

  void SetUp() override {
    if (!skip_.empty()) GTEST_SKIP() << skip_;
    ASSERT_TRUE(error_.empty()) << error_;
    for (const char* gw : {"gw1", "gw2"}) {
      if (services_->count(gw) && services_->at(gw)->process.Running()) {
        ASSERT_TRUE(WaitReady(gw, std::chrono::seconds(60))) << gw << " never became ready:\n" << Logs();
      }
    }
  }

  static Service& S(const std::string& name) { return *services_->at(name); }

  static std::unique_ptr<httplib::Client> Client(const std::string& gateway) {
    auto c = std::make_unique<httplib::Client>("127.0.0.1", S(gateway).port());
    c->set_read_timeout(30, 0);
    c->set_connection_timeout(2, 0);
    return c;
  }

  static bool WaitReady(const std::string& gateway, std::chrono::seconds limit) {
    const auto deadline = Clock::now() + limit;
    while (Clock::now() < deadline) {
      auto r = Client(gateway)->Get("/readyz");
      if (r && r->status == 200) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    return false;
  }

  // POST /v1/commands through `gateway`: (status, body).
  static std::pair<int, json> Submit(const std::string& gateway, const json& body) {
    auto r = Client(gateway)->Post("/v1/commands", body.dump(), "application/json");
    if (!r) return {0, json()};
    return {r->status, json::parse(r->body, nullptr, false)};
  }

  static std::string SubmitOk(const std::string& gateway, const json& body) {
    auto [status, reply] = Submit(gateway, body);
    EXPECT_EQ(status, 202) << reply.dump();
    return reply.is_object() ? reply.value("id", "") : "";
  }

  static json Get(const std::string& gateway, const std::string& id) {
    auto r = Client(gateway)->Get(("/v1/commands/" + id).c_str());
    return r && r->status == 200 ? json::parse(r->body, nullptr, false) : json();
  }

  static bool Terminal(const json& j) {
    if (!j.is_object()) return false;
    const std::string s = j.value("status", "");
    return s == "succeeded" || s == "executed" || s == "failed" || s == "cancelled";
  }

  static json WaitFor(const std::string& gateway, const std::string& id, const std::function<bool(const json&)>& done,
                      std::chrono::seconds limit = std::chrono::seconds(120)) {
    const auto deadline = Clock::now() + limit;
    json j;
    while (Clock::now() < deadline) {
      j = Get(gateway, id);
      if (done(j)) return j;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    ADD_FAILURE() << "job " << id << " never reached the awaited state: " << j.dump() << "\n" << Logs();
    return j;
  }

  static json WaitTerminal(const std::string& gateway, const std::string& id) { return WaitFor(gateway, id, Terminal); }

  static json Cells(const std::string& gateway) {
    auto r = Client(gateway)->Get("/v1/cells");
    return r && r->status == 200 ? json::parse(r->body, nullptr, false) : json();
  }

  static std::string Logs() {
    std::string out;
    for (const char* name : {"gw1", "gw2", "actor-1", "actor-2", "brain"}) {
      auto it = services_->find(name);
      if (it == services_->end()) continue;
      std::string log = it->second->process.Output();
      if (log.size() > 3000) log = "..." + log.substr(log.size() - 3000);
      out += std::string("--- ") + name + ":\n" + log;
    }
    return out;
  }

  static inline std::string skip_, error_;
  static inline std::unique_ptr<PostgresServer> pg_;
  static inline std::map<std::string, std::unique_ptr<Service>>* services_ = nullptr;
};

const json kPokerJob = {{"text", "put the poker in the box"}, {"action_source", "expert"}};

TEST_F(Fleet, JobsThroughBothGatewaysRunOnBothCellsOncePerCellAtATime) {
  // Both gateways see both cells, from the registry in the database.
  const json cells = Cells("gw2");
  ASSERT_TRUE(cells.is_object()) << cells.dump();
  ASSERT_EQ(cells["cells"].size(), 2u) << cells.dump();
  EXPECT_EQ(cells["cells"][0]["name"], "a");
  EXPECT_EQ(cells["cells"][1]["name"], "b");

  std::vector<std::pair<std::string, std::string>> jobs;  // (gateway, id)
  for (int i = 0; i < 4; ++i) {
    const std::string gw = i % 2 == 0 ? "gw1" : "gw2";
    jobs.emplace_back(gw, SubmitOk(gw, kPokerJob));
  }
  std::set<std::string> cells_used, gateways_used;
  for (const auto& [gw, id] : jobs) {
    const json j = WaitTerminal(gw, id);
    EXPECT_EQ(j["status"], "succeeded") << j.dump();
    ASSERT_TRUE(j["cell"].is_string()) << j.dump();
    cells_used.insert(j["cell"].get<std::string>());
    gateways_used.insert(j["gateway"].get<std::string>());
    // Any gateway answers for any job.
    EXPECT_EQ(Get(gw == "gw1" ? "gw2" : "gw1", id)["status"], j["status"]);
  }
  EXPECT_EQ(cells_used, (std::set<std::string>{"a", "b"})) << "two jobs at once use both cells";

  // A job for a cell that does not exist, or for one that is busy, is refused naming it.
  auto [unknown, unknown_reply] = Submit("gw1", {{"text", "put the poker in the box"}, {"cell", "z"}});
  EXPECT_EQ(unknown, 404) << unknown_reply.dump();
  EXPECT_NE(unknown_reply.dump().find("'z'"), std::string::npos) << unknown_reply.dump();
  const std::string on_a = SubmitOk("gw1", {{"text", "put the poker in the box"}, {"action_source", "expert"},
                                            {"cell", "a"}});
  WaitFor("gw1", on_a, [](const json& j) { return j.value("status", "") == "executing" || Terminal(j); });
  auto [busy, busy_reply] = Submit("gw2", {{"text", "put the poker in the box"}, {"cell", "a"}});
  EXPECT_EQ(busy, 409) << busy_reply.dump();
  EXPECT_NE(busy_reply.dump().find("'a'"), std::string::npos) << busy_reply.dump();
  const json cell_a = Cells("gw2")["cells"][0];
  EXPECT_EQ(cell_a["state"], "busy") << cell_a.dump();
  EXPECT_EQ(cell_a["job"], on_a) << cell_a.dump();
  const json done = WaitTerminal("gw1", on_a);
  EXPECT_EQ(done["status"], "succeeded") << done.dump();
  EXPECT_EQ(done["cell"], "a");
}

TEST_F(Fleet, AnActorReplicaKilledMidJobLeavesLaterJobsToTheOther) {
  // A job is executing with both replicas up when one of them dies.
  const std::string during = SubmitOk("gw1", {{"text", "put the poker in the box"}});
  WaitFor("gw1", during, [](const json& j) { return j.value("status", "") == "executing" || Terminal(j); });
  ASSERT_TRUE(S("actor-1").process.Signal(SIGKILL));
  for (int i = 0; i < 100 && S("actor-1").process.Running(); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  // It ends either way, with the reason when it failed (a step may have gone to the dead one).
  const json ended = WaitTerminal("gw1", during);
  ASSERT_TRUE(Terminal(ended)) << ended.dump();
  if (ended["status"] == "failed") {
    EXPECT_FALSE(ended["error"].value("message", "").empty()) << ended.dump();
  }

  // Every later job, through either gateway, is served by the replica that is left.
  for (const char* gw : {"gw1", "gw2", "gw1", "gw2"}) {
    const json j = WaitTerminal(gw, SubmitOk(gw, {{"text", "put the poker in the box"}}));
    ASSERT_TRUE(j["steps"].is_array() && !j["steps"].empty()) << j.dump();
    EXPECT_EQ(j["error"].dump().find("actor:"), std::string::npos) << "a job went to the dead replica: " << j.dump();
    // Every step that ran acted on the actor's prediction (a step may still fail at the arm).
    int ran = 0;
    for (const json& step : j["steps"]) {
      if (step["status"] == "skipped") continue;
      ++ran;
      ASSERT_TRUE(step["action"].is_object()) << j.dump();
      EXPECT_EQ(step["action"]["source"], "actor") << j.dump();
    }
    EXPECT_GT(ran, 0) << j.dump();
  }
}

TEST_F(Fleet, AKilledGatewaysJobIsFailedByTheOtherWithinTheLeaseAndTheCellIsFreed) {
  const std::string id = SubmitOk("gw1", {{"text", "put the poker in the box"}, {"action_source", "expert"},
                                          {"cell", "b"}});
  const json running = WaitFor("gw2", id, [](const json& j) { return j.value("status", "") == "executing" || Terminal(j); });
  ASSERT_EQ(running["status"], "executing") << running.dump();
  const std::string holder = running["gateway"].get<std::string>();
  const std::string survivor = holder == "gw1" ? "gw2" : "gw1";
  ASSERT_TRUE(S(holder).process.Signal(SIGKILL));
  const auto killed = Clock::now();

  const json failed = WaitTerminal(survivor, id);
  const double seconds = std::chrono::duration<double>(Clock::now() - killed).count();
  EXPECT_EQ(failed["status"], "failed") << failed.dump();
  EXPECT_EQ(failed["error"]["code"], "aborted") << failed.dump();
  const std::string message = failed["error"].value("message", "");
  EXPECT_NE(message.find("gateway '" + holder + "' stopped renewing its lease on cell 'b'"), std::string::npos)
      << message;
  EXPECT_NE(message.find("'" + survivor + "'"), std::string::npos) << message;
  EXPECT_EQ(failed["gateway"], survivor);
  EXPECT_LE(seconds, 10.0) << "the job was failed " << seconds << " s after its gateway died";
  std::printf("fleet: the killed gateway's job was failed %.2f s after the kill (lease timeout %d ms)\n", seconds,
              kLeaseTimeoutMs);

  // The cell is free again, and the next job there runs to its end through the survivor.
  const json next = WaitTerminal(
      survivor, SubmitOk(survivor, {{"text", "put the poker in the box"}, {"action_source", "expert"}, {"cell", "b"}}));
  EXPECT_EQ(next["status"], "succeeded") << next.dump();
  EXPECT_EQ(next["gateway"], survivor);
}

TEST_F(Fleet, EveryJobEndedWithAReasonAndNoneIsLost) {
  // Runs last: every job submitted above, through either gateway, is in the shared database and
  // ended; a failed or cancelled one says why.
  const std::string gw = S("gw1").process.Running() ? "gw1" : "gw2";
  auto r = Client(gw)->Get("/v1/commands?limit=100");
  ASSERT_TRUE(r && r->status == 200);
  const json listed = json::parse(r->body)["commands"];
  EXPECT_GE(listed.size(), 12u) << "jobs are missing from the database";
  for (const json& j : listed) {
    EXPECT_TRUE(Terminal(j)) << j.dump();
    if (j["status"] == "failed" || j["status"] == "cancelled") {
      EXPECT_FALSE(j["error"].value("message", "").empty()) << j.dump();
    }
  }
}

}  // namespace
