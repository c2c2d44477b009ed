#pragma once
/// The actor's model preset (configs/actor_*.json): grid, network sizes, text encoder and
/// training defaults. Torch-free so that services and CLIs can read it cheaply.

#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "services/common/status.h"

namespace behact::actor {

/// Floats of the proprio vector (services/actor/tool_state.h): [suction] or, with tool_state,
/// [suction, x, y, z, r00, r10, r20, r01, r11, r21].
inline constexpr int kSuctionOnlyInputs = 1;
inline constexpr int kToolStateInputs = 10;

struct TextEncoderConfig {
  /// "token": a word-token encoder trained from scratch with the actor (vocabulary built from
  /// the training instructions). "torchscript": a frozen TorchScript module (e.g. CLIP's text
  /// tower) at `path` whose forward(List[str]) returns [B, tokens, dim] token embeddings.
  std::string type = "token";
  std::string path;
  int tokens = 8;  ///< tokens per instruction (77 for CLIP)
  int dim = 64;    ///< embedding width (512 for CLIP)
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
  /// "cosine": linear warm-up over `warmup_steps`, then cosine decay to 5% of the rate at
  /// `steps`; "constant": the rate throughout.
  std::string lr_schedule = "cosine";
  int warmup_steps = 200;
  /// Copies of the checkpoint kept as RUN/snapshots/model_<step>.pt every this many steps
  /// (0 = none); for success-versus-iterations curves.
  int snapshot_every = 0;
  /// Behaviors (instruction texts) augmented by translation only, without yaw: those whose
  /// target is a direction in the base frame ("move left"), which a yawed scene would turn.
  /// The trainer's --augment-no-yaw replaces this list.
  std::vector<std::string> augment_no_yaw;
};

struct ActorConfig {
  std::string name = "cpu";
  /// "perceiver" (PerAct-style PerceiverIO, the default and what checkpoints without the key
  /// hold) or "c2farm" (C2FARM-BC-style two-level coarse-to-fine 3-D conv Q-attention; the
  /// perceiver sizes below are then unused and the c2f_* ones apply).
  std::string architecture = "perceiver";
  int grid_dims = 40;      ///< voxels per axis of the actor's own grid over the cell bounds
  int patch = 5;           ///< patchify kernel = stride; must divide grid_dims
  int stem_channels = 32;  ///< 1x1x1 conv stem width
  int patch_dim = 64;      ///< voxel token width after patchify
  int proprio_dim = 16;    ///< proprio vector (tool_state.h) through a dense layer, tiled over the tokens
  int num_latents = 128;
  int latent_dim = 128;
  int depth = 2;  ///< self-attention layers
  int heads = 4;
  int up_channels = 32;   ///< transposed-conv upsampling width
  int head_hidden = 128;  ///< rotation / suction MLP width
  /// Width of the translation head's local refinement: a per-voxel mix of the upsampled
  /// decoder features and the (language-modulated) stem features, then two 3x3x3
  /// convolutions at full resolution. 0 = a plain per-voxel linear head.
  int refine_channels = 8;
  /// Downsampling levels of the refinement (a small 3-D U-Net: stride-2 convolutions to
  /// grid/2^levels, the instruction FiLMed in at the bottom, transposed convolutions back with
  /// skips), so that the head reaches targets in free space several voxels away from what it sees
  /// ("above the box", "pull up"). 0 = the two full-resolution convolutions only.
  int refine_levels = 0;
  /// Language FiLM (scale and shift) on the per-voxel stem features, so that the full-
  /// resolution path can tell the instructed object from the others.
  bool film = true;
  /// The tool's pose (forward kinematics of the observation's joint positions) as network input:
  /// in the proprio vector (services/actor/tool_state.h) and, for the perceiver, as an extra voxel
  /// channel marking the tool tip (a Gaussian of about 1.5 voxels around it), so that relative
  /// behaviors ("pull up", "move left", "rotate") are offsets from something the network sees.
  /// False (what checkpoints without the key hold): the suction state only.
  bool tool_state = false;
  /// With tool_state: a Gaussian over each voxel's offset from the tool tip whose mean and per-axis
  /// width come from the pooled instruction (a linear map), its log-density added to the
  /// translation Q. It sees no scene, so it can only say "about this far from the tool along this
  /// axis": all three axes for "move left", x and y for "pull up" and "drop down", none for an
  /// object target ("above oil"), where it stays flat and the Q map of the scene decides. Starts
  /// flat (five times the bounds wide). False in checkpoints without the key.
  bool tool_prior = false;
  /// With refine_channels > 0: a second Gaussian, over each voxel's offset from an object the
  /// network locates itself: the anchor is a soft-argmax over the occupied voxels of an anchor map
  /// (the full-resolution stem features, colour and position after the instruction's FiLM, weighed
  /// by a per-instruction vector that starts at zero), and the mean and per-axis width of the offset
  /// come from the pooled instruction, as for tool_prior. It is meant for targets fixed relative to
  /// another object ("above oil": over it; "right of blue block": beside it), which the tool prior
  /// cannot express. At the start the anchor is the centroid of what is seen and the Gaussian flat.
  /// In the cpu preset and the shipped models, whose configs say `"object_prior_map": "stem"`
  /// (ActorConfigFromJson); false in checkpoints without the key.
  bool object_prior = false;
  /// object_prior: weight of an auxiliary training loss that gives the anchor a signal of its own:
  /// on keyframes whose instruction is "get X" (behavior conditioning) the target lies on X's top,
  /// so the anchor map's cross-entropy over the occupied voxels (and the target's voxel) toward the
  /// target is added to the loss. 0 (none) in checkpoints without the key.
  double object_prior_get_loss = 0.0;
  /// c2farm: voxels per axis of each level (level 1 over the cell bounds, level 2 over a box
  /// centred on the chosen level-1 voxel).
  int c2f_grid = 32;
  /// c2farm: the level-2 box's edge as a fraction of the cell bounds' extent per axis (0.25:
  /// the final voxel is 4x finer than a level-1 voxel).
  double c2f_crop_fraction = 0.25;
  /// c2farm: base width of each level's encoder-decoder (C at full resolution, 2C at 1/2,
  /// 4C at 1/4 resolution).
  int c2f_channels = 16;
  TextEncoderConfig text;
  TrainingConfig training;
  bool use_language = true;  ///< false: the language tokens are zeroed (ablation)

  bool c2farm() const { return architecture == "c2farm"; }
  /// Voxels per axis of the grid over the cell bounds that the first Q map covers.
  int actor_grid_dims() const { return c2farm() ? c2f_grid : grid_dims; }
  int tokens_per_axis() const { return grid_dims / patch; }
  int token_dim() const { return patch_dim + proprio_dim; }
  int proprio_inputs() const { return tool_state ? kToolStateInputs : kSuctionOnlyInputs; }
  /// Voxel channels the perceiver adds to the voxelizer's 10: 1 (the tool tip) with tool_state.
  int tool_channels() const { return tool_state ? 1 : 0; }

  Status Validate() const;
  nlohmann::json ToJson() const;
};

/// Parses a preset or a checkpoint's config; errors name the file and the key. Network options that
/// no shipped model uses are not supported (git history has them): the tool-offset channels
/// (`tool_offsets`, `tool_offsets_gate`, `tool_offsets_q`) and any object-prior anchor map but
/// `"object_prior_map": "stem"` (a config with object_prior and without that key means the
/// unsupported "refined" map). A config that turns one on is INVALID_ARGUMENT naming the option.
StatusOr<ActorConfig> ActorConfigFromJson(const nlohmann::json& j, const std::string& source);
StatusOr<ActorConfig> LoadActorConfig(const std::string& path);

}  // namespace behact::actor
