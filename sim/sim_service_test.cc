#include "sim/sim_service.h"

#include <gtest/gtest.h>

#include "services/common/cell_config.h"

namespace behact::sim {
namespace {

TEST(SimControlServiceTest, ResetsScenesJudgesAndAnswersTheExpert) {
  auto cell = LoadCellConfig(DefaultCellConfigPath());
  auto vars = LoadTaskVariations(DefaultTasksPath());
  ASSERT_TRUE(cell.ok() && vars.ok());
  auto core = SimCore::Create(*cell, *vars);
  ASSERT_TRUE(core.ok()) << core.status().ToString();
  SimControlService service(core->get());
  int port = 0;
  auto server = StartSimServer(&service, "127.0.0.1:0", &port);
  ASSERT_TRUE(server.ok()) << server.status().ToString();
  auto stub = v1::SimControl::NewStub(
      grpc::CreateChannel("127.0.0.1:" + std::to_string(port), grpc::InsecureChannelCredentials()));
  auto ctx = [] {
    auto c = std::make_unique<grpc::ClientContext>();
    c->set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    return c;
  };

  v1::ListVariationsResponse list;
  ASSERT_TRUE(stub->ListVariations(ctx().get(), {}, &list).ok());
  EXPECT_EQ(list.variations_size(), static_cast<int>(vars->size()));

  v1::ResetSceneRequest bad;
  bad.set_variation_id("no/such");
  v1::ResetSceneResponse reset;
  EXPECT_EQ(stub->ResetScene(ctx().get(), bad, &reset).error_code(), grpc::StatusCode::NOT_FOUND);

  v1::ResetSceneRequest req;
  req.set_variation_id("press/button");
  req.set_seed(3);
  req.set_distractors(2);
  ASSERT_TRUE(stub->ResetScene(ctx().get(), req, &reset).ok());
  EXPECT_EQ(reset.variation().task_family(), "Press");
  bool has_button = false;
  for (const auto& o : reset.state().objects()) has_button = has_button || o.name() == "button";
  EXPECT_TRUE(has_button);
  // Same seed, same scene.
  v1::ResetSceneResponse again;
  ASSERT_TRUE(stub->ResetScene(ctx().get(), req, &again).ok());
  EXPECT_EQ(reset.state().objects(0).pose().position_m().x(), again.state().objects(0).pose().position_m().x());

  v1::CheckSuccessResponse check;
  ASSERT_TRUE(stub->CheckSuccess(ctx().get(), {}, &check).ok());
  EXPECT_FALSE(check.success());
  EXPECT_FALSE(check.reason().empty());

  v1::ExpertActionRequest ea;
  ea.set_behavior("above button");
  v1::ExpertActionResponse act;
  ASSERT_TRUE(stub->ExpertAction(ctx().get(), ea, &act).ok());
  EXPECT_GT(act.tool_pose().position_m().z(), 0.03);
  EXPECT_GE(act.action().voxel().x(), 0);
  EXPECT_LT(act.action().voxel().x(), 100);
  ea.set_behavior("fly away");
  EXPECT_EQ(stub->ExpertAction(ctx().get(), ea, &act).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  (*server)->Shutdown();
}

}  // namespace
}  // namespace behact::sim
