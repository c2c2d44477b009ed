// Orchestration, queueing, cancel, persistence, auth, bad input and SSE, against
// in-process fakes of the four services.
// The cell file's Eigen types before httplib, whose resolv.h defines `_res`, a name Eigen uses.
#include "services/common/cell_config.h"

#include <gtest/gtest.h>
#include <httplib.h>

#include <filesystem>
#include <fstream>
#include <set>
#include <string>
#include <vector>
#include <thread>
#include <tuple>

#include "gateway/fake_services.h"
#include "gateway/http_api.h"
#include "gateway/job_store.h"
#include "gateway/knowledge_request.h"
#include "gateway/orchestrator.h"
#include "gateway/raw_http_client.h"
#include "services/demos/demo_format.h"

namespace behact::gateway {
namespace {

using nlohmann::json;
using testing::FakeStack;

std::string TempDb(const std::string& name) {
  std::string dir = ::testing::TempDir() + "/behact_gateway_test_" + std::to_string(::getpid());
  std::filesystem::create_directories(dir);
  std::string path = dir + "/" + name + ".db";
  for (const char* suffix : {"", "-wal", "-shm"}) std::filesystem::remove(path + suffix);
  return path;
}

struct HarnessOptions {
  ActionSource source = ActionSource::kExpert;
  int queue_capacity = 16;
  std::string token = {};
  std::string reset_variation = {};
  std::string corrections_dir = {};
  std::string record_dir = {};
  bool with_sim = true;
  std::shared_ptr<const CellConfig> cell_config = {};
  int supervision_timeout_ms = 600000;
};

/// The gateway (store, orchestrator, HTTP API on port 0) over a FakeStack.
class Harness {
 public:
  Harness(FakeStack* fakes, const std::string& db, HarnessOptions o = {}) {
    auto s = OpenJobStore(db);
    EXPECT_TRUE(s.ok()) << s.status().ToString();
    store = std::move(*s);
    auto marked = store->MarkInFlightFailed("gateway restarted");
    EXPECT_TRUE(marked.ok());
    OrchestratorOptions opts;
    opts.endpoints = {fakes->brain_server.address(), fakes->actor_server.address(), fakes->bridge_server.address(),
                      o.with_sim ? fakes->sim_server.address() : ""};
    opts.action_source = o.source;
    opts.queue_capacity = o.queue_capacity;
    opts.reset_scene_variation = o.reset_variation;
    opts.corrections_dir = o.corrections_dir;
    opts.record_dir = o.record_dir;
    opts.cell_config = o.cell_config;
    opts.supervision_timeout_ms = o.supervision_timeout_ms;
    orch = std::make_unique<Orchestrator>(opts, store.get(), &metrics);
    EXPECT_TRUE(orch->Start().ok());
    HttpOptions http;
    http.token = o.token;
    http.threads = 8;
    api = std::make_unique<HttpApi>(orch.get(), &metrics, http);
    auto p = api->Bind("127.0.0.1", 0);
    EXPECT_TRUE(p.ok());
    port = *p;
    serve = std::thread([this] { api->Serve(); });
    client = std::make_unique<httplib::Client>("127.0.0.1", port);
    client->set_read_timeout(10, 0);
    if (!o.token.empty()) client->set_bearer_token_auth(o.token.c_str());
  }
  ~Harness() {
    orch->Stop(std::chrono::milliseconds(2000));
    api->Stop();
    serve.join();
  }

  std::string Submit(const std::string& text) {
    auto r = client->Post("/v1/commands", json{{"text", text}}.dump(), "application/json");
    EXPECT_TRUE(r);
    if (!r) return "";
    EXPECT_EQ(r->status, 202) << r->body;
    return json::parse(r->body).value("id", "");
  }
  json GetJob(const std::string& id) {
    auto r = client->Get(("/v1/commands/" + id).c_str());
    EXPECT_TRUE(r);
    return r ? json::parse(r->body) : json();
  }
  /// Bounded polling until the job is terminal.
  json WaitTerminal(const std::string& id) {
    for (int i = 0; i < 2000; ++i) {
      auto st = orch->WaitForUpdate(id, 1 << 30, std::chrono::milliseconds(10));
      if (st.ok() && IsTerminal(st->status)) return GetJob(id);
    }
    ADD_FAILURE() << "job " << id << " never finished";
    return GetJob(id);
  }
  /// Bounded polling until the job reaches `status`.
  bool WaitStatus(const std::string& id, JobStatus status) {
    for (int i = 0; i < 2000; ++i) {
      auto st = orch->Get(id);
      if (st.ok() && st->status == status) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    return false;
  }

  Metrics metrics;
  std::unique_ptr<JobStore> store;
  std::unique_ptr<Orchestrator> orch;
  std::unique_ptr<HttpApi> api;
  std::thread serve;
  int port = 0;
  std::unique_ptr<httplib::Client> client;
};

// Two cells on one gateway (two fake bridges and sims behind one brain and actor): jobs spread
// over both, a job can name its cell, and an unknown or busy cell is refused naming it.
TEST(Gateway, TwoCellsRunJobsSideBySideAndRefuseUnknownOrBusyCells) {
  FakeStack a, b;
  auto store = OpenJobStore(TempDb("cells"));
  ASSERT_TRUE(store.ok());
  Metrics metrics;
  OrchestratorOptions opts;
  opts.endpoints = {a.brain_server.address(), a.actor_server.address(), "", ""};
  opts.cells = {{"left", a.bridge_server.address(), a.sim_server.address()},
                {"right", b.bridge_server.address(), b.sim_server.address()}};
  opts.action_source = ActionSource::kExpert;
  opts.gateway_id = "gw-test";
  Orchestrator orch(opts, store->get(), &metrics);
  ASSERT_TRUE(orch.Start().ok());
  auto cells = orch.ListCells();
  ASSERT_TRUE(cells.ok());
  ASSERT_EQ(cells->size(), 2u);
  EXPECT_EQ((*cells)[0].name, "left");
  EXPECT_EQ((*cells)[1].bridge, b.bridge_server.address());

  auto unknown = orch.Submit("put the poker in the box", false, std::nullopt, Conditioning::kBehavior, 0, "middle");
  EXPECT_EQ(unknown.status().code(), StatusCode::kNotFound);
  EXPECT_NE(unknown.status().message().find("'middle' (cells: left, right)"), std::string::npos)
      << unknown.status().message();

  // Right's bridge holds its first motion: its job runs, and the cell is busy for anyone else.
  b.bridge.gate.Close();
  auto on_right = orch.Submit("put the poker in the box", false, std::nullopt, Conditioning::kBehavior, 0, "right");
  ASSERT_TRUE(on_right.ok()) << on_right.status().ToString();
  ASSERT_TRUE(b.bridge.gate.WaitForWaiting(1));
  auto busy = orch.Submit("put the poker in the box", false, std::nullopt, Conditioning::kBehavior, 0, "right");
  EXPECT_EQ(busy.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(busy.status().message().find("cell 'right' is busy with command " + *on_right), std::string::npos)
      << busy.status().message();
  // Meanwhile a job for any cell runs on the free one.
  const std::string meanwhile = *orch.Submit("put the poker in the box", false);
  StatusOr<JobRecord> left_job = orch.WaitForUpdate(meanwhile, 1 << 30, std::chrono::seconds(20));
  for (int i = 0; i < 200 && left_job.ok() && !IsTerminal(left_job->status); ++i) {
    left_job = orch.WaitForUpdate(meanwhile, left_job->version, std::chrono::milliseconds(100));
  }
  ASSERT_TRUE(left_job.ok());
  EXPECT_EQ(left_job->status, JobStatus::kSucceeded);
  EXPECT_EQ(left_job->cell, "left");
  b.bridge.gate.Open();
  std::vector<std::string> any;
  for (int i = 0; i < 4; ++i) any.push_back(*orch.Submit("put the poker in the box", false));
  std::set<std::string> used;
  for (const std::string& id : any) {
    StatusOr<JobRecord> job = orch.WaitForUpdate(id, 1 << 30, std::chrono::seconds(20));
    for (int i = 0; i < 200 && job.ok() && !IsTerminal(job->status); ++i) {
      job = orch.WaitForUpdate(id, job->version, std::chrono::milliseconds(100));
    }
    ASSERT_TRUE(job.ok() && IsTerminal(job->status));
    EXPECT_EQ(job->status, JobStatus::kSucceeded) << job->error.message;
    EXPECT_EQ(job->gateway, "gw-test");
    used.insert(job->cell);
  }
  EXPECT_EQ(used, (std::set<std::string>{"left", "right"}));
  StatusOr<JobRecord> right = orch.WaitForUpdate(*on_right, 1 << 30, std::chrono::seconds(20));
  ASSERT_TRUE(right.ok());
  EXPECT_EQ(right->cell, "right");
  EXPECT_GT(b.bridge.executes.load(), 0);
  EXPECT_GT(a.bridge.executes.load(), 0);
  const auto health = orch.ServiceHealth();
  EXPECT_TRUE(health.at("left/arm"));
  EXPECT_TRUE(health.at("right/arm"));
  orch.Stop(std::chrono::milliseconds(2000));
}

TEST(Gateway, ExpertJobSucceedsWithThreeExecutedSteps) {
  FakeStack fakes;
  Harness h(&fakes, TempDb("expert"), {.reset_variation = "put_in/poker_box"});
  std::string id = h.Submit("put the poker in the box");
  json job = h.WaitTerminal(id);
  EXPECT_EQ(job["status"], "succeeded") << job.dump();
  EXPECT_EQ(job["planner"], "embedded");
  EXPECT_EQ(job["behaviors"], json({"get poker", "pull up", "drop box"}));
  ASSERT_EQ(job["steps"].size(), 3u);
  for (const json& s : job["steps"]) {
    EXPECT_EQ(s["status"], "succeeded");
    EXPECT_EQ(s["action"]["source"], "expert");
    EXPECT_TRUE(s["timings_ms"].contains("execute"));
    EXPECT_TRUE(s["error"].is_null());
  }
  EXPECT_EQ(job["check"]["success"], true);
  EXPECT_EQ(fakes.bridge.executes.load(), 3);
  EXPECT_EQ(fakes.sim.resets.load(), 1);
  std::lock_guard<std::mutex> l(fakes.sim.mu);
  EXPECT_EQ(fakes.sim.behaviors, (std::vector<std::string>{"get poker", "pull up", "drop box"}));
}

TEST(Gateway, ExpertJobsAreRecordedAsCorrectionEpisodes) {
  FakeStack fakes;
  std::string dir = ::testing::TempDir() + "/behact_gateway_corrections_" + std::to_string(::getpid());
  std::filesystem::remove_all(dir);
  Harness h(&fakes, TempDb("corrections"), {.reset_variation = "put_in/poker_box", .corrections_dir = dir});
  std::string id = h.Submit("put the poker in the box");
  ASSERT_EQ(h.WaitTerminal(id)["status"], "succeeded");
  auto index = json::parse(std::ifstream(dir + "/index.json"), nullptr, false);
  ASSERT_TRUE(index.is_object());
  EXPECT_EQ(index["format"], "behact-demos/1");
  EXPECT_EQ(index["episodes"], json({"corr-" + id}));
  auto ep = json::parse(std::ifstream(dir + "/corr-" + id + "/episode.json"), nullptr, false);
  ASSERT_TRUE(ep.is_object());
  EXPECT_EQ(ep["command"], "put the poker in the box");
  EXPECT_EQ(ep["variation"], "put_in/poker_box");
  EXPECT_EQ(ep["success"], true);
  ASSERT_EQ(ep["keyframes"].size(), 3u);
  EXPECT_EQ(ep["keyframes"][1]["behavior"], "pull up");
  EXPECT_EQ(ep["keyframes"][0]["action"]["voxel"], json({50, 0, 0}));
  const std::string color = ep["keyframes"][0]["observation"]["frames"][0]["color"];
  EXPECT_TRUE(std::filesystem::exists(dir + "/corr-" + id + "/" + color));
}

// The annotation StopRecording carried on `topic`, parsed.
json Annotation(const v1::StopRecordingRequest& req, const std::string& topic) {
  for (const auto& a : req.annotations()) {
    if (a.topic() == topic) return json::parse(a.json(), nullptr, false);
  }
  return json();
}

TEST(Gateway, RecordDirRecordsEachJobAndClosesItBeforeTheJobEnds) {
  FakeStack fakes;
  const std::string dir = "/tmp/behact_gateway_recordings";
  Harness h(&fakes, TempDb("record"), {.reset_variation = "put_in/poker_box", .record_dir = dir});
  const std::string id = h.Submit("put the poker in the box");
  const json job = h.WaitTerminal(id);
  EXPECT_EQ(job["status"], "succeeded") << job.dump();
  EXPECT_EQ(job["recording"], dir + "/" + id + ".mcap");
  EXPECT_TRUE(job["recording_error"].is_null());
  std::lock_guard<std::mutex> l(fakes.bridge.mu);
  EXPECT_EQ(fakes.bridge.recording_paths, std::vector<std::string>{dir + "/" + id + ".mcap"});
  // Stopped once, before the job was seen ended, with the job as it ended.
  ASSERT_EQ(fakes.bridge.recording_stops.size(), 1u);
  const json recorded = Annotation(fakes.bridge.recording_stops[0], "/behact/job");
  EXPECT_EQ(recorded["id"], id);
  EXPECT_EQ(recorded["status"], "succeeded");
  ASSERT_EQ(recorded["steps"].size(), 3u);
  EXPECT_EQ(recorded["steps"][2]["status"], "succeeded");
  EXPECT_EQ(recorded["recording"], dir + "/" + id + ".mcap");
  const json plan = Annotation(fakes.bridge.recording_stops[0], "/behact/plan");
  EXPECT_EQ(plan["behaviors"], json({"get poker", "pull up", "drop box"}));
  // The store keeps the recording fields.
  auto stored = h.store->Load(id);
  ASSERT_TRUE(stored.ok());
  EXPECT_EQ(stored->recording, dir + "/" + id + ".mcap");
}

TEST(Gateway, AFailedRecordingIsShownOnTheJobWithoutFailingIt) {
  FakeStack fakes;
  Harness h(&fakes, TempDb("record_fail"), {.reset_variation = "put_in/poker_box", .record_dir = "/tmp/rec"});
  fakes.bridge.refuse_recording = true;
  json job = h.WaitTerminal(h.Submit("put the poker in the box"));
  EXPECT_EQ(job["status"], "succeeded") << job.dump();
  EXPECT_TRUE(job["recording"].is_null());
  EXPECT_NE(job["recording_error"].get<std::string>().find("bridge: StartRecording failed (failed_precondition)"),
            std::string::npos)
      << job.dump();
  fakes.bridge.refuse_recording = false;
  fakes.bridge.fail_recording_stop = true;
  job = h.WaitTerminal(h.Submit("put the poker in the box"));
  EXPECT_EQ(job["status"], "succeeded") << job.dump();
  EXPECT_FALSE(job["recording"].is_null());
  EXPECT_NE(job["recording_error"].get<std::string>().find("bridge: StopRecording failed (data_loss): disk full"),
            std::string::npos)
      << job.dump();
  // A failed job's recording is closed too, with the failure in its annotation.
  fakes.bridge.fail_recording_stop = false;
  fakes.bridge.refuse = true;
  job = h.WaitTerminal(h.Submit("put the poker in the box"));
  EXPECT_EQ(job["status"], "failed");
  EXPECT_TRUE(job["recording_error"].is_null()) << job.dump();
  std::lock_guard<std::mutex> l(fakes.bridge.mu);
  ASSERT_EQ(fakes.bridge.recording_stops.size(), 2u);
  EXPECT_EQ(Annotation(fakes.bridge.recording_stops[1], "/behact/job")["status"], "failed");
}

TEST(Gateway, ActorJobPredictsWithEachBehaviorAsInstruction) {
  FakeStack fakes;
  Harness h(&fakes, TempDb("actor"), {.source = ActionSource::kActor});
  json job = h.WaitTerminal(h.Submit("put the poker in the box"));
  EXPECT_EQ(job["status"], "succeeded") << job.dump();
  EXPECT_EQ(fakes.actor.Instructions(), (std::vector<std::string>{"get poker", "pull up", "drop box"}));
  EXPECT_EQ(job["steps"][0]["action"]["voxel"], json({10, 20, 30}));
  EXPECT_EQ(job["steps"][0]["action"]["suction_on"], true);

  // A job may ask for the expert instead (how corrections are demonstrated).
  auto r = h.client->Post("/v1/commands", R"({"text": "put the poker in the box", "action_source": "expert"})",
                          "application/json");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 202) << r->body;
  job = h.WaitTerminal(json::parse(r->body)["id"]);
  EXPECT_EQ(job["status"], "succeeded");
  EXPECT_EQ(job["action_source"], "expert");
  EXPECT_EQ(job["steps"][2]["action"]["source"], "expert");
}

TEST(Gateway, CommandConditionedJobPredictsWithTheCommandAndNeverPlans) {
  FakeStack fakes;
  Harness h(&fakes, TempDb("direct"), {.source = ActionSource::kActor});
  const std::string text = "put the poker in the box";
  auto r = h.client->Post("/v1/commands", json{{"text", text}, {"conditioning", "command"}, {"steps", 4}}.dump(),
                          "application/json");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 202) << r->body;
  const std::string id = json::parse(r->body)["id"];
  json job = h.WaitTerminal(id);
  EXPECT_EQ(job["status"], "succeeded") << job.dump();
  EXPECT_EQ(job["conditioning"], "command");
  EXPECT_EQ(job["requested_steps"], 4);
  EXPECT_EQ(job["planner"], "none");
  EXPECT_EQ(fakes.brain.plans.load(), 0) << "the brain must be bypassed";
  EXPECT_EQ(fakes.actor.Instructions(), std::vector<std::string>(4, text));
  EXPECT_EQ(fakes.bridge.executes.load(), 4);
  ASSERT_EQ(job["steps"].size(), 4u);
  for (const json& s : job["steps"]) {
    EXPECT_EQ(s["behavior"], text);
    EXPECT_EQ(s["status"], "succeeded");
    EXPECT_EQ(s["action"]["source"], "actor");
    EXPECT_TRUE(s["timings_ms"].contains("predict"));
  }
  EXPECT_EQ(job["check"]["success"], true);
  auto stored = h.store->Load(id);
  ASSERT_TRUE(stored.ok());
  EXPECT_EQ(stored->conditioning, Conditioning::kCommand);
  EXPECT_EQ(stored->requested_steps, 4);

  // The default stays behavior conditioning through the brain.
  job = h.WaitTerminal(h.Submit(text));
  EXPECT_EQ(job["conditioning"], "behavior");
  EXPECT_EQ(fakes.brain.plans.load(), 1);

  struct Case {
    json body;
    std::string needle;
  };
  std::vector<Case> cases = {
      {{{"text", text}, {"conditioning", "command"}}, "missing field 'steps'"},
      {{{"text", text}, {"conditioning", "command"}, {"steps", 0}}, "'steps' must be an integer in [1, 32]"},
      {{{"text", text}, {"conditioning", "command"}, {"steps", 33}}, "'steps' must be an integer in [1, 32]"},
      {{{"text", text}, {"conditioning", "command"}, {"steps", "3"}}, "'steps' must be an integer"},
      {{{"text", text}, {"conditioning", "command"}, {"steps", 2.5}}, "'steps' must be an integer"},
      {{{"text", text}, {"steps", 3}}, "'steps' is only allowed with"},
      {{{"text", text}, {"conditioning", "brain"}}, "'conditioning' must be"},
      {{{"text", text}, {"conditioning", "command"}, {"steps", 3}, {"action_source", "expert"}}, "needs the actor"},
  };
  for (const Case& c : cases) {
    r = h.client->Post("/v1/commands", c.body.dump(), "application/json");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 400) << c.body.dump() << " -> " << r->body;
    EXPECT_NE(r->body.find(c.needle), std::string::npos) << r->body;
  }
  auto list = h.store->List(10);
  ASSERT_TRUE(list.ok());
  EXPECT_EQ(list->size(), 2u) << "a rejected request must not write";
}

TEST(Gateway, ActorJobRunsWithoutASim) {
  FakeStack fakes;
  Harness h(&fakes, TempDb("nosim"), {.source = ActionSource::kActor, .corrections_dir = "unused", .with_sim = false});
  json job = h.WaitTerminal(h.Submit("put the poker in the box"));
  EXPECT_EQ(job["status"], "executed") << "every step ran, nothing verified it: " << job.dump();
  EXPECT_TRUE(job["check"].is_null());
  EXPECT_TRUE(job["error"].is_null()) << job.dump();
  auto r = h.client->Post("/v1/commands", R"({"text": "put the poker in the box", "action_source": "expert"})",
                          "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 400) << "the expert needs a sim";
  EXPECT_EQ(h.client->Get("/readyz")->status, 200);
}

TEST(Gateway, DryRunPlansWithoutMoving) {
  FakeStack fakes;
  Harness h(&fakes, TempDb("dry"));
  auto r =
      h.client->Post("/v1/commands", R"({"text": "put the poker in the box", "dry_run": true})", "application/json");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 202);
  json job = h.WaitTerminal(json::parse(r->body)["id"]);
  EXPECT_EQ(job["status"], "succeeded");
  EXPECT_EQ(job["steps"][0]["status"], "skipped");
  EXPECT_EQ(fakes.bridge.executes.load(), 0);
}

TEST(Gateway, InfeasibleCommandFailsJobAndAnswers422OnPlan) {
  FakeStack fakes;
  Harness h(&fakes, TempDb("infeasible"));
  json job = h.WaitTerminal(h.Submit("cover the poker"));
  EXPECT_EQ(job["status"], "failed");
  EXPECT_EQ(job["error"]["code"], "infeasible");
  const std::string message = "infeasible: the library has no behavior to cover an object";
  EXPECT_EQ(job["error"]["message"], message);
  EXPECT_TRUE(job["steps"].empty());
  // The brain's "did you mean" candidates stay with the job, for the web page to offer.
  EXPECT_EQ(job["plan"]["candidates"], json({"uncover the poker"})) << job.dump();
  EXPECT_EQ(h.WaitTerminal(h.Submit("put the poker in the box"))["plan"]["confidence"], 0.9);

  auto r = h.client->Post("/v1/plan", R"({"text": "cover the poker"})", "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 422);
  EXPECT_EQ(json::parse(r->body)["error"]["code"], "infeasible");
  EXPECT_EQ(json::parse(r->body)["error"]["message"], message);
  EXPECT_EQ(json::parse(r->body)["error"]["candidates"], json({"uncover the poker"}));

  r = h.client->Post("/v1/plan", R"({"text": "put the poker in the box"})", "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  json plan = json::parse(r->body);
  EXPECT_EQ(plan["behaviors"].size(), 3u);
  EXPECT_EQ(plan["context"][0]["id"], "example/put_in_poker_box");
  EXPECT_EQ(plan["confidence"], 0.9);
}

TEST(Gateway, FailedStepEndsJobNamingTheService) {
  FakeStack fakes;
  Harness h(&fakes, TempDb("fail"), {.source = ActionSource::kActor});
  fakes.actor.fail = true;
  json job = h.WaitTerminal(h.Submit("put the poker in the box"));
  EXPECT_EQ(job["status"], "failed");
  EXPECT_EQ(job["steps"][0]["status"], "failed");
  EXPECT_EQ(job["steps"][1]["status"], "skipped") << "no step of a terminal job stays pending";
  EXPECT_EQ(job["steps"][2]["status"], "skipped");
  EXPECT_EQ(job["error"]["message"].get<std::string>().rfind("actor: Predict", 0), 0u) << job.dump();

  fakes.actor.fail = false;
  fakes.bridge.refuse = true;
  job = h.WaitTerminal(h.Submit("put the poker in the box"));
  EXPECT_EQ(job["status"], "failed");
  EXPECT_NE(job["error"]["message"].get<std::string>().find("bridge: Execute"), std::string::npos);
  EXPECT_NE(job["error"]["message"].get<std::string>().find("outside the workspace"), std::string::npos);
}

TEST(Gateway, KilledServiceFailsTheJobAndTheGatewayKeepsServing) {
  FakeStack fakes;
  Harness h(&fakes, TempDb("killed"), {.source = ActionSource::kActor});
  fakes.actor.gate.Close();
  std::string id = h.Submit("put the poker in the box");
  ASSERT_TRUE(fakes.actor.gate.WaitForWaiting(1));
  fakes.actor_server.Shutdown();  // killed mid-call
  json job = h.WaitTerminal(id);
  EXPECT_EQ(job["status"], "failed");
  EXPECT_EQ(job["error"]["message"].get<std::string>().rfind("actor:", 0), 0u) << job.dump();
  // The next job fails fast naming the actor, and health endpoints still answer.
  job = h.WaitTerminal(h.Submit("put the poker in the box"));
  EXPECT_EQ(job["status"], "failed");
  EXPECT_NE(job["error"]["message"].get<std::string>().find("actor: Predict failed (unavailable"), std::string::npos)
      << job.dump();
  auto r = h.client->Get("/healthz");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  r = h.client->Get("/readyz");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 503);
  EXPECT_EQ(json::parse(r->body)["services"]["actor"], "not_serving");
}

TEST(Gateway, BridgeFailureNamesTheSimWhenItIsGone) {
  FakeStack fakes;
  Harness h(&fakes, TempDb("simgone"), {.source = ActionSource::kActor});
  fakes.bridge.gate.Close();
  std::string id = h.Submit("put the poker in the box");
  ASSERT_TRUE(fakes.bridge.gate.WaitForWaiting(1));
  fakes.sim_server.Shutdown();
  fakes.bridge_server.Shutdown();
  json job = h.WaitTerminal(id);
  EXPECT_EQ(job["status"], "failed");
  std::string msg = job["error"]["message"];
  EXPECT_EQ(msg.rfind("sim: not answering", 0), 0u) << msg;
  EXPECT_NE(msg.find("bridge: Execute"), std::string::npos) << msg;
}

TEST(Gateway, JobsQueueBehindTheRunningOneAndAFullQueueAnswers503) {
  FakeStack fakes;
  Harness h(&fakes, TempDb("queue"), {.queue_capacity = 2});
  fakes.bridge.gate.Close();
  std::string first = h.Submit("put the poker in the box");
  ASSERT_TRUE(fakes.bridge.gate.WaitForWaiting(1));
  std::string second = h.Submit("put the poker in the box");
  std::string third = h.Submit("put the poker in the box");
  EXPECT_EQ(h.GetJob(second)["status"], "queued");
  auto r = h.client->Post("/v1/commands", R"({"text": "put the poker in the box"})", "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 503);
  EXPECT_EQ(r->get_header_value("Retry-After"), "5");
  EXPECT_EQ(json::parse(r->body)["error"]["code"], "resource_exhausted");
  fakes.bridge.gate.Open();
  for (const std::string& id : {first, second, third}) EXPECT_EQ(h.WaitTerminal(id)["status"], "succeeded");
  EXPECT_EQ(fakes.bridge.executes.load(), 9);
}

TEST(Gateway, CancelStopsRunningAndQueuedJobs) {
  FakeStack fakes;
  Harness h(&fakes, TempDb("cancel"));
  fakes.bridge.gate.Close();
  std::string running = h.Submit("put the poker in the box");
  ASSERT_TRUE(fakes.bridge.gate.WaitForWaiting(1));
  std::string queued = h.Submit("put the poker in the box");

  auto r = h.client->Post(("/v1/commands/" + queued + "/cancel").c_str(), "", "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 202);
  EXPECT_EQ(h.GetJob(queued)["status"], "cancelled");

  r = h.client->Post(("/v1/commands/" + running + "/cancel").c_str(), "", "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 202);
  json job = h.WaitTerminal(running);
  EXPECT_EQ(job["status"], "cancelled");
  EXPECT_EQ(job["steps"][0]["status"], "cancelled");
  EXPECT_GE(fakes.bridge.stops.load(), 1);

  r = h.client->Post(("/v1/commands/" + running + "/cancel").c_str(), "", "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 409);
  r = h.client->Post("/v1/commands/cmd_nope/cancel", "", "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 404);
}

TEST(Gateway, RecordsSurviveARestartAndInFlightJobsAreMarkedFailed) {
  FakeStack fakes;
  std::string db = TempDb("restart");
  std::string done, inflight;
  {
    Harness h(&fakes, db);
    done = h.Submit("put the poker in the box");
    EXPECT_EQ(h.WaitTerminal(done)["status"], "succeeded");
  }
  {
    // A job the previous process left executing when it crashed.
    auto store = OpenJobStore(db);
    ASSERT_TRUE(store.ok());
    JobRecord j;
    j.id = inflight = "cmd_crashed";
    j.text = "put the poker in the box";
    j.status = JobStatus::kExecuting;
    j.behaviors = {"get poker"};
    j.steps.push_back({});
    j.steps[0].behavior = "get poker";
    j.steps[0].status = StepStatus::kRunning;
    ASSERT_TRUE((*store)->Save(j).ok());
  }
  Harness h(&fakes, db);
  json job = h.GetJob(done);
  EXPECT_EQ(job["status"], "succeeded");
  EXPECT_EQ(job["steps"].size(), 3u);
  job = h.GetJob(inflight);
  EXPECT_EQ(job["status"], "failed");
  EXPECT_EQ(job["error"]["message"], "gateway restarted");
  EXPECT_EQ(job["steps"][0]["status"], "failed");
  auto r = h.client->Get("/v1/commands?limit=5");
  ASSERT_TRUE(r);
  EXPECT_EQ(json::parse(r->body)["commands"].size(), 2u);
}

TEST(Gateway, TokenIsRequiredOnApiCallsButNotOnHealth) {
  FakeStack fakes;
  Harness h(&fakes, TempDb("auth"), {.token = "s3cret"});
  EXPECT_EQ(h.client->Get("/v1/behaviors")->status, 200);
  httplib::Client anon("127.0.0.1", h.port);
  auto r = anon.Get("/v1/behaviors");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 401);
  EXPECT_EQ(json::parse(r->body)["error"]["code"], "unauthenticated");
  anon.set_bearer_token_auth("wrong");
  r = anon.Post("/v1/commands", R"({"text": "put the poker in the box"})", "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 401);
  EXPECT_EQ(json::parse(r->body)["error"]["message"], "wrong bearer token");
  EXPECT_EQ(r->get_header_value("WWW-Authenticate"), "Bearer");
  EXPECT_EQ(fakes.brain.plans.load(), 0);
  EXPECT_EQ(anon.Get("/healthz")->status, 200);
  EXPECT_EQ(anon.Get("/metrics")->status, 200);
  auto list = h.store->List(10);
  ASSERT_TRUE(list.ok());
  EXPECT_TRUE(list->empty()) << "a rejected request must not write";
}

TEST(Gateway, BrowserAttacksAreRefusedBeforeAnyHandlerAndCreateNoJob) {
  FakeStack fakes;
  Harness h(&fakes, TempDb("browser"));
  const std::string body = R"({"text": "put the poker in the box"})";
  // A page on another site posting a CORS "simple" request (text/plain needs no preflight).
  httplib::Headers foreign = {{"Origin", "https://evil.example.com"}};
  auto r = h.client->Post("/v1/commands", foreign, body, "text/plain");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 403) << r->body;
  EXPECT_EQ(json::parse(r->body)["error"]["code"], "cross_origin_refused");
  EXPECT_TRUE(r->get_header_value("Access-Control-Allow-Origin").empty());
  // The same with a JSON body, and a foreign origin reading the job list.
  r = h.client->Post("/v1/commands", foreign, body, "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 403);
  r = h.client->Get("/v1/commands", foreign);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 403);
  // A body that is not JSON, even without an Origin (an HTML form, a careless script).
  r = h.client->Post("/v1/commands", body, "text/plain");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 415);
  EXPECT_EQ(json::parse(r->body)["error"]["code"], "unsupported_media_type");
  r = h.client->Post("/v1/commands", "text=put+the+poker", "application/x-www-form-urlencoded");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 415);
  // DNS rebinding: the browser sends the attacker's name as Host.
  r = h.client->Post("/v1/commands", {{"Host", "evil.example.com:" + std::to_string(h.port)}}, body,
                     "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 421) << r->body;
  EXPECT_EQ(json::parse(r->body)["error"]["code"], "misdirected_request");
  r = h.client->Get("/", {{"Host", "evil.example.com"}});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 421) << "the web page is not served to a foreign name either";
  EXPECT_EQ(fakes.brain.plans.load(), 0);
  auto list = h.store->List(10);
  ASSERT_TRUE(list.ok());
  EXPECT_TRUE(list->empty()) << "a refused request must not create a job";

  // The page's own origin, and localhost (a loopback name), still work.
  r = h.client->Post("/v1/commands", {{"Origin", "http://127.0.0.1:" + std::to_string(h.port)}}, body,
                     "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 202) << r->body;
  EXPECT_EQ(h.client->Get("/v1/behaviors", {{"Host", "localhost:" + std::to_string(h.port)}})->status, 200);
}

TEST(Gateway, ReadyzIsNotReadyWhileTheSimOrTheArmIsDown) {
  FakeStack fakes;
  Harness h(&fakes, TempDb("ready"), {.source = ActionSource::kActor});
  auto r = h.client->Get("/readyz");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200) << r->body;
  EXPECT_EQ(json::parse(r->body)["services"]["arm"], "serving");
  // The arm behind a healthy bridge stops publishing.
  fakes.bridge.arm_down = true;
  r = h.client->Get("/readyz");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 503) << r->body;
  EXPECT_EQ(json::parse(r->body)["services"]["bridge"], "serving");
  EXPECT_EQ(json::parse(r->body)["services"]["arm"], "not_serving");
  fakes.bridge.arm_down = false;
  EXPECT_EQ(h.client->Get("/readyz")->status, 200);
  // The sim that checks every job is gone.
  fakes.sim_server.Shutdown();
  r = h.client->Get("/readyz");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 503) << r->body;
  EXPECT_EQ(json::parse(r->body)["ready"], false);
  EXPECT_EQ(json::parse(r->body)["services"]["sim"], "not_serving");
  EXPECT_EQ(r->get_header_value("Retry-After"), "1");
}

TEST(Gateway, AJobWhoseCheckFailsIsNotSucceeded) {
  FakeStack fakes;
  Harness h(&fakes, TempDb("check"));
  fakes.sim.check_success = false;
  json job = h.WaitTerminal(h.Submit("put the poker in the box"));
  EXPECT_EQ(job["status"], "failed") << job.dump();
  EXPECT_EQ(job["error"]["code"], "verification_failed");
  EXPECT_EQ(job["error"]["message"], "sim: the task is not done: the poker is not inside the box");
  EXPECT_EQ(job["check"]["success"], false);
  for (const json& s : job["steps"]) EXPECT_EQ(s["status"], "succeeded") << "every step executed";
  fakes.sim.check_success = true;
  EXPECT_EQ(h.WaitTerminal(h.Submit("put the poker in the box"))["status"], "succeeded");
}

TEST(Gateway, BadInputGetsClear4xxAndWritesNothing) {
  FakeStack fakes;
  Harness h(&fakes, TempDb("badinput"));
  struct Case {
    std::string body;
    int status;
    std::string needle;
  };
  std::vector<Case> cases = {
      {"{not json", 400, "malformed JSON"},
      {"[1,2]", 400, "JSON object"},
      {"{}", 400, "missing required field 'text'"},
      {R"({"text": 42})", 400, "'text' must be a string"},
      {R"({"text": ""})", 400, "must not be empty"},
      {R"({"text": "go", "dry_run": "yes"})", 400, "'dry_run' must be a boolean"},
      {"{\"text\": \"\xff\xfe\"}", 400, "malformed JSON"},
      {R"({"text": "go", "action_source": "robot"})", 400, "'action_source' must be"},
      {R"({"text": ")" + std::string(70 * 1024, 'a') + R"("})", 413, "over the limit"},
  };
  for (const Case& c : cases) {
    auto r = h.client->Post("/v1/commands", c.body, "application/json");
    ASSERT_TRUE(r) << c.body.substr(0, 40);
    EXPECT_EQ(r->status, c.status) << c.body.substr(0, 40) << " -> " << r->body;
    json err = json::parse(r->body, nullptr, false);
    ASSERT_TRUE(err.is_object()) << r->body;
    EXPECT_NE(err["error"]["message"].get<std::string>().find(c.needle), std::string::npos) << r->body;
  }
  auto r = h.client->Get("/v1/commands/cmd_unknown");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 404);
  EXPECT_EQ(json::parse(r->body)["error"]["code"], "not_found");
  r = h.client->Get("/v1/no/such/route");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 404);
  EXPECT_TRUE(json::parse(r->body, nullptr, false).contains("error"));
  auto list = h.store->List(10);
  ASSERT_TRUE(list.ok());
  EXPECT_TRUE(list->empty());
}

// Teaching over REST: a behavior added with POST /v1/behaviors is in the library and the
// knowledge base, a second one of that name is refused naming `name`, and it can be removed
// once.
TEST(Knowledge, ABehaviorIsAddedListedRefusedTwiceAndRemovedOnce) {
  FakeStack fakes;
  Harness h(&fakes, TempDb("knowledge"), {.token = "s3cret"});
  const json behavior = {{"name", "get pink block"},
                         {"description", "Lowers the suction cup onto the pink toy block and switches suction on."},
                         {"restrictions", "The block must be free on top."}};
  auto r = h.client->Post("/v1/behaviors", behavior.dump(), "application/json");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 201) << r->body;
  const std::string id = json::parse(r->body)["id"];
  EXPECT_EQ(json::parse(r->body)["name"], "get pink block");
  EXPECT_EQ(r->get_header_value("Location"), "/v1/knowledge/" + id);
  {
    // What the brain received: its behavior document (name in `command`, effect then restrictions).
    std::lock_guard<std::mutex> l(fakes.brain.mu);
    const v1::Document& d = fakes.brain.documents.back();
    EXPECT_EQ(d.kind(), "behavior");
    EXPECT_EQ(d.command(), "get pink block");
    EXPECT_EQ(d.text(),
              "Lowers the suction cup onto the pink toy block and switches suction on. Restrictions: The block must "
              "be free on top.");
  }

  r = h.client->Get("/v1/behaviors");
  ASSERT_TRUE(r);
  const json library = json::parse(r->body)["behaviors"];
  ASSERT_EQ(library.size(), 4u) << r->body;
  EXPECT_EQ(library.back()["name"], "get pink block");
  EXPECT_EQ(library.back()["restrictions"], "The block must be free on top.");

  r = h.client->Get("/v1/knowledge?kind=behavior");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200) << r->body;
  const json docs = json::parse(r->body)["documents"];
  ASSERT_EQ(docs.size(), 4u);
  EXPECT_EQ(docs.back()["id"], id);
  EXPECT_EQ(docs.back()["name"], "get pink block");
  EXPECT_EQ(docs.back()["effect"], "Lowers the suction cup onto the pink toy block and switches suction on.");
  r = h.client->Get(("/v1/knowledge/" + id).c_str());
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200) << r->body;
  EXPECT_EQ(json::parse(r->body)["command"], "get pink block");

  // The same name again: 400 (not 409) naming the field and the behavior the library has.
  r = h.client->Post("/v1/behaviors", behavior.dump(), "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 400) << r->body;
  json err = json::parse(r->body)["error"];
  EXPECT_EQ(err["code"], "already_exists");
  EXPECT_EQ(err["field"], "name");
  EXPECT_NE(err["message"].get<std::string>().find("'get pink block'"), std::string::npos) << err;
  // Through the general route the name is the document's `command`.
  r = h.client->Post("/v1/knowledge",
                     json{{"kind", "behavior"}, {"command", "get pink block"}, {"text", "again"}}.dump(),
                     "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 400);
  EXPECT_EQ(json::parse(r->body)["error"]["field"], "command");

  r = h.client->Post("/v1/behaviors", json{{"name", "get blue block"}, {"description", " "}}.dump(),
                     "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 400);
  EXPECT_EQ(json::parse(r->body)["error"]["field"], "description") << r->body;

  // Other kinds, through POST /v1/knowledge.
  r = h.client->Post("/v1/knowledge",
                     json{{"kind", "example"}, {"command", "pick up the pink block"},
                          {"behaviors", {"get pink block", "pull up"}}}.dump(),
                     "application/json");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 201) << r->body;
  const std::string example_id = json::parse(r->body)["id"];
  r = h.client->Get("/v1/knowledge?kind=example");
  ASSERT_TRUE(r);
  ASSERT_EQ(json::parse(r->body)["documents"].size(), 1u);
  EXPECT_EQ(json::parse(r->body)["documents"][0]["behaviors"], json({"get pink block", "pull up"}));
  r = h.client->Get("/v1/knowledge?kind=recipe");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 400);
  EXPECT_EQ(json::parse(r->body)["error"]["field"], "kind");

  // Ids hold slashes; the route takes them as they are and percent-encoded.
  r = h.client->Delete(("/v1/knowledge/" + id).c_str());
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 204) << r->body;
  r = h.client->Delete(("/v1/knowledge/" + id).c_str());
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 404) << r->body;
  EXPECT_EQ(json::parse(r->body)["error"]["code"], "not_found");
  std::string encoded = example_id;
  encoded.replace(encoded.find('/'), 1, "%2F");
  r = h.client->Delete(("/v1/knowledge/" + encoded).c_str());
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 204) << r->body;
  r = h.client->Get(("/v1/knowledge/" + id).c_str());
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 404);
  r = h.client->Get("/v1/behaviors");
  ASSERT_TRUE(r);
  EXPECT_EQ(json::parse(r->body)["behaviors"].size(), 3u);

  // The routes need the token like every /v1 route.
  httplib::Client anon("127.0.0.1", h.port);
  r = anon.Post("/v1/behaviors", behavior.dump(), "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 401);
  r = anon.Delete(("/v1/knowledge/" + fakes.brain.DefaultDocuments()[0].id()).c_str());
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 401);
  r = anon.Get("/v1/knowledge");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 401);
  std::lock_guard<std::mutex> l(fakes.brain.mu);
  EXPECT_EQ(fakes.brain.documents.size(), 3u) << "a refused request must not reach the brain";
}

// The brain's failures on the knowledge routes: 503 naming the brain when it is gone.
TEST(Knowledge, AGoneBrainIs503NamingIt) {
  FakeStack fakes;
  Harness h(&fakes, TempDb("knowledge_gone"));
  fakes.brain_server.Shutdown();
  for (const auto& [method, path, body] : std::vector<std::tuple<std::string, std::string, std::string>>{
           {"POST", "/v1/behaviors", R"({"name": "get pink block", "description": "Picks up the pink block."})"},
           {"POST", "/v1/knowledge", R"({"kind": "scene", "text": "The table is white."})"},
           {"GET", "/v1/knowledge", ""},
           {"DELETE", "/v1/knowledge/behavior/0/get_poker", ""}}) {
    httplib::Result r = method == "POST"  ? h.client->Post(path.c_str(), body, "application/json")
                        : method == "GET" ? h.client->Get(path.c_str())
                                          : h.client->Delete(path.c_str());
    ASSERT_TRUE(r) << method << " " << path;
    EXPECT_EQ(r->status, 503) << method << " " << path << " -> " << r->body;
    const json err = json::parse(r->body)["error"];
    EXPECT_EQ(err["code"], "unavailable");
    EXPECT_EQ(err["message"].get<std::string>().rfind("brain: ", 0), 0u) << err;
  }
}

// The bodies' rules, one refusal each, naming the field.
TEST(Knowledge, BodiesAreValidatedNamingTheField) {
  struct Case {
    std::string body;
    std::string field;
    std::string needle;
  };
  const std::string long_name(kMaxKnowledgeNameBytes + 1, 'a');
  const std::vector<Case> behaviors = {
      {"{not json", "", "malformed JSON"},
      {"[]", "", "JSON object"},
      {R"({"description": "x"})", "name", "missing required field 'name'"},
      {R"({"name": "", "description": "x"})", "name", "must not be empty"},
      {R"({"name": 7, "description": "x"})", "name", "must be a string"},
      {R"({"name": ")" + long_name + R"(", "description": "x"})", "name", "at most 200"},
      {R"({"name": "a\nb", "description": "x"})", "name", "control characters"},
      {R"({"name": "get cup"})", "description", "missing required field 'description'"},
      {R"({"name": "get cup", "description": ""})", "description", "must not be empty"},
      {R"({"name": "get cup", "description": ["x"]})", "description", "must be a string"},
      {R"({"name": "get cup", "description": "x Restrictions: y"})", "description", "'restrictions'"},
      {R"({"name": "get cup", "description": "x", "restrictions": false})", "restrictions", "must be a string"},
      {R"({"name": "get cup", "description": "x", "effect": "y"})", "effect", "unknown field 'effect'"},
  };
  for (const Case& c : behaviors) {
    auto p = ParseBehaviorRequest(c.body);
    ASSERT_FALSE(p.ok()) << c.body.substr(0, 60);
    EXPECT_EQ(p.error.field, c.field) << c.body.substr(0, 60);
    EXPECT_NE(p.error.message.find(c.needle), std::string::npos) << c.body.substr(0, 60) << " -> " << p.error.message;
  }
  auto ok = ParseBehaviorRequest(R"({"name": "get cup", "description": "Picks the cup.", "restrictions": ""})");
  ASSERT_TRUE(ok.ok()) << ok.error.message;
  EXPECT_EQ(ok.value->kind, "behavior");
  EXPECT_EQ(ok.value->command, "get cup");
  EXPECT_EQ(ok.value->text, "Picks the cup.");

  const std::vector<Case> documents = {
      {R"({"text": "x"})", "kind", "missing required field 'kind'"},
      {R"({"kind": "recipe", "text": "x"})", "kind", "unknown kind 'recipe'"},
      {R"({"kind": 3, "text": "x"})", "kind", "must be a string"},
      {R"({"kind": "scene"})", "text", "must not be empty"},
      {R"({"kind": "scene", "text": ""})", "text", "must not be empty"},
      {R"({"kind": "scene", "text": "x", "behaviors": ["pull up"]})", "behaviors", "no 'behaviors'"},
      {R"({"kind": "behavior", "text": "x"})", "command", "missing required field 'command'"},
      {R"({"kind": "behavior", "text": "x", "command": ")" + long_name + R"("})", "command", "at most 200"},
      {R"({"kind": "object", "command": "cup"})", "text", "must not be empty"},
      {R"({"kind": "example", "command": "grab the cup"})", "behaviors", "1 to 10 behaviors, got 0"},
      {R"({"kind": "example", "command": "grab the cup", "behaviors": "get cup"})", "behaviors", "array of strings"},
      {R"({"kind": "example", "command": "grab the cup", "behaviors": [1]})", "behaviors", "array of strings"},
      {R"({"kind": "example", "command": "", "behaviors": ["pull up"]})", "command", "must not be empty"},
      {R"({"kind": "scene", "text": "x", "id": ""})", "id", "1 to 200 bytes"},
      {R"({"kind": "scene", "text": "x", "name": "y"})", "name", "unknown field 'name'"},
  };
  for (const Case& c : documents) {
    auto p = ParseKnowledgeDocument(c.body);
    ASSERT_FALSE(p.ok()) << c.body.substr(0, 60);
    EXPECT_EQ(p.error.field, c.field) << c.body.substr(0, 60);
    EXPECT_NE(p.error.message.find(c.needle), std::string::npos) << c.body.substr(0, 60) << " -> " << p.error.message;
  }
  auto example = ParseKnowledgeDocument(
      R"({"kind": "example", "command": "grab the cup", "behaviors": ["get cup", "pull up"], "id": "example/cup"})");
  ASSERT_TRUE(example.ok()) << example.error.message;
  EXPECT_EQ(example.value->id, "example/cup");
  EXPECT_EQ(example.value->behaviors, (std::vector<std::string>{"get cup", "pull up"}));
  EXPECT_TRUE(ParseKnowledgeDocument(R"({"kind": "object", "command": "cup", "text": "A mug.", "behaviors": ["mug"]})")
                  .ok());
}

TEST(Gateway, EventsStreamEveryStateChangeUntilTheEnd) {
  FakeStack fakes;
  Harness h(&fakes, TempDb("sse"));
  fakes.bridge.gate.Close();
  std::string id = h.Submit("put the poker in the box");
  std::string stream;
  std::thread reader([&] {
    httplib::Client c("127.0.0.1", h.port);
    c.set_read_timeout(10, 0);
    c.Get(("/v1/commands/" + id + "/events").c_str(), [&](const char* data, size_t n) {
      stream.append(data, n);
      return true;
    });
  });
  ASSERT_TRUE(fakes.bridge.gate.WaitForWaiting(1));
  fakes.bridge.gate.Open();
  reader.join();
  std::vector<json> events;
  size_t pos = 0;
  while ((pos = stream.find("event: job\ndata: ", pos)) != std::string::npos) {
    pos += std::strlen("event: job\ndata: ");
    size_t end = stream.find("\n\n", pos);
    events.push_back(json::parse(stream.substr(pos, end - pos)));
  }
  ASSERT_GE(events.size(), 2u) << stream;
  EXPECT_EQ(events.back()["status"], "succeeded");
  bool saw_executing = false;
  for (const json& e : events) saw_executing |= e["status"] == "executing";
  EXPECT_TRUE(saw_executing) << stream;
  EXPECT_NE(stream.find("event: end"), std::string::npos);
  auto r = h.client->Get("/v1/commands/cmd_nope/events");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 404);
}

TEST(Gateway, ServesCameraBehaviorsAndMetrics) {
  FakeStack fakes;
  Harness h(&fakes, TempDb("misc"));
  auto r = h.client->Get("/v1/camera/latest.png");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200) << r->body;
  EXPECT_EQ(r->get_header_value("Content-Type"), "image/png");
  EXPECT_EQ(r->body.substr(1, 3), "PNG");
  r = h.client->Get("/v1/behaviors");
  ASSERT_TRUE(r);
  EXPECT_EQ(json::parse(r->body)["behaviors"][0]["name"], "get poker");
  h.WaitTerminal(h.Submit("put the poker in the box"));
  r = h.client->Get("/metrics");
  ASSERT_TRUE(r);
  EXPECT_NE(r->body.find("behact_gateway_jobs_total{status=\"succeeded\"} 1"), std::string::npos) << r->body;
  EXPECT_NE(r->body.find("behact_gateway_step_seconds_count 3"), std::string::npos);
  EXPECT_NE(r->body.find("# TYPE behact_gateway_http_requests_total counter"), std::string::npos);
  // The bridge's refused DDS samples, mirrored from its GetStats.
  EXPECT_NE(r->body.find("behact_bridge_samples_dropped_total{topic=\"rt/camera/front/color/image_raw\","
                         "reason=\"unsupported_encoding\"} 3"),
            std::string::npos)
      << r->body;
  r = h.client->Get("/readyz");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200) << r->body;
}

TEST(Gateway, ServerLimitsGuardTheApi) {
  FakeStack fakes;
  Harness h(&fakes, TempDb("limits"));
  const std::string host = "Host: 127.0.0.1\r\n";
  // A wrong method on a real route: 405 with the methods it has.
  testing::Reply r = testing::Exchange(h.port, "DELETE /v1/commands HTTP/1.1\r\n" + host + "\r\n", 40);
  EXPECT_EQ(r.status, 405);
  EXPECT_NE(r.head.find("Allow: POST, GET, HEAD, OPTIONS"), std::string::npos) << r.head;
  // 101 headers: 431 before the request policy or a handler sees them.
  std::string many = "GET /v1/commands HTTP/1.1\r\n" + host;
  for (int i = 0; i < 101; ++i) many += "X-H" + std::to_string(i) + ": v\r\n";
  r = testing::Exchange(h.port, many + "\r\n", 41);
  EXPECT_EQ(r.status, 431);
  EXPECT_NE(r.body.find("request_header_fields_too_large"), std::string::npos);
  // A burst of 300 pipelined requests from one address: the burst allowance (100) answers,
  // then 429 with Retry-After; /healthz stays exempt.
  const int fd = testing::Connect(h.port, 42);
  ASSERT_GE(fd, 0);
  std::string burst;
  for (int i = 0; i < 300; ++i) burst += "GET /v1/commands?limit=1 HTTP/1.1\r\n" + host + "\r\n";
  ASSERT_TRUE(testing::SendAll(fd, burst));
  auto replies = testing::ParseReplies(testing::ReadUntil(
      fd, [](const std::string& b) { return testing::CountReplies(b) >= 300; }, std::chrono::milliseconds(20000)));
  ::close(fd);
  ASSERT_EQ(replies.size(), 300u);
  int limited = 0;
  for (size_t i = 0; i < replies.size(); ++i) {
    if (i < 100) {
      EXPECT_EQ(replies[i].status, 200) << i;
    }
    if (replies[i].status != 429) continue;
    ++limited;
    EXPECT_NE(replies[i].head.find("Retry-After: "), std::string::npos);
    EXPECT_NE(replies[i].body.find(R"("code":"rate_limited")"), std::string::npos);
  }
  EXPECT_GE(limited, 1);
  EXPECT_EQ(testing::Exchange(h.port, "GET /healthz HTTP/1.1\r\n" + host + "\r\n", 42).status, 200);
  r = testing::Exchange(h.port, "GET /metrics HTTP/1.1\r\n" + host + "\r\n", 43);
  EXPECT_NE(r.body.find("behact_http_refused_requests_total{reason=\"rate_limited\"} " + std::to_string(limited)),
            std::string::npos)
      << r.body;
  EXPECT_NE(r.body.find("behact_http_refused_requests_total{reason=\"header_limit\"} 1"), std::string::npos);
}


// The supervised jobs' cell: 40^3 voxels over a box the fake camera (at the base origin, looking
// along +z, 8x6 pixels, depth 0.5 m but pixel (0, 0)) sees; the fake actor's voxel (10, 20, 30)
// lies inside it.
CellConfig SupervisedCell() {
  CellConfig cell;
  cell.bounds.min_m = Eigen::Vector3d(-0.4, -0.3, 0.3);
  cell.bounds.max_m = Eigen::Vector3d(0.4, 0.3, 0.7);
  cell.grid_dims = Eigen::Vector3i::Constant(40);
  return cell;
}

HarnessOptions Supervised(const std::string& corrections_dir = "", int timeout_ms = 600000) {
  HarnessOptions o;
  o.source = ActionSource::kActor;
  o.cell_config = std::make_shared<const CellConfig>(SupervisedCell());
  o.corrections_dir = corrections_dir;
  o.supervision_timeout_ms = timeout_ms;
  return o;
}

std::string SubmitSupervised(Harness& h) {
  auto r = h.client->Post("/v1/commands", json{{"text", "put the poker in the box"}, {"supervised", true}}.dump(),
                          "application/json");
  EXPECT_TRUE(r);
  if (!r) return "";
  EXPECT_EQ(r->status, 202) << r->body;
  return json::parse(r->body).value("id", "");
}

// Waits (bounded) until job `id` awaits the operator on step `step`; returns the job.
json WaitPending(Harness& h, const std::string& id, int step) {
  for (int i = 0; i < 2000; ++i) {
    json job = h.GetJob(id);
    if (job["status"] == "awaiting_operator" && job["pending"].is_object() && job["pending"]["step"] == step) {
      return job;
    }
    if (job["status"] != "queued" && job["status"] != "planning" && job["status"] != "executing" &&
        job["status"] != "awaiting_operator") {
      ADD_FAILURE() << "job ended: " << job.dump();
      return job;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  ADD_FAILURE() << "job " << id << " never awaited step " << step;
  return h.GetJob(id);
}

httplib::Result Decide(Harness& h, const std::string& id, int step, const json& body) {
  return h.client->Post(("/v1/commands/" + id + "/steps/" + std::to_string(step) + "/decision").c_str(), body.dump(),
                        "application/json");
}

json ExecutedVoxel(FakeStack& fakes, size_t n) {
  std::lock_guard<std::mutex> l(fakes.bridge.mu);
  if (n >= fakes.bridge.executed.size()) return json();
  const auto& v = fakes.bridge.executed[n].action().voxel();
  return json{v.x(), v.y(), v.z()};
}

// A supervised job stops before each motion with the actor's proposal; accept, a voxel and a
// pixel substitute each run, the executed action being the decided one; refusals keep it waiting.
TEST(Supervised, WaitsWithTheProposalAndRunsEachDecision) {
  FakeStack fakes;
  std::string dir = ::testing::TempDir() + "/behact_supervised_corr_" + std::to_string(::getpid());
  std::filesystem::remove_all(dir);
  Harness h(&fakes, TempDb("supervised"), Supervised(dir));
  const std::string id = SubmitSupervised(h);
  json job = WaitPending(h, id, 1);
  EXPECT_EQ(job["supervised"], true);
  EXPECT_EQ(fakes.bridge.executes.load(), 0) << "nothing moves before the operator decides";
  const json& p = job["pending"];
  EXPECT_EQ(p["behavior"], "get poker");
  EXPECT_EQ(p["proposed"]["voxel"], json({10, 20, 30}));
  EXPECT_EQ(p["proposed"]["suction_on"], true);
  EXPECT_NEAR(p["proposed"]["confidence"]["translation"].get<double>(), 0.9, 1e-6);
  const VoxelGrid grid = SupervisedCell().grid();
  const Eigen::Vector3d centre = *grid.IndexToCenter(Eigen::Vector3i(10, 20, 30));
  EXPECT_NEAR(p["proposed"]["tool_position_m"][2].get<double>(), centre.z(), 1e-9);
  EXPECT_EQ(p["proposed"]["pixel"], json({std::lround(10 * centre.x() / centre.z() + 4),
                                          std::lround(10 * centre.y() / centre.z() + 3)}));
  EXPECT_GT(p["deadline_ms"].get<int64_t>(), p["since_ms"].get<int64_t>());
  auto png = h.client->Get(("/v1/commands/" + id + "/steps/1/observation.png").c_str());
  ASSERT_TRUE(png);
  EXPECT_EQ(png->status, 200);
  EXPECT_EQ(png->body.substr(1, 3), "PNG");

  // Wrong step, unknown job, bad bodies.
  auto r = Decide(h, id, 2, {{"accept", true}});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 404) << r->body;
  r = Decide(h, "cmd_unknown", 1, {{"accept", true}});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 404);
  r = Decide(h, id, 1, {{"substitute", {{"voxel", {1, 2}}}}});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 400);
  EXPECT_NE(r->body.find("substitute.voxel"), std::string::npos) << r->body;
  // Out of the workspace, and a pixel without depth: refused with the reason, still waiting.
  r = Decide(h, id, 1, {{"substitute", {{"position_m", {2.0, 2.0, 2.0}}}}});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 422) << r->body;
  EXPECT_NE(r->body.find("outside the workspace bounds"), std::string::npos) << r->body;
  r = Decide(h, id, 1, {{"substitute", {{"pixel", {0, 0}}}}});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 422) << r->body;
  EXPECT_NE(r->body.find("has no depth"), std::string::npos) << r->body;
  job = h.GetJob(id);
  EXPECT_EQ(job["status"], "awaiting_operator");
  EXPECT_NE(job["pending"]["refused"]["reason"].get<std::string>().find("has no depth"), std::string::npos);
  EXPECT_EQ(fakes.bridge.executes.load(), 0);

  // Step 1: accepted as proposed.
  r = Decide(h, id, 1, {{"accept", true}});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200) << r->body;
  job = WaitPending(h, id, 2);
  EXPECT_EQ(ExecutedVoxel(fakes, 0), json({10, 20, 30}));
  r = Decide(h, id, 1, {{"accept", true}});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 404) << "step 1 is no longer pending";
  // Step 2: a voxel, with a yaw bin and suction.
  r = Decide(h, id, 2, {{"substitute", {{"voxel", {3, 4, 5}}}}, {"rotation", {0, 0, 9}}, {"suction_on", true}});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200) << r->body;
  WaitPending(h, id, 3);
  EXPECT_EQ(ExecutedVoxel(fakes, 1), json({3, 4, 5}));
  {
    std::lock_guard<std::mutex> l(fakes.bridge.mu);
    EXPECT_EQ(fakes.bridge.executed[1].action().rotation().yaw(), 9);
    EXPECT_TRUE(fakes.bridge.executed[1].suction_on());
  }
  // Step 3: a pixel, back-projected at its depth into the grid.
  r = Decide(h, id, 3, {{"substitute", {{"pixel", {6, 4}}}}});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200) << r->body;
  job = h.WaitTerminal(id);
  EXPECT_EQ(job["status"], "succeeded") << job.dump();
  const Eigen::Vector3i picked = *grid.PointToIndex(Eigen::Vector3d((6 - 4) / 10.0 * 0.5, (4 - 3) / 10.0 * 0.5, 0.5));
  EXPECT_EQ(ExecutedVoxel(fakes, 2), json({picked.x(), picked.y(), picked.z()}));
  EXPECT_EQ(job["corrected_steps"], 2);
  EXPECT_EQ(job["steps"][0]["action"]["decision"], "accept");
  EXPECT_EQ(job["steps"][2]["action"]["decision"], "substitute");
  EXPECT_EQ(job["steps"][2]["action"]["proposed"]["voxel"], json({10, 20, 30}));
  EXPECT_TRUE(job["pending"].is_null());
  r = Decide(h, id, 3, {{"accept", true}});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 409) << "a finished job awaits nothing";

  // The episode: every step, the substituted ones marked with the proposal they replaced.
  auto episode = demos::LoadEpisode(dir + "/corr-" + id);
  ASSERT_TRUE(episode.ok()) << episode.status().ToString();
  ASSERT_EQ(episode->keyframes.size(), 3u);
  EXPECT_FALSE(episode->keyframes[0].correction);
  EXPECT_FALSE(episode->keyframes[0].proposed.has_value());
  EXPECT_TRUE(episode->keyframes[1].correction);
  EXPECT_EQ(episode->keyframes[1].action.voxel, Eigen::Vector3i(3, 4, 5));
  ASSERT_TRUE(episode->keyframes[2].proposed.has_value());
  EXPECT_EQ(episode->keyframes[2].proposed->voxel, Eigen::Vector3i(10, 20, 30));
  EXPECT_EQ(episode->keyframes[2].action.voxel, picked);
  EXPECT_EQ(episode->keyframes[2].behavior, "drop box");
  EXPECT_EQ(episode->keyframes[2].observation.frames.size(), 1u);
}

TEST(Supervised, ExpertSubstitutionCancelAndTimeout) {
  FakeStack fakes;
  {
    Harness h(&fakes, TempDb("supervised_expert"), Supervised());
    const std::string id = SubmitSupervised(h);
    WaitPending(h, id, 1);
    auto r = Decide(h, id, 1, {{"expert", true}});
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 200) << r->body;
    json job = WaitPending(h, id, 2);
    EXPECT_EQ(job["corrected_steps"], 1);
    EXPECT_EQ(job["steps"][0]["action"]["source"], "expert");
    {
      std::lock_guard<std::mutex> l(fakes.sim.mu);
      EXPECT_EQ(fakes.sim.behaviors, (std::vector<std::string>{"get poker"}));
    }
    // Cancel while waiting ends the job at once.
    r = h.client->Post(("/v1/commands/" + id + "/cancel").c_str(), "", "application/json");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 202);
    job = h.WaitTerminal(id);
    EXPECT_EQ(job["status"], "cancelled");
    EXPECT_EQ(fakes.bridge.executes.load(), 1);
  }
  {
    Harness h(&fakes, TempDb("supervised_timeout"), Supervised("", 200));
    const std::string id = SubmitSupervised(h);
    json job = h.WaitTerminal(id);
    EXPECT_EQ(job["status"], "failed");
    EXPECT_EQ(job["error"]["code"], "deadline_exceeded");
    EXPECT_NE(job["error"]["message"].get<std::string>().find("step 1 (\"get poker\")"), std::string::npos)
        << job.dump();
    EXPECT_EQ(job["steps"][0]["status"], "failed");
  }
  // Refused at submit: the expert source, and a non-boolean.
  Harness h(&fakes, TempDb("supervised_refused"), Supervised());
  auto r = h.client->Post("/v1/commands",
                          json{{"text", "x"}, {"supervised", true}, {"action_source", "expert"}}.dump(),
                          "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 400);
  EXPECT_NE(r->body.find("'supervised'"), std::string::npos) << r->body;
  r = h.client->Post("/v1/commands", json{{"text", "x"}, {"supervised", "yes"}}.dump(), "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 400);
  EXPECT_NE(r->body.find("'supervised' must be a boolean"), std::string::npos) << r->body;
}

// A decision sent to a second gateway (another orchestrator and store on the same SQLite file)
// reaches the gateway running the job through the store.
TEST(Supervised, ADecisionThroughAnotherGatewayReachesTheRunningOne) {
  FakeStack fakes;
  const std::string db = TempDb("supervised_two");
  Harness h(&fakes, db, Supervised());
  auto other_store = OpenJobStore(db);
  ASSERT_TRUE(other_store.ok());
  Metrics metrics;
  OrchestratorOptions opts;
  opts.endpoints = {fakes.brain_server.address(), fakes.actor_server.address(), fakes.bridge_server.address(), ""};
  opts.gateway_id = "gw-other";
  opts.cell_config = std::make_shared<const CellConfig>(SupervisedCell());
  Orchestrator other(opts, other_store->get(), &metrics);  // not started: it runs nothing
  const std::string id = SubmitSupervised(h);
  WaitPending(h, id, 1);
  auto outcome = other.Decide(id, 1, json{{"substitute", {{"voxel", {1, 1, 1}}}}}.dump());
  ASSERT_TRUE(outcome.ok()) << outcome.status().ToString();
  EXPECT_EQ(outcome->verdict, "accepted");
  auto refused = other.Decide(id, 2, json{{"substitute", {{"voxel", {40, 0, 0}}}}}.dump());
  if (refused.ok() && refused->verdict == "accepted") FAIL() << "a voxel outside the grid was accepted";
  WaitPending(h, id, 2);
  EXPECT_EQ(ExecutedVoxel(fakes, 0), json({1, 1, 1}));
  refused = other.Decide(id, 2, json{{"substitute", {{"voxel", {40, 0, 0}}}}}.dump());
  ASSERT_TRUE(refused.ok()) << refused.status().ToString();
  EXPECT_EQ(refused->verdict, "refused");
  EXPECT_NE(refused->reason.find("outside the workspace grid"), std::string::npos) << refused->reason;
  EXPECT_EQ(other.Decide("cmd_none", 1, "{\"accept\": true}").status().code(), StatusCode::kNotFound);
  other.Stop(std::chrono::milliseconds(0));
  ASSERT_TRUE(h.orch->Cancel(id).ok());
  EXPECT_EQ(h.WaitTerminal(id)["status"], "cancelled");
}

// An interrupt turns a running actor job supervised from its next step on.
TEST(Supervised, InterruptSupervisesARunningJobFromItsNextStep) {
  FakeStack fakes;
  Harness h(&fakes, TempDb("supervised_interrupt"), Supervised());
  fakes.bridge.gate.Close();
  const std::string id = h.Submit("put the poker in the box");
  ASSERT_TRUE(fakes.bridge.gate.WaitForWaiting(1));
  auto r = h.client->Post(("/v1/commands/" + id + "/interrupt").c_str(), "", "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 202) << r->body;
  fakes.bridge.gate.Open();
  json job = WaitPending(h, id, 2);
  EXPECT_EQ(job["supervised"], true);
  EXPECT_EQ(fakes.bridge.executes.load(), 1) << "the motion in progress finished";
  r = Decide(h, id, 2, {{"accept", true}});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  WaitPending(h, id, 3);
  r = Decide(h, id, 3, {{"accept", true}});
  ASSERT_TRUE(r);
  EXPECT_EQ(h.WaitTerminal(id)["status"], "succeeded");
  r = h.client->Post(("/v1/commands/" + id + "/interrupt").c_str(), "", "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 409);
  r = h.client->Post("/v1/commands/cmd_unknown/interrupt", "", "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 404);
}

// A corrections folder that cannot be written: the job says so and still succeeds.
TEST(Supervised, AnUnwritableCorrectionsFolderIsReportedOnTheJob) {
  FakeStack fakes;
  const std::string file = ::testing::TempDir() + "/behact_supervised_not_a_dir_" + std::to_string(::getpid());
  std::ofstream(file) << "a file, not a folder";
  Harness h(&fakes, TempDb("supervised_corr_error"), Supervised(file));
  const std::string id = SubmitSupervised(h);
  for (int step = 1; step <= 3; ++step) {
    WaitPending(h, id, step);
    auto r = Decide(h, id, step, {{"accept", true}});
    ASSERT_TRUE(r);
  }
  json job = h.WaitTerminal(id);
  EXPECT_EQ(job["status"], "succeeded");
  EXPECT_TRUE(job["corrections_error"].is_string()) << job.dump();
}

}  // namespace
}  // namespace behact::gateway
