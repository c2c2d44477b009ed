#include "services/actor/trainer.h"

#include <filesystem>
#include <fstream>
#include <numeric>
#include <random>
#include <sstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "services/actor/policy.h"
#include "services/actor/policy_impl.h"
#include "services/actor/synthetic_scene.h"
#include "services/common/config.h"

namespace behact::actor {
using demos::Episode;
using demos::Keyframe;
namespace {
namespace fs = std::filesystem;

// Presets made for these tests: the shipped presets' structure with small grids and widths, so
// that every case takes seconds on one core. The cases assert that learning happens within a
// fixed small budget of steps, not that a threshold is reached eventually.
constexpr char kTinyPreset[] = "services/actor/testdata/actor_tiny.json";
constexpr char kTinyC2farmPreset[] = "services/actor/testdata/actor_tiny_c2farm.json";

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
    so.behaviors = {"get red box", "get purple box"};  // "purple" is in neither set above
    so.seed = 13;
    ASSERT_TRUE(WriteSyntheticDataset(root_ + "/new_word", *c, so).ok());
  }
  TrainOptions Base(const std::string& run) {
    TrainOptions o;
    o.data_dirs = {root_ + "/data"};
    o.preset = kTinyPreset;
    o.out_dir = root_ + "/" + run;
    o.threads = 1;
    o.progress = 0;
    o.batch_size = 2;
    o.seed = 5;
    return o;
  }
  /// `steps` steps of `preset` on the 6 training keyframes, validated on them, without
  /// augmentation: an overfit.
  TrainOptions Overfit(const std::string& name, const std::string& preset, int steps) {
    TrainOptions o = Base(name);
    o.preset = preset;
    o.steps = steps;
    o.augment = false;
    o.validate_on_train = true;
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

/// The loss column of curve.csv, one value per step.
std::vector<double> Losses(const std::string& csv) {
  std::ifstream in(csv);
  std::string line;
  std::getline(in, line);  // header
  std::vector<double> out;
  while (std::getline(in, line)) {
    const size_t a = line.find(',');
    out.push_back(std::stod(line.substr(a + 1, line.find(',', a + 1) - a - 1)));
  }
  return out;
}

/// Mean of the first and of the last `n` losses.
std::pair<double, double> FirstAndLastLoss(const std::vector<double>& l, size_t n) {
  if (l.size() < 2 * n) return {0, 0};
  return {std::accumulate(l.begin(), l.begin() + long(n), 0.0) / double(n),
          std::accumulate(l.end() - long(n), l.end(), 0.0) / double(n)};
}

// A policy that ignores the instruction puts all three behaviors of a scene on one box: at most 2
// of the 6 keyframes (chance for the translation). Learning must take it well above that.
constexpr double kAboveChance = 4.0 / 6.0;

// The perceiver (the cpu preset's features, tiny) learns 3 behaviors x 2 scenes: the loss falls
// by a clear factor and the translation gets the instructed box on the training keyframes. The
// run writes its checkpoint, curve and report.
TEST_F(TrainTest, PerceiverLearnsThreeBehaviors) {
  TrainOptions o = Overfit("overfit", kTinyPreset, 100);
  std::ostringstream log;
  auto r = Train(o, log);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->steps, 100);
  EXPECT_EQ(r->val_samples, 6);
  const auto losses = Losses(o.out_dir + "/curve.csv");
  ASSERT_EQ(losses.size(), 100u);
  const auto [first, last] = FirstAndLastLoss(losses, 10);
  EXPECT_LT(last, first / 4) << log.str();
  EXPECT_GE(r->val_translation_acc, kAboveChance) << log.str();
  EXPECT_TRUE(fs::exists(o.out_dir + "/model.pt"));
  EXPECT_TRUE(fs::exists(o.out_dir + "/curve.png"));
  EXPECT_TRUE(fs::exists(o.out_dir + "/report.json"));
  std::cerr << "perceiver: loss " << first << " -> " << last << " val_translation_acc=" << r->val_translation_acc
            << " ms_per_step=" << r->ms_per_step << "\n";
}

// The C2FARM-BC-style baseline through the same trainer: both levels and the heads learn the same
// 6 keyframes; validation runs the level-1 argmax -> level-2 box path of inference.
TEST_F(TrainTest, C2farmLearnsThreeBehaviors) {
  TrainOptions o = Overfit("overfit_c2farm", kTinyC2farmPreset, 120);
  std::ostringstream log;
  auto r = Train(o, log);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  const auto [first, last] = FirstAndLastLoss(Losses(o.out_dir + "/curve.csv"), 10);
  EXPECT_LT(last, first / 4) << log.str();
  EXPECT_GE(r->val_translation_acc, kAboveChance) << log.str();
  auto cell = LoadCellConfig(ResolveProjectPath("configs/cell.json"));
  auto p = Policy::Load(o.out_dir, *cell);
  ASSERT_TRUE(p.ok()) << p.status().ToString();
  EXPECT_EQ((*p)->config().architecture, "c2farm");
  std::cerr << "c2farm: loss " << first << " -> " << last << " val_translation_acc=" << r->val_translation_acc
            << " val_rotation_acc=" << r->val_rotation_acc << " ms_per_step=" << r->ms_per_step
            << " params=" << (*p)->parameter_count() << "\n";
}

// The anchor loss (object_prior_get_loss) teaches the object prior's anchor map to find the named
// object: after training on "get <colour> box" keyframes, the anchor of each lies on that box,
// nearer its top than any other box's. Untrained, the zero map puts it at the mean of all the
// occupied voxels, between the boxes.
TEST_F(TrainTest, AnchorLossLocatesTheNamedObject) {
  TrainOptions o = Overfit("anchor", kTinyPreset, 100);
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
  d.append_corrections = {root_ + "/corrections"};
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

TEST_F(TrainTest, ContinuingOnANewWordGrowsTheVocabularyAndKeepsTheOldIds) {
  std::ostringstream log;
  TrainOptions a = Base("vocabulary");
  a.steps = 2;
  ASSERT_TRUE(Train(a, log).ok()) << log.str();
  auto cell = LoadCellConfig(ResolveProjectPath("configs/cell.json"));
  ASSERT_TRUE(cell.ok());
  auto before = Policy::Load(a.out_dir, *cell);
  ASSERT_TRUE(before.ok()) << before.status().ToString();
  TextEncoder& old_text = *(*before)->impl()->text;
  auto refused = old_text.Encode("get purple box");
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.status().message().find("unknown word 'purple'"), std::string::npos) << refused.status().message();
  auto red_before = old_text.Encode("get red box");
  ASSERT_TRUE(red_before.ok());
  const std::vector<std::string> old_vocab = dynamic_cast<TokenTextEncoder&>(old_text).vocab();

  TrainOptions d = Base("vocabulary");
  d.data_dirs.clear();
  d.append_corrections = {root_ + "/new_word"};
  d.extra_steps = 2;
  d.learning_rate = 3e-4;
  auto r = Train(d, log);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  auto run = LoadJsonFile(a.out_dir + "/run.json");
  ASSERT_TRUE(run.ok());
  EXPECT_DOUBLE_EQ((*run)["learning_rate"].get<double>(), 3e-4);
  auto after = Policy::Load(a.out_dir, *cell);
  ASSERT_TRUE(after.ok()) << after.status().ToString();
  auto& new_text = dynamic_cast<TokenTextEncoder&>(*(*after)->impl()->text);
  std::vector<std::string> expected = old_vocab;
  expected.push_back("purple");
  EXPECT_EQ(new_text.vocab(), expected);
  auto red_after = new_text.Encode("get red box");
  ASSERT_TRUE(red_after.ok());
  EXPECT_TRUE(torch::equal(*red_before, *red_after));
  EXPECT_TRUE(new_text.Encode("get purple box").ok());
  EXPECT_FALSE(new_text.Encode("get orange box").ok());  // still a closed vocabulary
  EXPECT_EQ((*after)->training_steps(), 4);
  // The grown model serves the new instruction and still refuses a word it never trained on.
  SyntheticOptions so;
  std::vector<Eigen::Vector3d> tops;
  const Observation obs = RenderSyntheticScene(*cell, so, 7, &tops);
  auto predictions = (*after)->Predict({{&obs, "get purple box"}, {&obs, "get orange box"}});
  ASSERT_EQ(predictions.size(), 2u);
  EXPECT_TRUE(predictions[0].ok()) << predictions[0].status().ToString();
  EXPECT_FALSE(predictions[1].ok());
}

TEST(WeightedSamplerTest, CorrectionsAreDrawnWeightTimesAsOften) {
  // 10 base keyframes (weight 1) and 2 corrections (weight 4): a correction is drawn 4 times as
  // often as a base keyframe, the corrections together 8/18 of the draws.
  std::vector<double> w(10, 1.0);
  w.push_back(4.0);
  w.push_back(4.0);
  auto s = WeightedSampler::Create(w);
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  std::mt19937_64 rng(7);
  std::vector<int> counts(w.size(), 0);
  const int draws = 180000;
  for (int i = 0; i < draws; ++i) ++counts[s->Draw(rng)];
  const double base = double(std::accumulate(counts.begin(), counts.begin() + 10, 0)) / 10.0;
  for (size_t i = 10; i < w.size(); ++i) EXPECT_NEAR(double(counts[i]) / base, 4.0, 0.15) << i;
  for (size_t i = 0; i < 10; ++i) EXPECT_NEAR(double(counts[i]) / (draws / 18.0), 1.0, 0.05) << i;
  EXPECT_NEAR(double(counts[10] + counts[11]) / draws, 8.0 / 18.0, 0.01);
}

TEST(WeightedSamplerTest, EqualWeightsDrawAsTheUniformPick) {
  auto s = WeightedSampler::Create(std::vector<double>(13, 2.5));
  ASSERT_TRUE(s.ok());
  std::mt19937_64 a(3), b(3);
  std::uniform_int_distribution<size_t> pick(0, 12);
  for (int i = 0; i < 1000; ++i) ASSERT_EQ(s->Draw(a), pick(b));
}

TEST(WeightedSamplerTest, RefusesWeightsThatAreNotPositive) {
  EXPECT_EQ(WeightedSampler::Create({}).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(WeightedSampler::Create({1.0, 0.0}).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(WeightedSampler::Create({1.0, -2.0}).status().code(), StatusCode::kInvalidArgument);
  TrainOptions o;
  o.out_dir = ::testing::TempDir() + "/behact_weight_refused";
  o.correction_weight = 0;
  std::ostringstream log;
  auto r = Train(o, log);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("--correction-weight"), std::string::npos) << r.status().message();
}

}  // namespace
}  // namespace behact::actor
