#pragma once
/// Small in-process fakes of the Brain, Actor, RobotBridge and SimControl gRPC services
/// for the gateway's tests and benchmark. Each runs on its own loopback server (port 0)
/// with health checking, so a test can shut one down to simulate a killed service.
/// Handlers answer at once unless a Gate holds them.

#include <grpcpp/grpcpp.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "behact/v1/actor.grpc.pb.h"
#include "behact/v1/brain.grpc.pb.h"
#include "behact/v1/robot_bridge.grpc.pb.h"
#include "behact/v1/sim.grpc.pb.h"

namespace behact::gateway::testing {

/// Holds handlers until opened (or their call is cancelled). Thread-safe.
class Gate {
 public:
  void Close() {
    std::lock_guard<std::mutex> l(mu_);
    open_ = false;
  }
  void Open() {
    std::lock_guard<std::mutex> l(mu_);
    open_ = true;
    cv_.notify_all();
  }
  /// Returns false when the call was cancelled while waiting.
  bool Pass(grpc::ServerContext* ctx) {
    std::unique_lock<std::mutex> l(mu_);
    ++waiting_;
    cv_.notify_all();
    while (!open_) {
      if (ctx->IsCancelled()) {
        --waiting_;
        return false;
      }
      cv_.wait_for(l, std::chrono::milliseconds(5));
    }
    --waiting_;
    return true;
  }
  /// Waits (bounded) until at least `n` handlers are held.
  bool WaitForWaiting(int n, std::chrono::milliseconds timeout = std::chrono::seconds(10)) {
    std::unique_lock<std::mutex> l(mu_);
    return cv_.wait_for(l, timeout, [&] { return waiting_ >= n; });
  }

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  bool open_ = true;
  int waiting_ = 0;
};

class FakeBrain final : public v1::Brain::Service {
 public:
  grpc::Status Plan(grpc::ServerContext*, const v1::PlanRequest* req, v1::PlanResponse* resp) override {
    ++plans;
    const std::string& c = req->command();
    if (c.empty()) return {grpc::StatusCode::INVALID_ARGUMENT, "empty command"};
    resp->set_planner("embedded");
    if (c.find("cover") != std::string::npos) {
      resp->set_outcome(v1::PLAN_OUTCOME_INFEASIBLE);
      resp->set_infeasible_reason("the library has no behavior to cover an object");
      resp->add_candidates("uncover the poker");
      return grpc::Status::OK;
    }
    resp->set_outcome(v1::PLAN_OUTCOME_PLANNED);
    resp->set_confidence(0.9);
    for (const char* b : {"get poker", "pull up", "drop box"}) resp->add_behaviors(b);
    auto* ctx = resp->add_context();
    ctx->set_id("example/put_in_poker_box");
    ctx->set_kind("example");
    ctx->set_text("put the poker in the box");
    ctx->set_score(1.0);
    resp->set_latency_ms(0.01);
    return grpc::Status::OK;
  }
  /// The library: the three behaviors of every plan, then those added with AddDocument.
  grpc::Status ListBehaviors(grpc::ServerContext*, const v1::ListBehaviorsRequest*,
                             v1::ListBehaviorsResponse* resp) override {
    std::lock_guard<std::mutex> l(mu);
    for (const v1::Document& d : documents) {
      if (d.kind() != "behavior") continue;
      auto* x = resp->add_behaviors();
      const size_t r = d.text().find(" Restrictions: ");
      x->set_name(d.command());
      x->set_effect(d.text().substr(0, r));
      if (r != std::string::npos) x->set_restrictions(d.text().substr(r + 15));
    }
    return grpc::Status::OK;
  }
  /// Keeps the document; a behavior name already in the library is ALREADY_EXISTS, as the brain
  /// answers it.
  grpc::Status AddDocument(grpc::ServerContext*, const v1::AddDocumentRequest* req,
                           v1::AddDocumentResponse* resp) override {
    std::lock_guard<std::mutex> l(mu);
    v1::Document d = req->document();
    if (d.kind().empty()) return {grpc::StatusCode::INVALID_ARGUMENT, "unknown document kind ''"};
    for (const v1::Document& e : documents) {
      if (d.kind() == "behavior" && e.kind() == "behavior" && e.command() == d.command()) {
        return {grpc::StatusCode::ALREADY_EXISTS, "behavior '" + d.command() + "' is already in the library"};
      }
    }
    if (d.id().empty()) d.set_id(d.kind() + "/admin-" + std::to_string(++added));
    resp->set_id(d.id());
    documents.push_back(std::move(d));
    return grpc::Status::OK;
  }
  grpc::Status ListDocuments(grpc::ServerContext*, const v1::ListDocumentsRequest* req,
                             v1::ListDocumentsResponse* resp) override {
    std::lock_guard<std::mutex> l(mu);
    for (const v1::Document& d : documents) {
      if (req->kind().empty() || d.kind() == req->kind()) *resp->add_documents() = d;
    }
    return grpc::Status::OK;
  }
  grpc::Status RemoveDocument(grpc::ServerContext*, const v1::RemoveDocumentRequest* req,
                              v1::RemoveDocumentResponse*) override {
    std::lock_guard<std::mutex> l(mu);
    for (auto it = documents.begin(); it != documents.end(); ++it) {
      if (it->id() == req->id()) {
        documents.erase(it);
        return grpc::Status::OK;
      }
    }
    return {grpc::StatusCode::NOT_FOUND, "no document '" + req->id() + "'"};
  }
  static std::vector<v1::Document> DefaultDocuments() {
    std::vector<v1::Document> out;
    int index = 0;
    for (const char* b : {"get poker", "pull up", "drop box"}) {
      v1::Document d;
      std::string slug(b);
      for (char& c : slug) c = c == ' ' ? '_' : c;
      d.set_id("behavior/" + std::to_string(index++) + "/" + slug);
      d.set_kind("behavior");
      d.set_command(b);
      d.set_text(std::string("does ") + b);
      out.push_back(std::move(d));
    }
    return out;
  }

  std::mutex mu;  // guards documents, added
  std::vector<v1::Document> documents = DefaultDocuments();
  int added = 0;
  std::atomic<int> plans{0};
};

class FakeActor final : public v1::Actor::Service {
 public:
  grpc::Status Predict(grpc::ServerContext* ctx, const v1::PredictRequest* req, v1::PredictResponse* resp) override {
    {
      std::lock_guard<std::mutex> l(mu);
      instructions.push_back(req->instruction());
    }
    if (!gate.Pass(ctx)) return {grpc::StatusCode::CANCELLED, "cancelled"};
    if (fail.load()) return {grpc::StatusCode::INTERNAL, "model exploded"};
    auto* a = resp->mutable_action()->mutable_action();
    a->mutable_voxel()->set_x(10);
    a->mutable_voxel()->set_y(20);
    a->mutable_voxel()->set_z(30);
    a->mutable_rotation()->set_yaw(36);
    a->set_suction_on(req->instruction().rfind("get", 0) == 0);
    resp->mutable_action()->set_translation_confidence(0.9f);
    resp->set_batch_size(1);
    return grpc::Status::OK;
  }
  std::vector<std::string> Instructions() {
    std::lock_guard<std::mutex> l(mu);
    return instructions;
  }
  Gate gate;
  std::atomic<bool> fail{false};
  std::mutex mu;
  std::vector<std::string> instructions;
};

class FakeBridge final : public v1::RobotBridge::Service {
 public:
  grpc::Status Observe(grpc::ServerContext*, const v1::ObserveRequest*, v1::ObserveResponse* resp) override {
    ++observes;
    if (arm_down.load()) return {grpc::StatusCode::UNAVAILABLE, "no recent joint states from the arm"};
    auto* f = resp->mutable_observation()->add_frames();
    f->set_camera_name("front");
    f->mutable_intrinsics()->set_width(8);
    f->mutable_intrinsics()->set_height(6);
    f->mutable_intrinsics()->set_fx(10);
    f->mutable_intrinsics()->set_fy(10);
    f->mutable_intrinsics()->set_cx(4);
    f->mutable_intrinsics()->set_cy(3);
    f->mutable_base_from_camera()->mutable_orientation()->set_w(1);
    std::string rgb(8 * 6 * 3, '\0');
    for (size_t i = 0; i < rgb.size(); ++i) rgb[i] = static_cast<char>(i * 5);
    f->set_rgb(rgb);
    // 0.5 m everywhere but pixel (0, 0), which has no return.
    std::vector<float> depth(8 * 6, 0.5f);
    depth[0] = 0.f;
    f->set_depth_m(std::string(reinterpret_cast<const char*>(depth.data()), depth.size() * sizeof(float)));
    f->set_stamp_ns(++stamp);
    return grpc::Status::OK;
  }
  grpc::Status Execute(grpc::ServerContext* ctx, const v1::ExecuteRequest* req, v1::ExecuteResponse* resp) override {
    ++executes;
    {
      std::lock_guard<std::mutex> l(mu);
      executed.push_back(*req);
    }
    if (!gate.Pass(ctx)) return {grpc::StatusCode::CANCELLED, "cancelled"};
    if (refuse.load()) return {grpc::StatusCode::FAILED_PRECONDITION, "target outside the workspace"};
    resp->set_suction_on(req->suction_on());
    resp->set_holding(req->suction_on());
    resp->set_position_error_m(0.001);
    return grpc::Status::OK;
  }
  grpc::Status Stop(grpc::ServerContext*, const v1::StopRequest*, v1::StopResponse* resp) override {
    ++stops;
    return grpc::Status::OK;
  }
  grpc::Status GetStats(grpc::ServerContext*, const v1::GetStatsRequest*, v1::BridgeStats* resp) override {
    v1::SampleDrop* d = resp->add_drops();
    d->set_topic("rt/camera/front/color/image_raw");
    d->set_reason("unsupported_encoding");
    d->set_count(3);
    return grpc::Status::OK;
  }
  grpc::Status StartRecording(grpc::ServerContext*, const v1::StartRecordingRequest* req,
                              v1::StartRecordingResponse* resp) override {
    std::lock_guard<std::mutex> l(mu);
    if (refuse_recording.load()) return {grpc::StatusCode::FAILED_PRECONDITION, "recording is off"};
    recording_paths.push_back(req->path());
    resp->set_path(req->path());
    return grpc::Status::OK;
  }
  grpc::Status StopRecording(grpc::ServerContext*, const v1::StopRecordingRequest* req,
                             v1::StopRecordingResponse* resp) override {
    std::lock_guard<std::mutex> l(mu);
    recording_stops.push_back(*req);
    if (fail_recording_stop.load()) return {grpc::StatusCode::DATA_LOSS, "disk full"};
    resp->set_path(recording_paths.empty() ? "" : recording_paths.back());
    return grpc::Status::OK;
  }
  Gate gate;
  std::atomic<bool> refuse{false};
  /// The arm behind the bridge publishes nothing: Observe answers UNAVAILABLE.
  std::atomic<bool> arm_down{false};
  std::atomic<bool> refuse_recording{false}, fail_recording_stop{false};
  std::mutex mu;  // guards the recording calls and `executed` below
  std::vector<v1::ExecuteRequest> executed;
  std::vector<std::string> recording_paths;
  std::vector<v1::StopRecordingRequest> recording_stops;
  std::atomic<int> observes{0}, executes{0}, stops{0};
  std::atomic<int64_t> stamp{0};
};

class FakeSim final : public v1::SimControl::Service {
 public:
  grpc::Status ResetScene(grpc::ServerContext*, const v1::ResetSceneRequest* req,
                          v1::ResetSceneResponse* resp) override {
    ++resets;
    resp->mutable_variation()->set_id(req->variation_id());
    return grpc::Status::OK;
  }
  grpc::Status CheckSuccess(grpc::ServerContext*, const v1::CheckSuccessRequest*,
                            v1::CheckSuccessResponse* resp) override {
    resp->set_success(check_success.load());
    resp->set_reason(check_success.load() ? "the poker rests inside the box" : "the poker is not inside the box");
    return grpc::Status::OK;
  }
  grpc::Status ExpertAction(grpc::ServerContext*, const v1::ExpertActionRequest* req,
                            v1::ExpertActionResponse* resp) override {
    std::lock_guard<std::mutex> l(mu);
    behaviors.push_back(req->behavior());
    resp->mutable_action()->mutable_voxel()->set_x(50);
    resp->set_suction_on(true);
    resp->mutable_tool_pose()->mutable_orientation()->set_w(1);
    return grpc::Status::OK;
  }
  std::atomic<int> resets{0};
  std::atomic<bool> check_success{true};
  std::mutex mu;
  std::vector<std::string> behaviors;
};

/// One gRPC server on 127.0.0.1:0 hosting one service.
class FakeServer {
 public:
  explicit FakeServer(grpc::Service* service) {
    grpc::EnableDefaultHealthCheckService(true);
    grpc::ServerBuilder b;
    b.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port_);
    b.RegisterService(service);
    server_ = b.BuildAndStart();
  }
  ~FakeServer() { Shutdown(); }
  std::string address() const { return "127.0.0.1:" + std::to_string(port_); }
  /// Stops at once, failing the calls in flight (a killed service).
  void Shutdown() {
    if (server_) {
      server_->Shutdown(std::chrono::system_clock::now());
      server_->Wait();
      server_.reset();
    }
  }

 private:
  int port_ = 0;
  std::unique_ptr<grpc::Server> server_;
};

/// The four fakes, each on its own server.
struct FakeStack {
  FakeBrain brain;
  FakeActor actor;
  FakeBridge bridge;
  FakeSim sim;
  FakeServer brain_server{&brain};
  FakeServer actor_server{&actor};
  FakeServer bridge_server{&bridge};
  FakeServer sim_server{&sim};
};

}  // namespace behact::gateway::testing
