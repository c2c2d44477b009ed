#pragma once
/// Internal to services/actor: the C2FARM-BC-style baseline network (LibTorch); its level-2 box
/// voxelization and inference belong to PolicyImpl (policy_impl.h, c2farm.cc).

#include <torch/torch.h>

#include "services/actor/actor_config.h"
#include "services/actor/network.h"

namespace behact::actor {

/// One level of the C2FARM-style Q-attention: a 3-D conv encoder-decoder over a D^3 grid.
/// 1x1x1 stem (10 -> C) at D^3, 3x3x3 stride-2 convs to (D/2)^3 x 2C and (D/4)^3 x 4C, a 3x3x3
/// bottleneck conv; a conditioning vector (language, suction, for level 2 the level-1 choice)
/// FiLMs (per-channel scale and shift) every encoder stage and the bottleneck. Decoder: 2x2x2
/// stride-2 transposed convs with skips (a 3x3x3 conv at (D/2)^3, a 1x1x1 mix at D^3), then a
/// 3x3x3 conv -> Q over the D^3 voxels.
struct C2FLevelImpl : torch::nn::Module {
  C2FLevelImpl(int grid, int channels, int cond_dim);
  struct Out {
    torch::Tensor q;       ///< [B, N] logits, flat order (x slowest)
    torch::Tensor feats;   ///< [B, C, N] full-resolution decoder features
    torch::Tensor pooled;  ///< [B, 4C] global max-pool of the bottleneck
  };
  /// voxels [B, N, 10] channels last (as the Voxelizer writes them); cond [B, cond_dim].
  Out forward(const torch::Tensor& voxels, const torch::Tensor& cond);
  double Macs() const;
  int grid, C, cond_dim;
  torch::nn::Conv3d stem{nullptr}, down1{nullptr}, down2{nullptr}, bottleneck{nullptr};
  torch::nn::ConvTranspose3d up1{nullptr}, up0{nullptr};
  torch::nn::Conv3d dec1{nullptr}, mix0{nullptr}, q{nullptr};
  torch::nn::Linear film{nullptr};
};
TORCH_MODULE(C2FLevel);

/// C2FARM-BC-style network: two C2FLevel networks with their own weights; the instruction is the
/// mean of its (non-padding) token embeddings. Level 2 sees a box centred on the level-1 voxel
/// (voxelized outside the network, see PolicyImpl::C2FBoxVoxelize) and is conditioned on the
/// level-1 choice (its normalised index and the level-1 features there); rotation and suction Q
/// come from an MLP over level 2's pooled bottleneck, its features at the chosen level-2 voxel
/// and the conditioning vector.
struct C2FNetImpl : torch::nn::Module {
  C2FNetImpl(const ActorConfig& c, int text_tokens, int text_dim, int vocab_size, int rotation_bins);
  struct Level1Out {
    torch::Tensor q;             ///< [B, N1]
    torch::Tensor voxel;         ///< [B] int64 chosen level-1 voxel (label in training, else argmax)
    torch::Tensor cond2;         ///< [B, cond2] level 2's conditioning vector
    torch::Tensor lang_suction;  ///< [B, text_dim + proprio inputs]
  };
  /// `at_voxel` (int64 [B]): teacher forcing (training passes the label); undefined = argmax.
  Level1Out Level1(const torch::Tensor& voxels, const torch::Tensor& suction, const torch::Tensor& text,
                   const torch::Tensor& at_voxel = {});
  /// voxels2 [B, N2, 10] over each item's box; `at_voxel` as in Level1 for the level-2 grid.
  /// Returns translation = level-2 Q, rotation, suction.
  NetOutput Level2(const torch::Tensor& voxels2, const Level1Out& l1, const torch::Tensor& at_voxel = {});
  double FlopsPerSample() const;

  ActorConfig c;
  int text_tokens, text_dim, rotation_bins;
  torch::nn::Embedding lang_embed{nullptr};
  C2FLevel level1{nullptr}, level2{nullptr};
  torch::nn::Linear head1{nullptr}, head2{nullptr};
};
TORCH_MODULE(C2FNet);

}  // namespace behact::actor
