#pragma once
/// HG-DAgger corrections: the observation and the expert's keyframe of each executed step,
/// written as one episode in the simulator's demonstration format `behact-demos/1`
/// (sim/README.md), so `behact train` can append them to a dataset. Each episode is
/// written into a temporary folder and renamed into place, and index.json is replaced
/// atomically, so a crash never leaves half an episode. Not thread-safe (the orchestrator's
/// worker is its only caller).

#include <cstdint>
#include <string>
#include <vector>

#include "services/common/status.h"
#include "services/common/types.h"

namespace behact::gateway {

struct CorrectionStep {
  std::string behavior;
  Observation observation;  ///< what the camera saw before the step ran
  Action action;            ///< the expert's discrete keyframe
  Eigen::Isometry3d T_base_tool = Eigen::Isometry3d::Identity();
};

struct CorrectionEpisode {
  std::string name;       ///< folder name, e.g. "corr-cmd_5f42..."
  std::string command;
  std::string variation;  ///< the scene the sim was reset to, or ""
  uint64_t seed = 0;
  bool success = false;   ///< the sim's CheckSuccess after the last step
  std::vector<CorrectionStep> steps;
};

/// Writes `episode` under `dir` (created when missing) and adds it to dir/index.json.
Status WriteCorrectionEpisode(const std::string& dir, const CorrectionEpisode& episode);

}  // namespace behact::gateway
