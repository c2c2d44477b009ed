#pragma once
/// The actor's policy: voxelizer + language encoder + PerceiverIO network, behind a torch-free
/// interface (LibTorch stays in the .cc files of this folder).
///
/// Outputs are always expressed on the CELL grid (configs/cell.json): the predicted voxel of the
/// actor's own (possibly coarser) grid is turned into its metric centre, which is then indexed on
/// the cell grid with VoxelGrid::PointToIndex.
///
/// Thread safety: Predict and Save may be called from any thread; calls are serialised inside.

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "services/actor/actor_config.h"
#include "services/common/cell_config.h"
#include "services/common/status.h"
#include "services/common/types.h"

namespace behact::actor {

struct Prediction {
  Action action;                                          ///< on the cell grid
  Eigen::Vector3d position_m = Eigen::Vector3d::Zero();   ///< predicted tool position, base frame (TranslationDecode)
  Eigen::Vector3i actor_voxel = Eigen::Vector3i::Zero();  ///< index on the actor's own grid
  float translation_confidence = 0;                       ///< softmax probability of the chosen voxel
  float rotation_confidence = 0;                          ///< product of the three axes' probabilities
  float suction_confidence = 0;
};

struct PredictInput {
  const Observation* observation = nullptr;
  std::string instruction;
};

/// Timing of the last Predict call, milliseconds.
struct PredictTiming {
  double preprocess_ms = 0;  ///< voxelization + text encoding
  double model_ms = 0;       ///< network forward and decode
  int batch = 0;             ///< items that reached the network
};

/// How the translation Q map becomes a position. kArgmax: the centre of the best voxel.
/// kLocalMean (the default): the expected voxel centre under the network's own softmax,
/// restricted to the best voxel and its 26 neighbours, so that the target can fall between voxel
/// centres (the 40^3 grid of the cpu preset has 1.75 x 1.25 x 0.75 cm voxels; a block's grasp
/// point needs better than that). The argmax voxel, the confidence and rotation and suction are
/// the same under both; only position_m (and with it the cell voxel) moves.
enum class TranslationDecode { kArgmax, kLocalMean };
/// "argmax" | "local_mean"; INVALID_ARGUMENT otherwise.
StatusOr<TranslationDecode> ParseTranslationDecode(const std::string& name);
const char* TranslationDecodeName(TranslationDecode d);

struct PolicyImpl;

class Policy {
 public:
  /// A freshly initialised policy (seeded). `instructions` build the token encoder's vocabulary
  /// (ignored by the TorchScript encoder, which loads config.text.path).
  static StatusOr<std::unique_ptr<Policy>> Create(const ActorConfig& config, const CellConfig& cell,
                                                  const std::vector<std::string>& instructions, uint64_t seed);
  /// Loads a checkpoint written by Save (or by training: RUN_DIR/model.pt). A truncated or corrupt
  /// file is a DATA_LOSS error naming the file; a missing one NOT_FOUND.
  static StatusOr<std::unique_ptr<Policy>> Load(const std::string& path, const CellConfig& cell);

  /// Loads checkpoints of the same network (architecture "perceiver", the same config apart from
  /// its training section, the same text encoder; e.g. training runs that differ only in their
  /// seed) as one policy whose Predict averages the members' log-probabilities of translation,
  /// rotation and suction. It costs one forward per member. INVALID_ARGUMENT when the checkpoints
  /// do not match; an ensemble cannot be saved or trained. One path is the same as Load.
  static StatusOr<std::unique_ptr<Policy>> LoadEnsemble(const std::vector<std::string>& paths, const CellConfig& cell);

  /// Members beyond the first (0 for a single checkpoint).
  int ensemble_extra_members() const;

  ~Policy();

  /// One result per input; a malformed observation or an instruction the encoder cannot encode
  /// fails that item only (INVALID_ARGUMENT). Valid items go through the network as one batch.
  std::vector<StatusOr<Prediction>> Predict(const std::vector<PredictInput>& inputs, PredictTiming* timing = nullptr);

  /// Not part of the checkpoint: a decode choice of the caller (default kLocalMean).
  void set_translation_decode(TranslationDecode d);
  TranslationDecode translation_decode() const;

  /// Atomic: writes PATH.tmp, fsyncs, renames over PATH.
  Status Save(const std::string& path) const;

  const ActorConfig& config() const;
  const CellConfig& cell() const;
  std::string text_encoder_name() const;
  int64_t parameter_count() const;
  int64_t training_steps() const;
  /// Multiply-add FLOPs (2 per MAC) of one forward pass, counted from the layer shapes.
  double forward_flops_per_sample() const;
  /// Sets LibTorch's intra-op thread count (process-wide) and OpenBLAS's to `blas_threads`
  /// (default 1: LibTorch's threads call into BLAS, and two pools on two cores oversubscribe; a
  /// developer tool compares others). A batched Predict runs its rows in up to two chunks per
  /// thread, each on one thread with one intra-op thread (RowParallel); a single item uses the
  /// intra-op threads. Also keeps glibc malloc from serving large tensors with fresh mmaps
  /// (process-wide; call once at startup).
  static void SetThreads(int threads, int blas_threads = 1);
  /// FLOP/s of torch::mm on n x n float matrices, `threads` threads together (each runs its own
  /// product at the same time; 0 = SetThreads's count; median of reps).
  static double MeasureMatmulFlops(int n, int reps, int threads = 0);

  /// Sum of network-forward time and items over every Predict call since the last reset.
  struct ForwardStats {
    int64_t items = 0;
    int64_t batches = 0;
    double model_ms = 0;
  };
  ForwardStats forward_stats() const;
  void ResetForwardStats();

  PolicyImpl* impl() { return impl_.get(); }

 private:
  explicit Policy(std::unique_ptr<PolicyImpl> impl);
  std::unique_ptr<PolicyImpl> impl_;
};

}  // namespace behact::actor
