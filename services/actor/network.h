#pragma once
/// Internal to services/actor: the perceiver network (PerAct-style PerceiverIO, LibTorch) and its
/// output. Not thread-safe: a forward with keep_anchor writes the module; the policy serialises.

#include <cstdint>
#include <utility>

#include <torch/torch.h>

#include "services/actor/actor_config.h"
#include "services/actor/voxelizer.h"

namespace behact::actor {

struct AttentionImpl : torch::nn::Module {
  AttentionImpl(int q_dim, int kv_dim, int inner, int heads, bool self_attention);
  torch::Tensor forward(const torch::Tensor& xq, const torch::Tensor& xkv);
  torch::nn::LayerNorm nq{nullptr}, nkv{nullptr};
  torch::nn::Linear q{nullptr}, k{nullptr}, v{nullptr}, o{nullptr};
  int heads;
  bool self_attention;
};
TORCH_MODULE(Attention);

struct FeedForwardImpl : torch::nn::Module {
  explicit FeedForwardImpl(int dim, int mult = 2);
  torch::Tensor forward(const torch::Tensor& x);  // GEGLU, residual
  torch::nn::LayerNorm norm{nullptr};
  torch::nn::Linear in{nullptr}, out{nullptr};
};
TORCH_MODULE(FeedForward);

/// object_prior: the anchor map's logits [B, N] with every voxel outside `seen` ([B, N], 1 where
/// eligible) pushed down by 1e4, so that a softmax over them covers the seen voxels only.
inline torch::Tensor MaskToSeen(const torch::Tensor& logits, const torch::Tensor& seen) {
  return logits + (1.0 - seen) * -1e4;
}

struct NetOutput {
  torch::Tensor translation;    ///< [B, N] logits over the actor grid (flat order)
  torch::Tensor rotation;       ///< [B, 3, bins]
  torch::Tensor suction;        ///< [B, 2]
  torch::Tensor anchor_logits;  ///< object_prior: [B, N] the anchor map (grid order), unmasked
};

/// PerAct-style network: 1x1x1 conv stem (optionally FiLM-modulated by the instruction),
/// patchify (kernel = stride = patch, as a matmul over patches), suction through a dense layer
/// tiled over tokens, language tokens projected and prepended, learned positional embeddings,
/// PerceiverIO, transposed-conv upsampling (again as a matmul: kernel = stride) with a skip from
/// the stem, then (refine_channels > 0) 3x3x3 convolutions at full resolution, as PerAct's
/// final layers, around a small U-Net (refine_levels) -> translation Q, plus the log-densities of
/// the tool and object priors. Rotation and suction Q come from an MLP over pooled features and
/// the features at the chosen voxel (its decoder token and its refined features).
struct ActorNetImpl : torch::nn::Module {
  ActorNetImpl(const ActorConfig& c, int text_tokens, int text_dim, int vocab_size, int rotation_bins);
  /// voxels [B, N, 10] channels last; proprio [B, config.proprio_inputs()] (tool_state.h);
  /// text int64 [B, L] or float [B, L, D].
  /// `at_voxel` (int64 [B], flat actor-grid index; training passes the labelled voxel) is where
  /// the rotation and suction heads read local features; undefined = the argmax of the
  /// translation Q (inference).
  NetOutput forward(const torch::Tensor& voxels, const torch::Tensor& proprio, const torch::Tensor& text,
                    const torch::Tensor& at_voxel = {});
  double FlopsPerSample() const;
  /// The instruction's tokens projected to the token width [B, L, E] (zeros without language).
  torch::Tensor Instruction(const torch::Tensor& text);
  /// tool_prior: the instruction's Gaussian over a voxel's offset from the tool, as its mean and
  /// per-axis sharpness (inverse width), each [B, 3] in the normalised coordinates ([-1, 1] over
  /// the bounds). lang_pooled [B, E] is Instruction(...).mean(1).
  std::pair<torch::Tensor, torch::Tensor> ToolPriorGaussian(const torch::Tensor& lang_pooled);
  /// tool_prior: that Gaussian's log-density up to a constant at each voxel -> [B, N]. From rel
  /// [B, N, 3] (voxel centre minus tool tip, normalised coordinates) or, with per_axis, from the
  /// tool tip in `proprio` (GridLogDensity; rel may then be undefined).
  torch::Tensor ToolPrior(const torch::Tensor& rel, const torch::Tensor& proprio, const torch::Tensor& lang_pooled,
                          bool per_axis);
  /// The same log-density about `origin` [B, 3] at every voxel of the grid, from per-axis terms
  /// (the voxel centres form a grid, so it is a sum of three [D] vectors): [B, N], grid order.
  torch::Tensor GridLogDensity(const torch::Tensor& origin, const torch::Tensor& mean, const torch::Tensor& sharpness);
  /// object_prior: the located object, a soft-argmax of the anchor map `logits` [B, N] (grid
  /// order) over the occupied voxels (occupancy channel of `voxels` [B, N, 10]) -> [B, 3]
  /// normalised coordinates (the grid centre when nothing is occupied).
  torch::Tensor ObjectAnchor(const torch::Tensor& logits, const torch::Tensor& voxels);
  /// object_prior: the instruction's Gaussian over a voxel's offset from the anchor, as for
  /// ToolPriorGaussian.
  std::pair<torch::Tensor, torch::Tensor> ObjectPriorGaussian(const torch::Tensor& lang_pooled);

  ActorConfig c;
  torch::Tensor voxel_centres;  ///< tool_state or object_prior: [N, 3] normalised voxel centres
  torch::Tensor voxel_axis;     ///< the same centres' coordinate along any one axis: [D]
  int text_tokens, text_dim, rotation_bins;
  torch::nn::Linear stem{nullptr}, patch{nullptr}, proprio{nullptr}, lang_proj{nullptr}, lang_tile{nullptr},
      up{nullptr};
  torch::nn::Linear trans_up{nullptr}, trans_skip{nullptr}, head1{nullptr}, head2{nullptr};
  torch::nn::Linear film{nullptr}, mix{nullptr};  // refine_channels > 0 / film
  torch::nn::Linear tool_prior{nullptr};          // tool_prior: [mean x y z, log sharpness x y z]
  torch::nn::Linear object_prior{nullptr};        // object_prior: as tool_prior, about the anchor
  torch::nn::Linear object_readout{nullptr};      // object_prior: instruction -> weights of the stem features
  /// object_prior, for inspection: when set, forward keeps its anchors [B, 3] in `last_anchor`.
  bool keep_anchor = false;
  torch::Tensor last_anchor;
  /// Item `row` of last_anchor (normalised: [-1, 1] over the bounds) in metres, base frame.
  Eigen::Vector3d LastAnchorM(int64_t row, const SceneBounds& bounds) const {
    const Eigen::Vector3d half = 0.5 * bounds.extent_m(), centre = 0.5 * (bounds.min_m + bounds.max_m);
    Eigen::Vector3d m;
    for (int a = 0; a < 3; ++a) m[a] = centre[a] + last_anchor[row][a].item<double>() * half[a];
    return m;
  }
  torch::nn::Conv3d refine1{nullptr}, refine2{nullptr};
  torch::nn::ModuleList down, up_convs;  // refine_levels > 0: the refinement U-Net
  torch::nn::Conv3d bottom{nullptr};
  torch::nn::Linear bottom_film{nullptr};
  torch::nn::Embedding lang_embed{nullptr};
  torch::Tensor lang_pos, pos, latents;
  Attention enc_cross{nullptr}, dec_cross{nullptr};
  FeedForward enc_ff{nullptr};
  torch::nn::ModuleList self_attn, self_ff;
};
TORCH_MODULE(ActorNet);

}  // namespace behact::actor
