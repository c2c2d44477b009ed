#include "services/actor/policy.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <thread>
#include <vector>

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <torch/script.h>

#include "behact/v1/actor.grpc.pb.h"
#include "services/actor/actor_service.h"
#include "services/actor/checkpoint.h"
#include "services/actor/policy_impl.h"
#include "services/actor/synthetic_scene.h"
#include "services/common/config.h"
#include "services/wire/wire.h"

namespace behact::actor {
namespace {

ActorConfig TinyConfig() {
  ActorConfig c;
  c.name = "tiny";
  c.grid_dims = 20;
  c.patch = 5;
  c.stem_channels = 8;
  c.patch_dim = 16;
  c.proprio_dim = 8;
  c.num_latents = 16;
  c.latent_dim = 32;
  c.depth = 1;
  c.heads = 2;
  c.up_channels = 8;
  c.head_hidden = 32;
  c.text.tokens = 4;
  c.text.dim = 16;
  return c;
}

// TinyConfig with FiLM and a 2-level refinement U-Net, as the shipped cpu preset has.
ActorConfig TinyUNetConfig() {
  ActorConfig c = TinyConfig();
  c.refine_channels = 4;
  c.refine_levels = 2;
  c.film = true;
  return c;
}

ActorConfig TinyC2farmConfig() {
  ActorConfig c = TinyConfig();
  c.name = "tiny_c2farm";
  c.architecture = "c2farm";
  c.c2f_grid = 16;
  c.c2f_channels = 4;
  return c;
}

class PolicyTest : public ::testing::Test {
 protected:
  void SetUp() override {
    Policy::SetThreads(1);
    auto c = LoadCellConfig(ResolveProjectPath("configs/cell.json"));
    ASSERT_TRUE(c.ok());
    cell_ = *c;
    std::vector<Eigen::Vector3d> tops;
    obs_ = RenderSyntheticScene(cell_, SyntheticOptions{}, 5, &tops);
    dir_ = ::testing::TempDir() + "/behact_policy_test";
    std::filesystem::create_directories(dir_);
  }
  std::unique_ptr<Policy> Make(const ActorConfig& c) {
    auto p = Policy::Create(c, cell_, {"get red box", "get blue box"}, 3);
    EXPECT_TRUE(p.ok()) << p.status().ToString();
    return p.ok() ? std::move(*p) : nullptr;
  }
  /// A policy of config `c` predicts a batch, saves to `name`, loads back with `c` (checked by
  /// `same_config`) and predicts the same voxel.
  void ExpectPredictsAndRoundTrips(const ActorConfig& c, const std::string& name,
                                   const std::function<bool(const ActorConfig&)>& same_config) {
    auto p = Make(c);
    ASSERT_TRUE(p);
    auto r = p->Predict({{&obs_, "get blue box"}, {&obs_, "get red box"}});
    ASSERT_TRUE(r[0].ok()) << r[0].status().ToString();
    ASSERT_TRUE(r[1].ok()) << r[1].status().ToString();
    const std::string path = dir_ + "/" + name;
    ASSERT_TRUE(p->Save(path).ok());
    auto q = Policy::Load(path, cell_);
    ASSERT_TRUE(q.ok()) << q.status().ToString();
    EXPECT_TRUE(same_config((*q)->config()));
    auto r2 = (*q)->Predict({{&obs_, "get blue box"}});
    ASSERT_TRUE(r2[0].ok());
    EXPECT_EQ(r2[0]->action.voxel, r[0]->action.voxel);
  }
  CellConfig cell_;
  Observation obs_;
  std::string dir_;
};

TEST_F(PolicyTest, PredictsOnTheCellGridAndFailsBadItemsAlone) {
  auto p = Make(TinyConfig());
  ASSERT_TRUE(p);
  Observation bad = obs_;
  bad.frames[0].depth_m.resize(10);
  Observation empty = obs_;
  std::fill(empty.frames[0].depth_m.begin(), empty.frames[0].depth_m.end(), 0.f);
  auto r = p->Predict({{&obs_, "get red box"},
                       {&bad, "get red box"},
                       {&obs_, "get purple box"},
                       {&empty, "get red box"},
                       {&obs_, "get blue box"}});
  ASSERT_EQ(r.size(), 5u);
  ASSERT_TRUE(r[0].ok()) << r[0].status().ToString();
  EXPECT_EQ(r[1].status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(r[2].status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(r[2].status().message().find("unknown word 'purple'"), std::string::npos) << r[2].status().message();
  EXPECT_EQ(r[3].status().code(), StatusCode::kInvalidArgument);
  ASSERT_TRUE(r[4].ok());
  const VoxelGrid cell_grid = cell_.grid();
  EXPECT_TRUE(cell_grid.IsValidIndex(r[0]->action.voxel));
  Eigen::Vector3i again;
  ASSERT_TRUE(cell_grid.TryPointToIndex(r[0]->position_m, &again));
  EXPECT_EQ(again, r[0]->action.voxel);
  EXPECT_GT(p->forward_flops_per_sample(), 0);
}

// With two threads a batch's rows run in chunks on both threads (RowParallel); every item must
// get what it gets alone, also around a failed item that shifts the rows.
TEST_F(PolicyTest, BatchRowsSplitOverThreadsMatchItemsAlone) {
  auto p = Make(TinyUNetConfig());
  ASSERT_TRUE(p);
  Observation bad = obs_;
  bad.frames[0].depth_m.resize(10);
  std::vector<Eigen::Vector3d> tops;
  const Observation other = RenderSyntheticScene(cell_, SyntheticOptions{}, 6, &tops);
  const std::vector<PredictInput> batch = {{&obs_, "get red box"},
                                           {&bad, "get red box"},
                                           {&obs_, "get blue box"},
                                           {&other, "get red box"},
                                           {&other, "get blue box"}};
  Policy::SetThreads(2);
  PredictTiming timing;
  const auto together = p->Predict(batch, &timing);
  Policy::SetThreads(1);
  EXPECT_EQ(timing.batch, 4);
  ASSERT_EQ(together.size(), batch.size());
  EXPECT_EQ(together[1].status().code(), StatusCode::kInvalidArgument);
  for (size_t i : {0u, 2u, 3u, 4u}) {
    const auto alone = p->Predict({batch[i]});
    ASSERT_TRUE(together[i].ok() && alone[0].ok()) << i;
    EXPECT_EQ(together[i]->action.voxel, alone[0]->action.voxel) << i;
    EXPECT_EQ(together[i]->action.rotation_bins, alone[0]->action.rotation_bins) << i;
    EXPECT_EQ(together[i]->action.suction_on, alone[0]->action.suction_on) << i;
    EXPECT_NEAR(together[i]->translation_confidence, alone[0]->translation_confidence, 1e-5) << i;
    EXPECT_NEAR(together[i]->rotation_confidence, alone[0]->rotation_confidence, 1e-5) << i;
  }
}

// One item with two threads splits its matrix products' rows and the last convolution's grid
// slices over both; it must get what it gets on one thread.
TEST_F(PolicyTest, OneItemOnTwoThreadsMatchesOneThread) {
  ActorConfig c = TinyUNetConfig();
  c.grid_dims = 40;       // 512 tokens: enough rows for the token-wise products to split too
  c.refine_channels = 8;  // the last convolution's own kernel, where the CPU has AVX2
  auto p = Make(c);
  ASSERT_TRUE(p);
  for (const char* instruction : {"get red box", "get blue box"}) {
    Policy::SetThreads(2);
    const auto two = p->Predict({{&obs_, instruction}});
    Policy::SetThreads(1);
    const auto one = p->Predict({{&obs_, instruction}});
    ASSERT_TRUE(two[0].ok()) << two[0].status().ToString();
    ASSERT_TRUE(one[0].ok()) << one[0].status().ToString();
    EXPECT_EQ(two[0]->action.voxel, one[0]->action.voxel) << instruction;
    EXPECT_EQ(two[0]->action.rotation_bins, one[0]->action.rotation_bins) << instruction;
    EXPECT_EQ(two[0]->action.suction_on, one[0]->action.suction_on) << instruction;
    EXPECT_NEAR(two[0]->translation_confidence, one[0]->translation_confidence, 1e-5) << instruction;
    EXPECT_NEAR(two[0]->rotation_confidence, one[0]->rotation_confidence, 1e-5) << instruction;
  }
}

// kLocalMean: the softmax-weighted mean of the best voxel's and its in-grid neighbours' centres;
// voxels two or more away count for nothing however close their logit is to the best one.
TEST(TranslationDecodeTest, LocalMeanWeighsTheBestVoxelsNeighbourhood) {
  SceneBounds b;
  b.min_m = Eigen::Vector3d::Zero();
  b.max_m = Eigen::Vector3d::Constant(4.0);
  const VoxelGrid grid(b, 4);  // 1 m voxels
  std::vector<float> q(size_t(grid.num_voxels()), -1e9f);
  const int64_t best = grid.FlatIndex({1, 1, 1});
  q[size_t(best)] = 0.f;
  q[size_t(grid.FlatIndex({2, 1, 1}))] = 0.f;                   // as likely as the best: halfway
  q[size_t(grid.FlatIndex({1, 0, 1}))] = float(std::log(0.5));  // half as likely: pulls y down
  q[size_t(grid.FlatIndex({3, 3, 3}))] = -0.1f;                 // not a neighbour
  const Eigen::Vector3d argmax = DecodeTranslation(grid, q.data(), best, TranslationDecode::kArgmax);
  EXPECT_TRUE(argmax.isApprox(Eigen::Vector3d(1.5, 1.5, 1.5))) << argmax.transpose();
  const Eigen::Vector3d mean = DecodeTranslation(grid, q.data(), best, TranslationDecode::kLocalMean);
  // Weights 1, 1, 0.5 on x = 1.5, 2.5, 1.5 and y = 1.5, 1.5, 0.5.
  EXPECT_NEAR(mean.x(), (1.5 + 2.5 + 0.75) / 2.5, 1e-6);
  EXPECT_NEAR(mean.y(), (1.5 + 1.5 + 0.25) / 2.5, 1e-6);
  EXPECT_NEAR(mean.z(), 1.5, 1e-6);
  // At a corner only the 8 in-grid voxels count: a flat map gives their centroid.
  std::vector<float> flat(size_t(grid.num_voxels()), 0.f);
  const Eigen::Vector3d corner = DecodeTranslation(grid, flat.data(), 0, TranslationDecode::kLocalMean);
  EXPECT_TRUE(corner.isApprox(Eigen::Vector3d(1.0, 1.0, 1.0))) << corner.transpose();
  EXPECT_EQ(*ParseTranslationDecode("argmax"), TranslationDecode::kArgmax);
  EXPECT_EQ(*ParseTranslationDecode("local_mean"), TranslationDecode::kLocalMean);
  EXPECT_EQ(ParseTranslationDecode("mean").status().code(), StatusCode::kInvalidArgument);
}

// The decode choice moves only the position: the same voxel, rotation and suction, and the local
// mean stays within one voxel of the argmax centre.
TEST_F(PolicyTest, TranslationDecodeMovesOnlyThePosition) {
  auto p = Make(TinyConfig());
  ASSERT_TRUE(p);
  EXPECT_EQ(p->translation_decode(), TranslationDecode::kLocalMean);
  auto mean = p->Predict({{&obs_, "get red box"}});
  p->set_translation_decode(TranslationDecode::kArgmax);
  auto argmax = p->Predict({{&obs_, "get red box"}});
  ASSERT_TRUE(mean[0].ok() && argmax[0].ok());
  EXPECT_EQ(mean[0]->actor_voxel, argmax[0]->actor_voxel);
  EXPECT_EQ(mean[0]->action.rotation_bins, argmax[0]->action.rotation_bins);
  EXPECT_EQ(mean[0]->action.suction_on, argmax[0]->action.suction_on);
  const VoxelGrid actor_grid(cell_.bounds, p->config().actor_grid_dims());
  EXPECT_TRUE(argmax[0]->position_m.isApprox(*actor_grid.IndexToCenter(argmax[0]->actor_voxel)));
  const Eigen::Vector3d d = (mean[0]->position_m - argmax[0]->position_m).cwiseAbs();
  EXPECT_TRUE((d.array() <= actor_grid.voxel_size_m().array()).all()) << d.transpose();
}

TEST_F(PolicyTest, RefinementUNetPredictsAndRoundTrips) {
  const ActorConfig c = TinyUNetConfig();
  ASSERT_TRUE(c.Validate().ok());
  auto p = Make(c);
  ASSERT_TRUE(p);
  auto r = p->Predict({{&obs_, "get red box"}, {&obs_, "get blue box"}});
  ASSERT_TRUE(r[0].ok() && r[1].ok());
  EXPECT_TRUE(cell_.grid().IsValidIndex(r[0]->action.voxel));
  const std::string path = dir_ + "/unet.pt";
  ASSERT_TRUE(p->Save(path).ok());
  auto q = Policy::Load(path, cell_);
  ASSERT_TRUE(q.ok()) << q.status().ToString();
  EXPECT_EQ((*q)->config().refine_levels, 2);
  auto r2 = (*q)->Predict({{&obs_, "get red box"}});
  ASSERT_TRUE(r2[0].ok());
  EXPECT_EQ(r2[0]->action.voxel, r[0]->action.voxel);
  ActorConfig odd = c;
  odd.refine_levels = 3;  // three halvings need a grid divisible by 8; the tiny grid (20) is not
  ASSERT_NE(odd.grid_dims % 8, 0);
  EXPECT_FALSE(odd.Validate().ok());
}

// The tool-state preset reads the tool pose from the joint positions: an observation without
// them (or with a non-finite one) fails alone with a clear reason; moving the arm changes the
// input, so the prediction's scores change; the flag survives a checkpoint.
TEST_F(PolicyTest, ToolStateNeedsJointPositionsAndReadsThem) {
  ActorConfig c = TinyUNetConfig();
  c.tool_state = true;
  ASSERT_EQ(c.proprio_inputs(), kToolStateInputs);
  auto p = Make(c);
  ASSERT_TRUE(p);
  Observation no_joints = obs_;
  no_joints.joint_positions_rad.clear();
  Observation nan_joint = obs_;
  nan_joint.joint_positions_rad[2] = std::nan("");
  Observation moved = obs_;
  moved.joint_positions_rad[0] += 0.6;
  auto r = p->Predict(
      {{&obs_, "get red box"}, {&no_joints, "get red box"}, {&nan_joint, "get red box"}, {&moved, "get red box"}});
  ASSERT_TRUE(r[0].ok()) << r[0].status().ToString();
  EXPECT_EQ(r[1].status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(r[1].status().message().find("0 joint positions"), std::string::npos) << r[1].status().message();
  EXPECT_EQ(r[2].status().code(), StatusCode::kInvalidArgument);
  ASSERT_TRUE(r[3].ok());
  EXPECT_NE(r[0]->translation_confidence, r[3]->translation_confidence);
  const std::string path = dir_ + "/tool_state.pt";
  ASSERT_TRUE(p->Save(path).ok());
  auto q = Policy::Load(path, cell_);
  ASSERT_TRUE(q.ok()) << q.status().ToString();
  EXPECT_TRUE((*q)->config().tool_state);
  auto r2 = (*q)->Predict({{&moved, "get red box"}});
  ASSERT_TRUE(r2[0].ok());
  EXPECT_EQ(r2[0]->action.voxel, r[3]->action.voxel);
  EXPECT_FLOAT_EQ(r2[0]->translation_confidence, r[3]->translation_confidence);
  // Suction-only presets ignore the joint positions.
  auto plain = Make(TinyUNetConfig());
  ASSERT_TRUE(plain);
  EXPECT_TRUE(plain->Predict({{&no_joints, "get red box"}})[0].ok());
}

// tool_prior needs tool_state and starts flat; made sharp, it puts the translation argmax at the
// tool tip plus its mean, whatever the scene's Q map says.
TEST_F(PolicyTest, ToolPriorPeaksAtTheToolPlusItsMean) {
  ActorConfig c = TinyUNetConfig();
  c.tool_prior = true;
  EXPECT_FALSE(c.Validate().ok());
  c.tool_state = true;
  ASSERT_TRUE(c.Validate().ok()) << c.Validate().ToString();
  ExpectPredictsAndRoundTrips(c, "tool_prior.pt", [](const ActorConfig& l) { return l.tool_prior; });

  auto p = Make(c);
  ASSERT_TRUE(p);
  auto& head = p->impl()->net->tool_prior;
  ASSERT_TRUE(head);
  EXPECT_EQ(head->weight.abs().sum().item<float>(), 0.f);
  // A recorded pose with the tool at (0.11, -0.62, 0.09) m, inside the bounds.
  Observation o = obs_;
  o.joint_positions_rad = {1.5305, -1.0936, 1.7200, -2.1972, -1.5708, 3.1013};
  auto voxel_for_mean = [&](double mean_x, double mean_z) {
    {
      torch::NoGradGuard no_grad;
      head->bias.zero_();
      head->bias[0] = mean_x / 4;  // the head's outputs are scaled by 4 (kPriorGain)
      head->bias[2] = mean_z / 4;
      head->bias.narrow(0, 3, 3).fill_(10.0);  // sharpness at its cap
    }
    auto r = p->Predict({{&o, "get red box"}});
    EXPECT_TRUE(r[0].ok()) << r[0].status().ToString();
    return r[0].ok() ? r[0]->actor_voxel : Eigen::Vector3i(-1, -1, -1);
  };
  // The tiny grid has 20 voxels per axis: a voxel is 0.1 in the normalised coordinates.
  const Eigen::Vector3i at_tool = voxel_for_mean(0.0, 0.0);
  EXPECT_EQ(voxel_for_mean(0.2, 0.0), at_tool + Eigen::Vector3i(2, 0, 0));
  EXPECT_EQ(voxel_for_mean(0.0, 0.3), at_tool + Eigen::Vector3i(0, 0, 3));
}

// object_prior needs the refinement features and starts flat, its anchor map at zero; made sharp,
// it puts the translation argmax at the anchor plus its mean. With a zero map the anchor is the
// centroid of the occupied voxels, here a single one, then two; anchor logits that favour one of
// the two move the anchor there.
TEST_F(PolicyTest, ObjectPriorPeaksAtTheLocatedObjectPlusItsMean) {
  ActorConfig c = TinyConfig();
  c.refine_channels = 0;
  c.object_prior = true;
  EXPECT_FALSE(c.Validate().ok());
  c = TinyUNetConfig();
  c.object_prior = true;
  c.object_prior_get_loss = -1;
  EXPECT_FALSE(c.Validate().ok());
  c.object_prior_get_loss = 0.5;  // a training weight, kept in the checkpoint
  ASSERT_TRUE(c.Validate().ok()) << c.Validate().ToString();
  ExpectPredictsAndRoundTrips(c, "object_prior.pt", [&](const ActorConfig& l) {
    return l.object_prior && l.object_prior_get_loss == c.object_prior_get_loss;
  });

  torch::manual_seed(3);
  ActorNet net(c, c.text.tokens, c.text.dim, /*vocab=*/10, /*bins=*/72);
  net->eval();
  ASSERT_TRUE(net->object_prior);
  torch::nn::Linear& m = net->object_readout;
  ASSERT_TRUE(m);
  EXPECT_EQ(net->object_prior->weight.abs().sum().item<float>() + m->weight.abs().sum().item<float>(), 0.f);
  const int64_t D = c.grid_dims, N = D * D * D;
  auto flat = [&](int x, int y, int z) { return (int64_t(x) * D + y) * D + z; };
  auto voxels = torch::zeros({1, N, 10});
  voxels[0][flat(6, 7, 3)][9] = 1.f;  // one occupied voxel
  const auto suction = torch::zeros({1, c.proprio_inputs()});
  const auto text = torch::ones({1, c.text.tokens}, torch::kInt64);
  torch::NoGradGuard no_grad;
  auto argmax_for_mean = [&](double mean_x, double mean_z) {
    net->object_prior->bias.zero_();
    net->object_prior->bias[0] = mean_x / 4;  // scaled by 4 (kPriorGain), as tool_prior
    net->object_prior->bias[2] = mean_z / 4;
    net->object_prior->bias.narrow(0, 3, 3).fill_(10.0);  // sharpness at its cap
    return net->forward(voxels, suction, text).translation.argmax(1).item<int64_t>();
  };
  // A voxel of the 20^3 grid is 0.1 in the normalised coordinates.
  EXPECT_EQ(argmax_for_mean(0.0, 0.0), flat(6, 7, 3));
  EXPECT_EQ(argmax_for_mean(0.2, 0.3), flat(8, 7, 6));
  // A second occupied voxel: the zero map puts the anchor half way between the two.
  voxels[0][flat(12, 7, 3)][9] = 1.f;
  EXPECT_EQ(argmax_for_mean(0.0, 0.0), flat(9, 7, 3));
  const auto anchor = net->ObjectAnchor(torch::zeros({1, N}), voxels);
  EXPECT_NEAR(anchor[0][0].item<float>(), 0.5f * ((6.5f + 12.5f) * 0.1f - 2.f), 1e-5);
  auto logits = torch::zeros({1, N});
  logits[0][flat(12, 7, 3)] = 50.f;
  const auto moved = net->ObjectAnchor(logits, voxels);
  EXPECT_NEAR(moved[0][0].item<float>(), 12.5f * 0.1f - 1.f, 1e-4);
  EXPECT_NEAR(moved[0][2].item<float>(), 3.5f * 0.1f - 1.f, 1e-4);
}

// The tool-state features: the position normalised over the bounds, the rotation's first two
// columns, the suction state first.
TEST(ToolStateTest, FeaturesCodeThePoseOverTheBounds) {
  auto cell = LoadCellConfig(ResolveProjectPath("configs/cell.json"));
  ASSERT_TRUE(cell.ok());
  auto enc = ToolStateEncoder::Create(*cell, true);
  ASSERT_TRUE(enc.ok()) << enc.status().ToString();
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = cell->bounds.min_m;
  T.linear() = Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  float f[kToolStateInputs];
  (*enc)->Features(true, T, f);
  EXPECT_EQ(f[0], 1.f);
  for (int a = 0; a < 3; ++a) EXPECT_FLOAT_EQ(f[1 + a], -1.f);
  EXPECT_NEAR(f[4], 0.f, 1e-6);  // x axis -> +y
  EXPECT_NEAR(f[5], 1.f, 1e-6);
  EXPECT_NEAR(f[7], -1.f, 1e-6);  // y axis -> -x
  T.translation() = cell->bounds.max_m;
  (*enc)->Features(false, T, f);
  EXPECT_EQ(f[0], 0.f);
  for (int a = 0; a < 3; ++a) EXPECT_FLOAT_EQ(f[1 + a], 1.f);
  auto off = ToolStateEncoder::Create(*cell, false);
  ASSERT_TRUE(off.ok());
  EXPECT_EQ((*off)->inputs(), kSuctionOnlyInputs);
}

// Inference (no gradient) sends the 3-D convolutions to oneDNN (the last one to its own kernel
// where it can), upsamples by one matrix product, and computes FiLM, the stem's
// anchor map, the per-voxel mix, the tool-tip channel and the priors' Gaussians in fewer passes;
// training keeps LibTorch's own choices. Both must compute the same network, at batch 1 (where
// LibTorch picks another kernel) and at batch 2, for the U-Net config, one with the shipped
// preset's tool pose and priors (with 4 and with 8 refinement channels, which take the last
// convolution's own kernel where the CPU has AVX2), and the experimental tool offsets with and
// without their gated stem.
TEST_F(PolicyTest, InferenceMatchesTheTrainingPath) {
  ActorConfig shipped_like = TinyUNetConfig();
  shipped_like.tool_state = true;
  shipped_like.tool_prior = true;
  shipped_like.object_prior = true;
  ActorConfig eight = shipped_like;  // 8 refinement channels: the last convolution's own kernel
  eight.refine_channels = 8;
  for (const ActorConfig& c : {TinyUNetConfig(), shipped_like, eight}) {
    ASSERT_TRUE(c.Validate().ok());
    torch::manual_seed(7);
    ActorNet net(c, c.text.tokens, c.text.dim, /*vocab=*/10, /*bins=*/72);
    net->eval();
    const int64_t proprio = c.tool_state ? kToolStateInputs : kSuctionOnlyInputs;
    for (int64_t B : {1, 2}) {
      const int64_t N = int64_t(c.grid_dims) * c.grid_dims * c.grid_dims;
      auto voxels = torch::rand({B, N, 10});
      auto state = torch::rand({B, proprio}) * 2 - 1;
      auto text = torch::randint(0, 10, {B, c.text.tokens}, torch::kInt64);
      NetOutput with_grad = net->forward(voxels, state, text, torch::Tensor());
      NetOutput no_grad;
      {
        torch::NoGradGuard guard;
        no_grad = net->forward(voxels, state, text, torch::Tensor());
      }
      const std::string where = std::string(c.refine_channels == 8 ? "8 refinement channels"
                                            : c.object_prior       ? "priors"
                                                                   : "U-Net") +
                                ", batch ";
      EXPECT_TRUE(torch::allclose(with_grad.translation.detach(), no_grad.translation, 1e-4, 1e-5)) << where << B;
      EXPECT_TRUE(torch::allclose(with_grad.rotation.detach(), no_grad.rotation, 1e-4, 1e-5)) << where << B;
      EXPECT_TRUE(torch::equal(with_grad.translation.argmax(1), no_grad.translation.argmax(1))) << where << B;
    }
  }
}

TEST_F(PolicyTest, UnknownWordsMapToUnkWhenConfigured) {
  ActorConfig c = TinyConfig();
  c.text.unknown_words = "unk";
  auto p = Make(c);
  auto r = p->Predict({{&obs_, "get purple box"}});
  EXPECT_TRUE(r[0].ok()) << r[0].status().ToString();
}

TEST_F(PolicyTest, CheckpointRoundTripAndCorruption) {
  auto p = Make(TinyConfig());
  const std::string path = dir_ + "/model.pt";
  ASSERT_TRUE(p->Save(path).ok());
  EXPECT_FALSE(std::filesystem::exists(path + ".tmp"));
  auto q = Policy::Load(path, cell_);
  ASSERT_TRUE(q.ok()) << q.status().ToString();
  auto a = p->Predict({{&obs_, "get red box"}});
  auto b = (*q)->Predict({{&obs_, "get red box"}});
  ASSERT_TRUE(a[0].ok() && b[0].ok());
  EXPECT_EQ(a[0]->action.voxel, b[0]->action.voxel);
  EXPECT_FLOAT_EQ(a[0]->translation_confidence, b[0]->translation_confidence);

  // A crash mid-write leaves only PATH.tmp behind; PATH itself is untouched and loads.
  { std::ofstream(path + ".tmp") << "half a checkpoint"; }
  EXPECT_TRUE(Policy::Load(path, cell_).ok());
  ASSERT_TRUE(p->Save(path).ok());  // and the next save replaces the stale tmp

  std::string bytes;
  {
    std::ifstream in(path, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  const std::string flipped = dir_ + "/flipped.pt", truncated = dir_ + "/truncated.pt", junk = dir_ + "/junk.pt";
  std::string f = bytes;
  f[f.size() / 2] ^= 0x5a;
  std::ofstream(flipped, std::ios::binary) << f;
  std::ofstream(truncated, std::ios::binary) << bytes.substr(0, bytes.size() / 3);
  std::ofstream(junk, std::ios::binary) << "not a checkpoint at all";
  for (const std::string& bad : {flipped, truncated, junk}) {
    auto r = Policy::Load(bad, cell_);
    ASSERT_FALSE(r.ok()) << bad;
    EXPECT_EQ(r.status().code(), StatusCode::kDataLoss);
    EXPECT_NE(r.status().message().find("corrupt checkpoint"), std::string::npos) << r.status().message();
  }
  EXPECT_EQ(Policy::Load(dir_ + "/nope.pt", cell_).status().code(), StatusCode::kNotFound);
}

TEST_F(PolicyTest, C2farmPredictsBatchedOnTheCellGridAndRoundTrips) {
  auto p = Make(TinyC2farmConfig());
  ASSERT_TRUE(p);
  EXPECT_GT(p->parameter_count(), 0);
  EXPECT_GT(p->forward_flops_per_sample(), 0);
  Observation empty = obs_;
  std::fill(empty.frames[0].depth_m.begin(), empty.frames[0].depth_m.end(), 0.f);
  // A batch: the level-2 boxes differ per item; bad items fail alone.
  const std::vector<PredictInput> in = {{&obs_, "get red box"}, {&empty, "get red box"}, {&obs_, "get blue box"}};
  auto a = p->Predict(in);
  ASSERT_EQ(a.size(), 3u);
  ASSERT_TRUE(a[0].ok()) << a[0].status().ToString();
  EXPECT_EQ(a[1].status().code(), StatusCode::kInvalidArgument);
  ASSERT_TRUE(a[2].ok());
  const VoxelGrid cell_grid = cell_.grid();
  for (int i : {0, 2}) {
    EXPECT_TRUE(cell_grid.IsValidIndex(a[size_t(i)]->action.voxel));
    EXPECT_TRUE(cell_.bounds.Contains(a[size_t(i)]->position_m));
    EXPECT_TRUE(VoxelGrid(cell_.bounds, 16).IsValidIndex(a[size_t(i)]->actor_voxel));
  }
  // One item alone gives the same answer as in the batch.
  auto single = p->Predict({in[2]});
  ASSERT_TRUE(single[0].ok());
  EXPECT_EQ(single[0]->action.voxel, a[2]->action.voxel);

  const std::string path = dir_ + "/c2farm.pt";
  ASSERT_TRUE(p->Save(path).ok());
  auto q = Policy::Load(path, cell_);
  ASSERT_TRUE(q.ok()) << q.status().ToString();
  EXPECT_EQ((*q)->config().architecture, "c2farm");
  EXPECT_EQ((*q)->parameter_count(), p->parameter_count());
  auto b = (*q)->Predict(in);
  for (int i : {0, 2}) {
    ASSERT_TRUE(b[size_t(i)].ok());
    EXPECT_EQ(a[size_t(i)]->action.voxel, b[size_t(i)]->action.voxel);
    EXPECT_EQ(a[size_t(i)]->action.rotation_bins, b[size_t(i)]->action.rotation_bins);
    EXPECT_EQ(a[size_t(i)]->action.suction_on, b[size_t(i)]->action.suction_on);
    EXPECT_EQ(a[size_t(i)]->position_m, b[size_t(i)]->position_m);
    EXPECT_FLOAT_EQ(a[size_t(i)]->translation_confidence, b[size_t(i)]->translation_confidence);
  }
}

// Checkpoints written before the architecture key existed hold the perceiver.
TEST_F(PolicyTest, PresetsWithoutArchitectureAreThePerceiver) {
  nlohmann::json j = TinyConfig().ToJson();
  j.erase("architecture");
  auto c = ActorConfigFromJson(j, "old checkpoint");
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  EXPECT_EQ(c->architecture, "perceiver");
  j["architecture"] = "resnet";
  EXPECT_EQ(ActorConfigFromJson(j, "bad").status().code(), StatusCode::kInvalidArgument);
  auto preset = LoadActorConfig("configs/actor_c2farm.json");
  ASSERT_TRUE(preset.ok()) << preset.status().ToString();
  EXPECT_TRUE(preset->c2farm());
  auto cpu = LoadActorConfig("configs/actor_cpu.json");
  ASSERT_TRUE(cpu.ok());
  EXPECT_EQ(preset->ToJson()["training"], cpu->ToJson()["training"]);  // same training budget
}

// Network options that no shipped model uses are refused by name, in a preset and in a
// checkpoint's metadata, while their "off" values (which the shipped checkpoints carry) and the
// kept presets load.
TEST_F(PolicyTest, UnsupportedOptionsAreRefusedByName) {
  const nlohmann::json base = TinyUNetConfig().ToJson();
  for (const char* key : {"tool_offsets", "tool_offsets_gate", "tool_offsets_q"}) {
    SCOPED_TRACE(key);
    nlohmann::json j = base;
    j[key] = false;
    EXPECT_TRUE(ActorConfigFromJson(j, "old checkpoint").ok());
    j[key] = true;
    auto r = ActorConfigFromJson(j, "preset");
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
    EXPECT_NE(r.status().message().find(std::string("'") + key + "'"), std::string::npos) << r.status().message();
  }
  nlohmann::json prior = base;
  prior["tool_state"] = true;
  prior["object_prior"] = true;
  prior["object_prior_map"] = "stem";
  EXPECT_TRUE(ActorConfigFromJson(prior, "cpu-like").ok());
  for (const bool absent : {false, true}) {
    nlohmann::json j = prior;
    if (absent) {
      j.erase("object_prior_map");  // what the refined map's checkpoints hold
    } else {
      j["object_prior_map"] = "refined";
    }
    auto r = ActorConfigFromJson(j, "refined");
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
    EXPECT_NE(r.status().message().find("object_prior_map"), std::string::npos) << r.status().message();
  }
  nlohmann::json no_prior = base;
  no_prior["object_prior_map"] = "refined";  // unused without object_prior
  EXPECT_TRUE(ActorConfigFromJson(no_prior, "tool-state run").ok());
  for (const char* preset : {"configs/actor_cpu.json", "configs/actor_paper.json", "configs/actor_c2farm.json"}) {
    EXPECT_TRUE(LoadActorConfig(preset).ok()) << preset << ": " << LoadActorConfig(preset).status().ToString();
  }

  // A checkpoint of a network with the tool offsets.
  auto p = Make(TinyUNetConfig());
  ASSERT_TRUE(p);
  const std::string good = dir_ + "/supported.pt", bad = dir_ + "/tool_offsets.pt";
  ASSERT_TRUE(p->Save(good).ok());
  auto ck = ReadCheckpointFile(good);
  ASSERT_TRUE(ck.ok()) << ck.status().ToString();
  ck->meta["config"]["tool_state"] = true;
  ck->meta["config"]["tool_offsets"] = true;
  ASSERT_TRUE(WriteCheckpointFile(bad, ck->meta, ck->model_bytes, ck->optimizer_bytes).ok());
  auto loaded = Policy::Load(bad, cell_);
  ASSERT_FALSE(loaded.ok());
  EXPECT_EQ(loaded.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(loaded.status().message().find("'tool_offsets'"), std::string::npos) << loaded.status().message();
  EXPECT_NE(loaded.status().message().find("tool_offsets.pt"), std::string::npos) << loaded.status().message();
}

// The presets list the base-frame direction behaviors augmented without yaw; the list round-trips
// through a checkpoint's config and anything but an array of texts is refused.
TEST_F(PolicyTest, AugmentNoYawListIsReadCheckedAndRoundTrips) {
  auto cpu = LoadActorConfig("configs/actor_cpu.json");
  ASSERT_TRUE(cpu.ok()) << cpu.status().ToString();
  const auto& list = cpu->training.augment_no_yaw;
  EXPECT_NE(std::find(list.begin(), list.end(), "move left"), list.end());
  EXPECT_EQ(std::find(list.begin(), list.end(), "get poker"), list.end());
  auto back = ActorConfigFromJson(cpu->ToJson(), "round trip");
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(back->training.augment_no_yaw, list);
  nlohmann::json j = TinyConfig().ToJson();
  j["training"].erase("augment_no_yaw");
  auto old = ActorConfigFromJson(j, "old checkpoint");
  ASSERT_TRUE(old.ok());
  EXPECT_TRUE(old->training.augment_no_yaw.empty());  // yaw for every keyframe, as before the key
  for (const nlohmann::json& bad :
       {nlohmann::json("move left"), nlohmann::json::array({"move left", 3}), nlohmann::json::array({""})}) {
    j["training"]["augment_no_yaw"] = bad;
    auto r = ActorConfigFromJson(j, "bad");
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument) << bad.dump();
    EXPECT_NE(r.status().message().find("augment_no_yaw"), std::string::npos);
  }
}

// A CLIP-style encoder: a TorchScript module with forward(List[str]) -> [B, 77, 512], written by
// the test itself.
TEST_F(PolicyTest, LoadsATorchScriptTextEncoder) {
  const std::string path = dir_ + "/clip_like.pt";
  {
    torch::jit::Module m("ClipLike");
    m.register_buffer("table", torch::randn({256, 512}));
    m.define(R"(
      def forward(self, texts: List[str]) -> Tensor:
          out = torch.zeros([len(texts), 77, 512])
          for b in range(len(texts)):
              t = texts[b]
              for i in range(min(len(t), 77)):
                  out[b, i] = self.table[ord(t[i]) % 256]
          return out
    )");
    m.save(path);
  }
  ActorConfig c = TinyConfig();
  c.text.type = "torchscript";
  c.text.path = path;
  c.text.tokens = 77;
  c.text.dim = 512;
  auto p = Policy::Create(c, cell_, {}, 1);
  ASSERT_TRUE(p.ok()) << p.status().ToString();
  EXPECT_NE((*p)->text_encoder_name().find("torchscript"), std::string::npos);
  auto r = (*p)->Predict({{&obs_, "any words at all"}});
  EXPECT_TRUE(r[0].ok()) << r[0].status().ToString();
  const std::string ck = dir_ + "/with_script.pt";
  ASSERT_TRUE((*p)->Save(ck).ok());
  EXPECT_TRUE(Policy::Load(ck, cell_).ok());

  // Wrong output shape: a clear load error.
  c.text.tokens = 10;
  auto wrong = Policy::Create(c, cell_, {}, 1);
  ASSERT_FALSE(wrong.ok());
  EXPECT_NE(wrong.status().message().find("expected [1, 10, 512]"), std::string::npos) << wrong.status().message();
  c.text.path = dir_ + "/missing.pt";
  EXPECT_EQ(Policy::Create(c, cell_, {}, 1).status().code(), StatusCode::kNotFound);
}

TEST_F(PolicyTest, ServesOverGrpcWithPerItemErrors) {
  auto p = Make(TinyConfig());
  BatcherOptions o;
  o.max_batch_size = 4;
  ActorService service(std::move(p), o, "tiny");
  grpc::EnableDefaultHealthCheckService(true);
  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
  builder.RegisterService(service.grpc_service());
  auto server = builder.BuildAndStart();
  ASSERT_TRUE(server);
  auto channel = grpc::CreateChannel("127.0.0.1:" + std::to_string(port), grpc::InsecureChannelCredentials());
  auto stub = v1::Actor::NewStub(channel);

  v1::PredictRequest good;
  wire::ToProto(obs_, good.mutable_observation());
  good.set_instruction("get red box");
  v1::PredictResponse resp;
  {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
    grpc::Status s = stub->Predict(&ctx, good, &resp);
    ASSERT_TRUE(s.ok()) << s.error_message();
    EXPECT_TRUE(resp.has_action());
    EXPECT_GE(resp.batch_size(), 1);
  }
  v1::PredictRequest bad = good;
  bad.mutable_observation()->mutable_frames(0)->mutable_intrinsics()->set_width(64);
  {
    grpc::ClientContext ctx;
    grpc::Status s = stub->Predict(&ctx, bad, &resp);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  }
  v1::PredictRequest unknown = good;
  unknown.set_instruction("get purple box");
  {
    grpc::ClientContext ctx;
    grpc::Status s = stub->Predict(&ctx, unknown, &resp);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  }
  v1::PredictBatchRequest batch;
  *batch.add_requests() = good;
  *batch.add_requests() = bad;
  *batch.add_requests() = unknown;
  *batch.add_requests() = good;
  v1::PredictBatchResponse bresp;
  {
    grpc::ClientContext ctx;
    grpc::Status s = stub->PredictBatch(&ctx, batch, &bresp);
    ASSERT_TRUE(s.ok());
    ASSERT_EQ(bresp.responses_size(), 4);
    EXPECT_TRUE(bresp.responses(0).has_action());
    EXPECT_FALSE(bresp.responses(0).has_error());
    EXPECT_EQ(bresp.responses(1).error().code(), "invalid_argument");
    EXPECT_EQ(bresp.responses(2).error().code(), "invalid_argument");
    EXPECT_TRUE(bresp.responses(3).has_action());
  }
  {
    grpc::ClientContext ctx;
    v1::ModelInfo info;
    ASSERT_TRUE(stub->GetModelInfo(&ctx, v1::GetModelInfoRequest(), &info).ok());
    EXPECT_EQ(info.preset(), "tiny");
    EXPECT_EQ(info.grid().dims().x(), 100);  // actions are on the cell grid
    EXPECT_GT(info.parameters(), 0);
  }
  const std::string metrics = service.metrics().Render();
  EXPECT_NE(metrics.find("behact_actor_requests_total 7"), std::string::npos) << metrics;
  server->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(5));
  service.Shutdown(std::chrono::steady_clock::now() + std::chrono::seconds(5));
}

// A server on port 0 over `service`, and a stub to it.
struct TestServer {
  explicit TestServer(ActorService& service) {
    grpc::ServerBuilder builder;
    int port = 0;
    builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
    builder.RegisterService(service.grpc_service());
    server = builder.BuildAndStart();
    stub = v1::Actor::NewStub(
        grpc::CreateChannel("127.0.0.1:" + std::to_string(port), grpc::InsecureChannelCredentials()));
  }
  v1::ModelInfo Info() {
    grpc::ClientContext ctx;
    v1::ModelInfo info;
    EXPECT_TRUE(stub->GetModelInfo(&ctx, v1::GetModelInfoRequest(), &info).ok());
    return info;
  }
  grpc::Status Reload(const std::string& path, v1::ModelInfo* info) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
    v1::ReloadModelRequest req;
    req.set_path(path);
    return stub->ReloadModel(&ctx, req, info);
  }
  std::unique_ptr<grpc::Server> server;
  std::unique_ptr<v1::Actor::Stub> stub;
};

TEST_F(PolicyTest, ReloadSwapsTheModelWhileEightCallersPredict) {
  ActorConfig other = TinyConfig();
  other.name = "tiny_reloaded";
  const std::string path = dir_ + "/reload_b.pt";
  ASSERT_TRUE(Make(other)->Save(path).ok());
  BatcherOptions o;
  o.max_batch_size = 4;
  ActorService service(Make(TinyConfig()), o, "tiny_a");
  TestServer ts(service);
  ASSERT_TRUE(ts.server);
  EXPECT_EQ(ts.Info().name(), "tiny_a");

  v1::PredictRequest good;
  wire::ToProto(obs_, good.mutable_observation());
  good.set_instruction("get red box");
  // Each caller predicts until the reload has answered, then twice more (on the loaded model).
  std::atomic<bool> reloaded{false};
  std::atomic<int> ok{0}, after{0};
  std::vector<std::string> failures(8);
  std::vector<std::thread> callers;
  for (int c = 0; c < 8; ++c) {
    callers.emplace_back([&, c] {
      for (int extra = 0; extra < 2;) {
        const bool was_reloaded = reloaded.load();
        grpc::ClientContext ctx;
        ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
        v1::PredictResponse resp;
        const grpc::Status s = ts.stub->Predict(&ctx, good, &resp);
        if (!s.ok() || !resp.has_action()) {
          failures[size_t(c)] = s.error_message();
          return;
        }
        ++ok;
        if (was_reloaded) ++extra, ++after;
      }
    });
  }
  v1::ModelInfo info;
  const grpc::Status s = ts.Reload(path, &info);
  reloaded = true;
  for (auto& t : callers) t.join();
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(info.name(), path);
  EXPECT_EQ(info.preset(), "tiny_reloaded");
  EXPECT_EQ(info.grid().dims().x(), 100);
  const v1::ModelInfo now = ts.Info();
  EXPECT_EQ(now.name(), path);
  EXPECT_EQ(now.preset(), "tiny_reloaded");
  EXPECT_EQ(service.policy()->config().name, "tiny_reloaded");
  for (const std::string& f : failures) EXPECT_EQ(f, "");
  EXPECT_EQ(after.load(), 16);
  std::printf("reload under load: %d predictions, %d after the swap\n", ok.load(), after.load());
  // An empty path reloads the path served.
  ASSERT_TRUE(ts.Reload("", &info).ok());
  EXPECT_EQ(info.name(), path);
  ts.server->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(5));
  service.Shutdown(std::chrono::steady_clock::now() + std::chrono::seconds(5));
}

TEST_F(PolicyTest, AFailedReloadKeepsTheModelAndNamesThePath) {
  CellConfig moved = cell_;
  moved.bounds.max_m.x() += 0.1;
  auto elsewhere = Policy::Create(TinyConfig(), moved, {"get red box"}, 3);
  ASSERT_TRUE(elsewhere.ok());
  const std::string other_cell = dir_ + "/reload_other_cell.pt";
  ASSERT_TRUE((*elsewhere)->Save(other_cell).ok());
  const std::string corrupt = dir_ + "/reload_corrupt.pt";
  std::ofstream(corrupt) << "not a checkpoint";
  const std::string missing = dir_ + "/reload_missing.pt";
  std::filesystem::remove(missing);

  ActorService service(Make(TinyConfig()), BatcherOptions{}, "tiny_a");
  TestServer ts(service);
  ASSERT_TRUE(ts.server);
  v1::ModelInfo info;
  grpc::Status s = ts.Reload(missing, &info);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_NE(s.error_message().find(missing), std::string::npos) << s.error_message();
  s = ts.Reload(other_cell, &info);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find(other_cell), std::string::npos) << s.error_message();
  EXPECT_NE(s.error_message().find("cell_bounds_max_m"), std::string::npos) << s.error_message();
  s = ts.Reload(corrupt, &info);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::DATA_LOSS);
  EXPECT_NE(s.error_message().find(corrupt), std::string::npos) << s.error_message();
  // No --model to fall back on: an empty path is refused.
  EXPECT_EQ(service.Reload("").code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(ts.Info().name(), "tiny_a");

  v1::PredictRequest good;
  wire::ToProto(obs_, good.mutable_observation());
  good.set_instruction("get red box");
  grpc::ClientContext ctx;
  v1::PredictResponse resp;
  EXPECT_TRUE(ts.stub->Predict(&ctx, good, &resp).ok());
  ts.server->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(5));
  service.Shutdown(std::chrono::steady_clock::now() + std::chrono::seconds(5));
}

// What each shipped checkpoint (models/) predicts on one fixed synthetic scene (RenderSyntheticScene,
// seed 5), one batch per model on one thread, so that refactoring the actor cannot change what a
// shipped model does. The rows were recorded on the 2-core development VM from this test's own
// output: a row that does not match is printed as the model now predicts it. A deliberate change
// of the network code or of a shipped model must re-record them. Voxels, bins and suction are
// exact; confidences and positions get a tolerance for other CPUs' kernels (another summation
// order).
struct GoldenPrediction {
  const char* model;
  const char* instruction;
  Eigen::Vector3i voxel, actor_voxel, rotation_bins;
  bool suction_on;
  float translation_confidence, rotation_confidence, suction_confidence;
  Eigen::Vector3d position_m;
};

const std::vector<GoldenPrediction>& ShippedModelGoldens() {
  static const std::vector<GoldenPrediction> kGoldens = {
      {"models/behact_cpu.pt",
       "get blue box",
       {25, 24, 25},
       {10, 9, 10},
       {0, 36, 45},
       true,
       0.0680279285f,
       0.0673808977f,
       0.999891043f,
       {-0.174275282, -0.628864637, 0.0820479887}},
      {"models/behact_cpu.pt",
       "get green box",
       {25, 23, 26},
       {10, 9, 10},
       {0, 36, 45},
       true,
       0.560534894f,
       0.0654364005f,
       0.999991298f,
       {-0.173047637, -0.630884899, 0.0835159289}},
      {"models/behact_cpu.pt",
       "move left",
       {45, 23, 98},
       {18, 9, 39},
       {0, 36, 54},
       true,
       0.0629671589f,
       0.2949242f,
       0.997187316f,
       {-0.029464457, -0.633664907, 0.301248444}},
      {"models/behact_cpu.pt",
       "drop down",
       {18, 23, 40},
       {7, 9, 16},
       {0, 36, 51},
       false,
       0.123941816f,
       0.423041433f,
       0.999751508f,
       {-0.218425984, -0.631094681, 0.127607633}},
      {"models/behact_cpu.pt",
       "above button",
       {63, 25, 4},
       {25, 10, 1},
       {0, 36, 54},
       false,
       0.034397386f,
       0.237551972f,
       0.83357352f,
       {0.0956546553, -0.623366957, 0.0186167754}},
      {"models/peract_cpu.pt",
       "pick up the blue box",
       {61, 23, 23},
       {24, 9, 9},
       {0, 36, 51},
       true,
       0.163405925f,
       0.151370779f,
       0.966221571f,
       {0.0838134502, -0.630043586, 0.0740709452}},
      {"models/peract_cpu.pt",
       "press the button",
       {61, 22, 13},
       {24, 8, 5},
       {0, 36, 45},
       false,
       0.136471733f,
       0.568727195f,
       0.99895978f,
       {0.0831998246, -0.639933193, 0.046634272}},
      {"models/peract_cpu.pt",
       "push the green block left",
       {62, 23, 13},
       {24, 9, 5},
       {0, 36, 53},
       false,
       0.375414342f,
       0.118248485f,
       0.801550865f,
       {0.0858721258, -0.633542247, 0.0456935373}},
      {"models/c2farm_cpu.pt",
       "pick up the blue box",
       {28, 81, 16},
       {9, 26, 5},
       {0, 36, 45},
       false,
       0.0109006437f,
       0.95510751f,
       0.974818885f,
       {-0.148995869, -0.340555531, 0.0534142689}},
      {"models/c2farm_cpu.pt",
       "press the button",
       {28, 75, 13},
       {9, 24, 4},
       {0, 36, 45},
       false,
       0.00677619921f,
       0.999963999f,
       0.999999881f,
       {-0.148434059, -0.371220276, 0.0441590485}},
      {"models/c2farm_cpu.pt",
       "push the green block left",
       {40, 81, 10},
       {12, 26, 4},
       {0, 36, 45},
       true,
       0.00853902474f,
       0.868512452f,
       0.711037993f,
       {-0.0693655042, -0.340806804, 0.0366636332}},
  };
  return kGoldens;
}

TEST_F(PolicyTest, ShippedModelsPredictTheRecordedActions) {
  const std::vector<std::pair<std::string, std::vector<std::string>>> cases = {
      {"models/behact_cpu.pt", {"get blue box", "get green box", "move left", "drop down", "above button"}},
      {"models/peract_cpu.pt", {"pick up the blue box", "press the button", "push the green block left"}},
      {"models/c2farm_cpu.pt", {"pick up the blue box", "press the button", "push the green block left"}},
  };
  const auto& goldens = ShippedModelGoldens();
  for (const auto& [model, instructions] : cases) {
    SCOPED_TRACE(model);
    auto p = Policy::Load(ResolveProjectPath(model), cell_);
    ASSERT_TRUE(p.ok()) << p.status().ToString();
    std::vector<PredictInput> in;
    for (const std::string& s : instructions) in.push_back({&obs_, s});
    const auto out = (*p)->Predict(in);
    for (size_t i = 0; i < instructions.size(); ++i) {
      SCOPED_TRACE(instructions[i]);
      ASSERT_TRUE(out[i].ok()) << out[i].status().ToString();
      const Prediction& r = *out[i];
      char row[512];
      std::snprintf(row, sizeof(row),
                    "{\"%s\", \"%s\", {%d, %d, %d}, {%d, %d, %d}, {%d, %d, %d}, %s,\n"
                    " %.9gf, %.9gf, %.9gf, {%.9g, %.9g, %.9g}},",
                    model.c_str(), instructions[i].c_str(), r.action.voxel.x(), r.action.voxel.y(), r.action.voxel.z(),
                    r.actor_voxel.x(), r.actor_voxel.y(), r.actor_voxel.z(), r.action.rotation_bins.x(),
                    r.action.rotation_bins.y(), r.action.rotation_bins.z(), r.action.suction_on ? "true" : "false",
                    r.translation_confidence, r.rotation_confidence, r.suction_confidence, r.position_m.x(),
                    r.position_m.y(), r.position_m.z());
      const auto g = std::find_if(goldens.begin(), goldens.end(), [&](const GoldenPrediction& e) {
        return model == e.model && instructions[i] == e.instruction;
      });
      if (g == goldens.end()) {
        ADD_FAILURE() << "no recorded prediction; this one is\n" << row;
        continue;
      }
      const bool failed_before = HasFailure();
      EXPECT_EQ(r.action.voxel, g->voxel);
      EXPECT_EQ(r.actor_voxel, g->actor_voxel);
      EXPECT_EQ(r.action.rotation_bins, g->rotation_bins);
      EXPECT_EQ(r.action.suction_on, g->suction_on);
      auto near = [](float got, float want) { return std::abs(got - want) <= 1e-3f * want + 1e-6f; };
      EXPECT_TRUE(near(r.translation_confidence, g->translation_confidence)) << r.translation_confidence;
      EXPECT_TRUE(near(r.rotation_confidence, g->rotation_confidence)) << r.rotation_confidence;
      EXPECT_TRUE(near(r.suction_confidence, g->suction_confidence)) << r.suction_confidence;
      EXPECT_LT((r.position_m - g->position_m).norm(), 1e-4) << r.position_m.transpose();
      if (!failed_before && HasFailure()) std::cerr << "this prediction is\n" << row << "\n";
    }
  }
}

TEST_F(PolicyTest, AnEnsembleAveragesItsMembersAndRefusesMismatches) {
  const std::vector<std::string> vocab = {"get red box", "get blue box"};
  auto save = [&](const ActorConfig& c, uint64_t seed, const std::vector<std::string>& v, const std::string& name) {
    auto p = Policy::Create(c, cell_, v, seed);
    EXPECT_TRUE(p.ok()) << p.status().ToString();
    const std::string path = dir_ + "/" + name;
    EXPECT_TRUE(p.ok() && (*p)->Save(path).ok());
    return path;
  };
  const std::string a = save(TinyUNetConfig(), 3, vocab, "ens_a.pt"), b = save(TinyUNetConfig(), 4, vocab, "ens_b.pt");
  auto single = Policy::Load(a, cell_);
  ASSERT_TRUE(single.ok());
  const std::vector<PredictInput> in = {{&obs_, "get blue box"}, {&obs_, "get red box"}};
  const auto alone = (*single)->Predict(in);
  ASSERT_TRUE(alone[0].ok() && alone[1].ok());

  // Two copies of one member: the mean of identical log-probabilities is the member itself.
  auto twice = Policy::LoadEnsemble({a, a}, cell_);
  ASSERT_TRUE(twice.ok()) << twice.status().ToString();
  EXPECT_EQ((*twice)->ensemble_extra_members(), 1);
  EXPECT_EQ((*twice)->parameter_count(), 2 * (*single)->parameter_count());
  const auto same = (*twice)->Predict(in);
  for (size_t i = 0; i < in.size(); ++i) {
    ASSERT_TRUE(same[i].ok());
    EXPECT_EQ(same[i]->action.voxel, alone[i]->action.voxel);
    EXPECT_EQ(same[i]->action.rotation_bins, alone[i]->action.rotation_bins);
    EXPECT_NEAR(same[i]->translation_confidence, alone[i]->translation_confidence, 1e-5);
    EXPECT_NEAR(same[i]->rotation_confidence, alone[i]->rotation_confidence, 1e-5);
  }

  // Two different members: the second one counts.
  auto pair = Policy::LoadEnsemble({a, b}, cell_);
  ASSERT_TRUE(pair.ok()) << pair.status().ToString();
  const auto mixed = (*pair)->Predict(in);
  ASSERT_TRUE(mixed[0].ok());
  EXPECT_NE(mixed[0]->translation_confidence, alone[0]->translation_confidence);
  const Status saved = (*pair)->Save(dir_ + "/ens_pair.pt");
  EXPECT_EQ(saved.code(), StatusCode::kFailedPrecondition) << saved.ToString();

  // Mismatched members are refused, naming the member and what differs.
  ActorConfig wider = TinyUNetConfig();
  wider.latent_dim = 48;
  const std::string w = save(wider, 3, vocab, "ens_wider.pt");
  auto bad = Policy::LoadEnsemble({a, w}, cell_);
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("ens_wider.pt"), std::string::npos) << bad.status().ToString();
  EXPECT_NE(bad.status().message().find("network config"), std::string::npos) << bad.status().ToString();
  const std::string v = save(TinyUNetConfig(), 3, {"get red box", "get green box"}, "ens_vocab.pt");
  auto other_vocab = Policy::LoadEnsemble({a, v}, cell_);
  ASSERT_FALSE(other_vocab.ok());
  EXPECT_NE(other_vocab.status().message().find("text encoder"), std::string::npos) << other_vocab.status().ToString();
  const std::string c = save(TinyC2farmConfig(), 3, vocab, "ens_c2farm.pt");
  auto c2 = Policy::LoadEnsemble({c, c}, cell_);
  ASSERT_FALSE(c2.ok());
  EXPECT_EQ(c2.status().code(), StatusCode::kInvalidArgument);
  EXPECT_FALSE(Policy::LoadEnsemble({}, cell_).ok());
  EXPECT_EQ(Policy::LoadEnsemble({dir_ + "/missing.pt"}, cell_).status().code(), StatusCode::kNotFound);
}

}  // namespace
}  // namespace behact::actor
