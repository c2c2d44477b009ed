#include "services/actor/trainer.h"

#include <filesystem>
#include <fstream>
#include <sstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "services/actor/model_internal.h"
#include "services/actor/policy.h"
#include "services/actor/synthetic_scene.h"
#include "services/common/config.h"

namespace behact::actor {
using demos::Episode;
using demos::Keyframe;
namespace {
namespace fs = std::filesystem;

class TrainTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    auto c = LoadCellConfig(ResolveProjectPath("configs/cell.json"));
    ASSERT_TRUE(c.ok());
    root_ = ::testing::TempDir() + "/behact_train_test";
    fs::remove_all(root_);
    SyntheticOptions so;  // 3 behaviors: get red / green / blue box
    so.episodes = 2;
    so.seed = 3;
    ASSERT_TRUE(WriteSyntheticDataset(root_ + "/data", *c, so).ok());
    so.episodes = 1;
    so.seed = 11;
    ASSERT_TRUE(WriteSyntheticDataset(root_ + "/corrections", *c, so).ok());
  }
  TrainOptions Base(const std::string& run) {
    TrainOptions o;
    o.data_dirs = {root_ + "/data"};
    o.preset = "configs/actor_cpu.json";
    o.out_dir = root_ + "/" + run;
    o.threads = 1;
    o.progress = 0;
    o.batch_size = 2;
    o.seed = 5;
    return o;
  }
  /// An overfit run of `preset` on the training keyframes (the "overfits"): no
  /// augmentation, stops once translation accuracy reaches 0.95.
  TrainOptions Overfit(const std::string& name, const std::string& preset, int steps) {
    TrainOptions o = Base(name);
    o.preset = preset;
    o.steps = steps;
    o.augment = false;
    o.validate_on_train = true;
    o.stop_at_accuracy = 0.95;
    return o;
  }
  static std::string root_;
};
std::string TrainTest::root_;

std::string LastLossColumn(const std::string& csv) {
  std::ifstream in(csv);
  std::string line, last;
  while (std::getline(in, line)) last = line;
  return last.substr(0, last.find(',', last.find(',') + 1));
}

// The cpu preset overfits 3 behaviors x 2 scenes. Validation here is on the training keyframes
// (the "overfits"). Without augmentation: with it on, 800 steps (a minute here) stay at
// chance (0.33); the augmented path is exercised by the resume test below and by
// AugmentationKeepsTheTargetOnItsObject.
TEST_F(TrainTest, CpuPresetOverfitsThreeBehaviors) {
  TrainOptions o = Overfit("overfit", "configs/actor_cpu.json", 600);
  std::ostringstream log;
  auto r = Train(o, log);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_GE(r->val_translation_acc, 0.95) << log.str();
  EXPECT_EQ(r->val_samples, 6);
  EXPECT_TRUE(fs::exists(o.out_dir + "/model.pt"));
  EXPECT_TRUE(fs::exists(o.out_dir + "/curve.csv"));
  EXPECT_TRUE(fs::exists(o.out_dir + "/curve.png"));
  EXPECT_TRUE(fs::exists(o.out_dir + "/report.json"));
  std::cerr << "overfit: steps=" << r->steps << " val_translation_acc=" << r->val_translation_acc
            << " ms_per_step=" << r->ms_per_step << "\n";
}

// The C2FARM-BC-style baseline through the same trainer: both levels and the heads overfit the
// same 6 keyframes; validation runs the level-1 argmax -> level-2 box path of inference. With the
// tool pose in its conditioning vector (the preset's tool_state) it got there at step 600 here,
// against 300 without: the budget is 800 (the run stops once it is there).
TEST_F(TrainTest, C2farmPresetOverfitsThreeBehaviors) {
  TrainOptions o = Overfit("overfit_c2farm", "configs/actor_c2farm.json", 800);
  std::ostringstream log;
  auto r = Train(o, log);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_GE(r->val_translation_acc, 0.95) << log.str();
  auto cell = LoadCellConfig(ResolveProjectPath("configs/cell.json"));
  auto p = Policy::Load(o.out_dir, *cell);
  ASSERT_TRUE(p.ok()) << p.status().ToString();
  EXPECT_EQ((*p)->config().architecture, "c2farm");
  std::cerr << "c2farm overfit: steps=" << r->steps << " val_translation_acc=" << r->val_translation_acc
            << " val_rotation_acc=" << r->val_rotation_acc << " ms_per_step=" << r->ms_per_step
            << " params=" << (*p)->parameter_count() << " gflops_per_sample=" << (*p)->forward_flops_per_sample() / 1e9
            << "\n";
}

// The cpu preset's anchor loss (object_prior_get_loss) teaches the object prior's anchor map to
// find the named object: after training on "get <colour> box" keyframes, the anchor of each lies
// on that box, nearer its top than any other box's. (Untrained, the zero map puts it at the mean
// of all the occupied voxels, between the boxes; trained as here without the loss, 4 of the 6
// anchors were 12-33 cm off.)
TEST_F(TrainTest, AnchorLossLocatesTheNamedObject) {
  TrainOptions o = Base("anchor");
  o.steps = 300;
  o.augment = false;
  o.validate_on_train = true;
  std::ostringstream log;
  auto r = Train(o, log);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  auto cell = LoadCellConfig(ResolveProjectPath("configs/cell.json"));
  auto p = Policy::Load(o.out_dir, *cell);
  ASSERT_TRUE(p.ok()) << p.status().ToString();
  PolicyImpl& impl = *(*p)->impl();
  ASSERT_TRUE(impl.net && impl.config.object_prior && impl.config.object_prior_get_loss > 0);
  impl.net->keep_anchor = true;
  auto episodes = demos::LoadDataset(root_ + "/data");
  ASSERT_TRUE(episodes.ok());
  int checked = 0;
  for (const Episode& ep : *episodes) {
    for (const Keyframe& k : ep.keyframes) {
      SCOPED_TRACE(ep.name + " " + k.behavior);
      auto pred = (*p)->Predict({{&k.observation, k.behavior}});
      ASSERT_TRUE(pred[0].ok()) << pred[0].status().ToString();
      ASSERT_TRUE(impl.net->last_anchor.defined());
      const Eigen::Vector2d anchor = impl.net->LastAnchorM(0, cell->bounds).head<2>();
      auto xy_to = [&](const Keyframe& other) {
        return (anchor - other.target.T_base_tool.translation().head<2>()).norm();
      };
      // The boxes are 5-8 cm wide and at least 3 cm apart.
      EXPECT_LT(xy_to(k), 0.03) << log.str();
      for (const Keyframe& other : ep.keyframes) {
        if (&other != &k) {
          EXPECT_LT(xy_to(k), xy_to(other));
        }
      }
      ++checked;
    }
  }
  EXPECT_EQ(checked, 6);
}

// Same seed -> same run, also when interrupted and resumed; then HG-DAgger corrections continue
// the same run from its last checkpoint.
TEST_F(TrainTest, ResumeIsRepeatableAndCorrectionsContinue) {
  std::ostringstream log;
  TrainOptions a = Base("straight");
  a.steps = 4;
  ASSERT_TRUE(Train(a, log).ok()) << log.str();
  TrainOptions b = Base("resumed");
  b.steps = 2;
  ASSERT_TRUE(Train(b, log).ok());
  b.steps = 4;
  b.resume = true;
  ASSERT_TRUE(Train(b, log).ok());
  EXPECT_EQ(LastLossColumn(a.out_dir + "/curve.csv"), LastLossColumn(b.out_dir + "/curve.csv"));

  TrainOptions d = Base("resumed");
  d.data_dirs.clear();
  d.append_corrections = root_ + "/corrections";
  d.extra_steps = 2;
  auto r = Train(d, log);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->steps, 6);
  EXPECT_EQ(r->train_samples + r->val_samples > 6, true);
  EXPECT_TRUE(fs::exists(b.out_dir + "/corrections/set000/index.json"));
  auto cell = LoadCellConfig(ResolveProjectPath("configs/cell.json"));
  auto p = Policy::Load(b.out_dir, *cell);
  ASSERT_TRUE(p.ok());
  EXPECT_EQ((*p)->training_steps(), 6);

  // A corrupt checkpoint is a clear error, not a crash.
  { std::ofstream(b.out_dir + "/model.pt", std::ios::binary | std::ios::trunc) << "garbage"; }
  TrainOptions e = Base("resumed");
  e.resume = true;
  e.steps = 8;
  auto bad = Train(e, log);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("corrupt checkpoint"), std::string::npos) << bad.status().message();
}

}  // namespace
}  // namespace behact::actor
