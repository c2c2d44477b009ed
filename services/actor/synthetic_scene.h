#pragma once
/// A small synthetic demonstration set in the "behact-demos/1" format, rendered by ray casting
/// coloured boxes on the table into the cell's camera. Used by tests and benchmarks until (and
/// besides) the simulator's recorder; deterministic for a given seed.

#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "services/common/cell_config.h"
#include "services/demos/demo_format.h"

namespace behact::actor {

struct SyntheticOptions {
  int episodes = 6;
  uint64_t seed = 1;
  /// One keyframe per behavior per episode; "get <colour> box" targets the top of that box.
  std::vector<std::string> behaviors = {"get red box", "get green box", "get blue box"};
  /// Image size override (0: the cell camera's); intrinsics are scaled to keep the field of view.
  int width = 0, height = 0;
  /// Height of the rendered table surface, metres (NaN: the cell's table height). Benchmarks raise
  /// it into the workspace bounds so that most pixels land in the grid.
  double floor_height_m = std::numeric_limits<double>::quiet_NaN();
};

/// Renders one scene with boxes at random places; `target_out` receives the top centre of the
/// box of each colour in `behaviors` order.
Observation RenderSyntheticScene(const CellConfig& cell, const SyntheticOptions& opt, uint64_t scene_seed,
                                 std::vector<Eigen::Vector3d>* box_tops);

/// Generates `opt.episodes` episodes (named ep000, ep001, ...) and DIR/index.json.
Status WriteSyntheticDataset(const std::string& dir, const CellConfig& cell, const SyntheticOptions& opt);

}  // namespace behact::actor
