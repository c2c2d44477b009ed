#pragma once
/// Internal to services/actor: the LibTorch network, the text encoders and the checkpoint
/// container. Include only from this folder's .cc files (it pulls in <torch/torch.h>).

#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <torch/script.h>
#include <torch/torch.h>

#include "services/actor/actor_config.h"
#include "services/actor/policy.h"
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

struct NetOutput {
  torch::Tensor translation;  ///< [B, N] logits over the actor grid (flat order)
  torch::Tensor rotation;     ///< [B, 3, bins]
  torch::Tensor suction;      ///< [B, 2]
};

/// PerAct-style network: 1x1x1 conv stem, patchify (kernel = stride = patch, as a matmul over
/// patches), suction through a dense layer tiled over tokens, language tokens projected and
/// prepended, learned positional embeddings, PerceiverIO, transposed-conv upsampling (again as a
/// matmul: kernel = stride) with a skip from the stem -> translation Q; pooled features -> an MLP
/// for rotation and suction Q.
struct ActorNetImpl : torch::nn::Module {
  ActorNetImpl(const ActorConfig& c, int text_tokens, int text_dim, int vocab_size, int rotation_bins);
  /// voxels [B, N, 10] channels last; suction [B, 1]; text int64 [B, L] or float [B, L, D].
  NetOutput forward(const torch::Tensor& voxels, const torch::Tensor& suction, const torch::Tensor& text);
  double FlopsPerSample() const;

  ActorConfig c;
  int text_tokens, text_dim, rotation_bins;
  torch::nn::Linear stem{nullptr}, patch{nullptr}, proprio{nullptr}, lang_proj{nullptr}, lang_tile{nullptr}, up{nullptr};
  torch::nn::Linear trans_up{nullptr}, trans_skip{nullptr}, head1{nullptr}, head2{nullptr};
  torch::nn::Embedding lang_embed{nullptr};
  torch::Tensor lang_pos, pos, latents;
  Attention enc_cross{nullptr}, dec_cross{nullptr};
  FeedForward enc_ff{nullptr};
  torch::nn::ModuleList self_attn, self_ff;
};
TORCH_MODULE(ActorNet);

struct PolicyImpl {
  ActorConfig config;
  CellConfig cell;
  VoxelGrid actor_grid;
  VoxelGrid cell_grid;
  RotationBinner binner;
  Voxelizer voxelizer;
  std::unique_ptr<TextEncoder> text;
  ActorNet net{nullptr};
  int64_t training_steps = 0;
  /// Trainer state carried in checkpoints (step, RNG seed, optimizer bytes).
  nlohmann::json trainer_state = nlohmann::json::object();
  std::string optimizer_bytes;
  mutable std::mutex mu;
  Policy::ForwardStats stats;  // guarded by mu

  PolicyImpl(const ActorConfig& c, const CellConfig& cell);
  /// [B, L] int64 or [B, L, D] float; INVALID_ARGUMENT naming the failing instruction.
  StatusOr<torch::Tensor> EncodeTexts(const std::vector<std::string>& texts);
  nlohmann::json Meta() const;
  Prediction Decode(const NetOutput& out, int64_t row) const;
};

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
