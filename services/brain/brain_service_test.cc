// The Brain gRPC service in-process on an ephemeral port: Plan, errors, admin, health.
#include "services/brain/brain_service.h"

#include <condition_variable>
#include <mutex>

#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <gtest/gtest.h>

namespace behact::brain {
namespace {

class BrainServiceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto b = Brain::Create(BrainOptions{});
    ASSERT_TRUE(b.ok()) << b.status().ToString();
    brain_ = std::move(*b);
    service_ = std::make_unique<BrainService>(brain_.get());
    int port = 0;
    auto server = StartBrainServer(service_.get(), "127.0.0.1:0", &port);
    ASSERT_TRUE(server.ok()) << server.status().ToString();
    server_ = std::move(*server);
    channel_ = grpc::CreateChannel("127.0.0.1:" + std::to_string(port), grpc::InsecureChannelCredentials());
    stub_ = v1::Brain::NewStub(channel_);
  }
  void TearDown() override {
    if (server_) server_->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(1));
  }
  std::unique_ptr<grpc::ClientContext> Ctx() {
    auto c = std::make_unique<grpc::ClientContext>();
    c->set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
    return c;
  }
  std::unique_ptr<Brain> brain_;
  std::unique_ptr<BrainService> service_;
  std::unique_ptr<grpc::Server> server_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::Brain::Stub> stub_;
};

TEST_F(BrainServiceTest, PlanAnswersWithBehaviorsContextAndPlanner) {
  v1::PlanRequest req;
  req.set_command("I want to play blackjack");
  req.set_top_k(4);
  v1::PlanResponse resp;
  auto ctx = Ctx();
  grpc::Status s = stub_->Plan(ctx.get(), req, &resp);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(resp.outcome(), v1::PLAN_OUTCOME_PLANNED);
  EXPECT_TRUE(resp.infeasible_reason().empty());
  ASSERT_EQ(resp.behaviors_size(), 3);
  EXPECT_EQ(resp.behaviors(0), "get poker");
  EXPECT_EQ(resp.behaviors(2), "drop box");
  EXPECT_EQ(resp.planner(), "embedded");
  EXPECT_EQ(resp.context_size(), 4);
  EXPECT_FALSE(resp.context(0).id().empty());
  EXPECT_GT(resp.latency_ms(), 0.0);
}

TEST_F(BrainServiceTest, InfeasibleIsAnOutcomeWithItsReason) {
  v1::PlanRequest req;
  req.set_command("cover the poker");
  v1::PlanResponse resp;
  auto ctx = Ctx();
  grpc::Status s = stub_->Plan(ctx.get(), req, &resp);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(resp.outcome(), v1::PLAN_OUTCOME_INFEASIBLE);
  EXPECT_NE(resp.infeasible_reason().find("'above poker'"), std::string::npos) << resp.infeasible_reason();
  EXPECT_EQ(resp.behaviors_size(), 0);
}

TEST_F(BrainServiceTest, AnswersCarryConfidenceRationaleAndCandidates) {
  v1::PlanRequest req;
  req.set_command("put the poker in the box and then press the button");
  v1::PlanResponse resp;
  auto c1 = Ctx();
  ASSERT_TRUE(stub_->Plan(c1.get(), req, &resp).ok());
  EXPECT_EQ(resp.outcome(), v1::PLAN_OUTCOME_PLANNED);
  EXPECT_EQ(resp.behaviors_size(), 5);
  EXPECT_GT(resp.confidence(), 0.0);
  EXPECT_NE(resp.rationale().find("example/press/button"), std::string::npos) << resp.rationale();

  req.set_command("put the poker in the red box");
  v1::PlanResponse refused;
  auto c2 = Ctx();
  ASSERT_TRUE(stub_->Plan(c2.get(), req, &refused).ok());
  EXPECT_EQ(refused.outcome(), v1::PLAN_OUTCOME_INFEASIBLE);
  ASSERT_GE(refused.candidates_size(), 1);
  EXPECT_EQ(refused.candidates(0), "put the poker in the box");
  ASSERT_EQ(refused.not_understood_size(), 1);
  EXPECT_EQ(refused.not_understood(0), "red");
}

TEST_F(BrainServiceTest, BadInputIsInvalidArgument) {
  // (Invalid UTF-8 cannot travel in a proto3 string: the client refuses to send it; the
  // Brain's own check is covered in brain_test.cc.)
  for (const std::string& cmd : {std::string(""), std::string(5000, 'x'), std::string("put\x01the poker")}) {
    v1::PlanRequest req;
    req.set_command(cmd);
    v1::PlanResponse resp;
    auto ctx = Ctx();
    EXPECT_EQ(stub_->Plan(ctx.get(), req, &resp).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  }
}

TEST_F(BrainServiceTest, AdminCallsAddListRemove) {
  v1::ListBehaviorsResponse lib;
  auto c1 = Ctx();
  ASSERT_TRUE(stub_->ListBehaviors(c1.get(), v1::ListBehaviorsRequest(), &lib).ok());
  EXPECT_EQ(lib.behaviors_size(), 41);  // the paper's 40 and "left of blue block"
  EXPECT_FALSE(lib.behaviors(9).effect().empty());

  v1::AddDocumentRequest add;
  add.mutable_document()->set_kind("example");
  add.mutable_document()->set_command("tidy up the cards");
  for (const char* b : {"get poker", "pull up", "drop box"}) add.mutable_document()->add_behaviors(b);
  v1::AddDocumentResponse added;
  auto c2 = Ctx();
  ASSERT_TRUE(stub_->AddDocument(c2.get(), add, &added).ok());
  EXPECT_FALSE(added.id().empty());

  v1::ListDocumentsRequest list;
  list.set_kind("example");
  v1::ListDocumentsResponse docs;
  auto c3 = Ctx();
  ASSERT_TRUE(stub_->ListDocuments(c3.get(), list, &docs).ok());
  EXPECT_EQ(docs.documents_size(), 23);

  add.mutable_document()->clear_behaviors();
  add.mutable_document()->add_behaviors("format disk");
  auto c4 = Ctx();
  EXPECT_EQ(stub_->AddDocument(c4.get(), add, &added).error_code(), grpc::StatusCode::INVALID_ARGUMENT);

  v1::RemoveDocumentRequest rm;
  rm.set_id("no/such/doc");
  v1::RemoveDocumentResponse rmr;
  auto c5 = Ctx();
  EXPECT_EQ(stub_->RemoveDocument(c5.get(), rm, &rmr).error_code(), grpc::StatusCode::NOT_FOUND);
}

TEST_F(BrainServiceTest, HealthIsServing) {
  grpc::HealthCheckServiceInterface* health = server_->GetHealthCheckService();
  ASSERT_NE(health, nullptr);
  auto ctx = Ctx();
  grpc::ByteBuffer request_buf, response_buf;
  // grpc.health.v1.HealthCheckRequest{service: ""} is an empty message.
  grpc::GenericStub generic(channel_);
  grpc::Slice empty("", 0);
  request_buf = grpc::ByteBuffer(&empty, 1);
  std::mutex mu;
  std::condition_variable cv;
  bool done = false;
  grpc::Status status;
  generic.UnaryCall(ctx.get(), "/grpc.health.v1.Health/Check", grpc::StubOptions(), &request_buf, &response_buf,
                    [&](grpc::Status s) {
                      std::lock_guard<std::mutex> lock(mu);
                      status = s;
                      done = true;
                      cv.notify_all();
                    });
  std::unique_lock<std::mutex> lock(mu);
  cv.wait_for(lock, std::chrono::seconds(5), [&] { return done; });
  ASSERT_TRUE(done);
  EXPECT_TRUE(status.ok()) << status.error_message();
  std::vector<grpc::Slice> slices;
  ASSERT_TRUE(response_buf.Dump(&slices).ok());
  std::string bytes;
  for (const auto& s : slices) bytes.append(reinterpret_cast<const char*>(s.begin()), s.size());
  EXPECT_EQ(bytes, std::string("\x08\x01", 2));  // status: SERVING
}

}  // namespace
}  // namespace behact::brain
