#pragma once
/// Expert evaluation and demonstration recording through the full path: this process runs
/// the simulated cell behind its DDS driver, starts build/bin/behact-bridge as a child
/// process on the same DDS domain, and drives it over gRPC (RobotBridge.Execute with the
/// expert's discrete action, RobotBridge.Observe for the camera frames).
///
/// On-disk demonstration format "behact-demos/1": see sim/README.md.

#include <cstdint>
#include <string>
#include <vector>

#include "services/common/status.h"
#include "sim/sim_core.h"

namespace behact::sim {

struct EpisodeOptions {
  std::string bridge_path;         ///< the behact-bridge binary
  std::string cell_path;           ///< passed to the bridge
  uint32_t dds_domain = 0;
  std::vector<std::string> variations;  ///< empty: every expressible variation
  bool seen_only = false;
  int seeds = 10;                  ///< episodes per variation
  uint64_t first_seed = 0;
  int distractors = 2;
  double execute_timeout_s = 30.0;
  std::string out_dir;             ///< record mode: where episodes go
};

/// Runs the expert on every selected variation x seed through the bridge, prints a table
/// of success per variation and the line `expert_success_rate=<fraction>` to stdout.
/// Errors starting the bridge are returned; per-episode failures count as failures.
Status RunExpertEvaluation(SimCore* core, const EpisodeOptions& options);

/// Records one demonstration per variation x seed into options.out_dir.
Status RecordDemonstrations(SimCore* core, const EpisodeOptions& options);

}  // namespace behact::sim
