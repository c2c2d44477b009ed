#pragma once
/// Internal to services/actor: the state behind a Policy (its network, encoders, grids and
/// checkpointed training state) for this folder's .cc files, its tests and the trainer. Pulls in
/// <torch/torch.h>. Fields are guarded by `mu` where marked; Policy's methods take it.

#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <torch/torch.h>
#include <nlohmann/json.hpp>

#include "services/actor/actor_config.h"
#include "services/actor/c2farm.h"
#include "services/actor/network.h"
#include "services/actor/policy.h"
#include "services/actor/row_parallel.h"
#include "services/actor/text_encoder.h"
#include "services/actor/tool_state.h"
#include "services/actor/voxelizer.h"
#include "services/common/cell_config.h"

namespace behact::actor {

struct PolicyImpl {
  ActorConfig config;
  CellConfig cell;
  VoxelGrid actor_grid;
  VoxelGrid cell_grid;
  RotationBinner binner;
  Voxelizer voxelizer;
  std::unique_ptr<ToolStateEncoder> tool;  ///< the proprio vector's encoder (config.tool_state)
  std::unique_ptr<TextEncoder> text;
  ActorNet net{nullptr};  // architecture "perceiver"
  /// Further members of an ensemble (Policy::LoadEnsemble): the same architecture, config and text
  /// encoder as `net`; Predict averages their log-probabilities with `net`'s.
  std::vector<ActorNet> ensemble;
  C2FNet c2f{nullptr};  // architecture "c2farm"
  /// c2farm: the level-2 grid in box-local coordinates (centred on the origin, metres) and its
  /// voxelizer; a box at centre c covers c + box_grid's bounds.
  std::unique_ptr<VoxelGrid> box_grid;
  std::unique_ptr<Voxelizer> box_voxelizer;
  PointCloud box_scratch;
  SparseVoxels box_sparse;
  int64_t training_steps = 0;
  /// Trainer state carried in checkpoints (step, RNG seed, optimizer bytes).
  nlohmann::json trainer_state = nlohmann::json::object();
  std::string optimizer_bytes;
  mutable std::mutex mu;
  Policy::ForwardStats stats;         // guarded by mu
  std::unique_ptr<RowParallel> rows;  // a batch's row chunks on several cores; guarded by mu
  TranslationDecode translation_decode = TranslationDecode::kLocalMean;  // guarded by mu

  PolicyImpl(const ActorConfig& c, const CellConfig& cell);
  /// Builds the network of config.architecture (seeded by the caller).
  void BuildNet(int text_tokens, int text_dim, int vocab_size);
  /// The network, whichever architecture.
  torch::nn::Module& module() const;
  /// c2farm: the level-2 box centre for a level-1 flat index (the voxel's centre).
  Eigen::Vector3d C2FBoxCentre(int64_t level1_flat) const;
  /// c2farm: voxelizes `cloud` (base frame) over the box centred at `centre` into `dense`
  /// (N2 * 10 floats). The xyz features are relative to the box centre.
  void C2FBoxVoxelize(const PointCloud& cloud, const Eigen::Vector3d& centre, float* dense);
  /// c2farm: level 1 on `voxels`, then each item's box from `clouds` at the level-1 argmax,
  /// then level 2. `centres` receives each item's box centre.
  NetOutput C2FInfer(const torch::Tensor& voxels, const std::vector<const PointCloud*>& clouds,
                     const torch::Tensor& suction, const torch::Tensor& text, std::vector<Eigen::Vector3d>* centres,
                     torch::Tensor* level1_q);
  /// [B, L] int64 or [B, L, D] float; INVALID_ARGUMENT naming the failing instruction.
  StatusOr<torch::Tensor> EncodeTexts(const std::vector<std::string>& texts);
  nlohmann::json Meta() const;
  Prediction Decode(const NetOutput& out, int64_t row) const;
  /// c2farm: `out.translation` is the level-2 Q of the box at `centre`; `level1_q` [B, N1].
  Prediction DecodeC2F(const NetOutput& out, const torch::Tensor& level1_q, const Eigen::Vector3d& centre,
                       int64_t row) const;
};

/// The position TranslationDecode gives for the translation logits `logits` (one row, laid out as
/// grid.FlatIndex) whose best voxel is `flat`: its centre (kArgmax) or the softmax-weighted mean
/// of the centres of it and its in-grid neighbours (kLocalMean).
Eigen::Vector3d DecodeTranslation(const VoxelGrid& grid, const float* logits, int64_t flat, TranslationDecode mode);

/// The module's parameters and buffers as one LibTorch archive (the checkpoint's model section).
std::string SaveModuleBytes(const torch::nn::Module& m);
/// DATA_LOSS naming `what` when the archive does not fit the module.
Status LoadModuleBytes(torch::nn::Module& m, const std::string& bytes, const std::string& what);

/// Policy::SetThreads's count: the cores a batched Predict spreads its rows over (at least 1).
int ForwardThreads();

}  // namespace behact::actor
