#pragma once
/// The actor's model preset (configs/actor_*.json): grid, network sizes, text encoder and
/// training defaults. Torch-free so that services and CLIs can read it cheaply.

#include <cstdint>
#include <string>

#include <nlohmann/json.hpp>

#include "services/common/status.h"

namespace behact::actor {

struct TextEncoderConfig {
  /// "token": a word-token encoder trained from scratch with the actor (vocabulary built from
  /// the training instructions). "torchscript": a frozen TorchScript module (e.g. CLIP's text
  /// tower) at `path` whose forward(List[str]) returns [B, tokens, dim] token embeddings.
  std::string type = "token";
  std::string path;
  int tokens = 8;    ///< tokens per instruction (77 for CLIP)
  int dim = 64;      ///< embedding width (512 for CLIP)
  /// For "token": "error" -> unknown words are INVALID_ARGUMENT (closed vocabulary);
  /// "unk" -> they map to an <unk> token.
  std::string unknown_words = "error";
};

struct TrainingConfig {
  int steps = 2000;
  int batch_size = 4;
  double learning_rate = 1e-3;
  double weight_decay = 1e-4;
  int validate_every = 200;
  int checkpoint_every = 200;
  bool augment = true;
  double augment_translation_fraction = 0.125;  ///< of the bounds' extent, per axis
  double augment_yaw_deg = 45.0;
  double val_fraction = 0.1;  ///< of episodes held out (at least one when > 0)
};

struct ActorConfig {
  std::string name = "cpu";
  int grid_dims = 40;       ///< voxels per axis of the actor's own grid over the cell bounds
  int patch = 5;            ///< patchify kernel = stride; must divide grid_dims
  int stem_channels = 32;   ///< 1x1x1 conv stem width
  int patch_dim = 64;       ///< voxel token width after patchify
  int proprio_dim = 16;     ///< suction state through a dense layer, tiled over the tokens
  int num_latents = 128;
  int latent_dim = 128;
  int depth = 2;            ///< self-attention layers
  int heads = 4;
  int up_channels = 32;     ///< transposed-conv upsampling width
  int head_hidden = 128;    ///< rotation / suction MLP width
  TextEncoderConfig text;
  TrainingConfig training;
  bool use_language = true; ///< false: the language tokens are zeroed (ablation)

  int tokens_per_axis() const { return grid_dims / patch; }
  int token_dim() const { return patch_dim + proprio_dim; }

  Status Validate() const;
  nlohmann::json ToJson() const;
};

/// Parses a preset; errors name the file and the key.
StatusOr<ActorConfig> ActorConfigFromJson(const nlohmann::json& j, const std::string& source);
StatusOr<ActorConfig> LoadActorConfig(const std::string& path);

}  // namespace behact::actor
