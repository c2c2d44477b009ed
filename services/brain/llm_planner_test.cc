// The LLM planner against a local OpenAI-compatible server that replays recorded answers.
#include "services/brain/llm_planner.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <condition_variable>
#include <deque>
#include <mutex>
#include <thread>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "services/brain/brain.h"
#include "services/common/config.h"
// After Eigen (via config.h): httplib pulls in <resolv.h>, whose `_res` macro breaks Eigen.
#include <httplib.h>

namespace behact::brain {
namespace {

using nlohmann::json;

struct Recorded {
  Recorded() = default;
  Recorded(int s, std::string c, std::string b = "", bool h = false)
      : status(s), content(std::move(c)), body(std::move(b)), hang(h) {}
  int status = 200;
  std::string content;  // the model's message content (status 200)
  std::string body;     // a raw body instead (errors)
  bool hang = false;    // never answer until released (a timeout)
};

json Completion(const std::string& content) {
  return {{"id", "chatcmpl-1"},
          {"object", "chat.completion"},
          {"model", "replay"},
          {"choices",
           {{{"index", 0}, {"message", {{"role", "assistant"}, {"content", content}}}, {"finish_reason", "stop"}}}},
          {"usage", {{"prompt_tokens", 1}, {"completion_tokens", 1}, {"total_tokens", 2}}}};
}

// A chat-completions server on 127.0.0.1:<ephemeral> that answers from a queue.
class ReplayServer {
 public:
  ReplayServer() {
    server_.Post("/v1/chat/completions", [this](const httplib::Request& req, httplib::Response& res) {
      Recorded r;
      {
        std::unique_lock<std::mutex> lock(mu_);
        requests_.push_back(json::parse(req.body, nullptr, false));
        if (queue_.empty()) {
          res.status = 500;
          res.set_content(R"({"error":{"message":"replay queue empty"}})", "application/json");
          return;
        }
        r = queue_.front();
        queue_.pop_front();
        if (r.hang) {
          cv_.wait_for(lock, std::chrono::seconds(10), [this] { return released_; });
          return;
        }
      }
      res.status = r.status;
      res.set_content(r.status == 200 ? Completion(r.content).dump() : r.body, "application/json");
    });
    port_ = server_.bind_to_any_port("127.0.0.1");
    thread_ = std::thread([this] { server_.listen_after_bind(); });
    // Bounded poll until the listener runs (not a sleep as synchronisation).
    for (int i = 0; i < 2000 && !server_.is_running(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  ~ReplayServer() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      released_ = true;
    }
    cv_.notify_all();
    server_.stop();
    thread_.join();
  }
  void Push(Recorded r) {
    std::lock_guard<std::mutex> lock(mu_);
    queue_.push_back(std::move(r));
  }
  std::vector<json> requests() {
    std::lock_guard<std::mutex> lock(mu_);
    return requests_;
  }
  std::string base_url() const { return "http://127.0.0.1:" + std::to_string(port_) + "/v1"; }

 private:
  httplib::Server server_;
  int port_ = 0;
  std::thread thread_;
  std::mutex mu_;
  std::condition_variable cv_;
  bool released_ = false;
  std::deque<Recorded> queue_;
  std::vector<json> requests_;
};

class LlmPlannerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto kb = KnowledgeBase::LoadFile(ResolveProjectPath("configs/knowledge_base.json"));
    ASSERT_TRUE(kb.ok()) << kb.status().ToString();
    kb_ = std::make_unique<KnowledgeBase>(std::move(*kb));
  }
  LlmPlannerOptions Options(int timeout_ms = 2000) {
    LlmPlannerOptions o;
    o.endpoint.base_url = server_.base_url();
    o.endpoint.model = "replay";
    o.endpoint.api_key_env = "BEHACT_TEST_API_KEY";
    o.endpoint.timeout_ms = timeout_ms;
    o.endpoint.max_retries = 2;
    o.endpoint.backoff_ms = 1;
    o.repair_retries = 2;
    return o;
  }
  PlanInput Input(const std::string& command) {
    PlanInput in;
    in.command = command;
    in.context.push_back({"example/put_in/poker_box", "example", "example: \"put the poker in the box\" -> ...", 0.03});
    in.deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
    return in;
  }
  ReplayServer server_;
  std::unique_ptr<KnowledgeBase> kb_;
};

TEST_F(LlmPlannerTest, ValidAnswerAndRequestShape) {
  server_.Push({200, R"({"behaviors": ["get oil", "pull up", "drop box"]})"});
  LlmPlanner planner(*kb_, Options());
  auto out = planner.Plan(Input("put the oil in the box"));
  ASSERT_TRUE(out.ok()) << out.status().ToString();
  EXPECT_EQ(out->behaviors, (std::vector<std::string>{"get oil", "pull up", "drop box"}));
  EXPECT_EQ(planner.name(), "llm:replay");
  const auto reqs = server_.requests();
  ASSERT_EQ(reqs.size(), 1u);
  const json& rf = reqs[0]["response_format"];
  EXPECT_EQ(rf["type"], "json_schema");
  const json& items = rf["json_schema"]["schema"]["properties"]["behaviors"]["items"];
  EXPECT_EQ(items["enum"].size(), 40u);  // the unique library names
  // The request shape that OpenAI strict mode, llama.cpp's server, vLLM and Ollama document:
  // a named schema, every property required, no additional ones, and no minItems/maxItems,
  // which strict mode rejects with a 400.
  EXPECT_EQ(rf["json_schema"]["name"], "behavior_plan");
  EXPECT_EQ(rf["json_schema"]["strict"], true);
  const json& schema = rf["json_schema"]["schema"];
  EXPECT_EQ(schema["type"], "object");
  EXPECT_EQ(schema["required"], json::array({"behaviors"}));
  EXPECT_EQ(schema["additionalProperties"], false);
  const std::string dumped = schema.dump();
  EXPECT_EQ(dumped.find("maxItems"), std::string::npos);
  EXPECT_EQ(dumped.find("minItems"), std::string::npos);
  EXPECT_EQ(reqs[0]["messages"][0]["role"], "system");
  EXPECT_EQ(reqs[0]["messages"][1]["role"], "user");
  // The retrieved knowledge goes into the prompt.
  EXPECT_NE(reqs[0]["messages"][1]["content"].get<std::string>().find("[example/put_in/poker_box]"), std::string::npos);
  EXPECT_EQ(reqs[0]["temperature"], 0.0);
  // The library is in the prompt text too, and the command is quoted data.
  EXPECT_NE(reqs[0]["messages"][0]["content"].get<std::string>().find("- drop cover on cream:"), std::string::npos);
  EXPECT_NE(reqs[0]["messages"][1]["content"].get<std::string>().find("\"put the oil in the box\""), std::string::npos);
}

TEST_F(LlmPlannerTest, MalformedJsonIsRepaired) {
  server_.Push({200, "Sure! Here is the plan: get oil, then pull up"});
  server_.Push({200, "```json\n{\"behaviors\": [\"get oil\", \"pull up\", \"drop box\"]}\n```"});
  LlmPlanner planner(*kb_, Options());
  auto out = planner.Plan(Input("put the oil in the box"));
  ASSERT_TRUE(out.ok()) << out.status().ToString();
  EXPECT_EQ(out->behaviors.size(), 3u);
  const auto reqs = server_.requests();
  ASSERT_EQ(reqs.size(), 2u);
  // The validator's message was fed back.
  const json& msgs = reqs[1]["messages"];
  EXPECT_NE(msgs.back()["content"].get<std::string>().find("not a JSON object"), std::string::npos);
}

TEST_F(LlmPlannerTest, UnknownBehaviorIsRepaired) {
  server_.Push({200, R"({"behaviors": ["get oil", "format disk"]})"});
  server_.Push({200, R"({"behaviors": ["get oil", "pull up", "rotate", "drop down"]})"});
  LlmPlanner planner(*kb_, Options());
  auto out = planner.Plan(Input("rotate the oil"));
  ASSERT_TRUE(out.ok()) << out.status().ToString();
  EXPECT_EQ(out->behaviors.front(), "get oil");
  const auto reqs = server_.requests();
  ASSERT_EQ(reqs.size(), 2u);
  EXPECT_NE(reqs[1]["messages"].back()["content"].get<std::string>().find("'format disk' is not a behavior"),
            std::string::npos);
}

TEST_F(LlmPlannerTest, ElevenBehaviorsAreRejectedThenRepairsRunOut) {
  const std::string eleven =
      R"({"behaviors": ["pull up","pull up","pull up","pull up","pull up","pull up","pull up","pull up","pull up","pull up","pull up"]})";
  for (int i = 0; i < 3; ++i) server_.Push({200, eleven});
  LlmPlanner planner(*kb_, Options());
  auto out = planner.Plan(Input("lift it a lot"));
  ASSERT_FALSE(out.ok());
  EXPECT_EQ(out.status().code(), StatusCode::kInternal);
  EXPECT_NE(out.status().message().find("11 behaviors"), std::string::npos);
  EXPECT_EQ(server_.requests().size(), 3u);  // 1 + 2 repairs, bounded
}

TEST_F(LlmPlannerTest, RetriesOn429ThenSucceeds) {
  server_.Push({429, "", R"({"error":{"message":"rate limited"}})"});
  server_.Push({503, "", R"({"error":{"message":"overloaded"}})"});
  server_.Push({200, R"({"behaviors": ["above button", "press"]})"});
  LlmPlanner planner(*kb_, Options());
  auto out = planner.Plan(Input("press the button"));
  ASSERT_TRUE(out.ok()) << out.status().ToString();
  EXPECT_EQ(out->behaviors, (std::vector<std::string>{"above button", "press"}));
  EXPECT_EQ(server_.requests().size(), 3u);
}

// A 400 is not retried as such; the request is sent once more without response_format, in
// case the server rejected the structured-output request, and a second 400 is the answer.
TEST_F(LlmPlannerTest, NoRetryOnClientErrors) {
  server_.Push({400, "", R"({"error":{"message":"bad request"}})"});
  server_.Push({400, "", R"({"error":{"message":"bad request"}})"});
  LlmPlanner planner(*kb_, Options());
  auto out = planner.Plan(Input("press the button"));
  ASSERT_FALSE(out.ok());
  EXPECT_EQ(out.status().code(), StatusCode::kInvalidArgument);
  const auto reqs = server_.requests();
  ASSERT_EQ(reqs.size(), 2u);
  EXPECT_TRUE(reqs[0].contains("response_format"));
  EXPECT_FALSE(reqs[1].contains("response_format"));
}

TEST_F(LlmPlannerTest, RejectedSchemaIsAskedAgainWithoutIt) {
  server_.Push({400, "", R"({"error":{"message":"'maxItems' is not permitted in strict mode"}})"});
  server_.Push({200, R"({"behaviors": ["above button", "press"]})"});
  LlmPlanner planner(*kb_, Options());
  auto out = planner.Plan(Input("press the button"));
  ASSERT_TRUE(out.ok()) << out.status().ToString();
  EXPECT_EQ(out->behaviors, (std::vector<std::string>{"above button", "press"}));
  EXPECT_NE(out->rationale.find("rejected response_format"), std::string::npos) << out->rationale;
  EXPECT_EQ(server_.requests().size(), 2u);
}

TEST_F(LlmPlannerTest, TimeoutIsDeadlineExceeded) {
  for (int i = 0; i < 3; ++i) server_.Push({200, "", "", /*hang=*/true});
  LlmPlanner planner(*kb_, Options(/*timeout_ms=*/300));
  auto out = planner.Plan(Input("press the button"));
  ASSERT_FALSE(out.ok());
  EXPECT_EQ(out.status().code(), StatusCode::kDeadlineExceeded) << out.status().ToString();
  EXPECT_EQ(server_.requests().size(), 3u);  // 1 + max_retries, every one timed out
}

TEST_F(LlmPlannerTest, TimeoutIsRetriedWithinTheDeadline) {
  server_.Push({200, "", "", /*hang=*/true});
  server_.Push({200, R"({"behaviors": ["above button", "press"]})"});
  LlmPlanner planner(*kb_, Options(/*timeout_ms=*/300));
  auto out = planner.Plan(Input("press the button"));
  ASSERT_TRUE(out.ok()) << out.status().ToString();
  EXPECT_EQ(out->behaviors, (std::vector<std::string>{"above button", "press"}));
  EXPECT_EQ(server_.requests().size(), 2u);
}

TEST_F(LlmPlannerTest, ConnectionFailuresAreRetriedThenUnavailable) {
  // A port held by a socket that is bound but never listens: connecting is refused.
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  ASSERT_GE(fd, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr), 0);
  socklen_t len = sizeof addr;
  ASSERT_EQ(::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len), 0);
  const int port = ntohs(addr.sin_port);
  LlmPlannerOptions o = Options();
  o.endpoint.base_url = "http://127.0.0.1:" + std::to_string(port) + "/v1";
  LlmPlanner planner(*kb_, o);
  auto out = planner.Plan(Input("press the button"));
  ASSERT_FALSE(out.ok());
  EXPECT_EQ(out.status().code(), StatusCode::kUnavailable) << out.status().ToString();
  EXPECT_NE(out.status().message().find("attempt 3 of 3"), std::string::npos) << out.status().ToString();
  ::close(fd);
}

TEST_F(LlmPlannerTest, EmptyListIsInfeasible) {
  server_.Push({200, R"({"behaviors": []})"});
  LlmPlanner planner(*kb_, Options());
  auto out = planner.Plan(Input("cover the poker"));
  ASSERT_TRUE(out.ok()) << out.status().ToString();
  EXPECT_EQ(out->outcome, PlanOutcome::kInfeasible);
  EXPECT_TRUE(out->behaviors.empty());
  EXPECT_FALSE(out->infeasible_reason.empty());
}

TEST_F(LlmPlannerTest, BrainFallsBackToEmbeddedWhenTheModelTimesOut) {
  for (int i = 0; i < 3; ++i) server_.Push({200, "", "", /*hang=*/true});
  BrainOptions options;
  options.config.planner = "llm";
  options.config.llm = Options(/*timeout_ms=*/300);
  auto brain = Brain::Create(options);
  ASSERT_TRUE(brain.ok()) << brain.status().ToString();
  PlanRequestIn req;
  req.command = "put the oil in the box";
  auto r = (*brain)->Plan(req);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->planner, "embedded");
  EXPECT_NE(r->fallback_reason.find("deadline_exceeded"), std::string::npos) << r->fallback_reason;
  EXPECT_EQ(r->behaviors, (std::vector<std::string>{"get oil", "pull up", "drop box"}));

  // And the LLM answers when it can; the response says so.
  server_.Push({200, R"({"behaviors": ["get oil", "pull up", "drop bowl"]})"});
  req.command = "put the oil in the bowl";
  r = (*brain)->Plan(req);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->planner, "llm:replay");
  EXPECT_TRUE(r->fallback_reason.empty());
}

}  // namespace
}  // namespace behact::brain
