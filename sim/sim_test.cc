#include <cmath>

#include <set>

#include <gtest/gtest.h>

#include "services/common/cell_config.h"
#include "services/common/config.h"
#include "sim/arm_dynamics.h"
#include "sim/expert.h"
#include "sim/renderer.h"
#include "sim/scene.h"
#include "sim/sim_core.h"
#include "sim/success.h"
#include "sim/tasks.h"
#include "sim/world.h"

namespace behact::sim {
namespace {

Eigen::Isometry3d ToolAt(const Eigen::Vector3d& p, double yaw = 0.0) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Expert::ToolDown(yaw);
  T.translation() = p;
  return T;
}

SceneObject At(const std::string& name, double x, double y, double yaw = 0.0) {
  SceneObject o = *MakeObject(name);
  o.T_world_object = UprightPose(Eigen::Vector3d(x, y, o.half_extents_m.z()), yaw);
  return o;
}

CellConfig Cell() {
  auto cell = LoadCellConfig(DefaultCellConfigPath());
  EXPECT_TRUE(cell.ok()) << cell.status().ToString();
  return *cell;
}

std::vector<TaskVariation> Variations() {
  auto v = LoadTaskVariations(DefaultTasksPath());
  EXPECT_TRUE(v.ok()) << v.status().ToString();
  return *v;
}

TEST(WorldTest, SuctionAttachesCarriesAndReleasesOntoSupport) {
  World w({At("green block", 0.0, -0.5), At("pink block", 0.1, -0.5)});
  // Cup 3 mm above the green block's top: suction attaches.
  w.SetSuction(true, ToolAt({0.0, -0.5, 0.043}));
  ASSERT_EQ(w.held_name(), "green block");
  // Carry it over the pink block, 1 cm above its top, and release: it settles onto it.
  w.Update(ToolAt({0.1, -0.5, 0.2}));
  w.Update(ToolAt({0.1, -0.5, 0.043 + 0.04 + 0.01}));
  EXPECT_NEAR(w.Get("green block")->bottom_z(), 0.05, 1e-9);
  w.SetSuction(false, ToolAt({0.1, -0.5, 0.093}));
  EXPECT_EQ(w.held_index(), -1);
  EXPECT_NEAR(w.Get("green block")->bottom_z(), 0.04, 1e-9);
  EXPECT_NEAR(w.Get("green block")->T_world_object.translation().x(), 0.1, 1e-9);
}

TEST(WorldTest, SuctionTooHighOrOffTheTopDoesNotAttach) {
  World w({At("poker", 0.0, -0.5)});
  w.SetSuction(true, ToolAt({0.0, -0.5, 0.025 + 0.02}));
  EXPECT_EQ(w.held_index(), -1);
  w.SetSuction(false, ToolAt({0.0, -0.5, 0.1}));
  w.SetSuction(true, ToolAt({0.06, -0.5, 0.026}));
  EXPECT_EQ(w.held_index(), -1);
}

TEST(WorldTest, ReleasedIntoContainerLandsOnItsFloor) {
  World w({At("box", 0.0, -0.5), At("poker", 0.2, -0.5)});
  w.SetSuction(true, ToolAt({0.2, -0.5, 0.026}));
  ASSERT_EQ(w.held_name(), "poker");
  w.Update(ToolAt({0.0, -0.5, 0.12}));
  w.SetSuction(false, ToolAt({0.0, -0.5, 0.12}));
  EXPECT_NEAR(w.Get("poker")->bottom_z(), w.Get("box")->wall_m, 1e-9);
}

TEST(WorldTest, ToolPushesABlockSideways) {
  World w({At("blue block", 0.0, -0.5)});
  // The cup at mid height right of the block, moving left in 1 mm steps.
  for (double x = 0.06; x >= -0.03; x -= 0.001) w.Update(ToolAt({x, -0.5, 0.025}));
  EXPECT_LT(w.Get("blue block")->T_world_object.translation().x(), -0.05);
  EXPECT_NEAR(w.Get("blue block")->T_world_object.translation().y(), -0.5, 0.005);
}

TEST(WorldTest, ButtonRegistersAPress) {
  World w({At("button", 0.0, -0.5)});
  w.Update(ToolAt({0.0, -0.5, 0.04}));
  EXPECT_FALSE(w.button_pressed());
  w.Update(ToolAt({0.0, -0.5, 0.025}));
  EXPECT_TRUE(w.button_pressed());
}

TEST(SceneTest, SameSeedSameSceneAndNoOverlap) {
  for (const auto& v : Variations()) {
    if (!v.expressible) continue;
    auto a = BuildScene(v, 7, 3);
    auto b = BuildScene(v, 7, 3);
    ASSERT_TRUE(a.ok()) << v.id << ": " << a.status().ToString();
    ASSERT_EQ(a->objects().size(), b->objects().size());
    for (size_t i = 0; i < a->objects().size(); ++i) {
      EXPECT_TRUE(a->objects()[i].T_world_object.isApprox(b->objects()[i].T_world_object)) << v.id;
    }
    for (size_t i = 0; i < a->objects().size(); ++i) {
      for (size_t j = i + 1; j < a->objects().size(); ++j) {
        const auto& p = a->objects()[i];
        const auto& q = a->objects()[j];
        if (v.family_key == "uncover" && (p.name == "bowl" || q.name == "bowl")) continue;
        EXPECT_FALSE(Overlaps(FootprintOf(p), FootprintOf(q))) << v.id << " " << p.name << " / " << q.name;
      }
    }
  }
  auto v = Variations();
  auto s1 = BuildScene(v[0], 1, 2), s2 = BuildScene(v[0], 2, 2);
  EXPECT_FALSE(s1->objects()[0].T_world_object.isApprox(s2->objects()[0].T_world_object));
}

TEST(RendererTest, KnownBoxAppearsAtExpectedPixelAndDepth) {
  CameraConfig cam;
  cam.name = "test";
  cam.intrinsics = {64, 64, 50.0, 50.0, 32.0, 32.0};
  // Looking straight down from 1 m above the table at (0, -0.5).
  cam.T_base_camera = LookAt({0, -0.5, 1.0}, {0, -0.5, 0}, Eigen::Vector3d::UnitY());
  World w({At("yellow block", 0.0, -0.5)});
  Renderer r(cam);
  RgbdFrame f;
  r.Render(ScenePrimitives(w, nullptr, {}), 0, &f);
  const size_t centre = 32 * 64 + 32;
  EXPECT_NEAR(f.depth_m[centre], 1.0 - 0.04, 1e-6);
  EXPECT_GT(f.rgb[centre * 3 + 0], 150);  // yellow: red and green high, blue low
  EXPECT_GT(f.rgb[centre * 3 + 1], 150);
  EXPECT_LT(f.rgb[centre * 3 + 2], 40);
  // A corner pixel sees the table at 1 m.
  EXPECT_NEAR(f.depth_m[0], 1.0, 0.05);
  // The block spans +-0.02 m at 0.96 m: +-1.04 px around the centre -> pixel 34 is table.
  EXPECT_NEAR(f.depth_m[32 * 64 + 34], 1.0, 1e-6);
}

TEST(RendererTest, DepthNoiseIsSeededAndCanBeTurnedOff) {
  CameraConfig cam = Cell().cameras[0];
  World w({At("oil", 0.0, -0.5)});
  const auto prims = ScenePrimitives(w, nullptr, {});
  RgbdFrame clean, a, b, c;
  Renderer(cam).Render(prims, 1, &clean);
  cam.depth_noise_std_m = 0.002;
  Renderer noisy(cam);
  noisy.Render(prims, 1, &a);
  noisy.Render(prims, 1, &b);
  noisy.Render(prims, 2, &c);
  EXPECT_EQ(a.depth_m, b.depth_m);
  EXPECT_NE(a.depth_m, c.depth_m);
  double sum2 = 0;
  int n = 0;
  for (size_t i = 0; i < clean.depth_m.size(); ++i) {
    if (clean.depth_m[i] <= 0) continue;
    sum2 += std::pow(a.depth_m[i] - clean.depth_m[i], 2);
    ++n;
  }
  ASSERT_GT(n, 1000);
  EXPECT_NEAR(std::sqrt(sum2 / n), 0.002, 0.0003);
  EXPECT_EQ(clean.rgb, a.rgb);
}

TEST(ExpertTest, KeyframesAreTheirOwnDiscretisation) {
  CellConfig cell = Cell();
  auto vars = Variations();
  const VoxelGrid grid = cell.grid();
  const RotationBinner binner = cell.rotation_binner();
  Expert expert(cell);
  for (const auto& v : vars) {
    if (v.family_key != "stack" || !v.expressible) continue;
    auto w = BuildScene(v, 4, 2);
    ASSERT_TRUE(w.ok());
    auto k = expert.Keyframe(v, *w, ToolAt({0, -0.32, 0.42}), v.behaviors[0]);
    ASSERT_TRUE(k.ok()) << k.status().ToString();
    EXPECT_TRUE(k->suction_on);
    auto centre = grid.IndexToCenter(k->action.voxel);
    ASSERT_TRUE(centre.ok());
    EXPECT_TRUE(centre->isApprox(k->T_world_tool.translation()));
    auto q = binner.BinsToQuaternion(k->action.rotation_bins);
    ASSERT_TRUE(q.ok());
    EXPECT_LT(RotationDistanceRad(*q, Eigen::Quaterniond(k->T_world_tool.linear())), 1e-9);
    // The cup lands within the attach window of the block's top.
    const double top = w->Get(v.args[0])->top_z();
    EXPECT_GT(k->T_world_tool.translation().z(), top - 0.006);
    EXPECT_LT(k->T_world_tool.translation().z(), top + 0.008);
  }
}

TEST(SuccessTest, StackNeedsTheBlockOnTop) {
  TaskVariation v;
  v.id = "stack/green_on_pink";
  v.family_key = "stack";
  v.args = {"green block", "pink block"};
  World apart({At("green block", 0.1, -0.5), At("pink block", 0.0, -0.5)});
  EXPECT_FALSE(CheckSuccess(v, apart).success);
  SceneObject g = At("green block", 0.005, -0.5);
  g.T_world_object.translation().z() += 0.04;
  World stacked({g, At("pink block", 0.0, -0.5)});
  EXPECT_TRUE(CheckSuccess(v, stacked).success) << CheckSuccess(v, stacked).reason;
}

// Rotate needs a 45-degree turn; a turn of exactly 45 degrees (nine 5-degree bins) passes even with
// the settled yaw's numerical noise, 40 degrees does not.
TEST(SuccessTest, RotateNeedsAQuarterOfAHalfTurn) {
  TaskVariation v;
  v.id = "rotate/poker";
  v.family_key = "rotate";
  v.args = {"poker"};
  auto turned = [&](double deg) {
    World w({At("poker", 0.0, -0.5, 0.3)});  // records the initial pose
    SceneObject& o = w.mutable_objects()[0];
    o.T_world_object = UprightPose(o.initial_position_m, 0.3 + deg * M_PI / 180);
    return CheckSuccess(v, w);
  };
  EXPECT_FALSE(turned(0.0).success);
  EXPECT_FALSE(turned(40.0).success) << turned(40.0).reason;
  EXPECT_TRUE(turned(45.0 - 4e-4).success) << turned(45.0 - 4e-4).reason;
  EXPECT_TRUE(turned(-90.0).success);
  EXPECT_FALSE(turned(175.0).success);  // the yaw counts modulo a half turn
}

TEST(DynamicsTest, TracksATrajectoryUnderGravity) {
  CellConfig cell = Cell();
  auto core = SimCore::Create(cell, Variations());
  ASSERT_TRUE(core.ok()) << core.status().ToString();
  SimCore& c = **core;
  JointVector target = c.home_q();
  target[0] += 0.5;
  target[1] += 0.2;
  target[5] -= 0.8;
  JointTrajectory tr;
  tr.positions = {c.home_q() + (target - c.home_q()) * 0.5, target};
  tr.time_from_start_s = {0.6, 1.2};
  ASSERT_TRUE(c.SetTrajectory(tr).ok());
  double max_err = 0;
  for (int i = 0; i < 1200; ++i) {
    ASSERT_TRUE(c.Step().ok());
    if (i == 600) max_err = std::max(max_err, (c.Snapshot().q - tr.positions[0]).cwiseAbs().maxCoeff());
  }
  ASSERT_TRUE(c.RunUntilSettled(2.0).ok());
  EXPECT_LT(max_err, 0.01);
  EXPECT_LT((c.Snapshot().q - target).cwiseAbs().maxCoeff(), 1e-3);
  // Holds position when commands stop.
  for (int i = 0; i < 500; ++i) ASSERT_TRUE(c.Step().ok());
  EXPECT_LT((c.Snapshot().q - target).cwiseAbs().maxCoeff(), 1e-3);
}

TEST(DynamicsTest, EmptyTrajectoryStopsAndBadOnesAreRefused) {
  auto core = SimCore::Create(Cell(), Variations());
  ASSERT_TRUE(core.ok()) << core.status().ToString();
  SimCore& c = **core;
  JointTrajectory bad;
  bad.positions = {c.home_q(), c.home_q()};
  bad.time_from_start_s = {1.0, 0.5};
  EXPECT_EQ(c.SetTrajectory(bad).code(), StatusCode::kInvalidArgument);
  bad.time_from_start_s = {0.5, 1.0};
  bad.positions[1][0] = std::nan("");
  EXPECT_EQ(c.SetTrajectory(bad).code(), StatusCode::kInvalidArgument);
  JointTrajectory go;
  JointVector far = c.home_q();
  far[0] += 1.0;
  go.positions = {far};
  go.time_from_start_s = {2.0};
  ASSERT_TRUE(c.SetTrajectory(go).ok());
  for (int i = 0; i < 700; ++i) ASSERT_TRUE(c.Step().ok());
  ASSERT_TRUE(c.SetTrajectory(JointTrajectory{}).ok());
  ASSERT_TRUE(c.RunUntilSettled(2.0).ok());
  const JointVector stopped = c.Snapshot().q;
  EXPECT_GT(stopped[0] - c.home_q()[0], 0.1);
  EXPECT_LT(stopped[0] - c.home_q()[0], 0.9);
  for (int i = 0; i < 500; ++i) ASSERT_TRUE(c.Step().ok());
  EXPECT_LT((c.Snapshot().q - stopped).cwiseAbs().maxCoeff(), 2e-3);
}

// One expressible variation per task family, each on a seed of its own; every variation x 10
// seeds through the bridge is `behact expert-eval`'s job (tools/README.md).
TEST(ExpertTest, SolvesAVariationOfEveryTaskFamilyInProcess) {
  CellConfig cell = Cell();
  auto core = SimCore::Create(cell, Variations());
  ASSERT_TRUE(core.ok()) << core.status().ToString();
  SimCore& c = **core;
  int total = 0, ok = 0;
  std::set<std::string> families;
  for (size_t i = 0; i < c.variations().size(); ++i) {
    const auto& v = c.variations()[i];
    if (!v.expressible || !families.insert(v.task_family).second) continue;
    {
      const uint64_t seed = i;
      ASSERT_TRUE(c.ResetScene(v.id, seed, 2).ok());
      bool executed = true;
      for (const auto& b : v.behaviors) {
        auto k = c.ExpertAction(b);
        ASSERT_TRUE(k.ok()) << v.id << " " << b << ": " << k.status().ToString();
        const Status s = c.ExecuteInProcess(k->T_world_tool, k->suction_on);
        if (!s.ok()) {
          ADD_FAILURE() << v.id << " seed " << seed << " " << b << ": " << s.ToString();
          executed = false;
          break;
        }
      }
      const SuccessResult r = c.CheckSuccess();
      ++total;
      ok += executed && r.success;
      EXPECT_TRUE(r.success) << v.id << " seed " << seed << ": " << r.reason;
    }
  }
  EXPECT_EQ(ok, total);
  EXPECT_GE(families.size(), 8u);
}

}  // namespace
}  // namespace behact::sim
