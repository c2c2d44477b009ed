#pragma once
/// Behavior-cloning training of the actor (torch-free interface; see trainer.cc).
///
/// Loss: cross-entropy over the flattened translation Q (actor grid), each rotation axis and the
/// suction state (the rotation and suction heads read the labelled voxel's features, as at
/// inference they read the predicted one's). AdamW with the preset's schedule (cosine decay after
/// a linear warm-up, or constant). SE(3) augmentation per sample: translation up to +-fraction of the bounds'
/// extent per axis and yaw up to +-augment_yaw_deg in rotation-resolution steps about the bounds'
/// centre, applied to the point cloud and the target together and resampled (up to 20 times, then
/// no augmentation) when the target leaves the bounds. Runs are repeatable for a given seed,
/// including across --resume (the per-step RNG is derived from the seed and the step).

#include <cstdint>
#include <iosfwd>
#include <random>
#include <string>
#include <vector>

#include "services/common/status.h"

namespace behact::actor {

struct TrainOptions {
  std::vector<std::string> data_dirs;
  std::string preset = "configs/actor_cpu.json";
  std::string cell = "configs/cell.json";
  std::string out_dir;
  int steps = -1;           ///< total steps to reach; -1: the preset's
  int batch_size = -1;      ///< -1: the preset's
  /// The schedule's peak learning rate (> 0); <= 0: the preset's (a continued run: its checkpoint's).
  double learning_rate = -1;
  int snapshot_every = -1;  ///< -1: the preset's (training.snapshot_every)
  uint64_t seed = 1;
  bool resume = false;
  std::string condition = "behavior";  ///< or "command" (PerAct-style baseline)
  bool augment = true;
  /// Behaviors whose keyframes are augmented by translation only, no yaw: their target is a
  /// direction in the base frame ("move left"), which turning the scene would turn with it.
  /// Matched on the keyframe's behavior under either conditioning. Empty: run.json's list on
  /// --resume (as for the conditioning), else the preset's training.augment_no_yaw.
  std::vector<std::string> augment_no_yaw;
  bool language = true;
  /// "on" / "off": override the preset's tool_state (the tool pose as input); "": the preset's.
  std::string tool_state;
  /// HG-DAgger: dataset dirs (index.json) or episode dirs (episode.json) of corrected
  /// keyframes; each copied into RUN_DIR/corrections/setNNN and training resumes from RUN_DIR/model.pt.
  std::vector<std::string> append_corrections;
  int extra_steps = -1;  ///< with append_corrections: steps to add (-1: preset steps / 4)
  /// How many times as often a correction keyframe is drawn as a base keyframe (> 0; 1: all
  /// alike). Corrections are the keyframes of RUN_DIR/corrections/ (every appended set): in an
  /// episode with keyframes marked `correction` only those, the accepted steps counting as base
  /// data; in an episode without marks all of them.
  double correction_weight = 1.0;
  bool validate_on_train = false;  ///< validate on the training samples instead of held-out episodes
  int threads = 2;
  /// Stop early once validation translation accuracy reaches this (0: never); validation then
  /// runs every `validate_every` steps of the preset or every 25 steps, whichever is smaller.
  double stop_at_accuracy = 0;
  int progress = -1;  ///< 1 bar, 0 plain lines, -1 auto (bar when stderr is a TTY)
};

struct TrainReport {
  int64_t steps = 0;
  double final_loss = 0;
  double val_translation_acc = 0;  ///< predicted voxel within one actor voxel (Chebyshev) of the label
  double val_rotation_acc = 0;     ///< all three bins correct
  double val_suction_acc = 0;
  int train_samples = 0, val_samples = 0;
  double seconds = 0;
  double ms_per_step = 0;
};

StatusOr<TrainReport> Train(const TrainOptions& options, std::ostream& log);

/// Draws item indices with replacement, each with probability weight / total weight. With all
/// weights equal it is a uniform draw (std::uniform_int_distribution, so the same draws as a
/// trainer without weights for a seed). Not thread-safe only through the caller's RNG.
class WeightedSampler {
 public:
  /// One weight per item, each > 0 and finite; INVALID_ARGUMENT otherwise, or for no items.
  static StatusOr<WeightedSampler> Create(std::vector<double> weights);
  size_t Draw(std::mt19937_64& rng) const;
  size_t size() const { return cumulative_.size(); }

 private:
  std::vector<double> cumulative_;  // running sums; empty weights never reach here
  bool uniform_ = true;
};

}  // namespace behact::actor
