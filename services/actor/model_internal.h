#pragma once
/// Internal to services/actor: the LibTorch network, the text encoders and the checkpoint
/// container. Include only from this folder's .cc files (it pulls in <torch/torch.h>).

#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>
#include <torch/script.h>
#include <torch/torch.h>

#include "services/actor/actor_config.h"
#include "services/actor/policy.h"
#include "services/actor/row_parallel.h"
#include "services/actor/tool_state.h"
#include "services/actor/voxelizer.h"
#include "services/common/cell_config.h"

namespace behact::actor {

/// Turns an instruction into either token ids (int64 [L], embedded inside the network and
/// trained with it) or frozen token features (float [L, dim]).
class TextEncoder {
 public:
  virtual ~TextEncoder() = default;
  virtual std::string name() const = 0;
  virtual int tokens() const = 0;
  virtual int dim() const = 0;
  /// True when Encode returns ids that the network embeds (trainable encoder).
  virtual bool trainable() const = 0;
  virtual int vocab_size() const { return 0; }
  virtual StatusOr<torch::Tensor> Encode(const std::string& text) = 0;
  virtual nlohmann::json ToJson() const = 0;
};

/// Word tokens: lower-cased, split on anything but letters and digits. Id 0 = <pad>, 1 = <unk>.
class TokenTextEncoder : public TextEncoder {
 public:
  TokenTextEncoder(std::vector<std::string> vocab, int tokens, int dim, bool closed);
  static std::vector<std::string> Words(const std::string& text);
  static std::vector<std::string> BuildVocab(const std::vector<std::string>& texts);
  std::string name() const override { return closed_ ? "token (closed vocabulary)" : "token (<unk> for unknown words)"; }
  int tokens() const override { return tokens_; }
  int dim() const override { return dim_; }
  bool trainable() const override { return true; }
  int vocab_size() const override { return int(vocab_.size()) + 2; }
  StatusOr<torch::Tensor> Encode(const std::string& text) override;
  nlohmann::json ToJson() const override;
  const std::vector<std::string>& vocab() const { return vocab_; }

 private:
  std::vector<std::string> vocab_;
  std::map<std::string, int64_t> ids_;
  int tokens_, dim_;
  bool closed_;
};

/// A frozen TorchScript module with forward(List[str]) -> Tensor[B, tokens, dim] (e.g. CLIP's
/// text transformer wrapped with its tokenizer, 77 x 512). Results are cached per text.
class TorchScriptTextEncoder : public TextEncoder {
 public:
  static StatusOr<std::unique_ptr<TorchScriptTextEncoder>> Load(const std::string& path, int tokens, int dim);
  std::string name() const override { return "torchscript:" + path_; }
  int tokens() const override { return tokens_; }
  int dim() const override { return dim_; }
  bool trainable() const override { return false; }
  StatusOr<torch::Tensor> Encode(const std::string& text) override;
  nlohmann::json ToJson() const override;

 private:
  TorchScriptTextEncoder() = default;
  std::string path_;
  int tokens_ = 77, dim_ = 512;
  torch::jit::Module module_;
  std::map<std::string, torch::Tensor> cache_;
};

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
  torch::Tensor translation;  ///< [B, N] logits over the actor grid (flat order)
  torch::Tensor rotation;     ///< [B, 3, bins]
  torch::Tensor suction;      ///< [B, 2]
  torch::Tensor anchor_logits;  ///< object_prior: [B, N] the anchor map (grid order), unmasked
};

/// PerAct-style network: 1x1x1 conv stem (optionally FiLM-modulated by the instruction),
/// patchify (kernel = stride = patch, as a matmul over patches), suction through a dense layer
/// tiled over tokens, language tokens projected and prepended, learned positional embeddings,
/// PerceiverIO, transposed-conv upsampling (again as a matmul: kernel = stride) with a skip from
/// the stem, then (refine_channels > 0) 3x3x3 convolutions at full resolution, as PerAct's
/// final layers, around a small U-Net (refine_levels) -> translation Q. Rotation and suction Q come from an MLP over pooled features
/// and the features at the chosen voxel (its decoder token and its refined features).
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
  torch::nn::Linear stem{nullptr}, patch{nullptr}, proprio{nullptr}, lang_proj{nullptr}, lang_tile{nullptr}, up{nullptr};
  torch::nn::Linear trans_up{nullptr}, trans_skip{nullptr}, head1{nullptr}, head2{nullptr};
  torch::nn::Linear film{nullptr}, mix{nullptr};            // refine_channels > 0 / film
  torch::nn::Linear stem_offsets{nullptr}, offsets_gate{nullptr};  // tool_offsets_gate
  torch::nn::Linear q_rel1{nullptr}, q_rel2{nullptr}, q_mix{nullptr};  // tool_offsets_q
  torch::nn::Linear tool_prior{nullptr};  // tool_prior: [mean x y z, log sharpness x y z]
  torch::nn::Linear object_prior{nullptr};  // object_prior: as tool_prior, about the anchor
  torch::nn::Linear object_map{nullptr};    // object_prior "refined": refined features -> anchor logits
  torch::nn::Linear object_readout{nullptr};  // object_prior "stem": instruction -> weights of the stem features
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
    torch::Tensor q;      ///< [B, N1]
    torch::Tensor voxel;  ///< [B] int64 chosen level-1 voxel (label in training, else argmax)
    torch::Tensor cond2;  ///< [B, cond2] level 2's conditioning vector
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
  C2FNet c2f{nullptr};    // architecture "c2farm"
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
  Policy::ForwardStats stats;  // guarded by mu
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

/// Builds the text encoder described by `c.text` (vocabulary from `instructions` or `vocab`).
StatusOr<std::unique_ptr<TextEncoder>> MakeTextEncoder(const ActorConfig& c, const std::vector<std::string>& vocab);

/// Checkpoint container: magic, JSON meta, model archive, optimizer archive, FNV-1a 64 checksum.
Status WriteCheckpointFile(const std::string& path, const nlohmann::json& meta, const std::string& model_bytes,
                           const std::string& optimizer_bytes);
struct CheckpointContents {
  nlohmann::json meta;
  std::string model_bytes, optimizer_bytes;
};
StatusOr<CheckpointContents> ReadCheckpointFile(const std::string& path);

std::string SaveModuleBytes(const torch::nn::Module& m);
Status LoadModuleBytes(torch::nn::Module& m, const std::string& bytes, const std::string& what);

}  // namespace behact::actor
